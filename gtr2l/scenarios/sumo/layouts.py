"""What each SUMO scenario is made of, as data: its net, the ego's route and start, the goal, the traffic.

The net geometry itself is in ``nets/<name>/`` (plain XML); this module says how the scenario uses it.
`demand.write_routes` turns a layout plus the flow option and seed into a SUMO route file.

Flows (paper §V): flow "1" spawns a vehicle with probability 0.5 per second per approach, flow "2" with 0.8;
"mixed" (Scenario 4) draws 0.5 or 0.8 for each approach from the episode's seed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

FLOW_RATES = {"1": 0.5, "2": 0.8}  # vehicles per second per approach


@dataclass(frozen=True)
class Approach:
    """Background traffic entering at one edge: one flow at the scenario's rate, split over its routes."""

    name: str
    routes: tuple[tuple[str, float], ...]  # (space-separated edges, weight)
    rate_scale: float = 1.0  # this approach's rate relative to the flow option (a roundabout arm carries less)


@dataclass(frozen=True)
class Walkers:
    """A stream of pedestrians walking `from_edge` -> `to_edge` on sidewalks and crossings."""

    name: str
    from_edge: str
    to_edge: str
    depart_pos: float
    arrival_pos: float
    rate: float  # persons per second


@dataclass(frozen=True)
class SumoLayout:
    """One SUMO scenario: net sources, the ego's route and start, the goal, background traffic."""

    name: str  # the scenario name, also the folder of its net sources
    ego_route: tuple[str, ...]  # edges
    ego_lane: int  # start lane index on the first edge (0 = rightmost)
    ego_depart_pos: float  # metres from the start of the first edge
    ego_depart_speed: float  # m/s
    goal_edge: str  # the goal is `goal_before_end` metres before the end of this route edge
    approaches: tuple[Approach, ...] = ()
    goal_before_end: float = 5.0
    netconvert_options: tuple[str, ...] = ()
    lane_change: bool = False  # the ego may change lanes (action [acc, L])
    warmup: float = 30.0  # simulated seconds of background traffic before the ego enters
    random_light_phase: bool = True  # start each traffic light at a seed-chosen point of its cycle
    # Scenario 5: a fixed number of vehicles per episode (drawn from the seed) at random speeds, not flows.
    vehicle_count: tuple[int, int] | None = None  # inclusive range
    vehicle_speed: tuple[float, float] = (20 / 3.6, 50 / 3.6)  # m/s, range of desired speeds
    walkers: tuple[Walkers, ...] = ()
    flows: tuple[str, ...] = ("1", "2")


def _turns(origin: str, straight: str, left: str, right: str, p=(0.6, 0.2, 0.2)) -> tuple[tuple[str, float], ...]:
    return ((f"{origin} {straight}", p[0]), (f"{origin} {left}", p[1]), (f"{origin} {right}", p[2]))


LAYOUTS: dict[str, SumoLayout] = {}


def _add(layout: SumoLayout) -> None:
    LAYOUTS[layout.name] = layout


# Scenario 1: the ego (south approach, minor road) turns left to the west across oncoming traffic from the
# north and the major east-west flows. Arms are 150 m; the ego starts 70 m before the junction.
_add(SumoLayout(
    name="left-turn",
    ego_route=("S2C", "C2W"), ego_lane=1, ego_depart_pos=70.0, ego_depart_speed=8.0, goal_edge="C2W",
    approaches=(
        Approach("north", _turns("N2C", "C2S", "C2E", "C2W")),
        Approach("east", _turns("E2C", "C2W", "C2S", "C2N")),
        Approach("west", _turns("W2C", "C2E", "C2N", "C2S")),
    ),
))
