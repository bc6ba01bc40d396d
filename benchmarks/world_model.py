"""Batched ensemble vs a plain Python loop over N separate member networks, side by side in one run.

Both arms are the same `WorldModel` code (same losses, Adam, normalisers, K-level wiring, risk, imagination,
barrier); the loop arm only replaces each level's batched [N, in, out] ensemble by N separate member MLPs
(nn.Linear layers) called one after another in a Python loop. Same sizes, same data, same mini-batch indices,
same start states and policy, the same (fused) Adam settings. The arms are timed call by call in a rotating
order, so load from other jobs on this shared machine falls on every arm alike.

Both arms run with torch.set_num_threads(1), so neither gains from intra-op threads on this shared 2-core
machine and the ratio measures the batching alone. Both arms do the same arithmetic; batching saves the
per-member dispatch (Python, autograd and optimiser overhead per op), so the ratio grows as batches and
layers shrink and the work stops being compute-bound (see --sweep).

    .venv/bin/python benchmarks/world_model.py            # N=5, K=2, batch 128, obs 29, act 2
    .venv/bin/python benchmarks/world_model.py --sweep     # + batch 16 and hidden 64 / 200
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gtr2l.models import Barrier, StateSemantics, WorldModel, WorldModelConfig  # noqa: E402
from gtr2l.models.ensemble import cost_nll, gaussian_nll  # noqa: E402

TARGETS = {"training": 3.0, "rollout": 4.0}


class MemberNet(nn.Module):
    """One ensemble member as a standalone network: nn.Linear layers, SiLU, its own soft log-variance bounds."""

    def __init__(self, in_dim: int, out_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        widths = [in_dim, *hidden]
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.head = nn.Linear(widths[-1], 2 * out_dim + 1)
        self.out_dim = out_dim
        self.max_logvar = nn.Parameter(torch.full((1, out_dim), 0.5))
        self.min_logvar = nn.Parameter(torch.full((1, out_dim), -10.0))

    def forward(self, x: torch.Tensor):
        h = x
        for layer in self.hidden:
            h = F.silu(layer(h))
        out = self.head(h)
        d = self.out_dim
        logvar = self.max_logvar - F.softplus(self.max_logvar - out[:, d : 2 * d])
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return out[:, :d], logvar, out[:, 2 * d]

    def bound_penalty(self) -> torch.Tensor:
        return (self.max_logvar - self.min_logvar).sum()


class LoopLevel(nn.Module):
    """One reasoning level as N separate member networks, evaluated in a Python loop over members."""

    def __init__(self, n_members: int, in_dim: int, out_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        self.members = nn.ModuleList(MemberNet(in_dim, out_dim, hidden) for _ in range(n_members))

    def forward(self, x: torch.Tensor):
        outs = [member(x[n] if x.dim() == 3 else x) for n, member in enumerate(self.members)]
        return tuple(torch.stack(parts) for parts in zip(*outs))

    def bound_penalty(self) -> torch.Tensor:
        return sum(m.bound_penalty() for m in self.members) / len(self.members)


class LoopWorldModel(WorldModel):
    """The same world model with each level's members as separate networks in a Python loop.

    separate=True trains them as N independent networks are trained: per member its own loss, backward and
    Adam step. separate=False sums all members' losses for one backward and one Adam over all parameters.
    """

    def __init__(self, obs_dim, act_dim, semantics, config, separate: bool):
        super().__init__(obs_dim, act_dim, semantics, config)
        base_in = obs_dim + act_dim
        self.levels = nn.ModuleList(
            LoopLevel(config.ensemble_size, base_in + (obs_dim + 1 if k else 0), obs_dim, config.hidden)
            for k in range(config.n_levels)
        )
        self.separate = separate
        self.optimizer = self.make_optimizer(self.levels.parameters())  # the same Adam settings as batched
        self.member_optimizers = [[self.make_optimizer(m.parameters()) for m in level.members] for level in self.levels]

    def update_step(self, x, y, c):
        if not self.separate:
            return super().update_step(x, y, c)
        cfg, total, prev = self.config, torch.zeros(()), None
        for level, optims in zip(self.levels, self.member_optimizers):
            outputs = []
            for n, (member, opt) in enumerate(zip(level.members, optims)):
                inp = x[n] if prev is None else torch.cat([x[n], prev[n]], dim=-1)
                mean, logvar, logit = member(inp)
                loss = (gaussian_nll(mean[None], logvar[None], y[n][None]).sum()
                        + cfg.cost_weight * cost_nll(logit[None], c[n][None]).sum()
                        + cfg.logvar_bound_weight * member.bound_penalty())
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += loss.detach()
                outputs.append(torch.cat([mean, (2.0 * torch.sigmoid(logit) - 1.0).unsqueeze(-1)], -1).detach())
            prev = outputs
        return total


def synthetic_data(n: int, obs_dim: int, act_dim: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    obs = torch.rand(n, obs_dim, generator=g) * 2 - 1
    act = torch.rand(n, act_dim, generator=g) * 2 - 1
    mix = torch.randn(obs_dim + act_dim, obs_dim, generator=g) * 0.3
    nxt = obs + 0.05 * torch.tanh(torch.cat([obs, act], 1) @ mix) + 0.01 * torch.randn(n, obs_dim, generator=g)
    cost = (torch.rand(n, generator=g) < 0.05).float()
    return obs, act, nxt, cost


def interleaved(calls: dict[str, Callable[[int], int]], n: int, warmup: int = 3) -> dict[str, float]:
    """Rate (units/s) of each arm, timing one call per arm in turn, n times, in a rotating order.

    The machine is shared, so the arms are interleaved call by call: a burst of someone else's work slows
    all arms alike instead of one whole block. Each call returns how many units (steps, transitions) it did.
    """
    names = list(calls)
    seconds = dict.fromkeys(names, 0.0)
    units = dict.fromkeys(names, 0)
    for i in range(-warmup, n):
        shift = i % len(names)
        for name in names[shift:] + names[:shift]:
            t0 = time.perf_counter()
            done = calls[name](i)
            if i >= 0:
                seconds[name] += time.perf_counter() - t0
                units[name] += done
    return {name: units[name] / seconds[name] for name in names}


def measure(members: int, levels: int, batch: int, hidden: tuple[int, ...], obs_dim: int, act_dim: int,
            train_steps: int, rollouts: int) -> dict[str, dict[str, float]]:
    """Training steps/s and imagination transitions/s of each arm on the same data, indices and states."""
    torch.manual_seed(0)
    cfg = WorldModelConfig(ensemble_size=members, levels=levels, hidden=hidden, batch_size=batch,
                           adaptive_horizon=False, stop_on_cost=None)
    sem = StateSemantics(distance_indices=tuple(range(0, 24, 4)), speed_indices=tuple(range(2, 24, 4)),
                         ego_speed_index=24, v_max=13.89, sensor_range=200.0)
    obs, act, nxt, cost = synthetic_data(4096, obs_dim, act_dim)
    arms = {"batched": WorldModel(obs_dim, act_dim, sem, cfg),
            "loop": LoopWorldModel(obs_dim, act_dim, sem, cfg, separate=True),
            "loop_shared": LoopWorldModel(obs_dim, act_dim, sem, cfg, separate=False)}
    for model in arms.values():  # fits the normalisers (same data, same statistics)
        model.fit(obs, act, nxt, cost, max_updates=1)
    ref = arms["batched"]
    x = ref.input_norm(torch.cat([obs, act], 1))
    y, c = ref.target_norm(nxt - obs), cost
    idx = [torch.randint(len(obs), (members, batch)) for _ in range(train_steps)]
    policy = nn.Sequential(nn.Linear(obs_dim, 64), nn.SiLU(), nn.Linear(64, act_dim), nn.Tanh())
    barrier = Barrier(obs_dim, sem, cfg)
    starts = obs[:batch]

    def train_call(model):
        def call(i):
            j = idx[i % len(idx)]
            model.update_step(x[j], y[j], c[j])
            return 1
        return call

    def rollout_call(model):
        return lambda i: model.imagine(starts, policy, barrier).valid.numel()  # every padded row is computed

    training = interleaved({arm: train_call(m) for arm, m in arms.items()}, train_steps)
    rollout = interleaved({arm: rollout_call(arms[arm]) for arm in ("batched", "loop")}, rollouts)
    return {arm: {"training": training[arm], "rollout": rollout.get(arm, math.nan)} for arm in arms}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--members", type=int, default=5)
    p.add_argument("--levels", type=int, default=2)
    p.add_argument("--batch", type=int, default=128)
    p.add_argument("--hidden", type=int, nargs="+", default=list(WorldModelConfig().hidden))
    p.add_argument("--obs-dim", type=int, default=29)
    p.add_argument("--act-dim", type=int, default=2)
    p.add_argument("--train-steps", type=int, default=150, help="timed training steps per arm")
    p.add_argument("--rollouts", type=int, default=40, help="timed imagination calls per arm")
    p.add_argument("--sweep", action="store_true", help="also measure batch 16 and hidden 64 / 200")
    args = p.parse_args(argv)

    torch.set_num_threads(1)  # both arms alike: the ratio measures batching, not threads
    common = dict(members=args.members, levels=args.levels, obs_dim=args.obs_dim, act_dim=args.act_dim,
                  train_steps=args.train_steps, rollouts=args.rollouts)
    hidden = tuple(args.hidden)
    r = measure(batch=args.batch, hidden=hidden, **common)
    print(f"World model: batched ensemble vs Python loop over N separate member networks\n"
          f"N={args.members}, K={args.levels} levels, batch {args.batch}, hidden {hidden}, obs {args.obs_dim}, "
          f"act {args.act_dim}, rollout {int(WorldModelConfig().m_base)} steps with policy + barrier; "
          f"torch {torch.__version__}, torch.set_num_threads(1) in every arm; arms interleaved call by call "
          f"({args.train_steps} training steps, {args.rollouts} rollouts each)\n")
    print("| measure | batched | loop | ratio | target |")
    print("|---|---:|---:|---:|---:|")
    rows = (("training", "loop", "training steps/s, loop = N networks each with own backward + Adam"),
            ("training", "loop_shared", "training steps/s, loop = N networks, one summed loss + one Adam"),
            ("rollout", "loop", "imagination transitions/s"))
    for key, arm, label in rows:
        b, loop = r["batched"][key], r[arm][key]
        print(f"| {label} | {b:,.1f} | {loop:,.1f} | {b / loop:.2f}x | >= {TARGETS[key]:.0f}x |")
    if args.sweep:
        print("\nRatios batched / loop (own backward + Adam; rollout) by batch and hidden size:\n")
        print("| batch | hidden | training ratio | rollout ratio | batched train steps/s | batched rollout tr/s |")
        print("|---:|---|---:|---:|---:|---:|")
        for batch in (16, args.batch):
            for h in ((64, 64), hidden, (200, 200)):
                q = r if (batch, h) == (args.batch, hidden) else measure(batch=batch, hidden=h, **common)
                print(f"| {batch} | {h} | {q['batched']['training'] / q['loop']['training']:.2f}x | "
                      f"{q['batched']['rollout'] / q['loop']['rollout']:.2f}x | {q['batched']['training']:,.0f} | "
                      f"{q['batched']['rollout']:,.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
