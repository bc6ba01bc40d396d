"""A larger, paired held-out evaluation of finished runs: choose on a common validation block, report on a
common test block.

The experiment grid evaluates each run on 20 validation and 50 test episodes of its own seeds; that is too few
to rank runs whose success rates differ by 0.05-0.1, and runs of different seeds play different episodes. This
script plays every given run (and rule-based drivers) on the same two blocks of fresh episodes:

- validation: 20,500,000 + i (model selection: which run to ship), and
- test: 10,500,000 + i (what is reported),

both disjoint from every run's training (n·100,000 + i), the grid's own validation / test seeds
(20,000,000 / 10,000,000 + 1000·n + i, n < 100), `main.py evaluate`'s tables and the risk benchmarks. Learned
runs act deterministically with their checkpoint's shield, as the grid evaluates them.

    python benchmarks/held_out.py --scenario left-turn --flow 1 --val-episodes 100 --test-episodes 200 \
        --runs runs/experiments/paper-sumo/left-turn-flow1/gtr2l/seed-0 ... --rule idm reference \
        --out benchmarks/results/held_out_s1

Writes table.md (per run: validation SR / CR, test SR / CR with 95 % bootstrap intervals over episodes, and
each run's test SR minus the first --baseline row's on the paired episodes) and episodes.csv.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gtr2l.training.report import paired_difference, rate_ci  # noqa: E402  (episode bootstraps, shared)

VALIDATION_BASE = 20_500_000
TEST_BASE = 10_500_000


def run_entry(run_dir: Path) -> tuple[str, str, str]:
    """('<label> seed n', method, checkpoint) of a finished run, from its config.json (the grid's label, else
    the method)."""
    from gtr2l.training.train import FINAL_NAME

    cfg = json.loads((run_dir / "config.json").read_text())
    label = (cfg.get("experiment") or {}).get("label") or cfg["method"]
    return f"{label} seed {cfg['seed']}", cfg["method"], str(run_dir / FINAL_NAME)


def main(argv: list[str] | None = None) -> int:
    import torch

    from gtr2l.agents import read_checkpoint
    from gtr2l.scenarios import get_spec, make_env
    from gtr2l.training.evaluate import evaluate_policy, make_policy
    from gtr2l.training.train import FINAL_NAME

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", required=True)
    p.add_argument("--flow", default=None)
    p.add_argument("--runs", nargs="*", type=Path, default=[], help="finished run folders (with final.pt)")
    p.add_argument("--rule", nargs="*", default=[], help="rule-based drivers to add: idm, reference")
    p.add_argument(
        "--checkpoints", nargs="*", type=Path, default=[], help="agent checkpoint files to add (e.g. the shipped ones)"
    )
    p.add_argument("--val-episodes", type=int, default=100)
    p.add_argument("--test-episodes", type=int, default=200)
    p.add_argument("--baseline", default="idm", help="row label prefix the paired differences are taken against")
    p.add_argument("--bootstrap", type=int, default=2000)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    spec = get_spec(args.scenario)
    for run_dir in args.runs:
        if not (run_dir / FINAL_NAME).is_file():
            print(f"error: {run_dir} is not a finished run (no {FINAL_NAME}); pass a run folder", file=sys.stderr)
            return 2
    entries: list[tuple[str, str, str | None]] = [run_entry(d) for d in args.runs]
    for ckpt in args.checkpoints:
        if not ckpt.is_file():
            print(f"error: {ckpt}: no such checkpoint file; pass an agent checkpoint (.pt)", file=sys.stderr)
            return 2
        method = read_checkpoint(ckpt)["method"]
        entries.append((f"{method} {ckpt.name}", method, str(ckpt)))
    entries += [(m, m, None) for m in args.rule]
    blocks = {
        "validation": [VALIDATION_BASE + i for i in range(args.val_episodes)],
        "test": [TEST_BASE + i for i in range(args.test_episodes)],
    }
    env = make_env(spec.name, flow=args.flow)
    outcome: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    rows = []
    try:
        for label, method, checkpoint in entries:
            policy = make_policy(method, env, checkpoint, shield=True)
            for split, seeds in blocks.items():
                if split == "validation" and (checkpoint is None or not seeds):
                    continue  # nothing to choose for a rule-based driver
                recs = evaluate_policy(env, policy, seeds, desc=f"{label} {split}")
                outcome[label, split] = {
                    "success": np.array([r.success for r in recs], dtype=float),
                    "collision": np.array([r.collision for r in recs], dtype=float),
                }
                rows += [
                    {
                        "run": label,
                        "split": split,
                        "seed": r.seed,
                        "success": int(r.success),
                        "collision": int(r.collision),
                    }
                    for r in recs
                ]
    finally:
        env.close()

    rng = np.random.default_rng(0)
    base = next((lab for lab, _, _ in entries if lab.startswith(args.baseline)), None)
    lines = [
        f"{spec.name} flow {args.flow or 'default'}: validation episodes {VALIDATION_BASE:,} + i (i < {args.val_episodes}),"
        f" test episodes {TEST_BASE:,} + i (i < {args.test_episodes}); 95 % bootstrap intervals over episodes"
        f" ({args.bootstrap} resamples)"
        + (f"; paired differences against {base} on the same test episodes." if base else "."),
        "",
        "| run | validation SR / CR | test SR [95% CI] | test CR [95% CI] |"
        + (f" test SR − {base} [95% CI] |" if base else ""),
        "|---|---|---|---|" + ("---|" if base else ""),
    ]
    for label, _, checkpoint in entries:
        val = outcome.get((label, "validation"))
        val_cell = f"{val['success'].mean():.2f} / {val['collision'].mean():.2f}" if val is not None else "–"
        t = outcome[label, "test"]
        sr, cr = rate_ci(t["success"], args.bootstrap, rng), rate_ci(t["collision"], args.bootstrap, rng)
        row = f"| {label} | {val_cell} | {sr[0]:.3f} [{sr[1]:.3f}, {sr[2]:.3f}] | {cr[0]:.3f} [{cr[1]:.3f}, {cr[2]:.3f}] |"
        if base is not None:
            diff = "–"
            if label != base:
                d = paired_difference(t["success"], outcome[base, "test"]["success"], args.bootstrap, rng)
                diff = f"{d[0]:+.3f} [{d[1]:+.3f}, {d[2]:+.3f}]"
            row += f" {diff} |"
        lines.append(row)
    chosen = max(
        (lab for lab, _, ck in entries if (lab, "validation") in outcome),
        key=lambda lab: (outcome[lab, "validation"]["success"].mean(), -outcome[lab, "validation"]["collision"].mean()),
        default=None,
    )
    if chosen:
        lines += ["", f"Chosen on validation (highest SR, then lowest CR): **{chosen}**."]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "table.md").write_text("\n".join(lines) + "\n")
    with open(args.out / "episodes.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["run", "split", "seed", "success", "collision"])
        w.writeheader()
        w.writerows(rows)
    print("\n".join(lines))
    print(f"wrote {args.out}/table.md and episodes.csv")
    return 0


def cli() -> int:
    """main(), with a bad checkpoint or scenario as one line and exit code 2."""
    from gtr2l.errors import UserError

    try:
        return main()
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(cli())
