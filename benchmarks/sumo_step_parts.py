"""Where a SUMO decision step's time goes: the environment with parts of its work removed, side by side.

The same recorded episodes as benchmarks/sumo_step.py (IDM actions, ego speeds), each run per round as:
- raw: `libsumo.simulationStep()` with the ego replaying its speeds (sumo_step's raw arm);
- calls: raw plus every libsumo call the environment makes, nothing else (sumo_step's --calls arm);
- env, no listing: DrivingEnv.step with the backend listing no road users (so watching none) and a
  constant observation;
- env, no observation: DrivingEnv.step with a constant observation;
- env: DrivingEnv.step.
The removals change nothing in the simulation (the same steps run; listing and observation only read it).
Each arm's CPU time per decision is the sum over seeds of the fastest round (other processes on a shared
machine only ever add time), with the ratio raw / arm.

    python benchmarks/sumo_step_parts.py [--scenario ped-left-turn] [--rounds 5]
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from sumo_step import run_calls, run_env, run_raw, seeds_for
from tqdm import tqdm

from gtr2l.agents.idm import IDMDriver
from gtr2l.scenarios.registry import check_flow, get_spec, make_env

ARMS = ("raw", "calls", "env, no listing", "env, no observation", "env")


def _watch_nothing(backend, ego, step: int) -> list:
    """A listing of no road users (so none is watched for the collision check until the next one)."""
    backend.collisions.watch.relisted(ego.x, ego.y, step, [], 0.0, math.inf, [], math.inf)
    return []


def run_env_without(env, seed: int, actions: list, listing: bool) -> float:
    """run_env with a constant observation and, unless `listing`, no road users listed."""
    backend, observe = env.backend, env.observe
    constant = np.zeros(env.observation_space.shape, np.float32)
    env.observe = lambda frame: constant
    if not listing:
        backend.surroundings.list = lambda ego, step: _watch_nothing(backend, ego, step)
    try:
        return run_env(env, seed, actions)[0]
    finally:
        env.observe = observe
        backend.surroundings.__dict__.pop("list", None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ped-left-turn")
    parser.add_argument("--flow", default=None)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--min-steps", type=int, default=1500)
    parser.add_argument("--decisions", type=int, default=80)
    args = parser.parse_args()
    spec = get_spec(args.scenario)
    env = make_env(args.scenario, flow=check_flow(spec, args.flow if args.flow in spec.flows else None))
    try:
        episodes = seeds_for(env, IDMDriver(spec), args.decisions, args.seeds, args.min_steps)
        runs = {
            "raw": lambda seed, actions, speeds: run_raw(env, seed, speeds),
            "calls": lambda seed, actions, speeds: run_calls(env, seed, speeds),
            "env, no listing": lambda seed, actions, speeds: run_env_without(env, seed, actions, listing=False),
            "env, no observation": lambda seed, actions, speeds: run_env_without(env, seed, actions, listing=True),
            "env": lambda seed, actions, speeds: run_env(env, seed, actions)[0],
        }
        best = {arm: {seed: float("inf") for seed in episodes} for arm in ARMS}
        with tqdm(total=args.rounds * len(episodes), desc="sumo_step_parts") as bar:
            for r in range(args.rounds):
                for seed, (actions, speeds) in episodes.items():
                    for arm in ARMS if (r + seed) % 2 else ARMS[::-1]:
                        best[arm][seed] = min(best[arm][seed], runs[arm](seed, actions, speeds))
                    bar.update(1)
    finally:
        env.close()
    decisions = sum(len(speeds) for _, speeds in episodes.values()) / env._sim_steps_per_decision
    per = {arm: sum(best[arm].values()) / decisions * 1e6 for arm in ARMS}
    print(
        f"\nS{spec.paper_index} {args.scenario}: {len(episodes)} seeds, {decisions:.0f} decision steps, fastest of "
        f"{args.rounds} rounds per seed\n"
    )
    print("| arm | CPU µs per decision step | added by this part | ratio raw / arm |")
    print("|---|---|---|---|")
    for k, arm in enumerate(ARMS):
        added = "" if k == 0 else f"{per[arm] - per[ARMS[k - 1]]:+.0f}"
        print(f"| {arm} | {per[arm]:.0f} | {added} | {per['raw'] / per[arm]:.3f} |")


if __name__ == "__main__":
    main()
