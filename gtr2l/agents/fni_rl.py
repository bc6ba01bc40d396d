"""FNI-RL (He et al. 2023, fear-neuro-inspired RL), a compact version on the shared SAC core.

* An **adversary** ν(s) ∈ [-1, 1]^A perturbs the ego's action in imagination, a_adv = clip(π(s) + ε·ν(s)),
  and is trained to maximise the world model's predicted cost of the perturbed action (the "what if things
  go wrong" of the amygdala model).
* **Imagined rollouts** run H steps from real states with the adversarially perturbed policy; their states
  go to D', and their empirical violation rate is logged.
* **Fear** of (s, a): fear = β·ĉ(s, a_adv) + (1 − β)·σ̂(s, a) -- the predicted violation probability under
  the adversary's perturbation plus the model's normalised uncertainty.
* The actor minimises α log π − Q + λ·fear on D ∪ D'; the **multiplier** follows
  λ ← max(0, λ + l_d·(E[fear] − fear_target)).
* The critics train on real data, and every **violation** (real cost > 0) has its target overwritten with
  −C/(1 − γ), C = `violation_penalty` (default r̄ − r̲ of the scenario).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gtr2l.agents.model_based import ModelBasedAgent, ModelBasedConfig, fixed_horizon_model
from gtr2l.agents.sac import SquashedGaussianActor
from gtr2l.agents.safety import dual_step
from gtr2l.scenarios.spec import ScenarioSpec


@dataclass
class FNIRLConfig(ModelBasedConfig):
    """FNI-RL's fear, adversary and multiplier settings."""

    rollout_horizon: int = 5
    """H: imagined steps per adversarial rollout."""
    fear_beta: float = 0.9
    """β: weight of the violation probability against the uncertainty in the fear."""
    fear_target: float = 0.1
    """The multiplier pushes E[fear] below this."""
    dual_lr: float = 1e-3
    """Learning rate of the multiplier λ."""
    init_lambda: float = 0.0
    """Initial multiplier λ (kept >= 0)."""
    adversary_scale: float = 0.3
    """ε: the adversary's largest perturbation of the action (normalised action units)."""
    adversary_lr: float = 3e-4
    """Learning rate of the adversary's policy."""
    violation_threshold: float = 0.5
    """Predicted cost probability that counts as a violation in the rollouts (and ends them)."""
    violation_penalty: float | None = None
    """C in the violation target −C/(1−γ); None: r̄ − r̲ of the scenario."""


class FNIRLAgent(ModelBasedAgent):
    config: FNIRLConfig
    method = "fni-rl"
    Config = FNIRLConfig

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: FNIRLConfig | None = None,
        seed: int = 0,
        spec: ScenarioSpec | None = None,
    ):
        super().__init__(obs_dim, act_dim, config, seed, spec)
        cfg = self.config
        self.adversary = SquashedGaussianActor(obs_dim, act_dim, tuple(cfg.hidden_sizes))
        self.adversary_opt = torch.optim.Adam(self.adversary.parameters(), lr=cfg.adversary_lr)
        self.lam = float(cfg.init_lambda)
        self.penalty = cfg.violation_penalty if cfg.violation_penalty is not None else self.r_max - self.r_min
        self._fear: torch.Tensor | None = None

    def world_model_overrides(self):
        return {
            **super().world_model_overrides(),
            **fixed_horizon_model(self.config.rollout_horizon, self.config.violation_threshold),
        }

    def perturbed(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return (act + self.config.adversary_scale * self.adversary(obs, deterministic=True)[0]).clamp(-1.0, 1.0)

    def imagine(self, start_obs):
        img = self.world_model.imagine(start_obs, lambda s: self.perturbed(s, self.actor(s)[0]))
        flat = img.flat()
        violated = (flat["cost"] > self.config.violation_threshold).float()
        self.imagined.add_batch(
            obs=flat["obs"], act=flat["act"], cost=flat["cost"], next_obs=flat["next_obs"], risk=flat["risk"]
        )
        return {"imagined_violation_rate": float(violated.mean())}

    def fear(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        """β·ĉ(s, a_adv) + (1 − β)·σ̂(s, a), differentiable in the ego action."""
        beta = self.config.fear_beta
        cost_adv = self.world_model.predict(obs, self.perturbed(obs, act).detach() + (act - act.detach())).cost
        sigma = self.world_model.predict(obs, act).sigma_hat
        return beta * cost_adv + (1.0 - beta) * sigma

    def td_target(self, batch):
        y = super().td_target(batch)
        return torch.where(batch["cost"] > 0, torch.full_like(y, -self.penalty / (1.0 - self.config.gamma)), y)

    def actor_states(self, batch):
        return self.mixed_states(batch)

    def actor_penalty(self, obs, act):
        if not self.model_ready:
            self._fear = None
            return None
        fear = self.fear(obs, act)
        self._fear, self._fear_obs, self._fear_act = fear.detach(), obs.detach(), act.detach()
        return self.lam * fear

    def after_update(self, batch):
        self.world_model.zero_grad(set_to_none=True)
        if self._fear is None:
            return {"lambda": self.lam}
        fear = float(self._fear.mean())
        self.lam = dual_step(self.lam, self.config.dual_lr, fear - self.config.fear_target)
        # adversary: maximise the predicted cost of the perturbed action
        adv_cost = self.world_model.predict(self._fear_obs, self.perturbed(self._fear_obs, self._fear_act)).cost
        loss = -adv_cost.mean()
        self.adversary_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.adversary_opt.step()
        self.world_model.zero_grad(set_to_none=True)
        return {"lambda": self.lam, "f": fear, "adversary_cost": -loss.item()}

    def modules(self):
        return {**super().modules(), "adversary": self.adversary}

    def optimizers(self):
        return {**super().optimizers(), "adversary": self.adversary_opt}

    def extra_state(self):
        return {**super().extra_state(), "lambda": self.lam}

    def load_extra_state(self, state):
        super().load_extra_state(state)
        self.lam = float(state["lambda"])
