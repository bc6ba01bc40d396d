"""Which emergency an episode gets, when it may fire, and the situation that fires it.

Every episode has one emergency, drawn from its seed (`EmergencyPlan`): its kind, the time from which it is armed,
and the actor's parameters. Once armed, it fires at the first simulation step at which the traffic around the ego
allows it (the trigger is relative to the ego, so it happens to whoever drives):

- ``stop``: the vehicle directly ahead of the ego in its lane, `STOP_GAP` metres ahead (bumper to bumper) and
  moving, brakes hard to a standstill, stands a few seconds, drives on;
- ``cut_in``: a vehicle in a lane next to the ego's, `cut_in_dv` m/s slower than the ego, whose rear is
  `cut_in_gap` metres ahead of the ego's front, with room in front of the ego, steers abruptly into the ego's
  lane and brakes. A vehicle passing through that slot at about that speed does it at once; otherwise the vehicle
  beside the ego nearest to the slot lines up for it (`CutInVehicle`: approach, then drift back at `cut_in_dv`)
  and cuts in when it gets there.

The cut-in gap is short but avoidable by construction: it is what a driver needs who starts braking at `a_max`
within one decision interval of the cut-in's start (`REACTION` s) to shed the speed difference against the
actor's braking (`avoidance_gap`), plus a margin drawn from `CUT_IN_MARGIN`. A driver who only brakes once the
vehicle is in its lane has lost about a second of that and often collides.

`EmergencyRecord` says what happened (kind, armed and fired times, actor, gap and speeds at firing); the backend
exposes it as ``backend.emergency`` and reports an ``Event(EMERGENCY, detail=kind, actor_id=...)`` when it fires.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

STOP = "stop"
CUT_IN = "cut_in"
KINDS = (STOP, CUT_IN)

ARM_TIME = (5.0, 25.0)  # s after reset: the emergency is armed at a time drawn uniformly from this range
STOP_GAP = (6.0, 40.0)  # m, bumper gap to the lead vehicle for a sudden stop
STOP_DECEL = (6.0, 8.0)  # m/s², the stopping vehicle's braking
STOP_HOLD = (4.0, 7.0)  # s standing still before driving on
CUT_IN_DV = (2.0, 5.0)  # m/s the cutting vehicle is slower than the ego when it starts
CUT_IN_DV_TOLERANCE = 1.5  # m/s either side of the planned speed difference
CUT_IN_MARGIN = (0.0, 3.0)  # m of gap beyond the avoidance gap
CUT_IN_DECEL = (1.0, 3.0)  # m/s², braking once in the ego's lane
CUT_IN_BRAKE = (1.0, 2.0)  # s of that braking
STAGE_TIME = 2.0  # s: a vehicle lining up for the slot settles this long (at cut_in_dv) ahead of it, then drifts back
REACTION = 0.5  # s, one decision interval: an attentive driver brakes within it
CUT_IN_ROOM = 5.0  # m of free lane left ahead of the cutting vehicle once it is in (the gap it cuts into)
APPROACH_RANGE = 60.0  # m: a vehicle this close to the cut-in slot may line up for it
APPROACH_TIMEOUT = 20.0  # s: an approach that has not reached the slot by then is given up
MISSED_BY = 3.0  # m: a vehicle that drifted this far past the slot without cutting in is given up
APPROACH_SWITCH = 10.0  # m: another vehicle this much nearer to the slot takes over the approach
MIN_ACTOR_SPEED = 5.0  # m/s: a crawling vehicle neither "stops suddenly" nor "cuts in"


def avoidance_gap(dv: float, actor_decel: float, a_max: float) -> float:
    """Metres closed before the speed difference `dv` is gone, braking at `a_max` after REACTION s against an
    actor braking at `actor_decel` (< a_max): dv·t_r + dv² / (2 (a_max − actor_decel))."""
    dv = max(dv, 0.0)
    return dv * REACTION + dv * dv / (2.0 * (a_max - actor_decel))


@dataclass(frozen=True)
class EmergencyPlan:
    """The episode's emergency, fixed by the seed before anything moves."""

    kind: str  # STOP | CUT_IN
    arm_time: float  # s
    decel: float  # m/s², the actor's braking
    duration: float  # s: standstill time (stop) or braking time (cut-in)
    cut_in_gap: float  # m (cut-in only): avoidance gap + margin
    cut_in_dv: float  # m/s (cut-in only): ego speed - actor speed at the start

    @property
    def stage_gap(self) -> float:
        """Where a vehicle lining up for the cut-in waits, matching the ego's speed, before drifting back."""
        return self.cut_in_gap + STAGE_TIME * self.cut_in_dv

    @staticmethod
    def draw(rng: np.random.Generator, a_max: float, kind: str | None = None) -> "EmergencyPlan":
        """Draw a plan (the ego brakes at up to `a_max`); `kind` None picks stop or cut-in with equal odds."""
        drawn_kind = KINDS[int(rng.integers(len(KINDS)))]
        arm = float(rng.uniform(*ARM_TIME))
        stop_decel, stop_hold = float(rng.uniform(*STOP_DECEL)), float(rng.uniform(*STOP_HOLD))
        cut_decel, cut_brake = float(rng.uniform(*CUT_IN_DECEL)), float(rng.uniform(*CUT_IN_BRAKE))
        dv, margin = float(rng.uniform(*CUT_IN_DV)), float(rng.uniform(*CUT_IN_MARGIN))
        gap = avoidance_gap(dv, cut_decel, a_max) + margin
        kind = kind or drawn_kind  # every draw is made either way, so forcing a kind changes nothing else
        if kind == STOP:
            return EmergencyPlan(STOP, arm, stop_decel, stop_hold, gap, dv)
        return EmergencyPlan(CUT_IN, arm, cut_decel, cut_brake, gap, dv)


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


def free_actor(vehicle) -> bool:
    """A vehicle that may become an emergency actor now: ordinary traffic, settled in its lane, really moving."""
    return _unscripted(vehicle) and vehicle.settled and vehicle.speed >= MIN_ACTOR_SPEED


def stop_actor(road, ego):
    """The lead vehicle that may stop suddenly now, and its gap; (None, nan) when there is none."""
    if ego.lane_change_state() != 0:
        return None, float("nan")
    front, _ = road.neighbour_vehicles(ego, ego.target_lane_index)
    if front is None or not free_actor(front):
        return None, float("nan")
    gap = bumper_gap(ego, front)
    return (front, gap) if STOP_GAP[0] <= gap <= STOP_GAP[1] else (None, float("nan"))


def cut_in_actor(road, ego, plan: EmergencyPlan, dt: float, eligible=free_actor):
    """An eligible vehicle beside the ego in the planned slot (gap and speed difference), with room ahead of the
    ego to cut into, and its gap; (None, nan) when there is none.

    The gap changes by dv*dt a step, so the band is that wide: a vehicle drifting through the slot is caught.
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
        gap, dv = bumper_gap(ego, v), ego.speed - v.speed
        if abs(gap - plan.cut_in_gap) > 0.25 + abs(dv) * dt or abs(dv - plan.cut_in_dv) > CUT_IN_DV_TOLERANCE:
            continue
        if room < gap + v.LENGTH + CUT_IN_ROOM:
            continue
        if best is None or abs(gap - plan.cut_in_gap) < abs(best_gap - plan.cut_in_gap):
            best, best_gap = v, gap
    return best, best_gap


def approach_actor(road, ego, plan: EmergencyPlan):
    """The ordinary vehicle beside the ego nearest to the staging point (within APPROACH_RANGE) that can get there
    (one behind it needs its own leader far enough ahead for its IDM headway at the ego's speed); None also when
    there is no room in front of the ego to cut into."""
    lane, wanted_gap = ego.target_lane_index, plan.stage_gap
    leader, _ = road.neighbour_vehicles(ego, lane)
    if leader is not None and bumper_gap(ego, leader) < plan.cut_in_gap + leader.LENGTH + CUT_IN_ROOM:
        return None  # no room in front of the ego to cut into
    best, best_d = None, APPROACH_RANGE
    for v in road.vehicles:
        if v is ego or not free_actor(v) or v.lane_index not in road.network.side_lanes(lane):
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
    return (
        vehicle.lane_index in road.network.side_lanes(ego.target_lane_index)
        and abs(ego.lane_distance_to(vehicle)) < APPROACH_RANGE
    )
