"""GTR2L's risk as constrained and as shielded: f(s^m, a^m), the hinge option, c*'s bounds, the calibration in
the checkpoint."""

from pathlib import Path

import numpy as np
import pytest
import torch
from fake_backend import fake_spec

from gtr2l.agents import load_agent, make_agent
from gtr2l.agents.safety import c_star, reward_bounds
from gtr2l.errors import UserError
from gtr2l.models.calibration import RiskCalibration

TINY = {
    "hidden_sizes": [32, 32],
    "learning_starts": 60,
    "batch_size": 32,
    "world_model": {"hidden": [32, 32], "ensemble_size": 3, "max_epochs": 3},
    "model_fit_updates": 10,
    "model_min_transitions": 64,
    "imagine_every": 2,
    "rollout_batch": 16,
}
PRETRAINED = Path(__file__).resolve().parents[1] / "gtr2l" / "pretrained"


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def ready_agent(**cfg):
    spec = fake_spec()
    agent = make_agent("gtr2l", spec, {**TINY, **cfg})
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1, 1, (200, spec.obs_dim)).astype(np.float32)
    act = rng.uniform(-1, 1, (200, 1)).astype(np.float32)
    agent.world_model.fit(obs, act, obs + 0.01, (obs[:, 0] < -0.5).astype(np.float32), max_updates=5)
    agent.model_ready = True
    return agent, obs


def test_lookahead_reading_is_the_imagined_final_risk_and_carries_the_actor_gradient():
    agent, obs = ready_agent()
    o = torch.as_tensor(obs[:16])
    a = agent.actor(o)[0]
    torch.manual_seed(3)
    f = agent.constrained_risk(o, a, grad=True)
    torch.manual_seed(3)
    first = [a.detach()]
    img = agent.world_model.imagine(
        o, lambda x: first.pop() if first else agent.policy_for_imagination(x), barrier=agent.barrier
    )
    assert torch.allclose(f.detach(), img.final_risk(), atol=1e-6)  # Eq. 12: f at each start's last step
    agent.actor.zero_grad()
    f.sum().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.actor.parameters())
    one = make_agent("gtr2l", fake_spec(), {**TINY, "risk_reading": "one_step"})
    one.world_model.load_state_dict(agent.world_model.state_dict())
    assert torch.allclose(one.constrained_risk(o, a.detach()), agent.world_model.risk(o, a.detach()).f)


def test_mean_and_hinge_constraints_by_hand():
    mean_agent, _ = ready_agent()
    hinge, _ = ready_agent(constraint="hinge", f0=0.5, risk_budget=0.01)
    f = torch.tensor([0.1, 0.2, 0.9, 0.7])
    assert mean_agent.constraint_violation(f) == pytest.approx(0.475 - 0.5)  # E[f] - f0: slack, λ falls
    assert hinge.constraint_violation(f) == pytest.approx((0.4 + 0.2) / 4 / 0.01 - 1)  # E[max(0, f - f0)] / budget - 1
    assert hinge.penalised(f).tolist() == pytest.approx([0.0, 0.0, 0.4, 0.2])
    with pytest.raises(UserError, match="constraint"):
        make_agent("gtr2l", fake_spec(), {"constraint": "median"})


def test_c_star_reward_bounds_readings():
    spec = fake_spec()
    scen = make_agent("gtr2l", spec, TINY)
    assert (scen.r_max, scen.r_min) == reward_bounds(spec)
    rep = make_agent("gtr2l", spec, {**TINY, "reward_bounds": "replay"})
    last = make_agent("gtr2l", spec, {**TINY, "reward_bounds": "last_episode"})
    o = np.zeros(spec.obs_dim, dtype=np.float32)
    for agent in (rep, last):
        for r in (3.0, -2.0, 1.0):  # an earlier episode
            agent.observe(o, np.zeros(1), r, 0.0, o, False)
        agent.end_episode()
        for r in (0.5, 0.25):  # the last one
            agent.observe(o, np.zeros(1), r, 0.0, o, False)
        agent.end_episode()
    assert (rep.r_max, rep.r_min) == (3.0, -2.0)
    assert (last.r_max, last.r_min) == (0.5, 0.25)
    assert last.c_star() == pytest.approx(c_star(0.5, 0.25, 0.99, 5, 0.0))
    fixed = make_agent(
        "gtr2l", spec, {**TINY, "reward_bounds": "replay", "reward_max": 7.0, "reward_min": -1.0, "safe_horizon": 3}
    )
    assert fixed.c_star() == pytest.approx(c_star(7.0, -1.0, 0.99, 3, 0.0))


def test_calibration_is_stored_in_and_loaded_from_the_checkpoint(tmp_path):
    agent, obs = ready_agent()
    assert agent.calibrated(np.array([0.3]))[0] == 0.3  # no calibration: identity
    agent.risk_calibration = RiskCalibration.fit(
        np.array([0.1, 0.5, 0.9, 0.95]), np.array([0, 0, 1, 1]), threshold=0.3, fitted_on="hand"
    )
    agent.save(tmp_path / "a.pt")
    raw = torch.load(tmp_path / "a.pt", weights_only=True)
    assert raw["extra"]["risk_calibration"]["threshold"] == 0.3
    back = load_agent(tmp_path / "a.pt", fake_spec())
    grid = np.linspace(0, 1, 11)
    assert np.array_equal(back.calibrated(grid), agent.calibrated(grid)) and back.risk_calibration.fitted_on == "hand"
    assert np.all(np.diff(back.calibrated(grid)) >= 0)
    # the shield scores the same calibrated path probability the overlay shows
    actions = np.array([[0.5], [-0.5]], dtype=np.float32)
    assert np.allclose(back.shield_score(obs[0], actions), back.calibrated(back.path_risk_of(obs[0], actions)))


def test_shipped_checkpoints_still_load_without_a_calibration():
    agent = load_agent(PRETRAINED / "crossing.pt")  # shipped before calibrations existed, never calibrated
    assert agent.risk_calibration is None and agent.config.risk_reading == "lookahead"
    assert agent.world_model.config.risk_levels == "all"
    obs = np.zeros(agent.obs_dim, dtype=np.float32)
    p = agent.path_risk_of(obs, np.zeros((2, agent.act_dim), dtype=np.float32))
    assert p.shape == (2,) and np.all((0 <= p) & (p <= 1))


def test_the_calibrated_shipped_agents_carry_their_alarm_and_shield_thresholds():
    for name in ("left-turn", "ped-left-turn", "highway"):
        agent = load_agent(PRETRAINED / f"{name}.pt")
        calib = agent.risk_calibration
        assert calib is not None and calib.reading == "path_h4" and agent.world_model.config.warning_steps == 4
        assert agent.config.shield_threshold == pytest.approx(calib.threshold)  # the shield acts at the alarm
        assert np.all(np.diff(agent.calibrated(np.linspace(0, 1, 21))) >= 0)


def test_bad_reward_bounds_reading_is_a_user_error():
    with pytest.raises(UserError, match="reward_bounds"):
        make_agent("gtr2l", fake_spec(), {"reward_bounds": "buffer"})


def test_at_lambda_zero_the_dual_reads_the_imagination_rounds_m_step_risk():
    agent, obs = ready_agent()
    o = torch.as_tensor(obs[:16])
    torch.manual_seed(5)  # the same draws for the expected value and for the round itself
    with torch.no_grad():
        img = agent.world_model.imagine(o, agent.policy_for_imagination, barrier=agent.barrier)
        f_m = float(img.final_risk().mean())  # f(s^m, a^m) of the round's start states (Eq. 12)
    torch.manual_seed(5)
    agent.imagine(o)
    assert agent.actor_penalty(torch.as_tensor(obs[16:48]), agent.actor(torch.as_tensor(obs[16:48]))[0]) is None
    info = agent.after_update({})  # the round's m-step risk, not a rollout of the actor's states
    assert info["f"] == pytest.approx(f_m) and info["lambda"] == pytest.approx(max(0.0, 1e-3 * (f_m - 0.5)))
    agent.lam = 0.5  # with λ > 0 the actor's own states are rolled out, with gradient
    act = agent.actor(torch.as_tensor(obs[16:48]))[0]
    assert agent.actor_penalty(torch.as_tensor(obs[16:48]), act).requires_grad


def test_the_warning_reading_and_its_calibration_round_trip_through_the_checkpoint(tmp_path):
    from gtr2l.training.risk_quality import use_reading

    agent, obs = ready_agent()
    cal = RiskCalibration.fit(
        np.array([0.0, 0.2, 0.6, 0.9]), np.array([0, 0, 1, 1]), threshold=0.25, reading="path_h4", fitted_on="hand"
    )
    use_reading(agent, "path_h4", cal)  # the overlay / shield read 4 fixed steps; training keeps Eq. 11
    assert agent.world_model.config.warning_steps == 4 and agent.config.warning_rollout == "hold"
    agent.save(tmp_path / "w.pt")
    raw = torch.load(tmp_path / "w.pt", weights_only=True)
    assert raw["extra"]["risk_calibration"]["reading"] == "path_h4"
    back = load_agent(tmp_path / "w.pt", fake_spec())
    assert back.risk_calibration.reading == "path_h4" and back.world_model.config.warning_steps == 4
    grid = np.linspace(0, 1, 21)
    assert np.all(np.diff(back.calibrated(grid)) >= 0) and np.array_equal(back.calibrated(grid), cal(grid))
    actions = np.array([[0.5], [-0.5]], dtype=np.float32)
    la = back.world_model.lookahead(np.repeat(obs[:1], 2, 0), actions, steps=4)
    assert la.m_star.tolist() == [4, 4]
    assert np.allclose(back.shield_score(obs[0], actions), cal(la.path_probability().numpy()), atol=1e-6)
    # the policy rollout option: the scored action first, then the deterministic policy
    back.config.warning_rollout = "policy"
    pol = back.world_model.lookahead(np.repeat(obs[:1], 2, 0), actions, steps=4, policy=back.deterministic_policy)
    assert np.allclose(back.path_risk_of(obs[0], actions), pol.path_probability().numpy(), atol=1e-6)
    # imagination in training still runs Eq. 11's horizon (here m_base = 2 everywhere), not the warning steps
    back.world_model.config.adaptive_horizon, back.world_model.config.m_base = False, 2.0
    img = back.world_model.imagine(torch.as_tensor(obs[:8]), back.policy_for_imagination)
    assert img.m_star.tolist() == [2] * 8
