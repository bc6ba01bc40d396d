"""Experiment throughput: runs per hour of `main.py experiment` with 1 and with 2 local Ray workers, side by side.

One small grid (`--runs` SAC runs of `--episodes` training episodes on `--scenario`, each then evaluated on 2
validation and 2 test episodes, the default SAC config) runs in this one process once per worker count, each
time on a fresh local Ray with that many CPUs and into a fresh temporary folder. The clock runs from
submitting the grid to its last result: Ray's own start-up is excluded (paid once per grid, not per run), a
worker process's start, imports and simulator start are included (every run pays them). The load average
before each measurement is printed too: on a shared machine other jobs take cores from the second worker.

    nice -n 10 .venv/bin/python benchmarks/experiment_scaling.py [--runs 4] [--episodes 10] [--workers 1 2]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gtr2l.training.experiment import RESULT_NAME, load_grid, run_grid, start_ray  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "experiment_scaling.md"


def grid_text(runs: int, episodes: int, scenario: str) -> str:
    return (
        f'name = "scaling"\nseeds = {list(range(runs))}\nepisodes = {episodes}\nvalidation_episodes = 2\n'
        f'test_episodes = 2\n[[group]]\nmethods = ["sac"]\nscenarios = ["{scenario}"]\n'
    )


def measure(workers: int, args: argparse.Namespace) -> dict:
    import ray

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "scaling.toml"
        path.write_text(grid_text(args.runs, args.episodes, args.scenario))
        grid = load_grid(path)
        load = os.getloadavg()[0]
        start_ray(workers, None)
        t0 = time.perf_counter()
        outcome = run_grid(grid, Path(tmp) / "out", workers=workers, progress=False)
        wall = time.perf_counter() - t0
        ray.shutdown()
        if outcome.failed:
            raise SystemExit(f"{len(outcome.failed)} runs failed: {list(outcome.failed.values())}")
        per_run = [json.loads((Path(tmp) / "out" / r.rel_dir / RESULT_NAME).read_text())["wall_s"] for r in grid.runs]
    return {
        "workers": workers,
        "wall": wall,
        "runs_per_hour": 3600.0 * len(per_run) / wall,
        "mean_run_s": sum(per_run) / len(per_run),
        "load": load,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=4, help="runs in the grid (one seed each)")
    p.add_argument("--episodes", type=int, default=10, help="training episodes per run")
    p.add_argument("--scenario", default="two-signals")
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="worker counts, measured in this order")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args()
    rows = []
    for w in args.workers:
        rows.append(measure(w, args))
        r = rows[-1]
        print(
            f"{w} worker(s): {r['wall']:.1f} s for {args.runs} runs = {r['runs_per_hour']:.0f} runs/h "
            f"(mean run {r['mean_run_s']:.1f} s in its worker, load average before {r['load']:.2f})",
            flush=True,
        )
    base = rows[0]["runs_per_hour"]
    lines = [
        "# Experiment throughput: runs per hour with 1 and 2 Ray workers",
        "",
        f"`nice -n 10 .venv/bin/python benchmarks/experiment_scaling.py --runs {args.runs} --episodes "
        f"{args.episodes} --scenario {args.scenario} --workers {' '.join(map(str, args.workers))}`, "
        f"measured {time.strftime('%Y-%m-%d %H:%M')} on this machine ({os.cpu_count()} cores; the load average "
        "before each measurement is in the table). Each run: SAC, default config, training episodes then 2 validation and 2 test "
        "episodes, in its own Ray worker process. Wall time from submitting the grid to its last result (Ray "
        "start-up excluded).",
        "",
        "| workers | wall (s) | runs per hour | speed-up | mean run in its worker (s) | load average before |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['workers']} | {r['wall']:.1f} | {r['runs_per_hour']:.0f} | {r['runs_per_hour'] / base:.2f}× | "
            f"{r['mean_run_s']:.1f} | {r['load']:.2f} |"
        )
    if max(r["load"] for r in rows) >= os.cpu_count():
        lines += [
            "",
            f"The load average was at or above the {os.cpu_count()} cores before a measurement: other jobs "
            "held the cores, so more workers mostly share the same CPU time (compare the mean run time in its "
            "worker); the speed-up on an idle machine is not measured here.",
        ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-len(rows) - 2 :]))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
