"""The per-wheel calibration file (TOML): which joystick axis is steering / throttle / brake, and how to read it.

    name = "G29"              # part of the joystick's name this file is for ("" = any wheel)
    [steering]                # normalised steering: +1 = full left, -1 = full right
    axis = 0
    raw_min = -1.0            # raw axis values at the two ends of travel
    raw_max = 1.0
    invert = true             # true when the raw value grows towards the RIGHT (most wheels: left = -1)
    dead_zone = 0.05          # fraction of travel around the centre (steering) / rest (pedals) read as 0
    lane_change_threshold = 0.35   # |steering| beyond which a lane change is requested ...
    lane_change_release = 0.2      # ... and below which the wheel must return before the next (hysteresis)
    [throttle]                # normalised pedal: 0 = released, 1 = fully pressed
    axis = 2
    raw_min = -1.0
    raw_max = 1.0
    invert = true             # true when the raw value falls as the pedal is pressed
    dead_zone = 0.05
    [brake]
    axis = 3
    ...

`main.py calibrate-wheel` writes one by watching the controls move; `load_calibration` validates a file and
turns any mistake into a UserError that names the field and the fix.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import tomli_w

from gtr2l.errors import UserError

DEFAULT_CALIBRATION = Path(__file__).with_name("wheel_default.toml")


@dataclass(frozen=True)
class AxisCalibration:
    """How to read one joystick axis.

    The raw value is first mapped to u in [0, 1] over [raw_min, raw_max]. Steering: u = 1 is full LEFT
    unless `invert` (most wheels report left as -1, so their files say invert = true). Pedals: u = 1 is
    fully pressed unless `invert` (pedals that rest at +1).
    """

    axis: int
    raw_min: float = -1.0
    raw_max: float = 1.0
    invert: bool = False
    dead_zone: float = 0.05

    def unit(self, raw: float) -> float:
        u = (float(raw) - self.raw_min) / (self.raw_max - self.raw_min)
        u = min(max(u, 0.0), 1.0)
        return 1.0 - u if self.invert else u

    def pedal(self, raw: float) -> float:
        """0 released ... 1 fully pressed, with the dead zone at rest removed."""
        u = self.unit(raw)
        return 0.0 if u <= self.dead_zone else (u - self.dead_zone) / (1.0 - self.dead_zone)

    def centred(self, raw: float) -> float:
        """-1 ... 1 around the centre of travel, with the dead zone at the centre removed."""
        c = 2.0 * self.unit(raw) - 1.0
        if abs(c) <= self.dead_zone:
            return 0.0
        return (abs(c) - self.dead_zone) / (1.0 - self.dead_zone) * (1.0 if c > 0 else -1.0)


@dataclass(frozen=True)
class SteeringCalibration(AxisCalibration):
    lane_change_threshold: float = 0.35
    lane_change_release: float = 0.2


@dataclass(frozen=True)
class WheelCalibration:
    steering: SteeringCalibration = field(default_factory=lambda: SteeringCalibration(axis=0, invert=True))
    throttle: AxisCalibration = field(default_factory=lambda: AxisCalibration(axis=2, invert=True))
    brake: AxisCalibration = field(default_factory=lambda: AxisCalibration(axis=3, invert=True))
    name: str = ""  # part of the joystick name this file is for; "" = any

    def axes(self) -> dict[str, AxisCalibration]:
        return {"steering": self.steering, "throttle": self.throttle, "brake": self.brake}


def _axis_from_table(path: Path, section: str, table, cls):
    where = f"calibration file {path}: [{section}]"
    if not isinstance(table, dict):
        raise UserError(f"{where} is missing; add the section or rerun `main.py calibrate-wheel`")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(table) - set(known))
    if unknown:
        raise UserError(f"{where} has unknown key(s) {', '.join(unknown)}; valid keys: {', '.join(known)}")
    if "axis" not in table:
        raise UserError(f"{where} needs `axis = <joystick axis number>`; rerun `main.py calibrate-wheel`")
    values = {}
    for name, value in table.items():
        want = known[name].type
        if want == "int" and not (isinstance(value, int) and not isinstance(value, bool)):
            raise UserError(f"{where} {name} must be an integer, got {value!r}")
        if want == "bool" and not isinstance(value, bool):
            raise UserError(f"{where} {name} must be true or false, got {value!r}")
        if want == "float":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise UserError(f"{where} {name} must be a number, got {value!r}")
            value = float(value)
        values[name] = value
    axis = cls(**values)
    if axis.axis < 0:
        raise UserError(f"{where} axis must be >= 0, got {axis.axis}")
    if not axis.raw_min < axis.raw_max:
        raise UserError(
            f"{where} needs raw_min < raw_max (got {axis.raw_min} and {axis.raw_max}); "
            "use `invert = true` to flip an axis"
        )
    if not 0.0 <= axis.dead_zone < 0.5:
        raise UserError(f"{where} dead_zone must be in [0, 0.5), got {axis.dead_zone}")
    if isinstance(axis, SteeringCalibration) and not (
        axis.dead_zone <= axis.lane_change_release < axis.lane_change_threshold <= 1.0
    ):
        raise UserError(
            f"{where} needs dead_zone <= lane_change_release < lane_change_threshold <= 1 (got "
            f"{axis.dead_zone}, {axis.lane_change_release}, {axis.lane_change_threshold})"
        )
    return axis


def load_calibration(path: str | Path) -> WheelCalibration:
    """Read and validate a calibration file; every problem is a UserError naming the file and the fix."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"calibration file {path} not found; create it with `main.py calibrate-wheel --output {path}`")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise UserError(f"calibration file {path} is not valid TOML ({err}); fix it or rerun `main.py calibrate-wheel`")
    unknown = sorted(set(data) - {"name", "steering", "throttle", "brake"})
    if unknown:
        raise UserError(
            f"calibration file {path} has unknown key(s) {', '.join(unknown)}; "
            "valid: name, [steering], [throttle], [brake]"
        )
    name = data.get("name", "")
    if not isinstance(name, str):
        raise UserError(f"calibration file {path}: name must be a string, got {name!r}")
    cal = WheelCalibration(
        steering=_axis_from_table(path, "steering", data.get("steering"), SteeringCalibration),
        throttle=_axis_from_table(path, "throttle", data.get("throttle"), AxisCalibration),
        brake=_axis_from_table(path, "brake", data.get("brake"), AxisCalibration),
        name=name,
    )
    used = [a.axis for a in cal.axes().values()]
    if len(set(used)) != len(used):
        raise UserError(f"calibration file {path}: steering, throttle and brake must use different axes, got {used}")
    return cal


def save_calibration(cal: WheelCalibration, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {"name": cal.name, **{k: dataclasses.asdict(v) for k, v in cal.axes().items()}}
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path
