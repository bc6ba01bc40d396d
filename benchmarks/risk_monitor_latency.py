"""RiskMonitor.compute per decision step: the numpy fast path against the plain torch path, side by side.

    .venv/bin/python benchmarks/risk_monitor_latency.py [--scenario left-turn] [--episodes 3] \
        [--warning-steps 4] [--warning-rollout hold|policy] [--profile]

IDM drives `--episodes` episodes (seeds 0..); every decision step is kept and then scored by two RiskMonitors on
the same loaded agent, `fast=True` and `fast=False`, alternating call by call (same scenes, same machine load),
in agent mode (the driver's action) and human + shadow mode. Wall and thread CPU time (CPU time leaves out
preemption by other processes on a shared machine). `--warning-steps` / `--warning-rollout` score the fixed-length
warning path instead of the checkpoint's own reading; `--profile` prints where the fast path's time goes.
Also checks that both paths give the same Risk (largest difference of p_collision and f).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="left-turn")
    ap.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint of the scenario")
    ap.add_argument("--episodes", type=int, default=3)
    ap.add_argument("--warning-steps", type=int, default=None)
    ap.add_argument("--warning-rollout", choices=("hold", "policy"), default=None)
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)

    from app.risk_monitor import RiskMonitor
    from gtr2l.agents import load_agent
    from gtr2l.agents.idm import IDMDriver
    from gtr2l.scenarios import make_env
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(args.scenario)
    path = Path(args.checkpoint) if args.checkpoint else Path("gtr2l/pretrained") / f"{spec.name}.pt"
    agent = load_agent(path, spec)
    if args.warning_steps is not None:
        agent.world_model.config.warning_steps = args.warning_steps
    if args.warning_rollout is not None:
        agent.config.warning_rollout = args.warning_rollout
    env, idm = make_env(spec.name), IDMDriver(spec)
    jobs = []
    for seed in range(args.episodes):
        obs, info = env.reset(seed=seed)
        while True:
            frame = info["frame"]
            action = idm.act(frame)
            jobs.append((frame, obs.copy(), action))
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
    env.close()
    monitors = {
        "fast": RiskMonitor(path, spec, agent=agent, fast=True),
        "plain": RiskMonitor(path, spec, agent=agent, fast=False),
    }
    times = {(name, shadow): ([], []) for name in monitors for shadow in (False, True)}
    diff = 0.0
    for job in jobs[:5]:  # warm-up
        for mon in monitors.values():
            mon.compute(*job, True)
    for i, job in enumerate(jobs):
        for shadow in (False, True):
            order = list(monitors.items()) if i % 2 == 0 else list(monitors.items())[::-1]
            out = {}
            for name, mon in order:
                agent.shield_rng.manual_seed(i)  # the shadow's shield draws the same candidates in both
                w0, c0 = time.perf_counter(), time.thread_time()
                out[name] = mon.compute(*job, shadow)
                times[(name, shadow)][1].append(time.thread_time() - c0)
                times[(name, shadow)][0].append(time.perf_counter() - w0)
            diff = max(
                diff, abs(out["fast"].p_collision - out["plain"].p_collision), abs(out["fast"].f - out["plain"].f)
            )
    cfg = agent.world_model.config
    print(f"## RiskMonitor latency: {spec.name}, {len(jobs)} decision steps of {args.episodes} IDM episodes, {path}")
    print(
        f"reading: warning_steps {cfg.warning_steps} (None = m* of Eq. 11), rollout {agent.config.warning_rollout}; "
        f"torch threads 1; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; "
        f"largest |fast - plain| of p_collision and f: {diff:.1e}\n"
    )
    print("| path | mode | median ms | p99 ms | median CPU ms | p99 CPU ms |")
    print("|---|---|---:|---:|---:|---:|")
    ms = lambda xs, q: float(np.percentile(np.asarray(xs) * 1e3, q))  # noqa: E731
    for (name, shadow), (wall, cpu) in times.items():
        print(
            f"| {name} | {'human + shadow' if shadow else 'agent'} | {ms(wall, 50):.2f} | {ms(wall, 99):.2f} | "
            f"{ms(cpu, 50):.2f} | {ms(cpu, 99):.2f} |"
        )
    for shadow in (False, True):
        ratio = np.median(times[("plain", shadow)][1]) / np.median(times[("fast", shadow)][1])
        print(f"\nplain / fast, median CPU, {'human + shadow' if shadow else 'agent'} mode: {ratio:.2f}x", end="")
    print()
    if args.profile:
        import cProfile
        import pstats

        prof = cProfile.Profile()
        prof.enable()
        for job in jobs:
            monitors["fast"].compute(*job, True)
        prof.disable()
        pstats.Stats(prof).sort_stats("tottime").print_stats(20)
    return 0


if __name__ == "__main__":
    sys.exit(main())
