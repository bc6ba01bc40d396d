"""Keyboard driving: arrows or WASD, with the throttle/brake smoothed like a pedal.

Up/W accelerates and Down/S brakes; the pedal value ramps towards full travel while the key is held and
springs back when released, so tapping a key gives a gentle push rather than a full-scale step (a human on a
keyboard would otherwise only ever drive at +-a_max). Left/A and Right/D request a lane change (scenarios
with L); a request is held for one decision interval. The driver tracks key state from the events the
session forwards, so injected events drive it exactly like a real keyboard.
"""

from __future__ import annotations

import numpy as np
import pygame

from drivers.base import DriverOutput, DriverStatus, LaneRequest, StepClock, make_action
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

THROTTLE_KEYS = (pygame.K_UP, pygame.K_w)
BRAKE_KEYS = (pygame.K_DOWN, pygame.K_s)
LEFT_KEYS = (pygame.K_LEFT, pygame.K_a)
RIGHT_KEYS = (pygame.K_RIGHT, pygame.K_d)


class PedalFilter:
    """Rate-limited pedal: moves towards its target at `apply_rate` (pressing) or `release_rate` (letting go)."""

    def __init__(self, apply_rate: float = 2.0, release_rate: float = 4.0) -> None:
        self.apply_rate = apply_rate  # full travel per second while a key is held (0 -> 1 in 0.5 s)
        self.release_rate = release_rate  # return per second towards 0 / the opposite pedal
        self.value = 0.0

    def update(self, target: float, dt: float) -> float:
        pressing = abs(target) > abs(self.value) and target * self.value >= 0.0
        rate = self.apply_rate if pressing else self.release_rate
        step = rate * dt
        self.value += float(np.clip(target - self.value, -step, step))
        return self.value


class KeyboardDriver:
    name = "keyboard"
    human = True

    def __init__(self, spec: ScenarioSpec, apply_rate: float = 2.0, release_rate: float = 4.0) -> None:
        self.spec = spec
        self.pedal = PedalFilter(apply_rate, release_rate)
        self.held: set[int] = set()
        self.lane = LaneRequest()
        self.clock = StepClock()

    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.pedal.value = 0.0
        self.lane = LaneRequest()
        self.clock.reset()

    def handle_event(self, event) -> None:
        if event.type == pygame.KEYDOWN:
            self.held.add(event.key)
            if event.key in LEFT_KEYS:
                self.lane.request(+1)
            elif event.key in RIGHT_KEYS:
                self.lane.request(-1)
        elif event.type == pygame.KEYUP:
            self.held.discard(event.key)
        elif event.type == pygame.WINDOWFOCUSLOST:
            self.held.clear()  # a key released while unfocused would otherwise stay "held"

    def target(self) -> float:
        throttle = any(k in self.held for k in THROTTLE_KEYS)
        brake = any(k in self.held for k in BRAKE_KEYS)
        return float(throttle) - float(brake)

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        value = self.pedal.update(self.target(), self.clock.dt(frame.time))
        lane = self.lane.value(frame.time, self.spec.decision_interval) if self.spec.lane_change else 0
        raw = {"keys": sorted(pygame.key.name(k) for k in self.held), "pedal": value, "lane_request": lane}
        return DriverOutput(make_action(self.spec, value, lane), raw)

    def status(self) -> DriverStatus:
        return DriverStatus(True, "")

    def close(self) -> None:
        pass
