"""SMBPO (Thomas et al. 2021, "Safe RL by imagining the near future"), on the shared SAC core.

An ensemble world model (level 0 only: no K-level reasoning, no barrier, no adaptive horizon) is rolled out
for a fixed H steps from real states under the policy. Imagined transitions get the task reward recomputed
from the predicted state (`ObservationReward`) minus the predicted cost; a transition whose predicted cost
probability exceeds `unsafe_threshold` is unsafe and ends its rollout. The critics and the actor train on a
mix of real (D) and imagined (D') data, and every unsafe transition, real or imagined, gets the target −c*
(Eq. 21 with λ = 0 and H the rollout horizon), so reaching an unsafe state within H steps is never worth it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from gtr2l.agents.model_based import ModelBasedAgent, ModelBasedConfig, fixed_horizon_model
from gtr2l.agents.safety import ObservationReward, c_star


@dataclass
class SMBPOConfig(ModelBasedConfig):
    """SMBPO's rollout settings on top of the model-based schedule."""

    rollout_horizon: int = 5
    """H: imagined steps per rollout (also the c* horizon)."""
    real_ratio: float = 0.5
    """Share of real transitions in each critic and actor batch (the rest from D')."""
    unsafe_threshold: float = 0.5
    """Predicted cost probability above which an imagined step is unsafe (and ends its rollout)."""


class SMBPOAgent(ModelBasedAgent):
    config: SMBPOConfig
    method = "smbpo"
    Config = SMBPOConfig

    def __init__(self, obs_dim, act_dim, config=None, seed=0, spec=None):
        super().__init__(obs_dim, act_dim, config, seed, spec)
        self.reward_of = ObservationReward(spec) if spec is not None else None

    def world_model_overrides(self):
        return {
            **super().world_model_overrides(),
            **fixed_horizon_model(self.config.rollout_horizon, self.config.unsafe_threshold),
        }

    def imagined_columns(self):
        return {"obs": self.obs_dim, "act": self.act_dim, "rew": 1, "cost": 1, "next_obs": self.obs_dim, "done": 1}

    def imagine(self, start_obs):
        flat = self.world_model.imagine(start_obs, self.policy_for_imagination).flat()
        unsafe = (flat["cost"] > self.config.unsafe_threshold).float()
        task = self.reward_of(flat["next_obs"]) if self.reward_of is not None else torch.zeros_like(unsafe)
        self.imagined.add_batch(
            obs=flat["obs"], act=flat["act"], rew=task - unsafe, cost=unsafe, next_obs=flat["next_obs"], done=unsafe
        )
        return {"imagined_unsafe": float(unsafe.mean())}

    def training_batch(self, batch):
        """real_ratio of the batch from D, the rest from D' (once the model has imagined anything)."""
        if not self.model_ready or not len(self.imagined):
            return batch
        n_real = max(1, round(self.config.batch_size * self.config.real_ratio))
        fake = self.sample(self.imagined, self.config.batch_size - n_real)
        return {k: torch.cat([batch[k][:n_real], fake[k]]) for k in batch}

    def td_target(self, batch):
        y = super().td_target(batch)
        penalty = c_star(self.r_max, self.r_min, self.config.gamma, self.config.rollout_horizon)
        return torch.where(batch["cost"] > 0, torch.full_like(y, -penalty), y)
