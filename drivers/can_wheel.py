"""A CAN-bus wheel rig through python-can, decoded with a DBC file via cantools.

The rig sends a steering frame and a pedal frame (see the example `drivers/wheel_rig.dbc`, 100 Hz each).
Every call drains what the bus has received and keeps the newest decoded values. A frame that cannot be
decoded (wrong length, a value outside its DBC range, an error frame) is counted in `malformed` and
ignored; frames of other ids are other traffic on a shared bus and are counted in `other`. If either of
the rig's messages has not arrived for `timeout` seconds (200 ms by default) `status()` is not ok with a
message naming the silent message; it recovers on the next good frame.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Callable

import can
import cantools
import numpy as np

from drivers.base import DriverOutput, DriverStatus, LaneRequest, SteeringLaneTrigger, make_action
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

DEFAULT_DBC = Path(__file__).with_name("wheel_rig.dbc")


class CanWheelDriver:
    name = "can"
    human = True

    def __init__(
        self,
        spec: ScenarioSpec,
        bus: can.BusABC | None = None,
        dbc: str | Path = DEFAULT_DBC,
        interface: str = "socketcan",
        channel: str = "can0",
        bitrate: int | None = None,
        timeout: float = 0.2,
        steering_message: str = "WheelSteering",
        pedal_message: str = "WheelPedals",
        steering_signal: str = "SteeringAngle",
        throttle_signal: str = "Throttle",
        brake_signal: str = "Brake",
        lane_change_deg: float = 20.0,
        lane_change_release_deg: float = 10.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.spec = spec
        self.db = _load_dbc(dbc)
        self.messages = {}
        for role, name in (("steering", steering_message), ("pedals", pedal_message)):
            try:
                self.messages[role] = self.db.get_message_by_name(name)
            except KeyError:
                names = ", ".join(m.name for m in self.db.messages)
                raise UserError(f"DBC {dbc} has no message {name!r} for the {role}; its messages: {names}") from None
        self.signals = {"steering": steering_signal, "throttle": throttle_signal, "brake": brake_signal}
        for key, role in (("steering", "steering"), ("throttle", "pedals"), ("brake", "pedals")):
            message = self.messages[role]
            if self.signals[key] not in [s.name for s in message.signals]:
                raise UserError(
                    f"DBC message {message.name} has no signal {self.signals[key]!r} for the {key}; "
                    f"its signals: {', '.join(s.name for s in message.signals)}"
                )
        self.by_id = {m.frame_id: role for role, m in self.messages.items()}
        self.where = f"{interface} {channel}" if bus is None else str(getattr(bus, "channel_info", "bus"))
        self.bus = bus if bus is not None else _open_bus(interface, channel, bitrate)
        self.owns_bus = bus is None
        self.timeout = timeout
        self.lane_change_deg = lane_change_deg
        self.clock = clock
        self.trigger = SteeringLaneTrigger(lane_change_deg, lane_change_release_deg)
        self.lane = LaneRequest()
        self.values = {"steering": 0.0, "throttle": 0.0, "brake": 0.0}
        self.last_seen: dict[str, float | None] = {"steering": None, "pedals": None}
        self.started = clock()
        self.received = 0
        self.malformed = 0
        self.other = 0

    # -- bus --------------------------------------------------------------------------------------------
    def poll(self) -> None:
        """Decode everything received since the last call; keep the newest values."""
        while True:
            msg = self.bus.recv(timeout=0.0)
            if msg is None:
                return
            self._take(msg)

    def _take(self, msg: can.Message) -> None:
        if msg.is_error_frame or msg.is_remote_frame:
            self.malformed += 1
            return
        role = self.by_id.get(msg.arbitration_id)
        if role is None:
            self.other += 1
            return
        message = self.messages[role]
        try:
            decoded = message.decode(bytes(msg.data), decode_choices=False)
        except (cantools.database.DecodeError, ValueError, KeyError):
            self.malformed += 1
            return
        assert isinstance(decoded, dict), "a message that is not a container decodes to a dict"
        numbers: dict[str, int | float] = {}
        for signal in message.signals:
            value = decoded.get(signal.name)
            lo, hi = signal.minimum, signal.maximum
            if (
                not isinstance(value, (int, float))
                or (lo is not None and value < lo)
                or (hi is not None and value > hi)
            ):
                self.malformed += 1
                return
            numbers[signal.name] = value
        if role == "steering":
            self.values["steering"] = float(numbers[self.signals["steering"]])
        else:
            self.values["throttle"] = float(numbers[self.signals["throttle"]]) / 100.0
            self.values["brake"] = float(numbers[self.signals["brake"]]) / 100.0
        self.last_seen[role] = self.clock()
        self.received += 1

    # -- Driver -----------------------------------------------------------------------------------------
    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.lane = LaneRequest()
        self.trigger.armed = True

    def handle_event(self, event) -> None:
        pass

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        self.poll()
        steer_deg = self.values["steering"]
        fired = self.trigger.update(steer_deg)
        if fired and self.spec.lane_change:
            self.lane.request(fired)
        lane = self.lane.value(frame.time, self.spec.decision_interval) if self.spec.lane_change else 0
        accel = self.values["throttle"] - self.values["brake"]
        raw = {
            "steering_deg": steer_deg,
            "throttle": self.values["throttle"],
            "brake": self.values["brake"],
            "received": self.received,
            "malformed": self.malformed,
            "other": self.other,
        }
        return DriverOutput(make_action(self.spec, accel, lane), raw)

    def status(self) -> DriverStatus:
        self.poll()
        now = self.clock()
        for role, seen in self.last_seen.items():
            name = self.messages[role].name
            if seen is None:
                if now - self.started > self.timeout:
                    return DriverStatus(
                        False,
                        f"CAN wheel rig: no {name} frame received on {self.where} - "
                        "switch the rig on and check the cable, or press K for keyboard",
                    )
                return DriverStatus(False, f"CAN wheel rig: waiting for {name} on {self.where}")
            if now - seen > self.timeout:
                return DriverStatus(
                    False,
                    f"CAN wheel rig silent: no {name} frame for {now - seen:.2f} s on "
                    f"{self.where} - check the rig's power and cable, or press K for keyboard",
                )
        return DriverStatus(True, "")

    def close(self) -> None:
        if self.owns_bus:
            self.bus.shutdown()


def _load_dbc(path: str | Path) -> cantools.database.can.Database:
    path = Path(path)
    if not path.is_file():
        raise UserError(f"DBC file {path} not found; pass --dbc with your rig's DBC (example: {DEFAULT_DBC})")
    try:
        db = cantools.database.load_file(str(path), database_format="dbc")
    except Exception as err:  # cantools raises several parser error types
        raise UserError(f"DBC file {path} could not be parsed ({err}); check it against {DEFAULT_DBC}") from None
    assert isinstance(db, cantools.database.can.Database), "a DBC file loads as a CAN database"
    return db


def _open_bus(interface: str, channel: str, bitrate: int | None) -> can.BusABC:
    kwargs: dict[str, Any] = {"interface": interface, "channel": channel}
    if bitrate:
        kwargs["bitrate"] = bitrate
    try:
        return can.Bus(**kwargs)
    except (can.CanError, OSError, ValueError, ImportError) as err:
        raise UserError(
            f"cannot open CAN bus {interface} {channel} ({err}); check the adapter is up "
            f"(e.g. `ip link set {channel} up type can bitrate 500000`) or choose --driver keyboard"
        ) from None
