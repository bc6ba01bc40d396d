"""Scenario 6 (highway-env backend): gym API, observation layout, determinism, emergencies, ego physics."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from gtr2l.agents.idm import IDMDriver
from gtr2l.scenarios import ScenarioError, get_spec, make_env
from gtr2l.scenarios.frame import COLLISION, EMERGENCY, GOAL, Control, Frame
from gtr2l.scenarios.highway import emergency as em
from gtr2l.scenarios.highway.backend import LANE_WIDTH, HighwayBackend
from gtr2l.scenarios.observation import ObservationLayout

SPEC = get_spec("highway")
A_MAX = SPEC.a_max


def idm_control(frame: Frame) -> Control:
    return IDMDriver(SPEC).control(frame)


def seed_with(kind: str, latest_arm: float = 12.0) -> int:
    """The first episode seed whose plan is `kind`, armed early (keeps the test short)."""
    backend = HighwayBackend(a_max=A_MAX)
    for seed in range(200):
        backend.reset(seed)
        if backend.plan.kind == kind and backend.plan.arm_time <= latest_arm:
            return seed
    raise AssertionError(f"no early {kind} in 200 seeds")


def run_until_emergency(backend: HighwayBackend, seed: int, max_steps: int = 800) -> Frame:
    frame = backend.reset(seed)
    for _ in range(max_steps):
        frame = backend.step(idm_control(frame))
        assert not frame.collided, "IDM collided before the emergency"
        if frame.has_event(EMERGENCY):
            return frame
    raise AssertionError(f"the {backend.plan.kind} emergency of seed {seed} did not fire in {max_steps} steps")


def test_spaces():  # check_env: tests/test_registered_envs.py
    env = gym.make("gtr2l/HighwayEmergency-v0")
    assert env.observation_space.shape == (27,)
    assert env.action_space.shape == (2,)
    env.close()


def test_observation_layout_has_goal_distance_at_26():
    env = make_env("highway")
    layout = ObservationLayout.for_spec(SPEC)
    assert layout.dim == 27 and layout.goal_index == 26 and layout.light_distance_index is None
    obs, info = env.reset(seed=3)
    frame = info["frame"]
    assert obs.shape == (27,) and obs.dtype == np.float32
    assert frame.goal_distance == pytest.approx(1000.0 - frame.ego.x)
    assert obs[26] == pytest.approx(2.0 * frame.goal_distance / SPEC.d_max - 1.0, abs=1e-6)
    assert obs[24] == pytest.approx(2.0 * frame.ego.speed / (2 * SPEC.v_max) - 1.0, abs=1e-6)
    obs2, *_ = env.step(np.array([0.0, 0.0]))
    assert obs2[26] < obs[26]  # the goal comes nearer
    env.close()


def test_reset_with_the_same_seed_replays_the_episode():
    env = make_env("highway")
    actions = np.random.default_rng(0).uniform(-1, 1, size=(40, 2)).astype(np.float32)

    def play(seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            obs, r, term, trunc, info = env.step(a)
            out.append(obs)
            if term or trunc:
                break
        return np.array(out), info["frame"].to_dict(), env.backend.plan

    a, b, c = play(11), play(11), play(12)
    assert np.array_equal(a[0], b[0]) and a[1] == b[1] and a[2] == b[2]
    assert not np.array_equal(a[0][0], c[0][0])
    env.close()


def test_seeds_select_both_kinds_and_traffic_size():
    backend = HighwayBackend(a_max=A_MAX)
    kinds, counts = set(), set()
    for seed in range(20):
        frame = backend.reset(seed)
        kinds.add(backend.plan.kind)
        counts.add(len(frame.actors))
        assert em.ARM_TIME[0] <= backend.plan.arm_time <= em.ARM_TIME[1]
        assert all(a.kind == "vehicle" and 40 / 3.6 - 1e-6 <= a.speed <= 70 / 3.6 + 1e-6 for a in frame.actors)
    assert kinds == {em.STOP, em.CUT_IN}
    assert min(counts) >= 15 and max(counts) <= 25 and len(counts) > 3


def test_sudden_stop_fires_at_the_recorded_time_and_the_lead_stands_still():
    backend = HighwayBackend(a_max=A_MAX)
    seed = seed_with(em.STOP)
    frame = run_until_emergency(backend, seed)
    rec = backend.emergency
    event = next(e for e in frame.events if e.kind == EMERGENCY)
    assert event.detail == "stop" and event.actor_id == rec.actor_id
    assert rec.fired_at == pytest.approx(frame.time) and rec.fired_at >= rec.armed_at - 1e-9
    assert em.STOP_GAP[0] <= rec.gap <= em.STOP_GAP[1]
    actor = next(a for a in frame.actors if a.id == rec.actor_id)
    assert abs(actor.y - frame.ego.y) < 1.0 and actor.x > frame.ego.x  # directly ahead in the ego's lane
    lowest = actor.speed
    for _ in range(int((actor.speed / backend.plan.decel + 1.0) / backend.dt)):
        frame = backend.step(idm_control(frame))
        actor = next(a for a in frame.actors if a.id == rec.actor_id)
        lowest = min(lowest, actor.speed)
    assert lowest <= 0.05
    # Driving on at full throttle ends in the standing car: a collision event naming it.
    for _ in range(300):
        frame = backend.step(Control(accel=SPEC.a_max))
        if frame.collided:
            break
    assert [e.actor_id for e in frame.events if e.kind == COLLISION] == [rec.actor_id]


def test_cut_in_enters_the_egos_lane_with_a_short_gap():
    backend = HighwayBackend(a_max=A_MAX)
    seed = seed_with(em.CUT_IN)
    frame = run_until_emergency(backend, seed)
    rec = backend.emergency
    assert [e.detail for e in frame.events if e.kind == EMERGENCY] == ["cut_in"]
    assert rec.fired_at == pytest.approx(frame.time) and rec.fired_at >= rec.armed_at - 1e-9
    assert abs(rec.gap - backend.plan.cut_in_gap) <= 1.0 + abs(rec.ego_speed - rec.actor_speed) * backend.dt
    actor = next(a for a in frame.actors if a.id == rec.actor_id)
    ego_lane_y = backend.ego.target_lane_index[2] * LANE_WIDTH
    assert abs(actor.y - ego_lane_y) > 0.5 * LANE_WIDTH  # it starts in the next lane
    for _ in range(40):  # the ego holds its speed; within 4 s the actor is in its lane (or has hit it)
        frame = backend.step(Control(accel=0.0))
        actor = next(a for a in frame.actors if a.id == rec.actor_id)
        if frame.collided or abs(actor.y - ego_lane_y) < 0.5:
            break
    assert frame.collided or abs(actor.y - ego_lane_y) < 0.5
    if frame.collided:
        assert [e.actor_id for e in frame.events if e.kind == COLLISION] == [rec.actor_id]
    else:
        assert 0.0 < actor.x - frame.ego.x - 0.5 * (actor.length + frame.ego.length) < 15.0  # just ahead


def test_env_reports_the_emergency_in_info_events():
    env = make_env("highway", emergency="stop")
    idm = IDMDriver(SPEC)
    obs, info = env.reset(seed=seed_with(em.STOP))
    seen = []
    for _ in range(80):
        obs, r, term, trunc, info = env.step(idm.act(info["frame"]))
        seen += [e for e in info["events"] if e["kind"] == EMERGENCY]
        if seen or term or trunc:
            break
    rec = env.backend.emergency
    assert len(seen) == 1 and seen[0]["detail"] == "stop" and seen[0]["actor_id"] == rec.actor_id
    assert rec.fired_at <= seen[0]["time"] < rec.fired_at + SPEC.decision_interval
    env.close()


def test_ego_speed_never_negative_and_acceleration_bounded():
    backend = HighwayBackend(a_max=A_MAX, vehicles=1, emergency="none")
    frame = backend.reset(5)
    for accel in [-50.0] * 60 + [50.0] * 20:
        prev = frame.ego.speed
        frame = backend.step(Control(accel=accel))
        assert frame.ego.speed >= 0.0
        assert -SPEC.a_max - 1e-9 <= frame.ego.accel <= SPEC.a_max + 1e-9
        assert frame.ego.speed - prev == pytest.approx(frame.ego.accel * backend.dt, abs=1e-9)
    assert frame.ego.accel == pytest.approx(SPEC.a_max)


def test_a_lane_change_takes_time_and_ends_in_the_next_lane():
    backend = HighwayBackend(a_max=A_MAX, vehicles=1, emergency="none")
    seed = next(s for s in range(50) if backend.reset(s).ego.lane_index < backend.lanes - 1)
    frame = backend.reset(seed)
    start = frame.ego.lane_index
    frame = backend.step(Control(accel=0.0, lane_change=+1))
    steps = 1
    assert frame.ego.lane_change == 1
    while frame.ego.lane_change != 0:
        frame = backend.step(Control(accel=0.0))
        steps += 1
        assert steps < 100
        assert abs(frame.ego.heading) < math.radians(30)
    assert steps > 10  # more than a second at 0.1 s steps
    assert frame.ego.lane_index == start + 1 and abs(frame.ego.y - (start + 1) * LANE_WIDTH) < 0.5
    # At the leftmost lane a further left request is ignored.
    backend.ego.target_lane_index = ("a", "b", backend.lanes - 1)
    backend.ego.request_lane_change(+1)
    assert backend.ego.target_lane_index[2] == backend.lanes - 1


def test_road_map_and_goal_event():
    backend = HighwayBackend(a_max=A_MAX, vehicles=1, emergency="none", goal_distance=30.0)
    frame = backend.reset(2)
    rmap = backend.road_map()
    assert len(rmap.lanes) == 4 and all(ln.width == LANE_WIDTH for ln in rmap.lanes)
    assert rmap.goal == (30.0, frame.ego.y) and rmap.route[-1] == rmap.goal
    assert rmap.bounds[0] < 0.0 < 30.0 < rmap.bounds[2]
    goals = 0
    for _ in range(60):
        frame = backend.step(Control(accel=0.0))
        goals += frame.has_event(GOAL)
    assert goals == 1 and frame.goal_distance == 0.0


@pytest.mark.parametrize("options", [{"emergency": "meteor"}, {"lanes": 1}, {"vehicles": 0}, {"flow": "2"}])
def test_bad_options_name_the_choice(options):
    with pytest.raises(ScenarioError):
        HighwayBackend(a_max=A_MAX, **options)


def test_vectorised_neighbour_search_matches_highway_env():
    from highway_env.road.road import Road

    backend = HighwayBackend(a_max=A_MAX)
    frame = backend.reset(7)
    for _ in range(30):
        frame = backend.step(idm_control(frame))
    road = backend.road
    for v in road.vehicles:
        for lane_index in road.network.all_side_lanes(v.lane_index):
            assert road.neighbour_vehicles(v, lane_index) == Road.neighbour_vehicles(road, v, lane_index)
