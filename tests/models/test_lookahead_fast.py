"""The numpy fast path of the lookahead against the plain path (WorldModel.lookahead), field by field, and the
RiskMonitor's fast and plain paths against each other on a real (shipped) checkpoint."""

from pathlib import Path

import numpy as np
import pytest
import torch
from wm_helpers import ONE_USER

from gtr2l.models import WorldModel, WorldModelConfig
from gtr2l.models.lookahead_fast import FastLookahead

torch.set_num_threads(1)
FIELDS = ("next_obs", "var_obs", "cost", "sigma_hat", "aleatoric", "epistemic", "risk", "first_risk")
PRETRAINED = Path(__file__).resolve().parents[2] / "gtr2l" / "pretrained"


def trained_model(**cfg) -> WorldModel:
    """A small 2-level model fitted a little on a one-user system, so its outputs are not all alike."""
    torch.manual_seed(0)
    wm = WorldModel(
        4, 2, ONE_USER, WorldModelConfig(**{"hidden": (16, 16), "ensemble_size": 3, "max_epochs": 2, **cfg})
    )
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (300, 4)).astype(np.float32)
    act = rng.uniform(-1, 1, (300, 2)).astype(np.float32)
    nxt = obs + 0.05 * np.c_[act[:, :1], np.zeros((300, 1)), act[:, 1:], np.zeros((300, 1))]
    wm.fit(obs, act, nxt, (obs[:, 0] < -0.6).astype(np.float32), max_updates=40)
    return wm


def assert_same(plain, fast):
    assert torch.equal(plain.m_star, fast.m_star) and torch.equal(plain.valid, fast.valid)
    for name in FIELDS:
        a, b = getattr(plain, name), getattr(fast, name)
        assert a.shape == b.shape, name
        assert torch.allclose(a, b, rtol=1e-4, atol=1e-5), (name, float((a - b).abs().max()))


@pytest.mark.parametrize(
    "cfg, kw",
    [
        ({}, {}),
        ({}, {"shared_horizon": True, "roll_rows": 2}),
        ({}, {"steps": 4}),
        ({}, {"level": 0}),
        ({"risk_levels": "top"}, {}),
        ({"kappa_floor": 0.3, "u2": 20.0}, {}),
        ({"warning_steps": 3}, {"roll_rows": 3}),
        ({"adaptive_horizon": False, "game_reasoning": False}, {}),
    ],
)
def test_fast_lookahead_equals_the_plain_path(cfg, kw):
    wm = trained_model(**cfg)
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (6, 4)).astype(np.float32)
    obs[1, 0] = 1.0  # nobody in range: κ = 0
    act = rng.uniform(-1, 1, (6, 2)).astype(np.float32)
    assert_same(wm.lookahead(obs, act, **kw), FastLookahead(wm)(obs, act, **kw))


def test_fast_lookahead_with_a_policy_after_the_first_action():
    wm = trained_model()
    policy = lambda o: torch.tanh(o[:, :2] * 3.0)  # noqa: E731  (any deterministic state -> action map)
    obs = np.random.default_rng(2).uniform(-1, 1, (4, 4)).astype(np.float32)
    act = np.zeros((4, 2), dtype=np.float32)
    plain, fast = wm.lookahead(obs, act, steps=4, policy=policy), FastLookahead(wm)(obs, act, steps=4, policy=policy)
    assert_same(plain, fast)
    held = wm.lookahead(obs, act, steps=4)
    assert not torch.allclose(plain.next_obs[-1], held.next_obs[-1])  # the policy did take over


def test_fast_lookahead_is_a_snapshot_until_refreshed():
    wm = trained_model()
    fast = FastLookahead(wm)
    obs, act = np.zeros((1, 4), dtype=np.float32), np.zeros((1, 2), dtype=np.float32)
    with torch.no_grad():
        wm.levels[0].head.bias.add_(0.5)
    assert not torch.allclose(fast(obs, act).cost, wm.lookahead(obs, act).cost)
    fast.refresh()
    assert_same(wm.lookahead(obs, act), fast(obs, act))


@pytest.mark.parametrize("warning", [None, (4, "hold"), (3, "policy")])
def test_risk_monitor_fast_and_plain_paths_agree_on_a_shipped_checkpoint(warning):
    from app.risk_monitor import RiskMonitor
    from gtr2l.agents import load_agent
    from gtr2l.scenarios import make_env

    env = make_env("highway")
    agent = load_agent(PRETRAINED / "highway.pt", env.scenario)
    if warning is not None:
        agent.world_model.config.warning_steps, agent.config.warning_rollout = warning
    agent.config.shield_threshold = 0.0  # the shadow's shield runs on every step: its candidates are compared too
    fast = RiskMonitor(None, env.scenario, agent=agent, fast=True)
    plain = RiskMonitor(None, env.scenario, agent=agent, fast=False)
    assert fast.fast and not plain.fast
    try:
        obs, info = env.reset(seed=3)
        for step in range(6):
            frame, action = info["frame"], np.array([0.3, 0.0], dtype=np.float32)
            agent.shield_rng.manual_seed(step)
            a = fast.compute(frame, obs, action, shadow=True)
            agent.shield_rng.manual_seed(step)
            b = plain.compute(frame, obs, action, shadow=True)
            for name in ("f", "cost", "sigma", "aleatoric", "epistemic", "p_path", "p_collision", "shadow_f"):
                assert getattr(a, name) == pytest.approx(getattr(b, name), abs=1e-5), name
            assert (a.m_star, a.alarm, a.lead_s) == (b.m_star, b.alarm, b.lead_s)
            assert np.allclose(a.path, b.path, atol=1e-3) and np.allclose(a.shadow_action, b.shadow_action, atol=1e-5)
            assert a.actor_risk.keys() == b.actor_risk.keys()
            assert all(abs(a.actor_risk[k] - b.actor_risk[k]) < 1e-5 for k in a.actor_risk)
            if warning is not None:
                assert a.m_star == warning[0]
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    finally:
        env.close()
