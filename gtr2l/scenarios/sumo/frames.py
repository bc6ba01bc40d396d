"""Building the SUMO backend's Frames: the road users around the ego, and the Frame of a step.

The road users within SENSOR_RANGE of the ego's front are read with getters for the Frames that are observed
(each decision step). That listing also starts a fresh collision watch (collisions.CollisionWatch): it records
how near each road user was to touching the ego, in the same loop, as it runs over every vehicle of the
simulation. The pedestrians walking are kept from each step's departures (and the arrivals found at a listing):
person.getIDList walks every person loaded (S5 loads its 10 minutes of walkers up front), so the two short lists
per step are cheaper; sorted, the set is the list getIDList returns (tests/test_sumo_backend.py checks it).
"""

from __future__ import annotations

import builtins
import math
from types import ModuleType

from gtr2l.scenarios.frame import PEDESTRIAN, VEHICLE, EgoState, Event, Frame, LightState, RoadUser
from gtr2l.scenarios.observation import SENSOR_RANGE
from gtr2l.scenarios.sumo.collisions import (
    LONGEST_TOUCH,
    PEDESTRIAN_SIZE,
    PEDESTRIAN_TOUCH,
    PERSON_WATCH,
    CollisionWatch,
    VehicleSizes,
)
from gtr2l.scenarios.sumo.demand import EGO_ID
from gtr2l.scenarios.sumo.ego import EGO_LENGTH, EGO_WIDTH, EgoReading
from gtr2l.scenarios.sumo.native import LibsumoCalls
from gtr2l.scenarios.sumo.simulation import DEGREE, DT, STEPS_PER_SECOND


def frozen_instance(cls, fields: dict):
    """An instance of the frozen dataclass `cls` (no __post_init__) whose __dict__ is `fields`, all of its fields:
    the identical object its __init__ builds, without an object.__setattr__ per field. The backend builds a Frame
    and an EgoState per decision this way, and a RoadUser per road user in range (Surroundings.list does the same
    inline); tests/test_sumo_backend.py checks every field is there. Callers pass a dict display, which becomes
    the instance's own __dict__ (so pass a fresh one)."""
    obj = object.__new__(cls)
    object.__setattr__(obj, "__dict__", fields)
    return obj


class Surroundings:
    """The road users around the ego: the listing for a Frame, and the pedestrians walking now."""

    def __init__(
        self, libsumo: ModuleType, calls: LibsumoCalls, sizes: VehicleSizes, walkers: bool, reference: bool = False
    ):
        self._sumo, self._calls, self._sizes, self._walkers = libsumo, calls, sizes, walkers
        self.reference = reference  # read every vehicle's getters at each listing (no standing-vehicle reuse)
        self.watch: CollisionWatch | None = None  # set by the backend; each listing starts it afresh

    def start(self) -> None:
        self._listed: dict[str, tuple[tuple[float, float], RoadUser]] = {}  # standing vehicles of the last listing
        self._persons: set[str] = set(self._calls.persons[3]()) if self._walkers else set()
        self._persons_in_order: list[str] | None = None  # sorted(self._persons), until it changes

    def persons_departed(self) -> None:
        """This step's departures join the pedestrians walking (arrivals are found at the next listing)."""
        departed = self._calls.persons_departed()
        if departed:
            self._persons.update(departed)
            self._persons_in_order = None

    def list(self, ego: EgoReading, step: int) -> list[RoadUser]:
        """Every road user within SENSOR_RANGE of the ego's front, read with getters, and a fresh collision watch.
        Written for speed: it runs over every vehicle of the simulation, and builds each RoadUser as
        `frozen_instance` does, inline. A vehicle standing still at the same spot as in the last listing is the
        same RoadUser (same position means it did not move since, so its speed is 0 and its heading unchanged):
        queues cost one getter per vehicle, not four."""
        ex, ey = ego.front
        get_pos, get_angle, get_speed, get_acc, get_ids = self._calls.vehicles
        sizes, size_of, cos, sin = self._sizes.known, self._sizes.of, math.cos, math.sin
        new, set_fields = object.__new__, object.__setattr__
        r2 = SENSOR_RANGE * SENSOR_RANGE
        last, standing = ({} if self.reference else self._listed), {}
        out: list[RoadUser] = []
        append = out.append
        cx, cy, hypot = ego.x, ego.y, math.hypot
        watched, top, far2 = [], 0.0, math.inf
        for vid in get_ids():
            front = get_pos(vid)
            x, y = front
            dx, dy = x - ex, y - ey
            d2 = dx * dx + dy * dy
            if d2 > r2 or vid == EGO_ID:
                if d2 < far2 and vid != EGO_ID:
                    far2 = d2
                continue
            seen = last.get(vid)
            if seen is not None and seen[0] == front:
                standing[vid] = seen
                append(seen[1])
                watched.append((hypot(x - cx, y - cy) - sizes[vid][3], vid, 0.0))
                continue
            length, width, half, touch = sizes.get(vid) or size_of(vid)
            h = (90.0 - get_angle(vid)) * DEGREE
            speed, acc = get_speed(vid), get_acc(vid)
            user = new(RoadUser)
            set_fields(
                user,
                "__dict__",
                {
                    "id": vid,
                    "kind": VEHICLE,
                    "x": x - cos(h) * half,
                    "y": y - sin(h) * half,
                    "speed": speed,
                    "heading": h,
                    "length": length,
                    "width": width,
                    "accel": acc,
                },
            )
            if speed == 0.0 and acc == 0.0:
                standing[vid] = (front, user)
            append(user)
            watched.append((hypot(x - cx, y - cy) - touch, vid, speed))
            if speed > top:
                top = speed
        self._listed = standing
        watched.sort()
        # a vehicle beyond SENSOR_RANGE of the ego's front is this far from touching it, at least
        far_vehicle_clear = math.sqrt(far2) - EGO_LENGTH / 2 - LONGEST_TOUCH
        persons, least = self._list_persons(ego, out) if self._walkers else ([], math.inf)
        if self.watch is not None:
            self.watch.relisted(cx, cy, step, watched, top, far_vehicle_clear, persons, least)
        return out

    def _list_persons(
        self, ego: EgoReading, out: builtins.list[RoadUser]
    ) -> tuple[builtins.list[tuple[str, float]], float]:
        """Append the pedestrians within SENSOR_RANGE to `out`; those within PERSON_WATCH of the ego's front, with
        their distance from its centre minus PEDESTRIAN_TOUCH, are the watched ones (and the least distance)."""
        ex, ey = ego.front
        cx, cy, hypot = ego.x, ego.y, math.hypot
        get_pos, get_angle, get_speed, _ = self._calls.persons
        new, set_fields, append = object.__new__, object.__setattr__, out.append
        r2, watch2, watched, least = SENSOR_RANGE * SENSOR_RANGE, PERSON_WATCH * PERSON_WATCH, [], math.inf
        if self._persons_in_order is None:
            self._persons_in_order = sorted(self._persons)
        for pid in self._persons_in_order:
            try:
                x, y = get_pos(pid)
            except self._sumo.TraCIException:  # arrived (or was removed) since the last listing
                self._persons.discard(pid)
                self._persons_in_order = None
                continue
            dx, dy = x - ex, y - ey
            d2 = dx * dx + dy * dy
            if d2 <= r2:
                user = new(RoadUser)
                set_fields(
                    user,
                    "__dict__",
                    {
                        "id": pid,
                        "kind": PEDESTRIAN,
                        "x": x,
                        "y": y,
                        "speed": get_speed(pid),
                        "heading": (90.0 - get_angle(pid)) * DEGREE,
                        "length": PEDESTRIAN_SIZE,
                        "width": PEDESTRIAN_SIZE,
                        "accel": 0.0,
                    },
                )
                append(user)
                if d2 <= watch2:
                    slack = hypot(x - cx, y - cy) - PEDESTRIAN_TOUCH
                    watched.append((pid, slack))
                    if slack < least:
                        least = slack
        return watched, least


def build_frame(
    step: int,
    ego: EgoReading,
    speed: float,
    prev_speed: float,
    lane_change: int,
    route_progress: float,
    goal_distance: float,
    actors: tuple[RoadUser, ...],
    lights: tuple[LightState, ...],
    events: tuple[Event, ...],
) -> Frame:
    """The Frame of one step; `speed` and `prev_speed` are the ego's this step and the step before."""
    state = frozen_instance(
        EgoState,
        {
            "x": ego.x,
            "y": ego.y,
            "speed": speed,
            "accel": (speed - prev_speed) / DT if step else 0.0,
            "heading": ego.heading,
            "length": EGO_LENGTH,
            "width": EGO_WIDTH,
            "lane_id": ego.lane_id,
            "lane_index": ego.lane_index,
            "lane_change": lane_change,
            "route_progress": route_progress,
        },
    )
    return frozen_instance(
        Frame,
        {
            "time": step / STEPS_PER_SECOND,
            "step": step,
            "ego": state,
            "actors": actors,
            "lights": lights,
            "goal_distance": goal_distance,
            "events": events,
        },
    )
