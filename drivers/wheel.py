"""USB steering wheel and pedals through pygame's joystick API, read through a calibration file.

Steering maps to lane-change requests (past a threshold, with hysteresis), throttle minus brake to the
acceleration. Unplugging the wheel (pygame.JOYDEVICEREMOVED) makes `status()` not ok with a message telling
the person what to do; plugging it back in (JOYDEVICEADDED) resumes. The session forwards pygame events
to `handle_event`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygame

from drivers.base import DriverOutput, DriverStatus, LaneRequest, SteeringLaneTrigger, make_action
from drivers.calibration import DEFAULT_CALIBRATION, WheelCalibration, load_calibration
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

UNPLUGGED = "Steering wheel unplugged - plug it back in or press K for keyboard"


def joystick_names() -> list[str]:
    pygame.joystick.init()
    return [pygame.joystick.Joystick(i).get_name() for i in range(pygame.joystick.get_count())]


class WheelDriver:
    name = "wheel"
    human = True

    def __init__(
        self,
        spec: ScenarioSpec,
        calibration: WheelCalibration | str | Path | None = None,
        joystick_index: int | None = None,
    ) -> None:
        if calibration is None:
            calibration = DEFAULT_CALIBRATION
        self.calibration = calibration if isinstance(calibration, WheelCalibration) else load_calibration(calibration)
        self.spec = spec
        self.lane = LaneRequest()
        self.trigger = self._trigger()
        self.joystick: pygame.joystick.JoystickType | None = None
        self.problem = ""
        pygame.joystick.init()
        count = pygame.joystick.get_count()
        indices = [joystick_index] if joystick_index is not None else list(range(count))
        for i in indices:
            if 0 <= i < count and self._open(i):
                break
        if self.joystick is None and self.problem:
            raise UserError(self.problem)
        if self.joystick is None:
            names = joystick_names()
            found = f"found: {', '.join(map(repr, names))}" if names else "no joystick is connected"
            want = f" matching {self.calibration.name!r}" if self.calibration.name else ""
            raise UserError(f"no steering wheel{want} ({found}); plug it in, or choose --driver keyboard")

    def _trigger(self) -> SteeringLaneTrigger:
        s = self.calibration.steering
        return SteeringLaneTrigger(s.lane_change_threshold, s.lane_change_release)

    def _open(self, index: int) -> bool:
        """Open joystick `index` if it is the calibrated wheel and has the calibrated axes."""
        joystick = pygame.joystick.Joystick(index)
        if self.calibration.name and self.calibration.name.lower() not in joystick.get_name().lower():
            return False
        need = max(a.axis for a in self.calibration.axes().values()) + 1
        if joystick.get_numaxes() < need:
            self.problem = (
                f"'{joystick.get_name()}' has {joystick.get_numaxes()} axes but the calibration uses "
                f"axis {need - 1} - run `main.py calibrate-wheel` for this wheel"
            )
            return False
        self.joystick, self.problem = joystick, ""
        return True

    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.lane = LaneRequest()
        self.trigger = self._trigger()

    def handle_event(self, event) -> None:
        if event.type == pygame.JOYDEVICEADDED and self.joystick is None:
            self._open(event.device_index)
        elif event.type == pygame.JOYDEVICEREMOVED and self.joystick is not None:
            if event.instance_id == self.joystick.get_instance_id():
                self.joystick = None

    def read(self) -> dict[str, float]:
        """The calibrated controls now: steering in [-1, 1] (+1 left), throttle and brake in [0, 1]."""
        cal, js = self.calibration, self.joystick
        assert js is not None, "no wheel connected (act() checks first)"
        return {
            "steering": cal.steering.centred(js.get_axis(cal.steering.axis)),
            "throttle": cal.throttle.pedal(js.get_axis(cal.throttle.axis)),
            "brake": cal.brake.pedal(js.get_axis(cal.brake.axis)),
        }

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        if self.joystick is None:  # the session pauses on status(); coast if it asks anyway
            return DriverOutput(make_action(self.spec, 0.0, 0), {"connected": False})
        js = self.joystick
        raw = {"connected": True, "axes": [js.get_axis(i) for i in range(js.get_numaxes())]}
        controls = self.read()
        raw.update(controls)
        fired = self.trigger.update(controls["steering"])
        if fired and self.spec.lane_change:
            self.lane.request(fired)
        lane = self.lane.value(frame.time, self.spec.decision_interval) if self.spec.lane_change else 0
        return DriverOutput(make_action(self.spec, controls["throttle"] - controls["brake"], lane), raw)

    def status(self) -> DriverStatus:
        if self.joystick is None:
            return DriverStatus(False, self.problem or UNPLUGGED)
        return DriverStatus(True, "")

    def close(self) -> None:
        self.joystick = None
