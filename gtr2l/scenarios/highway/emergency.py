"""Which emergency an episode gets, when it may fire, and the situation that fires it.

Every episode has one emergency, drawn from its seed (`EmergencyPlan`): its kind, the time from which it is armed,
and the actor's parameters. Once armed, it fires at the first simulation step at which the traffic around the ego
allows it (the trigger is relative to the ego, so it happens to whoever drives):

- ``stop``: the vehicle directly ahead of the ego in its lane, `STOP_GAP` metres ahead (bumper to bumper) and
  moving, brakes hard to a standstill;
- ``cut_in``: a vehicle in a lane next to the ego's, whose rear is `cut_in_gap` metres ahead of the ego's front,
  with room in front of the ego, steers into the ego's lane and then brakes. A vehicle passing through that slot
  does it at once; otherwise the vehicle next to the ego nearest to the slot lines up for it (adjusting its
  speed, `CutInVehicle` approach phase) and cuts in when it gets there.

`EmergencyRecord` says what happened (kind, armed and fired times, actor, gap and speeds at firing); the backend
exposes it as ``backend.emergency`` and reports an ``Event(EMERGENCY, detail=kind, actor_id=...)`` when it fires.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STOP = "stop"
CUT_IN = "cut_in"
KINDS = (STOP, CUT_IN)

ARM_TIME = (8.0, 30.0)  # s after reset: the emergency is armed at a time drawn uniformly from this range
STOP_GAP = (6.0, 40.0)  # m, bumper gap to the lead vehicle for a sudden stop
STOP_DECEL = (6.0, 8.0)  # m/s², the stopping vehicle's braking
STOP_HOLD = (4.0, 7.0)  # s standing still before driving on
CUT_IN_GAP = (2.0, 9.0)  # m, gap from the ego's front to the cutting vehicle's rear when it starts
CUT_IN_DECEL = (2.0, 4.0)  # m/s², braking once in the ego's lane
CUT_IN_BRAKE = (1.0, 2.0)  # s of that braking
CUT_IN_MAX_DV = 3.0  # m/s: the cutting vehicle is about as fast as the ego when it starts
CUT_IN_ROOM = 5.0  # m of free lane left ahead of the cutting vehicle once it is in (the gap it cuts into)
APPROACH_RANGE = 60.0  # m: a vehicle this close to the cut-in slot may line up for it
APPROACH_TIMEOUT = 20.0  # s: an approach that has not reached the slot by then is given up
APPROACH_SWITCH = 10.0  # m: another vehicle this much nearer to the slot takes over the approach
MIN_ACTOR_SPEED = 5.0  # m/s: a crawling vehicle neither "stops suddenly" nor "cuts in"


@dataclass(frozen=True)
class EmergencyPlan:
    """The episode's emergency, fixed by the seed before anything moves."""

    kind: str  # STOP | CUT_IN
    arm_time: float  # s
    decel: float  # m/s², the actor's braking
    duration: float  # s: standstill time (stop) or braking time (cut-in)
    cut_in_gap: float  # m (cut-in only)

    @staticmethod
    def draw(rng: np.random.Generator, kind: str | None = None) -> "EmergencyPlan":
        """Draw a plan; `kind` None picks stop or cut-in with equal probability."""
        drawn_kind = KINDS[int(rng.integers(len(KINDS)))]
        arm = float(rng.uniform(*ARM_TIME))
        stop_decel, stop_hold = float(rng.uniform(*STOP_DECEL)), float(rng.uniform(*STOP_HOLD))
        cut_decel, cut_brake = float(rng.uniform(*CUT_IN_DECEL)), float(rng.uniform(*CUT_IN_BRAKE))
        gap = float(rng.uniform(*CUT_IN_GAP))
        kind = kind or drawn_kind  # every draw is made either way, so forcing a kind changes nothing else
        if kind == STOP:
            return EmergencyPlan(STOP, arm, stop_decel, stop_hold, gap)
        return EmergencyPlan(CUT_IN, arm, cut_decel, cut_brake, gap)


@dataclass
class EmergencyRecord:
    """What the episode's emergency did (for evaluation, the HUD and recordings)."""

    kind: str
    armed_at: float
    fired_at: float | None = None  # s; None while it has not fired
    actor_id: str = ""
    gap: float = float("nan")  # m, bumper gap between the ego and the actor when it fired
    ego_speed: float = float("nan")
    actor_speed: float = float("nan")

    @property
    def fired(self) -> bool:
        return self.fired_at is not None


def bumper_gap(ego, other) -> float:
    """Metres from the ego's front bumper to `other`'s rear bumper along the ego's lane."""
    return float(ego.lane_distance_to(other)) - 0.5 * (ego.LENGTH + other.LENGTH)


def _unscripted(vehicle) -> bool:
    from gtr2l.scenarios.highway.vehicles import TrafficVehicle

    return type(vehicle) is TrafficVehicle


def _free(vehicle) -> bool:
    """A vehicle that may become an emergency actor now: ordinary traffic, in its lane, really moving."""
    return _unscripted(vehicle) and not vehicle.changing_lane and vehicle.speed >= MIN_ACTOR_SPEED


def stop_actor(road, ego):
    """The lead vehicle that may stop suddenly now, and its gap; (None, nan) when there is none."""
    if ego.lane_change_state() != 0:
        return None, float("nan")
    front, _ = road.neighbour_vehicles(ego, ego.target_lane_index)
    if front is None or not _free(front):
        return None, float("nan")
    gap = bumper_gap(ego, front)
    return (front, gap) if STOP_GAP[0] <= gap <= STOP_GAP[1] else (None, float("nan"))


def cut_in_actor(road, ego, wanted_gap: float, dt: float, eligible=_free):
    """An eligible adjacent vehicle whose rear is `wanted_gap` ahead of the ego, with room to cut in, and its gap.

    The gap changes by |dv|*dt a step, so the band is that wide: a vehicle passing through the slot is caught.
    """
    if ego.lane_change_state() != 0:
        return None, float("nan")
    lane = ego.target_lane_index
    leader, _ = road.neighbour_vehicles(ego, lane)
    room = bumper_gap(ego, leader) if leader is not None else float("inf")
    best, best_gap = None, float("nan")
    for side in road.network.side_lanes(lane):
        v, _ = road.neighbour_vehicles(ego, side)
        if v is None or not eligible(v):
            continue
        gap = bumper_gap(ego, v)
        if abs(gap - wanted_gap) > 1.0 + abs(v.speed - ego.speed) * dt:
            continue
        if abs(v.speed - ego.speed) > CUT_IN_MAX_DV or room < gap + v.LENGTH + CUT_IN_ROOM:
            continue
        if best is None or abs(gap - wanted_gap) < abs(best_gap - wanted_gap):
            best, best_gap = v, gap
    return best, best_gap


def approach_actor(road, ego, wanted_gap: float):
    """The ordinary vehicle next to the ego nearest to the cut-in slot (within APPROACH_RANGE) that can get there:
    one behind the slot needs its own leader far enough ahead of the slot for its IDM headway at the ego's speed."""
    lane = ego.target_lane_index
    best, best_d = None, APPROACH_RANGE
    for v in road.vehicles:
        if v is ego or not _free(v) or v.lane_index not in road.network.side_lanes(lane):
            continue
        gap = bumper_gap(ego, v)
        if gap < wanted_gap:
            front, _ = road.neighbour_vehicles(v, v.lane_index)
            headway = v.DISTANCE_WANTED + v.TIME_WANTED * ego.speed
            if front is not None and bumper_gap(ego, front) < wanted_gap + v.LENGTH + headway:
                continue
        if abs(gap - wanted_gap) < best_d:
            best, best_d = v, abs(gap - wanted_gap)
    return best


def is_beside(road, ego, vehicle) -> bool:
    """Is `vehicle` in a lane next to the ego's (and within APPROACH_RANGE)?"""
    return (vehicle.lane_index in road.network.side_lanes(ego.target_lane_index)
            and abs(ego.lane_distance_to(vehicle)) < APPROACH_RANGE)
