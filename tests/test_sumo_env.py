"""The SUMO scenarios as gymnasium environments: determinism, collisions, goal, crash recovery.

gymnasium's check_env runs over every registered id in tests/test_registered_envs.py."""

import numpy as np
import pytest

from gtr2l.scenarios import make_env
from gtr2l.scenarios.sumo.layouts import LAYOUTS

SUMO_SCENARIOS = list(LAYOUTS)


def _action(env, acc: float, lane: float = 0.0) -> np.ndarray:
    a = np.zeros(env.action_space.shape, dtype=np.float32)
    a[0] = acc
    if a.shape[0] > 1:
        a[1] = lane
    return a


def _trajectory(env, seed: int, steps: int = 12):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for k in range(steps):
        obs, reward, term, trunc, info = env.step(_action(env, 0.4 * np.sin(k / 2.0)))
        out.append(np.append(obs, reward))
        if term or trunc:
            break
    return out


@pytest.mark.parametrize("name", SUMO_SCENARIOS)
def test_same_seed_same_trajectory_and_seeds_differ(name):
    env = make_env(name)
    try:
        a, b, c = _trajectory(env, 11), _trajectory(env, 11), _trajectory(env, 12)
        assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
        assert len(a) != len(c) or not all(np.array_equal(x, y) for x, y in zip(a, c))
    finally:
        env.close()


def test_full_throttle_into_traffic_collides():
    env = make_env("left-turn", flow="2")
    try:
        hits = []
        for seed in range(4):
            env.reset(seed=seed)
            for _ in range(40):
                _, reward, term, trunc, info = env.step(_action(env, 1.0))
                if term or trunc:
                    break
            if info["collision"]:
                assert term and info["cost"] == 1.0 and info["episode"]["collision"]
                assert reward == pytest.approx(info["task_reward"] - 1.0)
                assert any(e["kind"] == "collision" for e in info["events"])
                hits.append(seed)
        assert hits, "full throttle through a flow-2 junction never collided in 4 seeds"
    finally:
        env.close()


def test_goal_reached_ends_the_episode():
    env = make_env("left-turn", flow="1", warmup=0.0)  # no traffic yet at the junction
    try:
        env.reset(seed=0)
        for _ in range(80):
            _, _, term, trunc, info = env.step(_action(env, 0.3))
            if term or trunc:
                break
        assert term and info["goal"] and info["episode"]["success"] and not info["collision"]
        assert info["frame"].goal_distance == 0.0
    finally:
        env.close()


def test_frames_report_ego_and_route_progress():
    env = make_env("left-turn")
    try:
        _, info = env.reset(seed=1)
        f0 = info["frame"]
        assert f0.time == 0.0 and f0.ego.speed == pytest.approx(8.0) and f0.ego.route_progress == 0.0
        _, _, _, _, info = env.step(_action(env, 0.5))
        f1 = info["frame"]
        assert f1.time == pytest.approx(0.5) and f1.step == 5
        assert f1.ego.accel == pytest.approx(1.5, abs=1e-6)  # 0.5 * a_max, applied exactly
        assert f1.ego.speed == pytest.approx(8.75)
        assert f1.ego.route_progress == pytest.approx(f0.goal_distance - f1.goal_distance)
        assert all(a.id != "ego" for a in f1.actors)
    finally:
        env.close()
