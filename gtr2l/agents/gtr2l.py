"""GTR2L: game-theoretic risk-shaped RL (paper §III, Algorithm 1), on the shared SAC core.

Algorithm 1, line by line, and where each line lives:
  7-10   act with π and store (s, a, r, c, s') in D ........ training loop + `observe`
  11-16  fit the K-level world model on D (Eq. 3) ........... `ModelBasedAgent.fit_world_model`
  18     sample states s from D ............................. `ModelBasedAgent.update`
  19-20  σ̂(s, a) and the adaptive horizon m* (Eq. 9, 11) ... inside `WorldModel.imagine`
  21-26  roll out m* steps with π and the K-level model, risk f (Eq. 12), barrier-adjusted
         distances (Eq. 14-15), store (ŝ^m, â^m, ĉ^m, ŝ^{m+1}) in D' ..... `GTR2LAgent.imagine`
  27     critics on D only (Eq. 20): y = r + γ(min Q̄(s', a') − α log π − λ f(s'^m, a'^m)) for safe
         transitions, y = −c* (Eq. 21) for unsafe ones (real cost > 0) ..... `GTR2LAgent.td_target`
  28     actor on D ∪ D': minimise α log π − Q(s, a) + λ f(s^m, a^m) (Eq. 25) .... `actor_penalty`
  29     barrier on D ∪ D' (Eq. 16, in the learnable form of `gtr2l.models.barrier`) and the dual
         λ ← max(0, λ + l_d (E[f(s^m, a^m)] − f₀)) (Eq. 26) ....................... `after_update`
  30     Polyak targets ......................................... `SACAgent.update`

f(s^m, a^m) (`risk_reading = "lookahead"`, the paper's Eq. 12): from each state s (with the action a being
scored as the first action), the world model rolls out m* steps under π, barrier-adjusted, exactly as an
imagination round does, and f is taken at the last step. The actor's term is differentiable through the
whole rollout. `risk_reading = "one_step"` is the earlier reading, f(s, a) one step ahead, kept to compare.

The constraint (`constraint`): "mean" is the paper's E[f] ≤ f₀. Measured, E[f] sits far below f₀ = 0.5 for
any policy that does not crash on most steps (issue 15: λ stayed 0 in every run), so "hinge" is offered: the
per-state excess E[max(0, f − f₀)] ≤ `risk_budget`; it binds on the risky states alone, whatever the mean.

At test time `shielded_act` is the risk shield: when the risk of the policy's action exceeds
`shield_threshold`, Gaussian-perturbed candidates around it are scored by the world model and the one with
the lowest risk is taken. The risk is the one the app's overlay shows (`shield_risk = "path"`): the
probability of a violation along the m*-step path with the action held, 1 − Π(1 − ĉ_t), calibrated when the
checkpoint carries a `RiskCalibration`; "one_step" scores f(s, a) as before.

The warning reading (`warning_lookahead`): the paper's m* (Eq. 11) falls to 1 where σ̂ is high, i.e. right
before collisions, so a path of m* steps cannot warn a second ahead (benchmarks/results/risk_quality.md).
For what the overlay and the shield read — never for training, which keeps Eq. 11 — a checkpoint may fix the
path length (world model `warning_steps`) and let the policy drive it after the first action
(`warning_rollout = "policy"`); `main.py risk-quality --write-checkpoint` sets both with the calibration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from gtr2l.agents.model_based import ModelBasedAgent, ModelBasedConfig
from gtr2l.agents.safety import c_star, dual_step
from gtr2l.models import Barrier
from gtr2l.models.calibration import RiskCalibration
from gtr2l.scenarios.spec import ScenarioSpec

ABLATION_SWITCHES = ("adaptive_horizon", "game_reasoning", "reachability")  # paper's w/o AH, w/o GR, w/o RC


@dataclass
class GTR2LConfig(ModelBasedConfig):
    """GTR2L on top of the model-based schedule (paper Table I values where it gives them)."""

    f0: float = 0.5
    """Risk constraint threshold f₀ (Eq. 17, paper Table I)."""
    dual_lr: float = 1e-3
    """Learning rate l_d of the multiplier λ (paper Table I)."""
    init_lambda: float = 0.0
    """λ at the start (kept >= 0)."""
    adaptive_horizon: bool = True
    """Ablation switch (False: w/o AH). The three switches are set here only: the world model's config takes
    them from here (`world_model_overrides`), and a `world_model` entry for one of them is refused."""
    game_reasoning: bool = True
    """Ablation switch (False: w/o GR): K-level reasoning, or level 0 only."""
    reachability: bool = True
    """Ablation switch (False: w/o RC): barrier-adjusted imagination and a trained barrier, or neither."""
    risk_reading: str = "lookahead"
    """Which f Eq. 22-26 read: "lookahead" = f(s^m, a^m) (Eq. 12) | "one_step" = f(s, a)."""
    constraint: str = "mean"
    """"mean": E[f] <= f0 (Eq. 17) | "hinge": E[max(0, f - f0)] <= risk_budget."""
    risk_budget: float = 0.002
    """The hinge's bound on E[max(0, f - f0)]; what the excess measured on S6 when it was chosen is in
    benchmarks/results/measurements_from_comments.md."""
    shield_threshold: float = 0.5
    """The test-time shield acts when the risk of the policy's action exceeds this."""
    shield_risk: str = "path"
    """What the shield scores: "path" = the (calibrated) path probability of the held action | "one_step" =
    f(s, a)."""
    shield_candidates: int = 32
    """Gaussian-perturbed candidate actions the shield scores."""
    shield_noise: float = 0.3
    """Std of the candidates' perturbation (normalised action units)."""
    shield_seed: int = 12345
    """Seed of the shield's own generator (deterministic evaluation)."""
    shield_perturb: str = "all"
    """Which action dimensions the shield's candidates perturb: "all" | "acceleration" (the first only; the
    lateral dimension, e.g. S6's lane change, stays the policy's)."""
    warning_rollout: str = "hold"
    """The overlay's and the shield's path: "hold" the scored action for every step, or "policy": the scored
    action first, then the agent's deterministic policy (its length: the world model's warning_steps)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        bad = [
            f"{name}={value!r} (choose {' or '.join(ok)})"
            for name, value, ok in (
                ("risk_reading", self.risk_reading, ("lookahead", "one_step")),
                ("constraint", self.constraint, ("mean", "hinge")),
                ("shield_risk", self.shield_risk, ("path", "one_step")),
                ("warning_rollout", self.warning_rollout, ("hold", "policy")),
                ("shield_perturb", self.shield_perturb, ("all", "acceleration")),
            )
            if value not in ok
        ]
        if bad:
            raise ValueError("GTR2LConfig: " + "; ".join(bad))
        twice = sorted(set(self.world_model) & set(ABLATION_SWITCHES))
        if twice:
            raise ValueError(
                f"GTR2LConfig: set the ablation switch(es) {', '.join(twice)} on the agent "
                f"(e.g. --set {twice[0]}=false), not inside world_model"
            )


class GTR2LAgent(ModelBasedAgent):
    config: GTR2LConfig
    method = "gtr2l"
    Config = GTR2LConfig
    world_model_defaults = {"hidden": (128, 128)}

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: GTR2LConfig | None = None,
        seed: int = 0,
        spec: ScenarioSpec | None = None,
    ):
        super().__init__(obs_dim, act_dim, config, seed, spec)
        self.barrier = Barrier(obs_dim, self.world_model.semantics, self.world_model.config)
        self.lam = float(self.config.init_lambda)
        self.shield_rng = torch.Generator().manual_seed(self.config.shield_seed)
        self.risk_calibration: RiskCalibration | None = None  # fitted by `main.py risk-quality --calibrate`
        self._actor_obs: torch.Tensor | None = None
        self._actor_f: torch.Tensor | None = None
        self._imagined_f: tuple[torch.Tensor, torch.Tensor] | None = None  # the last imagination round's f(s^m, a^m)

    def world_model_overrides(self):
        return {**super().world_model_overrides(), **{name: getattr(self.config, name) for name in ABLATION_SWITCHES}}

    # -- lines 21-26: imagination into D' ------------------------------------------------------------------
    def imagine(self, start_obs: torch.Tensor) -> dict[str, float]:
        img = self.world_model.imagine(start_obs, self.policy_for_imagination, barrier=self.barrier)
        self._imagined_f = (start_obs.detach(), img.final_risk())  # f(s^m, a^m) of these D states (Eq. 12)
        flat = img.flat()
        self.imagined.add_batch(
            obs=flat["obs"], act=flat["act"], cost=flat["cost"], next_obs=flat["next_obs"], risk=flat["risk"]
        )
        return {"horizon": float(img.m_star.float().mean()), "imagined_risk": float(flat["risk"].mean())}

    def end_episode(self) -> dict[str, float]:
        self._imagined_f = None  # not in checkpoints: each episode's updates start without it (exact resume)
        return super().end_episode()

    # -- line 27: critics on real data, −c* for unsafe transitions ------------------------------------------
    def c_star(self) -> float:
        return c_star(self.r_max, self.r_min, self.config.gamma, self.config.safe_horizon, self.lam)

    def td_target(self, batch):
        with torch.no_grad():
            next_act, next_logp = self.actor(batch["next_obs"])
            v = self.critic_target.min_q(batch["next_obs"], next_act) - self.alpha * next_logp
            if self.model_ready and self.lam > 0.0:
                v = v - self.lam * self.penalised(self.constrained_risk(batch["next_obs"], next_act))
            y_safe = batch["rew"] + self.config.gamma * (1.0 - batch["done"]) * v
            return torch.where(batch["cost"] > 0, torch.full_like(y_safe, -self.c_star()), y_safe)

    def constrained_risk(self, obs: torch.Tensor, act: torch.Tensor, grad: bool = False) -> torch.Tensor:
        """f of Eq. 22-26 for states obs [B, D] with first actions act [B, A] (see `risk_reading`)."""
        if self.config.risk_reading == "one_step":
            with torch.set_grad_enabled(grad):
                return self.world_model.risk(obs, act).f
        first = [act]

        def policy(o):  # the scored action first, then π for the rest of the m* steps
            return first.pop() if first else self.policy_for_imagination(o)

        return self.world_model.imagine(obs, policy, barrier=self.barrier, grad=grad).final_risk()

    def penalised(self, f: torch.Tensor) -> torch.Tensor:
        """The per-state quantity the constraint bounds: f ("mean") or max(0, f − f0) ("hinge")."""
        return f if self.config.constraint == "mean" else torch.clamp(f - self.config.f0, min=0.0)

    def constraint_violation(self, f: torch.Tensor) -> float:
        """−dJ_d/dλ: E[f] − f0 ("mean", Eq. 26); for "hinge" the relative excess E[max(0, f − f0)] / risk_budget
        − 1, so that dual_lr moves λ at the same pace as in the mean form although the excess is ~10⁻³."""
        if self.config.constraint == "mean":
            return float(f.mean()) - self.config.f0
        return float(self.penalised(f).mean()) / self.config.risk_budget - 1.0

    # -- line 28: actor on D ∪ D' with −λ·f -------------------------------------------------------------------
    def actor_states(self, batch):
        return self.mixed_states(batch)

    def actor_penalty(self, obs, act):
        if not self.model_ready:
            self._actor_f = None
            return None
        if self.lam == 0.0 and self.config.risk_reading == "lookahead" and self._imagined_f is not None:
            # at λ = 0 the term has no gradient: the dual and the barrier read the m-step risk of the last
            # imagination round (states from D, their own rollouts) instead of rolling out the actor states again
            self._actor_obs, self._actor_f = self._imagined_f
            return None
        f = self.constrained_risk(obs, act, grad=self.lam > 0.0)
        self._actor_obs, self._actor_f = obs.detach(), f.detach()
        return self.lam * self.penalised(f)

    # -- line 29: barrier and dual --------------------------------------------------------------------------
    def after_update(self, batch):
        self.world_model.zero_grad(set_to_none=True)  # the actor's risk term reached the model's weights
        if self._actor_f is None:
            return {"lambda": self.lam}
        f_mean = float(self._actor_f.mean())
        self.lam = dual_step(self.lam, self.config.dual_lr, self.constraint_violation(self._actor_f))
        info = {
            "lambda": self.lam,
            "f": f_mean,
            "f_excess": float(torch.clamp(self._actor_f - self.config.f0, min=0).mean()),
            "c_star": self.c_star(),
        }
        if self.world_model.config.reachability:  # the switch as the world model runs it (GTR2LConfig sets it)
            loss = self.barrier.loss(self._actor_obs, self._actor_f)
            self.barrier.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.barrier.optimizer.step()
            info["barrier_loss"] = loss.item()
        return info

    # -- test time --------------------------------------------------------------------------------------------
    def risk_of(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """f(s, a), one step ahead, for one observation and [K, act_dim] candidate actions."""
        with torch.no_grad():
            o = torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1).expand(len(actions), -1)
            return self.world_model.risk(o, torch.as_tensor(actions, dtype=torch.float32)).f.numpy()

    def warning_lookahead(self, obs, actions, lookahead=None, **kw):
        """The path the overlay and the shield score for rows obs [B, D] / actions [B, A]: its length is the world
        model's warning_steps (None: m* of Eq. 11, the paper's lookahead); `warning_rollout` says whether the
        action is held or the policy takes over after it. Training's imagination is not affected. `lookahead`:
        another implementation of WorldModel.lookahead with its signature (the app's fast path)."""
        policy = self.deterministic_policy if self.config.warning_rollout == "policy" else None
        return (lookahead or self.world_model.lookahead)(obs, actions, policy=policy, **kw)

    def deterministic_policy(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(obs, True)[0]

    def path_risk_of(self, obs: np.ndarray, actions: np.ndarray, lookahead=None) -> np.ndarray:
        """Raw path probability 1 − Π(1 − ĉ_t) of each of [K, act_dim] actions along the warning path."""
        o = np.repeat(np.asarray(obs, dtype=np.float32).reshape(1, -1), len(actions), axis=0)
        la = self.warning_lookahead(o, np.asarray(actions, dtype=np.float32), lookahead=lookahead)
        return la.path_probability().numpy()

    def calibrated(self, raw: np.ndarray) -> np.ndarray:
        """The checkpoint's calibration applied to raw path probabilities (identity without one)."""
        return raw if self.risk_calibration is None else self.risk_calibration(raw)

    def shield_score(self, obs: np.ndarray, actions: np.ndarray, lookahead=None) -> np.ndarray:
        """The risk the shield compares with its threshold, per candidate action (see `shield_risk`)."""
        if self.config.shield_risk == "one_step":
            return self.risk_of(obs, actions)
        return self.calibrated(self.path_risk_of(obs, actions, lookahead))

    def shielded_act(self, obs: np.ndarray, lookahead=None) -> tuple[np.ndarray, dict[str, Any]]:
        """The deterministic policy action, replaced by the lowest-risk perturbed candidate when its risk
        exceeds the threshold.

        info: f_before (risk of the policy's action), f_after (risk of the action returned), shield_used
        (bool), candidates (how many were scored; 0 when the shield stayed off). `lookahead`: another
        implementation of WorldModel.lookahead to score with (the app's fast path).
        """
        cfg = self.config
        action = self.act(obs, deterministic=True)
        f_before = float(self.shield_score(obs, action[None], lookahead)[0]) if self.model_ready else 0.0
        info: dict[str, Any] = {"f_before": f_before, "f_after": f_before, "shield_used": False, "candidates": 0}
        if not self.model_ready or f_before <= cfg.shield_threshold:
            return action, info
        noise = torch.randn((cfg.shield_candidates, self.act_dim), generator=self.shield_rng).numpy()
        if cfg.shield_perturb == "acceleration":
            noise[:, 1:] = 0.0
        candidates = np.clip(action[None] + cfg.shield_noise * noise, -1.0, 1.0).astype(np.float32)
        candidates = np.concatenate([action[None], candidates])
        risks = self.shield_score(obs, candidates, lookahead)
        best = int(np.argmin(risks))
        info.update(f_after=float(risks[best]), shield_used=best != 0, candidates=len(candidates))
        return candidates[best], info

    # -- checkpoints --------------------------------------------------------------------------------------------
    def modules(self):
        return {**super().modules(), "barrier": self.barrier}

    def optimizers(self):
        return {**super().optimizers(), "barrier": self.barrier.optimizer}

    def extra_state(self):
        state = {**super().extra_state(), "lambda": self.lam, "shield_rng": self.shield_rng.get_state()}
        if self.risk_calibration is not None:
            state["risk_calibration"] = self.risk_calibration.to_state()
        return state

    def load_extra_state(self, state):
        super().load_extra_state(state)
        self.lam = float(state["lambda"])
        self.shield_rng.set_state(state["shield_rng"])
        calib = state.get("risk_calibration")  # absent in checkpoints written before calibration existed
        self.risk_calibration = None if calib is None else RiskCalibration.from_state(calib)
