"""docs/results/scenarios.md: the reference driver, IDM and a random policy on every SUMO scenario x flow x
collision model, plus what the observation saw of each IDM collision and the overlaps the paper's rule misses.

    .venv/bin/python benchmarks/scenarios_table.py --episodes 100                 # everything (hours on 2 cores)
    .venv/bin/python benchmarks/scenarios_table.py --scenarios left-turn crossing --episodes 100

Episodes use the evaluation seeds of `main.py evaluate` (run seed 0: 10,000,000 + i), never the tuning seeds
(0..99) on which the reference driver's constants and the flow rates were chosen. Each (scenario, flow, driver,
collision model) runs in its own process (libsumo hosts one simulation per process). Results are merged into
docs/results/scenarios.csv (rows of other runs are kept), and the Markdown is written from the whole CSV.
"""

from __future__ import annotations

import argparse
import csv
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CSV = ROOT / "docs" / "results" / "scenarios.csv"
MD = ROOT / "docs" / "results" / "scenarios.md"
DRIVERS = ("reference", "idm", "random")
KEY = ("scenario", "flow", "collision_model", "driver")


def run_job(job: tuple[str, str, str, str, int]) -> dict:
    """One (scenario, flow, collision model, driver): its metrics and the per-collision observation check."""
    scenario, flow, collision, driver, episodes = job
    from gtr2l.scenarios import make_env
    from gtr2l.scenarios.frame import COLLISION, OVERLAP
    from gtr2l.training.evaluate import episode_seeds, make_policy
    from gtr2l.training.metrics import EpisodeTally, run_metrics

    env = make_env(scenario, flow=flow, collision=collision)
    records, seen, missed, overlap_episodes = [], [], 0, 0
    try:
        if driver == "random":
            rng = np.random.default_rng(0)
            policy = lambda obs, frame: rng.uniform(-1.0, 1.0, env.action_space.shape).astype(np.float32)  # noqa: E731
        else:
            policy = make_policy(driver, env, None, shield=False)
        for seed in episode_seeds(0, episodes):
            obs, info = env.reset(seed=seed)
            tally, history = EpisodeTally(seed), [info["frame"]]
            first_overlap = first_collision = None
            while True:
                obs, reward, terminated, truncated, info = env.step(policy(obs, info["frame"]))
                tally.add(reward, info)
                history.append(info["frame"])
                for e in info["events"]:
                    if e["kind"] == OVERLAP and first_overlap is None:
                        first_overlap = e["time"]
                    if e["kind"] == COLLISION and first_collision is None:
                        first_collision = e["time"]
                        if e["actor_id"]:
                            seen.append(_observed_before(history, e["actor_id"], e["time"], env.scenario))
                if terminated or truncated:
                    break
            records.append(tally.record(info))
            if first_overlap is not None:
                overlap_episodes += 1
                missed += first_collision is None or first_collision > first_overlap
    finally:
        env.close()
    m = run_metrics(records, env.scenario.v_max)
    n = len(records)
    timeouts = sum(not r.success and not r.collision and not r.violation for r in records) / n
    return {
        "scenario": scenario,
        "flow": env.flow,
        "collision_model": collision,
        "driver": driver,
        "episodes": n,
        "DS": m["DS"],
        "SR": m["SR"],
        "CR": m["CR"],
        "VR": m["VR"],
        "timeouts": timeouts,
        "mean_speed": m["speed"],
        "mean_abs_acc": m["abs_acc"],
        "rate": getattr(env.backend, "layout").rate(env.flow) if env.flow in ("1", "2") else "",
        "collisions_with_a_road_user": len(seen),
        "hit_user_observed_1_2s_before": sum(seen),
        "episodes_with_overlap": overlap_episodes,
        "overlaps_not_counted": missed,
    }


def _observed_before(history, actor_id: str, t: float, spec) -> bool:
    """Whether `actor_id` filled a sector of the observation in a decision frame 1-2 s before time t."""
    from gtr2l.scenarios.observation import sector_users

    for frame in history:
        if t - 2.0 - 1e-6 <= frame.time <= t - 1.0 + 1e-6:
            for hit in sector_users(frame, spec.sector_choice, spec.sector_band):
                if hit is not None and frame.actors[hit[0]].id == actor_id:
                    return True
    return False


def load_rows() -> list[dict]:
    if not CSV.is_file():
        return []
    with open(CSV, newline="") as f:
        return list(csv.DictReader(f))


def write(rows: list[dict], command: str) -> None:
    CSV.parent.mkdir(parents=True, exist_ok=True)
    order = {d: i for i, d in enumerate(DRIVERS)}
    rows.sort(key=lambda r: (r["scenario"], r["flow"], r["collision_model"] != "physical", order.get(r["driver"], 9)))
    with open(CSV, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for r in rows for k in r)), restval="")
        w.writeheader()
        w.writerows(rows)
    f2 = lambda r, k: f"{float(r[k]):.2f}"  # noqa: E731
    lines = [
        "# The SUMO scenarios: reference driver, IDM and a random policy",
        "",
        "Written by `benchmarks/scenarios_table.py` (the commands are listed at the end) on the evaluation seeds",
        "10,000,000 + i; the reference driver and the flow rates were chosen on tuning seeds 0-99. Physical",
        "collisions are the default; `paper` is the FNI-RL rule (unregulated junctions, front-bumper distances",
        "checked once per second). Rate: vehicles per second per approach of the flow option.",
        "",
        "| scenario | flow | rate | collision model | driver | episodes | DS | SR | CR | VR | timeouts | "
        "mean speed (m/s) | mean abs acc (m/s²) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['flow']} | {r.get('rate', '')} | {r['collision_model']} | {r['driver']} | "
            f"{r['episodes']} | "
            f"{f2(r, 'DS')} | {f2(r, 'SR')} | {f2(r, 'CR')} | {f2(r, 'VR')} | {f2(r, 'timeouts')} | "
            f"{float(r['mean_speed']):.1f} | {f2(r, 'mean_abs_acc')} |"
        )
    lines += [
        "",
        "## Does the observation see what kills?",
        "",
        "For each IDM collision with a road user (physical model): was that road user in one of the six sectors",
        "of the observation in a decision step 1-2 s before the impact?",
        "",
        "| scenario | flow | collisions | hit road user observed 1-2 s before |",
        "|---|---|---|---|",
    ]
    for r in rows:
        if r["driver"] == "idm" and r["collision_model"] == "physical":
            lines.append(
                f"| {r['scenario']} | {r['flow']} | {r['collisions_with_a_road_user']} | "
                f"{r['hit_user_observed_1_2s_before']} |"
            )
    lines += [
        "",
        "## What the paper's rule does not count",
        "",
        "Episodes (paper model) with a physical overlap of the ego and a road user, and of those, episodes where",
        "the overlap came before any collision the rule counted (or with none at all).",
        "",
        "| scenario | flow | driver | episodes with an overlap | overlap not counted |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        if r["collision_model"] == "paper":
            lines.append(
                f"| {r['scenario']} | {r['flow']} | {r['driver']} | {r['episodes_with_overlap']} | "
                f"{r['overlaps_not_counted']} |"
            )
    lines += ["", "Commands:", ""] + [f"- `{c}`" for c in dict.fromkeys(r.get("command", "") for r in rows) if c]
    MD.write_text("\n".join(lines) + "\n")


def main() -> None:
    from gtr2l.scenarios.sumo.layouts import LAYOUTS

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=list(LAYOUTS))
    p.add_argument("--drivers", nargs="+", default=list(DRIVERS), choices=DRIVERS)
    p.add_argument("--collision", nargs="+", default=["physical", "paper"], choices=("physical", "paper"))
    p.add_argument("--flows", nargs="+", default=None, help="only these flow options (default: every flow)")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    from tqdm import tqdm

    jobs = [
        (s, f, c, d, args.episodes)
        for s in args.scenarios
        for f in LAYOUTS[s].flows
        if args.flows is None or f in args.flows
        for c in args.collision
        for d in args.drivers
    ]
    command = "python benchmarks/scenarios_table.py " + " ".join(
        f"--{k} {' '.join(map(str, v)) if isinstance(v, list) else v}"
        for k, v in vars(args).items()
        if k != "workers" and v is not None
    )
    with ProcessPoolExecutor(args.workers, max_tasks_per_child=1) as pool:
        futures = [pool.submit(run_job, j) for j in jobs]
        for fut in tqdm(as_completed(futures), total=len(futures), desc="scenario x flow x model x driver", unit="run"):
            r = fut.result()
            rows = {tuple(row[k] for k in KEY): row for row in load_rows()}  # as other runs left them
            rows[tuple(str(r[k]) for k in KEY)] = {**{k: str(v) for k, v in r.items()}, "command": command}
            write(list(rows.values()), command)  # partial tables as they fill
    print(MD.read_text())


if __name__ == "__main__":
    main()
