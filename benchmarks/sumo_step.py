"""Decision steps per second of our SUMO environments vs raw `libsumo.simulationStep()`, side by side.

For each of Scenarios 1-5 and each seed, the same episode (same net, route file, seed, warm-up and ego
insertion: `SumoBackend.launch`) is run twice: once through `DrivingEnv.step` (ego control, events, Frames,
observation, reward and cost), driven by the IDM baseline, and once by calling `libsumo.simulationStep()` for
the same number of simulation steps, the ego replaying the speeds the environment gave it (one setSpeed a
step, recorded in an untimed run first), so both runs simulate the same traffic. Only the `env.step` calls and
the raw steps are
timed (not resets, not the driver), in CPU seconds of this process (`time.process_time`; libsumo runs inside
it), which other processes on a shared machine inflate far less than wall-clock time. The two runs alternate,
in both orders.

    python benchmarks/sumo_step.py [--decisions 80] [--seeds 4] [--rounds 2] [--flow 2]

Ratio = env rate / raw rate; the target is >= 0.7 (our overhead at most 30% of raw stepping).
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from gtr2l.agents.idm import IDMDriver
from gtr2l.scenarios.registry import check_flow, get_spec, make_env
from gtr2l.scenarios.sumo.backend import SPEED_MODE_NO_CHECKS
from gtr2l.scenarios.sumo.demand import EGO_ID

SCENARIOS = ("left-turn", "crossing", "two-signals", "composite", "ped-left-turn")


def run_env(env, driver, seed: int, decisions: int) -> tuple[float, int]:
    """CPU seconds spent in env.step over up to `decisions` steps, and the simulation steps they took."""
    _, info = env.reset(seed=seed)
    frame, spent = info["frame"], 0.0
    for _ in range(decisions):
        action = driver.act(frame)
        t = time.process_time()
        _, _, term, trunc, info = env.step(action)
        spent += time.process_time() - t
        frame = info["frame"]
        if term or trunc:
            break
    return spent, frame.step


def ego_speeds(env, driver, seed: int, decisions: int) -> list[float]:
    """The speed the environment sets for the ego each simulation step of this episode (an untimed run)."""
    backend, speeds = env.backend, []
    set_speed = backend._set_speed
    backend._set_speed = lambda vid, v: (speeds.append(v), set_speed(vid, v))[1]
    try:
        run_env(env, driver, seed, decisions)
    finally:
        backend._set_speed = set_speed
    return speeds


def run_raw(env, seed: int, speeds: list[float]) -> tuple[float, int]:
    """CPU seconds for the same episode stepped raw: `libsumo.simulationStep()` once per recorded ego speed, the
    ego replaying those speeds (one setSpeed call a step) so that the traffic evolves as in the env run."""
    backend = env.backend
    backend.launch(seed)
    sumo = backend._sumo
    sumo.vehicle.setSpeedMode(EGO_ID, SPEED_MODE_NO_CHECKS)
    set_speed, step = sumo.vehicle.setSpeed, sumo.simulationStep
    t = time.process_time()
    for v in speeds:
        set_speed(EGO_ID, v)
        step()
    spent = time.process_time() - t
    return spent, sumo.vehicle.getIDCount()


def measure(name: str, flow: str | None, seeds: int, rounds: int, decisions: int, bar) -> dict:
    spec = get_spec(name)
    flow = check_flow(spec, flow if flow in spec.flows else None)
    env = make_env(name, flow=flow)
    driver = IDMDriver(spec)
    per_decision = env._sim_steps_per_decision
    env_time = raw_time = 0.0
    sim_steps = vehicles = runs = 0
    try:
        speeds = {seed: ego_speeds(env, driver, seed, decisions) for seed in range(seeds)}
        for r in range(rounds):
            for seed in range(seeds):
                if (r + seed) % 2:
                    w, v = run_raw(env, seed, speeds[seed])
                    e, n = run_env(env, driver, seed, decisions)
                else:
                    e, n = run_env(env, driver, seed, decisions)
                    w, v = run_raw(env, seed, speeds[seed])
                assert n == len(speeds[seed]), "the environment is not deterministic"
                env_time, raw_time, sim_steps = env_time + e, raw_time + w, sim_steps + n
                vehicles, runs = vehicles + v, runs + 1
                bar.update(1)
    finally:
        env.close()
    env_rate = sim_steps / per_decision / env_time
    raw_rate = sim_steps / per_decision / raw_time
    return dict(scenario=f"S{spec.paper_index} {name}", flow=flow, vehicles=vehicles / runs, sim_steps=sim_steps,
                env=env_rate, raw=raw_rate, ratio=env_rate / raw_rate)


def table(rows: list[dict], per_decision: int) -> str:
    head = (f"| scenario | flow | vehicles in sim | sim steps | env decision steps per CPU-s | raw, per CPU-s "
            f"({per_decision} sim steps each) | ratio env/raw |")
    lines = [head, "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['scenario']} | {r['flow']} | {r['vehicles']:.0f} | {r['sim_steps']} | {r['env']:.0f} | "
                     f"{r['raw']:.0f} | {r['ratio']:.2f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--flow", default=None, help="flow option where the scenario has it (default: its first)")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--decisions", type=int, default=80, help="decision steps per episode (0.5 s each)")
    args = parser.parse_args()
    rows = []
    with tqdm(total=len(args.scenarios) * args.seeds * args.rounds, desc="sumo_step") as bar:
        for name in args.scenarios:
            rows.append(measure(name, args.flow, args.seeds, args.rounds, args.decisions, bar))
    per_decision = round(get_spec(args.scenarios[0]).decision_interval / 0.1)
    print()
    print(table(rows, per_decision))
    print(f"\nmean ratio {np.mean([r['ratio'] for r in rows]):.2f} (target >= 0.7); "
          f"{args.seeds} seeds x {args.rounds} rounds x up to {args.decisions} decision steps per scenario")


if __name__ == "__main__":
    main()
