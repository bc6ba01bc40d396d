"""The browser view (viser): the same Frames, Risk and HUD as the desktop view, drawn in 3-D in a web page.

`WebView` implements the session's View protocol (app/session.py): `set_map(road_map, spec)` builds the static
road network once per map (lanes, sidewalks and crossings as merged meshes, junction polygons, lane markings,
the ego's route, the goal, one line per stop line so its colour can follow its light); `draw(frame_prev,
frame, alpha, risk, hud)` moves the scene; `handle_events()` returns command strings and keyboard events.

Design rules, each for a reason:
- Stable handles. Each road user, traffic light and the ego is one oriented box created when it first
  appears, moved in place (position / wxyz, colour only when it changes) and removed when it leaves; nothing is
  re-created per frame (benchmarks/web_view.py measures the difference). Updates go out at most `max_fps`
  times a second; the HUD text at `TEXT_HZ` and the f plot at `PLOT_HZ`.
- Threads. viser runs GUI callbacks on its own threads. They only put command strings (and keyboard events)
  on a queue that the session thread drains in `handle_events()`, and set view-only state (camera mode,
  overlay switch) under `_lock`. No callback touches the session, its backend or its recorder.
- Clients come and go. Closing the tab only ends that client's connection: its held keys are released
  (KEYUP events), and the session, its recording and the other clients carry on.
- Keyboard driving from the page: see app/web_keyboard.py (viser has no key-up events; a small script sends
  the held keys through a per-client text field). Single-key commands use viser's hotkeys.
- Bound to 127.0.0.1 unless `host` says otherwise (`main.py web --host 0.0.0.0` exposes it deliberately).
"""

from __future__ import annotations

import ipaddress
import math
import queue
import socket
import threading
import time
import warnings
from typing import TYPE_CHECKING, Any, Callable, Sequence

import numpy as np
import viser
from viser import uplot

from app import hud as hud_panels
from app import session as cmd
from app import theme
from app.viser_internals import run_in_every_page
from app.web_geometry import (
    dashes,
    densify,
    grid,
    heading_wxyz,
    interpolated_poses,
    lane_borders,
    merge,
    polygon,
    ribbon,
    segments,
)
from app.web_keyboard import KEYS_LABEL, KeyBridge, page_script
from gtr2l.scenarios.frame import PEDESTRIAN, Frame, RoadMap

if TYPE_CHECKING:
    from viser._messages import HotkeyKey

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8080
CAMERAS = ("chase", "top", "free")
SPEEDS = ("0.25", "0.5", "1", "2", "4", "8")
SPEED = "speed:"  # + a factor: replay speed
SEEK_FRACTION = "seek-to-fraction:"  # + 0..1: replay seek (the desktop view's command)
NEXT_MOMENT, PREVIOUS_MOMENT = "moment:next", "moment:previous"  # replay: jump between key moments (app/replay.py)
OPEN = "open:"  # + a path relative to the library's folder: replay that recording
LIBRARY_ROWS = 40  # recordings shown in the library's table (the menu lists them all)
TEXT_HZ = 5.0
PLOT_HZ = 4.0
PLOT_WINDOW = 40.0  # seconds of f shown
VEHICLE_HEIGHT = 1.5
PEDESTRIAN_HEIGHT = 1.8
LIGHT_HEIGHT = 4.0

# z layers (metres) so flat road parts never z-fight
Z_GROUND, Z_AREA, Z_LANE, Z_SIDEWALK, Z_CROSSING, Z_MARK, Z_ROUTE, Z_STOP, Z_BAND, Z_PATH = (
    -0.2,
    0.0,
    0.03,
    0.06,
    0.09,
    0.12,
    0.15,
    0.18,
    0.21,
    0.24,
)
PIECE = 5.0  # metres: the longest piece of road mesh or line sent (see web_geometry.densify)
CAMERA_NEAR, CAMERA_FAR = 0.5, 5000.0  # a near plane well off zero keeps the depth precision the layers need


def listens_everywhere(host: str) -> bool:
    """True for the wildcard addresses (all interfaces), which a browser cannot open as such."""
    if not host:
        return True
    try:
        return ipaddress.ip_address(host).is_unspecified
    except ValueError:
        return False


class WebView:
    """A viser server showing one session or replay in the browser (see the module docstring)."""

    def __init__(
        self,
        *,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        scenarios: Sequence[str] = (),
        drivers: Sequence[str] = (),
        max_fps: float = 30.0,
        title: str = "GTR2L Driving Lab",
    ):
        self.replay = False  # set by app.replay.play (the desktop view's switch); this view follows hud['timeline']
        self.max_fps = max_fps
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._lock = threading.Lock()  # guards the view-only state below that viser's threads write
        self._camera = "chase"
        self._overlay = True
        self._reframe = True  # the top camera must be placed again (new map or mode)
        self._bridges: dict[int, KeyBridge] = {}  # client id -> its keyboard
        self.key_fields: dict[int, Any] = {}  # client id -> its bridge text field
        self._gone: set[int] = set()  # clients that left before their connect callback finished
        _check_bindable(host)
        # A tab closing while a frame is being sent is normal here; viser warns for each message it then drops.
        warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning)
        self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        self.host, self.port = host, self.server.get_port()
        self.server.gui.configure_theme(
            dark_mode=True, control_width="large", show_share_button=False, brand_color=theme.ACCENT
        )
        self.server.scene.set_up_direction("+z")
        self.server.initial_camera.near, self.server.initial_camera.far = CAMERA_NEAR, CAMERA_FAR
        # Plain lights instead of viser's HDR environment map: a software-rendered page (no GPU) needs many
        # seconds to prefilter the HDR and shows a black scene until then; shadows cost frame rate for nothing.
        self.server.scene.configure_environment_map(None)
        self.server.scene.configure_default_lights(enabled=True, cast_shadow=False)
        self.server.scene.add_light_ambient("/lights_ambient", intensity=1.6)
        self.server.scene.add_light_directional("/lights_sun", intensity=1.2, wxyz=(0.92, 0.2, -0.2, 0.27))
        self.road_map: RoadMap | None = None
        self._static: list = []
        self._stop_lines: dict[str, list] = {}
        self._lights: dict[str, Any] = {}
        self._light_state: dict[str, str] = {}
        self._actors: dict[str, Any] = {}
        self._actor_sent: dict[str, tuple] = {}
        self._names = 0
        self._ego: viser.BoxHandle | None = None
        self._path_line: viser.LineSegmentsHandle | None = None
        self._path_band: viser.MeshHandle | None = None
        self._risk_drawn = None
        self._last_push = 0.0
        self._last_text = 0.0
        self._last_plot = 0.0
        self._plot_key: tuple | None = None
        self._replaying = False
        self._build_gui(list(scenarios), list(drivers))
        # The keyboard script rides the persistent broadcast buffer, so every client (also later ones) runs it.
        run_in_every_page(self.server, page_script())
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)

    @property
    def url(self) -> str:
        host = "127.0.0.1" if listens_everywhere(self.host) else self.host
        return f"http://{host}:{self.port}"

    # -- GUI (callbacks run on viser's threads: they only enqueue) -------------------------------------------
    def _build_gui(self, scenarios: list[str], drivers: list[str]) -> None:
        gui = self.server.gui
        self.clock = gui.add_markdown("**sim time** 0.0 s", order=0)
        with gui.add_folder("Session", order=1):
            self.scenario = gui.add_dropdown("scenario", scenarios or ["-"], initial_value=(scenarios or ["-"])[0])
            self.seed = gui.add_number("seed", 0, min=0, step=1)
            self.driver = gui.add_dropdown("driver", drivers or ["-"], initial_value=(drivers or ["-"])[0])
            self.pause = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.restart = gui.add_button("Restart (same seed)", icon=viser.Icon.REFRESH)
            self.next_seed = gui.add_button("Next seed", icon=viser.Icon.PLAYER_TRACK_NEXT)
            # the window's Esc / Q: ends the drive (or replay), its recording closed, and stops this page's server
            self.quit_button = gui.add_button("Quit", icon=viser.Icon.PLAYER_STOP, color="red")
        with gui.add_folder("Replay", order=2, visible=False) as self.replay_folder:
            self.timeline = gui.add_slider("time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0)
            self.speed = gui.add_dropdown("speed ×", SPEEDS, initial_value="1")
            self.prev_moment = gui.add_button("Previous event", icon=viser.Icon.PLAYER_SKIP_BACK)
            self.next_moment = gui.add_button("Next event", icon=viser.Icon.PLAYER_SKIP_FORWARD)
        with gui.add_folder("Risk", order=3):
            self.risk_text = gui.add_markdown("waiting for the world model…")
            self.plot = gui.add_uplot(
                data=(np.array([-PLOT_WINDOW, 0.0]), np.zeros(2), np.full(2, hud_panels.F0)),
                series=(
                    uplot.Series(label="s ago"),
                    uplot.Series(label="f", stroke=_hex(theme.DANGER), width=2),
                    uplot.Series(label="f0", stroke=_hex(theme.TEXT_DIM), dash=(4.0, 4.0), width=1),
                ),
                # a fixed window of seconds before now (x = t - now): viser keeps an auto x scale at its
                # first range, so the series scrolls through a fixed axis instead
                scales={
                    "x": uplot.Scale(time=False, auto=False, range=(-PLOT_WINDOW, 0.0)),
                    "y": uplot.Scale(auto=False, range=(0.0, 1.0)),
                },
                legend=uplot.Legend(show=False),
                aspect=2.2,
            )
        with gui.add_folder("HUD", order=4):
            self.hud_text = gui.add_markdown("")
        with gui.add_folder("View", order=5):
            self.camera = gui.add_dropdown("camera", CAMERAS, initial_value="chase")
            self.overlay = gui.add_checkbox("risk overlay", True)
            gui.add_markdown(
                "Drive (keyboard driver): **↑/W** accelerate · **↓/S** brake · **←/A →/D** lane change. "
                "**P** pause · **R** restart · **N** next seed · **K** keyboard takes over · **G** agent · "
                "**Tab** next driver · **C** camera · **Quit** ends the drive."
            )

        self.scenario.on_update(self._from_client(lambda v: cmd.SCENARIO + v))
        self.seed.on_update(self._from_client(lambda v: f"{cmd.SEED}{int(v)}"))
        self.driver.on_update(self._from_client(lambda v: cmd.DRIVER + v))
        self.timeline.on_update(
            self._from_client(lambda v: f"{SEEK_FRACTION}{float(v) / max(self.timeline.max, 1e-9):.5f}")
        )
        self.speed.on_update(self._from_client(lambda v: SPEED + v))
        buttons = (
            (self.pause, cmd.PAUSE),
            (self.restart, cmd.RESTART),
            (self.next_seed, cmd.NEXT_SEED),
            (self.prev_moment, PREVIOUS_MOMENT),
            (self.next_moment, NEXT_MOMENT),
            (self.quit_button, cmd.QUIT),
        )
        for button, command in buttons:
            button.on_click(self._poster(command))
        self.camera.on_update(lambda event: self._set_view(camera=event.target.value))
        self.overlay.on_update(lambda event: self._set_view(overlay=event.target.value))
        hotkeys: tuple[tuple[str, HotkeyKey, str], ...] = (
            ("Pause / resume", "P", cmd.PAUSE),
            ("Restart (same seed)", "R", cmd.RESTART),
            ("Next seed", "N", cmd.NEXT_SEED),
            ("Keyboard takes over", "K", cmd.DRIVER + "keyboard"),
            ("GTR2L agent drives", "G", cmd.DRIVER + "agent"),
            ("Next driver", "tab", cmd.DRIVER + "next"),
        )
        for label, key, command in hotkeys:
            gui.add_command(label, hotkey=key).on_trigger(self._poster(command))
        gui.add_command("Next camera", hotkey="C").on_trigger(lambda _event: self._set_view(camera="next"))

    def post(self, command) -> None:
        """Queue a command as if the page had sent it (buttons added from outside: the trial's Ready)."""
        self._commands.put(command)

    def show_library(self, rows: list[dict]) -> None:
        """The recordings library panel (app/recordings_index.py rows): pick any recording and open it here."""
        gui = self.server.gui
        if getattr(self, "library_pick", None) is None:
            with gui.add_folder("Library", order=0.5):
                self.library_pick = gui.add_dropdown("recording", ["-"])
                self.library_open = gui.add_button("Open", icon=viser.Icon.FOLDER_OPEN)
                self.library_note = gui.add_markdown("")
                self.library_table = gui.add_markdown("")
            self.library_open.on_click(
                lambda _event: self._commands.put(OPEN + self._library_paths.get(self.library_pick.value, ""))
            )
        self._library_paths: dict[str, str] = {}
        for r in rows:
            label = " · ".join(
                str(v)
                for v in (
                    (r["started_at"] or "")[:16].replace("T", " "),
                    r["scenario"],
                    f"seed {r['seed']}",
                    r["driver"],
                    r["participant"],
                    r["outcome"],
                )
                if v
            )
            self._library_paths[label if label not in self._library_paths else f"{label} ({r['path']})"] = r["path"]
        options = tuple(self._library_paths) or ("-",)
        if tuple(self.library_pick.options) != options:
            self.library_pick.options = options
        head = (
            "| date | scenario | seed | driver | who | s | outcome | TTC | f |\n|---|---|---|---|---|---|---|---|---|"
        )
        lines = [head]
        for r in rows[:LIBRARY_ROWS]:
            num = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
            outcome = r["outcome"] if r["readable"] else f"**{r['outcome']}**"  # bold: the file cannot be read
            lines.append(
                f"| {(r['started_at'] or '')[5:16].replace('T', '&nbsp;')} | {r['scenario'] or '-'} | "
                f"{r['seed'] or '-'} | {(r['driver'] or '-').replace('synthetic-', 'syn-')} | "
                f"{r['participant'] or '-'} | {num(r['duration'])} | {outcome} | {num(r['min_ttc'])} | "
                f"{num(r['peak_f'])} |"
            )
        more = f"\n\n{len(rows) - LIBRARY_ROWS} more in the menu above" if len(rows) > LIBRARY_ROWS else ""
        self.library_table.content = "\n".join(lines) + more

    def library_message(self, text: str) -> None:
        """A line under the library's Open button (what is playing, or why a file cannot be opened)."""
        if getattr(self, "library_note", None) is not None:
            self.library_note.content = text

    def _poster(self, command: str) -> Callable[[Any], None]:
        """A button's or hotkey's callback: enqueue `command`."""
        return lambda _event: self._commands.put(command)

    def _from_client(self, make_command):
        """An on_update callback that enqueues a command only for changes made in a browser.

        The view itself sets these inputs to mirror the session (the scenario after a switch, the replay
        time); viser runs callbacks for those too, with no client, and they must not echo back as commands.
        """

        def callback(event) -> None:
            if event.client is not None:
                self._commands.put(make_command(event.target.value))

        return callback

    def _set_view(self, camera: str | None = None, overlay: bool | None = None) -> None:
        with self._lock:
            if camera == "next":
                camera = CAMERAS[(CAMERAS.index(self._camera) + 1) % len(CAMERAS)]
            if camera is not None and camera != self._camera:
                self._camera, self._reframe = camera, True
            if overlay is not None:
                self._overlay = bool(overlay)

    def _on_connect(self, client) -> None:
        """Give the new page its keyboard field (the page script writes the held keys into it)."""
        if client.client_id not in self.server.get_clients():
            return  # the tab closed again before this callback ran
        bridge = KeyBridge()
        with client.gui.add_folder("Keyboard", order=6):
            keys = client.gui.add_text(KEYS_LABEL, "", hint="filled in by the page while you hold driving keys")

        @keys.on_update
        def _(event) -> None:
            for ev in bridge.update(event.target.value):
                self._commands.put(ev)

        with self._lock:
            if client.client_id in self._gone:  # connect and disconnect callbacks raced: it has left
                self._gone.discard(client.client_id)
                return
            self._bridges[client.client_id] = bridge
            self.key_fields[client.client_id] = keys
            self._reframe = True

    def _on_disconnect(self, client) -> None:
        """Release the keys that page held; nothing else changes (the session runs on)."""
        with self._lock:
            bridge = self._bridges.pop(client.client_id, None)
            if self.key_fields.pop(client.client_id, None) is None:
                self._gone.add(client.client_id)  # its connect callback has not finished yet
        if bridge is not None:
            for ev in bridge.release_all():
                self._commands.put(ev)

    # -- View protocol (session thread) ----------------------------------------------------------------------
    def handle_events(self) -> list:
        """Everything the browser asked for since the last call: command strings and keyboard events."""
        out = []
        while True:
            try:
                out.append(self._commands.get_nowait())
            except queue.Empty:
                return out

    def set_map(self, road_map: RoadMap, spec=None) -> None:
        """Build the static road network, unless this map is already shown."""
        if self.road_map is road_map or (self.road_map is not None and self.road_map == road_map):
            return
        with self.server.atomic():
            for handle in (
                self._static + [h for hs in self._stop_lines.values() for h in hs] + list(self._lights.values())
            ):
                handle.remove()
            for handle in self._actors.values():
                handle.remove()
            self._static, self._stop_lines, self._lights, self._actors, self._actor_sent = [], {}, {}, {}, {}
            self._light_state = {}
            self.road_map = road_map
            self._build_map(road_map)
        cx, cy, size = _map_view(road_map)
        self.server.initial_camera.position = (cx, cy - 0.3 * size, size)
        self.server.initial_camera.look_at = (cx, cy, 0.0)
        with self._lock:
            self._reframe = True

    def draw(self, frame_prev: Frame | None, frame: Frame, alpha: float, risk, hud: dict) -> None:
        """Move the scene to `alpha` of a step past `frame_prev` and refresh the panel (rate-limited)."""
        now = time.monotonic()
        if now - self._last_push < 1.0 / self.max_fps:
            return
        self._last_push = now
        with self._lock:
            camera, overlay, reframe = self._camera, self._overlay, self._reframe
            self._reframe = False
        ego, actors = interpolated_poses(frame_prev or frame, frame, alpha)
        shares = risk.actor_risk if (risk is not None and overlay) else {}
        with self.server.atomic():
            self._draw_ego(frame, ego)
            self._draw_actors(actors, shares)
            self._draw_lights(frame)
            self._draw_risk(risk if overlay else None, ego, frame.ego.width)
            self._move_cameras(camera, reframe, ego)
        if now - self._last_text >= 1.0 / TEXT_HZ:
            self._last_text = now
            before = frame_prev or frame
            shown_time = before.time + min(max(alpha, 0.0), 1.0) * (frame.time - before.time)  # as the poses
            self._draw_panel(shown_time, risk, hud)
        if now - self._last_plot >= 1.0 / PLOT_HZ:
            self._last_plot = now
            self._draw_plot(hud, frame.time)

    def close(self) -> None:
        """Stop the server (frees the port); the session is not affected."""
        self.server.stop()

    # -- the static map -----------------------------------------------------------------------------------
    def _add(self, handle):
        self._static.append(handle)
        return handle

    def _build_map(self, rm: RoadMap) -> None:
        scene = self.server.scene
        x0, y0, x1, y1 = rm.bounds
        m = 60.0
        ground = grid((x0 - m, y0 - m, x1 + m, y1 + m), 25.0, Z_GROUND)
        self._add(
            scene.add_mesh_simple(
                "/map/ground", *ground, color=theme.GRASS, flat_shading=True, cast_shadow=False, receive_shadow=False
            )
        )
        by_kind: dict[str, list] = {}
        for lane in rm.lanes:
            by_kind.setdefault(lane.kind, []).append(lane)
        layers = (
            ("driving", Z_LANE, theme.ASPHALT),
            ("internal", Z_LANE, theme.ASPHALT),
            ("sidewalk", Z_SIDEWALK, theme.SIDEWALK),
            ("walkingarea", Z_SIDEWALK, theme.SIDEWALK),
            ("crossing", Z_SIDEWALK, theme.ASPHALT),
        )
        for kind, z, colour in layers:
            mesh = merge([ribbon(densify(lane.shape, PIECE), lane.width, z) for lane in by_kind.get(kind, ())])
            if len(mesh[1]):
                self._add(
                    scene.add_mesh_simple(
                        f"/map/{kind}",
                        *mesh,
                        color=colour,
                        side="double",
                        flat_shading=True,
                        cast_shadow=False,
                        receive_shadow=False,
                    )
                )
        for area in rm.areas:
            colour = (
                theme.SIDEWALK
                if area.kind == "walkingarea"
                else (theme.GRASS if area.kind == "roundabout" else theme.JUNCTION)
            )
            z = Z_AREA + (0.045 if area.kind != "junction" else 0.0)
            mesh = polygon(area.shape, z)
            if len(mesh[1]):
                self._add(
                    scene.add_mesh_simple(
                        f"/map/area_{len(self._static)}",
                        *mesh,
                        color=colour,
                        side="double",
                        flat_shading=True,
                        cast_shadow=False,
                        receive_shadow=False,
                    )
                )
        zebra = merge(
            [
                ribbon(piece, lane.width, Z_CROSSING)
                for lane in by_kind.get("crossing", ())
                for piece in dashes(lane.shape, 0.5, 0.5)
            ]
        )
        if len(zebra[1]):
            self._add(
                scene.add_mesh_simple(
                    "/map/zebra",
                    *zebra,
                    color=theme.MARKING,
                    side="double",
                    flat_shading=True,
                    cast_shadow=False,
                    receive_shadow=False,
                )
            )
        marks = [
            segments(densify(edge, PIECE), Z_MARK)
            for lane in by_kind.get("driving", ())
            for edge in lane_borders(lane.shape, lane.width)
        ]
        marks = [m_ for m_ in marks if len(m_)]
        if marks:
            self._add(
                scene.add_line_segments("/map/markings", np.concatenate(marks), theme.MARKING_DIM, thickness=0.12)
            )
        route = segments(densify(rm.route, PIECE), Z_ROUTE)
        if len(route):
            self._add(scene.add_line_segments("/map/route", route, theme.ROUTE, thickness=0.4))
        if rm.goal is not None:
            self._add(
                scene.add_cylinder(
                    "/map/goal",
                    radius=1.5,
                    height=0.2,
                    color=theme.OK,
                    position=(rm.goal[0], rm.goal[1], 0.1),
                    wxyz=(1.0, 0.0, 0.0, 0.0),
                )
            )
        for k, sl in enumerate(rm.stop_lines):
            pts = np.array([[[sl.a[0], sl.a[1], Z_STOP], [sl.b[0], sl.b[1], Z_STOP]]], dtype=np.float32)
            handle = scene.add_line_segments(f"/map/stop_{k}", pts, theme.STOP_LINE, thickness=0.5)
            self._stop_lines.setdefault(sl.light_id, []).append(handle)

    # -- moving things --------------------------------------------------------------------------------------
    def _box(self, prefix: str, colour, dims):
        self._names += 1
        return self.server.scene.add_box(
            f"/{prefix}/{self._names}", color=colour, dimensions=dims, cast_shadow=False, receive_shadow=False
        )

    def _draw_ego(self, frame: Frame, pose) -> None:
        e = frame.ego
        if self._ego is None:
            self._ego = self._box("ego", theme.EGO, (e.length, e.width, VEHICLE_HEIGHT))
        self._ego.position = (pose.x, pose.y, VEHICLE_HEIGHT / 2)
        self._ego.wxyz = heading_wxyz(pose.heading)

    def _draw_actors(self, actors: dict, shares: dict[str, float]) -> None:
        for gone in set(self._actors) - set(actors):
            self._actors.pop(gone).remove()
            self._actor_sent.pop(gone, None)
        for aid, (user, pose) in actors.items():
            ped = user.kind == PEDESTRIAN
            base = theme.PEDESTRIAN if ped else theme.VEHICLE
            colour = theme.actor_colour(base, float(shares.get(aid, 0.0)))
            height = PEDESTRIAN_HEIGHT if ped else VEHICLE_HEIGHT
            handle = self._actors.get(aid)
            if handle is None:
                handle = self._actors[aid] = self._box("actors", colour, (user.length, user.width, height))
                self._actor_sent[aid] = (None, None, colour)
            last_pose, last_heading, last_colour = self._actor_sent[aid]
            xyz = (pose.x, pose.y, height / 2)
            if xyz != last_pose:
                handle.position = xyz
            if pose.heading != last_heading:
                handle.wxyz = heading_wxyz(pose.heading)
            if colour != last_colour:
                handle.color = colour
            self._actor_sent[aid] = (xyz, pose.heading, colour)

    def _draw_lights(self, frame: Frame) -> None:
        """A lamp per traffic light near the ego, and its stop lines, in the light's live colour."""
        seen = set()
        for lt in frame.lights:
            seen.add(lt.id)
            colour = theme.LIGHT.get(lt.state, theme.TEXT_DIM)
            handle = self._lights.get(lt.id)
            if handle is None:
                handle = self._lights[lt.id] = self.server.scene.add_box(
                    f"/lights/{len(self._lights)}",
                    color=colour,
                    dimensions=(0.6, 0.6, 1.2),
                    position=(lt.x, lt.y, LIGHT_HEIGHT),
                    cast_shadow=False,
                    receive_shadow=False,
                )
            handle.visible = True
            if self._light_state.get(lt.id) != lt.state:
                self._light_state[lt.id] = lt.state
                handle.color = colour
                for line in self._stop_lines.get(lt.id, ()):
                    line.colors = np.asarray(colour, dtype=np.uint8)
        for lid, handle in self._lights.items():
            if lid not in seen:
                handle.visible = False

    def _draw_risk(self, risk, ego, ego_width: float) -> None:
        """The predicted ego path with its ±σ band (plus half the ego's width), as the desktop view draws it.

        The path starts at the pose the world model scored (up to a decision interval ago); like the desktop
        view, it is drawn from where the ego is now. Its shape is sent when a new Risk arrives, in coordinates
        relative to its first point; each frame only moves the two nodes to the ego.
        """
        path = list(risk.path) if risk is not None else []
        if len(path) < 2:
            for handle in (self._path_line, self._path_band):
                if handle is not None:
                    handle.visible = False
            self._risk_drawn = risk
            return
        if risk is not self._risk_drawn:
            self._risk_drawn = risk
            local = [(x - path[0][0], y - path[0][1]) for x, y in path]
            sigma = list(risk.path_sigma)[: len(path)] + [0.0] * max(len(path) - len(risk.path_sigma), 0)
            line = segments(local, Z_PATH)
            band = ribbon(local, [ego_width + 2.0 * max(float(s), 0.0) for s in sigma], Z_BAND)
            colour = theme.risk_colour(float(risk.f))
            if self._path_line is None:
                self._path_line = self.server.scene.add_line_segments("/risk/path", line, colour, thickness=0.35)
                self._path_band = self.server.scene.add_mesh_simple(
                    "/risk/band",
                    *band,
                    color=colour,
                    opacity=0.3,
                    side="double",
                    cast_shadow=False,
                    receive_shadow=False,
                )
            else:
                assert self._path_band is not None  # (added with the line)
                self._path_line.points, self._path_line.colors = line, np.asarray(colour, dtype=np.uint8)
                self._path_band.vertices, self._path_band.faces, self._path_band.color = band[0], band[1], colour
        assert self._path_line is not None and self._path_band is not None
        for handle in (self._path_line, self._path_band):
            handle.position = (ego.x, ego.y, 0.0)
            handle.visible = True

    def _move_cameras(self, mode: str, reframe: bool, ego) -> None:
        """Chase: every pushed frame; top: once per map or mode switch (then the user may orbit); free: never."""
        if mode == "free" or (mode == "top" and not reframe):
            return
        if mode == "top" and self.road_map is not None:
            cx, cy, size = _map_view(self.road_map)
            position, look_at = (cx, cy - 0.01 * size, size), (cx, cy, 0.0)
        else:
            c, s = math.cos(ego.heading), math.sin(ego.heading)
            position = (ego.x - 16.0 * c, ego.y - 16.0 * s, 8.0)
            look_at = (ego.x + 8.0 * c, ego.y + 8.0 * s, 0.0)
        clients = self.server.get_clients()  # a copy: clients connecting or leaving meanwhile are fine
        for client in clients.values():
            with client.atomic():
                client.camera.position = position
                client.camera.look_at = look_at
        if mode == "top" and not clients:
            with self._lock:
                self._reframe = True  # try again when a client is there

    # -- panel ----------------------------------------------------------------------------------------------
    def _draw_panel(self, sim_time: float, risk, hud: dict) -> None:
        timeline = hud.get("timeline")
        self.clock.content = f"**sim time** {sim_time:.1f} s" + ("  ·  **paused**" if hud.get("paused") else "")
        paused = bool(hud.get("paused")) or (timeline is not None and not timeline.get("playing", True))
        self.pause.label = "Resume" if paused else "Pause"
        self.pause.icon = viser.Icon.PLAYER_PLAY if paused else viser.Icon.PLAYER_PAUSE
        _mirror(self.scenario, hud.get("scenario"))
        _mirror(self.driver, hud.get("driver"))
        if hud.get("seed") is not None and int(self.seed.value) != int(hud["seed"]):
            self.seed.value = int(hud["seed"])  # type: ignore[misc]  # viser's handle has a setter mypy misses
        replaying = timeline is not None
        if replaying != self._replaying:  # a replay has a timeline instead of restarts and switches
            self._replaying = replaying
            self.replay_folder.visible = replaying
            self.restart.visible = self.next_seed.visible = not replaying
            self.scenario.disabled = self.seed.disabled = self.driver.disabled = replaying
        if timeline is not None:
            duration = max(float(timeline.get("duration", 0.0)), 0.1)
            if abs(self.timeline.max - duration) > 1e-6:
                self.timeline.max = duration
            self.timeline.value = min(round(float(timeline.get("time", 0.0)), 1), duration)  # type: ignore[misc]  # as above
            _mirror(self.speed, f"{float(timeline.get('speed', 1.0)):g}")
        self.hud_text.content = _hud_markdown(hud)
        self.risk_text.content = _risk_markdown(risk, hud)

    def _draw_plot(self, hud: dict, now: float) -> None:
        """f over the last PLOT_WINDOW seconds, scrolling left as simulated time goes on."""
        history = [(t, f) for t, f in hud.get("risk_history", ()) if now - PLOT_WINDOW <= t <= now + 1e-9]
        f0 = hud_panels.risk_threshold(hud)
        key = (len(history), history[-1] if history else None, round(now, 1), f0)
        if key == self._plot_key:
            return
        self._plot_key = key
        t = np.array([p[0] - now for p in history] or [-PLOT_WINDOW], dtype=np.float64)
        f = np.array([p[1] for p in history] or [np.nan], dtype=np.float64)
        self.plot.data = (t, f, np.full(len(t), f0))


def _check_bindable(host: str) -> None:
    """Raise OSError now if `host` is not an address of this machine (viser would retry 1000 ports and hang)."""
    family, kind, proto, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
    with socket.socket(family, kind, proto) as probe:
        probe.bind(address)


def _mirror(dropdown, value) -> None:
    """Show the session's current value in a dropdown (adding it to the options if it is new)."""
    if value is None:
        return
    value = str(value)
    if value not in dropdown.options:
        dropdown.options = tuple(o for o in dropdown.options if o != "-") + (value,)
    if dropdown.value != value:
        dropdown.value = value


def _map_view(rm: RoadMap) -> tuple[float, float, float]:
    x0, y0, x1, y1 = rm.bounds
    return (x0 + x1) / 2, (y0 + y1) / 2, max(x1 - x0, y1 - y0, 40.0) * 0.9


def _hex(rgb) -> str:
    return "#%02x%02x%02x" % tuple(rgb)


def _hud_markdown(hud: dict) -> str:
    """The desktop HUD's rows as Markdown (same wording: app/hud.py)."""
    idx = hud.get("paper_index")
    title = f"S{idx} · {hud.get('scenario', '')}" if idx else str(hud.get("scenario") or "-")
    rows = [
        f"**{title}** — {hud.get('mode', '')}, driver **{hud_panels.driver_label(hud) or '-'}**",
        f"speed **{hud.get('speed', 0.0) * 3.6:.0f} km/h** · accel {hud.get('accel', 0.0):+.1f} m/s²",
        hud_panels.lane_text(hud),
    ]
    gd = hud.get("goal_distance")
    if gd is not None and math.isfinite(gd):
        rows.append(f"goal in {gd:.0f} m")
    light = hud.get("light")
    if light:
        rows.append(
            f"next light **{theme.LIGHT_NAME.get(light['state'], light['state'])}** in {light['distance']:.0f} m"
        )
    rows.append(
        f"seed {hud.get('seed', '-')} · flow {hud.get('flow', '-')} · "
        f"t {hud.get('time', 0.0):.1f} / {hud.get('time_limit', 0.0):.0f} s"
    )
    rows.append("● recording" if hud.get("recording") else "not recording")
    if hud.get("outcome"):
        rows.append(f"**{hud['outcome']}** · return {hud.get('return', 0.0):+.1f} · cost {hud.get('cost', 0.0):.0f}")
    for key in ("status_message", "notice"):
        if hud.get(key):
            rows.append(f"_{hud[key]}_")
    events = hud.get("event_marks") or []
    if events:
        rows.append("events: " + ", ".join(f"{kind} @ {t:.1f} s" for t, kind in events[-4:]))
    return "  \n".join(rows)


def _risk_markdown(risk, hud: dict) -> str:
    if risk is None:
        return "waiting for the world model…" if hud.get("risk_available", True) else "no world model loaded"
    # the warning lines first, worded as on the desktop card (app/hud.py risk_lines); alarms in bold
    rows = [f"**{text}**" if level != "dim" else text for text, level in hud_panels.risk_lines(risk)]
    rows += [
        f"f(s^m, a^m) **{risk.f:.2f}** (f0 {hud_panels.risk_threshold(hud):g}) · ĉ {risk.cost:.2f} · σ̂ {risk.sigma:.2f} "
        f"(al {risk.aleatoric:.2f}, ep {risk.epistemic:.2f})",
        f"m* {risk.m_star} · b {risk.barrier:.2f}",
    ]
    if risk.shadow_action is not None:
        acts = ", ".join(f"{a:+.2f}" for a in risk.shadow_action)
        shadow_f = "" if risk.shadow_f is None else f" (risk {risk.shadow_f:.2f})"
        rows.append(f"agent would do [{acts}]{shadow_f}")
    return "  \n".join(rows)
