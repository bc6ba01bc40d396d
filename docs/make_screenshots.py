"""Regenerate the README screenshots in docs/ (run under Xvfb for a real window):

    xvfb-run -a -s "-screen 0 1280x720x24" .venv/bin/python docs/make_screenshots.py [agent-s1] [human-s6] [replay]

agent-s1   the shipped GTR2L agent drives scenario 1 with the live risk overlay; the shot is taken at the
           episode's riskiest moment (found by a first, identical run: same seed, deterministic agent).
human-s6   a scripted person at the keyboard (injected key events: throttle to cruise, brake for the gap ahead,
           react to the emergency after 0.9 s) on scenario 6; the shot is taken shortly after the emergency
           fires, with the shadow agent's suggestion.
replay     a recording of scenario 1 replayed through the desktop view with the timeline (app/replay.py).

Each session steps the simulation itself (not paced in real time) and draws every step through the desktop
view in a real window, so the camera and the f time series are exactly what the live app shows.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

DOCS = ROOT / "docs"


def _args(**kw) -> argparse.Namespace:
    from app import cli

    parser = argparse.ArgumentParser()
    cli.add_arguments(parser)
    ns = parser.parse_args([])
    for k, v in kw.items():
        setattr(ns, k, v)
    return ns


def _session(scenario: str, driver: str, seed: int, view, record: bool = False):
    from app import cli
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(scenario)
    args = _args(scenario=scenario, driver=driver, seed=seed, no_record=not record)
    setup = cli.AppSetup(args, spec.name)
    session = cli._session(spec, spec.flows[0], args, setup, [view] if view is not None else [], auto_next=None)
    session.sync_risk = True  # score every decision step (the live app scores on a worker thread)
    return session


def _draw(session, view, alpha: float = 1.0) -> None:
    view.draw(session.prev_frame, session.frame, alpha, session.risk, session.hud())


def agent_s1(view, seed: int) -> Path:
    """The agent on S1 at its riskiest decision step before the episode ends."""
    probe = _session("left-turn", "agent", seed, None)
    best_t, best_f = 10.0, -1.0
    while not probe.done and probe.frame.time < probe.spec.time_limit:
        probe.step()
        r = probe.risk
        if r is not None and r.time >= 6.0 and r.f > best_f and not probe.done:
            best_t, best_f = r.time, r.f
    probe.close()
    session = _session("left-turn", "agent", seed, view)
    while not (session.risk is not None and session.risk.time >= best_t - 1e-6) and not session.done:
        session.step()
        _draw(session, view)
    _draw(session, view, 0.5)
    out = view.screenshot(DOCS / "screenshot-agent-s1.png")
    session.close()
    return out


class ScriptedPerson:
    """Presses and releases the arrow keys like a person on a keyboard: throttle up to a cruising speed, brake
    when the gap ahead closes, and react to an emergency only after a human reaction time."""

    def __init__(self, session, cruise: float = 22.0, reaction: float = 0.9):
        self.session, self.cruise, self.reaction = session, cruise, reaction
        self.held: set[int] = set()
        self.alarm_at: float | None = None

    def _key(self, k: int, down: bool) -> None:
        import pygame

        if down == (k in self.held):
            return
        (self.held.add if down else self.held.discard)(k)
        self.session.handle(pygame.event.Event(pygame.KEYDOWN if down else pygame.KEYUP, key=k, mod=0, unicode=""))

    def update(self) -> None:
        import pygame

        from gtr2l.agents.idm import leader

        f = self.session.frame
        if f.has_event("emergency") and self.alarm_at is None:
            self.alarm_at = f.time + self.reaction
        lead = leader(f, 120.0)
        gap = lead[0] if lead is not None else 1e9
        closing = (f.ego.speed - lead[1]) if lead is not None else 0.0
        reacting = self.alarm_at is not None and f.time >= self.alarm_at
        brake = gap < 12.0 + 1.2 * f.ego.speed * 0.5 or closing > 4.0 or (reacting and closing > 0.0)
        throttle = not brake and f.ego.speed < self.cruise and gap > 30.0
        self._key(pygame.K_DOWN, brake)
        self._key(pygame.K_UP, throttle)


def human_s6(view, seed: int, after: float = 1.6) -> Path:
    """Keyboard driving on S6 by a scripted person, shot `after` seconds into the emergency (or just before a
    crash, if one comes sooner): a first identical run finds both times."""

    def drive(session, stop_at: float | None):
        person = ScriptedPerson(session)
        fired = None
        while not session.done and session.frame.time < session.spec.time_limit - 1e-6:
            if stop_at is not None and session.frame.time >= stop_at - 1e-6:
                break
            person.update()
            session.step()
            if fired is None and session.frame.has_event("emergency"):
                fired = session.frame.time
            if view is not None and stop_at is not None:
                _draw(session, view)
            if stop_at is None and fired is not None and session.frame.time >= fired + after:
                break
        return fired, session.frame.time, session.done

    probe = _session("highway", "keyboard", seed, None)
    fired, end, crashed = drive(probe, None)
    probe.close()
    if fired is None:
        raise SystemExit(f"seed {seed}: no emergency fired in scenario 6 before the episode ended; try --seed-s6")
    stop_at = min(fired + after, end - 0.3) if crashed else fired + after
    session = _session("highway", "keyboard", seed, view)
    drive(session, stop_at)
    _draw(session, view, 0.5)
    out = view.screenshot(DOCS / "screenshot-human-s6-emergency.png")
    session.close()
    return out


def replay(view, seed: int) -> Path:
    """Record an S1 agent episode, replay it through the view (app/replay.py), paused at its riskiest moment."""
    from app.replay import ReplayPlayer, load_recording

    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            session = _session("left-turn", "agent", seed, None, record=True)
            while not session.done and session.frame.time < session.spec.time_limit - 1e-6:
                session.step()
            for _ in range(10):  # a second of the outcome, as the live app shows it
                session.step() if not session.done else None
            session.close()
            rec = load_recording(Path(tmp) / session.recording_paths[0])
        finally:
            os.chdir(cwd)
    player = ReplayPlayer(rec, speed=2.0)
    t_peak = max(rec.risks, key=lambda tr: tr[1]["f"])[0] if rec.risks else rec.duration / 2
    view.replay = True
    view.set_map(rec.road_map, player.spec)
    player.seek(max(rec.start, t_peak - 2.0))
    while player.t < t_peak - 1e-6:  # play up to the moment, so the camera settles as it would
        player.advance(1 / 60)
        view.draw(*player.view_state(), player.hud())
    player.playing = False
    view.draw(*player.view_state(), player.hud())
    out = view.screenshot(DOCS / "screenshot-replay.png")
    view.replay = False
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("shots", nargs="*", default=["agent-s1", "human-s6", "replay"])
    ap.add_argument("--seed-s1", type=int, default=4, help="episode seed of the S1 shots")
    ap.add_argument("--seed-s6", type=int, default=0, help="episode seed of the S6 shot")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from app.desktop import DesktopView

    view = DesktopView((1280, 720))
    for shot in args.shots:
        fn = {"agent-s1": agent_s1, "human-s6": human_s6, "replay": replay}[shot]
        print(fn(view, args.seed_s6 if shot == "human-s6" else args.seed_s1))
    view.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
