"""The ablation over seeds on common episodes: each variant's runs, played on the same held-out blocks by
`benchmarks/held_out.py`, pooled per variant.

A grid's own report (`main.py report`) needs every run's folder; this one needs only held_out.py's
episodes.csv files, so runs whose folders are gone still count, and every variant is scored on the very same
test episodes. Each `--variant` names the variant and its runs as `EPISODES_CSV::ROW_LABEL`:

    python benchmarks/ablation_common.py --out benchmarks/results/held_out_s1/ablation-seeds \\
        --variant "Full" "benchmarks/results/held_out_s1/episodes.csv::GTR2L seed 0" "...::GTR2L seed 1" \\
        --variant "w/o RC" "benchmarks/results/held_out_s1/ablation/episodes.csv::w/o RC seed 0" ...

A "variant" is any group of runs: the same script pools the methods of one config over their seeds
(benchmarks/results/held_out_s1/methods-seeds/).

Writes table.md (per variant: each seed's test SR, the mean over seeds with a hierarchical bootstrap interval
(seeds, then episodes within each seed), the mean CR, and the difference from the first variant on the paired
test episodes, seeds averaged per episode) and ablation.png (SR and CR per variant, one dot per seed).
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def read_outcomes(source: str) -> dict[int, tuple[int, int]]:
    """{test episode seed: (success, collision)} of one row label of a held_out.py episodes.csv."""
    path, sep, label = source.partition("::")
    if not sep:
        raise ValueError(f"{source!r}: give a run as EPISODES_CSV::ROW_LABEL")
    with open(path, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["run"] == label and r["split"] == "test"]
    if not rows:
        raise ValueError(f"{path} has no test rows labelled {label!r}")
    return {int(r["seed"]): (int(r["success"]), int(r["collision"])) for r in rows}


def paired_matrix(runs: list[dict[int, tuple[int, int]]], seeds: list[int], column: int) -> np.ndarray:
    """runs × episodes array of one outcome column on the given episode seeds."""
    return np.array([[run[s][column] for s in seeds] for run in runs], dtype=float)


def summarize(variants: dict[str, list[dict[int, tuple[int, int]]]], rng: np.random.Generator) -> list[dict]:
    """Per variant: seed SRs, mean SR with its hierarchical interval, mean CR, and SR − first variant's."""
    from gtr2l.training.report import hierarchical_ci, paired_difference

    common = sorted(set.intersection(*(set(run) for runs in variants.values() for run in runs)))
    first = None
    out = []
    for name, runs in variants.items():
        success = paired_matrix(runs, common, 0)
        collision = paired_matrix(runs, common, 1)
        per_episode = success.mean(axis=0)  # seeds averaged, episode by episode
        first = per_episode if first is None else first
        diff = paired_difference(per_episode, first, 2000, rng)
        out.append(
            {
                "variant": name,
                "seed_sr": success.mean(axis=1).tolist(),
                "seed_cr": collision.mean(axis=1).tolist(),
                "sr": float(success.mean()),
                "sr_ci": hierarchical_ci(list(success), rng),
                "cr": float(collision.mean()),
                "diff": diff,
                "episodes": len(common),
            }
        )
    return out


def table(rows: list[dict]) -> str:
    ref = rows[0]["variant"]
    lines = [
        f"Test episodes in common: {rows[0]['episodes']}. Interval of the mean SR: hierarchical bootstrap (seeds, "
        f"then episodes within each seed); SR − {ref}: paired over episodes, each variant's seeds averaged per episode.",
        "",
        f"| variant | seeds | test SR per seed | mean SR [95% CI] | mean CR | SR − {ref} [95% CI] |",
        "|---|---:|---|---|---:|---|",
    ]
    for r in rows:
        per_seed = ", ".join(f"{x:.3f}" for x in r["seed_sr"])
        lo, hi = r["sr_ci"]
        d = "–" if r["variant"] == ref else f"{r['diff'][0]:+.3f} [{r['diff'][1]:+.3f}, {r['diff'][2]:+.3f}]"
        lines.append(
            f"| {r['variant']} | {len(r['seed_sr'])} | {per_seed} | {r['sr']:.3f} [{lo:.3f}, {hi:.3f}] | "
            f"{r['cr']:.3f} | {d} |"
        )
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(rows))
    for ax, key, seed_key, label in (
        (axes[0], "sr", "seed_sr", "success rate (%)"),
        (axes[1], "cr", "seed_cr", "collision rate (%)"),
    ):
        ax.bar(x, [100 * r[key] for r in rows], color="#9ecae1", edgecolor="#3182bd", label="mean over seeds")
        for i, r in enumerate(rows):
            ax.scatter(
                [i] * len(r[seed_key]),
                [100 * v for v in r[seed_key]],
                color="black",
                s=18,
                zorder=3,
                label="one seed" if i == 0 else None,
            )
        if key == "sr":
            lo = [100 * (r["sr"] - r["sr_ci"][0]) for r in rows]
            hi = [100 * (r["sr_ci"][1] - r["sr"]) for r in rows]
            ax.errorbar(
                x,
                [100 * r["sr"] for r in rows],
                yerr=[lo, hi],
                fmt="none",
                ecolor="#08519c",
                capsize=4,
                label="95% CI (seeds, episodes)",
            )
        ax.set_xticks(x, [r["variant"] for r in rows], rotation=20)
        ax.set_ylabel(label)
        ax.set_ylim(0, 100)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(loc="lower left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument(
        "--variant",
        nargs="+",
        action="append",
        required=True,
        metavar=("NAME", "CSV::LABEL"),
        help="a variant's name, then its runs as EPISODES_CSV::ROW_LABEL (one per seed)",
    )
    p.add_argument("--title", default="ablation on common held-out test episodes")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    variants = {}
    try:
        for name, *sources in args.variant:
            if not sources:
                raise ValueError(f"variant {name!r} has no runs; add EPISODES_CSV::ROW_LABEL after its name")
            variants[name] = [read_outcomes(s) for s in sources]
    except (OSError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = summarize(variants, np.random.default_rng(0))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text(table(rows))
    plot(rows, args.title, args.out / "ablation.png")
    print(table(rows))
    print(f"wrote {args.out}/table.md and ablation.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
