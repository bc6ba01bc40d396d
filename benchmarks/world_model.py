"""Batched ensemble vs a plain Python loop over N separate member networks, side by side in one run.

The batched arm is the real `WorldModel`. The loop arm is the same `WorldModel` code (normalisers, K-level
wiring, risk, imagination, barrier, the same fused Adam settings) with each level's batched [N, in, out]
ensemble replaced by N separate member MLPs (nn.Linear layers, the same formulas) called one after another
in a Python loop, and trained the plain way, through autograd: per member its own loss, backward and Adam
step (or, `loop_shared`, one summed loss and one Adam). The batched arm trains as WorldModel does by default,
through autograd on ensemble.training_loss; `batched_hand` is the same model with the opt-in hand-derived
gradient (WorldModelConfig.hand_gradients, tested equal to autograd's), so the fast path's worth is measured
beside the default. Same sizes, same data, same mini-batch indices, same start states and policy. The arms
are timed in a rotating order, call by call (and, for training, also in turns of consecutive steps as fit()
runs them), so load from other jobs on this shared machine falls on every arm alike.

Both arms run with torch.set_num_threads(1), so neither gains from intra-op threads on this shared 2-core
machine. Both arms do the same arithmetic; batching saves the per-member dispatch (Python, autograd and
optimiser overhead per op), so the ratio grows as batches and layers shrink and the work stops being
compute-bound (see --sweep); --breakdown shows what bounds it at the default sizes.

    .venv/bin/python benchmarks/world_model.py            # N=5, K=2, batch 128, obs 29, act 2
    .venv/bin/python benchmarks/world_model.py --sweep     # + batch 16 and hidden 64 / 200
    .venv/bin/python benchmarks/world_model.py --breakdown # + where each step's time goes, and the ceilings
    .venv/bin/python benchmarks/world_model.py --cpu-time  # thread CPU time instead of wall clock (loaded box)
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gtr2l.models import Barrier, StateSemantics, WorldModel, WorldModelConfig  # noqa: E402
from gtr2l.models import risk as R  # noqa: E402
from gtr2l.models.ensemble import member_nll, soft_bounded_variance, training_loss  # noqa: E402

clock = time.perf_counter  # wall clock; --cpu-time switches to this thread's CPU clock
TARGETS = {"training": 3.0, "training_consecutive": 3.0, "rollout": 4.0}
CONSECUTIVE = 10  # training steps an arm runs in a row in the "consecutive" measurement


class MemberNet(nn.Module):
    """One ensemble member as a standalone network: nn.Linear layers, SiLU, its own soft log-variance bounds.

    The same formulas as GaussianEnsemble (closed-form soft-bounded variance, logvar = its log), one member.
    """

    def __init__(self, in_dim: int, out_dim: int, hidden: tuple[int, ...]):
        super().__init__()
        widths = [in_dim, *hidden]
        self.hidden = nn.ModuleList(nn.Linear(a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.head = nn.Linear(widths[-1], 2 * out_dim + 1)
        self.out_dim = out_dim
        self.max_logvar = nn.Parameter(torch.full((1, out_dim), 0.5))
        self.min_logvar = nn.Parameter(torch.full((1, out_dim), -10.0))

    def predict(self, x: torch.Tensor, variance: bool = True):
        h = x
        for layer in self.hidden:
            h = F.silu(layer(h), inplace=not torch.is_grad_enabled())
        out = self.head(h)
        d = self.out_dim
        var = soft_bounded_variance(out[:, d : 2 * d], self.max_logvar, self.min_logvar) if variance else None
        return out[:, :d], var, out[:, 2 * d]

    def forward(self, x: torch.Tensor):
        mean, var, logit = self.predict(x)
        return mean, var.log(), logit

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

    def predict(self, x: torch.Tensor, variance: bool = True):
        outs = [member.predict(x[n] if x.dim() == 3 else x, variance) for n, member in enumerate(self.members)]
        mean, var, logit = zip(*outs)
        return torch.stack(mean), torch.stack(var) if variance else None, torch.stack(logit)

    def bound_penalty(self) -> torch.Tensor:
        return sum(m.bound_penalty() for m in self.members) / len(self.members)


class LoopWorldModel(WorldModel):
    """The same world model with each level's members as separate networks in a Python loop.

    Trained the plain way, through autograd. separate=True trains them as N independent networks are
    trained: per member its own loss, backward and Adam step. separate=False sums all members' losses for
    one backward and one Adam over all parameters.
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
        cfg = self.config
        if not self.separate:
            loss = training_loss(
                self.levels, self.level_outputs(x, detach=True), y, c, cfg.cost_weight, cfg.logvar_bound_weight
            )
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            return loss.detach()
        total, prev = torch.zeros(()), None
        for level, optims in zip(self.levels, self.member_optimizers):
            outputs = []
            for n, (member, opt) in enumerate(zip(level.members, optims)):
                inp = x[n] if prev is None else torch.cat([x[n], prev[n]], dim=-1)
                mean, logvar, logit = member(inp)
                loss = (
                    member_nll(mean[None], logvar[None], logit[None], y[n][None], c[n][None], cfg.cost_weight).sum()
                    + cfg.logvar_bound_weight * member.bound_penalty()
                )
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


def interleaved(calls: dict[str, Callable[[int], int]], n: int, warmup: int = 3, block: int = 1) -> dict[str, float]:
    """Rate (units/s) of each arm, timing `block` consecutive calls per arm in turn, in a rotating order,
    until each arm made about n calls.

    The machine is shared, so the arms are interleaved: a burst of someone else's work slows all arms alike
    instead of one arm's whole run. block=1 alternates call by call, so every call starts on caches the
    other arms have just used; block > 1 lets an arm run consecutive calls, as WorldModel.fit runs its
    update steps. Each call returns how many units (steps, transitions) it did.
    """
    names = list(calls)
    seconds = dict.fromkeys(names, 0.0)
    units = dict.fromkeys(names, 0)
    for i in range(-warmup, max(n // block, 1)):
        shift = i % len(names)
        for name in names[shift:] + names[:shift]:
            t0 = clock()
            done = sum(calls[name](i * block + j) for j in range(block))
            if i >= 0:
                seconds[name] += clock() - t0
                units[name] += done
    return {name: units[name] / seconds[name] for name in names}


@dataclass
class Bench:
    """The four arms with fitted normalisers, and the shared data, indices, policy, barrier and start states."""

    arms: dict[str, WorldModel]
    x: torch.Tensor
    y: torch.Tensor
    c: torch.Tensor
    idx: list[torch.Tensor]
    policy: nn.Module
    barrier: Barrier
    starts: torch.Tensor

    def train_call(self, arm: str) -> Callable[[int], int]:
        model = self.arms[arm]

        def call(i):
            j = self.idx[i % len(self.idx)]
            model.update_step(self.x[j], self.y[j], self.c[j])
            return 1

        return call

    def rollout_call(self, arm: str) -> Callable[[int], int]:
        model = self.arms[arm]
        return lambda i: model.imagine(self.starts, self.policy, self.barrier).valid.numel()  # all padded rows run


def build(
    members: int, levels: int, batch: int, hidden: tuple[int, ...], obs_dim: int, act_dim: int, train_steps: int
) -> Bench:
    torch.manual_seed(0)
    cfg = WorldModelConfig(
        ensemble_size=members, levels=levels, hidden=hidden, batch_size=batch, adaptive_horizon=False, stop_on_cost=None
    )
    sem = StateSemantics(
        distance_indices=tuple(range(0, 24, 4)),
        speed_indices=tuple(range(2, 24, 4)),
        ego_speed_index=24,
        v_max=13.89,
        sensor_range=200.0,
    )
    obs, act, nxt, cost = synthetic_data(4096, obs_dim, act_dim)
    arms = {
        "batched": WorldModel(obs_dim, act_dim, sem, cfg),
        "batched_hand": WorldModel(obs_dim, act_dim, sem, dataclasses.replace(cfg, hand_gradients=True)),
        "loop": LoopWorldModel(obs_dim, act_dim, sem, cfg, separate=True),
        "loop_shared": LoopWorldModel(obs_dim, act_dim, sem, cfg, separate=False),
    }
    for model in arms.values():  # fits the normalisers (same data, same statistics)
        model.fit(obs, act, nxt, cost, max_updates=1)
    ref = arms["batched"]
    x = ref.input_norm(torch.cat([obs, act], 1))
    policy = nn.Sequential(nn.Linear(obs_dim, 64), nn.SiLU(), nn.Linear(64, act_dim), nn.Tanh())
    return Bench(
        arms=arms,
        x=x,
        y=ref.target_norm(nxt - obs),
        c=cost,
        idx=[torch.randint(len(obs), (members, batch)) for _ in range(train_steps)],
        policy=policy,
        barrier=Barrier(obs_dim, sem, cfg),
        starts=obs[:batch],
    )


def measure(train_steps: int, rollouts: int, **sizes) -> dict[str, dict[str, float]]:
    """Training steps/s and imagination transitions/s of each arm on the same data, indices and states."""
    bench = build(train_steps=train_steps, **sizes)
    training = interleaved({arm: bench.train_call(arm) for arm in bench.arms}, train_steps)
    consecutive = interleaved(
        {arm: bench.train_call(arm) for arm in ("batched", "batched_hand", "loop")},
        train_steps,
        warmup=1,
        block=CONSECUTIVE,
    )
    rollout = interleaved({arm: bench.rollout_call(arm) for arm in ("batched", "loop")}, rollouts)
    return {
        arm: {
            "training": training[arm],
            "training_consecutive": consecutive.get(arm, math.nan),
            "rollout": rollout.get(arm, math.nan),
        }
        for arm in bench.arms
    }


# --- what bounds the ratios (--breakdown) ------------------------------------------------------------------------
def layer_shapes(model: WorldModel) -> list[list[tuple[int, int]]]:
    """(in, out) of every layer of one member, per level."""
    cfg = model.config
    shapes = []
    for k in range(model.n_levels):
        widths = [model.obs_dim + model.act_dim + (model.obs_dim + 1 if k else 0), *cfg.hidden, 2 * model.obs_dim + 1]
        shapes.append(list(zip(widths[:-1], widths[1:])))
    return shapes


def member_flops(model: WorldModel, rows: int, training: bool) -> float:
    """Matmul FLOPs of all members and levels for `rows` rows: forward, plus (training) the weight gradients
    of every layer and the input gradients of every layer but the first."""
    total = 0.0
    for shapes in layer_shapes(model):
        fwd = sum(2.0 * rows * i * o for i, o in shapes)
        total += fwd if not training else 3 * fwd - 2.0 * rows * shapes[0][0] * shapes[0][1]
    return total * model.config.ensemble_size


def bare_gemms(model: WorldModel, rows: int, training: bool, batched: bool) -> Callable[[int], int]:
    """The members' matmuls alone (no bias, activation or anything else) on random data of the real shapes:
    one torch.bmm per layer over all members (batched) or one torch.mm per layer and member (loop)."""
    n = model.config.ensemble_size
    chains = [
        [(torch.randn(n, rows, i), torch.randn(n, i, o), torch.randn(n, rows, o)) for i, o in shapes]
        for shapes in layer_shapes(model)
    ]

    def mm(a, b):
        return torch.bmm(a, b) if batched else [torch.mm(a[m], b[m]) for m in range(n)]

    def call(_):
        for chain in chains:
            for j, (h, w, g) in enumerate(chain):
                mm(h, w)
                if training:
                    mm(h.transpose(1, 2), g)
                    if j:
                        mm(g, w.transpose(1, 2))
        return 1

    return call


def peak_gflops() -> float:
    """Single-thread fp32 GEMM rate of this CPU: best of 5 torch.mm at 1024³."""
    a, b = torch.randn(1024, 1024), torch.randn(1024, 1024)
    torch.mm(a, b)
    best = min(timed(lambda: torch.mm(a, b)) for _ in range(5))
    return 2 * 1024**3 / best / 1e9


def timed(fn) -> float:
    t0 = clock()
    fn()
    return clock() - t0


def per_call_us(calls: dict[str, Callable[[int], int]], n: int, block: int = 10) -> dict[str, float]:
    """µs per call of each callable (each returns 1), in interleaved blocks of `block` calls: within a block
    a part runs on warm caches, as it does inside a whole step."""
    return {name: 1e6 / rate for name, rate in interleaved(calls, n, warmup=1, block=block).items()}


def breakdown(bench: Bench, n: int) -> str:
    """Markdown tables: where one imagined step and one training step spend their time, per arm, and the
    ratios the targets could reach at best if everything but the members' bare matmuls were free."""
    batched, loop = bench.arms["batched"], bench.arms["loop"]
    s, policy, barrier = bench.starts, bench.policy, bench.barrier
    rows, steps = s.shape[0], int(batched.config.m_base)

    def once(fn):
        return lambda i: (fn(), 1)[1]

    def infer(fn):  # a part of an imagined step, in inference mode as imagine() runs it
        def call(i):
            with torch.inference_mode():
                fn()
            return 1

        return call

    with torch.inference_mode():
        a = policy(s)
        members = batched._members(s, a)
        agg = R.aggregate(*members)
        _, s_hat, _ = batched._risk_parts(s, agg)
    us = per_call_us(
        {
            "members batched": infer(lambda: batched._members(s, a)),
            "members loop": infer(lambda: loop._members(s, a)),
            "gemm batched": bare_gemms(batched, rows, False, True),
            "gemm loop": bare_gemms(batched, rows, False, False),
            "policy": infer(lambda: policy(s)),
            "aggregate": infer(lambda: R.aggregate(*members)),
            "risk": infer(lambda: batched._risk_parts(s, agg)),
            "barrier": infer(lambda: barrier.adjust(s, barrier(s), s_hat)),
            "whole batched": once(lambda: batched.imagine(s, policy, barrier)),
            "whole loop": once(lambda: loop.imagine(s, policy, barrier)),
        },
        n,
    )
    whole = {arm: us[f"whole {arm}"] / steps for arm in ("batched", "loop")}  # µs per imagined step
    shared = ("policy", "aggregate", "risk", "barrier")
    rest = {arm: whole[arm] - us[f"members {arm}"] - sum(us[k] for k in shared) for arm in whole}
    flops = member_flops(batched, rows, training=False)
    peak = peak_gflops()
    out = [
        "Parts timed in blocks of 10 calls (warm caches, as inside a step), blocks interleaved.\n",
        f"Rollout: µs per imagined step ({rows} states, N={batched.config.ensemble_size}, K={batched.n_levels}; "
        f"member matmuls {flops / 1e6:.1f} MFLOP per step; single-thread fp32 GEMM peak "
        f"(torch.mm 1024³) {peak:.0f} GFLOP/s)\n",
        "| part | batched | loop |",
        "|---|---:|---:|",
    ]

    def gflops(f, t):
        return f"{f / t / 1e3:.0f} GFLOP/s"

    out.append(
        f"| member networks, K levels | {us['members batched']:.0f} ({gflops(flops, us['members batched'])}) | "
        f"{us['members loop']:.0f} ({gflops(flops, us['members loop'])}) |"
    )
    out.append(
        f"| the same matmuls alone (bare bmm / mm chain) | {us['gemm batched']:.0f} "
        f"({gflops(flops, us['gemm batched'])}) | {us['gemm loop']:.0f} "
        f"({gflops(flops, us['gemm loop'])}) |"
    )
    labels = {
        "policy": "policy π(s) (shared)",
        "aggregate": "mixture mean / sample / σ²_a, σ²_e (shared, Eq. 8, 13)",
        "risk": "κ, σ̂, f (shared, Eq. 7-12)",
        "barrier": "barrier b(s) + distance adjustment (shared, Eq. 14-15)",
    }
    for k in shared:
        out.append(f"| {labels[k]} | {us[k]:.0f} | {us[k]:.0f} |")
    out.append(
        f"| rest of the step (horizon, masks, stacking; < 0: parts ran faster alone) | {rest['batched']:.0f} | "
        f"{rest['loop']:.0f} |"
    )
    out.append(f"| whole imagined step (imagine() / {steps}) | {whole['batched']:.0f} | {whole['loop']:.0f} |")
    floor = whole["batched"] - us["members batched"] + us["gemm batched"]
    out.append(
        f"\nRollout ratio here {whole['loop'] / whole['batched']:.2f}x. Ceiling if the batched members cost "
        f"nothing but their bare matmuls (everything else as measured): {whole['loop'] / floor:.2f}x; if, in "
        f"addition, every shared part were free in both arms (members alone): "
        f"{us['members loop'] / us['gemm batched']:.2f}x.\n"
    )

    loop_optims = [o for level in loop.member_optimizers for o in level]
    tflops = member_flops(batched, rows, training=True)
    ut = per_call_us(
        {
            "step batched": bench.train_call("batched"),
            "step loop": bench.train_call("loop"),
            "adam batched": once(batched.optimizer.step),
            "adam loop": once(lambda: [o.step() for o in loop_optims]),
            "gemm batched": bare_gemms(batched, rows, True, True),
            "gemm loop": bare_gemms(batched, rows, True, False),
        },
        n,
    )
    out += [
        f"Training: µs per step (batch {rows} per member; member matmuls {tflops / 1e6:.1f} MFLOP per step: "
        "forward, weight and input gradients)\n",
        "| part | batched | loop |",
        "|---|---:|---:|",
    ]
    grads = {arm: ut[f"step {arm}"] - ut[f"adam {arm}"] for arm in ("batched", "loop")}
    out.append(
        f"| forward, loss and gradients | {grads['batched']:.0f} ({gflops(tflops, grads['batched'])}) | "
        f"{grads['loop']:.0f} ({gflops(tflops, grads['loop'])}) |"
    )
    out.append(
        f"| the same matmuls alone | {ut['gemm batched']:.0f} ({gflops(tflops, ut['gemm batched'])}) | "
        f"{ut['gemm loop']:.0f} ({gflops(tflops, ut['gemm loop'])}) |"
    )
    out.append(
        f"| Adam (1 fused step / {len(loop_optims)} fused steps) | {ut['adam batched']:.0f} | {ut['adam loop']:.0f} |"
    )
    out.append(f"| whole step | {ut['step batched']:.0f} | {ut['step loop']:.0f} |")
    out.append(
        f"\nTraining ratio here {ut['step loop'] / ut['step batched']:.2f}x. Ceiling if the batched step were "
        f"its bare matmuls + Adam: {ut['step loop'] / (ut['gemm batched'] + ut['adam batched']):.2f}x."
    )
    return "\n".join(out)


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
    p.add_argument(
        "--cpu-time",
        action="store_true",
        help="time with this thread's CPU clock instead of the wall clock (descheduled time on the "
        "shared machine then does not count)",
    )
    p.add_argument(
        "--breakdown",
        action="store_true",
        help="also time the parts of an imagined step and a training step, per arm, and the ceilings",
    )
    args = p.parse_args(argv)

    torch.set_num_threads(1)  # both arms alike: the ratio measures batching, not threads
    global clock
    clock = time.thread_time if args.cpu_time else time.perf_counter
    common = dict(
        members=args.members,
        levels=args.levels,
        obs_dim=args.obs_dim,
        act_dim=args.act_dim,
        train_steps=args.train_steps,
        rollouts=args.rollouts,
    )
    hidden = tuple(args.hidden)
    r = measure(batch=args.batch, hidden=hidden, **common)
    print(
        f"World model: batched ensemble vs Python loop over N separate member networks\n"
        f"N={args.members}, K={args.levels} levels, batch {args.batch}, hidden {hidden}, obs {args.obs_dim}, "
        f"act {args.act_dim}, rollout {int(WorldModelConfig().m_base)} steps with policy + barrier; "
        f"torch {torch.__version__}, torch.set_num_threads(1) in every arm; arms interleaved call by call "
        f"unless stated ({args.train_steps} training steps, {args.rollouts} rollouts each); "
        f"{'thread CPU time' if args.cpu_time else 'wall-clock time'}\n"
    )
    print("| measure | batched | loop | ratio | target |")
    print("|---|---:|---:|---:|---:|")
    rows = (
        ("training", "loop", "training steps/s, loop = N networks each with own backward + Adam"),
        ("training", "loop_shared", "training steps/s, loop = N networks, one summed loss + one Adam"),
        (
            "training_consecutive",
            "loop",
            f"training steps/s, own backward + Adam, {CONSECUTIVE} consecutive steps per turn (as fit() runs them)",
        ),
        ("rollout", "loop", "imagination transitions/s"),
    )
    for key, arm, label in rows:
        b, loop = r["batched"][key], r[arm][key]
        print(f"| {label} | {b:,.1f} | {loop:,.1f} | {b / loop:.2f}x | >= {TARGETS[key]:.0f}x |")
    print("\nThe opt-in hand-derived gradient (WorldModelConfig.hand_gradients) against the default, autograd:\n")
    print("| measure | batched, autograd (default) | batched, hand_gradients | hand / autograd |")
    print("|---|---:|---:|---:|")
    for key, label in (
        ("training", "training steps/s, interleaved call by call"),
        ("training_consecutive", f"training steps/s, {CONSECUTIVE} consecutive steps per turn"),
    ):
        a, h = r["batched"][key], r["batched_hand"][key]
        print(f"| {label} | {a:,.1f} | {h:,.1f} | {h / a:.2f}x |")
    if args.sweep:
        print("\nRatios batched / loop (own backward + Adam; rollout) by batch and hidden size:\n")
        print("| batch | hidden | training ratio | rollout ratio | batched train steps/s | batched rollout tr/s |")
        print("|---:|---|---:|---:|---:|---:|")
        for batch in (16, args.batch):
            for h in ((64, 64), hidden, (200, 200)):
                q = r if (batch, h) == (args.batch, hidden) else measure(batch=batch, hidden=h, **common)
                print(
                    f"| {batch} | {h} | {q['batched']['training'] / q['loop']['training']:.2f}x | "
                    f"{q['batched']['rollout'] / q['loop']['rollout']:.2f}x | {q['batched']['training']:,.0f} | "
                    f"{q['batched']['rollout']:,.0f} |"
                )
    if args.breakdown:
        bench = build(batch=args.batch, hidden=hidden, **{k: v for k, v in common.items() if k != "rollouts"})
        print("\n" + breakdown(bench, args.train_steps))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
