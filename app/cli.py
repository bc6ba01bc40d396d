"""`main.py` with no arguments (or `main.py app`): a session in the desktop window, or headless.

    python main.py                                   GTR2L agent drives scenario 1 with the live risk overlay
    python main.py --driver keyboard -s highway      you drive scenario 6; the agent shadows you
    python main.py --headless --seconds 60           no window: 60 simulated seconds, as fast as possible, recorded

With no display (DISPLAY unset) the same session is served in the browser view (app/web.py) instead.

The agent is the checkpoint shipped for the scenario (gtr2l/pretrained/<scenario>.pt) unless --checkpoint
is given; where none is shipped the IDM baseline drives and the screen says so (no live risk then). Every
episode is recorded to recordings/ (app/recorder.py) unless --no-record.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from gtr2l.errors import UserError

PRETRAINED = Path(__file__).resolve().parent.parent / "gtr2l" / "pretrained"
BRIEF_TRAINING_STEPS = 100_000  # below this many environment steps the screen calls the agent "briefly trained"
DEFAULT_HEADLESS_SECONDS = 60.0
DRIVER_CYCLE = ("agent", "keyboard", "wheel", "idm", "reference")  # Tab order in the app
AUTOMATIC_DRIVERS = ("agent", "idm", "reference")  # those that drive without a person (--headless)


def add_session_arguments(parser: argparse.ArgumentParser, switch_hint: str) -> None:
    """The options every front end of a live session shares (window, headless, browser)."""
    parser.add_argument("-s", "--scenario", default="left-turn", help="scenario name or gymnasium id (default: left-turn)")
    parser.add_argument("--flow", default=None, help="traffic flow option of the scenario (default: its first)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed; N / restart moves to the next (default: 0)")
    parser.add_argument("--driver", default="agent", choices=("agent", "keyboard", "wheel", "can", "idm", "reference"),
                        help=f"who drives first (default: agent); {switch_hint}")
    parser.add_argument("--checkpoint", type=Path, default=None,
                        help="agent checkpoint for the first scenario (default: gtr2l/pretrained/<scenario>.pt)")
    parser.add_argument("--no-record", action="store_true", help="do not write recordings/*.mcap")
    parser.add_argument("--participant", default="", help="participant pseudonym stored in the recording's metadata")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_session_arguments(parser, "Tab / K / G switch in the app")
    parser.add_argument("--headless", action="store_true", help="no window: run --seconds of simulated time as fast as possible")
    parser.add_argument("--seconds", type=float, default=None,
                        help=f"simulated seconds to run (headless default {DEFAULT_HEADLESS_SECONDS:g}; windowed: until you quit)")
    parser.add_argument("--size", default="1280x720", help="window size WIDTHxHEIGHT (default: 1280x720)")
    parser.add_argument("--fps", type=float, default=60.0, help="display frame rate cap (default: 60)")
    parser.add_argument("--screenshot", type=Path, default=None, help="save the window as PNG when the run ends")
    parser.add_argument("--wheel-calibration", type=Path, default=None, help="wheel calibration TOML (main.py calibrate-wheel)")
    parser.add_argument("--can-interface", default=None, help="python-can interface of the CAN rig (default: socketcan)")
    parser.add_argument("--can-channel", default=None, help="CAN channel of the rig (default: can0)")
    parser.add_argument("--dbc", type=Path, default=None, help="DBC file of the CAN rig (default: drivers/wheel_rig.dbc)")


def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"bad --size {text!r}; write WIDTHxHEIGHT, e.g. 1280x720") from None
    if w < 640 or h < 480:
        raise UserError(f"--size {text} is too small; the view needs at least 640x480")
    return w, h


class AppSetup:
    """What the session builds when scenario or driver change: drivers, RiskMonitor, recorder, notices."""

    driver_names = DRIVER_CYCLE

    def __init__(self, args: argparse.Namespace, first_scenario: str):
        self.args = args
        self.first_scenario = first_scenario
        self._fallback: dict[str, str] = {}  # scenario -> why the agent could not be loaded

    # -- checkpoints -------------------------------------------------------------------------------------
    def checkpoint(self, spec) -> Path | None:
        if self.args.checkpoint is not None and spec.name == self.first_scenario:
            if not self.args.checkpoint.is_file():
                raise UserError(f"checkpoint {self.args.checkpoint} does not exist; train one with `main.py train` "
                                f"or leave out --checkpoint to use the shipped agent")
            return self.args.checkpoint
        path = PRETRAINED / f"{spec.name}.pt"
        return path if path.is_file() else None

    def training_steps(self, path: Path) -> int | None:
        from gtr2l.agents import read_checkpoint

        extra = read_checkpoint(path).get("extra", {})
        steps = extra.get("total_steps")
        return None if steps is None else int(steps)

    # -- SessionSetup ----------------------------------------------------------------------------------------
    def make_driver(self, name: str, spec):
        from drivers import make_driver

        a = self.args
        if name == "agent":
            path = self.checkpoint(spec)
            if path is None:
                self._fallback[spec.name] = f"no trained agent shipped for {spec.name} yet"
                return make_driver("idm", spec)
            self._fallback.pop(spec.name, None)
            return make_driver("agent", spec, checkpoint=path)
        if name == "wheel":
            return make_driver("wheel", spec, calibration=a.wheel_calibration)
        if name == "can":
            return make_driver("can", spec, interface=a.can_interface, channel=a.can_channel, dbc=a.dbc)
        return make_driver(name, spec)

    def make_risk_monitor(self, spec):
        from app.risk_monitor import RiskMonitor

        path = self.checkpoint(spec)
        if path is None:
            return None
        from gtr2l.agents import read_checkpoint

        if read_checkpoint(path).get("method") != "gtr2l":
            return None  # a baseline checkpoint: no world model to draw risk from
        return RiskMonitor(path, spec)

    def notice(self, spec, driver) -> str:
        if spec.name in self._fallback and driver.name == "idm":
            return f"{self._fallback[spec.name]}: the IDM baseline drives, no live risk"
        path = self.checkpoint(spec)
        if path is None:
            return "no trained agent for this scenario: no live risk or shadow" if driver.human else ""
        from gtr2l.agents import read_checkpoint

        trained_on = read_checkpoint(path).get("scenario_version") or 1
        if trained_on < spec.version:
            return (f"agent trained on an earlier version of {spec.name} (v{trained_on}, now v{spec.version}): "
                    "expect mistakes")
        steps = self.training_steps(path)
        if steps is not None and steps < BRIEF_TRAINING_STEPS:
            return f"agent only briefly trained ({steps:,} env steps): expect mistakes"
        return ""

    def resolve_scenario(self, key: str):
        from gtr2l.scenarios.registry import SCENARIOS, get_spec

        if key.isdigit():
            for spec in SCENARIOS.values():
                if spec.paper_index == int(key):
                    return spec
        return get_spec(key)

    # -- recording --------------------------------------------------------------------------------------------
    def recorder(self, spec, flow, seed, driver_name, road_map):
        if self.args.no_record:
            return None
        import gtr2l
        from app.recorder import Recorder, checkpoint_sha256, recording_path

        path = self.checkpoint(spec)
        metadata = {
            "scenario": spec.name,
            "flow": str(flow),
            "seed": str(seed),
            "driver": driver_name,
            "participant": self.args.participant,
            "software_version": gtr2l.__version__,
            "checkpoint": "" if path is None else str(path),
            "checkpoint_sha256": checkpoint_sha256(path),
        }
        return Recorder(recording_path(spec.name, driver_name, seed).resolve(), road_map, metadata)


def run(args: argparse.Namespace) -> int:
    from gtr2l.scenarios.registry import check_flow, get_spec

    spec = get_spec(args.scenario)
    flow = check_flow(spec, args.flow)
    size = parse_size(args.size)
    if args.seconds is not None and args.seconds <= 0:
        raise UserError(f"--seconds must be positive, got {args.seconds:g}")
    headless = args.headless
    if not headless:
        from app.desktop import has_display

        if not has_display():
            from app import web

            print("no display found (DISPLAY is not set): serving the browser view instead (open the URL below); "
                  "run on a desktop session / under xvfb-run for the window, or --headless for no view at all.",
                  file=sys.stderr)
            return web.run_session(spec, flow, args, AppSetup(args, spec.name))
    if headless and args.driver not in AUTOMATIC_DRIVERS:
        raise UserError(f"--headless runs an agent session; --driver {args.driver} needs the window (drop --headless)")
    setup = AppSetup(args, spec.name)
    if headless:
        return run_headless(spec, flow, args, setup)
    return run_window(spec, flow, args, setup, size)


def build_session(spec, flow, args, setup, views, auto_next):
    """The Session every front end runs (window, headless, browser) from the parsed app options."""
    from app.session import Session

    driver = setup.make_driver(args.driver, spec)
    monitor = setup.make_risk_monitor(spec)
    session = Session(spec, flow, args.seed, driver, views, setup.recorder, monitor, setup=setup,
                      auto_next=auto_next, notice=setup.notice(spec, driver), fps=args.fps)
    session.driver_choice = args.driver  # the agent may have fallen back to IDM; switching scenario retries it
    return session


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
        print(f"seed {e['seed']}: {e['outcome'] or 'running'} after {e['time']:.1f} s, "
              f"return {e['return']:+.1f}, cost {e['cost']:.0f}")
    paths = [p for p in session.recording_paths if p]
    for p in paths:
        print(f"recorded {p}")
    return 0


def _summary(session) -> dict:
    return {"seed": session.seed, "outcome": session.episode.outcome, "time": session.frame.time,
            "return": session.episode.ret, "cost": session.episode.cost}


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
    for p in session.recording_paths:
        if p:
            print(f"recorded {p}")
    return 0
