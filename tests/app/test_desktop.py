"""Desktop view offscreen: draws a frame, overlay and help toggle, keys map to commands; map geometry helpers."""

import math

import numpy as np
import pygame
import pytest
from app_fakes import FakeAgent, ScriptedDriver
from fake_backend import FakeBackend, fake_spec

from app import session as cmd
from app.desktop import DesktopView, _lerp_pose
from app.map_tiles import ZOOMS, MapTiles, offset_polyline, strip_polygon
from app.risk_monitor import RiskMonitor
from app.session import Session
from gtr2l.scenarios.frame import EgoState, Lane, RoadMap


@pytest.fixture
def live():
    spec = fake_spec(lane_change=True)
    view = DesktopView((1280, 720), window=False)
    monitor = RiskMonitor(None, spec, agent=FakeAgent(spec))
    s = Session(
        spec,
        seed=1,
        driver=ScriptedDriver([[0.3, 0.0]], human=True),
        views=[view],
        backend=FakeBackend(),
        risk_monitor=monitor,
    )
    s.sync_risk = True
    for _ in range(30):
        s.step()
    yield s, view
    monitor.close()


def region(surface, rect):
    return pygame.surfarray.array3d(surface.subsurface(rect)).copy()


def test_draws_frame_and_overlay_toggles(live):
    s, view = live
    risk_card = pygame.Rect(1280 - 314, 14, 300, 200)
    on = view.render(s.prev_frame, s.frame, 0.5, s.risk, s.hud())
    with_overlay = region(on, risk_card)
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_o, mod=0, unicode="o"))
    assert view.handle_events() == [] and view.overlay is False
    off = region(view.render(s.prev_frame, s.frame, 0.5, s.risk, s.hud()), risk_card)
    assert np.abs(with_overlay.astype(int) - off.astype(int)).sum() > 10000  # the risk card is gone


def test_help_overlay_and_key_commands(live):
    s, view = live
    before = region(view.render(s.prev_frame, s.frame, 1.0, s.risk, s.hud()), pygame.Rect(400, 200, 480, 300))
    keys = [pygame.K_F1, pygame.K_r, pygame.K_n, pygame.K_2, pygame.K_TAB, pygame.K_k, pygame.K_SPACE, pygame.K_UP]
    for k in keys:
        pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=k, mod=0, unicode=""))
    out = view.handle_events()
    assert out[:6] == [
        cmd.RESTART,
        cmd.NEXT_SEED,
        cmd.SCENARIO + "2",
        cmd.DRIVER + "next",
        cmd.DRIVER + "keyboard",
        cmd.PAUSE,
    ]
    assert out[6].type == pygame.KEYDOWN and out[6].key == pygame.K_UP  # driving keys go to the driver
    assert view.show_help
    after = region(view.render(s.prev_frame, s.frame, 1.0, s.risk, s.hud()), pygame.Rect(400, 200, 480, 300))
    assert np.abs(before.astype(int) - after.astype(int)).sum() > 10000
    view.replay = True
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHT, mod=0, unicode=""))
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_RIGHTBRACKET, mod=0, unicode=""))
    assert view.handle_events() == ["seek:5", "speed:up"]


def test_timeline_click_seeks(live):
    s, view = live
    view.replay = True
    hud = dict(
        s.hud(),
        timeline={"time": 10.0, "duration": 40.0, "speed": 2.0, "playing": True, "events": [(5.0, "collision")]},
    )
    view.render(s.prev_frame, s.frame, 1.0, s.risk, hud)
    bar = view.panels.timeline_rect
    pygame.event.post(pygame.event.Event(pygame.MOUSEBUTTONDOWN, button=1, pos=(bar.x + bar.w // 4, bar.centery)))
    (item,) = view.handle_events()
    assert item.startswith("seek-to-fraction:") and float(item.split(":")[1]) == pytest.approx(0.25, abs=0.01)


def test_interpolation_takes_the_short_way_round():
    a = EgoState(x=0.0, y=0.0, speed=1, accel=0, heading=3.1)
    b = EgoState(x=1.0, y=2.0, speed=1, accel=0, heading=-3.1)
    x, y, h = _lerp_pose(a, b, 0.5)
    assert (x, y) == pytest.approx((0.5, 1.0))
    assert abs(math.remainder(h - math.pi, 2 * math.pi)) == pytest.approx(0.0, abs=1e-9)


def flat(points):
    return [c for p in points for c in p]


def test_offset_and_strip_hand_computed():
    assert flat(offset_polyline([(0, 0), (10, 0)], 2.0)) == pytest.approx([0, 2, 10, 2])
    # a right-angle corner: the mitred vertex sits at (d, d) off the corner on the inside
    corner = offset_polyline([(0, 0), (10, 0), (10, 10)], 1.0)
    assert corner[1] == pytest.approx((9.0, 1.0))
    assert flat(strip_polygon([(0, 0), (10, 0)], 4.0)) == pytest.approx([0, 2, 10, 2, 10, -2, 0, -2])


def test_tiles_paint_lanes_where_the_map_has_them():
    from app import theme

    rm = RoadMap("t", lanes=(Lane("e_0", ((0.0, 0.0), (100.0, 0.0)), 4.0),), bounds=(0, -10, 100, 10))
    tiles = MapTiles(rm)
    z = ZOOMS.index(4.0)
    screen = pygame.Surface((400, 200))
    ox, oy = 0, 100  # world (0, 0) at screen (0, 100)
    screen.fill((0, 0, 0))
    tiles.blit(screen, z, ox, oy)
    assert tuple(screen.get_at((200, 100)))[:3] == theme.ASPHALT  # on the lane
    assert tuple(screen.get_at((200, 40)))[:3] == theme.BACKGROUND  # 15 m off it
    assert tiles.tile(z, 5, 5) is None  # far from the map: nothing rendered


def test_every_registered_scenario_has_its_digit_key_and_the_help_lists_them(live):
    from app.hud import HELP, REPLAY_HELP
    from gtr2l.scenarios.registry import SCENARIOS

    _, view = live
    for spec in SCENARIOS.values():
        pygame.event.post(
            pygame.event.Event(pygame.KEYDOWN, key=getattr(pygame, f"K_{spec.paper_index}"), mod=0, unicode="")
        )
        assert view.handle_events() == [cmd.SCENARIO + str(spec.paper_index)]
    last = max(s.paper_index for s in SCENARIOS.values())
    assert (f"1 - {last}", f"scenario 1-{last}") in HELP
    assert any(key == "N / B" and "event" in what for key, what in REPLAY_HELP)  # replay's jumps (app/replay.py)


def test_the_f0_line_follows_the_agents_threshold(live):
    s, view = live
    hud = s.hud()
    low = view.render(s.prev_frame, s.frame, 1.0, s.risk, dict(hud, f0=0.2)).copy()
    high = view.render(s.prev_frame, s.frame, 1.0, s.risk, dict(hud, f0=0.8)).copy()
    series = view.panels.series_rect(low)
    assert np.abs(region(low, series).astype(int) - region(high, series).astype(int)).sum() > 1000
