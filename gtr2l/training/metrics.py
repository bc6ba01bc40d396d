"""The paper's metrics (§IV-E, DESIGN.md §6) over episode records, and their tables.

Per episode: success (goal, no collision, no violation), collision, violation, mean speed, mean |acc|, return,
cost. Rates are computed over windows of 10 consecutive episodes; a run's value is the mean over its windows,
and a report gives mean (std) over seeds (over windows when there is only one seed).

    DS = η·SR + (1 − η)·v̄ / v_max,   η = 0.8
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

ETA = 0.8
WINDOW = 10
RATE_METRICS = ("SR", "CR", "VR")
TABLE_METRICS = ("DS", "SR", "CR", "VR", "speed", "abs_acc")


@dataclass
class EpisodeRecord:
    """What one episode did; `extra` holds scenario-specific tags (e.g. the emergency kind)."""

    seed: int
    success: bool
    collision: bool
    violation: bool
    mean_speed: float
    mean_abs_acc: float
    episode_return: float
    episode_cost: float
    length: int
    sim_time: float
    extra: dict = field(default_factory=dict)


class EpisodeTally:
    """Accumulates one episode's decision steps into an EpisodeRecord (training and evaluation share it).

    Speed and |acc| are sampled at the end of each decision step; an emergency event tags the record.
    """

    def __init__(self, seed: int):
        self.seed = seed
        self.speeds: list[float] = []
        self.accs: list[float] = []
        self.ret = 0.0
        self.cost = 0.0
        self.extra: dict = {}

    def add(self, reward: float, info: dict) -> None:
        frame = info["frame"]
        self.speeds.append(frame.ego.speed)
        self.accs.append(abs(frame.ego.accel))
        self.ret += reward
        self.cost += info["cost"]
        for ev in info["events"]:
            if ev["kind"] == "emergency":
                self.extra["emergency"] = ev["detail"]

    def record(self, last_info: dict) -> EpisodeRecord:
        ep = last_info["episode"]
        return EpisodeRecord(
            seed=self.seed,
            success=bool(ep["success"]),
            collision=bool(ep["collision"]),
            violation=bool(ep["violation"]),
            mean_speed=float(np.mean(self.speeds)),
            mean_abs_acc=float(np.mean(self.accs)),
            episode_return=float(self.ret),
            episode_cost=float(self.cost),
            length=len(self.speeds),
            sim_time=float(last_info["frame"].time),
            extra=dict(self.extra),
        )


def driving_score(sr: float, mean_speed: float, v_max: float, eta: float = ETA) -> float:
    """DS = η·SR + (1 − η)·min(v̄ / v_max, 1)."""
    return eta * sr + (1.0 - eta) * min(mean_speed / v_max, 1.0)


def window_rates(records: Sequence[EpisodeRecord], window: int = WINDOW) -> dict[str, np.ndarray]:
    """SR, CR, VR of each full window of `window` episodes (a shorter tail window counts if it is the only one)."""
    n = len(records)
    if n == 0:
        return {k: np.zeros(0) for k in RATE_METRICS}
    bounds = [(i, i + window) for i in range(0, n - window + 1, window)] or [(0, n)]
    out: dict[str, list[np.floating]] = {k: [] for k in RATE_METRICS}
    for lo, hi in bounds:
        chunk = records[lo:hi]
        out["SR"].append(np.mean([r.success for r in chunk]))
        out["CR"].append(np.mean([r.collision for r in chunk]))
        out["VR"].append(np.mean([r.violation for r in chunk]))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def run_metrics(records: Sequence[EpisodeRecord], v_max: float) -> dict[str, float]:
    """One run's (one seed's) metric values."""
    rates = window_rates(records)
    speed = float(np.mean([r.mean_speed for r in records])) if records else 0.0
    acc = float(np.mean([r.mean_abs_acc for r in records])) if records else 0.0
    sr = float(rates["SR"].mean()) if len(rates["SR"]) else 0.0
    return {
        "DS": driving_score(sr, speed, v_max),
        "SR": sr,
        "CR": float(rates["CR"].mean()) if len(rates["CR"]) else 0.0,
        "VR": float(rates["VR"].mean()) if len(rates["VR"]) else 0.0,
        "speed": speed,
        "abs_acc": acc,
        "return": float(np.mean([r.episode_return for r in records])) if records else 0.0,
        "episodes": float(len(records)),
    }


@dataclass
class Summary:
    """mean and std of each metric for one method on one scenario."""

    method: str
    scenario: str
    mean: dict[str, float]
    std: dict[str, float]
    seeds: int
    episodes: int

    def cell(self, metric: str) -> str:
        digits = 2 if metric in ("speed", "abs_acc") else 3
        return f"{self.mean[metric]:.{digits}f} ({self.std[metric]:.{digits}f})"


def summarize(
    method: str, scenario: str, records_by_seed: Mapping[int, Sequence[EpisodeRecord]], v_max: float
) -> Summary:
    """mean (std) over seeds; with one seed, the std is over its windows of 10 episodes."""
    per_seed = [run_metrics(recs, v_max) for recs in records_by_seed.values()]
    keys = list(per_seed[0])
    mean = {k: float(np.mean([m[k] for m in per_seed])) for k in keys}
    if len(per_seed) > 1:
        std = {k: float(np.std([m[k] for m in per_seed], ddof=1)) for k in keys}
    else:
        recs = list(records_by_seed.values())[0]
        rates = window_rates(recs)
        std = {k: 0.0 for k in keys}
        for k in RATE_METRICS:
            std[k] = float(np.std(rates[k])) if len(rates[k]) > 1 else 0.0
        ds_w = [driving_score(s, mean["speed"], v_max) for s in rates["SR"]]
        std["DS"] = float(np.std(ds_w)) if len(ds_w) > 1 else 0.0
        std["speed"] = float(np.std([r.mean_speed for r in recs]))
        std["abs_acc"] = float(np.std([r.mean_abs_acc for r in recs]))
    episodes = sum(len(v) for v in records_by_seed.values())
    return Summary(method, scenario, mean, std, len(per_seed), episodes)


HEADERS = {
    "DS": "DS",
    "SR": "SR",
    "CR": "CR",
    "VR": "VR",
    "speed": "mean speed (m/s)",
    "abs_acc": "mean \\|acc\\| (m/s²)",
}  # the escaped bars keep the Markdown cell borders


def markdown_table(summaries: Iterable[Summary], metrics: Sequence[str] = TABLE_METRICS) -> str:
    """Rows of method x scenario, mean (std) cells, like the paper's Table III."""
    rows = list(summaries)
    head = ["scenario", "method", *[HEADERS[m] for m in metrics], "seeds", "episodes"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in rows:
        cells = [s.scenario, s.method, *[s.cell(m) for m in metrics], str(s.seeds), str(s.episodes)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(path: Path, summaries: Iterable[Summary]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    rows = list(summaries)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            ["scenario", "method", "seeds", "episodes", *[f"{m}_{x}" for m in TABLE_METRICS for x in ("mean", "std")]]
        )
        for s in rows:
            w.writerow(
                [
                    s.scenario,
                    s.method,
                    s.seeds,
                    s.episodes,
                    *[f"{v:.6g}" for m in TABLE_METRICS for v in (s.mean[m], s.std[m])],
                ]
            )


def write_episodes_csv(path: Path, records_by_seed: Mapping[int, Sequence[EpisodeRecord]]) -> None:
    """Every episode as one row (for significance tests and plots)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "run_seed",
                "episode_seed",
                "success",
                "collision",
                "violation",
                "mean_speed",
                "mean_abs_acc",
                "return",
                "cost",
                "length",
                "sim_time",
                "extra",
            ]
        )
        for run_seed, recs in records_by_seed.items():
            for r in recs:
                w.writerow(
                    [
                        run_seed,
                        r.seed,
                        int(r.success),
                        int(r.collision),
                        int(r.violation),
                        f"{r.mean_speed:.4f}",
                        f"{r.mean_abs_acc:.4f}",
                        f"{r.episode_return:.3f}",
                        f"{r.episode_cost:.1f}",
                        r.length,
                        f"{r.sim_time:.1f}",
                        ";".join(f"{k}={v}" for k, v in r.extra.items()),
                    ]
                )


def read_episodes_csv(path: Path) -> dict[int, list[EpisodeRecord]]:
    """The records written by `write_episodes_csv`, by run seed."""
    out: dict[int, list[EpisodeRecord]] = {}
    with Path(path).open(newline="") as fh:
        for row in csv.DictReader(fh):
            extra = dict(kv.split("=", 1) for kv in row["extra"].split(";") if "=" in kv)
            out.setdefault(int(row["run_seed"]), []).append(
                EpisodeRecord(
                    seed=int(row["episode_seed"]),
                    success=row["success"] == "1",
                    collision=row["collision"] == "1",
                    violation=row["violation"] == "1",
                    mean_speed=float(row["mean_speed"]),
                    mean_abs_acc=float(row["mean_abs_acc"]),
                    episode_return=float(row["return"]),
                    episode_cost=float(row["cost"]),
                    length=int(row["length"]),
                    sim_time=float(row["sim_time"]),
                    extra=extra,
                )
            )
    return out


def training_windows(
    records: Sequence[EpisodeRecord], window: int = WINDOW, partial_tail: bool = False
) -> list[dict[str, float]]:
    """Rows for progress.csv: per window of episodes, return, cost, SR, CR, VR and TNC (collisions so far).

    partial_tail: also a row for the episodes after the last full window (a run that ends mid-window)."""
    rows, tnc = [], 0
    n = len(records)
    starts = list(range(0, n - window + 1, window))
    if partial_tail and n % window:
        starts.append(n - n % window)
    for lo in starts:
        chunk = records[lo : lo + window]
        tnc += sum(r.collision for r in chunk)
        rows.append(
            {
                "episode": lo + len(chunk),
                "return": float(np.mean([r.episode_return for r in chunk])),
                "cost": float(np.mean([r.episode_cost for r in chunk])),
                "SR": float(np.mean([r.success for r in chunk])),
                "CR": float(np.mean([r.collision for r in chunk])),
                "VR": float(np.mean([r.violation for r in chunk])),
                "TNC": float(tnc),
            }
        )
    return rows


def welch_t_test(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Welch's t statistic and two-sided p-value (for method/human comparisons)."""
    from scipy import stats

    res = stats.ttest_ind(np.asarray(a, float), np.asarray(b, float), equal_var=False)
    t, p = float(res.statistic), float(res.pvalue)
    return (0.0 if math.isnan(t) else t), (1.0 if math.isnan(p) else p)
