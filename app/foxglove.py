"""Foxglove well-known schemas (JSON encoding) and the messages the recorder writes with them.

A recording carries, beside the project's own channels, `foxglove.SceneUpdate` (road network once, road
users every frame, the predicted ego path), `foxglove.FrameTransform` (map -> ego) and `foxglove.Log`
(events), so the file opens in Foxglove's 3D and Log panels with nothing installed. Schemas are written
here from Foxglove's published field lists (docs.foxglove.dev, "Message schemas"); only the names matter
for Foxglove to recognise them, the JSON schema documents the fields.

Entity ids are stable across frames ("ego", "actor/<id>", "light/<id>"), so Foxglove replaces an entity
rather than stacking copies; a road user that leaves is deleted by id. Everything is in the "map" frame
(x east, y north, metres, as in the Frame).

Messages are built as dicts and encoded with orjson, except the per-frame road users: a scene with 20 of
them is written every simulation step, so each entity's JSON is cached once (id, size, colour, metadata)
and only its timestamp and pose are formatted per frame (the dict route, timed against it, is in
benchmarks/results/measurements_from_comments.md). tests/app/test_recorder.py checks that both routes give
the same JSON.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import orjson

from gtr2l.scenarios.frame import PEDESTRIAN

MAP_FRAME = "map"
EGO_FRAME = "ego"


# -- schemas ----------------------------------------------------------------------------------------------
def _obj(title: str, props: dict[str, Any], description: str = "") -> dict[str, Any]:
    return {"title": title, "description": description, "type": "object", "properties": props, "required": list(props)}


def _num(description: str = "") -> dict[str, Any]:
    return {"type": "number", "description": description}


TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
VECTOR3 = _obj("foxglove.Vector3", {"x": _num(), "y": _num(), "z": _num()})
QUATERNION = _obj("foxglove.Quaternion", {"x": _num(), "y": _num(), "z": _num(), "w": _num()})
POSE = _obj("foxglove.Pose", {"position": VECTOR3, "orientation": QUATERNION})
COLOR = _obj("foxglove.Color", {"r": _num(), "g": _num(), "b": _num(), "a": _num()})
_SOLID = {"pose": POSE, "size": VECTOR3, "color": COLOR}
LINE = _obj(
    "foxglove.LinePrimitive",
    {
        "type": {
            "title": "foxglove.LineType",
            "oneOf": [
                {"title": "LINE_STRIP", "const": 0},
                {"title": "LINE_LOOP", "const": 1},
                {"title": "LINE_LIST", "const": 2},
            ],
        },
        "pose": POSE,
        "thickness": _num(),
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": VECTOR3},
        "color": COLOR,
        "colors": {"type": "array", "items": COLOR},
        "indices": {"type": "array", "items": {"type": "integer"}},
    },
)
TEXT = _obj(
    "foxglove.TextPrimitive",
    {
        "pose": POSE,
        "billboard": {"type": "boolean"},
        "font_size": _num(),
        "scale_invariant": {"type": "boolean"},
        "color": COLOR,
        "text": {"type": "string"},
    },
)
_ANY_PRIMITIVE = {"type": "array", "items": {"type": "object"}}  # primitives this recorder never writes
SCENE_ENTITY = _obj(
    "foxglove.SceneEntity",
    {
        "timestamp": TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {
            "type": "array",
            "items": _obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}}),
        },
        "arrows": _ANY_PRIMITIVE,
        "cubes": {"type": "array", "items": _obj("foxglove.CubePrimitive", _SOLID)},
        "spheres": {"type": "array", "items": _obj("foxglove.SpherePrimitive", _SOLID)},
        "cylinders": _ANY_PRIMITIVE,
        "lines": {"type": "array", "items": LINE},
        "triangles": _ANY_PRIMITIVE,
        "texts": {"type": "array", "items": TEXT},
        "models": _ANY_PRIMITIVE,
    },
    "A visual element in a 3D scene",
)
SCENE_UPDATE_SCHEMA = _obj(
    "foxglove.SceneUpdate",
    {
        "deletions": {
            "type": "array",
            "items": _obj(
                "foxglove.SceneEntityDeletion",
                {
                    "timestamp": TIME,
                    "type": {
                        "title": "foxglove.SceneEntityDeletionType",
                        "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}],
                    },
                    "id": {"type": "string"},
                },
            ),
        },
        "entities": {"type": "array", "items": SCENE_ENTITY},
    },
    "An update to the entities displayed in a 3D scene",
)
FRAME_TRANSFORM_SCHEMA = _obj(
    "foxglove.FrameTransform",
    {
        "timestamp": TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": VECTOR3,
        "rotation": QUATERNION,
    },
    "A transform between two reference frames in 3D space",
)
LOG_SCHEMA = _obj(
    "foxglove.Log",
    {
        "timestamp": TIME,
        "level": {
            "title": "foxglove.LogLevel",
            "oneOf": [
                {"title": n, "const": i}
                for i, n in enumerate(("UNKNOWN", "DEBUG", "INFO", "WARNING", "ERROR", "FATAL"))
            ],
        },
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "A log message",
)

INFO, WARNING, ERROR = 2, 3, 4
EVENT_LEVEL = {"collision": ERROR, "red_light_violation": WARNING, "emergency": WARNING}  # others: INFO

# -- colours (r, g, b, a) ------------------------------------------------------------------------------------
EGO_COLOR = (0.15, 0.45, 0.95, 1.0)
VEHICLE_COLOR = (0.62, 0.64, 0.68, 1.0)
PEDESTRIAN_COLOR = (0.95, 0.65, 0.15, 1.0)
LIGHT_COLOR = {"r": (0.9, 0.1, 0.1, 1.0), "y": (0.95, 0.8, 0.1, 1.0), "g": (0.1, 0.8, 0.2, 1.0)}
LANE_COLOR = {
    "driving": (0.25, 0.25, 0.28, 1.0),
    "internal": (0.3, 0.3, 0.33, 1.0),
    "sidewalk": (0.55, 0.55, 0.5, 1.0),
    "crossing": (0.85, 0.85, 0.85, 1.0),
    "walkingarea": (0.5, 0.5, 0.45, 1.0),
}
ROUTE_COLOR = (0.2, 0.8, 0.4, 0.8)
PATH_COLOR = (0.95, 0.3, 0.9, 0.9)
VEHICLE_HEIGHT, PEDESTRIAN_HEIGHT = 1.5, 1.8


def risk_color(r: float) -> tuple[float, float, float, float]:
    """Grey (no risk) -> red (risk 1), for road users coloured by their share of the risk."""
    r = min(max(float(r), 0.0), 1.0)
    g = VEHICLE_COLOR
    return (g[0] + (0.95 - g[0]) * r, g[1] * (1 - r) + 0.15 * r, g[2] * (1 - r) + 0.15 * r, 1.0)


# -- message building -------------------------------------------------------------------------------------------
def stamp(t: float) -> dict[str, int]:
    ns = max(0, int(round(t * 1e9)))
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def color(c) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def pose(x: float, y: float, z: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw), "w": math.cos(0.5 * yaw)},
    }


PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")


def entity(t: float, entity_id: str, metadata: dict[str, str] | None = None, **primitives) -> dict[str, Any]:
    """A SceneEntity in the map frame with every primitive list present (empty unless given)."""
    e = {
        "timestamp": stamp(t),
        "frame_id": MAP_FRAME,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
    }
    for name in PRIMITIVES:
        e[name] = list(primitives.get(name, ()))
    return e


def box(x, y, heading, length, width, height, c) -> dict[str, Any]:
    return {
        "pose": pose(x, y, 0.5 * height, heading),
        "size": {"x": length, "y": width, "z": height},
        "color": color(c),
    }


def ball(x, y, z, diameter, c) -> dict[str, Any]:
    return {"pose": pose(x, y, z), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": color(c)}


def line(points, thickness: float, c, loop: bool = False) -> dict[str, Any]:
    return {
        "type": 1 if loop else 0,
        "pose": pose(0.0, 0.0),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [{"x": float(x), "y": float(y), "z": 0.0} for x, y in points],
        "color": color(c),
        "colors": [],
        "indices": [],
    }


def scene_update(entities: list[dict[str, Any]], deletions: Sequence[dict[str, Any]] = ()) -> bytes:
    return orjson.dumps({"deletions": list(deletions), "entities": entities})


def _user_style(kind: str, risk: float | None):
    if kind == PEDESTRIAN:
        return PEDESTRIAN_COLOR, PEDESTRIAN_HEIGHT
    return (VEHICLE_COLOR if risk is None else risk_color(risk)), VEHICLE_HEIGHT


class SceneWriter:
    """Builds the per-frame SceneUpdate, remembering which entities were shown so leavers are deleted by id."""

    def __init__(self) -> None:
        self.shown_users: set[str] = set()  # road-user ids (not the ego) in the last frame
        self.shown_lights: set[str] = set()  # "light/<id>" entity ids in the last frame
        self.actor_risk: dict[str, float] = {}
        self._parts: dict[tuple, str] = {}  # (id, kind, length, width, risk) -> JSON with %-slots (timestamp, pose)

    def _template(self, key: tuple) -> str:
        """A road user's cube entity as JSON with %-slots for the timestamp and the pose (once per look)."""
        user_id, kind, length, width, risk = key
        if kind == "ego":
            eid, c, height = "ego", EGO_COLOR, VEHICLE_HEIGHT
        else:
            eid, (c, height) = "actor/" + user_id, _user_style(kind, risk)
        e = entity(
            0.0,
            eid,
            {"kind": kind},
            cubes=[{"pose": None, "size": {"x": length, "y": width, "z": height}, "color": color(c)}],
        )
        del e["timestamp"]
        head, tail = orjson.dumps(e).decode().replace("%", "%%").split('"pose":null', 1)
        template = (
            '{"timestamp":%s,'
            + head[1:]
            + '"pose":{"position":{"x":%.3f,"y":%.3f,"z":'
            + f"{0.5 * height}"
            + '},"orientation":{"x":0.0,"y":0.0,"z":%.5f,"w":%.5f}}'
            + tail
        )
        if len(self._parts) > 4096:  # road users come and go over a long session
            self._parts.clear()
        self._parts[key] = template
        return template

    def frame_scene(self, frame: dict[str, Any], t: float) -> bytes:
        """The SceneUpdate for one frame, given as its JSON dict (Frame.to_dict(), as on the /frame channel).

        Each road user's fixed JSON is cached (`_template`); per frame only the timestamp and the pose are
        printed, at fixed precision (mm, 1e-5 for the quaternion): a viewer needs no more, and the /frame
        channel keeps full precision (test_fast_scene_text_matches_the_dict_route holds it to those
        tolerances). This runs for every road user every simulation step, so the loop does no more than look
        the template up and fill it in.
        """
        ts = orjson.dumps(stamp(t)).decode()
        cache, risk, template_for = self._parts, self.actor_risk, self._template
        sin, cos = math.sin, math.cos
        ego = frame["ego"]
        key: tuple[str, str, float, float, float | None] = ("ego", "ego", ego["length"], ego["width"], None)
        h = 0.5 * ego["heading"]
        parts = [(cache.get(key) or template_for(key)) % (ts, ego["x"], ego["y"], sin(h), cos(h))]
        ids = []
        for a in frame.get("actors", ()):
            user_id = a["id"]
            key = (user_id, a["kind"], a["length"], a["width"], risk.get(user_id))
            h = 0.5 * a["heading"]
            parts.append((cache.get(key) or template_for(key)) % (ts, a["x"], a["y"], sin(h), cos(h)))
            ids.append(user_id)
        users, lights_now, lights = set(ids), set(), []
        for lt in frame.get("lights", ()):
            eid = "light/" + lt["id"]
            lights_now.add(eid)
            lights.append(
                entity(
                    t,
                    eid,
                    {"state": lt["state"]},
                    spheres=[ball(lt["x"], lt["y"], 3.0, 1.0, LIGHT_COLOR.get(lt["state"], (0.5, 0.5, 0.5, 1.0)))],
                )
            )
        if lights:
            parts.append(orjson.dumps(lights).decode()[1:-1])
        gone = sorted(["actor/" + i for i in self.shown_users - users] + list(self.shown_lights - lights_now))
        self.shown_users, self.shown_lights = users, lights_now
        deletions = orjson.dumps([{"timestamp": stamp(t), "type": 0, "id": eid} for eid in gone]).decode()
        return f'{{"deletions":{deletions},"entities":[{",".join(parts)}]}}'.encode()


def map_scene(road_map: dict[str, Any]) -> bytes:
    """The static road network (RoadMap.to_dict()) as one SceneUpdate: lanes as bands of their width, areas as
    outlines, stop lines, the route and the goal."""
    by_kind: dict[str, list] = {}
    for lane in road_map.get("lanes", ()):
        if len(lane["shape"]) >= 2:
            kind = lane.get("kind", "driving")
            by_kind.setdefault(kind, []).append(
                line(lane["shape"], lane["width"], LANE_COLOR.get(kind, LANE_COLOR["driving"]))
            )
    entities = [entity(0.0, f"map/lanes/{kind}", lines=lines) for kind, lines in sorted(by_kind.items())]
    areas = [
        line(a["shape"], 0.3, (0.7, 0.7, 0.7, 1.0), loop=True)
        for a in road_map.get("areas", ())
        if len(a["shape"]) >= 3
    ]
    if areas:
        entities.append(entity(0.0, "map/areas", lines=areas))
    stops = [line((s["a"], s["b"]), 0.5, (1.0, 1.0, 1.0, 1.0)) for s in road_map.get("stop_lines", ())]
    if stops:
        entities.append(entity(0.0, "map/stop_lines", lines=stops))
    route = road_map.get("route") or ()
    if len(route) >= 2:
        entities.append(entity(0.0, "map/route", lines=[line(route, 0.4, ROUTE_COLOR)]))
    goal = road_map.get("goal")
    if goal is not None:
        entities.append(entity(0.0, "map/goal", spheres=[ball(goal[0], goal[1], 0.5, 2.0, ROUTE_COLOR)]))
    return scene_update(entities)


def risk_scene(risk: dict[str, Any], t: float) -> bytes:
    """The world model's predicted ego path (from a Risk dict) as one entity, replaced each decision step."""
    path = [tuple(p) for p in risk.get("path") or ()]
    lines = [line(path, 0.3, PATH_COLOR)] if len(path) >= 2 else []
    meta = {k: f"{float(risk[k]):.3f}" for k in ("f", "cost", "sigma", "barrier") if risk.get(k) is not None}
    return scene_update([entity(t, "risk/path", meta, lines=lines)])


def frame_transform(frame: dict[str, Any], t: float) -> bytes:
    """map -> ego for one frame (its JSON dict)."""
    ego = frame["ego"]
    p = pose(ego["x"], ego["y"], 0.0, ego["heading"])
    return orjson.dumps(
        {
            "timestamp": stamp(t),
            "parent_frame_id": MAP_FRAME,
            "child_frame_id": EGO_FRAME,
            "translation": p["position"],
            "rotation": p["orientation"],
        }
    )


def log_message(t: float, event: dict[str, Any]) -> bytes:
    kind = str(event.get("kind", "event"))
    text = kind + "".join(f" {k}={event[k]}" for k in ("detail", "actor_id") if event.get(k))
    return orjson.dumps(
        {
            "timestamp": stamp(t),
            "level": EVENT_LEVEL.get(kind, INFO),
            "message": text,
            "name": "gtr2l",
            "file": "",
            "line": 0,
        }
    )
