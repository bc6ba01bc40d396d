"""SAC-Lag (Ha et al. 2020): SAC with a cost critic and a Lagrange multiplier against a cost limit.

A second twin critic learns the discounted cost Q_c(s, a) = E[Σ γ_c^t c_t]. The actor minimises
α log π − Q + λ·Q_c, and the multiplier follows the dual gradient of the constraint E[Q_c(s, π(s))] ≤ d:

    λ ← max(0, λ + l_d · (E[Q_c(s, π(s))] − d)).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import torch
from torch.nn import functional as F

from gtr2l.agents.sac import SACAgent, SACConfig, TwinCritic, polyak
from gtr2l.agents.safety import dual_step
from gtr2l.scenarios.spec import ScenarioSpec


@dataclass
class SACLagConfig(SACConfig):
    """SAC plus the cost critic and the dual variable."""

    cost_limit: float = 0.1
    """d: allowed discounted cost per state (0.1 is about a 10% chance of one collision ahead)."""
    cost_gamma: float = 0.99
    """Discount of the cost critic."""
    dual_lr: float = 1e-3
    """Learning rate l_d of the multiplier λ (paper Table I's dual learning rate)."""
    init_lambda: float = 0.0
    """Initial multiplier λ (kept >= 0)."""


class SACLagAgent(SACAgent):
    config: SACLagConfig
    method = "sac-lag"
    Config = SACLagConfig

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACLagConfig | None = None,
        seed: int = 0,
        spec: ScenarioSpec | None = None,
    ):
        super().__init__(obs_dim, act_dim, config, seed, spec)
        cfg = self.config
        self.cost_critic = TwinCritic(obs_dim, act_dim, tuple(cfg.hidden_sizes))
        self.cost_critic_target = copy.deepcopy(self.cost_critic).requires_grad_(False)
        self.cost_critic_opt = torch.optim.Adam(self.cost_critic.parameters(), lr=cfg.critic_lr)
        self.lam = float(cfg.init_lambda)

    def update_critic(self, batch):
        info = super().update_critic(batch)
        with torch.no_grad():
            next_act, _ = self.actor(batch["next_obs"])
            qc_next = torch.max(*self.cost_critic_target(batch["next_obs"], next_act))
            y = batch["cost"] + self.config.cost_gamma * (1.0 - batch["done"]) * qc_next
        c1, c2 = self.cost_critic(batch["obs"], batch["act"])
        loss = 0.5 * (F.mse_loss(c1, y) + F.mse_loss(c2, y))
        self.cost_critic_opt.zero_grad()
        loss.backward()
        self.cost_critic_opt.step()
        info.update(cost_critic_loss=loss.item(), qc=c1.mean().item())
        return info

    def actor_penalty(self, obs, act):
        qc = torch.max(*self.cost_critic(obs, act))
        self._qc_pi = qc.detach().mean().item()
        return self.lam * qc

    def after_update(self, batch):
        self.lam = dual_step(self.lam, self.config.dual_lr, self._qc_pi - self.config.cost_limit)
        polyak(self.cost_critic_target, self.cost_critic, self.config.tau)
        self.cost_critic_opt.zero_grad(set_to_none=True)
        return {"lambda": self.lam}

    def modules(self):
        return {**super().modules(), "cost_critic": self.cost_critic, "cost_critic_target": self.cost_critic_target}

    def optimizers(self):
        return {**super().optimizers(), "cost_critic": self.cost_critic_opt}

    def extra_state(self) -> dict[str, Any]:
        return {**super().extra_state(), "lambda": self.lam}

    def load_extra_state(self, state):
        super().load_extra_state(state)
        self.lam = float(state["lambda"])
