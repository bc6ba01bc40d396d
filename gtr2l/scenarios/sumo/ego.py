"""The ego vehicle in SUMO: what is read of it each step, its route coordinate, and its lane changes.

The ego is driven by speed (SumoBackend integrates the commanded acceleration and sets it, with SUMO's safety
checks off) and, where the scenario allows, by lane changes SUMO executes without checking gaps. Each step its
position, heading and speed are read; its lane (id, index, position, route index, odometer, lateral offset) only
where it can matter (`EgoTracker.lane_matters`): on the other steps the ego is on the lane of the last reading,
so those fields are unchanged, and its route coordinate moves on by speed * DT, as SUMO moves it along its
lane. A tracker made with `reference=True` reads the lane every step; tests check both give the same Frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import ModuleType

from gtr2l.scenarios.sumo.demand import EGO_ID
from gtr2l.scenarios.sumo.native import LibsumoCalls
from gtr2l.scenarios.sumo.roadmap import RouteGeometry
from gtr2l.scenarios.sumo.simulation import DEGREE, DT

EGO_LENGTH, EGO_WIDTH = 4.5, 1.8  # the "ego" vType of demand.EGO_TYPE
SPEED_MODE_NO_CHECKS = 32  # no safe speed, no accel/decel bounds, ignore right of way and red lights
LANE_CHANGE_MODE_NONE = 0  # no lane changes of its own; ours are executed without regard to others
LANE_CHANGE_TIMEOUT = 5.0  # s: give up waiting for a requested lane change to finish
LANE_MARGIN = 0.5  # m: slack on the estimates that decide whether the ego's lane is read this step
# A signal is read each step only while the ego is within LIGHT_WATCH + LIGHT_WATCH_STEPS steps of travel (at its
# speed) of the stop line (lights.RouteLights): it can cross the line in one step only there (<= 2.5 m a step at
# 25 m/s; the margin covers speeding up and the route coordinate's jumps at edge ends).
LIGHT_WATCH = 5.0
LIGHT_WATCH_STEPS = 3


def light_watch(speed: float) -> float:
    """How near its stop line (either side, in route metres) the ego at `speed` has its signal read each step."""
    return LIGHT_WATCH + LIGHT_WATCH_STEPS * DT * speed


@dataclass(frozen=True, slots=True)
class EgoReading:
    """The ego as read in one step. Positions are SUMO's: `front` is the front bumper, (x, y) the centre."""

    front: tuple[float, float]
    x: float
    y: float
    heading: float  # radians, counter-clockwise from east
    speed: float
    lane_id: str  # ":..." inside a junction
    lane_index: int
    route_index: int  # index of its edge on the route
    lat: float  # lateral offset from the lane's centre line

    @property
    def in_junction(self) -> bool:
        return self.lane_id.startswith(":")


class EgoTracker:
    """The ego's state across the steps of an episode: the last reading, its route coordinate `s` (of the front
    bumper, in metres along the route), the speed commanded and the lane change under way."""

    def __init__(self, libsumo: ModuleType, calls: LibsumoCalls, route: RouteGeometry, reference: bool = False):
        self._sumo, self._calls, self.route, self.reference = libsumo, calls, route, reference
        self._lane_lengths: dict[str, float] = {}

    def start(self) -> EgoReading:
        """Reset for a new episode (the ego just inserted, step 0) and read it."""
        self.speed = 0.0  # the speed of the last reading
        self.commanded_speed = 0.0
        self.lane_change = 0  # -1 right, +1 left: the manoeuvre under way
        self._lane_change_target = -1
        self._lane_change_since = 0.0
        self.goal_reached = False
        self.s = math.nan  # the route coordinate of the front bumper: set by the first reading, below
        self._odometer = 0.0
        self._lane: tuple[str, int, int, float] = ("", 0, 0, 0.0)  # lane id, index, route index, lateral offset
        self._lane_left = -math.inf  # metres the ego's front can still go on its lane (-inf: in a junction)
        self.lane_read_at = -1  # the last step whose lane was read
        reading = self.read(0, 0.0, lane=True)
        self.s_start = self.s_prev = self.s
        return reading

    def read(self, step: int, accel: float, lane: bool) -> EgoReading:
        """The ego's state this step; also advances the route coordinate. The lane is read if `lane` (the step
        whose Frame is built, or a lane change under way) or where it can matter; `accel` (the interval's
        control) bounds the next step's travel."""
        get_position, get_angle, get_speed = self._calls.ego
        try:
            front = get_position(EGO_ID)
        except self._sumo.TraCIException:  # gone: arrived at the end of its route (after the goal) or removed
            if not self.goal_reached and EGO_ID in self._sumo.simulation.getArrivedIDList():
                return self._past_the_end(step)
            raise self._sumo.TraCIException("the ego vehicle left the simulation") from None
        heading = (90.0 - get_angle(EGO_ID)) * DEGREE
        speed = get_speed(EGO_ID)
        if lane or self.reference or self.lane_matters(speed, accel):
            self._read_lane(step)
        else:
            self.s += speed * DT
            self._lane_left -= speed * DT
        lane_id, lane_index, route_index, lat = self._lane
        fx, fy = front
        c, s = math.cos(heading), math.sin(heading)
        return EgoReading(
            front,
            fx - c * EGO_LENGTH / 2,
            fy - s * EGO_LENGTH / 2,
            heading,
            speed,
            lane_id,
            lane_index,
            route_index,
            lat,
        )

    def lane_matters(self, speed: float, accel: float) -> bool:
        """Whether this step's lane must be read although no Frame is built from it: the ego may have left its
        lane by the next step (so the last step on a lane before a junction is read, and the junction's steps
        continue from it by the odometer), or its route coordinate may reach its goal or come within the light
        watch of a stop line (lights.light_watch). Estimates carry LANE_MARGIN."""
        travel = speed * DT
        following = speed + accel * DT  # the next step's commanded speed: SUMO drives the ego at most that fast
        following = (following if following > 0.0 else 0.0) * DT
        if self._lane_left - travel - following <= LANE_MARGIN:
            return True
        s = self.s + travel
        if not self.goal_reached and s - EGO_LENGTH / 2 + LANE_MARGIN >= self.route.goal_s:
            return True
        reach = light_watch(speed) + LANE_MARGIN
        for stop in self.route.stops:
            if -reach <= stop.s - s <= reach:
                return True
        return False

    def read_lane_if_stale(self, step: int) -> None:
        """Read the lane now if this step's was not (an event ended the interval early): the Frame's distances
        come from the exact route coordinate."""
        if self.lane_read_at != step:
            self._read_lane(step)
            self.s_prev = self.s

    def _read_lane(self, step: int) -> None:
        """Read the ego's lane fields and set its route coordinate from them (inside a junction, by the
        odometer since the last step, which was read too)."""
        get_lane_id, get_lane_index, get_lane_position, get_route_index, get_odometer, get_lat = self._calls.lane
        lane_id, lane_pos, route_index = get_lane_id(EGO_ID), get_lane_position(EGO_ID), get_route_index(EGO_ID)
        odometer = get_odometer(EGO_ID)
        in_junction = lane_id.startswith(":")
        if in_junction and self.lane_read_at >= 0:  # (before the first reading there is no route coordinate)
            self.s += odometer - self._odometer
        else:
            self.s = self.route.starts[route_index] + lane_pos
        if in_junction:  # read every step until out
            self._lane_left = -math.inf
        else:
            length = self._lane_lengths.get(lane_id)
            if length is None:
                length = self._lane_lengths[lane_id] = self._calls.lane_length(lane_id)
            self._lane_left = length - lane_pos
        self._odometer = odometer
        self._lane = (lane_id, get_lane_index(EGO_ID), route_index, get_lat(EGO_ID))
        self.lane_read_at = step

    def _past_the_end(self, step: int) -> EgoReading:
        """The ego's state in the step it arrived at the end of its route before its goal was seen: the goal
        lies `goal_before_end` metres before that end, and a fast ego (> ~27 m/s with the 5 m of S1 and S2) can
        take its centre past the goal and its front past the end in one step, after which SUMO has removed it.
        Its state is then the last one read, moved on by this step's speed along its heading (so the goal
        check that follows sees it past the goal, which it is)."""
        last, v = self.last, self.commanded_speed
        d = v * DT
        c, s = math.cos(last.heading), math.sin(last.heading)
        fx, fy = last.front
        self.s += d
        self._odometer += d
        self.lane_read_at = step
        return replace(last, front=(fx + c * d, fy + s * d), x=last.x + c * d, y=last.y + s * d, speed=v)

    def request_lane_change(self, direction: int, step: int) -> None:
        """Start a lane change to the left (+1) or right (-1) if none is under way and that lane exists."""
        if self.lane_change:
            return
        ego = self.last
        if ego.in_junction:
            return  # no lane changes inside a junction
        target = ego.lane_index + direction
        lowest, highest = self.route.driving_lanes[ego.route_index]
        if lowest <= target <= highest:
            self._sumo.vehicle.changeLane(EGO_ID, target, 1.0)
            self.lane_change, self._lane_change_target = direction, target
            self._lane_change_since = step * DT

    def moved_to(self, reading: EgoReading, step: int) -> float:
        """Per-step bookkeeping once this step's events are known: the reading becomes the last one, the lane
        change is finished or given up. Returns the previous step's speed."""
        prev_speed = self.speed
        self.speed = reading.speed
        if self.lane_change:
            done = reading.lane_index == self._lane_change_target and abs(reading.lat) < 0.05
            if done or step * DT - self._lane_change_since > LANE_CHANGE_TIMEOUT:
                self.lane_change, self._lane_change_target = 0, -1
        self.last = reading
        self.s_prev = self.s
        return prev_speed
