"""Training cost: wall time per 1,000 environment steps for SAC and GTR2L on a scenario, side by side.

Both methods train in this one process on the same environment (libsumo hosts one simulation per process,
so they take turns), with the training loop of `main.py train` and the default configs (the issue's target:
GTR2L at most 4x SAC). Warm-up (random actions, no updates) is excluded from the timing: each method first
collects `learning_starts` steps, then the clock runs over whole episodes until `--steps` more have been
played, updates and world-model fits included. The last lines extrapolate a 1000-episode GTR2L run from the
measured time per step and the mean episode length.

    .venv/bin/python benchmarks/train_speed.py [--scenario left-turn] [--steps 2000] [--methods sac gtr2l]
        [--arm 'gtr2l model_fit_updates=20' ...]

`--arm "METHOD KEY=VALUE ..."` adds a timed arm with those config overrides (as `main.py train --set`; a JSON
value such as world_model={"hand_gradients":true} for nested fields), to show what a knob costs or saves.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gtr2l.scenarios import get_spec, make_env  # noqa: E402
from gtr2l.training.train import Trainer, parse_overrides  # noqa: E402

WARMUP = 300


def measure(method: str, env, spec, steps: int, run_dir: Path, overrides: dict | None = None) -> dict:
    config = {"learning_starts": WARMUP, **(overrides or {})}
    trainer = Trainer(run_dir, method, spec, env.flow, 10_000, 0, config, env=env)
    episode = 0
    while trainer.agent.total_steps < WARMUP:
        trainer.run_episode(episode)
        episode += 1
    start_steps, lengths = trainer.agent.total_steps, []
    t0 = time.perf_counter()
    while trainer.agent.total_steps - start_steps < steps:
        lengths.append(trainer.run_episode(episode).length)
        episode += 1
    wall = time.perf_counter() - t0
    played = trainer.agent.total_steps - start_steps
    return {
        "method": method,
        "steps": played,
        "episodes": len(lengths),
        "wall": wall,
        "per_1000": 1000.0 * wall / played,
        "mean_len": float(np.mean(lengths)),
        "updates": trainer.agent.total_updates,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left-turn")
    p.add_argument("--flow", default=None)
    p.add_argument("--steps", type=int, default=2000, help="timed environment steps per method")
    p.add_argument("--methods", nargs="+", default=["sac", "gtr2l"])
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--arm", action="append", default=[], metavar="'METHOD KEY=VALUE ...'")
    args = p.parse_args()
    arms = [(m, m, {}) for m in args.methods]
    for text in args.arm:
        method, *items = text.split()
        arms.append((f"{method} ({' '.join(items)})", method, parse_overrides(items)))
    torch.set_num_threads(args.threads)
    spec = get_spec(args.scenario)
    env = make_env(spec.name, flow=args.flow)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, method, overrides) in enumerate(arms):
            print(f"timing {label} ...", flush=True)
            results.append({**measure(method, env, spec, args.steps, Path(tmp) / str(i), overrides), "method": label})
    env.close()
    base = results[0]
    print(f"\n{spec.name} (flow {env.flow}), {args.threads} torch thread(s), timed after {WARMUP} warm-up steps\n")
    print(f"| method | timed steps | episodes | updates | s per 1000 steps | ratio to {base['method']} |")
    print("|---|---|---|---|---|---|")
    for r in results:
        print(
            f"| {r['method']} | {r['steps']} | {r['episodes']} | {r['updates']} | {r['per_1000']:.1f} | "
            f"{r['per_1000'] / base['per_1000']:.2f}x |"
        )
    for r in results:
        if r["method"].startswith("gtr2l"):
            for label, length in (
                ("measured mean episode length", r["mean_len"]),
                ("time-limit episodes", spec.time_limit / spec.decision_interval),
            ):
                minutes = 1000 * length * r["per_1000"] / 1000 / 60
                print(
                    f"\n1000 episodes of {r['method']} at {length:.0f} steps ({label}): {minutes:.0f} min "
                    f"({'within' if minutes <= 45 else 'over'} the 45 min target)"
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
