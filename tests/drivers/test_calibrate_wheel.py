"""calibrate-wheel: axis identification from the five poses, the file it writes, and the no-device error."""

import pygame
import pytest

import main
from drivers import calibrate
from drivers.calibration import load_calibration
from gtr2l.errors import UserError

# A wheel whose steering (axis 1) reads +1 at full left, throttle on axis 3 resting at +1, brake on axis 0 at -1.
POSES = {
    "rest": [-1.0, 0.0, 0.01, 1.0],
    "left": [-1.0, 0.98, 0.0, 1.0],
    "right": [-1.0, -0.97, 0.02, 1.0],
    "throttle": [-1.0, 0.0, 0.0, -0.99],
    "brake": [0.95, 0.0, 0.0, 1.0],
}


def test_derive_identifies_axes_and_directions(tmp_path):
    cal = calibrate.calibrate(lambda stage, text: POSES[stage], name="Test Wheel")
    assert (cal.steering.axis, cal.throttle.axis, cal.brake.axis) == (1, 3, 0)
    assert cal.steering.centred(0.98) == pytest.approx(1.0)  # full left reads +1
    assert cal.steering.centred(-0.97) == pytest.approx(-1.0)
    assert cal.throttle.invert and cal.throttle.pedal(1.0) == 0.0 and cal.throttle.pedal(-0.99) == pytest.approx(1.0)
    assert not cal.brake.invert and cal.brake.pedal(-1.0) == 0.0 and cal.brake.pedal(0.95) == pytest.approx(1.0)
    path = tmp_path / "wheel.toml"
    from drivers.calibration import save_calibration

    assert load_calibration(save_calibration(cal, path)) == cal


def test_a_control_that_did_not_move_is_a_user_error():
    poses = dict(POSES, brake=POSES["rest"])
    with pytest.raises(UserError, match="pressed the brake"):
        calibrate.derive_calibration(poses)


def test_command_without_a_joystick_exits_2(monkeypatch, capsys):
    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 0)
    assert main.main(["calibrate-wheel", "--output", "unused.toml"]) == 2
    assert "no joystick is connected" in capsys.readouterr().err


def test_command_writes_the_file(monkeypatch, tmp_path):
    stage_of = iter(s for s, _ in calibrate.STAGES)

    class Stick:
        def __init__(self, index):
            pass

        def get_name(self):
            return "Fake Wheel"

        def get_numaxes(self):
            return 4

        def get_axis(self, i):
            return POSES[current[0]][i]

    current = [None]

    real_sampler = calibrate.joystick_sampler

    def sampler(joystick, settle, window, out=print):
        inner = real_sampler(joystick, settle, window, out)

        def sample(stage, text):
            current[0] = next(stage_of)
            return inner(stage, text)

        return sample

    monkeypatch.setattr(pygame.joystick, "get_count", lambda: 1)
    monkeypatch.setattr(pygame.joystick, "Joystick", Stick)
    monkeypatch.setattr(calibrate, "joystick_sampler", sampler)
    out = tmp_path / "w.toml"
    assert main.main(["calibrate-wheel", "--output", str(out), "--settle", "0", "--window", "0"]) == 0
    cal = load_calibration(out)
    assert cal.name == "Fake Wheel" and cal.steering.axis == 1
