"""Calibration of the path risk into a probability a person can read, and the alarm threshold that goes with it.

The world model's path probability 1 - Π(1 - ĉ_t) ranks situations well but is over-confident (issue 14:
its 0.5-1 bin averaged 0.90 where 0.69 of the steps collided within 2 s). `RiskCalibration` maps it through
an isotonic (monotone, piecewise-linear) function fitted on validation episodes to "probability of a
collision within `horizon_s` seconds", and carries the alarm threshold chosen on those same episodes for a
target rate of false alarms (see gtr2l.training.risk_metrics.threshold_for_false_alarms).

Stored in the agent checkpoint as plain tensors and numbers (`to_state` / `from_state`), so it loads with
torch.load(weights_only=True); a checkpoint without one simply has no calibration.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch


def isotonic_fit(x: np.ndarray, y: np.ndarray, weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pool-adjacent-violators: the non-decreasing step function minimising Σ w (y - g(x))².

    Returns knots (xs, ys): each pooled block contributes its mean x and its fitted value, so interpolating
    between knots gives a continuous, non-decreasing map (the usual isotonic 'interpolate' reading).
    """
    x, y = np.asarray(x, dtype=np.float64).ravel(), np.asarray(y, dtype=np.float64).ravel()
    w = np.ones_like(x) if weight is None else np.asarray(weight, dtype=np.float64).ravel()
    if len(x) == 0:
        raise ValueError("isotonic_fit needs at least one point")
    order = np.argsort(x, kind="mergesort")
    x, y, w = x[order], y[order], w[order]
    # tied x values form one block from the start (a function cannot take two values at one x)
    ux, start = np.unique(x, return_index=True)
    ends = np.append(start[1:], len(x))
    blocks = [
        [float(np.sum(w[a:b] * y[a:b])), float(np.sum(w[a:b])), float(np.sum(w[a:b] * x[a:b]))]
        for a, b in zip(start, ends)
    ]
    stack: list[list[float]] = []
    for blk in blocks:
        stack.append(blk)
        while len(stack) > 1 and stack[-2][0] / stack[-2][1] > stack[-1][0] / stack[-1][1]:
            wy, ww, wx = stack.pop()
            stack[-1][0] += wy
            stack[-1][1] += ww
            stack[-1][2] += wx
    xs = np.array([b[2] / b[1] for b in stack])
    ys = np.array([b[0] / b[1] for b in stack])
    return xs, ys


@dataclass
class RiskCalibration:
    """Raw path probability -> calibrated P(collision within horizon_s), plus the alarm threshold on it."""

    xs: np.ndarray  # knots of the raw score, increasing
    ys: np.ndarray  # calibrated probability at each knot, non-decreasing
    threshold: float  # alarm when the calibrated probability exceeds this
    horizon_s: float = 2.0  # the event the probability is of: a collision within this many seconds
    target_false_alarms_per_min: float = 0.2  # what the threshold was chosen for (on the fitting episodes)
    fitted_on: str = ""  # which episodes (scenario, drivers, seeds), for the record
    ttc_threshold: float | None = None  # inverse-TTC (1/s) alarm threshold for the same false-alarm target
    reading: str = "path"  # the raw score it maps: "path" (m* of Eq. 11), "path_h<k>" or "pi_path_h<k>" (k steps)

    @staticmethod
    def fit(raw: np.ndarray, label: np.ndarray, threshold: float = 0.5, **kw) -> "RiskCalibration":
        xs, ys = isotonic_fit(raw, label)
        return RiskCalibration(xs, ys, float(threshold), **kw)

    def __call__(self, raw) -> np.ndarray:
        """Calibrated probabilities for raw scores (clamped to the fitted range at both ends)."""
        return np.interp(np.asarray(raw, dtype=np.float64), self.xs, self.ys)

    def to_state(self) -> dict[str, Any]:
        """Plain tensors and numbers (loadable with weights_only=True)."""
        return {
            "xs": torch.as_tensor(self.xs, dtype=torch.float64),
            "ys": torch.as_tensor(self.ys, dtype=torch.float64),
            "threshold": float(self.threshold),
            "horizon_s": float(self.horizon_s),
            "target_false_alarms_per_min": float(self.target_false_alarms_per_min),
            "fitted_on": str(self.fitted_on),
            "ttc_threshold": None if self.ttc_threshold is None else float(self.ttc_threshold),
            "reading": str(self.reading),
        }

    @staticmethod
    def from_state(state: dict[str, Any]) -> "RiskCalibration":
        xs = np.asarray(state["xs"], dtype=np.float64)
        ys = np.asarray(state["ys"], dtype=np.float64)
        if (
            xs.shape != ys.shape
            or xs.ndim != 1
            or len(xs) == 0
            or np.any(np.diff(xs) < 0)
            or np.any(np.diff(ys) < -1e-12)
        ):
            raise ValueError("risk calibration knots must be 1-D, equally long, increasing and non-decreasing")
        return RiskCalibration(
            xs,
            ys,
            float(state["threshold"]),
            float(state.get("horizon_s", 2.0)),
            float(state.get("target_false_alarms_per_min", 0.2)),
            str(state.get("fitted_on", "")),
            None if state.get("ttc_threshold") is None else float(state["ttc_threshold"]),
            str(state.get("reading", "path")),
        )
