"""Reference-driver success rate against the foe departure rate (S1, S2): the curve that chooses the flow rates.

    .venv/bin/python benchmarks/reference_rates.py --episodes 40 --rates 0.1 0.2 0.3 0.4 0.5

Each (scenario, rate) runs in its own process (libsumo hosts one simulation per process) on the tuning seeds
0..episodes-1, which the reported tables (docs/results/scenarios.md, evaluation seeds from 10,000,000) never
use. Writes docs/scenarios/reference_rates.csv and .png.
"""

from __future__ import annotations

import argparse
import csv
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

OUT = Path(__file__).resolve().parents[1] / "docs" / "scenarios"


def run_one(job: tuple[str, float, int, str]) -> dict:
    scenario, rate, episodes, collision = job
    from gtr2l.scenarios import make_env
    from gtr2l.training.evaluate import make_policy, run_episode

    env = make_env(scenario, flow="1", rate=rate, collision=collision)
    try:
        policy = make_policy("reference", env, None, shield=False)
        records = [run_episode(env, policy, seed) for seed in range(episodes)]
    finally:
        env.close()
    n = len(records)
    return {
        "scenario": scenario,
        "rate": rate,
        "episodes": n,
        "collision_model": collision,
        "SR": sum(r.success for r in records) / n,
        "CR": sum(r.collision for r in records) / n,
        "timeouts": sum(not r.success and not r.collision and not r.violation for r in records) / n,
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for scenario in sorted({r["scenario"] for r in rows}):
        pts = sorted((r["rate"], r["SR"], r["CR"]) for r in rows if r["scenario"] == scenario)
        (line,) = ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=f"{scenario}: SR")
        ax.plot([p[0] for p in pts], [p[2] for p in pts], "x--", color=line.get_color(), label=f"{scenario}: CR")
    ax.axhline(0.95, color="grey", lw=0.8, ls=":")
    ax.text(ax.get_xlim()[0], 0.955, " SR 0.95", color="grey", fontsize=8, va="bottom")
    ax.set_xlabel("departure probability per second per approach")
    ax.set_ylabel("rate over episodes")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"Reference driver against foe flow rate ({rows[0]['episodes']} tuning episodes each)")
    ax.legend(fontsize=8, loc="center left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=["left-turn", "crossing"])
    p.add_argument("--rates", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4, 0.5])
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--workers", type=int, default=2)
    args = p.parse_args()
    from tqdm import tqdm

    jobs = [(s, r, args.episodes, "physical") for s in args.scenarios for r in args.rates]
    with ProcessPoolExecutor(args.workers, max_tasks_per_child=1) as pool:
        rows = list(tqdm(pool.map(run_one, jobs), total=len(jobs), desc="scenario x rate", unit="run"))
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "reference_rates.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    plot(rows, OUT / "reference_rates.png")
    print("| scenario | rate (veh/s/approach) | SR | CR | timeouts |\n|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['scenario']} | {r['rate']:g} | {r['SR']:.2f} | {r['CR']:.2f} | {r['timeouts']:.2f} |")
    print(f"\nwrote {OUT / 'reference_rates.csv'} and {OUT / 'reference_rates.png'}")


if __name__ == "__main__":
    main()
