"""The shared soft actor-critic core (Haarnoja et al. 2018) and the plain SAC baseline.

Every learned method (SAC, SAC-Lag, SMBPO, FNI-RL, GTR2L) subclasses `SACAgent`, so all of them use the same
squashed-Gaussian actor, twin critics, Polyak-averaged target critics and automatic entropy tuning (paper
§IV-D: "every method employed an identical policy network architecture"). A method changes the algorithm
only through three small hooks, each a few lines in its own module:

* ``td_target(batch)``   -- the critic target y (SAC: r + γ(1-d)(min Q̄(s', a') - α log π(a'|s')));
* ``actor_penalty(obs, act)`` -- a per-state term added to the actor loss (GTR2L: λ·f(s, a); SAC-Lag: λ·Q_c);
* ``actor_states(batch)`` -- the states the actor is trained on (GTR2L: D ∪ D').

Plus ``after_update`` / ``end_episode`` for dual variables, world-model fits and imagination.

Actions are normalised to [-1, 1]^act_dim (tanh squashing); the environment maps them to physical units.
``tau`` follows the paper's table: it is the *keep* factor of the target networks,
θ̄ ← τ·θ̄ + (1 − τ)·θ with τ = 0.995.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from gtr2l.agents.replay import ReplayBuffer
from gtr2l.scenarios.spec import ScenarioSpec

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0
VECTOR_COLUMNS = ("obs", "act", "next_obs")  # replay columns kept [B, width]; the others become [B]
CHECKPOINT_FORMAT = "gtr2l-agent"
CHECKPOINT_VERSION = 1


@dataclass
class SACConfig:
    """Hyperparameters shared by every SAC-based method (defaults: the paper's Table I where it has one)."""

    hidden_sizes: tuple[int, ...] = (256, 256)
    """Actor and critic MLP widths (ReLU), the same for every method."""
    actor_lr: float = 3e-4
    """Actor learning rate l_a (paper Table I)."""
    critic_lr: float = 3e-4
    """Critic learning rate l_c (paper Table I)."""
    alpha_lr: float = 3e-4
    """Entropy-temperature learning rate (the paper is silent; SB3 uses the actor's)."""
    gamma: float = 0.99
    """Discount factor γ (paper Table I)."""
    tau: float = 0.995
    """Target keep factor: target <- tau·target + (1 - tau)·online (the paper's τ)."""
    batch_size: int = 64
    """RL mini-batch size (paper Table I)."""
    buffer_size: int = 200_000
    """Capacity of the real replay buffer D (1000 S1 episodes are about 120k steps)."""
    learning_starts: int = 500
    """Environment steps with uniform random actions before the first update."""
    update_every: int = 1
    """Environment steps between update rounds; a round makes update_every·updates_per_step updates."""
    updates_per_step: int = 1
    """Gradient steps per environment step."""
    init_alpha: float = 1.0
    """Initial entropy temperature α (learned from there towards target_entropy)."""
    target_entropy: float | None = None
    """Entropy target of the temperature's update; None: -act_dim (SAC's usual choice)."""


def mlp(inp: int, out: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for h in hidden:
        layers += [nn.Linear(inp, h), nn.ReLU()]
        inp = h
    layers.append(nn.Linear(inp, out))
    return nn.Sequential(*layers)


class SquashedGaussianActor(nn.Module):
    """π(a|s): a diagonal Gaussian in pre-tanh space, squashed by tanh into [-1, 1]."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.body = mlp(obs_dim, 2 * act_dim, hidden)
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor, deterministic: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """(action, log π(action|obs)) with the tanh change-of-variables correction."""
        mean, log_std = self.body(obs).split(self.act_dim, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        std = log_std.exp()
        u = mean if deterministic else mean + std * torch.randn_like(mean)
        logp = (-0.5 * ((u - mean) / std) ** 2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        # log(1 - tanh(u)^2), written stably
        logp = logp - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), logp


class TwinCritic(nn.Module):
    """Two independent Q networks Q_1, Q_2(s, a) (clipped double-Q)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, 1, hidden)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.cat([obs, act], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)

    def min_q(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return torch.min(*self(obs, act))


def polyak(target: nn.Module, online: nn.Module, keep: float) -> None:
    """θ̄ ← keep·θ̄ + (1 − keep)·θ."""
    with torch.no_grad():
        for t, o in zip(target.parameters(), online.parameters()):
            t.mul_(keep).add_(o, alpha=1.0 - keep)


class SACAgent:
    """Plain SAC, and the base class of every learned method.

    The training loop calls ``act`` / ``explore`` to choose actions, ``observe`` to store each real
    transition, ``step_updates`` after each environment step and ``end_episode`` after each episode.
    """

    method = "sac"
    Config = SACConfig

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        seed: int = 0,
        spec: ScenarioSpec | None = None,
    ):
        self.config = config if config is not None else self.Config()
        cfg = self.config
        self.obs_dim, self.act_dim, self.spec = obs_dim, act_dim, spec
        self.scenario = spec.name if spec is not None else None
        # the scenario version the agent was trained on: the current one for a new agent, the checkpoint's for a
        # loaded one (so that re-saving an old agent, e.g. with a risk calibration, keeps its true version)
        self.scenario_version: int | None = spec.version if spec is not None else None
        self.rng = np.random.default_rng(seed)
        hidden = tuple(cfg.hidden_sizes)
        self.actor = SquashedGaussianActor(obs_dim, act_dim, hidden)
        self.critic = TwinCritic(obs_dim, act_dim, hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor(math.log(cfg.init_alpha), requires_grad=True)
        self.target_entropy = float(-act_dim if cfg.target_entropy is None else cfg.target_entropy)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.critic_lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.alpha_lr)
        self.replay = ReplayBuffer(cfg.buffer_size, self.real_columns())
        self.total_steps = 0  # environment steps observed
        self.total_updates = 0  # gradient steps made

    # -- acting ----------------------------------------------------------------------------------------
    @property
    def alpha(self) -> torch.Tensor:
        return self.log_alpha.detach().exp()

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """The policy's normalised action for one observation (sampled, or the mean when deterministic)."""
        with torch.no_grad():
            a, _ = self.actor(torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1), deterministic)
        return a[0].numpy().astype(np.float32)

    def explore(self, obs: np.ndarray) -> np.ndarray:
        """The training-time action: uniform random before `learning_starts`, the stochastic policy after."""
        if self.total_steps < self.config.learning_starts:
            return self.rng.uniform(-1.0, 1.0, self.act_dim).astype(np.float32)
        return self.act(obs)

    # -- data ------------------------------------------------------------------------------------------
    def real_columns(self) -> dict[str, int]:
        return {"obs": self.obs_dim, "act": self.act_dim, "rew": 1, "cost": 1, "next_obs": self.obs_dim, "done": 1}

    def observe(self, obs, act, rew: float, cost: float, next_obs, terminated: bool) -> None:
        """Store one real transition in D (``terminated``: the episode ended by collision/goal, not time)."""
        self.replay.add(obs=obs, act=act, rew=rew, cost=cost, next_obs=next_obs, done=float(terminated))
        self.total_steps += 1

    def sample(self, buffer: ReplayBuffer, batch_size: int | None = None) -> dict[str, torch.Tensor]:
        """A mini-batch of `buffer` as tensors: obs/act/next_obs [B, width], scalar columns [B]."""
        raw = buffer.sample(batch_size or self.config.batch_size, self.rng)
        return {k: torch.from_numpy(v) if k in VECTOR_COLUMNS else torch.from_numpy(v[:, 0]) for k, v in raw.items()}

    # -- learning --------------------------------------------------------------------------------------
    def step_updates(self) -> dict[str, float]:
        """Called after every environment step: run an update round when one is due; mean losses or {}."""
        cfg = self.config
        if self.total_steps < cfg.learning_starts or self.total_steps % cfg.update_every:
            return {}
        logs: list[dict[str, float]] = [self.update() for _ in range(cfg.update_every * cfg.updates_per_step)]
        return {k: float(np.mean([d[k] for d in logs])) for k in logs[0]} if logs else {}

    def end_episode(self) -> dict[str, float]:
        """Called after every episode (model-based methods fit their world model here)."""
        return {}

    def update(self, batch: dict[str, torch.Tensor] | None = None) -> dict[str, float]:
        """One gradient step of critics, actor, temperature, then the targets (on a fresh batch of D)."""
        batch = self.sample(self.replay) if batch is None else batch
        info = self.update_critic(batch)
        info.update(self.update_actor(self.actor_states(batch)))
        info.update(self.after_update(batch))
        polyak(self.critic_target, self.critic, self.config.tau)
        self.total_updates += 1
        return info

    def td_target(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """SAC's soft Bellman target r + γ(1 − d)(min_z Q̄_z(s', a') − α log π(a'|s')), a' ~ π(·|s')."""
        with torch.no_grad():
            next_act, next_logp = self.actor(batch["next_obs"])
            v = self.critic_target.min_q(batch["next_obs"], next_act) - self.alpha * next_logp
            return batch["rew"] + self.config.gamma * (1.0 - batch["done"]) * v

    def update_critic(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        y = self.td_target(batch)
        q1, q2 = self.critic(batch["obs"], batch["act"])
        loss = 0.5 * (F.mse_loss(q1, y) + F.mse_loss(q2, y))
        self.critic_opt.zero_grad()
        loss.backward()
        self.critic_opt.step()
        return {"critic_loss": loss.item(), "q": q1.mean().item()}

    def actor_states(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        return batch["obs"]

    def actor_penalty(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor | None:
        """A per-state term to *minimise* in the actor loss; None for plain SAC."""
        return None

    def update_actor(self, obs: torch.Tensor) -> dict[str, float]:
        """Actor: minimise E[α log π(a|s) − min_z Q_z(s, a) + penalty(s, a)]; then the temperature."""
        act, logp = self.actor(obs)
        q = self.critic.min_q(obs, act)
        objective = self.alpha * logp - q
        penalty = self.actor_penalty(obs, act)
        if penalty is not None:
            objective = objective + penalty
        loss = objective.mean()
        self.actor_opt.zero_grad()
        loss.backward()
        self.actor_opt.step()
        self.critic_opt.zero_grad(set_to_none=True)  # the actor loss also filled the critics' grads
        alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.alpha_opt.zero_grad()
        alpha_loss.backward()
        self.alpha_opt.step()
        out = {"actor_loss": loss.item(), "alpha": self.alpha.item(), "entropy": -logp.mean().item()}
        if penalty is not None:
            out["actor_penalty"] = penalty.mean().item()
        return out

    def after_update(self, batch: dict[str, torch.Tensor]) -> dict[str, float]:
        """Dual-variable and other per-update steps of the subclasses."""
        return {}

    # -- checkpoints -----------------------------------------------------------------------------------
    def modules(self) -> dict[str, nn.Module]:
        """Networks saved in every checkpoint (subclasses add theirs)."""
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target}

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}

    def buffers(self) -> dict[str, ReplayBuffer]:
        return {"real": self.replay}

    def extra_state(self) -> dict[str, Any]:
        """Scalars and tensors that are not modules (dual variables, counters)."""
        return {
            "log_alpha": self.log_alpha.detach().clone(),
            "total_steps": self.total_steps,
            "total_updates": self.total_updates,
        }

    def load_extra_state(self, state: dict[str, Any]) -> None:
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.total_steps = int(state["total_steps"])
        self.total_updates = int(state["total_updates"])

    def state_dict(self, training_state: bool = True) -> dict[str, Any]:
        """Everything to rebuild the agent; with ``training_state`` also buffers, optimisers and the agent's
        numpy RNG (what an exact resume needs; the trainer saves torch's global RNG). Plain containers and
        tensors only (``weights_only`` loading)."""
        state: dict[str, Any] = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "method": self.method,
            "scenario": self.scenario,
            "scenario_version": self.scenario_version,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "config": config_to_dict(self.config),
            "modules": {k: m.state_dict() for k, m in self.modules().items()},
            "extra": self.extra_state(),
        }
        if training_state:
            state["optimizers"] = {k: o.state_dict() for k, o in self.optimizers().items()}
            state["buffers"] = {k: b.state_dict() for k, b in self.buffers().items()}
            state["rng"] = {"numpy": self.rng.bit_generator.state}
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if "format" in state:  # a whole checkpoint; one written before versions were recorded is version 1
            self.scenario_version = state.get("scenario_version") or 1
        for k, m in self.modules().items():
            m.load_state_dict(state["modules"][k])
        self.load_extra_state(state["extra"])
        if "optimizers" in state:
            for k, o in self.optimizers().items():
                o.load_state_dict(state["optimizers"][k])
        if "buffers" in state:
            for k, b in self.buffers().items():
                b.load_state_dict(state["buffers"][k])
        if "rng" in state:
            self.rng.bit_generator.state = state["rng"]["numpy"]

    def save(self, path, training_state: bool = False) -> None:
        """Write a checkpoint that `gtr2l.agents.load_agent` reads (policy only unless ``training_state``)."""
        torch.save(self.state_dict(training_state), path)


def config_to_dict(config) -> dict[str, Any]:
    """A dataclass config as plain JSON-able values (tuples become lists)."""
    out = {}
    for f in dataclasses.fields(config):
        v = getattr(config, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def config_from_dict(cls, values: dict[str, Any], overrides: dict[str, Any] | None = None):
    """Build config `cls` from saved values plus overrides; unknown names raise KeyError naming them."""
    merged = {**values, **(overrides or {})}
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(merged) - set(names))
    if unknown:
        raise KeyError(f"unknown {cls.__name__} field(s) {unknown}; valid: {sorted(names)}")
    kwargs = {}
    for k, v in merged.items():
        default = names[k].default
        kwargs[k] = tuple(v) if isinstance(v, list) and isinstance(default, tuple) else v
    return cls(**kwargs)
