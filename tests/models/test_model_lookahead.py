"""The m-step risk (Eq. 12 and the path probability) on a toy model, κ's floor, and the calibration."""

import numpy as np
import pytest
import torch
from wm_helpers import ONE_USER, dist_feature, speed_feature

from gtr2l.models import WorldModel, WorldModelConfig
from gtr2l.models import risk as R
from gtr2l.models.calibration import RiskCalibration, isotonic_fit

torch.set_num_threads(1)


# --- path probability -------------------------------------------------------------------------------------------
def test_path_probability_hand_values():
    cost = torch.tensor([[0.1, 0.5], [0.2, 0.5], [0.5, 0.9]])  # [M=3, B=2]
    valid = torch.tensor([[True, True], [True, True], [True, False]])
    # column 0: 1 - 0.9·0.8·0.5 = 0.64; column 1 has two valid steps: 1 - 0.5·0.5 = 0.75
    assert R.path_probability(cost, valid).tolist() == pytest.approx([0.64, 0.75])
    cum = R.cumulative_path_probability(cost, valid)
    assert cum[:, 0].tolist() == pytest.approx([0.1, 0.28, 0.64])
    assert cum[:, 1].tolist() == pytest.approx([0.5, 0.75, 0.75])
    assert R.first_crossing(cum, 0.3).tolist() == [2, 0]
    assert R.first_crossing(cum, 0.8).tolist() == [-1, -1]


class ToyModel(WorldModel):
    """One road user closing in: each step the distance feature moves by the action, ĉ = 0.1 + 0.8·(d < -0.92),
    fixed variance; every member agrees, so σ²_e = 0 and σ̂ depends on κ and σ²_a only."""

    def _members(self, obs, act, level=None):
        n = self.config.ensemble_size
        mean = torch.zeros(obs.shape[0], self.obs_dim)
        mean[:, 0] = act[:, 0]
        cost = 0.1 + 0.8 * (obs[:, 0] < -0.92).float()
        var = torch.full((obs.shape[0], self.obs_dim), 0.04)
        return mean.expand(n, -1, -1), var.expand(n, -1, -1), cost.expand(n, -1)


def toy(**cfg):
    return ToyModel(
        4,
        1,
        ONE_USER,
        WorldModelConfig(**{"ensemble_size": 2, "adaptive_horizon": False, "m_base": 3.0, "m_max": 3, **cfg}),
    )


def test_lookahead_m_step_risk_on_a_toy_model_by_hand():
    wm = toy()
    # d0 = -0.85 (15 m); the action moves d by -0.05 a step: d = -0.85, -0.90, -0.95 at the three steps scored
    obs = torch.tensor([[-0.85, speed_feature(5.0), speed_feature(10.0), 0.0]])
    la = wm.lookahead(obs, torch.tensor([[-0.05]]))
    assert la.m_star.tolist() == [3]
    assert la.cost[:, 0].tolist() == pytest.approx([0.1, 0.1, 0.9])  # d < -0.92 only at the third step
    assert la.path_probability().item() == pytest.approx(1 - 0.9 * 0.9 * 0.1)
    # σ̂ = tanh(κ·sqrt(0.04)) with κ = min(|10 - 5| / 10, 1) = 0.5 (speeds do not change): 0.5·0.2 = 0.1
    s_hat = np.tanh(0.1)
    assert la.final_risk().item() == pytest.approx(0.9 * 0.9 + 0.1 * s_hat, abs=1e-6)  # Eq. 12 at step m
    assert la.risk[0, 0].item() == pytest.approx(0.9 * 0.1 + 0.1 * s_hat, abs=1e-6)  # the one-step f
    assert la.next_obs[-1, 0, 0].item() == pytest.approx(-1.0)


def test_kappa_floor_when_a_user_is_near_at_the_same_speed():
    same = torch.tensor(
        [
            [dist_feature(10.0), speed_feature(8.0), speed_feature(8.0), 0.0],
            [1.0, speed_feature(8.0), speed_feature(3.0), 0.0],
        ]
    )  # row 1: nobody in range
    assert R.kappa(same, ONE_USER, 1.0, 10.0, 0.99).tolist() == [0.0, 0.0]  # Eq. 10 as written
    assert R.kappa(same, ONE_USER, 1.0, 10.0, 0.99, floor=0.3).tolist() == pytest.approx([0.3, 0.0])
    fast = torch.tensor([[dist_feature(10.0), speed_feature(0.0), speed_feature(8.0), 0.0]])
    assert R.kappa(fast, ONE_USER, 1.0, 10.0, 0.99, floor=0.3).item() == pytest.approx(0.8)


# --- calibration ------------------------------------------------------------------------------------------------
def test_isotonic_fit_pools_violators_by_hand():
    xs, ys = isotonic_fit(np.array([1.0, 2.0, 3.0, 4.0]), np.array([1.0, 0.0, 1.0, 1.0]))
    assert xs.tolist() == pytest.approx([1.5, 3.0, 4.0]) and ys.tolist() == pytest.approx([0.5, 1.0, 1.0])
    xs, ys = isotonic_fit(np.array([0.2, 0.2, 0.1]), np.array([1.0, 0.0, 0.0]))  # ties form one block
    assert xs.tolist() == pytest.approx([0.1, 0.2]) and ys.tolist() == pytest.approx([0.0, 0.5])


def test_calibration_is_monotone_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    raw = rng.uniform(0, 1, 2000)
    label = rng.uniform(0, 1, 2000) < raw**3  # over-confident raw score: true probability raw³
    cal = RiskCalibration.fit(raw, label, threshold=0.4, fitted_on="test")
    grid = np.linspace(-0.5, 1.5, 301)
    assert np.all(np.diff(cal(grid)) >= 0)
    assert cal(np.array([0.5]))[0] == pytest.approx(0.125, abs=0.06)
    torch.save(cal.to_state(), tmp_path / "c.pt")
    back = RiskCalibration.from_state(torch.load(tmp_path / "c.pt", weights_only=True))
    assert np.array_equal(back(grid), cal(grid)) and back.threshold == 0.4 and back.fitted_on == "test"
    with pytest.raises(ValueError, match="non-decreasing"):
        RiskCalibration.from_state({**cal.to_state(), "ys": torch.tensor(cal.ys[::-1].copy())})


def test_warning_steps_fix_the_path_length_whatever_sigma():
    wm = toy(adaptive_horizon=True, m_base=3.0, m_max=5, u2=100.0)  # any σ̂ > 0.02 gives m* = m_min = 1
    obs = torch.tensor([[-0.85, speed_feature(5.0), speed_feature(10.0), 0.0]])
    assert wm.lookahead(obs, torch.tensor([[-0.05]])).m_star.tolist() == [1]
    wm.config.warning_steps = 3
    la = wm.lookahead(obs, torch.tensor([[-0.05]]))
    assert la.m_star.tolist() == [3] and la.path_probability().item() == pytest.approx(1 - 0.9 * 0.9 * 0.1)
    with pytest.raises(ValueError, match="warning_steps"):
        WorldModelConfig(warning_steps=0)


def test_shared_horizon_runs_every_row_for_row_0s_m_star():
    wm = toy(adaptive_horizon=True, m_base=3.0, m_max=5, u2=100.0)
    near = [-0.85, speed_feature(5.0), speed_feature(10.0), 0.0]  # κ > 0: σ̂ > 0.02, m* = 1
    alone = [1.0, speed_feature(10.0), speed_feature(10.0), 0.0]  # nobody in range: κ = 0, m* = 3
    obs, act = torch.tensor([near, alone]), torch.tensor([[-0.05], [-0.05]])
    assert wm.lookahead(obs, act).m_star.tolist() == [1, 3]
    assert wm.lookahead(obs, act, shared_horizon=True).m_star.tolist() == [1, 1]
    assert wm.lookahead(obs[[1, 0]], act, shared_horizon=True).m_star.tolist() == [3, 3]


def test_roll_rows_scores_the_extra_rows_one_step_only():
    wm = toy()
    obs = torch.tensor(
        [[-0.85, speed_feature(5.0), speed_feature(10.0), 0.0], [-0.95, speed_feature(5.0), speed_feature(10.0), 0.0]]
    )
    act = torch.tensor([[-0.05], [0.0]])
    la = wm.lookahead(obs, act, roll_rows=1)
    assert la.cost.shape == (3, 1) and la.path_probability().item() == pytest.approx(1 - 0.9 * 0.9 * 0.1)
    full = wm.lookahead(obs, act)
    assert torch.allclose(la.first_risk, full.risk[0])  # f(s, a) of both rows from the first call


def test_fixed_steps_and_a_policy_rollout_on_the_toy_model_by_hand():
    # Eq. 11 gives m* = 1 here (u2 large, σ̂ > 0.02); the warning reading's `steps` runs 4 steps whatever σ̂
    wm = toy(adaptive_horizon=True, m_base=3.0, m_max=5, u2=100.0)
    obs = torch.tensor([[-0.85, speed_feature(5.0), speed_feature(10.0), 0.0]])
    assert wm.lookahead(obs, torch.tensor([[-0.05]])).m_star.tolist() == [1]
    la = wm.lookahead(obs, torch.tensor([[-0.05]]), steps=4)
    # d = -0.85, -0.90, -0.95, -1.00 at the four steps scored: ĉ = 0.1, 0.1, 0.9, 0.9
    assert la.m_star.tolist() == [4] and la.cost[:, 0].tolist() == pytest.approx([0.1, 0.1, 0.9, 0.9])
    assert la.path_probability().item() == pytest.approx(1 - 0.9 * 0.9 * 0.1 * 0.1)
    # the policy takes over after the first action: it moves d back by +0.05 a step, so d = -0.85, -0.90,
    # -0.85, -0.80 and no step is below -0.92
    pol = wm.lookahead(obs, torch.tensor([[-0.05]]), steps=4, policy=lambda o: torch.full((o.shape[0], 1), 0.05))
    assert pol.cost[:, 0].tolist() == pytest.approx([0.1, 0.1, 0.1, 0.1])
    assert pol.next_obs[:, 0, 0].tolist() == pytest.approx([-0.90, -0.85, -0.80, -0.75])
    with pytest.raises(ValueError, match="steps"):
        wm.lookahead(obs, torch.tensor([[-0.05]]), steps=0)
