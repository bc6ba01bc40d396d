"""What each SUMO scenario is made of, as data: its net, the ego's route and start, the goal, the traffic.

The net geometry itself is in ``nets/<name>/`` (plain XML); this module says how the scenario uses it.
`demand.write_routes` turns a layout plus the flow option and seed into a SUMO route file.

Flows (paper §V): flow "1" spawns a vehicle with probability 0.5 per second per approach, flow "2" with 0.8;
"mixed" (Scenario 4) draws 0.5 or 0.8 for each approach from the episode's seed. A layout may set its own
`flow_rates` where the reference driver cannot pass at the paper's (docs/scenarios/README.md has the curve).
"""

from __future__ import annotations

from dataclasses import dataclass

FLOW_RATES = {"1": 0.5, "2": 0.8}  # vehicles per second per approach
# S1 at the paper's rates cannot be passed by a careful driver under physical collisions (reference-driver SR 0.43
# at 0.5, 0.73 at 0.4, 0.97 at 0.3, 1.00 at 0.25; 30 tuning episodes each, docs/scenarios/reference_rates.png): it
# runs at the highest rates at which the reference driver passes on the tuning seeds, flow 2 the denser one (at 0.3,
# 0.93 on 60 tuning seeds: docs/scenarios/reference_rates_check.csv). S2 passes at the paper's rates (1.00 up to 0.8).
LEFT_TURN_RATES = (("1", 0.2), ("2", 0.25))
CROSSING_RATES = tuple(FLOW_RATES.items())

# Background vehicle types. "car": SUMO's Krauss driver with a spread of desired speeds (S3-S5). "fni-rl": the
# four foe types of the paper's SUMO setup (FNI-RL): max speed 10-15 m/s, accel 1-3, decel 1.6-4, sigma 0.1-0.3,
# minGap 1, length 4, drawn per vehicle (S1, S2).
VEHICLE_TYPES = {
    "car": (
        '<vType id="car" vClass="passenger" length="4.5" width="1.8" minGap="2.5" accel="2.6" decel="4.5" '
        'sigma="0.5" speedFactor="normc(1,0.1,0.2,2)" color="0.75,0.75,0.8"/>',
    ),
    "fni-rl": (
        '<vTypeDistribution id="car">',
        '    <vType id="car.0" vClass="passenger" length="4" width="1.8" minGap="1" tau="1" accel="1" '
        'decel="2" maxSpeed="15" sigma="0.2" probability="0.25" color="0.75,0.75,0.8"/>',
        '    <vType id="car.1" vClass="passenger" length="4" width="1.8" minGap="1" tau="1" accel="3" '
        'decel="4" maxSpeed="12" sigma="0.1" probability="0.25" color="0.7,0.8,0.8"/>',
        '    <vType id="car.2" vClass="passenger" length="4" width="1.8" minGap="1" tau="1" accel="1" '
        'decel="1.6" maxSpeed="14" sigma="0.3" probability="0.25" color="0.8,0.8,0.7"/>',
        '    <vType id="car.3" vClass="passenger" length="4" width="1.8" minGap="1" tau="1" accel="2" '
        'decel="3" maxSpeed="10" sigma="0.2" probability="0.25" color="0.8,0.7,0.8"/>',
        "</vTypeDistribution>",
    ),
}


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
    ego_lane: int  # start lane index on the first edge (0 = rightmost; the sidewalk where there is one)
    ego_depart_pos: float  # metres from the start of the first edge
    ego_depart_speed: float  # m/s
    goal_edge: str  # the goal is `goal_before_end` metres before the end of this route edge
    approaches: tuple[Approach, ...] = ()
    goal_before_end: float = 5.0
    netconvert_options: tuple[str, ...] = ()
    lane_change: bool = False  # the ego may change lanes (action [acc, L]); registry's ScenarioSpec reads it here
    warmup: float = 30.0  # simulated seconds of background traffic before the ego enters
    random_light_phase: bool = True  # start each traffic light at a seed-chosen point of its cycle
    # Scenario 5: a fixed number of vehicles per episode (drawn from the seed) at random speeds, not flows.
    vehicle_count: tuple[int, int] | None = None  # inclusive range
    vehicle_speed: tuple[float, float] = (20 / 3.6, 50 / 3.6)  # m/s, range of desired speeds
    walkers: tuple[Walkers, ...] = ()
    flows: tuple[str, ...] = ("1", "2")  # the `flow` options, the first the default (read by ScenarioSpec too)
    flow_rates: tuple[tuple[str, float], ...] = tuple(FLOW_RATES.items())  # flow option -> veh/s per approach
    vehicle_types: str = "car"  # a key of VEHICLE_TYPES

    def rate(self, flow: str) -> float:
        """Vehicles per second per approach of flow option `flow` ("1" or "2")."""
        return dict(self.flow_rates)[flow]


def _turns(origin: str, straight: str, left: str, right: str, p=(0.6, 0.2, 0.2)) -> tuple[tuple[str, float], ...]:
    return ((f"{origin} {straight}", p[0]), (f"{origin} {left}", p[1]), (f"{origin} {right}", p[2]))


LAYOUTS: dict[str, SumoLayout] = {}


def _add(layout: SumoLayout) -> None:
    LAYOUTS[layout.name] = layout


# Scenario 1: the ego (south approach, on the major road) turns left to the west across the oncoming
# southbound flow and the two lateral flows, as the paper's setup (FNI-RL): single-lane straight flows only, so
# no foe waits inside the junction; the lateral (minor) flows yield at their stop lines. Arms are 150 m; the ego
# starts 80 m before the junction, its goal is 60 m past it (the manoeuvre is the task, not the straight after).
# Rates: LEFT_TURN_RATES, not the paper's 0.5 / 0.8 (see there).
_add(
    SumoLayout(
        name="left-turn",
        ego_route=("S2C", "C2W"),
        ego_lane=0,
        ego_depart_pos=70.0,
        ego_depart_speed=8.0,
        goal_edge="C2W",
        goal_before_end=90.0,
        approaches=(
            Approach("north", (("N2C C2S", 1.0),)),
            Approach("east", (("E2C C2W", 1.0),)),
            Approach("west", (("W2C C2E", 1.0),)),
        ),
        vehicle_types="fni-rl",
        flow_rates=LEFT_TURN_RATES,
    )
)

# Scenario 2: the ego (south approach, major road) drives straight through to the north across the path of
# left-turners from the north (who pass without waiting in the junction, crossing.con.xml) and the two lateral
# straight flows (minor, yielding at their stop lines). The paper's rates, 0.5 / 0.8.
_add(
    SumoLayout(
        name="crossing",
        ego_route=("S2C", "C2N"),
        ego_lane=0,
        ego_depart_pos=70.0,
        ego_depart_speed=8.0,
        goal_edge="C2N",
        goal_before_end=90.0,
        approaches=(
            Approach("north", (("N2C C2E", 1.0),)),
            Approach("east", (("E2C C2W", 1.0),)),
            Approach("west", (("W2C C2E", 1.0),)),
        ),
        vehicle_types="fni-rl",
        flow_rates=CROSSING_RATES,
    )
)

# Scenario 3: the ego drives east along the arterial through two signalised intersections 470 m apart, with
# traffic from all six approaches, and may change lanes; the goal is 150 m past the second signal.
_add(
    SumoLayout(
        name="two-signals",
        ego_route=("W2J1", "J1J2", "J22E"),
        ego_lane=0,
        ego_depart_pos=140.0,
        ego_depart_speed=10.0,
        goal_edge="J22E",
        goal_before_end=90.0,
        lane_change=True,
        warmup=40.0,
        approaches=(
            Approach(
                "west",
                (
                    ("W2J1 J1J2 J22E", 0.6),
                    ("W2J1 J12N1", 0.1),
                    ("W2J1 J12S1", 0.1),
                    ("W2J1 J1J2 J22N2", 0.1),
                    ("W2J1 J1J2 J22S2", 0.1),
                ),
            ),
            Approach(
                "east",
                (
                    ("E2J2 J2J1 J12W", 0.6),
                    ("E2J2 J22N2", 0.1),
                    ("E2J2 J22S2", 0.1),
                    ("E2J2 J2J1 J12N1", 0.1),
                    ("E2J2 J2J1 J12S1", 0.1),
                ),
            ),
            Approach("north1", (("N12J1 J12S1", 0.4), ("N12J1 J1J2 J22E", 0.3), ("N12J1 J12W", 0.3))),
            Approach("south1", (("S12J1 J12N1", 0.4), ("S12J1 J12W", 0.3), ("S12J1 J1J2 J22E", 0.3))),
            Approach("north2", (("N22J2 J22S2", 0.4), ("N22J2 J22E", 0.3), ("N22J2 J2J1 J12W", 0.3))),
            Approach("south2", (("S22J2 J22N2", 0.4), ("S22J2 J2J1 J12W", 0.3), ("S22J2 J22E", 0.3))),
        ),
    )
)

# Scenario 5 (the paper ran it in CARLA): an unprotected urban left turn. The ego comes from the south on the
# major road and turns west, yielding to oncoming traffic and to pedestrians on the south and west crossings.
# 10-15 vehicles per episode at 20-50 km/h; pedestrians at 1-1.5 m/s cross both of the ego's crossings.
_add(
    SumoLayout(
        name="ped-left-turn",
        ego_route=("S2C", "C2W"),
        ego_lane=2,
        ego_depart_pos=50.0,
        ego_depart_speed=8.0,
        goal_edge="C2W",
        goal_before_end=20.0,
        lane_change=True,
        warmup=30.0,
        flows=("default",),
        vehicle_count=(10, 15),
        netconvert_options=(
            "--sidewalks.guess",
            "true",
            "--sidewalks.guess.max-speed",
            "14",
            "--crossings.guess",
            "true",
            "--walkingareas",
            "true",
        ),
        approaches=(
            Approach("north", _turns("N2C", "C2S", "C2E", "C2W", p=(0.6, 0.2, 0.2))),
            Approach("east", _turns("E2C", "C2W", "C2S", "C2N", p=(0.6, 0.2, 0.2))),
            Approach("west", _turns("W2C", "C2E", "C2N", "C2S", p=(0.6, 0.2, 0.2))),
            Approach("south", _turns("S2C", "C2N", "C2W", "C2E", p=(0.6, 0.2, 0.2))),
        ),
        walkers=(
            Walkers("cross-west-south", "C2W", "W2C", depart_pos=15.0, arrival_pos=70.0, rate=0.1),
            Walkers("cross-west-north", "W2C", "C2W", depart_pos=90.0, arrival_pos=35.0, rate=0.1),
            Walkers("cross-south-east", "C2S", "S2C", depart_pos=15.0, arrival_pos=70.0, rate=0.08),
            Walkers("cross-south-west", "S2C", "C2S", depart_pos=90.0, arrival_pos=35.0, rate=0.08),
        ),
    )
)

# Scenario 4, the long composite route: J1 (unsignalised, the ego on the major road) -> roundabout (half way
# round) -> J2 (unsignalised) -> right turn at the signalised J3 -> on-ramp -> westbound highway (an acceleration
# lane that merges) -> goal. Flows 1 and 2 mixed: each approach draws 0.5 or 0.8 veh/s from the seed, scaled down on the
# single-lane urban roads and the roundabout arms (a single lane cannot carry 0.8 veh/s into a junction), two
# approaches on the highway. The scales (0.42 / 0.35 / 0.28 in town, 0.5 on the highway; 0.6 / 0.5 / 0.4 / 1.0 in
# version 1) were set on tuning seeds 0-39 (flow 2) so that the reference driver reaches the goal within the time limit:
# at version 1's scales queues at the roundabout and the signal, and waiting for a highway gap at the end of the
# acceleration lane, ran 3-4 of 10 flow-2 episodes past 300 s (docs/scenarios/README.md).
_RING_TO_EAST = "J12RW RW2RS RS2RE RE2J2"
_TO_HIGHWAY = "J32K K2M M2M2 M22HW"
_WEST_VIA_RING = "J22RE RE2RN RN2RW RW2J1 J12A"
_add(
    SumoLayout(
        name="composite",
        ego_route=("A2J1", "J12RW", "RW2RS", "RS2RE", "RE2J2", "J22J3", "J32K", "K2M", "M2M2", "M22HW"),
        ego_lane=0,
        ego_depart_pos=200.0,
        ego_depart_speed=8.0,
        goal_edge="M22HW",
        goal_before_end=100.0,
        lane_change=True,
        warmup=60.0,
        flows=("mixed", "1", "2"),
        netconvert_options=("--tls.cycle.time", "60"),
        approaches=(
            Approach(
                "west",
                (
                    ("A2J1 J12J1N", 0.1),
                    ("A2J1 J12J1S", 0.1),
                    ("A2J1 J12RW RW2RS RS2RSS", 0.1),
                    ("A2J1 J12RW RW2RS RS2RE RE2RN RN2RNN", 0.1),
                    (f"A2J1 {_RING_TO_EAST} J22J2N", 0.1),
                    (f"A2J1 {_RING_TO_EAST} J22J3 J32J3E", 0.2),
                    (f"A2J1 {_RING_TO_EAST} J22J3 {_TO_HIGHWAY}", 0.3),
                ),
                rate_scale=0.42,
            ),
            Approach(
                "east",
                (
                    (f"J3E2J3 J32J2 {_WEST_VIA_RING}", 0.4),
                    ("J3E2J3 J32J3N", 0.15),
                    (f"J3E2J3 {_TO_HIGHWAY}", 0.15),
                    ("J3E2J3 J32J2 J22J2S", 0.1),
                    ("J3E2J3 J32J2 J22J2N", 0.1),
                    ("J3E2J3 J32J2 J22RE RE2RN RN2RNN", 0.1),
                ),
                rate_scale=0.42,
            ),
            Approach(
                "j3-north",
                ((f"J3N2J3 J32J2 {_WEST_VIA_RING}", 0.3), ("J3N2J3 J32J3E", 0.3), (f"J3N2J3 {_TO_HIGHWAY}", 0.4)),
                rate_scale=0.35,
            ),
            Approach(
                "j1-north",
                (("J1N2J1 J12J1S", 0.5), (f"J1N2J1 {_RING_TO_EAST} J22J3 J32J3E", 0.25), ("J1N2J1 J12A", 0.25)),
                rate_scale=0.35,
            ),
            Approach(
                "j1-south",
                (("J1S2J1 J12J1N", 0.5), ("J1S2J1 J12A", 0.25), ("J1S2J1 J12RW RW2RS RS2RSS", 0.25)),
                rate_scale=0.35,
            ),
            Approach(
                "ring-north",
                (
                    ("RNN2RN RN2RW RW2J1 J12A", 0.4),
                    ("RNN2RN RN2RW RW2RS RS2RSS", 0.3),
                    ("RNN2RN RN2RW RW2RS RS2RE RE2J2 J22J3 J32J3E", 0.3),
                ),
                rate_scale=0.28,
            ),
            Approach(
                "ring-south",
                (
                    ("RSS2RS RS2RE RE2RN RN2RNN", 0.4),
                    (f"RSS2RS RS2RE RE2J2 J22J3 {_TO_HIGHWAY}", 0.3),
                    ("RSS2RS RS2RE RE2RN RN2RW RW2J1 J12A", 0.3),
                ),
                rate_scale=0.28,
            ),
            Approach(
                "j2-north",
                (("J2N2J2 J22J2S", 0.5), ("J2N2J2 J22J3 J32J3E", 0.25), ("J2N2J2 J22RE RE2RN RN2RNN", 0.25)),
                rate_scale=0.35,
            ),
            Approach(
                "j2-south",
                (("J2S2J2 J22J2N", 0.5), (f"J2S2J2 {_WEST_VIA_RING}", 0.25), (f"J2S2J2 J22J3 {_TO_HIGHWAY}", 0.25)),
                rate_scale=0.35,
            ),
            Approach("highway-a", (("HE2M M2M2 M22HW", 1.0),), rate_scale=0.5),
            Approach("highway-b", (("HE2M M2M2 M22HW", 1.0),), rate_scale=0.5),
        ),
    )
)
