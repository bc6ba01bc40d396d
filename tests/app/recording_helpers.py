"""Frames and recordings for the recorder / replay tests (built by hand: no simulator needed)."""

from __future__ import annotations

import math

from app.recorder import Recorder
from gtr2l.scenarios.frame import COLLISION, EgoState, Event, Frame, Lane, LightState, RoadMap, RoadUser, StopLine

# The fields Foxglove's published JSON schemas (foxglove-sdk, schemas/jsonschema) list as required.
FOXGLOVE_REQUIRED = {
    "foxglove.SceneUpdate": ("deletions", "entities"),
    "foxglove.SceneEntityDeletion": ("timestamp", "type", "id"),
    "foxglove.SceneEntity": (
        "timestamp",
        "frame_id",
        "id",
        "lifetime",
        "frame_locked",
        "metadata",
        "arrows",
        "cubes",
        "spheres",
        "cylinders",
        "lines",
        "triangles",
        "texts",
        "models",
    ),
    "foxglove.CubePrimitive": ("pose", "size", "color"),
    "foxglove.FrameTransform": ("timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"),
}

ROAD_MAP = RoadMap(
    name="test-road",
    lanes=(
        Lane("in_0", ((-100.0, -1.6), (0.0, -1.6)), 3.2),
        Lane("out_0", ((0.0, 1.6), (-100.0, 1.6)), 3.2),
        Lane("walk", ((-5.0, -5.0), (-5.0, 5.0)), 2.0, kind="crossing"),
    ),
    stop_lines=(StopLine("tl0", (-2.0, -3.2), (-2.0, 0.0)),),
    route=((-100.0, -1.6), (0.0, -1.6), (0.0, 100.0)),
    goal=(0.0, 100.0),
    bounds=(-100.0, -10.0, 10.0, 100.0),
)


def make_frame(k: int, n_actors: int = 3, dt: float = 0.1) -> Frame:
    """Step k of a made-up drive: road users come and go, a light cycles, a collision at step 30."""
    t = round(k * dt, 6)
    ego = EgoState(
        x=-100.0 + 8.0 * t,
        y=-1.6,
        speed=8.0 + 0.01 * k,
        accel=0.1,
        heading=0.001 * k,
        lane_id="in_0",
        lane_index=0,
        lane_change=0,
        route_progress=8.0 * t,
    )
    actors = tuple(
        RoadUser(
            id=f"veh{j}",
            kind="vehicle" if j % 2 == 0 else "pedestrian",
            x=-90.0 + 10.0 * j + 7.0 * t,
            y=1.6,
            speed=7.0,
            heading=math.pi,
            length=4.5 if j % 2 == 0 else 0.5,
            width=1.8 if j % 2 == 0 else 0.5,
            accel=-0.2,
        )
        for j in range(n_actors)
        if not (j == 1 and 10 <= k < 20)  # veh1 leaves for a second, then returns
    )
    lights = (LightState("tl0", -2.0, -3.2, "rgy"[(k // 20) % 3], 100.0 - 8.0 * t),)
    events = (Event(COLLISION, "rear-end", "veh0"),) if k == 30 else ()
    return Frame(
        time=t,
        step=k,
        ego=ego,
        actors=actors,
        lights=lights,
        goal_distance=math.inf if k == 0 else 200.0 - 8.0 * t,
        events=events,
    )


def risk_dict(t: float, f: float = 0.3) -> dict:
    return {
        "time": t,
        "f": f,
        "cost": 0.8 * f,
        "sigma": 0.2,
        "aleatoric": 0.1,
        "epistemic": 0.1,
        "m_star": 3,
        "barrier": 0.4,
        "shadow_action": [0.2],
        "shadow_f": 0.1,
        "path": [[-100.0 + i, -1.6] for i in range(6)],
        "path_sigma": [0.1 * i for i in range(6)],
        "actor_risk": {"veh0": 0.6},
        "action": [0.5],
        "latency_ms": 1.0,
    }


def write_session(path, n_steps: int = 40, metadata: dict | None = None, close: bool = True, **kw) -> list[Frame]:
    """Record a whole made-up session the way app/session.py does; returns the frames written."""
    md = {"scenario": "left-turn", "flow": "1", "seed": 7, "driver": "keyboard", "participant": "P-017"}
    rec = Recorder(path, ROAD_MAP, {**md, **(metadata or {})}, **kw)
    frames = [make_frame(0)]
    rec.write_frame(frames[0])
    for k in range(1, n_steps + 1):
        f = make_frame(k)
        frames.append(f)
        if (k - 1) % 5 == 0:
            rec.write_risk(frames[-2].time, risk_dict(frames[-2].time, f=0.01 * k))
        rec.write_frame(f)
        rec.write_action(f.time, [0.5 - 0.01 * k], "keyboard")
        rec.write_input(f.time, {"keys": ["up"], "pedal": 0.5})
        for ev in f.events:
            rec.write_event(f.time, {"kind": ev.kind, "detail": ev.detail, "actor_id": ev.actor_id, "time": f.time})
    if close:
        rec.close()
    return frames
