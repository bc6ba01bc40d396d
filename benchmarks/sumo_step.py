"""Decision steps per second of our SUMO environments vs raw `libsumo.simulationStep()`, side by side.

For each of Scenarios 1-5 and each seed, one untimed run of `DrivingEnv` driven by the IDM baseline records
the actions it took and the speed the environment set for the ego each simulation step. The same episode (same
net, route file, seed, warm-up and ego insertion: `SumoBackend.launch`) is then run twice per round:
- env: `DrivingEnv.step` on the recorded actions (ego control, events, Frames, observation, reward and cost);
- raw: `libsumo.simulationStep()` for the same number of simulation steps, the ego (same speed and lane-change
  modes as in the environment) replaying the recorded speeds, one setSpeed call a step,
so both arms simulate the same traffic (checked: same steps, same vehicles at the end). Each arm's loop is
timed as a whole (not resets, not the driver), in CPU seconds of this process (`time.process_time`; libsumo
runs inside it), which other processes on a shared machine inflate far less than wall-clock time. The arms
alternate, in both orders. Replaying the actions keeps the driver's own work out from between the timed env
steps, as the raw arm has none; `--live-driver` runs the driver between them instead (the env arm is then
timed per env.step). `--calls` adds a third arm, the raw episode plus only the libsumo calls the environment
makes: the ratio our environment would reach if its own Python cost nothing.

    python benchmarks/sumo_step.py [--scenarios ...] [--decisions 80] [--seeds 4] [--min-steps 1500] [--rounds 5]

Seeds 0, 1, ... are added until a round holds at least --min-steps simulation steps (S1 and S5 episodes are
short). Ratio = env rate / raw rate, each arm's time the sum over seeds of its fastest round (interference
from other processes only adds time); the target is >= 0.7 (our overhead at most 30% of raw stepping). The
pooled ratio (all rounds) and each round's ratio show the spread.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from tqdm import tqdm

from gtr2l.agents.idm import IDMDriver
from gtr2l.scenarios.observation import SENSOR_RANGE
from gtr2l.scenarios.registry import check_flow, get_spec, make_env
from gtr2l.scenarios.sumo.backend import LANE_CHANGE_MODE_NONE, SPEED_MODE_NO_CHECKS
from gtr2l.scenarios.sumo.binaries import load_libsumo
from gtr2l.scenarios.sumo.demand import EGO_ID

SCENARIOS = ("left-turn", "crossing", "two-signals", "composite", "ped-left-turn")


def record(env, driver, seed: int, decisions: int) -> tuple[list[np.ndarray], list[float]]:
    """The actions the driver takes in this episode and the ego speed the environment sets each simulation
    step (an untimed run)."""
    backend, speeds, actions = env.backend, [], []
    set_speed = backend.calls.set_speed
    backend.calls.set_speed = lambda vid, v: (speeds.append(v), set_speed(vid, v))[1]
    try:
        _, info = env.reset(seed=seed)
        for _ in range(decisions):
            action = driver.act(info["frame"])
            actions.append(action)
            _, _, term, trunc, info = env.step(action)
            if term or trunc:
                break
    finally:
        backend.calls.set_speed = set_speed
    if env.scenario.lane_change:
        assert all(abs(a[1]) <= 1.0 / 3.0 for a in actions), "the raw arm replays no lane changes"
    return actions, speeds


def run_env(env, seed: int, actions: list[np.ndarray]) -> tuple[float, int]:
    """CPU seconds spent in env.step over the recorded actions, and the simulation steps they took."""
    env.reset(seed=seed)
    step = env.step
    t = time.process_time()
    for action in actions:
        step(action)
    spent = time.process_time() - t
    return spent, env.frame.step


def run_env_live(env, driver, seed: int, decisions: int) -> tuple[float, int]:
    """As run_env, but with the driver choosing each action between the (individually timed) env steps."""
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


def launch_raw(env, seed: int):
    """Start the episode of `seed` for a raw arm: the ego with the env's speed and lane-change modes. Returns
    libsumo."""
    backend = env.backend
    backend.launch(seed)
    sumo = load_libsumo()
    sumo.vehicle.setSpeedMode(EGO_ID, SPEED_MODE_NO_CHECKS)
    sumo.vehicle.setLaneChangeMode(EGO_ID, LANE_CHANGE_MODE_NONE)
    return sumo


def run_raw(env, seed: int, speeds: list[float]) -> float:
    """CPU seconds for the same episode stepped raw: `libsumo.simulationStep()` once per recorded ego speed, the
    ego replaying those speeds (one setSpeed call a step) so that the traffic evolves as in the env run."""
    sumo = launch_raw(env, seed)
    set_speed, step = sumo.vehicle.setSpeed, sumo.simulationStep
    t = time.process_time()
    for v in speeds:
        set_speed(EGO_ID, v)
        step()
    return time.process_time() - t


def run_calls(env, seed: int, speeds: list[float]) -> float:
    """CPU seconds for the raw episode plus the libsumo calls the environment makes, and nothing else: the
    ego's position, heading and speed, read every step with SUMO's collision list and the vehicles' (and
    pedestrians') departures; every fifth step the ego's lane, the lights on the route and the getters of each
    road user in range. Not counted: the env also reads the ego's lane on the steps near a junction, a stop line
    or the goal, a light each step near its stop line, and the road users that may touch the ego. No Frame, observation, reward or event logic: what our environment would
    cost if its own Python were free, so raw / calls bounds the ratio reachable with these libsumo calls. It calls
    the same (native) functions the backend binds."""
    b = env.backend
    sumo = launch_raw(env, seed)
    walkers, tls = bool(b.layout.walkers), [stop.tls_id for stop in b.route.stops]
    calls = b.calls
    v_pos, v_angle, v_speed, v_acc, v_ids = calls.vehicles
    p_pos, p_angle, p_speed, p_ids = calls.persons
    persons = set(p_ids())
    set_speed, step = calls.set_speed, calls.simulation_step
    ego_position, ego_angle, ego_speed = calls.ego
    r2 = SENSOR_RANGE * SENSOR_RANGE
    t = time.process_time()
    for k, v in enumerate(speeds):
        set_speed(EGO_ID, v)
        step()
        ex, ey = ego_position(EGO_ID)
        ego_angle(EGO_ID), ego_speed(EGO_ID)
        calls.collisions()
        calls.vehicles_departed()
        if walkers:
            persons.update(calls.persons_departed())
        if k % 5 == 4:
            for get in calls.lane:
                get(EGO_ID)
            for tls_id in tls:
                calls.light_state(tls_id)
            for vid in v_ids():
                x, y = v_pos(vid)
                if (x - ex) ** 2 + (y - ey) ** 2 <= r2:
                    v_angle(vid), v_speed(vid), v_acc(vid)
            for pid in sorted(persons):
                try:
                    x, y = p_pos(pid)
                except sumo.TraCIException:  # arrived since the last listing, as the backend finds out
                    persons.discard(pid)
                    continue
                if (x - ex) ** 2 + (y - ey) ** 2 <= r2:
                    p_speed(pid), p_angle(pid)
    return time.process_time() - t


def seeds_for(env, driver, decisions: int, seeds: int, min_steps: int) -> dict[int, tuple[list, list]]:
    """Recorded episodes for seeds 0, 1, ...: at least `seeds` of them and at least `min_steps` sim steps."""
    episodes, seed = {}, 0
    while seed < seeds or sum(len(s) for _, s in episodes.values()) < min_steps:
        episodes[seed] = record(env, driver, seed, decisions)
        seed += 1
    return episodes


def measure(
    name: str,
    flow: str | None,
    seeds: int,
    min_steps: int,
    rounds: int,
    decisions: int,
    live_driver: bool,
    calls: bool,
    bar,
) -> dict:
    """Every arm's CPU seconds per seed and round for this scenario, and the rates and ratios they give."""
    spec = get_spec(name)
    flow = check_flow(spec, flow if flow in spec.flows else None)
    env = make_env(name, flow=flow)
    driver = IDMDriver(spec)
    per_decision = env._sim_steps_per_decision
    sumo = load_libsumo()
    arms = ("env", "raw", "calls") if calls else ("env", "raw")
    try:
        episodes = seeds_for(env, driver, decisions, seeds, min_steps)
        bar.total += rounds * len(episodes) - rounds * seeds
        times = {arm: {seed: [] for seed in episodes} for arm in arms}  # CPU seconds, one per round
        for r in range(rounds):
            for seed, (actions, speeds) in episodes.items():
                for arm in arms if (r + seed) % 2 else arms[::-1]:
                    if arm == "env":
                        e, n = (
                            run_env_live(env, driver, seed, decisions) if live_driver else run_env(env, seed, actions)
                        )
                        assert n == len(speeds), "the environment is not deterministic"
                        env_vehicles = set(sumo.vehicle.getIDList())
                    elif arm == "raw":
                        e = run_raw(env, seed, speeds)
                        raw_vehicles = set(sumo.vehicle.getIDList())
                    else:
                        e = run_calls(env, seed, speeds)
                    times[arm][seed].append(e)
                assert env_vehicles == raw_vehicles, f"{name} seed {seed}: the raw arm's traffic differs"
                bar.update(1)
    finally:
        env.close()
    sim_steps = sum(len(s) for _, s in episodes.values())
    # Other processes on a shared machine only ever add CPU time (cache and core contention), so each arm's
    # time is the sum over seeds of its fastest round; the pooled ratio over all rounds and each round's
    # ratio show the spread.
    fastest = {arm: sum(min(t) for t in times[arm].values()) for arm in arms}
    pooled = {arm: sum(sum(t) for t in times[arm].values()) for arm in arms}
    per_round = [
        sum(t[r] for t in times["raw"].values()) / sum(t[r] for t in times["env"].values()) for r in range(rounds)
    ]
    return dict(
        scenario=f"S{spec.paper_index} {name}",
        flow=flow,
        seeds=len(episodes),
        sim_steps=sim_steps,
        env=sim_steps / per_decision / fastest["env"],
        raw=sim_steps / per_decision / fastest["raw"],
        ratio=fastest["raw"] / fastest["env"],
        pooled=pooled["raw"] / pooled["env"],
        rounds=per_round,
        calls=fastest["raw"] / fastest["calls"] if calls else None,
    )


def table(rows: list[dict], per_decision: int) -> str:
    calls = rows[0]["calls"] is not None
    head = (
        f"| scenario | flow | seeds | sim steps | env decision steps per CPU-s | raw, per CPU-s ({per_decision} "
        f"sim steps each) | ratio env/raw | pooled | per round |" + (" bound: libsumo calls only |" if calls else "")
    )
    lines = [head, "|---|---|---|---|---|---|---|---|---|" + ("---|" if calls else "")]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['flow']} | {r['seeds']} | {r['sim_steps']} | {r['env']:.0f} | "
            f"{r['raw']:.0f} | **{r['ratio']:.2f}** | {r['pooled']:.2f} | "
            f"{' '.join(f'{x:.2f}' for x in r['rounds'])} |" + (f" {r['calls']:.2f} |" if calls else "")
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--flow", default=None, help="flow option where the scenario has it (default: its first)")
    parser.add_argument("--seeds", type=int, default=4, help="at least this many seeds per scenario")
    parser.add_argument(
        "--min-steps", type=int, default=1500, help="more seeds until a round holds at least this many simulation steps"
    )
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--decisions", type=int, default=80, help="decision steps per episode (0.5 s each)")
    parser.add_argument(
        "--live-driver",
        action="store_true",
        help="run the IDM driver between the env steps instead of replaying its recorded actions",
    )
    parser.add_argument(
        "--calls",
        action="store_true",
        help="also time a third arm: the raw episode plus only the libsumo calls the environment "
        "makes (the bound on the ratio while our own Python costs nothing)",
    )
    args = parser.parse_args()
    rows = []
    with tqdm(total=len(args.scenarios) * args.seeds * args.rounds, desc="sumo_step") as bar:
        for name in args.scenarios:
            rows.append(
                measure(
                    name,
                    args.flow,
                    args.seeds,
                    args.min_steps,
                    args.rounds,
                    args.decisions,
                    args.live_driver,
                    args.calls,
                    bar,
                )
            )
    per_decision = round(get_spec(args.scenarios[0]).decision_interval / 0.1)
    print()
    print(table(rows, per_decision))
    print(
        f"\nratio: fastest of {args.rounds} rounds per seed, each arm (target >= 0.7; lowest "
        f"{min(r['ratio'] for r in rows):.2f}); pooled: all rounds; up to {args.decisions} decision steps per "
        f"episode; env arm {'with the live driver' if args.live_driver else 'replaying the recorded actions'}"
    )


if __name__ == "__main__":
    main()
