"""The paper's state vector (§IV-B), built from a Frame, the same for every backend.

Layout (indices are fixed, see ``ObservationLayout``):
  0..23  six sectors x (d, phi, v, theta) in the order front, rear, front-left, rear-left, front-right, rear-right
  24, 25 v_ego, theta_ego
  26     d_goal                      (scenarios with a goal feature)
  26/27, 27/28  d_tl, z_tl           (scenarios with traffic lights; after d_goal)

Sectors are ego-relative: a road user is transformed into the ego's frame (x forward, y left). Users whose
lateral offset is within ``LANE_BAND`` of the ego's centre line are front/rear; the others are left or right,
and each side splits into front (ahead of the ego's centre) and rear. A band, not an angle, so a car in the
adjacent lane 40 m ahead is "front-left", as a driver would say, rather than "front". One user within
``SENSOR_RANGE`` of each sector fills it (`sector_users`): the nearest (the paper's rule, ``"nearest"``), or, in
the SUMO scenarios (``ScenarioSpec.sector_choice = "soonest"``), the one that would reach the ego soonest,
distance / (closing speed + CLOSING_FLOOR), a road user just passing by last. Measured on IDM's collisions
(docs/results/scenarios.md), the nearest rule hid the car that then hit the ego behind the one just passing it
(an oncoming platoon at a left turn) or behind a car standing at its stop line; with no one closing in, both
rules pick the nearest. On a curve a straight band puts the car ahead in the ego's own lane into a side
sector, where a farther user on another road can take its place: on S4's roundabout that hid 10 of 63 IDM
collision partners. ``ScenarioSpec.sector_band = "arc"`` measures the lateral offset from the arc through the
ego that a road user heading within ARC_MAX_HEADING of the ego's direction lies on (`lateral_offset`).
An empty sector reads "far and still" (d = 1, v = -1, phi = theta = 0). Pedestrians are road users like any
other.

Normalisation (all in about [-1, 1]):
  d     = 2 * min(dist, 200) / 200 - 1          phi   = bearing in ego frame / pi
  v     = 2 * min(speed, 2 v_max) / (2 v_max) - 1 theta = (heading_i - heading_ego) wrapped / pi
  v_ego as v; theta_ego = map-frame heading / pi; d_goal = 2 min(d_goal, d_max)/d_max - 1
  d_tl  = as d (no light ahead: 1);  z_tl = red 1, yellow 0, green or none -1
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gtr2l.scenarios.frame import Frame, wrap_angle
from gtr2l.scenarios.spec import ScenarioSpec

SENSOR_RANGE = 200.0
LANE_BAND = 2.0  # metres either side of the ego's centre line that count as "its lane"
SECTORS = ("front", "rear", "front_left", "rear_left", "front_right", "rear_right")
FEATURES_PER_USER = 4
EMPTY_SECTOR = (1.0, 0.0, -1.0, 0.0)
LIGHT_PHASE = {"r": 1.0, "y": 0.0, "g": -1.0}
CLOSING_FLOOR = 1.0  # m/s added to the closing speed in the "soonest" choice: with no one closing, nearest first
PASSING_TIME, PASSING_MISS = 1.0, 2.5  # s, m: a road user passing the ego by (see _soonest_key)
PASSING_RANK = 1e6  # added to a passing road user's rank: it fills a sector only when no one else is there
ARC_MAX_HEADING = math.radians(60.0)  # "arc" band: only users heading roughly the ego's way follow its arc


@dataclass(frozen=True)
class ObservationLayout:
    """Where each feature lives in the vector, and how distances were scaled (the barrier needs both)."""

    dim: int
    distance_indices: tuple[int, ...]  # the d feature of each sector
    speed_indices: tuple[int, ...]  # the v feature of each sector
    speed_index: int  # v_ego
    goal_index: int | None
    light_distance_index: int | None
    light_phase_index: int | None
    v_max: float  # speed feature f <-> (f + 1) * v_max m/s
    sensor_range: float = SENSOR_RANGE  # distance feature d <-> (d + 1) / 2 * sensor_range metres

    @staticmethod
    def for_spec(spec: ScenarioSpec) -> "ObservationLayout":
        goal = 26 if spec.has_goal_feature else None
        light0 = 26 + int(spec.has_goal_feature) if spec.has_light_feature else None
        return ObservationLayout(
            dim=spec.obs_dim,
            distance_indices=tuple(FEATURES_PER_USER * i for i in range(len(SECTORS))),
            speed_indices=tuple(FEATURES_PER_USER * i + 2 for i in range(len(SECTORS))),
            speed_index=24,
            goal_index=goal,
            light_distance_index=light0,
            light_phase_index=None if light0 is None else light0 + 1,
            v_max=spec.v_max,
        )


def _clip(x: float, top: float) -> float:
    """min(max(x, 0.0), top), written out (the same value for every float, NaN and -0.0 included, without
    two builtin calls: the observation clips a dozen values per step)."""
    return 0.0 if x < 0.0 else (top if x > top else x)


def normalised_distance(metres: float) -> float:
    return 2.0 * _clip(metres, SENSOR_RANGE) / SENSOR_RANGE - 1.0


def distance_to_metres(feature: np.ndarray | float) -> np.ndarray | float:
    """Inverse of the d normalisation (feature -1 -> 0 m, 1 -> 200 m)."""
    return (np.asarray(feature) + 1.0) * 0.5 * SENSOR_RANGE


def _speed_feature(speed: float, v_max: float) -> float:
    top = 2.0 * v_max
    return 2.0 * _clip(speed, top) / top - 1.0


def _soonest_key(rx: float, ry: float, dist: float, vx: float, vy: float) -> float:
    """The "soonest" rank of a road user at (rx, ry) from the ego moving at (vx, vy) relative to it: distance /
    (closing speed + CLOSING_FLOOR), after every other user when it is passing by (it reaches its closest point
    within PASSING_TIME and stays more than PASSING_MISS away: the car alongside, not the one behind it)."""
    v2 = vx * vx + vy * vy
    closing = -(vx * rx + vy * ry) / dist
    key = dist / ((closing if closing > 0.0 else 0.0) + CLOSING_FLOOR)
    if v2 > 0.0:
        t_cpa = -(rx * vx + ry * vy) / v2
        if 0.0 <= t_cpa < PASSING_TIME and math.hypot(rx + vx * t_cpa, ry + vy * t_cpa) > PASSING_MISS:
            key += PASSING_RANK
    return key


def lateral_offset(dx: float, dy: float, relative_heading: float, band: str = "straight") -> float:
    """How far left (m) of the ego's path a road user at (dx forward, dy left) lies, that path being the ego's
    centre line ("straight"), or ("arc") the circle tangent to the ego's heading on which a road user heading
    `relative_heading` (wrapped, within ARC_MAX_HEADING) would drive the ego's way: a point of that circle at
    forward distance dx lies dx * tan(relative_heading / 2) to the left."""
    if band == "arc" and abs(relative_heading) < ARC_MAX_HEADING:
        return dy - dx * math.tan(0.5 * relative_heading)
    return dy


def sector_users(frame: Frame, choice: str = "nearest", band: str = "straight") -> list[tuple[int, float] | None]:
    """For each sector, (actor index, distance) of the road user that fills it, or None.

    A road user (dx forward, dy left of the ego's centre) is front/rear when its `lateral_offset` (`band`) is
    within LANE_BAND, else front-left/rear-left (offset > 0) or front-right/rear-right; front when dx >= 0.
    `choice` "nearest" keeps the nearest of each sector; "soonest" the one with the least distance / (closing
    speed + CLOSING_FLOOR), closing speed being how fast the distance between it and the ego shrinks.
    """
    ego = frame.ego
    ex, ey = ego.x, ego.y
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    ns = -s
    soonest, arc = choice == "soonest", band == "arc"
    evx, evy = ego.speed * c, ego.speed * s
    hypot, sensor_range, lane_band = math.hypot, SENSOR_RANGE, LANE_BAND  # locals: this loop runs per road user
    best: list[tuple[int, float] | None] = [None] * len(SECTORS)
    keys = [math.inf] * len(SECTORS)
    for i, a in enumerate(frame.actors):
        rx, ry = a.x - ex, a.y - ey
        dist = hypot(rx, ry)
        if dist > sensor_range:
            continue
        key = dist
        if soonest and dist > 0.0:
            key = _soonest_key(rx, ry, dist, a.speed * math.cos(a.heading) - evx, a.speed * math.sin(a.heading) - evy)
        dx, dy = c * rx + s * ry, ns * rx + c * ry
        if arc:
            dy = lateral_offset(dx, dy, wrap_angle(a.heading - ego.heading), band)
        if -lane_band <= dy <= lane_band:
            k = 0 if dx >= 0.0 else 1
        elif dy > 0.0:
            k = 2 if dx >= 0.0 else 3
        else:
            k = 4 if dx >= 0.0 else 5
        if key < keys[k]:
            best[k], keys[k] = (i, dist), key
    return best


def road_user_features(ego, user, dist: float, v_max: float) -> tuple[float, float, float, float]:
    """One road user's four features (distance, bearing, speed, relative heading), `dist` metres from the ego."""
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    rx, ry = user.x - ego.x, user.y - ego.y
    bearing = math.atan2(-s * rx + c * ry, c * rx + s * ry)
    return (
        normalised_distance(dist),
        bearing / math.pi,
        _speed_feature(user.speed, v_max),
        wrap_angle(user.heading - ego.heading) / math.pi,
    )


def build_observation(frame: Frame, spec: ScenarioSpec) -> np.ndarray:
    """The state vector of the paper for this frame (float32, shape (spec.obs_dim,))."""
    ego = frame.ego
    heading, v_max, actors = ego.heading, spec.v_max, frame.actors
    values: list[float] = []  # in layout order; one conversion to float32 costs less than a numpy write per value
    for hit in sector_users(frame, spec.sector_choice, spec.sector_band):
        values += EMPTY_SECTOR if hit is None else road_user_features(ego, actors[hit[0]], hit[1], v_max)
    values += (_speed_feature(ego.speed, v_max), wrap_angle(heading) / math.pi)
    if spec.has_goal_feature:
        gd = _clip(frame.goal_distance, spec.d_max)
        values.append(2.0 * gd / spec.d_max - 1.0)
    if spec.has_light_feature:
        light = frame.next_light()
        values.append(1.0 if light is None else normalised_distance(light.distance))
        values.append(-1.0 if light is None else LIGHT_PHASE.get(light.state, -1.0))
    obs = np.array(values, dtype=np.float32)
    assert obs.shape == (spec.obs_dim,), "the feature list and ScenarioSpec.obs_dim disagree"
    return obs
