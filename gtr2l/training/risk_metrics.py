"""How good a risk signal is as a warning (issue 14; DESIGN.md §5 "Risk, as shown and as constrained").

Plain numpy on per-decision-step logs. An `EpisodeLog` holds one episode's decision-step times, one or more
named scores per step (higher = riskier) and, if the episode ended in a collision, its time. The label of a
step for "collision within h s" is: the episode collides and 0 < t_collision − t_step ≤ h.

- `auroc` and `average_precision` are the usual ranking scores, ties handled as scikit-learn does
  (roc_auc_score = Mann-Whitney U with mid-ranks; average_precision_score = Σ_n (R_n − R_{n−1}) P_n over
  distinct thresholds, descending).
- `bootstrap` resamples whole episodes (steps of an episode are not independent) and gives a percentile
  interval.
- An alarm is a step whose score exceeds the threshold. The lead of a collision is t_collision minus the
  start of the alarm run that is still on at the last decision step before it (0 when that step is not
  alarmed: the driver was not being warned when it happened). A false alarm is an alarm onset (an alarmed
  step whose previous step was not) in a collision-free episode; the rate is per minute of such driving.
- `threshold_for_false_alarms` picks the lowest threshold whose false-alarm rate on the given episodes is at
  most a target (how the overlay's alarm is set: on validation episodes, never on the reported ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class EpisodeLog:
    """One episode's decision steps: times (s), named scores per step, and the collision time (None: none)."""

    seed: int
    driver: str
    times: np.ndarray
    scores: dict[str, np.ndarray] = field(default_factory=dict)
    collision_time: float | None = None
    duration: float = 0.0  # simulated seconds driven (the end of the last decision interval)

    def labels(self, horizon: float) -> np.ndarray:
        """[T] bool: the episode collides within `horizon` seconds after each step."""
        if self.collision_time is None:
            return np.zeros(len(self.times), dtype=bool)
        dt = self.collision_time - self.times
        return (dt > 0) & (dt <= horizon + 1e-9)


def auroc(score: np.ndarray, label: np.ndarray) -> float:
    """Area under the ROC curve (Mann-Whitney U with mid-ranks for ties); NaN without both classes."""
    score, label = np.asarray(score, dtype=np.float64), np.asarray(label, dtype=bool)
    n_pos, n_neg = int(label.sum()), int((~label).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    from scipy.stats import rankdata

    ranks = rankdata(score, method="average")  # mid-ranks for ties, 1-based
    u = ranks[label].sum() - n_pos * (n_pos + 1) / 2.0
    return float(u / (n_pos * n_neg))


def average_precision(score: np.ndarray, label: np.ndarray) -> float:
    """Σ_n (R_n − R_{n−1}) P_n over distinct thresholds from high to low (scikit-learn's definition)."""
    score, label = np.asarray(score, dtype=np.float64), np.asarray(label, dtype=bool)
    n_pos = int(label.sum())
    if n_pos == 0:
        return float("nan")
    order = np.argsort(-score, kind="mergesort")
    s, y = score[order], label[order]
    last_of_tie = np.r_[np.nonzero(np.diff(s))[0], len(s) - 1]
    tp = np.cumsum(y)[last_of_tie]
    fp = (last_of_tie + 1) - tp
    precision = tp / (tp + fp)
    recall = tp / n_pos
    return float(np.sum(np.diff(np.r_[0.0, recall]) * precision))


def pooled(logs: list[EpisodeLog], name: str, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """All steps' scores and labels of `logs`, concatenated."""
    if not logs:
        return np.zeros(0), np.zeros(0, dtype=bool)
    return (np.concatenate([lg.scores[name] for lg in logs]), np.concatenate([lg.labels(horizon) for lg in logs]))


def bootstrap(
    logs: list[EpisodeLog], stat: Callable[[list[EpisodeLog]], float], n: int = 500, seed: int = 0, level: float = 0.95
) -> tuple[float, float, float]:
    """(value on all episodes, lower, upper) of a percentile interval from resampling episodes with replacement."""
    value = stat(logs)
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(n):
        pick = rng.integers(len(logs), size=len(logs))
        v = stat([logs[i] for i in pick])
        if np.isfinite(v):
            draws.append(v)
    if not draws:
        return value, float("nan"), float("nan")
    lo, hi = np.quantile(draws, [(1 - level) / 2, 1 - (1 - level) / 2])
    return value, float(lo), float(hi)


def alarm_onsets(alarm: np.ndarray) -> int:
    """Number of off -> on switches (the first step counts when it is on)."""
    alarm = np.asarray(alarm, dtype=bool)
    return int(np.sum(alarm & ~np.r_[False, alarm[:-1]]))


def false_alarms_per_minute(logs: list[EpisodeLog], name: str, threshold: float) -> float:
    """Alarm onsets per minute of driving in the collision-free episodes (NaN if there are none)."""
    safe = [lg for lg in logs if lg.collision_time is None]
    minutes = sum(lg.duration for lg in safe) / 60.0
    if minutes <= 0:
        return float("nan")
    return sum(alarm_onsets(lg.scores[name] > threshold) for lg in safe) / minutes


def lead_times(logs: list[EpisodeLog], name: str, threshold: float) -> np.ndarray:
    """Per colliding episode, seconds between the start of the alarm run on at its last step and the collision."""
    leads = []
    for lg in logs:
        if lg.collision_time is None or len(lg.times) == 0:
            continue
        alarm = lg.scores[name] > threshold
        if not alarm[-1]:
            leads.append(0.0)
            continue
        off = np.nonzero(~alarm)[0]
        start = off[-1] + 1 if len(off) else 0
        leads.append(float(lg.collision_time - lg.times[start]))
    return np.asarray(leads)


def threshold_for_false_alarms(logs: list[EpisodeLog], name: str, target_per_min: float) -> float:
    """The lowest threshold (among the observed scores) with at most `target_per_min` false alarms per minute."""
    safe = [lg for lg in logs if lg.collision_time is None]
    if not safe:
        raise ValueError("threshold_for_false_alarms needs collision-free episodes")
    candidates = np.unique(np.concatenate([lg.scores[name] for lg in safe]))
    # the rate falls (almost always) as the threshold rises: bisect over the sorted candidates, then check
    lo, hi = 0, len(candidates) - 1
    if false_alarms_per_minute(safe, name, candidates[hi]) > target_per_min:
        return float(candidates[hi])
    while lo < hi:
        mid = (lo + hi) // 2
        if false_alarms_per_minute(safe, name, candidates[mid]) <= target_per_min:
            hi = mid
        else:
            lo = mid + 1
    return float(candidates[lo])


def reliability(score: np.ndarray, label: np.ndarray, bins: int = 10) -> list[tuple[float, float, float, int]]:
    """Per equal-width bin of [0, 1]: (lower edge, mean score, observed frequency, count); empty bins skipped."""
    score, label = np.asarray(score, dtype=np.float64), np.asarray(label, dtype=np.float64)
    idx = np.clip((score * bins).astype(int), 0, bins - 1)
    out = []
    for b in range(bins):
        m = idx == b
        if m.any():
            out.append((b / bins, float(score[m].mean()), float(label[m].mean()), int(m.sum())))
    return out


def expected_calibration_error(score: np.ndarray, label: np.ndarray, bins: int = 10) -> float:
    """Σ_bins (count / n)·|mean score − frequency| over equal-width bins."""
    rel = reliability(score, label, bins)
    n = sum(c for *_, c in rel)
    return float(sum(c * abs(m - f) for _, m, f, c in rel) / n) if n else float("nan")
