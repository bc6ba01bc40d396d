"""The shared observation builder: sector assignment, normalisation, layout per scenario."""

import math

import numpy as np
import pytest

from gtr2l.scenarios import get_spec
from gtr2l.scenarios.frame import EgoState, Frame, LightState, RoadUser
from gtr2l.scenarios.observation import EMPTY_SECTOR, ObservationLayout, build_observation, distance_to_metres


def _frame(actors=(), heading=0.0, lights=(), goal=math.inf, speed=10.0):
    return Frame(
        time=0.0,
        step=0,
        ego=EgoState(x=0.0, y=0.0, speed=speed, accel=0.0, heading=heading),
        actors=tuple(actors),
        lights=tuple(lights),
        goal_distance=goal,
    )


def _car(i, x, y, speed=5.0, heading=0.0):
    return RoadUser(id=str(i), kind="vehicle", x=x, y=y, speed=speed, heading=heading, length=4.5, width=1.8)


@pytest.mark.parametrize(
    "name,dim",
    [
        ("left-turn", 26),
        ("crossing", 26),
        ("two-signals", 29),
        ("composite", 29),
        ("ped-left-turn", 27),
        ("highway", 27),
    ],
)
def test_dimensions(name, dim):
    spec = get_spec(name)
    assert spec.obs_dim == dim
    assert build_observation(_frame(), spec).shape == (dim,)


def test_empty_sectors_are_far_and_still():
    obs = build_observation(_frame(), get_spec("left-turn"))
    assert np.allclose(obs[:24], np.tile(EMPTY_SECTOR, 6))


def test_sectors_are_ego_relative_and_hand_computed():
    spec = get_spec("left-turn")
    # ego faces north (heading pi/2): a car 20 m north is "front", one 30 m west (left) and 5 m north is front-left
    actors = [_car(1, 0.0, 20.0, speed=spec.v_max, heading=math.pi / 2), _car(2, -30.0, 5.0, heading=math.pi)]
    obs = build_observation(_frame(actors, heading=math.pi / 2), spec)
    assert obs[0] == pytest.approx(2 * 20 / 200 - 1)  # d
    assert obs[1] == pytest.approx(0.0)  # straight ahead
    assert obs[2] == pytest.approx(0.0)  # v = v_max -> 2*v_max/(2 v_max)... = 0
    assert obs[3] == pytest.approx(0.0)  # same heading
    d = math.hypot(30, 5)
    assert obs[8] == pytest.approx(2 * d / 200 - 1)
    assert obs[9] == pytest.approx(math.atan2(30, 5) / math.pi, abs=1e-6)  # bearing to the left, ahead
    assert obs[11] == pytest.approx(0.5)  # heading west vs ego north: +pi/2
    assert np.allclose(obs[4:8], EMPTY_SECTOR)


def test_nearest_wins_and_range_cut():
    spec = get_spec("left-turn")
    obs = build_observation(_frame([_car(1, 50, 0), _car(2, 30, 0.5), _car(3, -250, 0)]), spec)
    assert distance_to_metres(obs[0]) == pytest.approx(math.hypot(30, 0.5), rel=1e-5)
    assert np.allclose(obs[4:8], EMPTY_SECTOR)  # the car 250 m behind is out of range


def test_goal_and_light_features():
    spec = get_spec("two-signals")
    lay = ObservationLayout.for_spec(spec)
    obs = build_observation(
        _frame(goal=400.0, lights=[LightState("a", 0, 0, "r", 50.0), LightState("b", 0, 0, "g", -10.0)]), spec
    )
    assert obs[lay.goal_index] == pytest.approx(2 * 400 / 800 - 1)
    assert obs[lay.light_distance_index] == pytest.approx(2 * 50 / 200 - 1)
    assert obs[lay.light_phase_index] == 1.0  # red; the passed green light is ignored


def test_soonest_sector_choice_by_hand():
    """S1-S5 fill a sector with the road user that reaches the ego soonest: distance / (closing speed + 1 m/s),
    one just passing by last; with no one closing in, that is the nearest (the paper's rule, kept on S6)."""
    from gtr2l.scenarios.observation import sector_users

    # ego at the origin heading east at 10 m/s. Front-left sector (dx > 0, dy > 2):
    #   A: 12 m ahead, 3.2 m left, oncoming at 10 m/s -> relative velocity (-20, 0); it reaches its closest point
    #      (3.2 m away, > 2.5 m) in 0.6 s (< 1 s): passing by, ranked last.
    #   B: 40 m ahead, 3.2 m left, oncoming at 10 m/s: closing at 20 * 40 / hypot(40, 3.2) = 19.94 m/s,
    #      rank 40.13 / 20.94 = 1.92 s.
    #   C: 20 m ahead, 10 m left, standing: closing at 10 * 20 / hypot(20, 10) = 8.94 m/s, rank 22.36 / 9.94 = 2.25 s.
    a = _car("A", 12.0, 3.2, speed=10.0, heading=math.pi)
    b = _car("B", 40.0, 3.2, speed=10.0, heading=math.pi)
    c = _car("C", 20.0, 10.0, speed=0.0)
    frame = _frame([a, b, c])
    assert frame.actors[sector_users(frame, "nearest")[2][0]].id == "A"
    assert frame.actors[sector_users(frame, "soonest")[2][0]].id == "B"
    frame = _frame([a, c])  # without B: C (2.25 s) before the passing A
    assert frame.actors[sector_users(frame, "soonest")[2][0]].id == "C"
    frame = _frame([a])  # alone, the passing car still fills its sector
    assert frame.actors[sector_users(frame, "soonest")[2][0]].id == "A"
    # nobody closing (all drive away as fast as the ego): soonest is the nearest
    still = _frame([_car(1, 30.0, 5.0, speed=10.0), _car(2, 60.0, 5.0, speed=10.0)])
    assert sector_users(still, "soonest") == sector_users(still, "nearest")
    assert get_spec("left-turn").sector_choice == "soonest" and get_spec("highway").sector_choice == "nearest"


def test_arc_sector_band_by_hand():
    """On a curve, "arc" puts the car ahead on the ego's own arc in the front sector (S4's roundabout); a car
    in the next lane of the same curve stays a side user, and oncoming or crossing users keep the straight band.
    """
    from gtr2l.scenarios.observation import lateral_offset, sector_users

    # ego at the origin heading east on a left-hand circle of radius 28 m: a point 30 degrees along it lies at
    # (28 sin 30, 28 (1 - cos 30)) = (14.0, 3.751) heading 30 degrees; 14.0 * tan 15 = 3.751 -> offset 0.
    ahead = _car("ahead", 14.0, 3.751, speed=8.0, heading=math.radians(30))
    assert lateral_offset(14.0, 3.751, math.radians(30), "arc") == pytest.approx(0.0, abs=1e-3)
    assert lateral_offset(14.0, 3.751, math.radians(30), "straight") == pytest.approx(3.751)
    # the next lane in, radius 24.8 m, 30 degrees along: (12.4, 3.323 + 3.2 = 6.523); offset 6.523 - 12.4 tan 15
    # = 3.20 m: front-left under both bands
    inner = _car("inner", 12.4, 6.523, speed=8.0, heading=math.radians(30))
    assert lateral_offset(12.4, 6.523, math.radians(30), "arc") == pytest.approx(
        6.523 - 12.4 * math.tan(math.radians(15))
    )
    # an oncoming car 3.5 m left (heading 180 degrees, beyond ARC_MAX_HEADING) keeps its straight offset
    assert lateral_offset(20.0, 3.5, math.pi, "arc") == 3.5
    frame = _frame([ahead, inner])
    assert frame.actors[sector_users(frame, "soonest", "arc")[0][0]].id == "ahead"
    assert frame.actors[sector_users(frame, "soonest", "arc")[2][0]].id == "inner"
    assert sector_users(frame, "soonest", "straight")[0] is None  # straight: both left, the car ahead hidden
    assert get_spec("composite").sector_band == "arc" and get_spec("left-turn").sector_band == "straight"
