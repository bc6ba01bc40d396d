"""Regenerate the README screenshots in docs/ (run under Xvfb for a real window):

    xvfb-run -a -s "-screen 0 1280x720x24" .venv/bin/python docs/make_screenshots.py [agent-s1] [human-s6] [replay]
        [--scan N] [--checkpoint-s6 PATH]

agent-s1   the shipped GTR2L agent drives scenario 1 with the live risk overlay; the shot is taken at the
           episode's riskiest moment (found by a first, identical run: same seed, deterministic agent).
human-s6   a scripted person at the keyboard (injected key events: throttle to cruise, brake for the gap ahead,
           react to the emergency after 0.9 s) on scenario 6; the shot is taken at the riskiest decision step in
           the first 3 s of the emergency, with the shadow agent's suggestion.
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


CHECKPOINTS: dict[str, Path] = {}  # scenario -> checkpoint to use instead of the shipped one (--checkpoint-s6)


def _session(scenario: str, driver: str, seed: int, view, record: bool = False):
    from app.session_setup import AppSetup, build_session
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(scenario)
    args = _args(
        scenario=scenario, driver=driver, seed=seed, no_record=not record, checkpoint=CHECKPOINTS.get(scenario)
    )
    setup = AppSetup(args, spec.name)
    session = build_session(spec, spec.flows[0], args, setup, [view] if view is not None else [], auto_next=None)
    session.sync_risk = True  # score every decision step (the live app scores on a worker thread)
    return session


def _close(session) -> None:
    """End a session but keep the shared window open for the next shot."""
    session.views = []
    session.close()


def _draw(session, view, alpha: float = 1.0) -> None:
    view.draw(session.prev_frame, session.frame, alpha, session.risk, session.hud())


def probe_s1(seed: int) -> tuple[bool, float, float]:
    """(reached the goal, time of the riskiest decision step before the end, its f) of the agent's S1 episode."""
    probe = _session("left-turn", "agent", seed, None)
    best_t, best_f = 10.0, -1.0
    while not probe.done and probe.frame.time < probe.spec.time_limit - 1e-6:
        probe.step()
        r = probe.risk
        if r is not None and r.time >= 5.0 and r.f > best_f and not probe.done:
            best_t, best_f = r.time, r.f
    goal = probe.episode.outcome == "goal"
    _close(probe)
    return goal, best_t, best_f


def scan_s1(seeds) -> int:
    """The seed whose episode reaches the goal with the highest risk peak (else the highest peak)."""
    scored = {seed: probe_s1(seed) for seed in seeds}
    best = max(scored, key=lambda sd: (scored[sd][0], scored[sd][2]))
    print(f"S1: seed {best} (goal {scored[best][0]}, peak f {scored[best][2]:.2f} at {scored[best][1]:.1f} s)")
    return best


def agent_s1(view, seed: int) -> Path:
    """The agent on S1 at its riskiest decision step before the episode ends."""
    _, best_t, _ = probe_s1(seed)
    session = _session("left-turn", "agent", seed, view)
    while not (session.risk is not None and session.risk.time >= best_t - 1e-6) and not session.done:
        session.step()
        _draw(session, view)
    _draw(session, view, 0.5)
    out = view.screenshot(DOCS / "screenshot-agent-s1.png")
    _close(session)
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


EMERGENCY_WINDOW = 3.0  # seconds after the emergency fires in which the shot is taken


def _drive_s6(session, view, stop_risk_time: float | None):
    """Drive S6 with the scripted person. Probing (no stop time): until EMERGENCY_WINDOW after the emergency,
    returning (fire time, time and f of the riskiest decision step in the window). Otherwise: until the risk
    of `stop_risk_time` is on screen, drawing every step."""
    person = ScriptedPerson(session)
    fired, best = None, (None, -1.0)
    while not session.done and session.frame.time < session.spec.time_limit - 1e-6:
        if stop_risk_time is not None and session.risk is not None and session.risk.time >= stop_risk_time - 1e-6:
            break
        person.update()
        session.step()
        if fired is None and session.frame.has_event("emergency"):
            fired = session.frame.time
        if view is not None:
            _draw(session, view)
        r = session.risk
        if stop_risk_time is None and fired is not None:
            if r is not None and r.time >= fired and r.f > best[1] and not session.done:
                best = (r.time, r.f)
            if session.frame.time >= fired + EMERGENCY_WINDOW:
                break
    return fired, best


def probe_s6(seed: int):
    probe = _session("highway", "keyboard", seed, None)
    fired, best = _drive_s6(probe, None, None)
    _close(probe)
    return fired, best


def scan_s6(seeds) -> int:
    """The seed whose emergency gives the person's action the highest f (the model's own judgement)."""
    scored = {seed: probe_s6(seed) for seed in seeds}
    best = max(scored, key=lambda sd: scored[sd][1][1])
    print(f"S6: seed {best} (emergency at {scored[best][0]} s, person's f {scored[best][1][1]:.2f})")
    return best


def human_s6(view, seed: int) -> Path:
    """Keyboard driving on S6 by a scripted person, shot at the riskiest decision step of the emergency's first
    EMERGENCY_WINDOW seconds (a first identical run finds it)."""
    fired, (best_t, _) = probe_s6(seed)
    if fired is None or best_t is None:
        raise SystemExit(f"seed {seed}: no emergency fired in scenario 6 before the episode ended; try --seed-s6")
    session = _session("highway", "keyboard", seed, view)
    _drive_s6(session, view, best_t)
    _draw(session, view, 0.5)
    out = view.screenshot(DOCS / "screenshot-human-s6-emergency.png")
    _close(session)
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
            _close(session)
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
    ap.add_argument("--seed-s1", type=int, default=11, help="episode seed of the S1 shots (agent and replay)")
    ap.add_argument("--seed-s6", type=int, default=1, help="episode seed of the S6 shot")
    ap.add_argument(
        "--scan",
        type=int,
        default=0,
        metavar="N",
        help="instead of the seeds above, pick from seeds 0..N-1 (S1: a successful drive with the "
        "highest risk peak; S6: the emergency where the person's action scores the highest f)",
    )
    ap.add_argument(
        "--checkpoint-s6",
        type=Path,
        default=None,
        help="GTR2L checkpoint for the S6 shadow agent (default: gtr2l/pretrained/highway.pt)",
    )
    args = ap.parse_args()
    if args.checkpoint_s6 is not None:
        CHECKPOINTS["highway"] = args.checkpoint_s6
    import torch

    torch.set_num_threads(1)
    from app.desktop import DesktopView

    if args.scan:
        if {"agent-s1", "replay"} & set(args.shots):
            args.seed_s1 = scan_s1(range(args.scan))
        if "human-s6" in args.shots:
            args.seed_s6 = scan_s6(range(args.scan))
    view = DesktopView((1280, 720))
    for shot in args.shots:
        fn = {"agent-s1": agent_s1, "human-s6": human_s6, "replay": replay}[shot]
        print(fn(view, args.seed_s6 if shot == "human-s6" else args.seed_s1))
    view.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
