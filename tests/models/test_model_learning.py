"""What the world model learns: aleatoric noise, epistemic spread off the data, K-level gain, barrier vs risk."""

import numpy as np
import pytest
import torch
from wm_helpers import noisy_1d, reacting_pair, t

from gtr2l.models import Barrier, StateSemantics, WorldModel, WorldModelConfig

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def one_d_model():
    torch.manual_seed(0)
    s, a, nxt = noisy_1d(3000, noise=0.1, rng=np.random.default_rng(0))
    wm = WorldModel(1, 1, None, WorldModelConfig(hidden=(64, 64), game_reasoning=False, max_epochs=40))
    stats = wm.fit(s, a, nxt, np.zeros(len(s)))
    return wm, stats


def test_fit_reports_per_level_losses(one_d_model):
    _, stats = one_d_model
    assert stats["n_train"] + stats["n_holdout"] == 3000 and stats["n_holdout"] == 600
    assert stats["updates"] >= stats["epochs"] >= 1
    assert len(stats["holdout_nll"]) == len(stats["train_nll"]) == len(stats["holdout_mse"]) == 1
    assert stats["holdout_mse"][0] < 0.02  # true noise variance is 0.01


def test_aleatoric_std_matches_the_true_noise(one_d_model):
    wm, _ = one_d_model
    grid = torch.linspace(-0.9, 0.9, 50).unsqueeze(1)
    with torch.no_grad():
        p = wm.predict(grid, torch.zeros_like(grid))
    std = p.aleatoric_var_obs.sqrt().mean().item()
    assert std == pytest.approx(0.1, rel=0.2)


def test_epistemic_variance_is_higher_far_from_the_data(one_d_model):
    wm, _ = one_d_model
    inside = torch.linspace(-0.9, 0.9, 50).unsqueeze(1)
    far = torch.tensor([[-3.0], [3.0], [4.0]])
    with torch.no_grad():
        e_in = wm.predict(inside, torch.zeros_like(inside)).epistemic_var.mean()
        e_far = wm.predict(far, torch.zeros_like(far)).epistemic_var.min()
    assert e_far > 10 * e_in


def test_level_one_beats_level_zero_when_the_other_agent_reacts_to_the_ego():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    s, a, nxt = reacting_pair(3000, rng)
    wm = WorldModel(2, 1, None, WorldModelConfig(hidden=(16, 16), levels=2, ensemble_size=3, max_epochs=30))
    stats = wm.fit(s, a, nxt, np.zeros(len(s)))
    ts, ta, tn = (t(x) for x in reacting_pair(2000, rng))
    with torch.no_grad():
        err = [((wm.predict(ts, ta, level=k).next_obs - tn) ** 2).mean().item() for k in (0, 1)]
    assert err[1] < 0.9 * err[0]
    assert stats["holdout_mse"][1] < stats["holdout_mse"][0]


def test_cost_head_learns_the_collision_probability():
    torch.manual_seed(0)
    rng = np.random.default_rng(1)
    s = rng.uniform(-1, 1, (3000, 1))
    a = rng.uniform(-1, 1, (3000, 1))
    p_true = 1 / (1 + np.exp(-6 * (s[:, 0] + a[:, 0])))  # collisions when s + a is large
    cost = (rng.uniform(size=3000) < p_true).astype(np.float32) * 2.0  # collision + violation = 2 -> prob 1
    wm = WorldModel(1, 1, None, WorldModelConfig(hidden=(32, 32), game_reasoning=False, max_epochs=30))
    wm.fit(s, a, s, cost)
    with torch.no_grad():
        c = wm.predict(torch.tensor([[-0.8], [0.0], [0.8]]), torch.tensor([[-0.8], [0.0], [0.8]])).cost
    assert c[0] < 0.1 and c[2] > 0.9 and 0.2 < c[1] < 0.8


class FixedRisk:
    """A stand-in world model whose risk is known: f = (s0 + 1) / 2."""

    def risk(self, obs, act):
        class R:
            f = (obs[:, 0] + 1) / 2

        return R


@pytest.mark.parametrize("w", [1.0, 3.0])
def test_barrier_learns_the_closed_form_optimum_of_its_objective(w):
    torch.manual_seed(0)
    bar = Barrier(2, StateSemantics(), WorldModelConfig(barrier_lr=1e-2, barrier_reach_weight=w))
    for _ in range(600):
        obs = torch.rand(128, 2) * 2 - 1
        bar.update(obs, torch.zeros(128, 1), FixedRisk())
    grid = torch.stack([torch.linspace(-0.9, 0.9, 19), torch.zeros(19)], 1)
    f = (grid[:, 0] + 1) / 2
    with torch.no_grad():
        b = bar(grid)
    assert torch.allclose(b, f / (f + w * (1 - f)), atol=0.06)  # b* = f / (f + w (1 - f))
    assert (b[1:] > b[:-1]).all()  # rises with risk
    assert b[0] < 0.2  # and is not stuck at one end


def test_barrier_rises_with_the_world_models_risk():
    """End to end: collisions when the one road user is close; the learned b is larger there."""
    torch.manual_seed(0)
    rng = np.random.default_rng(2)
    sem = StateSemantics(distance_indices=(0,), speed_indices=(1,), ego_speed_index=2, v_max=10.0, sensor_range=200.0)
    n = 3000
    obs = np.stack([rng.uniform(-1, 0.9, n), rng.uniform(-1, 0, n), rng.uniform(-0.5, 0.5, n)], 1)
    act = rng.uniform(-1, 1, (n, 1))
    metres = (obs[:, 0] + 1) * 100
    cost = (rng.uniform(size=n) < np.exp(-metres / 15)).astype(np.float32)  # near -> likely collision
    nxt = obs + 0.01 * rng.standard_normal(obs.shape)
    cfg = WorldModelConfig(hidden=(32, 32), ensemble_size=3, max_epochs=20, barrier_lr=1e-2)
    wm = WorldModel(3, 1, sem, cfg)
    wm.fit(obs, act, nxt, cost)
    bar = Barrier(3, sem, cfg)
    for _ in range(300):
        idx = rng.integers(0, n, 128)
        bar.update(t(obs[idx]), t(act[idx]), wm)
    probe = torch.tensor([[-0.98, -0.5, 0.0], [-0.9, -0.5, 0.0], [0.0, -0.5, 0.0], [0.8, -0.5, 0.0]])
    with torch.no_grad():
        f = wm.risk(probe, torch.zeros(4, 1)).f
        b = bar(probe)
    assert f[0] > f[2] and f[0] > f[3]  # the model sees the risk at 2 m
    assert b[0] > b[2] + 0.1 and b[0] > b[3] + 0.1 and b[1] > b[3]
