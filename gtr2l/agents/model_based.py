"""What the model-based methods (GTR2L, SMBPO, FNI-RL) share: a world model fitted on D, an imagined buffer
D', and the episode-level schedule of Algorithm 1.

Schedule (paper Algorithm 1, the same for all three so they differ only in what they imagine and how they
use it): during an episode the agent only acts and stores transitions in D (lines 7-10); after it,
the world model is fitted on recent data of D (lines 11-16), then the agent makes one update per
environment step of the episode (lines 17-31), each update starting with an imagination round from the
sampled real states when one is due.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from gtr2l.agents.replay import ReplayBuffer
from gtr2l.agents.sac import SACAgent, SACConfig
from gtr2l.agents.safety import reward_bounds
from gtr2l.models import StateSemantics, WorldModel, WorldModelConfig
from gtr2l.scenarios.observation import ObservationLayout
from gtr2l.scenarios.spec import ScenarioSpec


@dataclass
class ModelBasedConfig(SACConfig):
    """SAC plus the world-model schedule."""

    world_model: dict = field(default_factory=dict)
    """WorldModelConfig field overrides, e.g. {"ensemble_size": 7}; they win over the method's own."""
    model_fit_every: int = 1
    """Episodes between world-model fits (Algorithm 1: every episode)."""
    model_fit_updates: int = 60
    """Gradient steps per fit at most (early stopping may end it sooner)."""
    model_fit_window: int = 20_000
    """Fit on the newest this many real transitions."""
    model_min_transitions: int = 256
    """No fit (and no imagination) before D holds this many transitions."""
    imagined_buffer_size: int = 20_000
    """Capacity of D' (the oldest imagined data goes first)."""
    imagine_every: int = 4
    """Agent updates between imagination rounds."""
    rollout_batch: int = 64
    """Start states per imagination round (sampled from D)."""
    safe_horizon: int = 5
    """H of the c* penalty (Eq. 21)."""
    reward_bounds: str = "scenario"
    """Where r̄, r̲ of c* (Eq. 21) come from: "scenario" = the task reward's analytic bounds
    (safety.reward_bounds: speed limit / ω1 and −log 2; the shipped agents' reading), "replay" = min and max of
    the rewards stored in D so far, "last_episode" = min and max over the last episode's rewards (the two
    readings of the authors' code); the stored rewards are r − c and include the +100 goal bonus."""
    reward_max: float | None = None
    """r̄ set explicitly (overrides reward_bounds for r̄); None: from reward_bounds."""
    reward_min: float | None = None
    """r̲ set explicitly (overrides reward_bounds for r̲); None: from reward_bounds."""

    def __post_init__(self) -> None:
        if self.reward_bounds not in ("scenario", "replay", "last_episode"):
            raise ValueError(
                f"reward_bounds must be 'scenario', 'replay' or 'last_episode', got {self.reward_bounds!r}"
            )


def fixed_horizon_model(horizon: int, stop_on_cost: float) -> dict[str, Any]:
    """The world model of the model-based baselines (SMBPO, FNI-RL): one level (no game reasoning), no barrier,
    every rollout `horizon` steps long, each stopping once its predicted cost exceeds `stop_on_cost`."""
    return {
        "game_reasoning": False,
        "reachability": False,
        "adaptive_horizon": False,
        "m_base": float(horizon),
        "m_min": horizon,
        "m_max": horizon,
        "stop_on_cost": stop_on_cost,
    }


class ModelBasedAgent(SACAgent):
    """SACAgent + world model + D'. Subclasses set `world_model_defaults` and the imagination they need."""

    config: ModelBasedConfig

    Config = ModelBasedConfig
    world_model_defaults: dict[str, Any] = {}

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: ModelBasedConfig | None = None,
        seed: int = 0,
        spec: ScenarioSpec | None = None,
    ):
        super().__init__(obs_dim, act_dim, config, seed, spec)
        sem = StateSemantics.from_layout(ObservationLayout.for_spec(spec)) if spec is not None else StateSemantics()
        self.world_model = WorldModel(obs_dim, act_dim, sem, self.world_model_config())
        self.imagined = ReplayBuffer(self.config.imagined_buffer_size, self.imagined_columns())
        self.scenario_bounds = reward_bounds(spec)
        self.r_max, self.r_min = self.reward_bounds_now()
        self.model_ready = False  # the world model has been fitted at least once
        self.episodes_seen = 0
        self._episode_steps = 0

    def world_model_overrides(self) -> dict[str, Any]:
        """WorldModelConfig values this method sets (the config's `world_model` dict still wins)."""
        return dict(self.world_model_defaults)

    def world_model_config(self) -> WorldModelConfig:
        values = {**WorldModelConfig().to_dict(), **self.world_model_overrides(), **self.config.world_model}
        return WorldModelConfig.from_dict(values)

    def imagined_columns(self) -> dict[str, int]:
        return {"obs": self.obs_dim, "act": self.act_dim, "cost": 1, "next_obs": self.obs_dim, "risk": 1}

    # -- Algorithm 1 schedule --------------------------------------------------------------------------
    def observe(self, obs, act, rew, cost, next_obs, terminated) -> None:
        super().observe(obs, act, rew, cost, next_obs, terminated)
        self._episode_steps += 1

    def step_updates(self) -> dict[str, float]:
        return {}  # model-based methods update after the episode (Algorithm 1)

    def reward_bounds_now(self, episode_steps: int = 0) -> tuple[float, float]:
        """(r̄, r̲) for c* under `reward_bounds` (explicit reward_max / reward_min win); with no data yet the
        data readings fall back to the scenario's bounds. `episode_steps`: length of the episode just ended."""
        cfg = self.config
        r_max, r_min = self.scenario_bounds
        buf = self.replay
        n = len(buf) if cfg.reward_bounds == "replay" else min(episode_steps, len(buf))
        if cfg.reward_bounds != "scenario" and n > 0:
            rew = buf.data["rew"][(buf.head - n + np.arange(n)) % buf.capacity]  # the newest n, reward column only
            r_max, r_min = float(rew.max()), float(rew.min())
        return (
            r_max if cfg.reward_max is None else float(cfg.reward_max),
            r_min if cfg.reward_min is None else float(cfg.reward_min),
        )

    def end_episode(self) -> dict[str, float]:
        steps, self._episode_steps = self._episode_steps, 0
        if self.config.reward_bounds != "scenario":
            self.r_max, self.r_min = self.reward_bounds_now(steps)
        self.episodes_seen += 1
        cfg = self.config
        if self.total_steps < cfg.learning_starts:
            return {}
        logs: dict[str, float] = {}
        if len(self.replay) >= cfg.model_min_transitions and (
            self.episodes_seen % cfg.model_fit_every == 0 or not self.model_ready
        ):
            logs.update(self.fit_world_model())
        updates = [self.update() for _ in range(steps * cfg.updates_per_step)]
        for k in {k for d in updates for k in d}:
            logs[k] = float(np.mean([d[k] for d in updates if k in d]))
        return logs

    def fit_world_model(self) -> dict[str, float]:
        """Lines 11-16: fit every level and member on (s, a) -> (s' - s, c) from recent real data."""
        data = self.replay.latest(self.config.model_fit_window)
        stats = self.world_model.fit(
            data["obs"], data["act"], data["next_obs"], data["cost"][:, 0], max_updates=self.config.model_fit_updates
        )
        self.model_ready = True
        return {"model_loss": float(np.mean(stats["holdout_nll"])), "model_epochs": float(stats["epochs"])}

    def update(self, batch=None) -> dict[str, float]:
        """Imagine from the sampled real states when due, then one SAC-core update on `training_batch`."""
        batch = self.sample(self.replay) if batch is None else batch
        info: dict[str, float] = {}
        if self.model_ready and self.total_updates % self.config.imagine_every == 0:
            info.update(self.imagine(batch["obs"][: self.config.rollout_batch]))
        info.update(super().update(self.training_batch(batch)))
        return info

    def training_batch(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The batch the critics train on (real data only unless a method mixes in D')."""
        return batch

    def imagine(self, start_obs: torch.Tensor) -> dict[str, float]:
        """One imagination round from `start_obs` into D'; returns logs."""
        raise NotImplementedError

    def policy_for_imagination(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(obs)[0]

    def mixed_states(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """States from D (the batch) and as many from D' (Eq. 25: s ~ D ∪ D')."""
        if not self.model_ready or len(self.imagined) == 0:
            return batch["obs"]
        extra = self.sample(self.imagined, len(batch["obs"]))["obs"]
        return torch.cat([batch["obs"], extra], dim=0)

    # -- checkpoints -----------------------------------------------------------------------------------
    def modules(self):
        return {**super().modules(), "world_model": self.world_model}

    def optimizers(self):
        return {**super().optimizers(), "world_model": self.world_model.optimizer}

    def buffers(self):
        return {**super().buffers(), "imagined": self.imagined}

    def extra_state(self) -> dict[str, Any]:
        return {**super().extra_state(), "model_ready": self.model_ready, "episodes_seen": self.episodes_seen}

    def load_extra_state(self, state):
        super().load_extra_state(state)
        self.model_ready = bool(state["model_ready"])
        self.episodes_seen = int(state["episodes_seen"])
