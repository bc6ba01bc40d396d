"""USB wheel: calibration file load/validate, axis mapping, unplug/replug through injected pygame device events."""

import dataclasses

import numpy as np
import pygame
import pytest
from fake_backend import fake_spec

from drivers import make_driver
from drivers.calibration import (
    DEFAULT_CALIBRATION,
    AxisCalibration,
    WheelCalibration,
    load_calibration,
    save_calibration,
)
from drivers.wheel import UNPLUGGED, WheelDriver
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import EgoState, Frame


class FakeJoystick:
    """Stands in for pygame.joystick.Joystick (there is no device on a test machine)."""

    axes = {}  # device index -> list of raw axis values
    names = {}

    def __init__(self, index):
        self.index = index

    def get_instance_id(self):
        return 100 + self.index

    def get_name(self):
        return FakeJoystick.names.get(self.index, "Fake Racing Wheel")

    def get_numaxes(self):
        return len(FakeJoystick.axes[self.index])

    def get_axis(self, i):
        return FakeJoystick.axes[self.index][i]


@pytest.fixture
def joysticks(monkeypatch):
    FakeJoystick.axes = {0: [0.0, 0.0, 1.0, 1.0]}  # steering centred, pedals at rest (+1)
    FakeJoystick.names = {}
    monkeypatch.setattr(pygame.joystick, "init", lambda: None)
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: len(FakeJoystick.axes))
    monkeypatch.setattr(pygame.joystick, "Joystick", FakeJoystick)
    return FakeJoystick.axes


def frame(t):
    return Frame(time=t, step=int(round(t * 10)), ego=EgoState(0.0, 0.0, 5.0, 0.0, 0.0))


def test_default_calibration_loads_and_maps_axes():
    cal = load_calibration(DEFAULT_CALIBRATION)
    assert cal.steering.axis == 0 and cal.steering.invert
    assert cal.throttle.pedal(1.0) == 0.0 and cal.throttle.pedal(-1.0) == pytest.approx(1.0)
    assert cal.steering.centred(-1.0) == pytest.approx(1.0)  # raw -1 is left -> +1
    assert cal.steering.centred(0.02) == 0.0  # inside the dead zone
    # dead zone 0.05 rescales: half travel of an un-inverted axis -> (0.5 - 0.05) / 0.95
    assert AxisCalibration(axis=1).pedal(0.0) == pytest.approx(0.45 / 0.95)


def test_calibration_round_trip(tmp_path):
    cal = WheelCalibration(name="G29")
    path = save_calibration(cal, tmp_path / "w.toml")
    assert load_calibration(path) == cal


@pytest.mark.parametrize(
    "text, words",
    [
        ("not = [toml", "not valid TOML"),
        ("[steering]\naxis = 0\n[throttle]\naxis = 1\n", "[brake] is missing"),
        ("[steering]\naxis = 0\ndead_zone = 0.7\n[throttle]\naxis = 1\n[brake]\naxis = 2\n", "dead_zone"),
        (
            "[steering]\naxis = 0\nlane_change_release = 0.5\nlane_change_threshold = 0.4\n[throttle]\naxis = 1\n"
            "[brake]\naxis = 2\n",
            "lane_change_release < lane_change_threshold",
        ),
        ('[steering]\naxis = "zero"\n[throttle]\naxis = 1\n[brake]\naxis = 2\n', "must be an integer"),
        ("[steering]\naxis = 0\n[throttle]\naxis = 0\n[brake]\naxis = 2\n", "different axes"),
        ("[steering]\naxis = 0\nrawmin = 1\n[throttle]\naxis = 1\n[brake]\naxis = 2\n", "unknown key"),
        (
            "[steering]\naxis = 0\nraw_min = 1.0\nraw_max = -1.0\n[throttle]\naxis = 1\n[brake]\naxis = 2\n",
            "raw_min < raw_max",
        ),
    ],
)
def test_bad_calibration_file_is_a_user_error(tmp_path, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(UserError, match="calibration") as err:
        load_calibration(path)
    assert words in str(err.value)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(UserError, match="calibrate-wheel"):
        load_calibration(tmp_path / "nope.toml")


def test_no_wheel_is_a_user_error(monkeypatch):
    monkeypatch.setattr(pygame.joystick, "init", lambda: None)
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 0)
    with pytest.raises(UserError, match="no steering wheel"):
        make_driver("wheel", fake_spec())


def test_wheel_pedals_and_lane_change_hysteresis(joysticks):
    spec = fake_spec(lane_change=True)
    wheel = WheelDriver(spec)
    assert wheel.status().ok
    joysticks[0][2] = -1.0  # throttle floored
    out = wheel.act(frame(0.0), np.zeros(27))
    assert out.action[0] == pytest.approx(1.0) and out.action[1] == 0.0
    joysticks[0][2], joysticks[0][3] = 1.0, 0.0  # brake half way
    assert wheel.act(frame(0.1), np.zeros(27)).action[0] == pytest.approx(-0.45 / 0.95)
    joysticks[0][0] = -0.6  # steer left past the threshold: one lane change left
    lanes = [wheel.act(frame(0.2 + 0.1 * i), np.zeros(27)).action[1] for i in range(10)]
    assert lanes[0] > 1 / 3 and lanes[-1] == 0.0  # held one decision interval, then not re-fired
    joysticks[0][0] = -0.3  # back between release and threshold: still not re-armed
    wheel.act(frame(1.5), np.zeros(27))
    joysticks[0][0] = -0.6
    assert wheel.act(frame(1.6), np.zeros(27)).action[1] == 0.0
    joysticks[0][0] = 0.0  # back to centre re-arms; steering right fires right
    wheel.act(frame(1.7), np.zeros(27))
    joysticks[0][0] = 0.9
    assert wheel.act(frame(1.8), np.zeros(27)).action[1] < -1 / 3


def test_unplug_and_replug(joysticks):
    wheel = WheelDriver(fake_spec())
    instance = wheel.joystick.get_instance_id()
    wheel.handle_event(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=instance + 5))  # another device
    assert wheel.status().ok
    wheel.handle_event(pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=instance))
    status = wheel.status()
    assert not status.ok and status.message == UNPLUGGED
    assert wheel.act(frame(0.0), np.zeros(27)).action[0] == 0.0  # coasts if asked anyway
    wheel.handle_event(pygame.event.Event(pygame.JOYDEVICEADDED, device_index=0))
    assert wheel.status().ok
    joysticks[0][2] = -1.0
    assert wheel.act(frame(0.1), np.zeros(27)).action[0] == pytest.approx(1.0)


def test_wheel_with_too_few_axes_says_recalibrate(joysticks):
    joysticks[0] = [0.0, 0.0]
    with pytest.raises(UserError, match="has 2 axes.*calibrate-wheel"):
        WheelDriver(fake_spec())


def test_calibration_name_selects_the_device(joysticks):
    joysticks[1] = [0.0, 0.0, 1.0, 1.0]
    FakeJoystick.names = {0: "Gamepad", 1: "Logitech G29"}
    cal = dataclasses.replace(load_calibration(DEFAULT_CALIBRATION), name="g29")
    wheel = WheelDriver(fake_spec(), calibration=cal)
    assert wheel.joystick.index == 1
