"""WorldModel as a whole: K-level wiring, imagination with per-state m*, ablation switches, save/load, inputs."""

import copy

import numpy as np
import pytest
import torch
from wm_helpers import ONE_USER, speed_feature, t

from gtr2l.errors import UserError
from gtr2l.models import Barrier, WorldModel, WorldModelConfig
from gtr2l.models.ensemble import cost_nll, gaussian_nll
from gtr2l.models.world_model import Imagination

torch.set_num_threads(1)

SMALL = dict(hidden=(16, 16), ensemble_size=3, max_epochs=3)


def traffic_data(n=600, seed=0):
    """[d, v_other, v_ego, extra] with one road user; collisions when it is close."""
    rng = np.random.default_rng(seed)
    obs = np.stack(
        [rng.uniform(-1, 0.5, n), rng.uniform(-1, 0, n), rng.uniform(-1, 0, n), rng.uniform(-1, 1, n)], 1
    ).astype(np.float32)
    act = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    nxt = obs + 0.02 * act + 0.01 * rng.standard_normal(obs.shape).astype(np.float32)
    cost = (obs[:, 0] < -0.7).astype(np.float32)  # within 30 m
    return obs, act, nxt, cost


def fitted(**cfg):
    torch.manual_seed(0)
    wm = WorldModel(4, 1, ONE_USER, WorldModelConfig(**{**SMALL, **cfg}))
    wm.fit(*traffic_data())
    return wm


def policy(obs):
    return torch.tanh(obs[:, 3:4])


# --- K levels ---------------------------------------------------------------------------------------------------
def test_k_levels_are_chained_ensembles():
    wm = fitted(levels=3)
    assert wm.n_levels == 3
    assert wm.levels[0].in_dim == 5 and wm.levels[1].in_dim == 5 + 4 + 1 and wm.levels[2].in_dim == 10
    obs, act, _, _ = traffic_data(8)
    levels = [wm.predict(obs, act, level=k) for k in range(3)]
    assert not torch.allclose(levels[2].next_obs, levels[0].next_obs)
    # risk_levels="all" (default): the mixture pools all K·N components, so its mean and ĉ are the level means'
    pooled = wm.predict(obs, act)
    assert torch.allclose(pooled.next_obs, sum(p.next_obs for p in levels) / 3, atol=1e-5)
    assert torch.allclose(pooled.cost, sum(p.cost for p in levels) / 3, atol=1e-6)
    # and Eq. 8's epistemic variance is over members and levels: at least the spread of the level means
    level_spread = torch.stack([p.next_obs for p in levels]).var(0, unbiased=False)
    assert torch.all(pooled.epistemic_var_obs.sum(-1) >= level_spread.sum(-1) - 1e-6)
    wm.config.risk_levels = "top"
    assert torch.allclose(wm.predict(obs, act).next_obs, levels[2].next_obs)
    with pytest.raises(ValueError, match="level 5"):
        wm.predict(obs, act, level=5)


def test_game_reasoning_off_uses_level_zero_only():
    wm = fitted(game_reasoning=False, levels=3)
    assert wm.n_levels == 1
    obs, act, _, _ = traffic_data(8)
    assert torch.equal(wm.predict(obs, act).next_obs, wm.predict(obs, act, level=0).next_obs)
    assert len(wm.fit(*traffic_data())["holdout_nll"]) == 1


def test_prediction_shapes_and_ranges():
    wm = fitted()
    obs, act, _, _ = traffic_data(32)
    p = wm.predict(obs, act)
    assert p.next_obs.shape == p.next_obs_sample.shape == p.aleatoric_var_obs.shape == (32, 4)
    for v in (p.cost, p.aleatoric_var, p.epistemic_var, p.kappa, p.sigma_hat, p.risk):
        assert v.shape == (32,)
    assert ((p.cost >= 0) & (p.cost <= 1) & (p.sigma_hat >= 0) & (p.sigma_hat < 1)).all()
    assert ((p.risk >= 0) & (p.risk <= 1)).all()
    single = wm.predict(obs[0], act[0])  # one state without a batch dim
    assert single.next_obs.shape == (4,) and single.risk.shape == ()


def test_risk_is_differentiable_in_the_action():
    wm = fitted()
    obs, act, _, _ = traffic_data(16)
    a = t(act).requires_grad_(True)
    wm.risk(t(obs), a).f.sum().backward()
    assert a.grad is not None and torch.isfinite(a.grad).all() and a.grad.abs().sum() > 0


# --- imagination ----------------------------------------------------------------------------------------------
def test_each_start_state_runs_its_own_m_star():
    wm = fitted(u2=20.0, m_base=6.0, m_max=6, stop_on_cost=None)
    obs, _, _, _ = traffic_data(64, seed=3)
    obs[:32, 3] = 40.0  # far outside the data: high σ̂, short horizon
    img = wm.imagine(obs, policy)
    expected = wm.risk(t(obs), policy(t(obs))).m_star
    assert torch.equal(img.m_star, expected)
    assert img.m_star.unique().numel() > 1  # the batch really mixes horizons
    assert torch.equal(img.valid.sum(0), img.m_star)  # valid rows = own m*, from step 0 on
    assert img.obs.shape[:2] == (int(img.m_star.max()), 64)
    flat = img.flat()
    assert flat["obs"].shape == (int(img.m_star.sum()), 4) and flat["act"].shape[1] == 1
    # steps chain: next_obs of step k is obs of step k+1
    assert torch.equal(img.next_obs[:-1], img.obs[1:])
    last = img.valid.sum(0) - 1
    assert torch.equal(img.final_risk(), img.risk[last, torch.arange(64)])


def test_imagination_stops_after_an_unsafe_step():
    wm = fitted(adaptive_horizon=False, m_base=4.0, m_max=4, stop_on_cost=0.5, max_epochs=200)
    obs0, act0, _, _ = traffic_data()
    c0 = wm.predict(obs0, act0).cost
    assert c0[obs0[:, 0] < -0.8].min() > 0.5 and c0[obs0[:, 0] > -0.6].max() < 0.5  # learned where it collides
    obs, _, _, _ = traffic_data(20)
    obs[:10, 0] = -0.98  # 2 m from the road user: predicted collision
    img = wm.imagine(obs, policy)
    assert img.done[0, :10].all() and not img.valid[1:, :10].any()  # ended after their first step
    assert img.valid[:, 10:].sum(0).min() >= 1


def test_adaptive_horizon_off_uses_m_base():
    wm = fitted(adaptive_horizon=False, m_base=3.0, stop_on_cost=None)
    obs, _, _, _ = traffic_data(16)
    obs[:8, 3] = 40.0
    img = wm.imagine(obs, policy)
    assert (img.m_star == 3).all() and (img.valid.sum(0) == 3).all()
    assert (wm.risk(t(obs), policy(t(obs))).m_star == 3).all()


def test_barrier_shrinks_imagined_distances_and_reachability_off_does_not():
    obs, _, _, _ = traffic_data(32)
    obs[:, 1] = speed_feature(0.0)
    obs[:, 2] = speed_feature(10.0)  # 10 m/s speed difference: κ = u1
    results = {}
    for reach in (True, False):
        wm = fitted(imagine_sample=False, adaptive_horizon=False, stop_on_cost=None, reachability=reach, u3=50.0)
        bar = Barrier(4, ONE_USER, wm.config)
        with torch.no_grad():
            bar.net[-1].bias.fill_(10.0)  # b ≈ 1
        plain = wm.imagine(obs, policy)
        results[reach] = (plain, wm.imagine(obs, policy, barrier=bar))
    plain, barred = results[True]  # same start, same deterministic step 0: only the barrier differs
    d_plain, d_barred = ONE_USER.distances_m(plain.next_obs[0]), ONE_USER.distances_m(barred.next_obs[0])
    assert (d_barred <= d_plain + 1e-4).all() and (d_barred < d_plain - 1e-3).any() and (d_barred >= 0).all()
    assert torch.equal(plain.next_obs[0, :, 1:], barred.next_obs[0, :, 1:])
    assert (barred.barrier > 0.99).all()
    plain_off, barred_off = results[False]
    assert torch.equal(plain_off.next_obs, barred_off.next_obs) and (barred_off.barrier == 0).all()


def test_imagined_tensors_can_train_a_network():
    wm = fitted()
    img = wm.imagine(traffic_data(16)[0], policy)
    assert isinstance(img, Imagination) and not img.obs.is_inference()
    net = torch.nn.Linear(4, 1)
    net(img.flat()["obs"]).sum().backward()  # would fail on inference-mode tensors
    assert net.weight.grad is not None


# --- fit inputs ---------------------------------------------------------------------------------------------------
def test_fit_accepts_tensors_and_rejects_bad_shapes():
    wm = WorldModel(4, 1, ONE_USER, WorldModelConfig(**SMALL))
    obs, act, nxt, cost = traffic_data(400)  # 320 training rows: 3 steps per epoch
    stats = wm.fit(t(obs), t(act), t(nxt), t(cost), max_updates=2)
    assert stats["updates"] == 2 and stats["epochs"] == 1
    with pytest.raises(ValueError, match="obs and next_obs"):
        wm.fit(obs[:, :3], act, nxt, cost)
    with pytest.raises(ValueError, match="act must be"):
        wm.fit(obs, act[:50], nxt, cost)
    bad = nxt.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        wm.fit(obs, act, bad, cost)


def test_normalisers_are_fitted_from_the_data():
    wm = fitted()
    obs, act, nxt, _ = traffic_data()
    inputs = np.concatenate([obs, act], 1)
    assert wm.input_norm.mean.numpy() == pytest.approx(inputs.mean(0), abs=0.05)
    assert wm.target_norm.std.numpy() == pytest.approx((nxt - obs).std(0), rel=0.1)


@pytest.mark.parametrize(
    "bad",
    [
        dict(m_min=0),
        dict(m_min=4, m_max=3),
        dict(beta=1.5),
        dict(ensemble_size=0),
        dict(holdout_fraction=1.0),
        dict(sigma_ref=0.0),
    ],
)
def test_config_rejects_impossible_values(bad):
    with pytest.raises(ValueError, match="WorldModelConfig"):
        WorldModelConfig(**bad)


def test_config_round_trips_through_a_dict():
    cfg = WorldModelConfig(hidden=(8, 4), u3=3.0, stop_on_cost=None)
    assert WorldModelConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown"):
        WorldModelConfig.from_dict({"ensemble_sise": 3})


def test_semantics_indices_are_checked():
    WorldModel(3, 1, ONE_USER)  # indices 0..2 fit three features
    with pytest.raises(ValueError, match="outside"):
        WorldModel(2, 1, ONE_USER)


# --- save / load ----------------------------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path):
    wm = fitted(levels=2, u1=1.5, beta=0.8)
    path = tmp_path / "runs" / "wm.pt"
    wm.save(path)
    raw = torch.load(path, weights_only=True)  # plain tensors and builtins only
    assert raw["format"] == "gtr2l-world-model" and raw["config"]["u1"] == 1.5
    back = WorldModel.load(path)
    assert back.config == wm.config and back.semantics == wm.semantics
    assert (back.obs_dim, back.act_dim, back.n_levels) == (4, 1, 2)
    obs, act, _, _ = traffic_data(16)
    a, b = wm.predict(obs, act), back.predict(obs, act)
    for name in ("next_obs", "cost", "aleatoric_var", "epistemic_var", "sigma_hat", "risk"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    assert torch.equal(back.target_norm.std, wm.target_norm.std)


@pytest.mark.parametrize(
    "content,message",
    [
        (b"definitely not a checkpoint", "not a readable torch checkpoint"),
        (None, "not a GTR2L world model"),
        ("missing", "does not exist"),
    ],
)
def test_load_rejects_other_files_with_a_clear_message(tmp_path, content, message):
    path = tmp_path / "thing.pt"
    if content is None:
        torch.save({"weights": torch.zeros(3)}, path)
    elif isinstance(content, bytes):
        path.write_bytes(content)
    with pytest.raises(UserError, match=message) as err:
        WorldModel.load(path)
    assert "thing.pt" in str(err.value)


def test_load_rejects_a_damaged_state(tmp_path):
    wm = fitted()
    path = tmp_path / "wm.pt"
    wm.save(path)
    data = torch.load(path, weights_only=True)
    del data["state_dict"]["levels.0.head.weight"]
    torch.save(data, path)
    with pytest.raises(UserError, match="damaged"):
        WorldModel.load(path)


@pytest.mark.parametrize("hand", [False, True], ids=["autograd", "hand_gradients"])
def test_update_step_is_one_adam_step_on_the_documented_loss(hand):
    """update_step (autograd by default, or the hand-derived fast path) against autograd on Σ (Gaussian NLL +
    BCE) + bound penalty written out here, level inputs from the level below detached, the same Adam."""
    torch.manual_seed(0)
    wm = WorldModel(4, 1, ONE_USER, WorldModelConfig(**SMALL, levels=3, hand_gradients=hand)).double()
    ref = copy.deepcopy(wm)
    cfg = wm.config
    for step in range(3):
        x, y = torch.randn(3, 20, 5, dtype=torch.float64), torch.randn(3, 20, 4, dtype=torch.float64)
        c = (torch.rand(3, 20) < 0.2).double()
        loss = wm.update_step(x, y, c)
        expected = sum(
            (gaussian_nll(m, lv, y) + cfg.cost_weight * cost_nll(lg, c)).sum()
            + cfg.logvar_bound_weight * ens.bound_penalty()
            for ens, (m, lv, lg) in zip(ref.levels, ref.level_outputs(x, detach=True))
        )
        ref.optimizer.zero_grad()
        expected.backward()
        ref.optimizer.step()
        assert loss.item() == pytest.approx(expected.item(), rel=1e-12)
        assert not loss.requires_grad
        for (name, p), q in zip(wm.named_parameters(), ref.parameters()):
            assert torch.allclose(p, q, rtol=0, atol=1e-12), (step, name)


def test_training_goes_through_autograd_unless_the_fast_path_is_asked_for(monkeypatch):
    """The default trains without the hand-derived gradient, so a change to the loss needs no derivation."""
    import gtr2l.models.world_model as world_model

    assert WorldModelConfig().hand_gradients is False

    def refuse(*args, **kwargs):
        raise AssertionError("the hand-derived gradient ran by default")

    monkeypatch.setattr(world_model, "hand_gradients", refuse)
    obs, act, nxt, cost = traffic_data(64)
    WorldModel(obs.shape[1], act.shape[1], ONE_USER, WorldModelConfig(**SMALL)).fit(obs, act, nxt, cost, max_updates=2)
    fast = WorldModel(obs.shape[1], act.shape[1], ONE_USER, WorldModelConfig(**SMALL, hand_gradients=True))
    with pytest.raises(AssertionError, match="hand-derived"):
        fast.fit(obs, act, nxt, cost, max_updates=1)


def test_predictions_skip_lower_level_variance_yet_match_the_level_outputs():
    """predict() (which computes no variance for the levels below the one asked for) agrees with the members'
    outputs of the plain level-by-level pass, with gradients on and in inference mode (in-place activations)."""
    wm = fitted(levels=3)
    obs, act, _, _ = traffic_data(8)
    x = wm.input_norm(torch.cat([t(obs), t(act)], -1))
    for level in range(3):
        mean, logvar, logit = wm.level_outputs(x, upto=level)[-1]
        next_obs = t(obs) + wm.target_norm.inverse(mean.mean(0))
        for mode in (torch.enable_grad, torch.inference_mode):
            with mode():
                pred = wm.predict(t(obs), t(act), level)
            assert torch.allclose(pred.next_obs, next_obs, atol=1e-5)
            assert torch.allclose(pred.cost, torch.sigmoid(logit).mean(0), atol=1e-6)
            assert torch.allclose(pred.aleatoric_var, logvar.exp().mean(0).mean(-1), rtol=1e-5)
