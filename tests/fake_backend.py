"""A tiny deterministic Backend for tests that need no simulator: a straight 2-lane road with slow cars ahead.

The ego starts at x=0 heading east; cars drive at constant speed ahead of it; the goal is at x=goal_x.
A collision event fires when the ego overlaps a car (bounding boxes on a straight road).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from gtr2l.scenarios.frame import COLLISION, GOAL, Control, EgoState, Event, Frame, Lane, RoadMap, RoadUser
from gtr2l.scenarios.spec import ScenarioSpec

LANE_WIDTH = 3.5


class FakeBackend:
    dt = 0.1

    def __init__(self, n_cars: int = 3, goal_x: float = 200.0, **_):
        self.n_cars = n_cars
        self.goal_x = goal_x
        self.frame: Frame | None = None

    def reset(self, seed: int) -> Frame:
        rng = np.random.default_rng(seed)
        self.t, self.k = 0.0, 0
        self.ego = dict(x=0.0, y=0.0, v=8.0, a=0.0, lane=0)
        self.cars = [
            dict(id=f"car{i}", x=30.0 + 40.0 * i + rng.uniform(0, 10), y=LANE_WIDTH * (i % 2), v=rng.uniform(3.0, 7.0))
            for i in range(self.n_cars)
        ]
        self.frame = self._frame(())
        return self.frame

    def step(self, control: Control) -> Frame:
        e = self.ego
        e["a"] = float(control.accel)  # plain floats, as the Frame contract says (the recorder's JSON needs them)
        e["v"] = max(0.0, e["v"] + e["a"] * self.dt)
        e["x"] += e["v"] * self.dt
        if control.lane_change:
            e["lane"] = int(np.clip(e["lane"] + control.lane_change, 0, 1))
        e["y"] += float(np.clip(LANE_WIDTH * e["lane"] - e["y"], -0.35, 0.35))
        for c in self.cars:
            c["x"] += c["v"] * self.dt
        self.t += self.dt
        self.k += 1
        events = []
        for c in self.cars:
            if abs(c["x"] - e["x"]) < 4.5 and abs(c["y"] - e["y"]) < 1.8:
                events.append(Event(COLLISION, "rear-end", c["id"]))
        if e["x"] >= self.goal_x:
            events.append(Event(GOAL))
        self.frame = self._frame(tuple(events))
        return self.frame

    def _frame(self, events) -> Frame:
        e = self.ego
        ego = EgoState(
            x=e["x"], y=e["y"], speed=e["v"], accel=e["a"], heading=0.0, lane_index=e["lane"], route_progress=e["x"]
        )
        actors = tuple(RoadUser(c["id"], "vehicle", c["x"], c["y"], c["v"], 0.0, 4.5, 1.8) for c in self.cars)
        return Frame(
            time=round(self.t, 6),
            step=self.k,
            ego=ego,
            actors=actors,
            goal_distance=max(self.goal_x - e["x"], 0.0),
            events=events,
        )

    def road_map(self) -> RoadMap:
        lanes = tuple(
            Lane(f"lane{i}", ((-50.0, LANE_WIDTH * i), (self.goal_x + 50.0, LANE_WIDTH * i)), LANE_WIDTH)
            for i in range(2)
        )
        return RoadMap(
            "fake",
            lanes=lanes,
            route=((0.0, 0.0), (self.goal_x, 0.0)),
            goal=(self.goal_x, 0.0),
            bounds=(-50.0, -5.0, self.goal_x + 50.0, 10.0),
        )

    def close(self) -> None:
        pass


class OpenRoadBackend(FakeBackend):
    """The fake road with traffic that drives away from the ego, so no collision ends a long test session."""

    def reset(self, seed: int) -> Frame:
        frame = super().reset(seed)
        for car in self.cars:
            car["v"] += 8.0
        return frame


def fake_spec(lane_change: bool = False, **overrides) -> ScenarioSpec:
    """A ScenarioSpec whose backend is FakeBackend (goal features on, short time limit)."""
    base = ScenarioSpec(
        name="fake",
        env_id="gtr2l/Fake-v0",
        paper_index=0,
        description="test road",
        make_backend=lambda flow=None, **kw: FakeBackend(**kw),
        flows=("1",),
        lane_change=lane_change,
        has_goal_feature=True,
        goal_reward=True,
        d_max=200.0,
        time_limit=30.0,
    )
    return dataclasses.replace(base, **overrides)
