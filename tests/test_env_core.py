"""DrivingEnv over a fake backend: action mapping, reward/cost equations, termination, determinism."""

import math

import numpy as np
import pytest
from fake_backend import fake_spec
from gymnasium.utils.env_checker import check_env

from gtr2l.scenarios import get_spec
from gtr2l.scenarios.env import DrivingEnv, action_to_control, control_to_action
from gtr2l.scenarios.frame import Control, EgoState, Frame
from gtr2l.scenarios.reward import outcome


def test_action_mapping_thirds():
    spec = fake_spec(lane_change=True)
    assert action_to_control(np.array([0.5, 0.5]), spec) == Control(accel=0.5 * spec.a_max, lane_change=1)
    assert action_to_control(np.array([-2.0, -0.4]), spec) == Control(accel=-spec.a_max, lane_change=-1)
    assert action_to_control(np.array([0.0, 0.3]), spec).lane_change == 0
    for lc in (-1, 0, 1):
        back = action_to_control(control_to_action(Control(1.2, lc), spec), spec)
        assert back.accel == pytest.approx(1.2) and back.lane_change == lc


def test_reward_and_cost_hand_computed():
    frame = Frame(time=1.0, step=10, ego=EgoState(0, 0, speed=8.0, accel=0, heading=0), goal_distance=100.0)
    s1 = get_spec("left-turn")  # omega1 = 10, no goal reward
    o = outcome(frame, s1, collision=True, violation=False, goal=False)
    assert o.task_reward == pytest.approx(0.8) and o.cost == 1.0 and o.reward == pytest.approx(-0.2)
    s3 = get_spec("two-signals")  # omega1 = 5, d_max = 800
    o = outcome(frame, s3, collision=True, violation=True, goal=False)
    assert o.task_reward == pytest.approx(8 / 5 - math.log(1 + 100 / 800))
    assert o.cost == 2.0 and o.reward == pytest.approx(o.task_reward - 2.0)
    assert outcome(frame, s3, False, False, goal=True).task_reward == pytest.approx(1.6 + 100.0)


def test_check_env_and_determinism():
    env = DrivingEnv(fake_spec(lane_change=True))
    check_env(env, skip_render_check=True)
    actions = [np.array([0.3, 0.0]), np.array([1.0, 0.9]), np.array([-0.5, -0.9])] * 5
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        traj = [obs]
        for a in actions:
            obs, *_ = env.step(a)
            traj.append(obs)
        runs.append(np.stack(traj))
    assert np.array_equal(runs[0], runs[1])


def test_collision_terminates_with_cost():
    env = DrivingEnv(fake_spec(), n_cars=1)
    env.reset(seed=0)
    for _ in range(60):
        _, r, term, trunc, info = env.step(np.array([1.0]))
        if term:
            break
    assert term and info["collision"] and info["cost"] == 1.0 and not info["episode"]["success"]
    assert any(e["kind"] == "collision" for e in info["events"])
