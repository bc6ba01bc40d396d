"""Decision steps per second: gtr2l/HighwayEmergency-v0 vs highway-env's own highway-fast-v0, side by side.

Both run the same traffic size and clocks: 25 surrounding vehicles, 4 lanes, 10 Hz simulation, 2 Hz decisions
(5 simulation steps per decision), random actions, resetting when an episode ends (resets are part of the cost).
The two are measured in alternating rounds so that load from other processes hits both alike; the table gives
the median round rate of each and their ratio. Also the backend's own simulation-step rate, which is what a
human driving at 10-20 Hz needs (the app steps the backend once per simulation step).

    .venv/bin/python benchmarks/highway_step.py [--steps 300] [--rounds 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym

VEHICLES = 25
LANES = 4
SIM_HZ = 10
POLICY_HZ = 2


def make_gtr2l():
    from gtr2l.scenarios import make_env

    return make_env("highway", vehicles=VEHICLES, lanes=LANES)


def make_highway_fast():
    import highway_env  # noqa: F401  (registers the ids)

    return gym.make(
        "highway-fast-v0",
        config={
            "vehicles_count": VEHICLES,
            "lanes_count": LANES,
            "simulation_frequency": SIM_HZ,
            "policy_frequency": POLICY_HZ,
            "duration": 120,
        },
    ).unwrapped


def decision_rate(env, steps: int, seed: int) -> float:
    """Decision steps per second over `steps` random actions (resets included)."""
    env.action_space.seed(seed)
    env.reset(seed=seed)
    t0 = time.perf_counter()
    for i in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset(seed=seed + i + 1)
    return steps / (time.perf_counter() - t0)


def backend_rate(steps: int, seed: int) -> float:
    """Simulation steps per second of the bare HighwayBackend (what the app calls at 10-20 Hz)."""
    from gtr2l.scenarios.frame import Control
    from gtr2l.scenarios.highway.backend import HighwayBackend
    from gtr2l.scenarios.registry import get_spec

    backend = HighwayBackend(a_max=get_spec("highway").a_max, vehicles=VEHICLES, lanes=LANES)
    backend.reset(seed)
    t0 = time.perf_counter()
    for i in range(steps):
        frame = backend.step(Control(accel=0.0))
        if frame.collided:
            backend.reset(seed + i + 1)
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="decision steps per round and environment")
    p.add_argument("--rounds", type=int, default=5)
    args = p.parse_args()
    envs = {"gtr2l/HighwayEmergency-v0": make_gtr2l(), "highway-fast-v0": make_highway_fast()}
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for r in range(args.rounds):
        for name, env in envs.items():
            rates[name].append(decision_rate(env, args.steps, seed=1000 * r))
    sim = statistics.median(backend_rate(args.steps * 5, seed=1000 * r) for r in range(args.rounds))
    ours, theirs = (statistics.median(rates[n]) for n in envs)
    print(
        f"{VEHICLES} surrounding vehicles, {LANES} lanes, simulation {SIM_HZ} Hz, decisions {POLICY_HZ} Hz, "
        f"{args.rounds} rounds x {args.steps} decision steps (median round)\n"
    )
    print("| environment | decision steps/s | simulation steps/s | real-time factor at 10 Hz |")
    print("|---|---|---|---|")
    for name in envs:
        rate = statistics.median(rates[name])
        print(f"| {name} | {rate:.1f} | {rate * SIM_HZ / POLICY_HZ:.0f} | {rate / POLICY_HZ:.1f}x |")
    print(f"| HighwayBackend.step alone (app path) | - | {sim:.0f} | {sim / SIM_HZ:.1f}x |")
    print(
        f"\nratio HighwayEmergency-v0 / highway-fast-v0 = {ours / theirs:.2f} "
        f"(highway-fast-v0 is {theirs / ours:.2f}x the rate; target <= 1.5x)"
    )
    spread = {n: (min(v), max(v)) for n, v in rates.items()}
    print("round min/max: " + "; ".join(f"{n} {lo:.1f}-{hi:.1f}" for n, (lo, hi) in spread.items()))
    for env in envs.values():
        env.close()


if __name__ == "__main__":
    main()
