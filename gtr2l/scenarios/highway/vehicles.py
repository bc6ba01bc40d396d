"""The vehicles of Scenario 6, as subclasses of highway-env's kinematic-bicycle vehicles.

- `TrafficVehicle`: highway-env's IDM (longitudinal) + MOBIL (lane change) vehicle, with an id and a speed that
  never goes negative (highway-env lets a vehicle squeezed behind a stopped one reverse).
- `SuddenStopVehicle`: emergency (a): brakes hard to a standstill, stands for a while, then drives on (IDM).
- `CutInVehicle`: emergency (b): lines up just ahead of the ego in the next lane a little slower than the ego,
  steers abruptly into the ego's lane (ignoring the ego), brakes briefly, drives on.
- `EgoVehicle`: the controlled vehicle: acceleration within +-a_max, speed in [0, top_speed], and lane changes
  as requests that move a target lane, tracked by highway-env's steering controller (so one takes ~2 s).

An emergency replaces the chosen traffic vehicle by a scripted copy (highway-env's `create_from` idiom), so before
its emergency it is indistinguishable from the rest of the traffic.
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.road.road import LaneIndex, Road
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import ControlledVehicle
from highway_env.vehicle.kinematics import Vehicle

LANE_CHANGE_DONE = 0.3  # m: a lane change is over once the centre is this close to the target lane's centre


class TrafficVehicle(IDMVehicle):
    """A surrounding vehicle: IDM + MOBIL from highway-env, named `vid`, speed >= 0."""

    # highway-env's attributes (its classes are untyped)
    speed: float
    target_speed: float
    target_lane_index: LaneIndex

    def __init__(
        self,
        road: Road,
        position,
        heading: float = 0.0,
        speed: float = 0.0,
        target_lane_index: LaneIndex | None = None,
        target_speed: float | None = None,
        vid: str = "",
        timer: float | None = None,
    ):
        super().__init__(road, position, heading, speed, target_lane_index, target_speed, timer=timer)
        self.vid = vid

    @classmethod
    def create_from(cls, vehicle: "TrafficVehicle", **params) -> "TrafficVehicle":
        """A copy of `vehicle`'s state, identity and driving style as a `cls` (the scripted behaviours)."""
        v = cls(
            vehicle.road,
            vehicle.position,
            vehicle.heading,
            vehicle.speed,
            vehicle.target_lane_index,
            vehicle.target_speed,
            vid=vehicle.vid,
            timer=vehicle.timer,
            **params,
        )
        v.DELTA = vehicle.DELTA
        v.action = dict(vehicle.action)
        return v

    def step(self, dt: float) -> None:
        # A standing vehicle stays standing rather than rolling backwards.
        self.action["acceleration"] = max(float(self.action["acceleration"]), -self.speed / dt)
        super().step(dt)
        self.speed = max(self.speed, 0.0)

    @property
    def settled(self) -> bool:
        """Driving along its lane's centre, no lane change under way."""
        if self.lane_index != self.target_lane_index:
            return False
        return abs(self.lane.local_coordinates(self.position)[1]) < LANE_CHANGE_DONE


class SuddenStopVehicle(TrafficVehicle):
    """Brakes at `decel` (m/s²) to a standstill in its lane, stands `hold` seconds, then drives on as IDM."""

    def __init__(self, *args, decel: float = 7.0, hold: float = 5.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.decel = decel
        self.hold = hold
        self.stopped_for = 0.0

    @property
    def scripted(self) -> bool:
        return self.stopped_for < self.hold

    def act(self, action=None) -> None:
        if self.crashed or not self.scripted:
            return super().act()
        self.target_lane_index = self.lane_index  # no lane change while stopping
        steering = float(
            np.clip(self.steering_control(self.lane_index), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        )
        Vehicle.act(self, {"steering": steering, "acceleration": -self.decel})

    def step(self, dt: float) -> None:
        super().step(dt)
        if self.speed <= 1e-6:
            self.stopped_for += dt


class CutInVehicle(TrafficVehicle):
    """Emergency (b): lines up beside the ego just ahead of it, then cuts into the ego's lane.

    Phases: ``approach`` (in its own lane, no lane change: a PD law on the distance to the staging point,
    `stage_gap` metres ahead of the ego's front, and on the speed difference to the ego), ``drift`` (once there:
    eases off to `drift_dv` m/s below the ego's speed, so the ego draws level), ``cut`` (set by `start_cut_in`:
    steers hard into the ego's lane at constant speed, without regard for the ego), ``brake`` (once in the lane:
    brakes at `decel` for `brake_time` s), then ``done`` (IDM; MOBIL after KEEP_LANE s). In approach and drift it
    never gets closer to its own leader than IDM allows.
    """

    TAU_LATERAL = 0.5  # s, lateral position time constant (highway-env's lane changes: 0.6 s)
    MAX_LATERAL_SPEED = 2.5  # m/s across the lane: about 1.6 s from lane centre to lane centre
    KEEP_LANE = 5.0  # s after its braking before it may change lanes again (MOBIL would often pull out at once)
    APPROACH_KP = 0.5  # 1/s², on the distance to the staging point ...
    APPROACH_KV = 1.4  # 1/s, ... and on the speed difference to the ego (critically damped: KV² ≈ 4 KP)
    APPROACH_ACCEL = (-3.0, 2.0)  # m/s², bounds of the approach and drift acceleration
    STAGED = (2.0, 1.0)  # m, m/s: within this of the staging point and of the ego's speed, it starts to drift

    def __init__(
        self,
        *args,
        ego: Vehicle | None = None,
        stage_gap: float = 10.0,
        drift_dv: float = 3.0,
        decel: float = 2.0,
        brake_time: float = 1.5,
        **kwargs,
    ):
        super().__init__(*args, **kwargs)
        self.ego = ego
        self.stage_gap = stage_gap
        self.drift_dv = drift_dv
        self.decel = decel
        self.brake_time = brake_time
        self.phase = "approach"
        self.cut_lane: LaneIndex | None = None
        self.braked_for = 0.0
        self.done_for = 0.0
        self.cruise_speed = self.target_speed
        self.enable_lane_change = False

    def start_cut_in(self, lane: LaneIndex) -> None:
        self.phase, self.cut_lane = "cut", lane
        self.target_speed = self.cruise_speed

    def release(self) -> None:
        """Give up lining up (the ego left, or it took too long): drive on as ordinary traffic."""
        self.phase, self.target_speed, self.enable_lane_change = "done", self.cruise_speed, True
        self.done_for = self.KEEP_LANE

    def act(self, action=None) -> None:
        if self.crashed or self.phase == "done":
            self.enable_lane_change = self.done_for >= self.KEEP_LANE
            return super().act()
        if self.phase in ("approach", "drift"):
            return self._line_up()
        self.target_lane_index = self.cut_lane
        if self.phase == "cut":
            lateral = self.road.network.get_lane(self.cut_lane).local_coordinates(self.position)[1]
            if abs(lateral) < 1.0:
                self.phase = "brake"
        steering = float(
            np.clip(self.steering_control(self.cut_lane), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        )
        # Crossing the line it holds its speed; in the lane it brakes.
        Vehicle.act(self, {"steering": steering, "acceleration": -self.decel if self.phase == "brake" else 0.0})

    def _line_up(self) -> None:
        assert self.ego is not None, "a cut-in vehicle lines up on the ego it is created with"
        dv = self.ego.speed - self.speed
        if self.phase == "approach":
            to_stage = self.ego.lane_distance_to(self) - (self.stage_gap + 0.5 * (self.LENGTH + self.ego.LENGTH))
            if abs(to_stage) < self.STAGED[0] and abs(dv) < self.STAGED[1]:
                self.phase = "drift"
            acc = -self.APPROACH_KP * to_stage + self.APPROACH_KV * dv
        if self.phase == "drift":
            acc = self.APPROACH_KV * (dv - self.drift_dv)
        self.target_speed = self.lane.speed_limit or self.cruise_speed
        front, rear = self.road.neighbour_vehicles(self, self.lane_index)
        acc = min(float(np.clip(acc, *self.APPROACH_ACCEL)), self.acceleration(self, front, rear))
        steering = float(
            np.clip(self.steering_control(self.lane_index), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        )
        Vehicle.act(self, {"steering": steering, "acceleration": acc})

    def steering_control(self, target_lane_index: LaneIndex) -> float:
        """Lateral-speed-limited lane tracking (highway-env's controller has no such limit and would swerve at
        up to 45 degrees): lateral speed -> heading reference -> heading rate -> bicycle steering angle."""
        lane = self.road.network.get_lane(target_lane_index)
        s, lateral = lane.local_coordinates(self.position)
        v = max(self.speed, 1.0)
        lateral_speed = float(np.clip(-lateral / self.TAU_LATERAL, -self.MAX_LATERAL_SPEED, self.MAX_LATERAL_SPEED))
        heading_ref = lane.heading_at(s + v * self.TAU_PURSUIT) + np.arcsin(np.clip(lateral_speed / v, -1.0, 1.0))
        heading_rate = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip = np.arcsin(np.clip(0.5 * self.LENGTH * heading_rate / v, -1.0, 1.0))
        return float(np.arctan(2.0 * np.tan(slip)))

    def step(self, dt: float) -> None:
        super().step(dt)
        if self.phase == "brake":
            self.braked_for += dt
            if self.braked_for >= self.brake_time:
                self.phase = "done"
        elif self.phase == "done":
            self.done_for += dt


class EgoVehicle(ControlledVehicle):
    """The driven vehicle: acceleration and lane-change requests, physically bounded."""

    # highway-env's attributes (its classes are untyped)
    speed: float
    target_lane_index: LaneIndex

    def __init__(
        self, road: Road, position, heading: float = 0.0, speed: float = 0.0, *, a_max: float, top_speed: float
    ):
        super().__init__(road, position, heading, speed)
        self.a_max = a_max
        self.top_speed = top_speed
        self.applied_accel = 0.0
        self.vid = "ego"

    def lane_change_state(self) -> int:
        """+1 moving to the lane on the left, -1 to the right, 0 keeping its lane."""
        lateral = self.road.network.get_lane(self.target_lane_index).local_coordinates(self.position)[1]
        if lateral < -LANE_CHANGE_DONE:
            return 1
        if lateral > LANE_CHANGE_DONE:
            return -1
        return 0

    def request_lane_change(self, direction: int) -> None:
        """Start a change to the lane on the left (+1) or right (-1); opposite to one under way, abort it.

        A request in the direction of a change already under way, or off the road, is ignored.
        """
        if direction == 0:
            return
        state = self.lane_change_state()
        if state == direction:
            return
        _from, _to, lane_id = self.target_lane_index
        new_id = lane_id + direction
        if 0 <= new_id < len(self.road.network.graph[_from][_to]):
            self.target_lane_index = (_from, _to, new_id)

    def apply(self, accel: float, lane_change: int, dt: float) -> None:
        """Set this step's action: the clipped acceleration and the steering toward the target lane."""
        self.request_lane_change(int(lane_change))
        acc = float(np.clip(accel, -self.a_max, self.a_max))
        acc = min(max(acc, -self.speed / dt), (self.top_speed - self.speed) / dt)  # 0 <= speed <= top_speed
        steering = float(
            np.clip(self.steering_control(self.target_lane_index), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE)
        )
        self.action = {"steering": steering, "acceleration": acc}
        self.applied_accel = acc

    def act(self, action=None) -> None:
        """The action is set by `apply`; the road's own act loop must not overwrite it."""

    def step(self, dt: float) -> None:
        super().step(dt)
        self.speed = min(max(self.speed, 0.0), self.top_speed)
