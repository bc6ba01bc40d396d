"""Regenerate the README screenshots in docs/ (run under Xvfb for a real window):

    xvfb-run -a -s "-screen 0 1280x720x24" .venv/bin/python docs/make_screenshots.py [agent-s1] [human-s6] [replay]

agent-s1   the shipped GTR2L agent drives scenario 1 with the live risk overlay; the shot is taken at the
           episode's riskiest moment (found by a first, identical run: same seed, deterministic agent).
human-s6   a scripted keyboard driver (injected key events, like a person holding the throttle) on scenario 6;
           the shot is taken shortly after the emergency fires, with the shadow agent's suggestion.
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


def human_s6(view, seed: int, after: float = 1.5) -> Path:
    """Keyboard driving on S6 (throttle held, one lane change), shot `after` seconds into the emergency."""
    import pygame

    session = _session("highway", "keyboard", seed, view)
    key = lambda kind, k: session.handle(pygame.event.Event(kind, key=k, mod=0, unicode=""))  # noqa: E731
    key(pygame.KEYDOWN, pygame.K_UP)
    fired = None
    while not session.done and session.frame.time < session.spec.time_limit:
        t = session.frame.time
        if fired is None and t >= 4.0 and session.driver.pedal.value > 0.5:
            key(pygame.KEYUP, pygame.K_UP)  # ease off: cruise on the pedal's spring-back
        session.step()
        if fired is None and session.frame.has_event("emergency"):
            fired = session.frame.time
        _draw(session, view)
        if fired is not None and session.frame.time >= fired + after:
            break
    _draw(session, view, 0.5)
    out = view.screenshot(DOCS / "screenshot-human-s6-emergency.png")
    session.close()
    return out


def replay(view, seed: int) -> Path:
    """Record a short S1 agent session, then replay it through the view with the timeline, paused mid-way."""
    from app import replay as rp

    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        os.chdir(tmp)
        try:
            session = _session("left-turn", "agent", seed, None, record=True)
            while not session.done and session.frame.time < 20.0:
                session.step()
            session.close()
            path = Path(tmp) / session.recording_paths[0]
            out = rp.screenshot(path, view, DOCS / "screenshot-replay.png")
        finally:
            os.chdir(cwd)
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
