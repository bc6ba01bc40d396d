"""The rule-based baseline: the intelligent driver model with a fixed lane-following rule (paper §IV-C).

IDM (Treiber et al. 2000) gives the longitudinal acceleration from the gap s to the leader and the approach
rate Δv = v - v_lead:

    a = a_max [1 - (v / v0)^δ - (s*(v, Δv) / s)^2],   s* = s0 + max(0, v T + v Δv / (2 sqrt(a_max b)))

The leader is the nearest road user ahead of the ego within its lane band (as the observation's "front"
sector), so crossing traffic or a pedestrian in the ego's path brakes it too. A red or yellow light ahead is a
standing leader at its stop line (the rule-based driver obeys signals it can still stop for). It never
changes lanes: the "fixed lane-following rule". It reads Frames only and acts through the same normalised
action space as the learning agents.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gtr2l.scenarios.env import control_to_action
from gtr2l.scenarios.frame import Control, Frame
from gtr2l.scenarios.observation import LANE_BAND
from gtr2l.scenarios.spec import ScenarioSpec


@dataclass(frozen=True)
class IDMParams:
    """IDM constants (Treiber's city-traffic values); desired speed defaults to the scenario's v_max."""

    desired_speed: float | None = None
    """v0, m/s; None: the scenario's v_max."""
    time_headway: float = 1.5
    """T, s."""
    min_gap: float = 2.0
    """s0, m."""
    max_accel: float = 1.5
    """a_max, m/s²."""
    comfortable_decel: float = 2.0
    """b, m/s²."""
    exponent: float = 4.0
    """δ, the free-road acceleration exponent."""
    look_ahead: float = 100.0
    """m; leaders further away are ignored."""


def idm_acceleration(v: float, v0: float, gap: float | None, dv: float, p: IDMParams) -> float:
    """The IDM equation; `gap` None means a free road."""
    free = 1.0 - (v / max(v0, 1e-6)) ** p.exponent
    if gap is None:
        return p.max_accel * free
    s_star = p.min_gap + max(0.0, v * p.time_headway + v * dv / (2.0 * math.sqrt(p.max_accel * p.comfortable_decel)))
    return p.max_accel * (free - (s_star / max(gap, 0.1)) ** 2)


def leader(frame: Frame, look_ahead: float) -> tuple[float, float] | None:
    """(bumper-to-bumper gap, leader speed along the ego heading) of the nearest user ahead in the ego's lane band."""
    ego = frame.ego
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    best: tuple[float, float] | None = None
    for a in frame.actors:
        rx, ry = a.x - ego.x, a.y - ego.y
        dx, dy = c * rx + s * ry, -s * rx + c * ry
        if dx <= 0.0 or dx > look_ahead or abs(dy) > LANE_BAND:
            continue
        gap = dx - 0.5 * (ego.length + a.length)
        v_along = a.speed * math.cos(a.heading - ego.heading)
        if best is None or gap < best[0]:
            best = (gap, v_along)
    return best


class IDMDriver:
    """IDM + lane keeping, as a policy over Frames: `act(frame)` returns the normalised action."""

    name = "idm"

    def __init__(self, spec: ScenarioSpec, params: IDMParams = IDMParams()):
        self.spec = spec
        self.params = params

    def control(self, frame: Frame) -> Control:
        p, ego = self.params, frame.ego
        v0 = p.desired_speed if p.desired_speed is not None else self.spec.v_max
        lead = leader(frame, p.look_ahead)
        candidates = [] if lead is None else [(lead[0], ego.speed - lead[1])]
        light = frame.next_light()
        if light is not None and light.state in ("r", "y"):
            stop_gap = light.distance - 0.5 * ego.length
            braking_needed = ego.speed**2 / (2.0 * max(stop_gap, 0.1))
            if light.state == "r" or braking_needed <= p.comfortable_decel:
                candidates.append((max(stop_gap, 0.0), ego.speed))
        if candidates:
            gap, dv = min(candidates)
            acc = idm_acceleration(ego.speed, v0, gap, dv, p)
        else:
            acc = idm_acceleration(ego.speed, v0, None, 0.0, p)
        acc = float(np.clip(acc, -self.spec.a_max, self.spec.a_max))
        return Control(accel=acc, lane_change=0)

    def act(self, frame: Frame, obs: np.ndarray | None = None) -> np.ndarray:
        return control_to_action(self.control(frame), self.spec)
