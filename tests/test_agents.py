"""Agents and training: every method trains on a tiny road, resume is exact, and the paper's equations
(c*, the dual step, the −c* target, the risk shield) match hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from fake_backend import fake_spec

from gtr2l.agents import METHODS, agent_class, load_agent, make_agent
from gtr2l.agents.model_based import ModelBasedAgent
from gtr2l.agents.replay import ReplayBuffer
from gtr2l.agents.safety import ObservationReward, c_star, dual_step, reward_bounds
from gtr2l.errors import UserError
from gtr2l.scenarios.env import DrivingEnv
from gtr2l.training.train import Trainer, read_progress, resume_trainer

TINY = {"hidden_sizes": [32, 32], "learning_starts": 60, "batch_size": 32}
TINY_MODEL = {
    "world_model": {"hidden": [32, 32], "ensemble_size": 3, "max_epochs": 3},
    "model_fit_updates": 10,
    "model_min_transitions": 64,
    "imagine_every": 2,
    "rollout_batch": 16,
}


def tiny(method: str) -> dict:
    model_based = issubclass(agent_class(method), ModelBasedAgent)  # from METHODS: a new method needs no edit here
    return {**TINY, **(TINY_MODEL if model_based else {})}


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


@pytest.mark.parametrize("method", list(METHODS))
def test_each_method_trains_with_finite_losses(method, tmp_path):
    spec = fake_spec(lane_change=method in ("gtr2l", "fni-rl"))  # both action shapes get exercised
    trainer = Trainer(tmp_path / method, method, spec, "1", 10, 0, tiny(method), env=DrivingEnv(spec))
    trainer.train(progress=False)
    assert trainer.agent.total_updates > 100
    rows = read_progress(tmp_path / method / "progress.csv")
    assert len(rows) == 1
    losses = {k: float(v) for k, v in rows[0].items() if k in ("critic_loss", "actor_loss", "alpha", "lambda") and v}
    assert {"critic_loss", "actor_loss", "alpha"} <= set(losses)
    assert all(math.isfinite(v) for v in losses.values()), losses
    assert (tmp_path / method / "final.pt").is_file() and (tmp_path / method / "training.png").is_file()
    agent = load_agent(tmp_path / method / "final.pt", spec)
    obs = np.zeros(spec.obs_dim, dtype=np.float32)
    a = agent.act(obs, deterministic=True)
    assert a.shape == (spec.act_dim,) and np.all(np.abs(a) <= 1.0)
    np.testing.assert_array_equal(a, trainer.agent.act(obs, deterministic=True))
    if method == "gtr2l":
        assert trainer.agent.model_ready and len(trainer.agent.imagined) > 0
        action, info = agent.shielded_act(obs)
        assert action.shape == (spec.act_dim,) and {"f_before", "f_after", "shield_used"} <= set(info)


# GTR2L's run takes over 20 s (world-model fits and imagination each episode): `-m slow` runs it
@pytest.mark.parametrize("method", [pytest.param("gtr2l", marks=pytest.mark.slow), "sac"])
def test_resume_reproduces_the_uninterrupted_run(method, tmp_path):
    spec = fake_spec()
    full = Trainer(tmp_path / "full", method, spec, "1", 20, 3, tiny(method), env=DrivingEnv(spec))
    full.train(progress=False)
    part = Trainer(tmp_path / "part", method, spec, "1", 20, 3, tiny(method), env=DrivingEnv(spec))
    part.train(progress=False, stop_after=10)
    del part
    torch.manual_seed(999)  # a fresh process would not share the interrupted one's RNG state
    resumed = resume_trainer(tmp_path / "part", env=DrivingEnv(spec), spec=spec)
    assert len(resumed.records) == 10
    resumed.train(progress=False)
    a, b = read_progress(tmp_path / "full" / "progress.csv"), read_progress(tmp_path / "part" / "progress.csv")
    assert len(a) == len(b) == 2
    for row_a, row_b in zip(a, b):
        row_a.pop("wall_s"), row_b.pop("wall_s")
        assert row_a == row_b


def test_c_star_matches_hand_computation():
    # (r̄ − r̲)/(γ^H (1−γ)) + λ/γ^H − r̄/(1−γ) with r̄ = 1.389, r̲ = −1, γ = 0.99, H = 5; γ^5 = 0.9509900499
    assert c_star(1.389, -1.0, 0.99, 5, 0.0) == pytest.approx(2.389 / 0.009509900499 - 138.9, rel=1e-9)
    assert c_star(1.389, -1.0, 0.99, 5, 0.0) == pytest.approx(112.31188, abs=1e-4)
    assert c_star(1.389, -1.0, 0.99, 5, 2.0) == pytest.approx(112.31188 + 2.10307, abs=1e-4)
    # S1: task reward r = v/ω1 in [0, 13.89/10]; goal scenarios add −log(1 + d/d_max) >= −log 2
    assert reward_bounds(fake_spec(omega1=10.0, v_max=13.89, goal_reward=False)) == pytest.approx((1.389, 0.0))
    assert reward_bounds(fake_spec(omega1=5.0, v_max=13.89)) == pytest.approx((2.778, -math.log(2.0)))
    # with those bounds, crashing after H steps at top speed is exactly as good as standing still forever
    r_max, h, g = 1.389, 5, 0.99
    crash = r_max * (1 - g**h) / (1 - g) - g**h * c_star(r_max, 0.0, g, h)
    assert crash == pytest.approx(0.0, abs=1e-9)


def score_actor_states(agent, n: int = 2) -> None:
    """The actor step's risk term over n states, as an update computes it (the world model counted as fitted)."""
    agent.model_ready = True
    obs = torch.zeros(n, agent.obs_dim)
    with torch.no_grad():
        act = agent.actor(obs)[0]
    agent.actor_penalty(obs, act)


def test_dual_step_is_projected_gradient_descent_on_eq26():
    assert dual_step(0.2, 1e-3, 0.7 - 0.5) == pytest.approx(0.2002)
    assert dual_step(0.2, 1e-3, 0.1 - 0.5) == pytest.approx(0.1996)
    assert dual_step(1e-4, 1e-3, 0.0 - 0.5) == 0.0  # λ stays >= 0
    agent = make_agent("gtr2l", fake_spec(), {**TINY, **TINY_MODEL, "init_lambda": 0.1})
    score_actor_states(agent)
    info = agent.after_update({})
    assert 0.0 <= info["f"] <= 1.0 and agent.lam == info["lambda"] == pytest.approx(0.1 + 1e-3 * (info["f"] - 0.5))


def test_unsafe_transitions_get_minus_c_star_target():
    spec = fake_spec()
    agent = make_agent("gtr2l", spec, {**TINY, **TINY_MODEL})
    agent.lam = 0.5
    batch = {
        "obs": torch.zeros(2, spec.obs_dim),
        "act": torch.zeros(2, 1),
        "rew": torch.tensor([1.0, -1.0]),
        "cost": torch.tensor([0.0, 1.0]),
        "next_obs": torch.zeros(2, spec.obs_dim),
        "done": torch.tensor([0.0, 1.0]),
    }
    y = agent.td_target(batch)
    r_max, r_min = reward_bounds(spec)
    expected = (r_max - r_min) / (0.99**5 * 0.01) + 0.5 / 0.99**5 - r_max / 0.01
    assert y[1].item() == pytest.approx(-expected, rel=1e-6)
    assert y[0].item() != pytest.approx(-expected)


def test_shield_takes_the_lowest_risk_candidate(monkeypatch):
    agent = make_agent("gtr2l", fake_spec(), {**TINY, **TINY_MODEL, "shield_candidates": 3, "shield_threshold": 0.5})
    agent.model_ready = True
    obs = np.zeros(agent.obs_dim, dtype=np.float32)
    monkeypatch.setattr(agent, "act", lambda o, deterministic=False: np.array([0.2], dtype=np.float32))
    # candidate 0 is the policy's own action, then 3 perturbed ones
    monkeypatch.setattr(
        agent, "shield_score", lambda o, acts, lookahead=None: np.array([0.9, 0.6, 0.2, 0.4])[: len(acts)]
    )
    action, info = agent.shielded_act(obs)
    assert info["shield_used"] and info["f_before"] == 0.9 and info["f_after"] == 0.2 and info["candidates"] == 4
    assert action.shape == (1,) and action[0] != 0.2
    monkeypatch.setattr(
        agent, "shield_score", lambda o, acts, lookahead=None: np.array([0.3, 0.1, 0.1, 0.1])[: len(acts)]
    )
    action, info = agent.shielded_act(obs)  # below the threshold: the policy's action, untouched
    assert not info["shield_used"] and info["candidates"] == 0 and action[0] == pytest.approx(0.2)


def test_shield_can_perturb_the_acceleration_only(monkeypatch):
    cfg = {**TINY, **TINY_MODEL, "shield_candidates": 8, "shield_threshold": 0.5, "shield_noise": 0.8}
    policy_action = np.array([0.2, -0.4], dtype=np.float32)
    for perturb, lateral_changes in (("all", True), ("acceleration", False)):
        agent = make_agent("gtr2l", fake_spec(lane_change=True), {**cfg, "shield_perturb": perturb})
        assert agent.act_dim == 2
        agent.model_ready = True
        monkeypatch.setattr(agent, "act", lambda o, deterministic=False: policy_action.copy())
        scored = []

        def score(o, acts, lookahead=None):
            scored.append(acts.copy())
            return np.r_[0.9, np.linspace(0.1, 0.8, len(acts) - 1)]

        monkeypatch.setattr(agent, "shield_score", score)
        action, info = agent.shielded_act(np.zeros(agent.obs_dim, dtype=np.float32))
        candidates = scored[-1][1:]
        assert info["shield_used"] and not np.allclose(candidates[:, 0], 0.2)
        assert np.allclose(candidates[:, 1], -0.4) != lateral_changes
        assert action[1] == pytest.approx(-0.4) or lateral_changes
    with pytest.raises(UserError, match="shield_perturb"):
        make_agent("gtr2l", fake_spec(), {**cfg, "shield_perturb": "lateral"})


def test_observation_reward_matches_the_paper_reward():
    spec = fake_spec(omega1=5.0, v_max=10.0, d_max=200.0)
    obs = torch.full((1, spec.obs_dim), 0.0)
    obs[0, 24] = -0.5  # v = (f + 1) * v_max = 5 m/s
    obs[0, 26] = 0.0  # d_goal = (f + 1)/2 * d_max = 100 m
    assert ObservationReward(spec)(obs).item() == pytest.approx(5.0 / 5.0 - math.log(1.5))


def test_replay_buffer_wraps_and_round_trips():
    buf = ReplayBuffer(3, {"x": 2, "r": 1})
    for i in range(5):
        buf.add(x=[i, -i], r=i)
    assert len(buf) == 3 and sorted(buf.data["r"][:, 0].tolist()) == [2.0, 3.0, 4.0]
    assert buf.latest(2)["r"][:, 0].tolist() == [3.0, 4.0]
    copy = ReplayBuffer(3, {"x": 2, "r": 1})
    copy.load_state_dict(buf.state_dict())
    a, b = buf.sample(8, np.random.default_rng(0)), copy.sample(8, np.random.default_rng(0))
    np.testing.assert_array_equal(a["x"], b["x"])


def test_load_agent_rejects_bad_files(tmp_path):
    missing = tmp_path / "nope.pt"
    with pytest.raises(UserError, match="nope.pt"):
        load_agent(missing)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint at all")
    with pytest.raises(UserError, match="junk.pt.*gtr2l-agent"):
        load_agent(junk)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {"w": torch.zeros(2)}}, foreign)
    with pytest.raises(UserError, match="foreign.pt is not an agent checkpoint"):
        load_agent(foreign)


def test_ablation_switches_reach_the_world_model():
    spec = fake_spec()
    full = make_agent("gtr2l", spec, {**TINY, **TINY_MODEL})
    assert full.world_model.n_levels == 2 and full.world_model.config.adaptive_horizon
    ablated = make_agent(
        "gtr2l", spec, {**TINY, **TINY_MODEL, "game_reasoning": False, "adaptive_horizon": False, "reachability": False}
    )
    cfg = ablated.world_model.config
    assert ablated.world_model.n_levels == 1 and not cfg.adaptive_horizon and not cfg.reachability
    # without reachability the barrier is not trained
    score_actor_states(ablated)
    before = [p.clone() for p in ablated.barrier.parameters()]
    assert "barrier_loss" not in ablated.after_update({})
    assert all(torch.equal(a, b) for a, b in zip(before, ablated.barrier.parameters()))
    score_actor_states(full)
    assert "barrier_loss" in full.after_update({})


def test_bad_config_is_a_user_error():
    with pytest.raises(UserError, match="unknown GTR2LConfig field"):
        make_agent("gtr2l", fake_spec(), {"no_such_field": 1})
    with pytest.raises(UserError, match="unknown method"):
        make_agent("ppo", fake_spec())


def test_train_command_rejects_bad_input(tmp_path, capsys):
    import main

    assert main.main(["train", "--scenario", "nope", "--runs-dir", str(tmp_path)]) == 2
    assert "unknown scenario 'nope'" in capsys.readouterr().err
    assert main.main(["train", "--resume", str(tmp_path / "missing")]) == 2
    assert "cannot resume" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())  # nothing written for a bad command


def test_a_simulator_failure_ends_only_that_episode(tmp_path):
    spec = fake_spec()
    env = DrivingEnv(spec)
    trainer = Trainer(tmp_path / "run", "sac", spec, "1", 10, 0, TINY, env=env)
    real_step, calls = env.backend.step, {"n": 0}

    def flaky_step(control):
        calls["n"] += 1
        if calls["n"] == 100:  # inside the 3rd or 4th episode
            raise RuntimeError("SUMO failed: the ego vehicle left the simulation")
        return real_step(control)

    env.backend.step = flaky_step
    trainer.train(progress=False)
    assert len(trainer.records) == 10
    failed = [r for r in trainer.records if "env_error" in r.extra]
    assert len(failed) == 1 and not failed[0].success and failed[0].length > 0


def test_ablation_switches_are_set_on_the_agent_only():
    """One home: GTR2LConfig's switches drive the world model; the same switch inside world_model is refused."""
    with pytest.raises(UserError, match="ablation switch.*reachability.*not inside world_model"):
        make_agent("gtr2l", fake_spec(), {**TINY, **TINY_MODEL, "world_model": {"reachability": False}})
