"""CAN wheel rig over python-can's virtual bus, through the shipped example DBC."""

import can
import cantools
import numpy as np
import pytest
from fake_backend import fake_spec

from drivers import make_driver
from drivers.can_wheel import DEFAULT_DBC, CanWheelDriver
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import EgoState, Frame


class Clock:
    def __init__(self):
        self.t = 1000.0

    def __call__(self):
        return self.t


@pytest.fixture
def rig(request):
    """(driver, send(name, signals), raw_send(id, data), clock) on a fresh virtual channel."""
    channel = f"test-{request.node.name}"
    rig_bus = can.Bus(interface="virtual", channel=channel)
    lab_bus = can.Bus(interface="virtual", channel=channel)
    db = cantools.database.load_file(str(DEFAULT_DBC))
    clock = Clock()
    driver = make_driver("can", fake_spec(lane_change=True), bus=lab_bus, clock=clock)

    def send(name, **signals):
        m = db.get_message_by_name(name)
        rig_bus.send(can.Message(arbitration_id=m.frame_id, data=m.encode(signals), is_extended_id=False))

    def raw_send(arbitration_id, data, **flags):
        rig_bus.send(can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, **flags))

    yield driver, send, raw_send, clock
    rig_bus.shutdown()
    lab_bus.shutdown()


def frame(t):
    return Frame(time=t, step=int(round(t * 10)), ego=EgoState(0.0, 0.0, 5.0, 0.0, 0.0))


def test_round_trip_steering_and_pedals_to_action(rig):
    driver, send, _, clock = rig
    assert isinstance(driver, CanWheelDriver)
    assert not driver.status().ok  # nothing received yet: waiting
    send("WheelSteering", SteeringAngle=0.0, SteeringRate=0)
    send("WheelPedals", Throttle=60.0, Brake=10.0)
    assert driver.status().ok
    out = driver.act(frame(0.0), np.zeros(27))
    assert out.action[0] == pytest.approx(0.5, abs=1e-6)  # 0.60 - 0.10
    assert out.action[1] == 0.0
    assert out.raw["throttle"] == pytest.approx(0.6) and out.raw["brake"] == pytest.approx(0.1)
    send("WheelSteering", SteeringAngle=35.5, SteeringRate=120)  # turned left past 20 deg
    send("WheelPedals", Throttle=0.0, Brake=80.0)
    out = driver.act(frame(0.1), np.zeros(27))
    assert out.raw["steering_deg"] == pytest.approx(35.5)
    assert out.action[0] == pytest.approx(-0.8) and out.action[1] > 1 / 3  # brake, lane change left
    assert driver.received == 4 and driver.malformed == 0


def test_malformed_frames_are_counted_and_ignored(rig):
    driver, send, raw_send, clock = rig
    send("WheelSteering", SteeringAngle=-12.3, SteeringRate=0)
    send("WheelPedals", Throttle=25.0, Brake=0.0)
    driver.poll()
    raw_send(0x100, b"\x01")  # steering id, too short
    raw_send(0x101, bytes([0xFF, 0x03, 0, 0]))  # throttle 102.3 % > DBC maximum
    raw_send(0x101, b"", is_error_frame=True)  # a bus error frame
    raw_send(0x7FF, b"\x00" * 8)  # somebody else's frame on a shared bus: not the rig's, not malformed
    out = driver.act(frame(0.0), np.zeros(27))
    assert driver.malformed == 3 and driver.other == 1
    assert out.raw["steering_deg"] == pytest.approx(-12.3)  # the good values stand
    assert out.action[0] == pytest.approx(0.25)
    assert out.raw["malformed"] == 3
    assert driver.status().ok


def test_silence_over_200ms_is_not_ok_and_recovers(rig):
    driver, send, _, clock = rig
    send("WheelSteering", SteeringAngle=0.0, SteeringRate=0)
    send("WheelPedals", Throttle=0.0, Brake=0.0)
    assert driver.status().ok
    clock.t += 0.15
    assert driver.status().ok
    clock.t += 0.10  # 250 ms since the last frame
    status = driver.status()
    assert not status.ok and "silent" in status.message and "keyboard" in status.message
    send("WheelSteering", SteeringAngle=0.0, SteeringRate=0)  # steering back, pedals still silent
    status = driver.status()
    assert not status.ok and "WheelPedals" in status.message
    send("WheelPedals", Throttle=10.0, Brake=0.0)
    assert driver.status().ok


def test_bad_dbc_and_bus_are_user_errors(tmp_path):
    bad = tmp_path / "bad.dbc"
    bad.write_text("this is not a dbc")
    with can.Bus(interface="virtual", channel="bad-dbc") as bus:
        with pytest.raises(UserError, match="could not be parsed"):
            CanWheelDriver(fake_spec(), bus=bus, dbc=bad)
        with pytest.raises(UserError, match="not found"):
            CanWheelDriver(fake_spec(), bus=bus, dbc=tmp_path / "none.dbc")
        with pytest.raises(UserError, match="no message"):
            CanWheelDriver(fake_spec(), bus=bus, steering_message="Nope")
    with pytest.raises(UserError, match="cannot open CAN bus"):
        CanWheelDriver(fake_spec(), interface="socketcan", channel="gtr2l-no-such-can9")
