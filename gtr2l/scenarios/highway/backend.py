"""Scenario 6 on highway-env: a straight multi-lane highway, IDM/MOBIL traffic, one emergency per episode.

The backend uses highway-env's `Road` (as `StraightHighway`, with a vectorised neighbour search), `RoadNetwork`,
`StraightLane` and vehicle classes directly (no gym env wrapper, no rendering): each `step` is one 0.1 s
simulation step of the traffic (act, then integrate the kinematic bicycle models), a collision check of the ego
against the others (highway-env's rectangle test; the traffic does not collide among itself, as in highway-env's
`highway-fast-v0`), the emergency trigger, and a Frame. The Frame lists every surrounding vehicle.

Coordinates are highway-env's and the Frame's at once: x along the road (east), y to the left (north); lane id 0
is the rightmost lane, at y = 0, and lane i has its centre at y = i * LANE_WIDTH. The ego starts at x = 0 and the
goal is `goal_distance` metres down the road.

Everything random comes from the episode seed: a numpy Generator draws the layout, speeds and the emergency plan,
another one is the road's `np_random` (highway-env draws behaviour parameters from it).
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import RoadNetwork

from gtr2l.scenarios.errors import ScenarioError
from gtr2l.scenarios.frame import (
    COLLISION,
    EMERGENCY,
    GOAL,
    VEHICLE,
    Control,
    EgoState,
    Event,
    Frame,
    Lane,
    RoadMap,
    RoadUser,
    wrap_angle,
)
from gtr2l.scenarios.highway import emergency as em
from gtr2l.scenarios.highway.road import StraightHighway
from gtr2l.scenarios.highway.vehicles import CutInVehicle, EgoVehicle, SuddenStopVehicle, TrafficVehicle

LANE_WIDTH = StraightLane.DEFAULT_WIDTH  # 4 m
SPEED_LIMIT = 25.0  # m/s (90 km/h) on every lane
EGO_TOP_SPEED = 30.0  # m/s, what the ego's engine allows
TARGET_SPEED_KMH = (40.0, 70.0)  # surrounding vehicles' random target speeds
VEHICLE_COUNT = (15, 25)  # surrounding vehicles per episode (inclusive)
EGO_SPEED = (13.0, 17.0)  # m/s at reset
SPAWN_RANGE = (-100.0, 320.0)  # m relative to the ego's start where the traffic is placed
SPAWN_SPACING = 20.0  # m between two vehicles' centres in one lane at reset
EGO_CLEARANCE = (30.0, 10.0)  # m kept free around the ego at reset: in its lane, in the other lanes
ROAD_BEHIND = 300.0  # m of road behind the ego's start
ROAD_BEYOND_GOAL = 1500.0  # m of road past the goal (the traffic ahead keeps driving)
EMERGENCY_CHOICES = ("random", em.STOP, em.CUT_IN, "none")


class HighwayBackend:
    """Scenario 6 (paper: CARLA highway) behind the Frame; see the module docstring."""

    dt = 0.1

    def __init__(
        self,
        *,
        a_max: float,
        flow: str = "default",
        lanes: int = 4,
        vehicles: int | None = None,
        goal_distance: float = 1000.0,
        emergency: str = "random",
    ):
        if flow != "default":
            raise ScenarioError(f"unknown flow {flow!r} for scenario 'highway'; choose: default")
        if not 2 <= int(lanes) <= 6:
            raise ScenarioError(f"highway lanes must be 2..6, got {lanes}")
        if vehicles is not None and not 1 <= int(vehicles) <= 60:
            raise ScenarioError(f"highway vehicles must be 1..60 (or omitted for a random 15-25), got {vehicles}")
        if emergency not in EMERGENCY_CHOICES:
            raise ScenarioError(f"unknown emergency {emergency!r}; choose one of: {', '.join(EMERGENCY_CHOICES)}")
        if goal_distance <= 0:
            raise ScenarioError(f"highway goal_distance must be positive, got {goal_distance}")
        self.lanes = int(lanes)
        self.vehicles_count = None if vehicles is None else int(vehicles)
        self.goal_distance = float(goal_distance)
        self.emergency_choice = emergency
        self.a_max = float(a_max)  # |acc| bound, m/s²: the scenario spec's (gtr2l/scenarios/registry.py passes it)
        self.network = self._network()
        self.road: StraightHighway | None = None
        self.ego: EgoVehicle | None = None
        self.traffic: list[TrafficVehicle] = []
        self.plan: em.EmergencyPlan | None = None
        self.emergency: em.EmergencyRecord | None = None
        self._map: RoadMap | None = None
        self.time = 0.0
        self.steps = 0
        self._goal_reported = False
        self._approacher: CutInVehicle | None = None  # the vehicle lining up for the cut-in, if any
        self._approach_since = 0.0

    # -- the road ------------------------------------------------------------------------------------
    def _network(self) -> RoadNetwork:
        net = RoadNetwork()
        x0, x1 = -ROAD_BEHIND, self.goal_distance + ROAD_BEYOND_GOAL
        for i in range(self.lanes):
            lines = (
                LineType.CONTINUOUS_LINE if i == 0 else LineType.STRIPED,
                LineType.CONTINUOUS_LINE if i == self.lanes - 1 else LineType.NONE,
            )
            y = i * LANE_WIDTH
            net.add_lane(
                "a", "b", StraightLane([x0, y], [x1, y], width=LANE_WIDTH, line_types=lines, speed_limit=SPEED_LIMIT)
            )
        return net

    def _place(self, lane_id: int, x: float) -> np.ndarray:
        """The point at map x on the centre line of lane `lane_id` (lanes start ROAD_BEHIND before x = 0)."""
        return self.network.get_lane(("a", "b", lane_id)).position(x + ROAD_BEHIND, 0.0)

    def road_map(self) -> RoadMap:
        if self._map is None:
            raise RuntimeError("HighwayBackend.road_map() is valid after the first reset()")
        return self._map

    def _build_map(self, ego_lane: int) -> RoadMap:
        x0, x1 = -ROAD_BEHIND, self.goal_distance + ROAD_BEYOND_GOAL
        lanes = tuple(
            Lane(
                id=f"lane{i}",
                shape=((x0, i * LANE_WIDTH), (x1, i * LANE_WIDTH)),
                width=LANE_WIDTH,
                speed_limit=SPEED_LIMIT,
            )
            for i in range(self.lanes)
        )
        y = ego_lane * LANE_WIDTH
        goal = (self.goal_distance, y)
        top = (self.lanes - 0.5) * LANE_WIDTH
        return RoadMap(
            name="highway",
            lanes=lanes,
            route=((0.0, y), goal),
            goal=goal,
            bounds=(x0, -0.5 * LANE_WIDTH - 2.0, x1, top + 2.0),
        )

    # -- episode -------------------------------------------------------------------------------------
    def reset(self, seed: int) -> Frame:
        rng = np.random.default_rng(seed)
        self.road = StraightHighway(self.network, np.random.default_rng([seed, 1]))
        ego_lane = int(rng.integers(self.lanes))
        ego_speed = float(rng.uniform(*EGO_SPEED))
        self.ego = EgoVehicle(
            self.road, self._place(ego_lane, 0.0), 0.0, ego_speed, a_max=self.a_max, top_speed=EGO_TOP_SPEED
        )
        count = self.vehicles_count or int(rng.integers(VEHICLE_COUNT[0], VEHICLE_COUNT[1] + 1))
        self.traffic = self._spawn(rng, count, ego_lane)
        self.road.vehicles = [self.ego, *self.traffic]
        choice = self.emergency_choice
        plan = em.EmergencyPlan.draw(rng, self.a_max, None if choice in ("random", "none") else choice)
        self.plan = None if choice == "none" else plan
        self.emergency = None if self.plan is None else em.EmergencyRecord(self.plan.kind, self.plan.arm_time)
        self._map = self._build_map(ego_lane)
        self.time, self.steps, self._goal_reported = 0.0, 0, False
        self._approacher, self._approach_since = None, 0.0
        return self._frame(())

    def _spawn(self, rng: np.random.Generator, count: int, ego_lane: int) -> list[TrafficVehicle]:
        """`count` vehicles at random free places around the ego, at their random target speeds."""
        placed: list[tuple[int, float]] = []
        for _ in range(40 * count):
            if len(placed) == count:
                break
            lane_id, x = int(rng.integers(self.lanes)), float(rng.uniform(*SPAWN_RANGE))
            clearance = EGO_CLEARANCE[0] if lane_id == ego_lane else EGO_CLEARANCE[1]
            if abs(x) < clearance or any(lane == lane_id and abs(x - px) < SPAWN_SPACING for lane, px in placed):
                continue
            placed.append((lane_id, x))
        traffic = []
        for k, (lane_id, x) in enumerate(sorted(placed, key=lambda p: p[1])):
            target = float(rng.uniform(*TARGET_SPEED_KMH)) / 3.6
            v = TrafficVehicle(self.road, self._place(lane_id, x), 0.0, target, target_speed=target, vid=f"veh{k}")
            v.randomize_behavior()
            v.check_collisions = False  # only the ego's collisions are checked (as in highway-fast-v0)
            traffic.append(v)
        return traffic

    def step(self, control: Control) -> Frame:
        assert self.road is not None and self.ego is not None, "call reset() first"
        dt = self.dt
        self.ego.apply(control.accel, control.lane_change, dt)
        for v in self.traffic:
            v.act()
        self.road.step(dt)
        self.time = round(self.time + dt, 9)
        self.steps += 1
        events = []
        hit = self._collision()
        if hit is not None:
            events.append(Event(COLLISION, detail="vehicle", actor_id=hit))
        fired = self._maybe_fire()
        if fired is not None:
            events.append(fired)
        if not self._goal_reported and self.ego.position[0] >= self.goal_distance:
            self._goal_reported = True
            events.append(Event(GOAL))
        return self._frame(tuple(events))

    def _collision(self) -> str | None:
        ego = self.ego
        assert ego is not None, "call reset() first"
        for v in self.traffic:
            was = ego.crashed
            ego.handle_collisions(v, 0.0)
            if ego.crashed and not was:
                return v.vid
        return None

    def _maybe_fire(self) -> Event | None:
        """Fire the armed emergency if the traffic around the ego allows it now (see `emergency`)."""
        plan, record = self.plan, self.emergency
        if plan is None:
            return None
        assert record is not None and self.ego is not None, "reset() sets the record with the plan"
        if record.fired or self.time < plan.arm_time - 1e-9 or self.ego.crashed:
            return None
        if plan.kind == em.STOP:
            actor, gap = em.stop_actor(self.road, self.ego)
            if actor is None:
                return None
            self._replace(actor, SuddenStopVehicle.create_from(actor, decel=plan.decel, hold=plan.duration))
        else:
            actor, gap = self._cut_in_actor(plan)
            if actor is None:
                return None
            actor.start_cut_in(self.ego.target_lane_index)
        record.fired_at, record.actor_id, record.gap = self.time, actor.vid, float(gap)
        record.ego_speed, record.actor_speed = float(self.ego.speed), float(actor.speed)
        return Event(EMERGENCY, detail=plan.kind, actor_id=actor.vid)

    def _cut_in_actor(self, plan: em.EmergencyPlan):
        """The vehicle to start cutting in now, if any; otherwise line one up: the best placed vehicle beside the
        ego, kept while it stays beside the ego, has not drifted past the slot, cuts in within APPROACH_TIMEOUT and
        no other vehicle is APPROACH_SWITCH metres nearer to the staging point."""
        road, ego = self.road, self.ego
        approacher = self._approacher
        eligible = em.free_actor if approacher is None else (lambda v: v is approacher or em.free_actor(v))
        actor, gap = em.cut_in_actor(road, ego, plan, self.dt, eligible)
        if actor is not None:
            if actor is not approacher:
                actor = self._replace(actor, self._cut_in_vehicle(actor, plan))
                if approacher is not None:
                    approacher.release()
            return actor, gap
        candidate = em.approach_actor(road, ego, plan)
        if approacher is not None:
            off_slot = lambda v: abs(em.bumper_gap(ego, v) - plan.stage_gap)  # noqa: E731
            missed = approacher.phase == "drift" and em.bumper_gap(ego, approacher) < plan.cut_in_gap - em.MISSED_BY
            stale = (
                missed
                or self.time - self._approach_since > em.APPROACH_TIMEOUT
                or not em.is_beside(road, ego, approacher)
                or (candidate is not None and off_slot(candidate) + em.APPROACH_SWITCH < off_slot(approacher))
            )
            if not stale:
                return None, float("nan")
            approacher.release()
            self._approacher = None
        if candidate is not None:
            self._approacher = self._replace(candidate, self._cut_in_vehicle(candidate, plan))
            self._approach_since = self.time
        return None, float("nan")

    def _cut_in_vehicle(self, actor: TrafficVehicle, plan: em.EmergencyPlan) -> CutInVehicle:
        return CutInVehicle.create_from(
            actor,
            ego=self.ego,
            stage_gap=plan.stage_gap,
            drift_dv=plan.cut_in_dv,
            decel=plan.decel,
            brake_time=plan.duration,
        )

    def _replace(self, actor: TrafficVehicle, scripted: TrafficVehicle) -> TrafficVehicle:
        """Swap a traffic vehicle for its scripted copy (same id, state and place in the lists)."""
        assert self.road is not None, "call reset() first"
        scripted.check_collisions = False
        self.traffic[self.traffic.index(actor)] = scripted
        self.road.vehicles[self.road.vehicles.index(actor)] = scripted
        self.road.positions_changed()
        return scripted

    # -- the Frame -----------------------------------------------------------------------------------
    def _frame(self, events: tuple[Event, ...]) -> Frame:
        ego = self.ego
        assert ego is not None, "call reset() first"
        x, y = float(ego.position[0]), float(ego.position[1])
        lane_id = int(ego.lane_index[2])
        ego_state = EgoState(
            x=x,
            y=y,
            speed=float(ego.speed),
            accel=float(ego.applied_accel),
            heading=wrap_angle(float(ego.heading)),
            length=ego.LENGTH,
            width=ego.WIDTH,
            lane_id=f"lane{lane_id}",
            lane_index=lane_id,
            lane_change=ego.lane_change_state(),
            route_progress=x,
        )
        actors = tuple(
            RoadUser(
                v.vid,
                VEHICLE,
                float(v.position[0]),
                float(v.position[1]),
                float(v.speed),
                wrap_angle(float(v.heading)),
                v.LENGTH,
                v.WIDTH,
                float(v.action["acceleration"]),
            )
            for v in self.traffic
        )
        return Frame(
            time=self.time,
            step=self.steps,
            ego=ego_state,
            actors=actors,
            goal_distance=max(self.goal_distance - x, 0.0),
            events=events,
        )

    def close(self) -> None:
        self.road, self.ego, self.traffic = None, None, []
