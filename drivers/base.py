"""What every action source (human device or agent) gives the session, and the pieces they share.

A driver turns a device or a policy into a normalised action in the scenario's action space [-1, 1]^act_dim
(``gtr2l.scenarios.env.action_to_control`` maps it to physical units), so humans and agents are scored the
same way. Human drivers produce a fresh action every simulation step; agent-type drivers decide once per
decision interval and hold the action in between (``DecisionHold``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

LANE_ACTION = 0.67  # the value of the action's L dimension that requests a lane change (|a1| > 1/3)
SIM_DT = 0.1  # simulation step assumed before a driver has seen two frames
TIME_EPS = 1e-3  # seconds: simulation clocks sum 0.1 s steps in floating point (0.49999...)


@dataclass
class DriverOutput:
    """One step's action plus the raw device input behind it (for the recorder's /input channel)."""

    action: np.ndarray
    raw: dict[str, Any] = field(default_factory=dict)


@dataclass
class DriverStatus:
    """Whether the driver can drive right now; when not, `message` says what to do (shown on screen)."""

    ok: bool = True
    message: str = ""


class Driver(Protocol):
    name: str  # "keyboard" | "wheel" | "can" | "agent" | "idm"
    human: bool

    def reset(self, spec: ScenarioSpec) -> None: ...

    def handle_event(self, event) -> None: ...

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput: ...

    def status(self) -> DriverStatus: ...

    def close(self) -> None: ...


def make_action(spec: ScenarioSpec, accel: float, lane: int) -> np.ndarray:
    """A normalised action from a pedal value in [-1, 1] and a lane request (-1 right, 0 keep, +1 left)."""
    acc = float(np.clip(accel, -1.0, 1.0))
    if spec.lane_change:
        return np.array([acc, LANE_ACTION * int(lane)], dtype=np.float32)
    return np.array([acc], dtype=np.float32)


class LaneRequest:
    """A lane-change request that stays asserted for one decision interval, as an agent's held action would.

    A single-step request could be missed by a backend that only samples the lane command now and then;
    holding it for `spec.decision_interval` gives a human's key press or wheel flick the same effect as an
    agent's lane-change action.
    """

    def __init__(self) -> None:
        self.direction = 0
        self._until = -1.0
        self._pending = 0

    def request(self, direction: int) -> None:
        self._pending = int(np.sign(direction))

    def value(self, now: float, hold: float) -> int:
        if self._pending:
            self.direction, self._until, self._pending = self._pending, now + hold, 0
        if self.direction and now >= self._until - TIME_EPS:
            self.direction = 0
        return self.direction


class DecisionHold:
    """Re-decide only once per decision interval (agents were trained that way) and hold the action between."""

    def __init__(self) -> None:
        self.action: np.ndarray | None = None
        self._next = 0.0

    def reset(self) -> None:
        self.action, self._next = None, 0.0

    def due(self, now: float) -> bool:
        return self.action is None or now >= self._next - TIME_EPS

    def hold(self, action: np.ndarray, now: float, interval: float) -> np.ndarray:
        self.action = np.asarray(action, dtype=np.float32).reshape(-1)
        self._next = now + interval
        return self.action


class StepClock:
    """Seconds between the frames a human driver sees (simulation time, so pausing does not jump the pedal)."""

    def __init__(self) -> None:
        self._last: float | None = None

    def reset(self) -> None:
        self._last = None

    def dt(self, now: float) -> float:
        last, self._last = self._last, now
        if last is None or now <= last:
            return SIM_DT
        return min(now - last, 0.5)


class SteeringLaneTrigger:
    """Lane-change requests from a steering angle, with hysteresis.

    Steering past `threshold` (normalised, +1 = full left) fires one request towards that side; the wheel
    must come back within `release` before another fires, so holding the wheel over does not chain lane
    changes and sensor noise around the threshold does not flicker.
    """

    def __init__(self, threshold: float, release: float) -> None:
        self.threshold, self.release = threshold, release
        self.armed = True

    def update(self, steer: float) -> int:
        if abs(steer) <= self.release:
            self.armed = True
        if self.armed and abs(steer) >= self.threshold:
            self.armed = False
            return 1 if steer > 0 else -1
        return 0
