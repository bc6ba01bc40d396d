"""Collision detection for the SUMO ego: SUMO's own, the geometric overlap check, and the paper's rule.

Under the default collision model "physical" (what a person sees) a collision is one SUMO reports
(`--collision.action warn`, junction checks on, physical overlap only) or one found by geometry: the ego's
footprint overlapping any vehicle's or pedestrian's oriented rectangle. Under `collision="paper"` (the rule of
the paper's SUMO setup, FNI-RL, for comparison with its tables) junctions are built `unregulated`, and a
collision is one SUMO reports or, checked once per simulated second, a front bumper nearer to the ego's than
2.0 m ahead, 1.5 m behind or 1.0 m to a side (`paper_rule_hit`); the geometric overlaps that rule misses are
reported as `overlap` events, which end nothing.

The geometric check runs every step, so it does not read every road user every step (`CollisionWatch`): the
road users listed for a Frame (frames.Surroundings, every observed step) are watched with how near each was to
touching the ego; in between, only those that may have come close enough since are read, by the bounds on how
far SUMO moves them (`MotionBounds`, derived from the vehicle and person types the scenario declares). When the
time since the listing would let an unwatched one come near, the road users are listed afresh. The reference
check (`every_hit`, `CollisionChecks(reference=True)`) reads every road user every step;
tests/test_sumo_backend.py checks that both find the same collisions on every SUMO scenario, and that SUMO's
road users stay within the bounds.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from types import ModuleType
from typing import Callable, Iterable

from gtr2l.scenarios.frame import COLLISION, OVERLAP, PEDESTRIAN, VEHICLE, Event
from gtr2l.scenarios.geometry import rectangles_overlap
from gtr2l.scenarios.sumo.demand import EGO_ID, declared_types
from gtr2l.scenarios.sumo.ego import EGO_LENGTH, EGO_WIDTH, EgoReading
from gtr2l.scenarios.sumo.layouts import SumoLayout
from gtr2l.scenarios.sumo.native import LibsumoCalls
from gtr2l.scenarios.sumo.simulation import DEGREE, DT, LANE_CHANGE_DURATION

COLLISION_MODELS = ("physical", "paper")
PEDESTRIAN_SIZE = 0.5  # footprint side used for pedestrians in the geometric check
# Centre-to-centre distance beyond which `rectangles_overlap` rejects a pedestrian by its bounding-circle test (the
# same expression), checked first so that most watched pedestrians cost one getter and no call.
PEDESTRIAN_TOUCH = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(PEDESTRIAN_SIZE, PEDESTRIAN_SIZE))
# Pedestrians this close to the ego's front at a listing are watched until the next one; the farther ones cannot
# touch it before the ego and they close FAR_PERSON_CLEAR (below); past that the road users are listed afresh.
PERSON_WATCH = 25.0
FAR_PERSON_CLEAR = PERSON_WATCH - EGO_LENGTH / 2 - PEDESTRIAN_TOUCH
# Beyond what their speed explains, SUMO moves road users by jumps of its own: a pedestrian stepping onto the
# next lane or walking area jumps sideways (PEDESTRIAN_JUMP, once per watch: its displacement over k steps stays
# within it plus k steps of walking); a vehicle's front jumps where lane shapes do not quite meet at a junction
# (VEHICLE_JUMP), and moves sideways in a lane change, at most a lane (< 4.5 m) over --lanechange.duration
# (VEHICLE_LATERAL per step). These are geometry, not types: test_*_stay_within_the_motion_bounds checks them.
PEDESTRIAN_JUMP = 4.0
VEHICLE_JUMP = 1.0
VEHICLE_LATERAL = 0.3
assert VEHICLE_LATERAL >= 4.5 * DT / LANE_CHANGE_DURATION - 1e-9
# An upper bound on any vehicle's `touch` (see vehicle_touch) for vehicles never measured (those beyond
# SENSOR_RANGE): a 20 m x 3 m vehicle, longer than SUMO's default road vehicles (a trailer is 16.5 m).
LONGEST_TOUCH = 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(20.0, 3.0) + 20.0)
# The paper rule's front-bumper distance thresholds (m) by the other vehicle's bearing from the ego's heading:
# ahead within 10 degrees, behind within 10 degrees, and any other bearing (FNI-RL's check_collision).
PAPER_FRONT, PAPER_REAR, PAPER_SIDE = 2.0, 1.5, 1.0
PAPER_CHECK_STEPS = 10  # checked once per simulated second, as the paper's 1 s steps


@dataclass(frozen=True)
class MotionBounds:
    """How far SUMO can move the background road users of a scenario, from the types it declares."""

    vehicle_accel: float  # m/s²: the largest `accel` of the vehicle types (Krauss never speeds up faster)
    vehicle_speed_cap: float  # m/s: the largest `maxSpeed` (SUMO's default where a type sets none)
    walker_step: float  # m per simulation step: the fastest walking speed the person type allows, times DT

    def vehicle_reach(self, k: int, speed: float) -> float:
        """At most how far a vehicle's front gets in k steps from where it was at `speed`: SUMO's Euler update
        moves it by at most k*DT*speed + accel*DT²*k(k+1)/2 <= t*speed + accel*t² along its path (t = k*DT),
        plus the lateral and junction jumps."""
        t = k * DT
        return t * speed + self.vehicle_accel * t * t + VEHICLE_LATERAL * k + VEHICLE_JUMP

    def walker_reach(self, k: int) -> float:
        """At most how far a pedestrian gets in k steps from where it was."""
        return PEDESTRIAN_JUMP + k * self.walker_step


def declared_bounds(libsumo: ModuleType, layout: SumoLayout) -> MotionBounds:
    """The bounds of the running simulation's declared types (demand.declared_types): each vehicle type's
    accel and maxSpeed as SUMO loaded them (its defaults filled in); a walker's top speed desiredMaxSpeed times
    the upper end of its speedFactor distribution, capped by the type's maxSpeed."""
    vehicles, persons = declared_types(layout)
    vt = libsumo.vehicletype
    walker = 0.0
    for t in persons:
        top = vt.getMaxSpeed(t.id)
        if t.desired_max_speed is not None:
            top = min(top, t.desired_max_speed * t.speed_factor_max)
        walker = max(walker, top)
    return MotionBounds(
        vehicle_accel=max(vt.getAccel(t.id) for t in vehicles),
        vehicle_speed_cap=max(vt.getMaxSpeed(t.id) for t in vehicles),
        walker_step=walker * DT,
    )


def vehicle_touch(length: float, width: float) -> float:
    """How far a vehicle's front bumper can be from the ego's centre while the two footprints overlap:
    overlapping rectangles have centres at most the sum of their half-diagonals apart (rectangles_overlap's
    first test), and its front is half its length from its centre."""
    return 0.5 * (math.hypot(EGO_LENGTH, EGO_WIDTH) + math.hypot(length, width) + length)


class VehicleSizes:
    """(length, width, half the length, touch) of each vehicle, read once per episode."""

    def __init__(self, libsumo: ModuleType):
        self._vehicle = libsumo.vehicle
        self.start()

    def start(self) -> None:
        """A new episode: vehicle ids are reused."""
        self.known: dict[str, tuple[float, float, float, float]] = {}

    def of(self, vid: str) -> tuple[float, float, float, float]:
        size = self.known.get(vid)
        if size is None:
            length, width = self._vehicle.getLength(vid), self._vehicle.getWidth(vid)
            size = self.known[vid] = (length, width, 0.5 * length, vehicle_touch(length, width))
        return size


def ego_footprint(ego: EgoReading) -> tuple[float, float, float, float, float]:
    return (ego.x, ego.y, ego.heading, EGO_LENGTH, EGO_WIDTH)


def vehicle_footprint(front: tuple[float, float], angle: float, length: float, width: float) -> tuple:
    """The oriented rectangle of a vehicle whose front bumper is at `front`, SUMO angle `angle`."""
    h = (90.0 - angle) * DEGREE
    x, y = front
    return (x - math.cos(h) * 0.5 * length, y - math.sin(h) * 0.5 * length, h, length, width)


def pedestrian_footprint(position: tuple[float, float], angle: float) -> tuple:
    return (position[0], position[1], (90.0 - angle) * DEGREE, PEDESTRIAN_SIZE, PEDESTRIAN_SIZE)


def every_hit(
    me: tuple, vehicles: Iterable[tuple[str, tuple]], persons: Iterable[tuple[str, tuple]], skip: set[str] | tuple[()]
) -> list[tuple[str, str]]:
    """(id, kind) of every road user whose footprint overlaps the ego's `me`, of (id, footprint) pairs: the
    plain check, with nothing skipped but `skip`. Vehicles first, each kind by id."""
    hits = sorted((vid, VEHICLE) for vid, fp in vehicles if vid not in skip and rectangles_overlap(me, fp))
    return hits + sorted((pid, PEDESTRIAN) for pid, fp in persons if pid not in skip and rectangles_overlap(me, fp))


def paper_rule_hit(ego_front: tuple[float, float], heading: float, others: list[tuple[float, float]]) -> str:
    """The paper's (FNI-RL's) distance rule: "front", "rear" or "side" where the nearest front bumper in that
    zone is nearer to the ego's front bumper than the zone's threshold, else "". Zones are by bearing from the
    ego's heading (FNI-RL takes them in the map frame; its ego drives along the map's axes, where they agree)."""
    nearest = {"front": math.inf, "rear": math.inf, "side": math.inf}
    ex, ey = ego_front
    for x, y in others:
        d = math.hypot(x - ex, y - ey)
        bearing = abs(math.degrees((math.atan2(y - ey, x - ex) - heading + math.pi) % (2 * math.pi) - math.pi))
        zone = "front" if bearing <= 10.0 else "rear" if bearing >= 170.0 else "side"
        nearest[zone] = min(nearest[zone], d)
    for zone, limit in (("front", PAPER_FRONT), ("rear", PAPER_REAR), ("side", PAPER_SIDE)):
        if nearest[zone] < limit:
            return zone
    return ""


class CollisionWatch:
    """The road users the geometric check reads between listings, with how near each was to touching the ego.

    Vehicles: (distance of its front from the ego's centre at the listing minus its touch, id, speed), nearest
    first, with the fastest of those speeds and how near any other vehicle can be (the same measure).
    Pedestrians: (id, distance from the ego's centre minus PEDESTRIAN_TOUCH) for those within PERSON_WATCH of
    its front, with the least of those distances. `origin` is the ego's centre and step at the listing.
    """

    def __init__(
        self,
        libsumo: ModuleType,
        calls: LibsumoCalls,
        sizes: VehicleSizes,
        list_users: Callable[[EgoReading, int], object],
        walkers: bool,
    ):
        self._sumo, self._calls, self._sizes = libsumo, calls, sizes
        self._list_users, self._walkers = list_users, walkers
        self.bounds: MotionBounds | None = None

    def start(self, bounds: MotionBounds) -> None:
        """A new episode, whose road users move within `bounds`; nothing watched until the first listing."""
        self.bounds = bounds
        self.relisted(0.0, 0.0, 0, [], 0.0, math.inf, [], math.inf)

    def relisted(
        self,
        cx: float,
        cy: float,
        step: int,
        vehicles: list[tuple[float, str, float]],
        top_speed: float,
        far_vehicle_clear: float,
        persons: list[tuple[str, float]],
        person_slack: float,
    ) -> None:
        """Watch from a listing (vehicles already sorted, nearest first)."""
        self.origin = (cx, cy, step)
        self.vehicles, self._top_speed, self._far_vehicle_clear = vehicles, top_speed, far_vehicle_clear
        self.persons, self._person_slack = persons, person_slack

    def hits(self, ego: EgoReading, step: int, skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """(id, kind) of the road users whose footprint overlaps the ego's, of those that may have come close
        enough since the last listing (read with getters; the vehicles first, by id). Vehicle positions are
        front bumpers; most users are rejected on the distance alone."""
        cx, cy = ego.x, ego.y
        ox, oy, listed_at = self.origin
        k = step - listed_at
        moved = math.hypot(cx - ox, cy - oy)  # the ego's centre since the listing
        t = k * DT
        bounds = self.bounds
        assert bounds is not None, "start() first"
        spread = bounds.vehicle_reach(k, 0.0)  # every vehicle's reach but k*DT*v
        departed = self._calls.vehicles_departed()
        if departed:
            self._watch_departures(departed, ox, oy)
        if self._far_vehicle_clear <= moved + t * bounds.vehicle_speed_cap + spread or (
            self._walkers and FAR_PERSON_CLEAR <= moved + bounds.walker_reach(k)
        ):
            self._list_users(ego, step)  # a road user not watched might be near by now: watch afresh from here
            moved, k, t, spread = 0.0, 0, 0.0, VEHICLE_JUMP
        me = ego_footprint(ego)
        hits = []
        watched = self.vehicles
        reach = moved + spread  # how much nearer a watched vehicle can be, but for t * its speed
        top = reach + t * self._top_speed  # ... and at most this much nearer
        if watched and watched[0][0] <= top:  # (nearest first)
            hits = self._vehicle_hits(me, reach, top, t, skip)
        if self.persons:
            # how much closer a pedestrian can be than it was at the listing (ego's and its own displacement)
            reach = moved + bounds.walker_reach(k) + 1e-6
            if self._person_slack <= reach:
                hits += self._pedestrian_hits(me, reach, skip)
        return hits

    def _vehicle_hits(
        self, me: tuple, reach: float, top: float, t: float, skip: set[str] | tuple[()]
    ) -> list[tuple[str, str]]:
        """The watched vehicles (read with getters) whose footprint overlaps the ego's `me`, of those within
        `reach` + t * their speed (at most `top`) of touching it at the listing, sorted by id (the order SUMO
        lists vehicles in)."""
        get_pos, get_angle = self._calls.vehicles[:2]
        cx, cy = me[0], me[1]
        sizes = self._sizes.known
        hits = []
        for clear, vid, speed in self.vehicles:
            if clear > top:
                break  # nearest first: none of the rest can reach either
            if clear > reach + t * speed or vid in skip:
                continue
            try:
                x, y = get_pos(vid)
            except self._sumo.TraCIException:  # it left the simulation since the listing
                continue
            length, width, _, touch = sizes[vid]
            if (x - cx) ** 2 + (y - cy) ** 2 > touch * touch:  # its front farther from our centre than can touch
                continue
            h = (90.0 - get_angle(vid)) * DEGREE  # its angle, read only when this close
            footprint = (x - math.cos(h) * 0.5 * length, y - math.sin(h) * 0.5 * length, h, length, width)
            if rectangles_overlap(me, footprint):
                hits.append((vid, VEHICLE))
        if len(hits) > 1:
            hits.sort()
        return hits

    def _watch_departures(self, departed, ox: float, oy: float) -> None:
        """Watch the vehicles that entered this step, measured from the watch's origin like the listed ones
        (their reach is counted from the listing, which only overstates it)."""
        get_pos, _, get_speed = self._calls.vehicles[:3]
        watched = self.vehicles
        for vid in departed:
            if vid == EGO_ID:
                continue
            x, y = get_pos(vid)
            speed = get_speed(vid)
            touch = self._sizes.of(vid)[3]
            bisect.insort(watched, (math.hypot(x - ox, y - oy) - touch, vid, speed))
            if speed > self._top_speed:
                self._top_speed = speed

    def _pedestrian_hits(self, me: tuple, reach: float, skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """The watched pedestrians (read with getters) whose footprint overlaps the ego's `me`, of those within
        `reach` of touching it at the listing."""
        get_pos, get_angle = self._calls.persons[:2]
        cx, cy = me[0], me[1]
        touch2 = PEDESTRIAN_TOUCH * PEDESTRIAN_TOUCH
        hits = []
        for pid, slack in self.persons:
            if slack > reach:
                continue
            try:
                x, y = get_pos(pid)
            except self._sumo.TraCIException:  # arrived since the last listing
                continue
            dx, dy = x - cx, y - cy
            if dx * dx + dy * dy > touch2 or pid in skip:
                continue
            if rectangles_overlap(me, (x, y, (90.0 - get_angle(pid)) * DEGREE, PEDESTRIAN_SIZE, PEDESTRIAN_SIZE)):
                hits.append((pid, PEDESTRIAN))
        return hits


class CollisionChecks:
    """This step's collision (and, under the paper model, overlap) events for the ego."""

    def __init__(
        self,
        libsumo: ModuleType,
        calls: LibsumoCalls,
        model: str,
        watch: CollisionWatch,
        sizes: VehicleSizes,
        reference: bool = False,
    ):
        self._sumo, self._calls, self.model, self.watch, self._sizes = libsumo, calls, model, watch, sizes
        self.reference = reference
        self.sumo_reported: Callable[[], tuple] = calls.collisions  # SUMO's collision list of this step

    def events(self, ego: EgoReading, step: int) -> list[Event]:
        """SUMO's collisions of the ego, then the geometric hits of the other road users, then the paper rule's
        (checked only on steps where SUMO reported none)."""
        events: list[Event] = []
        hit: set[str] | tuple[()] = ()
        collisions = self.sumo_reported()  # an empty tuple nearly every step
        if collisions:
            hit = set()
            for c in collisions:
                if c.collider == EGO_ID or c.victim == EGO_ID:
                    other = c.victim if c.collider == EGO_ID else c.collider
                    hit.add(other)
                    events.append(Event(COLLISION, f"sumo:{c.type}", other))
        overlap = COLLISION if self.model == "physical" else OVERLAP
        hits = self.every_hit(ego, hit) if self.reference else self.watch.hits(ego, step, hit)
        for uid, kind in hits:
            events.append(Event(overlap, f"geometry:{kind}", uid))
        if self.model == "paper" and step % PAPER_CHECK_STEPS == 0 and not hit:
            zone = self.paper_rule(ego)
            if zone:
                events.append(Event(COLLISION, f"paper:{zone}"))
        return events

    def every_hit(self, ego: EgoReading, skip: set[str] | tuple[()]) -> list[tuple[str, str]]:
        """The reference check: every vehicle and pedestrian of the simulation read and tested (every_hit)."""
        v, p = self._sumo.vehicle, self._sumo.person
        vehicles = [
            (vid, vehicle_footprint(v.getPosition(vid), v.getAngle(vid), *self._sizes.of(vid)[:2]))
            for vid in v.getIDList()
            if vid != EGO_ID
        ]
        persons = [(pid, pedestrian_footprint(p.getPosition(pid), p.getAngle(pid))) for pid in p.getIDList()]
        return every_hit(ego_footprint(ego), vehicles, persons, skip)

    def paper_rule(self, ego: EgoReading) -> str:
        """The zone whose threshold the paper's distance rule finds broken this step, or "" (paper_rule_hit)."""
        get_pos = self._calls.vehicles[0]
        others = [get_pos(vid) for vid in self._calls.vehicles[4]() if vid != EGO_ID]
        return paper_rule_hit(ego.front, ego.heading, others)
