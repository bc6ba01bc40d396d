"""The backend-neutral snapshot every part of the lab reads (DESIGN.md §2).

A backend (SUMO, highway-env) is the only code that talks to a simulator. Each simulation step it
returns a `Frame` of plain numbers; observation building, reward/cost, risk, rendering, recording and
replay all read Frames (and the static `RoadMap`) only. Coordinates are metres in the map frame
(x east, y north); headings are radians, counter-clockwise from +x.

Frames and RoadMaps convert to and from plain dicts (`to_dict` / `from_dict`) so the recorder can write
them as JSON and replay can rebuild the identical objects.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

VEHICLE = "vehicle"
PEDESTRIAN = "pedestrian"

# Event kinds a backend may report in Frame.events.
COLLISION = "collision"
RED_LIGHT = "red_light_violation"
GOAL = "goal_reached"
EMERGENCY = "emergency"
TIMEOUT = "timeout"
# A physical overlap that the collision model in use does not count (collision="paper" reports these).
OVERLAP = "overlap"


@dataclass(frozen=True)
class RoadUser:
    """Another vehicle or a pedestrian, as seen this step."""

    id: str
    kind: str  # VEHICLE | PEDESTRIAN
    x: float
    y: float
    speed: float  # m/s, >= 0
    heading: float  # rad, map frame
    length: float
    width: float
    accel: float = 0.0


@dataclass(frozen=True)
class EgoState:
    """The controlled vehicle."""

    x: float
    y: float
    speed: float
    accel: float  # the acceleration actually applied this step, m/s²
    heading: float
    length: float = 4.5
    width: float = 1.8
    lane_id: str = ""
    lane_index: int = 0  # 0 = rightmost lane of its road
    lane_change: int = 0  # -1 right, 0 none, +1 left: the manoeuvre in progress
    route_progress: float = 0.0  # metres driven along the route


@dataclass(frozen=True)
class LightState:
    """A traffic light ahead of (or near) the ego, with the state of the ego's signal."""

    id: str
    x: float
    y: float
    state: str  # "r" | "y" | "g"
    distance: float  # metres along the route from the ego to the stop line; < 0 once passed


@dataclass(frozen=True)
class Event:
    """Something that happened this step (collision, red-light violation, goal, emergency...)."""

    kind: str
    detail: str = ""
    actor_id: str = ""


@dataclass(frozen=True)
class Frame:
    """One simulation step, everything a view, the recorder or the observation builder needs."""

    time: float  # simulation seconds since reset
    step: int
    ego: EgoState
    actors: tuple[RoadUser, ...] = ()
    lights: tuple[LightState, ...] = ()
    goal_distance: float = math.inf  # metres along the route to the goal
    events: tuple[Event, ...] = ()

    def has_event(self, kind: str) -> bool:
        return any(e.kind == kind for e in self.events)

    @property
    def collided(self) -> bool:
        return self.has_event(COLLISION)

    @property
    def violated(self) -> bool:
        return self.has_event(RED_LIGHT)

    @property
    def reached_goal(self) -> bool:
        return self.has_event(GOAL)

    def next_light(self) -> LightState | None:
        """The nearest light not yet passed, or None."""
        ahead = [lt for lt in self.lights if lt.distance >= 0.0]
        return min(ahead, key=lambda lt: lt.distance) if ahead else None

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if math.isinf(self.goal_distance):
            d["goal_distance"] = None
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "Frame":
        gd = d.get("goal_distance")
        return Frame(
            time=float(d["time"]),
            step=int(d["step"]),
            ego=EgoState(**d["ego"]),
            actors=tuple(RoadUser(**a) for a in d.get("actors", ())),
            lights=tuple(LightState(**lt) for lt in d.get("lights", ())),
            goal_distance=math.inf if gd is None else float(gd),
            events=tuple(Event(**e) for e in d.get("events", ())),
        )


Point = tuple[float, float]


@dataclass(frozen=True)
class Lane:
    """A lane (or sidewalk / crossing / walking area) centre line with its width."""

    id: str
    shape: tuple[Point, ...]
    width: float
    kind: str = "driving"  # driving | sidewalk | crossing | walkingarea | internal
    speed_limit: float = 13.89


@dataclass(frozen=True)
class Area:
    """A polygon: a junction, a roundabout island, a walking area."""

    id: str
    shape: tuple[Point, ...]
    kind: str = "junction"  # junction | roundabout | walkingarea


@dataclass(frozen=True)
class StopLine:
    """Where a signalised lane must stop; `light_id` names the LightState that governs it."""

    light_id: str
    a: Point
    b: Point


@dataclass(frozen=True)
class RoadMap:
    """The static road network of a scenario, exported once by the backend."""

    name: str
    lanes: tuple[Lane, ...] = ()
    areas: tuple[Area, ...] = ()
    stop_lines: tuple[StopLine, ...] = ()
    route: tuple[Point, ...] = ()  # the ego's intended path as a polyline
    goal: Point | None = None
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 100.0, 100.0)  # xmin, ymin, xmax, ymax

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "RoadMap":
        pts = lambda s: tuple((float(x), float(y)) for x, y in s)  # noqa: E731
        return RoadMap(
            name=d["name"],
            lanes=tuple(Lane(**{**ln, "shape": pts(ln["shape"])}) for ln in d.get("lanes", ())),
            areas=tuple(Area(**{**ar, "shape": pts(ar["shape"])}) for ar in d.get("areas", ())),
            stop_lines=tuple(
                StopLine(sl["light_id"], tuple(sl["a"]), tuple(sl["b"])) for sl in d.get("stop_lines", ())
            ),
            route=pts(d.get("route", ())),
            goal=None if d.get("goal") is None else tuple(d["goal"]),
            bounds=tuple(d.get("bounds", (0.0, 0.0, 100.0, 100.0))),
        )


@dataclass(frozen=True)
class Control:
    """What a driver asks of the ego for one simulation step (physical units)."""

    accel: float  # m/s², already clipped to the scenario's limits
    lane_change: int = 0  # -1 right, 0 keep, +1 left (a request; ignored where the action has no L)


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
