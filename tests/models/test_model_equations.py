"""Paper Eq. 7-15 against hand-computed values (risk.py, the 2-member split through WorldModel, the barrier)."""

import math

import numpy as np
import pytest
import torch
from wm_helpers import ONE_USER, dist_feature, speed_feature

from gtr2l.models import Barrier, StateSemantics, WorldModel, WorldModelConfig
from gtr2l.models import risk as R

torch.set_num_threads(1)


def state(d_m=100.0, v_other=5.0, v_ego=15.0):
    return torch.tensor([[dist_feature(d_m), speed_feature(v_other), speed_feature(v_ego), 0.0]])


# --- κ (Eq. 10) ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "v_other,u1,ref,expected",
    [
        (5.0, 2.0, 10.0, 2.0),  # |15 - 5| = 10 m/s: u1·10/10 = 2 = u1 exactly
        (11.0, 2.0, 10.0, 0.8),  # 4 m/s: 2·4/10
        (0.0, 2.0, 5.0, 2.0),  # 15 m/s: 2·15/5 = 6, clipped to u1 = 2
        (15.0, 2.0, 10.0, 0.0),  # same speed: nothing to amplify
        (5.0, 1.0, 1.0, 1.0),  # the paper's literal formula (speeds in m/s) saturates at 1 m/s
    ],
)
def test_kappa_hand_values_and_clip(v_other, u1, ref, expected):
    k = R.kappa(state(v_other=v_other), ONE_USER, u1, ref, 0.99)
    assert k.item() == pytest.approx(expected, abs=1e-5)


def test_kappa_takes_the_max_over_present_users_and_ignores_empty_sectors():
    sem = StateSemantics(
        distance_indices=(0, 2, 4), speed_indices=(1, 3, 5), ego_speed_index=6, v_max=10.0, sensor_range=200.0
    )
    obs = torch.tensor(
        [
            [
                dist_feature(30),
                speed_feature(12),
                dist_feature(80),
                speed_feature(4),
                1.0,
                -1.0,  # empty sector: "far and still" would give |10 - 0| = 10 if it counted
                speed_feature(10),
            ]
        ]
    )
    assert R.kappa(obs, sem, 1.0, 10.0, 0.99).item() == pytest.approx(0.6, abs=1e-5)  # |10 - 4| = 6
    nobody = obs.clone()
    nobody[0, [0, 2]] = 1.0
    assert R.kappa(nobody, sem, 1.0, 10.0, 0.99).item() == 0.0
    assert R.kappa(obs, StateSemantics(), 1.7, 10.0, 0.99).item() == pytest.approx(1.7)  # no speeds known: u1


# --- σ̂ (Eq. 9) and f (Eq. 7 / 12) ---------------------------------------------------------------------------
def test_sigma_hat_hand_value():
    s = R.sigma_hat(torch.tensor([0.09]), torch.tensor([0.16]), torch.tensor([0.8]), sigma_ref=1.0)
    assert s.item() == pytest.approx(math.tanh(0.8 * 0.5), abs=1e-6)  # sqrt(0.09 + 0.16) = 0.5
    s2 = R.sigma_hat(torch.tensor([0.09]), torch.tensor([0.16]), torch.tensor([0.8]), sigma_ref=2.0)
    assert s2.item() == pytest.approx(math.tanh(0.2), abs=1e-6)


def test_potential_risk_hand_value():
    f = R.potential_risk(torch.tensor([0.2]), torch.tensor([0.5]), beta=0.9)
    assert f.item() == pytest.approx(0.9 * 0.2 + 0.1 * 0.5)


def test_risk_is_in_unit_interval_for_any_inputs():
    g = torch.Generator().manual_seed(0)
    cost = torch.rand(1000, generator=g)
    ale, epi = torch.rand(1000, generator=g) * 50, torch.rand(1000, generator=g) * 50
    kap = torch.rand(1000, generator=g) * 3
    s = R.sigma_hat(ale, epi, kap, 0.1)
    for beta in (0.0, 0.5, 0.9, 1.0):
        f = R.potential_risk(cost, s, beta)
        assert (f >= 0).all() and (f <= 1).all()
    assert R.potential_risk(torch.tensor([1.3]), torch.tensor([1.0]), 0.9).item() == pytest.approx(1.0)


# --- m* (Eq. 11) ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "sigma,u2,base,lo,hi,expected",
    [
        (0.0, 4.0, 5.0, 1, 5, 5),
        (0.3, 4.0, 5.0, 1, 5, 3),  # 5 - 1.2 = 3.8 -> floor 3
        (0.9, 4.0, 5.0, 1, 5, 1),  # 1.4 -> 1
        (1.0, 10.0, 5.0, 2, 5, 2),  # -5 clipped up to m_min = 2
        (0.2, 4.0, 12.0, 1, 10, 10),  # 11.2 clipped down to m_max
        (0.25, 2.0, 4.7, 1, 10, 4),  # 4.2 -> 4
    ],
)
def test_adaptive_horizon_floor_and_clip(sigma, u2, base, lo, hi, expected):
    m = R.adaptive_horizon(torch.tensor([sigma]), u2, base, lo, hi)
    assert m.dtype == torch.int64 and m.item() == expected


# --- Eq. 8 / 13: the uncertainty split and the mixture --------------------------------------------------------
MEANS = torch.tensor([[[0.0, 1.0]], [[2.0, 3.0]]])  # [N=2, B=1, D=2]
VARS = torch.tensor([[[1.0, 2.0]], [[3.0, 4.0]]])


def test_uncertainty_split_two_members():
    agg = R.aggregate(MEANS, VARS, torch.tensor([[0.2], [0.6]]))
    assert agg.mean.tolist() == [[1.0, 2.0]]
    assert agg.aleatoric_dims.tolist() == [[2.0, 3.0]]  # mean member variance
    assert agg.epistemic_dims.tolist() == [[1.0, 1.0]]  # ((0-1)² + (2-1)²) / 2
    assert agg.aleatoric.item() == pytest.approx(2.5) and agg.epistemic.item() == pytest.approx(1.0)
    assert agg.cost.item() == pytest.approx(0.4)


def test_mixture_samples_have_the_mixture_mean_and_total_variance():
    torch.manual_seed(0)
    b = 40000
    agg = R.aggregate(MEANS.expand(2, b, 2), VARS.expand(2, b, 2), torch.full((2, b), 0.5))
    # law of total variance: Var = σ²_a + σ²_e = [3, 4]; mean [1, 2]
    assert agg.sample.mean(0).tolist() == pytest.approx([1.0, 2.0], abs=0.05)
    assert agg.sample.var(0).tolist() == pytest.approx([3.0, 4.0], rel=0.05)


def two_member_model(means, logvars, cost_probs, sem=None, **cfg):
    """A 1-D world model whose members output fixed values (no hidden layers, zero weights)."""
    config = WorldModelConfig(ensemble_size=2, hidden=(), game_reasoning=False, **cfg)
    wm = WorldModel(1, 1, sem, config)
    ens = wm.levels[0]
    with torch.no_grad():
        ens.head.weight.zero_()
        ens.head.bias[:, 0, 0] = torch.tensor(means)
        ens.head.bias[:, 0, 1] = torch.tensor(logvars)
        ens.head.bias[:, 0, 2] = torch.logit(torch.tensor(cost_probs))
        ens.max_logvar.fill_(30.0)  # bounds far away, so logvar = raw to float precision
        ens.min_logvar.fill_(-30.0)
    return wm


def test_world_model_split_on_two_member_toy_ensemble():
    wm = two_member_model([0.0, 2.0], [0.0, math.log(3.0)], [0.2, 0.6], u1=1.0, beta=0.9)
    p = wm.predict(torch.tensor([[0.5]]), torch.tensor([[0.0]]))
    assert p.next_obs.item() == pytest.approx(1.5)  # s + mean(0, 2)
    assert p.aleatoric_var.item() == pytest.approx(2.0, rel=1e-5)  # (1 + 3) / 2
    assert p.epistemic_var.item() == pytest.approx(1.0, rel=1e-5)
    assert p.cost.item() == pytest.approx(0.4, rel=1e-5)
    assert p.kappa.item() == 1.0  # no speed semantics: κ = u1
    assert p.sigma_hat.item() == pytest.approx(math.tanh(math.sqrt(3.0)), rel=1e-5)
    assert p.risk.item() == pytest.approx(0.9 * 0.4 + 0.1 * math.tanh(math.sqrt(3.0)), rel=1e-5)
    r = wm.risk(torch.tensor([[0.5]]), torch.tensor([[0.0]]))
    # σ̂ = 0.9393: m* = floor(5 - 4·0.9393) = floor(1.24) = 1
    assert r.m_star.item() == 1 and r.f.item() == pytest.approx(p.risk.item())


def test_normalisers_scale_the_variances_back_to_observation_units():
    wm = two_member_model([0.0, 2.0], [0.0, math.log(3.0)], [0.2, 0.6])
    wm.target_norm.std.fill_(0.5)
    wm.target_norm.mean.fill_(0.1)
    p = wm.predict(torch.tensor([[0.0]]), torch.tensor([[0.0]]))
    assert p.next_obs.item() == pytest.approx(1.0 * 0.5 + 0.1)
    assert p.aleatoric_var_obs.item() == pytest.approx(2.0 * 0.25, rel=1e-5)
    assert p.aleatoric_var.item() == pytest.approx(2.0, rel=1e-5)  # σ̂ uses standardised units


# --- barrier adjustment (Eq. 14-15) ---------------------------------------------------------------------------
def barrier(**cfg):
    return Barrier(4, ONE_USER, WorldModelConfig(u3=10.0, **cfg))


@pytest.mark.parametrize(
    "d_m,b,sigma,eps,expected_m",
    [
        (100.0, 0.5, 0.5, 1.0, 97.5),  # b̄ = 0.5·0.5·1·10 = 2.5 m
        (10.0, 1.0, 0.5, 2.0, 0.0),  # b̄ = 10 m: exactly at the obstacle
        (10.0, 1.0, 1.0, -3.0, 0.0),  # b̄ = 30 m > 10 m: floored at 0 m, |ε| used
        (50.0, 0.0, 1.0, 2.0, 50.0),  # b = 0: no margin
    ],
)
def test_barrier_adjustment_hand_values(d_m, b, sigma, eps, expected_m):
    bar = barrier()
    nxt = torch.tensor([[dist_feature(d_m), 0.3, -0.2, 0.7]])
    out = bar.adjust(nxt, torch.tensor([b]), torch.tensor([sigma]), noise=torch.tensor([eps]))
    assert ONE_USER.distances_m(out).item() == pytest.approx(expected_m, abs=1e-4)
    assert out[0, 1:].tolist() == pytest.approx([0.3, -0.2, 0.7])  # other features untouched
    assert nxt[0, 0].item() == pytest.approx(dist_feature(d_m))  # input not modified


def test_barrier_margin_formula():
    m = barrier().margin(torch.tensor([0.4]), torch.tensor([0.5]), noise=torch.tensor([-1.5]))
    assert m.item() == pytest.approx(0.4 * 0.5 * 1.5 * 10.0)


def test_barrier_never_makes_a_distance_negative_and_never_moves_obstacles_away():
    torch.manual_seed(0)
    sem = StateSemantics(distance_indices=(0, 1, 2), sensor_range=200.0)
    bar = Barrier(3, sem, WorldModelConfig(u3=50.0))
    nxt = torch.rand(5000, 3) * 2.2 - 1.1  # includes predictions slightly below 0 m
    nxt[:100] = 1.0  # empty sectors
    b, sigma = torch.rand(5000), torch.rand(5000)
    out = bar.adjust(nxt, b, sigma)
    before, after = sem.distances_m(nxt), sem.distances_m(out)
    present = before < 0.99 * 200.0
    assert (after[present] >= 0).all()
    assert (after[present] <= before[present].clamp_min(0) + 1e-4).all()
    assert torch.equal(out[:100], nxt[:100])  # empty sectors stay "far"


def test_reachability_off_leaves_distances_unchanged():
    bar = barrier(reachability=False)
    nxt = torch.tensor([[dist_feature(10.0), 0.0, 0.0, 0.0]])
    assert torch.equal(bar.adjust(nxt, torch.ones(1), torch.ones(1), noise=torch.full((1,), 3.0)), nxt)


def test_barrier_loss_hand_value():
    bar = barrier(barrier_reach_weight=1.0)
    with torch.no_grad():  # constant output b = 0.3
        for p in bar.net.parameters():
            p.zero_()
        bar.net[-1].bias.fill_(math.log(0.3 / 0.7))
    obs = torch.zeros(2, 4)
    loss = bar.loss(obs, torch.tensor([0.8, 0.1]))
    # 0.8·0.7² + 0.2·0.3² = 0.41 ; 0.1·0.7² + 0.9·0.3² = 0.13 ; mean 0.27
    assert loss.item() == pytest.approx(0.27, abs=1e-6)


def test_semantics_from_the_scenario_layout():
    from gtr2l.scenarios import get_spec
    from gtr2l.scenarios.observation import ObservationLayout

    layout = ObservationLayout.for_spec(get_spec("two-signals"))
    sem = StateSemantics.from_layout(layout)
    assert sem.distance_indices == (0, 4, 8, 12, 16, 20) and sem.speed_indices == (2, 6, 10, 14, 18, 22)
    assert sem.ego_speed_index == 24 and sem.sensor_range == 200.0 and sem.v_max == layout.v_max
    obs = np.zeros((1, layout.dim), dtype=np.float32)
    assert sem.distances_m(torch.from_numpy(obs)).tolist() == [[100.0] * 6]
    assert StateSemantics.from_dict(sem.to_dict()) == sem
