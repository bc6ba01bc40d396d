"""The browser view (app/web.py) without a browser: server lifecycle, binding, GUI commands, clients leaving,
stable scene handles, the keyboard bridge and the road geometry."""

from __future__ import annotations

import math
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pygame
import pytest
from fake_backend import FakeBackend, OpenRoadBackend, fake_spec
from polling import wait_until
from viser_client import PageScene, ViserClient

from app import session as cmd
from app.session import Session
from app.web import WebView
from app.web_geometry import heading_wxyz, interpolated_poses, lane_borders, polygon, ribbon
from app.web_keyboard import KeyBridge, parse
from drivers.keyboard import KeyboardDriver
from gtr2l.scenarios.frame import EgoState, Frame, RoadUser


def _session(view, recorder=None):
    spec = fake_spec(time_limit=600.0)
    return Session(
        spec,
        seed=3,
        driver=KeyboardDriver(spec),
        views=[view],
        recorder=recorder,
        backend=OpenRoadBackend(n_cars=4, goal_x=5000.0),
    )


def _listening_addresses(port: int) -> set[str]:
    """Local addresses of the TCP sockets listening on `port` (from /proc/net/tcp, Linux)."""
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            addr, p = local.split(":")
            if int(p, 16) == port and state == "0A":
                out.add(addr)
    return out


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def _drain_commands(view: WebView, session=None, timeout: float = 5.0) -> list:
    """Wait for the view's next commands (callbacks run on viser's threads) and apply them to `session`."""
    items = wait_until(view.handle_events, timeout)
    for item in items or []:
        if session is not None:
            session.handle(item)
    return items or []


def test_binds_localhost_by_default_and_stop_frees_the_port():
    view = WebView(port=0)
    port = view.port
    try:
        assert view.server.get_host() == "127.0.0.1"
        assert view.url == f"http://127.0.0.1:{port}"
        if Path("/proc/net/tcp").exists():
            assert _listening_addresses(port) == {"0100007F"}  # 127.0.0.1, nothing on 0.0.0.0
        assert not _port_free(port)
        client = ViserClient(port)
        assert wait_until(lambda: len(view.server.get_clients()) == 1)
        client.close()
    finally:
        view.close()
    assert _port_free(port)
    assert _listening_addresses(port) == set()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--host", "10.255.255.1"], "cannot serve the browser view on 10.255.255.1"),  # not an address of this machine
        (["--port", "70000"], "not a TCP port"),
        (["-s", "nowhere"], "unknown scenario"),
    ],
)
def test_bad_web_options_exit_2_with_one_line(capsys, argv, message):
    import main

    assert main.main(["web", "--no-record"] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


def test_browser_clicks_pause_and_restart_the_session():
    view = WebView(port=0, scenarios=["fake", "other"], drivers=["keyboard", "agent"])
    client = ViserClient(view.port)
    try:
        assert wait_until(lambda: view.server.get_clients())
        session = _session(view)
        for _ in range(5):
            session.step()
        client.set_gui(view.pause, True)
        assert _drain_commands(view, session) == [cmd.PAUSE]
        assert session.paused
        client.set_gui(view.restart, True)
        assert _drain_commands(view, session) == [cmd.RESTART]
        assert session.frame.step == 0 and session.seed == 3
        client.set_gui(view.next_seed, True)
        assert _drain_commands(view, session) == [cmd.NEXT_SEED]
        assert session.seed == 4
        client.set_gui(view.seed, 11)
        assert _drain_commands(view, session) == [cmd.SEED + "11"]
        assert session.seed == 11 and session.frame.step == 0
        client.set_gui(view.scenario, "other")
        assert _drain_commands(view) == [cmd.SCENARIO + "other"]
        client.set_gui(view.driver, "agent")
        assert _drain_commands(view) == [cmd.DRIVER + "agent"]
    finally:
        client.close()
        view.close()


def test_the_quit_button_ends_a_running_drive():
    """The page's Quit is the window's Esc: the session loop ends (and with it the drive and its recording)."""
    view = WebView(port=0)
    client = ViserClient(view.port)
    session = _session(view)
    loop = threading.Thread(target=session.run, kwargs={"seconds": 600.0}, daemon=True)
    try:
        assert wait_until(lambda: view.server.get_clients())
        loop.start()
        assert wait_until(lambda: session.frame.step > 3)
        client.set_gui(view.quit_button, True)
        loop.join(timeout=10)
        assert not loop.is_alive() and session.quit and session.sim_seconds < 600.0
        client.drain(0.5)  # read what the drive streamed, so the websocket closes at once
    finally:
        client.close()
        session.close()


def test_mirrored_inputs_do_not_echo_back_as_commands():
    """The view shows the session's scenario/seed/driver in the inputs; only a browser's change is a command."""
    view = WebView(port=0, scenarios=["fake", "other"], drivers=["keyboard", "agent"])
    try:
        session = _session(view)
        session.step()
        view.draw(session.prev_frame, session.frame, 1.0, None, {**session.hud(), "seed": 9, "driver": "agent"})
        time.sleep(0.2)
        assert view.seed.value == 9 and view.driver.value == "agent"
        assert view.handle_events() == []
    finally:
        view.close()


def test_closing_a_client_mid_session_leaves_the_session_and_its_recording_intact(tmp_path):
    from app.recorder import Recorder

    view = WebView(port=0)
    paths = []

    def recorder(spec, flow, seed, driver, road_map):
        paths.append(tmp_path / f"web-{seed}.mcap")
        return Recorder(paths[-1], road_map, {"scenario": spec.name, "seed": str(seed)})

    session = _session(view, recorder)
    errors = []

    def loop():
        try:
            session.run()  # until quit
        except Exception as exc:  # reported by the assertion below
            errors.append(exc)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    client = ViserClient(view.port)
    try:
        assert wait_until(lambda: view.server.get_clients())
        assert client.drain(0.5) > 0  # the scene streams in
        client.set_gui(
            wait_until(lambda: view.key_fields and next(iter(view.key_fields.values()))), "ArrowUp:1|ArrowUp"
        )
        t_closed = session.frame.time
        client.ws.socket.shutdown(socket.SHUT_RDWR)  # the tab goes away without a websocket goodbye
        assert wait_until(lambda: not view.server.get_clients())
        assert (
            wait_until(lambda: session.frame.time > t_closed + 0.5 or errors) and not errors
        )  # still simulating in real time
        ViserClient(view.port).close()  # another tab comes and goes
        assert thread.is_alive() and not errors
    finally:
        session.quit = True
        thread.join(timeout=10)
        view.close()
    assert not errors and not thread.is_alive()
    from mcap.reader import make_reader

    with open(paths[0], "rb") as f:
        frames = [m for _, _, m in make_reader(f).iter_messages(topics=["/frame"])]
    assert len(frames) == session.frame.step + 1  # every step recorded, the file reads to its end


def test_held_keys_of_a_closed_tab_are_released():
    view = WebView(port=0)
    try:
        client = ViserClient(view.port)
        field = wait_until(lambda: view.key_fields and next(iter(view.key_fields.values())))
        client.set_gui(field, "ArrowUp:1|ArrowUp")  # what the page script sends while ArrowUp is held
        assert [(e.type, e.key) for e in _drain_commands(view)] == [(pygame.KEYDOWN, pygame.K_UP)]
        client.close()
        assert [(e.type, e.key) for e in _drain_commands(view)] == [(pygame.KEYUP, pygame.K_UP)]
    finally:
        view.close()


def _frame(step: int, actors) -> Frame:
    ego = EgoState(x=0.1 * step, y=0.0, speed=1.0, accel=0.0, heading=0.0)
    return Frame(time=0.1 * step, step=step, ego=ego, actors=tuple(actors))


def _car(i: int, x: float, heading: float = 0.0) -> RoadUser:
    return RoadUser(f"car{i}", "vehicle", x, 3.5 * (i % 2), 5.0, heading, 4.5, 1.8)


def test_road_users_keep_their_handles_and_are_updated_in_place():
    """What the page receives: one box per road user, created once and moved in place, removed when it leaves."""
    view = WebView(port=0, max_fps=1e9)
    page = PageScene(ViserClient(view.port))
    try:
        assert wait_until(lambda: view.server.get_clients())
        view.set_map(FakeBackend().road_map())
        frames = [_frame(k, [_car(i, 10.0 * i + 0.5 * k, 0.01 * k) for i in range(5)]) for k in range(4)]
        view.draw(frames[0], frames[0], 1.0, None, {})
        boxes = set(page.sync().under("/actors/"))
        assert len(boxes) == 5
        for prev, frame in zip(frames, frames[1:]):
            view.draw(prev, frame, 1.0, None, {})
            assert set(page.sync().under("/actors/")) == boxes
            assert page.sent["BoxMessage"] == 0  # nothing re-created
            assert page.sent["SetPositionMessage"] == 5 + 1  # five cars and the ego
            assert page.at("/actors/", 10.0 * 2 + 0.5 * frame.step)["wxyz"] == pytest.approx(
                heading_wxyz(0.01 * frame.step)
            )
        # car4 leaves, car9 arrives: one removed, one created, the rest untouched
        last = _frame(9, [_car(i, 10.0 * i) for i in range(4)] + [_car(9, 90.0)])
        view.draw(frames[-1], last, 1.0, None, {})
        now = set(page.sync().under("/actors/"))
        assert page.sent["BoxMessage"] == 1 and page.sent["RemoveSceneNodeMessage"] == 1
        assert len(now & boxes) == 4 and page.nodes[(now - boxes).pop()]["position"][0] == pytest.approx(90.0)
    finally:
        page.client.close()
        view.close()


def test_risk_colours_road_users_and_draws_the_predicted_path():
    from app.risk_monitor import Risk

    view = WebView(port=0, max_fps=1e9)
    client = ViserClient(view.port)
    page = PageScene(client)
    try:
        assert wait_until(lambda: view.server.get_clients())
        view.set_map(FakeBackend().road_map())
        f0 = _frame(0, [_car(0, 20.0), _car(1, 40.0)])
        risk = Risk(
            time=0.0,
            f=0.7,
            cost=0.6,
            sigma=0.3,
            aleatoric=0.2,
            epistemic=0.1,
            m_star=3,
            barrier=0.2,
            path=[(0.0, 0.0), (5.0, 0.0), (10.0, 0.5)],
            path_sigma=[0.2, 0.6, 1.2],
            actor_risk={"car0": 0.6},
        )
        view.draw(f0, f0, 1.0, risk, {"risk_history": [(0.0, 0.7)]})
        page.sync()
        hot, cold = page.at("/actors/", 20.0)["props"]["color"], page.at("/actors/", 40.0)["props"]["color"]
        assert hot != cold and hot[0] > hot[1]  # reddish for the risky one
        line, band = page.nodes["/risk/path"], page.nodes["/risk/band"]
        assert line["visible"] and band["visible"]
        assert line["props"]["points"].reshape(-1, 2, 3).shape[0] == 2  # two segments for three points
        vertices = band["props"]["vertices"].reshape(-1, 3)
        width0 = np.linalg.norm(vertices[0] - vertices[1])
        width2 = np.linalg.norm(vertices[4] - vertices[5])
        assert width2 > width0  # the band widens with the uncertainty
        later = Risk(
            time=0.5,
            f=0.2,
            cost=0.1,
            sigma=0.1,
            aleatoric=0.1,
            epistemic=0.0,
            m_star=4,
            barrier=0.1,
            path=[(1.0, 0.0), (6.0, 0.0), (11.0, 0.0), (16.0, 0.0)],
            path_sigma=[0.1, 0.2, 0.3, 0.4],
        )
        view.draw(f0, f0, 1.0, later, {})
        page.sync()
        assert page.sent["LineSegmentsMessage"] == page.sent["MeshMessage"] == 0  # updated in place
        points = page.nodes["/risk/path"]["props"]["points"].reshape(-1, 2, 3)
        # drawn from where the ego is (the path's first point sits on the ego; the shape is relative to it)
        assert len(points) == 3 and np.allclose(points[-1, 1, :2], (15.0, 0.0))
        ego = (f0.ego.x, f0.ego.y, 0.0)
        assert np.allclose(page.nodes["/risk/path"]["position"], ego)
        assert np.allclose(page.nodes["/risk/band"]["position"], ego)
        client.set_gui(view.overlay, False)  # the page's "risk overlay" checkbox
        assert wait_until(
            lambda: view.draw(f0, f0, 1.0, risk, {}) or not page.sync(quiet=0.1).nodes["/risk/path"]["visible"]
        )
    finally:
        client.close()
        view.close()


# -- keyboard bridge ----------------------------------------------------------------------------------------
def _keys(events):
    return [("down" if e.type == pygame.KEYDOWN else "up", pygame.key.name(e.key)) for e in events]


def test_key_bridge_turns_page_values_into_key_events():
    b = KeyBridge()
    assert parse("ArrowUp:2,Bogus:1|ArrowUp,Bogus") == ({"ArrowUp": 2}, frozenset({"ArrowUp"}))
    assert _keys(b.update("ArrowUp:1|ArrowUp")) == [("down", "up")]
    assert _keys(b.update("ArrowUp:1|ArrowUp")) == []  # no change, no event
    assert _keys(b.update("ArrowUp:1|")) == [("up", "up")]
    # a tap of Left that began and ended between two messages is still one press (a lane change)
    assert _keys(b.update("ArrowLeft:1,ArrowUp:1|")) == [("down", "left"), ("up", "left")]
    # held throttle, re-pressed within one message window: released and pressed again
    b.update("ArrowLeft:1,ArrowUp:2|ArrowUp")
    assert _keys(b.update("ArrowLeft:1,ArrowUp:3|ArrowUp")) == [("up", "up"), ("down", "up")]
    assert _keys(b.release_all()) == [("up", "up")]


def test_keyboard_driver_accelerates_on_bridge_events():
    spec = fake_spec()
    driver = KeyboardDriver(spec)
    driver.reset(spec)
    frame = FakeBackend().reset(0)
    for ev in KeyBridge().update("ArrowUp:1|ArrowUp"):
        driver.handle_event(ev)
    assert driver.act(frame, np.zeros(spec.obs_dim)).action[0] > 0


# -- geometry ------------------------------------------------------------------------------------------------
def _area(vertices, faces) -> float:
    a, b, c = vertices[faces[:, 0], :2], vertices[faces[:, 1], :2], vertices[faces[:, 2], :2]
    u, v = b - a, c - a
    return float(np.sum(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])) / 2)


def test_ribbon_keeps_the_lane_width_through_a_bend():
    v, f = ribbon([(0, 0), (10, 0), (10, 10)], 3.0, 0.2)
    assert np.allclose(v[:, 2], 0.2)
    assert np.allclose(np.linalg.norm(v[0, :2] - v[1, :2]), 3.0)
    # at the 90° corner the miter sits at (10 ∓ 1.5, ± 1.5): the strip stays 3 m wide on both legs
    assert np.allclose(v[2, :2], (8.5, 1.5)) and np.allclose(v[3, :2], (11.5, -1.5))
    assert math.isclose(_area(v, f), 3.0 * 10 + 3.0 * 10, rel_tol=1e-6)
    left, right = lane_borders([(0, 0), (10, 0)], 3.0)
    assert np.allclose(left[:, 1], 1.5) and np.allclose(right[:, 1], -1.5)


def test_polygon_triangulates_a_concave_junction():
    shape = [(0, 0), (4, 0), (4, 4), (2, 1), (0, 4)]  # an arrow-head, concave at (2, 1)
    v, f = polygon(shape, 0.0)
    shoelace = 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(shape, shape[1:] + shape[:1])))
    assert len(f) == 3 and math.isclose(_area(v, f), shoelace)
    cw = polygon(shape[::-1] + [shape[-1]], 0.0)  # clockwise and closed: same area
    assert math.isclose(_area(*cw), shoelace)


def test_poses_are_interpolated_between_frames():
    a = _frame(0, [_car(0, 10.0, math.pi - 0.1)])
    b = _frame(1, [_car(0, 12.0, -math.pi + 0.1), _car(5, 50.0)])
    ego, actors = interpolated_poses(a, b, 0.5)
    assert math.isclose(ego.x, 0.05)
    user, pose = actors["car0"]
    assert math.isclose(pose.x, 11.0)
    assert math.isclose(abs(pose.heading), math.pi, abs_tol=1e-9)  # the short way round, not through 0
    assert actors["car5"][1].x == 50.0  # appeared: drawn where it is
    w, x, y, z = heading_wxyz(math.pi / 2)
    assert math.isclose(w, math.sqrt(0.5)) and math.isclose(z, math.sqrt(0.5)) and x == y == 0.0


def test_replay_in_the_browser_follows_the_timeline_speed_and_pause(tmp_path):
    from recording_helpers import write_session

    from app.replay import ReplayPlayer, load_recording, play

    write_session(tmp_path / "r.mcap", n_steps=40)
    player = ReplayPlayer(load_recording(tmp_path / "r.mcap"))
    view = WebView(port=0)
    thread = threading.Thread(target=play, args=(player, view), daemon=True)
    thread.start()
    client = ViserClient(view.port)
    try:
        assert wait_until(lambda: view.replay_folder.visible and view.timeline.max == pytest.approx(4.0))
        assert not view.restart.visible and view.scenario.disabled  # a replay has no restarts or switches
        client.set_gui(view.speed, "4")
        assert wait_until(lambda: player.speed == 4.0)
        client.set_gui(view.pause, True)
        assert wait_until(lambda: not player.playing)
        client.set_gui(view.timeline, 1.0)  # drag the timeline to 1 s of 4
        assert wait_until(lambda: player.t == pytest.approx(player.rec.start + 1.0))
        assert wait_until(lambda: view.clock.content.startswith("**sim time** 1.0 s"))
        assert thread.is_alive()
    finally:
        client.close()
        player.quit = True
        thread.join(timeout=10)
        view.close()


def test_traffic_lights_and_their_stop_lines_follow_the_live_state():
    from recording_helpers import ROAD_MAP, make_frame

    from app import theme

    view = WebView(port=0, max_fps=1e9)
    page = PageScene(ViserClient(view.port))
    try:
        assert wait_until(lambda: view.server.get_clients())
        view.set_map(ROAD_MAP)
        red, green = make_frame(0), make_frame(20)  # tl0 is red at step 0, green at step 20
        view.draw(red, red, 1.0, None, {})
        (stop,) = page.sync().under("/map/stop_").values()  # ROAD_MAP's one stop line, tl0's
        (lamp,) = page.under("/lights/").values()
        assert (
            tuple(lamp["props"]["color"]) == theme.LIGHT["r"] and tuple(stop["props"]["colors"][:3]) == theme.LIGHT["r"]
        )
        view.draw(red, green, 1.0, None, {})
        assert page.sync().sent["BoxMessage"] == 0 and tuple(lamp["props"]["color"]) == theme.LIGHT["g"]
        assert tuple(stop["props"]["colors"][:3]) == theme.LIGHT["g"]
        gone = Frame(time=2.1, step=21, ego=green.ego)  # the light is no longer near the ego
        view.draw(green, gone, 1.0, None, {})
        assert not page.sync().under("/lights/")[next(iter(page.under("/lights/")))]["visible"]
    finally:
        page.client.close()
        view.close()


def test_chase_camera_follows_the_ego_and_top_camera_frames_the_map():
    view = WebView(port=0, max_fps=1e9)
    client = ViserClient(view.port)
    try:
        clients = wait_until(lambda: view.server.get_clients())
        (handle,) = clients.values()
        view.set_map(FakeBackend().road_map())
        f = _frame(100, [])  # ego at x = 10 heading east
        view.draw(f, f, 1.0, None, {})
        assert np.allclose(handle.camera.position, (10.0 - 16.0, 0.0, 8.0))
        assert np.allclose(handle.camera.look_at, (10.0 + 8.0, 0.0, 0.0))
        client.set_gui(view.camera, "top")  # the page's camera menu
        x0, y0, x1, y1 = FakeBackend().road_map().bounds
        centre = ((x0 + x1) / 2, (y0 + y1) / 2, 0.0)
        assert wait_until(lambda: view.draw(f, f, 1.0, None, {}) or np.allclose(handle.camera.look_at, centre))
        assert handle.camera.position[2] > 100.0  # high above, looking down
    finally:
        client.close()
        view.close()


def test_the_f_plot_and_risk_text_mark_the_agents_f0():
    from app.risk_monitor import Risk

    view = WebView(port=0, max_fps=1e9)
    try:
        view.set_map(FakeBackend().road_map())
        f = _frame(0, [_car(0, 20.0)])
        risk = Risk(time=0.0, f=0.4, cost=0.3, sigma=0.2, aleatoric=0.1, epistemic=0.1, m_star=3, barrier=0.2)
        view.draw(f, f, 1.0, risk, {"risk_history": [(0.0, 0.4)], "f0": 0.3})
        assert np.allclose(view.plot.data[2], 0.3)
        assert "(f0 0.3)" in view.risk_text.content
    finally:
        view.close()
