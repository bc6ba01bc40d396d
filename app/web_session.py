"""`main.py web`: a live session served in the browser view (app/web.py) until Ctrl+C.

A module of its own, above the view: the view draws sessions and replays (the recordings library opens it too),
while this command builds a session (app/session_setup.py), and with it a recorder.
"""

from __future__ import annotations

from app.session import AUTO_NEXT_AFTER
from app.session_setup import AppSetup, add_session_arguments, build_session, check_seconds, print_recordings
from app.web import DEFAULT_HOST, DEFAULT_PORT, WebView, listens_everywhere
from gtr2l.errors import UserError
from gtr2l.scenarios.registry import SCENARIOS, check_flow, get_spec


def add_arguments(parser) -> None:
    add_session_arguments(parser, "the page's driver menu / K / G switch")
    parser.add_argument("--seconds", type=float, default=None, help="stop after this many simulated seconds")
    parser.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default 127.0.0.1, this machine only; 0.0.0.0 exposes the page "
        "to the network on purpose)",
    )
    parser.add_argument(
        "--port", type=int, default=DEFAULT_PORT, help=f"port (default {DEFAULT_PORT}; the next free one if taken)"
    )
    parser.add_argument("--fps", type=float, default=30.0, help="scene updates per second sent to the page")
    # the device options of `main.py app` (a wheel or CAN rig plugged into this machine), at their defaults
    parser.set_defaults(wheel_calibration=None, can_interface=None, can_channel=None, dbc=None)


def run(args) -> int:
    spec = get_spec(args.scenario)
    flow = check_flow(spec, args.flow)
    check_seconds(args.seconds)
    if not 0 <= args.port <= 65535:
        raise UserError(f"--port {args.port} is not a TCP port (0-65535; 0 picks a free one)")
    return run_session(spec, flow, args, AppSetup(args, spec.name), host=args.host, port=args.port)


def run_session(spec, flow, args, setup, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT) -> int:
    """A live session (app/session_setup.py: drivers, RiskMonitor, recorder) shown in the browser until Ctrl+C."""
    try:
        view = WebView(
            host=host,
            port=port,
            scenarios=list(SCENARIOS),
            drivers=list(setup.driver_names),
            max_fps=getattr(args, "fps", 30.0),
        )
    except OSError as err:
        raise UserError(f"cannot serve the browser view on {host}:{port} ({err}); pick another --host/--port") from None
    print(
        f"browser view: open {view.url}"
        + (" (listening on all interfaces)" if listens_everywhere(host) else "")
        + " - Ctrl+C stops the session",
        flush=True,
    )
    session = build_session(spec, flow, args, setup, views=[view], auto_next=AUTO_NEXT_AFTER)
    try:
        session.run(seconds=args.seconds)
    finally:
        session.close()  # also stops the server
    print_recordings(session)
    return 0
