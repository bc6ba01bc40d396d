"""`main.py` with no arguments (or `main.py app`): a session in the desktop window, or headless.

    python main.py                                   GTR2L agent drives scenario 1 with the live risk overlay
    python main.py --driver keyboard -s highway      you drive scenario 6; the agent shadows you
    python main.py --headless --seconds 60           no window: 60 simulated seconds, as fast as possible, recorded

With no display (DISPLAY unset) the same session is served in the browser view (app/web.py) instead.

The agent is the checkpoint shipped for the scenario (gtr2l/pretrained/<scenario>.pt) unless --checkpoint
is given; where none is shipped the IDM baseline drives and the screen says so (no live risk then). Every
episode is recorded to recordings/ (app/recorder/) unless --no-record.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.session_setup import AppSetup, add_session_arguments, build_session, check_seconds, print_recordings
from gtr2l.errors import UserError

DEFAULT_HEADLESS_SECONDS = 60.0
AUTOMATIC_DRIVERS = ("agent", "idm", "reference")  # those that drive without a person (--headless)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_session_arguments(parser, "Tab / K / G switch in the app")
    parser.add_argument(
        "--headless", action="store_true", help="no window: run --seconds of simulated time as fast as possible"
    )
    parser.add_argument(
        "--seconds",
        type=float,
        default=None,
        help=f"simulated seconds to run (headless default {DEFAULT_HEADLESS_SECONDS:g}; windowed: until you quit)",
    )
    parser.add_argument("--size", default="1280x720", help="window size WIDTHxHEIGHT (default: 1280x720)")
    parser.add_argument("--fps", type=float, default=60.0, help="display frame rate cap (default: 60)")
    parser.add_argument("--screenshot", type=Path, default=None, help="save the window as PNG when the run ends")
    parser.add_argument(
        "--wheel-calibration", type=Path, default=None, help="wheel calibration TOML (main.py calibrate-wheel)"
    )
    parser.add_argument(
        "--can-interface", default=None, help="python-can interface of the CAN rig (default: socketcan)"
    )
    parser.add_argument("--can-channel", default=None, help="CAN channel of the rig (default: can0)")
    parser.add_argument(
        "--dbc", type=Path, default=None, help="DBC file of the CAN rig (default: drivers/wheel_rig.dbc)"
    )


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"bad --size {text!r}; write WIDTHxHEIGHT, e.g. 1280x720") from None
    if w < 640 or h < 480:
        raise UserError(f"--size {text} is too small; the view needs at least 640x480")
    return w, h


def run(args: argparse.Namespace) -> int:
    from gtr2l.scenarios.registry import check_flow, get_spec

    spec = get_spec(args.scenario)
    flow = check_flow(spec, args.flow)
    size = parse_size(args.size)
    check_seconds(args.seconds)
    headless = args.headless
    if not headless:
        from app.desktop import has_display

        if not has_display():
            from app import web_session

            print(
                "no display found (DISPLAY is not set): serving the browser view instead (open the URL below); "
                "run on a desktop session / under xvfb-run for the window, or --headless for no view at all.",
                file=sys.stderr,
            )
            return web_session.run_session(spec, flow, args, AppSetup(args, spec.name))
    if headless and args.driver not in AUTOMATIC_DRIVERS:
        raise UserError(f"--headless runs an agent session; --driver {args.driver} needs the window (drop --headless)")
    setup = AppSetup(args, spec.name)
    if headless:
        return run_headless(spec, flow, args, setup)
    return run_window(spec, flow, args, setup, size)


def run_headless(spec, flow, args, setup) -> int:
    """Agent session without a window: `--seconds` simulated, as fast as the machine goes; one recording per episode."""
    from tqdm import tqdm

    seconds = args.seconds or DEFAULT_HEADLESS_SECONDS
    session = build_session(spec, flow, args, setup, views=(), auto_next=0.0)
    if session.notice:
        print(f"note: {session.notice}", file=sys.stderr)
    episodes = []
    try:
        session.sync_risk = True
        steps = round(seconds / session.backend.dt)  # the bar counts whole simulation steps, not float seconds
        with tqdm(total=steps, unit="step", desc=f"{spec.name} headless ({seconds:g} s)", leave=False) as bar:
            while session.sim_seconds < seconds - 1e-9:
                if session.done:
                    episodes.append(_summary(session))
                    session.restart(next_seed=True)
                session.step()
                bar.update()
        episodes.append(_summary(session))
    finally:
        session.close()
    for e in episodes:
        print(
            f"seed {e['seed']}: {e['outcome'] or 'running'} after {e['time']:.1f} s, "
            f"return {e['return']:+.1f}, cost {e['cost']:.0f}"
        )
    print_recordings(session)
    return 0


def _summary(session) -> dict:
    return {
        "seed": session.seed,
        "outcome": session.episode.outcome,
        "time": session.frame.time,
        "return": session.episode.ret,
        "cost": session.episode.cost,
    }


def run_window(spec, flow, args, setup, size) -> int:
    from app.desktop import DesktopView
    from app.session import AUTO_NEXT_AFTER

    view = DesktopView(size)
    session = build_session(spec, flow, args, setup, views=[view], auto_next=AUTO_NEXT_AFTER)
    try:
        session.run(seconds=args.seconds)
        if args.screenshot is not None:
            print(f"screenshot {view.screenshot(args.screenshot)}")
    finally:
        session.close()
    print_recordings(session)
    return 0
