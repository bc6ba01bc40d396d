"""Human-driver trials: the runner and `main.py trial` (protocols, pseudonyms and counterbalancing: app/protocol.py).

A protocol is a list of blocks, each one scenario with practice seeds (not scored) and measured seeds (scored and
compared with agents on the same seeds, app/trial_report.py), and whether the risk overlay and the shadow
agent's suggestion are shown (a study of unaided driving hides both). The order of the blocks is
counterbalanced across participants by a Latin square row chosen by the participant's index. `trials/
s5-s6-study.toml` is the paper's S5-S6 study and documents every key.

`main.py trial run PROTOCOL --participant P` walks one person through it: an instruction screen per drive, a
countdown, the drive, its outcome, and the next drive once the person presses Space (breaks between blocks), in
the desktop window or (`--web`) the browser view.
Every drive is its own recording under `recordings/trials/<protocol>/<participant>/`, its metadata naming the
protocol, block, drive index, phase (practice / measured) and participant. Resuming needs nothing but those
files: a drive counts as done when its recording holds a finished episode (the recordings index says so), so
after the app was closed, crashed or was killed mid-drive the same command carries on with the first drive not
done; the interrupted drive's partial recording stays on disk (listed as "unfinished") and the drive is redone.

Participants are pseudonyms: `check_pseudonym` refuses anything that looks like an e-mail address or a name
("First Last"), since recordings are shared with others.
"""

from __future__ import annotations

import argparse
import time
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, Callable, TextIO

from app.protocol import (
    FINISHED,
    PRACTICE,
    PRETRAINED,
    Block,
    Drive,
    Protocol,
    check_pseudonym,
    load_protocol,
    participant_index,
    plan,
)
from gtr2l.errors import UserError

if TYPE_CHECKING:
    from app.risk_monitor import RiskMonitor


# -- the runner ------------------------------------------------------------------------------------------------
class _TrialRisk:
    """The RiskMonitor as a drive uses it: the shadow suggestion only where the protocol shows it, and not closed
    by each drive's session (one monitor serves every drive of its scenario)."""

    def __init__(self, monitor, shadow: bool) -> None:
        self.monitor, self.shadow = monitor, shadow

    def submit(self, frame, obs, action, shadow: bool = False) -> None:
        self.monitor.submit(frame, obs, action, shadow and self.shadow)

    def compute(self, frame, obs, action, shadow: bool = False):
        return self.monitor.compute(frame, obs, action, shadow and self.shadow)

    def latest(self):
        return self.monitor.latest()

    def clear(self) -> None:
        self.monitor.clear()

    def close(self) -> None:
        pass


class TrialView:
    """A view as the participant sees it during a drive: the overlay as the protocol says, and only quitting and
    driving input pass (no restart, seed, scenario or driver keys: the protocol decides those)."""

    def __init__(self, view, show_overlay: bool) -> None:
        self.view, self.show_overlay = view, show_overlay
        if hasattr(view, "overlay_hint"):
            view.overlay_hint = False

    def set_map(self, road_map, spec=None) -> None:
        self.view.set_map(road_map, spec)

    def draw(self, frame_prev, frame, alpha, risk, hud) -> None:
        if hasattr(self.view, "overlay_hint"):
            self.view.overlay = self.show_overlay  # O cannot bring it back
        hud = {**hud, "notice": "", "risk_available": self.show_overlay}
        self.view.draw(frame_prev, frame, alpha, risk if self.show_overlay else None, hud)

    def handle_events(self) -> list:
        from app.session import QUIT

        return [e for e in self.view.handle_events() if not isinstance(e, str) or e == QUIT]

    def close(self) -> None:
        pass  # the runner closes the real view after the last drive


# (spec, drive) -> an app driver (drivers/base.py) for that drive
DriverFactory = Callable[..., object]


class TrialRunner:
    """One participant's way through one protocol: which drives are done, and a Session for the next one."""

    def __init__(
        self,
        protocol: Protocol,
        participant: str,
        index: int,
        make_driver: DriverFactory,
        root: str | Path = "recordings",
    ) -> None:
        from app.recordings_index import RecordingsIndex

        self.protocol = protocol
        self.participant = check_pseudonym(participant)
        self.index = index
        self.make_driver = make_driver
        self.root = Path(root)
        self.folder = self.root / "trials" / protocol.name / participant
        self.recordings = RecordingsIndex(self.root)
        self.drives = plan(protocol, index)
        self._monitors: dict[str, RiskMonitor | None] = {}
        self._lock: TextIO | None = None

    def lock(self) -> None:
        """Hold the participant's folder for this process: a second run for the same person would drive the same
        drives twice. The lock goes with the process, however it ends (SIGKILL included)."""
        import fcntl

        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock = open(self.folder / ".lock", "w")
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            self._lock = None
            raise UserError(
                f"{self.participant} is already driving {self.protocol.name} in another window or process;"
                " finish or close that one first"
            ) from None

    def done(self) -> dict[int, dict]:
        """Finished drives by index (their index rows); a recording that does not fit the plan is a UserError."""
        rows = self.recordings.rows(protocol=self.protocol.name, participant=self.participant)
        found: dict[int, dict] = {}
        for row in sorted(rows, key=lambda r: r["path"]):
            if row["outcome"] not in FINISHED or row["drive"] is None or row["phase"] == "agent":
                continue
            i = row["drive"]
            drive = self.drives[i] if i < len(self.drives) else None
            if drive is None or (drive.block.scenario, str(drive.seed), drive.phase) != (
                row["scenario"],
                row["seed"],
                row["phase"],
            ):
                raise UserError(
                    f"{row['path']} (drive {i}) does not match protocol {self.protocol.path.name} for "
                    f"{self.participant} (changed protocol or --index?); run the changed protocol under a "
                    "new name, or use the --index this participant started with"
                )
            found.setdefault(i, row)
        return found

    def remaining(self) -> list[Drive]:
        done = self.done()
        return [d for d in self.drives if d.index not in done]

    def monitor(self, spec, block: Block):
        """The shipped GTR2L agent's RiskMonitor for the scenario (None where none is shipped). It scores and
        records risk even when the overlay is hidden (the participant does not see it; the library and replay do)."""
        if spec.name not in self._monitors:
            path = PRETRAINED / f"{spec.name}.pt"
            monitor: RiskMonitor | None = None
            if path.is_file():
                from app.risk_monitor import RiskMonitor
                from gtr2l.agents import read_checkpoint

                if read_checkpoint(path).get("method") == "gtr2l":
                    monitor = RiskMonitor(path, spec)
            self._monitors[spec.name] = monitor
        monitor = self._monitors[spec.name]
        return None if monitor is None else _TrialRisk(monitor, block.show_overlay and block.show_shadow)

    def session(self, drive: Drive, views=()):
        """A Session for this drive (its recording opens now)."""
        from app.session import Session
        from gtr2l.scenarios.registry import get_spec

        spec = get_spec(drive.block.scenario)
        driver = self.make_driver(spec, drive)
        monitor = self.monitor(spec, drive.block)
        return Session(
            spec, drive.block.flow, drive.seed, driver, views, self._recorder(drive, monitor), monitor, notice=""
        )

    def _recorder(self, drive: Drive, monitor):
        import gtr2l
        from app.recorder import Recorder, checkpoint_sha256, recording_path

        checkpoint = "" if monitor is None else str(monitor.monitor.checkpoint_path)

        def factory(spec, flow, seed, driver_name, road_map):
            metadata = {
                "scenario": spec.name,
                "scenario_version": str(spec.version),
                "flow": str(flow),
                "seed": str(seed),
                "driver": driver_name,
                "participant": self.participant,
                "software_version": gtr2l.__version__,
                "checkpoint": checkpoint,
                "checkpoint_sha256": checkpoint_sha256(checkpoint or None),
                "trial_protocol": self.protocol.name,
                "trial_protocol_file": self.protocol.path.name,
                "trial_block": drive.block.name,
                "trial_block_position": str(drive.block_position),
                "trial_drive": str(drive.index),
                "trial_phase": drive.phase,
                "trial_participant_index": str(self.index),
                "trial_overlay": "shown" if drive.block.show_overlay else "hidden",
                "trial_shadow": "shown" if drive.block.show_overlay and drive.block.show_shadow else "hidden",
            }
            stem = f"{self.participant}-d{drive.index:02d}"
            return Recorder(recording_path(spec.name, stem, seed, self.folder).resolve(), road_map, metadata)

        return factory

    def close(self) -> None:
        for monitor in self._monitors.values():
            if monitor is not None:
                monitor.close()
        if self._lock is not None:
            self._lock.close()
            self._lock = None


def describe(drive: Drive) -> str:
    kind = "practice drive (not scored)" if drive.phase == PRACTICE else "drive"
    return f"{drive.block.name}: {kind} {drive.number} of {drive.of}"


def run_headless(runner: TrialRunner, log=print) -> int:
    """Every remaining drive back to back without a view (synthetic participants); returns the drives driven."""
    remaining = runner.remaining()
    if len(remaining) < len(runner.drives):
        log(f"resuming: {len(runner.drives) - len(remaining)} of {len(runner.drives)} drives already done")
    for drive in remaining:
        session = runner.session(drive)
        try:
            session.sync_risk = True
            while not session.done:
                session.step()
        finally:
            session.close()
        log(
            f"drive {drive.index + 1}/{len(runner.drives)} {describe(drive)}, seed {drive.seed}: "
            f"{session.episode.outcome} after {session.frame.time:.1f} s"
        )
    return len(remaining)


# -- the participant's screens (desktop) ------------------------------------------------------------------------
class TrialScreens:
    """Instruction, countdown, outcome and break screens in the desktop window.

    `auto_advance` (seconds) presses Space by itself: synthetic participants and scripted screenshots. Every
    screen is saved once as `<name>.png` into `screenshot_dir` when one is given.
    """

    def __init__(self, view, auto_advance: float | None = None, screenshot_dir: Path | None = None) -> None:
        self.view, self.auto_advance, self.screenshot_dir = view, auto_advance, screenshot_dir
        self._saved: set[str] = set()

    def save(self, name: str) -> None:
        if self.screenshot_dir is not None and name not in self._saved:
            self._saved.add(name)
            print(f"screenshot {self.view.screenshot(self.screenshot_dir / f'{name}.png')}")

    def _card(self, title: str, lines: list[str], footer: str, colour=None) -> None:
        import pygame

        from app import hud as panels
        from app import theme

        screen, fonts = self.view.screen, self.view.fonts
        w, h = screen.get_size()
        head = fonts.text(title, 30, colour or theme.TEXT, True)
        body = [fonts.text(s, 18, theme.TEXT) for s in lines]
        foot = fonts.text(footer, 17, theme.ACCENT, True)
        bw = min(w - 80, max([head.get_width(), foot.get_width(), *[b.get_width() for b in body]]) + 80)
        bh = 60 + head.get_height() + sum(b.get_height() + 8 for b in body) + foot.get_height() + 30
        r = pygame.Rect(0, 0, bw, bh)
        r.center = (w // 2, h // 2)
        panels.card(screen, r)
        pygame.draw.rect(screen, colour or theme.ACCENT, (r.x, r.y + 12, 5, r.h - 24), border_radius=2)
        y = r.y + 28
        screen.blit(head, head.get_rect(midtop=(r.centerx, y)))
        y += head.get_height() + 18
        for b in body:
            screen.blit(b, (r.x + 40, y))
            y += b.get_height() + 8
        screen.blit(foot, foot.get_rect(midtop=(r.centerx, y + 14)))

    def wait(
        self,
        name: str,
        title: str,
        lines: list[str],
        footer: str = "Press Space when you are ready",
        colour=None,
        min_seconds: float = 0.0,
        background=None,
    ) -> bool:
        """Show a card until Space / Enter (after `min_seconds`); False when the participant quits (Esc / Q)."""
        import pygame

        from app import theme

        began = time.monotonic()
        while True:
            left = min_seconds - (time.monotonic() - began)
            if background is not None:
                background()
            else:
                self.view.screen.fill(theme.BACKGROUND)
            self._card(title, lines, footer if left <= 0 else f"{footer} (in {left:.0f} s)", colour)
            if self.view.window:
                pygame.display.flip()
            self.save(name)
            for ev in pygame.event.get():
                if ev.type == pygame.QUIT or (ev.type == pygame.KEYDOWN and ev.key in (pygame.K_ESCAPE, pygame.K_q)):
                    return False
                if ev.type == pygame.KEYDOWN and ev.key in (pygame.K_SPACE, pygame.K_RETURN) and left <= 0:
                    return True
            if self.auto_advance is not None and time.monotonic() - began >= max(self.auto_advance, min_seconds):
                return True
            time.sleep(1 / 30)

    def countdown(self, session, view: TrialView, seconds: int) -> bool:
        """Count down over the drive's first frame (the simulation waits); False when the participant quits."""
        import pygame

        from app import theme

        for k in range(seconds, 0, -1):
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                view.view.render(session.frame, session.frame, 1.0, None, {**session.hud(), "notice": ""})
                digit = self.view.fonts.text(str(k), 120, theme.ACCENT, True)
                self.view.screen.blit(digit, digit.get_rect(center=(self.view.size[0] // 2, self.view.size[1] // 3)))
                if self.view.window:
                    pygame.display.flip()
                self.save("countdown")
                for ev in pygame.event.get():
                    if ev.type == pygame.QUIT or (
                        ev.type == pygame.KEYDOWN and ev.key in (pygame.K_ESCAPE, pygame.K_q)
                    ):
                        return False
                time.sleep(1 / 30)
        return True


OUTCOME_TEXT = {"goal": "Goal reached", "collision": "Collision", "time limit": "Time is up"}


class WebTrialScreens:
    """The same screens in the browser view: the text in a Trial panel with a Ready button; the page's session
    controls (scenario, seed, driver, restart, pause) and the risk panel are taken away. Ctrl+C stops (as Esc
    does in the window)."""

    READY = "trial:ready"

    def __init__(self, view, auto_advance: float | None = None, show_risk: bool = False) -> None:
        import viser

        self.view, self.auto_advance = view, auto_advance
        with view.server.gui.add_folder("Trial", order=-1):
            self.text = view.server.gui.add_markdown("")
            self.ready = view.server.gui.add_button("Ready", icon=viser.Icon.PLAYER_PLAY)
        self.ready.on_click(lambda _event: view.post(self.READY))
        for control in (view.scenario, view.seed, view.driver, view.pause, view.restart, view.next_seed):
            control.visible = False
        for control in (view.overlay, view.risk_text, view.plot):
            control.visible = show_risk

    def save(self, name: str) -> None:
        pass

    def wait(
        self,
        name: str,
        title: str,
        lines: list[str],
        footer: str = "Press Ready when you are ready",
        colour=None,
        min_seconds: float = 0.0,
        background=None,
    ) -> bool:
        began = time.monotonic()
        self.ready.visible = True
        while True:
            left = min_seconds - (time.monotonic() - began)
            note = f"_{footer.replace('Space', 'Ready')}_" + (f" (in {left:.0f} s)" if left > 0 else "")
            self.text.content = f"### {title}\n\n" + "\n\n".join(s for s in lines if s) + f"\n\n{note}"
            ready = any(item == self.READY for item in self.view.handle_events())
            auto = self.auto_advance is not None and time.monotonic() - began >= max(self.auto_advance, min_seconds)
            if (ready and left <= 0) or auto:
                self.ready.visible = False
                return True
            time.sleep(0.1)

    def countdown(self, session, view: TrialView, seconds: int) -> bool:
        for k in range(seconds, 0, -1):
            self.text.content = f"## {k}"
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                view.draw(session.frame, session.frame, 1.0, None, session.hud())
                time.sleep(1 / 30)
        self.text.content = "### Drive"
        return True


def run_window(
    runner: TrialRunner,
    view,
    auto_advance: float | None = None,
    screenshot_dir: Path | None = None,
    drive_shot_at: float = 5.0,
    screens=None,
) -> int:
    """Walk the participant through every remaining drive in the desktop window (or, with WebTrialScreens, the
    browser view); returns the drives finished.

    Esc / Q or closing the window stops the protocol: the finished drives stay done, an interrupted drive is
    redone next time.
    """
    from app import theme

    screens = screens or TrialScreens(view, auto_advance, screenshot_dir)
    protocol, remaining = runner.protocol, runner.remaining()
    if not remaining:
        screens.wait("done", "All drives are done", ["Nothing left to drive in this protocol."], "Press Space to close")
        return 0
    intro = [s for s in protocol.intro.splitlines() if s.strip()]
    if len(remaining) < len(runner.drives):
        intro = [
            f"Welcome back: {len(runner.drives) - len(remaining)} of {len(runner.drives)} drives are done.",
            "We carry on where you stopped.",
        ]
    if not screens.wait("welcome", protocol.title, intro):
        return 0
    finished, last_block = 0, remaining[0].block_position
    for drive in remaining:
        if drive.block_position != last_block and protocol.break_seconds > 0:
            if not screens.wait(
                "break",
                "Time for a break",
                ["Stretch, relax, and continue when you are ready."],
                min_seconds=protocol.break_seconds,
            ):
                return finished
        last_block = drive.block_position
        lines = [s for s in drive.block.instructions.splitlines() if s.strip()]
        lines += [
            "",
            "This is a practice drive: it is not scored." if drive.phase == PRACTICE else "This drive is scored.",
            "You can stop at any time (Esc) and continue later.",
        ]
        if not screens.wait("instructions", describe(drive), lines):
            return finished
        shown = TrialView(view, drive.block.show_overlay)
        session = runner.session(drive, [shown])
        try:
            if not screens.countdown(session, shown, protocol.countdown):
                return finished

            def on_frame(s) -> None:
                if s.frame.time >= drive_shot_at:
                    screens.save("drive")
                if s.done:
                    s.quit = True

            session.run(on_frame=on_frame)
            outcome = session.episode.outcome
            frame = session.frame
            last_hud = {**session.hud(), "notice": "", "outcome": "", "risk_available": False}
        finally:
            session.close()
        if not outcome:
            return finished  # stopped mid-drive: redone next time
        finished += 1

        def background() -> None:  # the desktop's outcome card lies over the drive's last frame
            view.render(frame, frame, 1.0, None, last_hud)

        colour = {"goal": theme.OK, "collision": theme.DANGER}.get(outcome, theme.WARN)
        left = len(runner.drives) - drive.index - 1
        if not screens.wait(
            "outcome",
            OUTCOME_TEXT.get(outcome, outcome),
            [
                f"{describe(drive)}: {outcome} after {frame.time:.0f} s",
                f"{left} drive(s) to go." if left else "That was the last drive. Thank you!",
            ],
            "Press Space for the next drive" if left else "Press Space to finish",
            colour,
            background=background if hasattr(view, "render") else None,
        ):
            return finished
    return finished


# -- main.py trial -----------------------------------------------------------------------------------------------
def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", required=True, metavar="{run,report}")
    r = sub.add_parser("run", help="walk one participant through a protocol (resumes where they stopped)")
    r.add_argument("protocol", help="protocol TOML (e.g. trials/s5-s6-study.toml, or its name)")
    r.add_argument("--participant", required=True, help="pseudonym such as P07 (never a real name or e-mail)")
    r.add_argument(
        "--index",
        type=int,
        default=None,
        help="participant index for counterbalancing (default: the number in the pseudonym)",
    )
    r.add_argument(
        "--synthetic",
        choices=("careful", "reckless"),
        default=None,
        help="a scripted participant drives instead of a person (tests, demos)",
    )
    r.add_argument("--headless", action="store_true", help="no window, drives back to back (needs --synthetic)")
    r.add_argument("--web", action="store_true", help="in the browser view instead of the window (--host, --port)")
    r.add_argument("--host", default="127.0.0.1", help="--web: address to bind (0.0.0.0 exposes it on purpose)")
    r.add_argument("--port", type=int, default=8080, help="--web: port (the next free one if taken)")
    r.add_argument(
        "--recordings", type=Path, default=Path("recordings"), help="recordings folder (default: recordings)"
    )
    r.add_argument("--size", default="1280x720", help="window size WIDTHxHEIGHT")
    r.add_argument("--fps", type=float, default=60.0, help="display frame rate cap")
    r.add_argument(
        "--auto-advance",
        type=float,
        default=None,
        metavar="S",
        help="screens continue by themselves after S seconds (default: 1.5 with --synthetic, else never)",
    )
    r.add_argument("--screenshot-dir", type=Path, default=None, help="save each kind of screen once as PNG here")
    r.add_argument("--wheel-calibration", type=Path, default=None, help="device wheel: calibration TOML")
    r.add_argument("--can-interface", default=None, help="device can: python-can interface")
    r.add_argument("--can-channel", default=None, help="device can: channel")
    r.add_argument("--dbc", type=Path, default=None, help="device can: DBC file")
    from app import trial_report

    trial_report.add_arguments(sub.add_parser("report", help="score the measured drives and compare with agents"))


def driver_factory(args, protocol: Protocol, participant: str) -> DriverFactory:
    """The drive's driver: the protocol's device, or the scripted participant."""

    def make(spec, drive: Drive):
        if args.synthetic:
            from app.synthetic_participants import SyntheticParticipant

            return SyntheticParticipant(spec, args.synthetic, seed=zlib.crc32(f"{participant}-{drive.seed}".encode()))
        from drivers import make_driver

        options = {
            "wheel": {"calibration": args.wheel_calibration},
            "can": {"interface": args.can_interface, "channel": args.can_channel, "dbc": args.dbc},
        }
        return make_driver(protocol.device, spec, **options.get(protocol.device, {}))

    return make


def run(args: argparse.Namespace) -> int:
    if args.action == "report":
        from app import trial_report

        return trial_report.run(args)
    protocol = load_protocol(args.protocol)
    participant = check_pseudonym(args.participant)
    index = participant_index(participant, args.index)
    if args.headless and not args.synthetic:
        raise UserError("--headless drives without a person; add --synthetic careful|reckless, or drop --headless")
    if not (args.headless or args.web):
        from app.desktop import has_display

        if not has_display():
            raise UserError(
                "no display for the trial window; run it on the lab's desktop session (or under "
                "xvfb-run), --web for the browser view, or --headless --synthetic for a scripted participant"
            )
    runner = TrialRunner(protocol, participant, index, driver_factory(args, protocol, participant), args.recordings)
    try:
        runner.lock()
        auto = args.auto_advance if args.auto_advance is not None else (1.5 if args.synthetic else None)
        if args.headless:
            run_headless(runner, log=lambda s: print(s, flush=True))
        elif args.web:
            from app.web import WebView

            try:
                web = WebView(host=args.host, port=args.port, title=f"GTR2L trial - {protocol.title}")
            except OSError as err:
                raise UserError(f"cannot serve the trial on {args.host}:{args.port} ({err}); pick another --port")
            print(f"trial in the browser: open {web.url} - Ctrl+C stops (finished drives are kept)", flush=True)
            try:
                show = any(b.show_overlay for b in protocol.blocks)
                run_window(runner, web, screens=WebTrialScreens(web, auto, show_risk=show))
            finally:
                web.close()
        else:
            from app.cli import parse_size
            from app.desktop import DesktopView

            view = DesktopView(parse_size(args.size), title=f"GTR2L trial - {protocol.title}")
            try:
                run_window(runner, view, auto_advance=auto, screenshot_dir=args.screenshot_dir)
            finally:
                view.close()
        left = len(runner.remaining())
    finally:
        runner.close()
    print(
        f"{participant}: {len(runner.drives) - left} of {len(runner.drives)} drives done"
        + ("; run the same command to continue" if left else "")
        + f" ({runner.folder})"
    )
    return 0
