"""benchmarks/risk_foresight.py: the distance it reads from an observation, by hand, and a rollout's shape."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_nearest_distance_by_hand(load_benchmark):
    mod = load_benchmark("risk_foresight")
    obs = np.zeros((2, 8))
    obs[0, [0, 4]] = [-0.5, 0.0]  # (d + 1) / 2 * 40 m: 10 m and 20 m
    obs[1, [0, 4]] = [1.0, 1.0]  # nobody: the sensor range
    from gtr2l.models import StateSemantics

    sem = StateSemantics(distance_indices=(0, 4), sensor_range=40.0)
    assert mod.nearest_distance(obs, sem) == pytest.approx([10.0, 40.0])


def test_rollout_follows_the_model_step_by_step(load_benchmark):
    from gtr2l.agents import load_agent

    mod = load_benchmark("risk_foresight")
    agent = load_agent(ROOT / "gtr2l" / "pretrained" / "left-turn.pt")
    obs0 = np.zeros(agent.obs_dim, dtype=np.float32)
    acts = np.stack([np.full(agent.act_dim, 0.5), np.full(agent.act_dim, -0.5)]).astype(np.float32)
    states, costs = mod.rollout(agent.world_model, obs0, acts)
    assert states.shape == (2, agent.obs_dim) and costs.shape == (2,)
    first = agent.world_model.predict(obs0, acts[0])
    np.testing.assert_allclose(states[0], first.next_obs.detach().numpy(), rtol=1e-6)
    second = agent.world_model.predict(first.next_obs.detach(), acts[1])
    assert costs[1] == pytest.approx(float(second.cost.detach()))
