"""How a live session is set up, shared by every front end: window and headless (app/cli.py), browser
(app/web_session.py).

A module of its own so that no front end imports another for it (app/cli.py hands its session to the browser
when there is no display): the options they share, `AppSetup` (drivers, RiskMonitor, recorder and on-screen
notices as scenario or driver change), `build_session`, and the `--seconds` check and "recorded ..." lines.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gtr2l.errors import UserError

PRETRAINED = Path(__file__).resolve().parent.parent / "gtr2l" / "pretrained"
BRIEF_TRAINING_STEPS = 100_000  # below this many environment steps the screen calls the agent "briefly trained"
DRIVER_CYCLE = ("agent", "keyboard", "wheel", "idm", "reference")  # Tab order in the app


def add_session_arguments(parser: argparse.ArgumentParser, switch_hint: str) -> None:
    """The options every front end of a live session shares (window, headless, browser)."""
    parser.add_argument(
        "-s", "--scenario", default="left-turn", help="scenario name or gymnasium id (default: left-turn)"
    )
    parser.add_argument("--flow", default=None, help="traffic flow option of the scenario (default: its first)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed; N / restart moves to the next (default: 0)")
    parser.add_argument(
        "--driver",
        default="agent",
        choices=("agent", "keyboard", "wheel", "can", "idm", "reference"),
        help=f"who drives first (default: agent); {switch_hint}",
    )
    parser.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="agent checkpoint for the first scenario (default: gtr2l/pretrained/<scenario>.pt)",
    )
    parser.add_argument("--no-record", action="store_true", help="do not write recordings/*.mcap")
    parser.add_argument("--participant", default="", help="participant pseudonym stored in the recording's metadata")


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
                raise UserError(
                    f"checkpoint {self.args.checkpoint} does not exist; train one with `main.py train` "
                    f"or leave out --checkpoint to use the shipped agent"
                )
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
        from gtr2l.training.pretrained import shipped_evaluation, shipped_evaluation_version, target_shortfall

        trained_on = read_checkpoint(path).get("scenario_version") or 1
        evaluation = shipped_evaluation(path)
        measured_now = evaluation is not None and shipped_evaluation_version(path, trained_on) == spec.version
        if trained_on < spec.version and not measured_now:
            return (
                f"agent trained on an earlier version of {spec.name} (v{trained_on}, now v{spec.version}): "
                "expect mistakes"
            )
        if evaluation is not None:  # a shipped agent: judged by its held-out evaluation against its target
            shortfall = target_shortfall(spec, evaluation)
            return f"agent below its target ({shortfall} on held-out seeds): expect mistakes" if shortfall else ""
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


def build_session(spec, flow, args, setup, views, auto_next):
    """The Session every front end runs (window, headless, browser) from the parsed app options."""
    from app.session import Session

    driver = setup.make_driver(args.driver, spec)
    monitor = setup.make_risk_monitor(spec)
    session = Session(
        spec,
        flow,
        args.seed,
        driver,
        views,
        setup.recorder,
        monitor,
        setup=setup,
        auto_next=auto_next,
        notice=setup.notice(spec, driver),
        fps=args.fps,
    )
    session.driver_choice = args.driver  # the agent may have fallen back to IDM; switching scenario retries it
    return session


def check_seconds(seconds: float | None) -> None:
    """`--seconds` of every front end: None (no limit) or a positive number of simulated seconds."""
    if seconds is not None and seconds <= 0:
        raise UserError(f"--seconds must be positive, got {seconds:g}")


def print_recordings(session) -> None:
    """One `recorded PATH` line per recording the session wrote (none with --no-record)."""
    for path in session.recording_paths:
        if path:
            print(f"recorded {path}")
