"""`main.py calibrate-wheel`: write a calibration file for a USB steering wheel by watching its controls move.

It asks for five poses in turn (at rest, wheel full left, full right, throttle floored, brake floored),
reads every joystick axis in each, and works out which axis is which, its travel and its direction. Wheels
that put throttle and brake on one shared axis are not supported (most offer a "separate pedals" mode).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable, Sequence

from drivers.calibration import AxisCalibration, SteeringCalibration, WheelCalibration, save_calibration
from gtr2l.errors import UserError

MIN_TRAVEL = 0.2  # raw change an axis must show to count as the control being moved

STAGES = (
    ("rest", "Centre the wheel and take your feet off the pedals"),
    ("left", "Turn the wheel fully LEFT and hold it"),
    ("right", "Turn the wheel fully RIGHT and hold it"),
    ("throttle", "Centre the wheel and press the THROTTLE pedal all the way down"),
    ("brake", "Release the throttle and press the BRAKE pedal all the way down"),
)


def add_arguments(parser) -> None:
    parser.add_argument("--output", type=Path, default=Path("wheel.toml"), help="calibration file to write")
    parser.add_argument("--joystick", type=int, default=0, help="joystick index (see the list printed on start)")
    parser.add_argument("--settle", type=float, default=2.0, help="seconds to get into each pose before reading")
    parser.add_argument("--window", type=float, default=1.0, help="seconds each pose is read for (averaged)")


def _moved_axis(before: Sequence[float], after: Sequence[float], exclude: set[int], what: str) -> int:
    changes = [(abs(a - b), i) for i, (b, a) in enumerate(zip(before, after)) if i not in exclude]
    if not changes or max(changes)[0] < MIN_TRAVEL:
        raise UserError(
            f"no joystick axis moved when you {what}; rerun calibrate-wheel (is the wheel in a mode "
            "with separate pedal axes?)"
        )
    return max(changes)[1]


def _travel(a: float, b: float) -> tuple[float, float]:
    return min(a, b), max(a, b)


def derive_calibration(poses: dict[str, Sequence[float]], name: str = "") -> WheelCalibration:
    """Which axis is steering / throttle / brake, with travel and direction, from the five poses' axis values."""
    rest, left, right = poses["rest"], poses["left"], poses["right"]
    steer = _moved_axis(left, right, set(), "turned the wheel from left to right")
    s_min, s_max = _travel(left[steer], right[steer])
    steering = SteeringCalibration(
        axis=steer, raw_min=s_min, raw_max=s_max, invert=bool(left[steer] < right[steer])
    )  # +1 must be left
    pedals: dict[str, AxisCalibration] = {}
    for pedal, what in (("throttle", "pressed the throttle"), ("brake", "pressed the brake")):
        taken = {steer} | {p.axis for p in pedals.values()}
        axis = _moved_axis(rest, poses[pedal], taken, what)
        lo, hi = _travel(rest[axis], poses[pedal][axis])
        pedals[pedal] = AxisCalibration(axis=axis, raw_min=lo, raw_max=hi, invert=bool(poses[pedal][axis] < rest[axis]))
    return WheelCalibration(steering=steering, throttle=pedals["throttle"], brake=pedals["brake"], name=name)


def calibrate(sample: Callable[[str, str], list[float]], name: str = "") -> WheelCalibration:
    """Run the five stages; `sample(stage, instruction)` returns the mean of every axis in that pose."""
    return derive_calibration({stage: sample(stage, text) for stage, text in STAGES}, name)


def joystick_sampler(joystick, settle: float, window: float, out=print) -> Callable[[str, str], list[float]]:
    import pygame

    def sample(stage: str, instruction: str) -> list[float]:
        out(f"{instruction} ...")
        end_settle = time.monotonic() + settle
        while time.monotonic() < end_settle:
            pygame.event.pump()
            time.sleep(0.02)
        sums, n = [0.0] * joystick.get_numaxes(), 0
        end = time.monotonic() + window
        while True:
            pygame.event.pump()
            for i in range(len(sums)):
                sums[i] += joystick.get_axis(i)
            n += 1
            if time.monotonic() >= end:
                break
            time.sleep(0.01)
        values = [s / n for s in sums]
        out("  axes: " + "  ".join(f"{i}:{v:+.2f}" for i, v in enumerate(values)))
        return values

    return sample


def run(args) -> int:
    import pygame

    try:
        pygame.display.init()  # the event pump needs it; no window is opened
    except pygame.error:  # no video device (a headless box): joysticks work without one
        import os

        os.environ["SDL_VIDEODRIVER"] = "offscreen"
        pygame.display.init()
    pygame.joystick.init()
    count = pygame.joystick.get_count()
    if count == 0:
        raise UserError("no joystick is connected; plug in the steering wheel and rerun calibrate-wheel")
    names = [pygame.joystick.Joystick(i).get_name() for i in range(count)]
    for i, n in enumerate(names):
        print(f"  [{i}] {n}")
    if not 0 <= args.joystick < count:
        raise UserError(f"--joystick {args.joystick} does not exist; choose 0..{count - 1} from the list above")
    joystick = pygame.joystick.Joystick(args.joystick)
    print(
        f"Calibrating '{names[args.joystick]}' ({joystick.get_numaxes()} axes). Follow each instruction; "
        f"each pose is read after {args.settle:g} s."
    )
    cal = calibrate(joystick_sampler(joystick, args.settle, args.window), name=names[args.joystick])
    path = save_calibration(cal, args.output)
    print(f"steering axis {cal.steering.axis}, throttle axis {cal.throttle.axis}, brake axis {cal.brake.axis}")
    print(f"wrote {path}; drive with it: python main.py --driver wheel --calibration {path}")
    return 0
