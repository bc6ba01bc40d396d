"""What a recording holds: the topics, their schemas and the JSON encoding of every message.

The project's own channels (frame, road map, action, input, risk, events) beside Foxglove's well-known ones;
recordings/README.md documents them. Changing anything here changes what every new recording contains, so
tests/app/test_recorder.py reads the channels and their messages back.
"""

from __future__ import annotations

from typing import Any

import orjson

from app import foxglove

PROFILE = "gtr2l"
METADATA_NAME = "session"

# topic -> (schema name, JSON schema); the project's own channels (documented in recordings/README.md)
_NUM, _STR, _INT = {"type": "number"}, {"type": "string"}, {"type": "integer"}
_NUMS = {"type": "array", "items": _NUM}
_XY = {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}
_EVENT = {"type": "object", "properties": {"kind": _STR, "detail": _STR, "actor_id": _STR}}
FRAME_SCHEMA = {
    "title": "gtr2l.Frame",
    "type": "object",
    "description": "One simulation step (gtr2l.scenarios.frame.Frame.to_dict); map frame, metres, radians, m/s",
    "properties": {
        "time": _NUM,
        "step": _INT,
        "ego": {
            "type": "object",
            "properties": {
                k: _NUM for k in ("x", "y", "speed", "accel", "heading", "length", "width", "route_progress")
            }
            | {"lane_id": _STR, "lane_index": _INT, "lane_change": _INT},
        },
        "actors": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"id": _STR, "kind": {"enum": ["vehicle", "pedestrian"]}}
                | {k: _NUM for k in ("x", "y", "speed", "heading", "length", "width", "accel")},
            },
        },
        "lights": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {"id": _STR, "x": _NUM, "y": _NUM, "state": {"enum": ["r", "y", "g"]}, "distance": _NUM},
            },
        },
        "goal_distance": {"type": ["number", "null"], "description": "null = no goal (infinite)"},
        "events": {"type": "array", "items": _EVENT},
    },
    "required": ["time", "step", "ego"],
}
ROAD_MAP_SCHEMA = {
    "title": "gtr2l.RoadMap",
    "type": "object",
    "description": "The scenario's static road network (RoadMap.to_dict), written once at log time 0",
    "properties": {
        "name": _STR,
        "lanes": {"type": "array"},
        "areas": {"type": "array"},
        "stop_lines": {"type": "array"},
        "route": {"type": "array", "items": _XY},
        "goal": {"type": ["array", "null"]},
        "bounds": _NUMS,
    },
    "required": ["name"],
}
ACTION_SCHEMA = {
    "title": "gtr2l.Action",
    "type": "object",
    "description": "The driver's normalised action in [-1,1]^act_dim applied from this simulation time",
    "properties": {"time": _NUM, "action": _NUMS, "driver": _STR},
    "required": ["time", "action", "driver"],
}
INPUT_SCHEMA = {
    "title": "gtr2l.Input",
    "type": "object",
    "description": "Raw device input behind the action (keys, joystick axes, CAN signals, shield info)",
    "properties": {"time": _NUM, "raw": {"type": "object"}},
    "required": ["time", "raw"],
}
RISK_SCHEMA = {
    "title": "gtr2l.Risk",
    "type": "object",
    "description": "app.risk_monitor.Risk.to_dict(): the world model's risk for one decision step",
    "properties": {
        "time": _NUM,
        "f": _NUM,
        "cost": _NUM,
        "sigma": _NUM,
        "aleatoric": _NUM,
        "epistemic": _NUM,
        "m_star": _INT,
        "barrier": _NUM,
        "shadow_action": {"type": ["array", "null"]},
        "shadow_f": {"type": ["number", "null"]},
        "path": {"type": "array", "items": _XY},
        "path_sigma": _NUMS,
        "actor_risk": {"type": "object", "additionalProperties": _NUM},
    },
    "required": ["time", "f"],
}
EVENTS_SCHEMA = {
    "title": "gtr2l.Event",
    "type": "object",
    "description": "Something that happened: a Frame event (collision, red light, goal, emergency) or a session "
    "event (pause, driver switch, device lost...)",
    "properties": {"time": _NUM, "kind": _STR, "detail": _STR, "actor_id": _STR},
    "required": ["time", "kind"],
}
CHANNELS: dict[str, tuple[str, dict[str, Any]]] = {
    "/frame": ("gtr2l.Frame", FRAME_SCHEMA),
    "/road_map": ("gtr2l.RoadMap", ROAD_MAP_SCHEMA),
    "/action": ("gtr2l.Action", ACTION_SCHEMA),
    "/input": ("gtr2l.Input", INPUT_SCHEMA),
    "/risk": ("gtr2l.Risk", RISK_SCHEMA),
    "/events": ("gtr2l.Event", EVENTS_SCHEMA),
    "/scene/map": ("foxglove.SceneUpdate", foxglove.SCENE_UPDATE_SCHEMA),
    "/scene": ("foxglove.SceneUpdate", foxglove.SCENE_UPDATE_SCHEMA),
    "/scene/risk": ("foxglove.SceneUpdate", foxglove.SCENE_UPDATE_SCHEMA),
    "/tf": ("foxglove.FrameTransform", foxglove.FRAME_TRANSFORM_SCHEMA),
    "/log": ("foxglove.Log", foxglove.LOG_SCHEMA),
}


def _json_default(value):
    """What orjson does not encode by itself (tuples-as-sets, torch scalars...) as plain JSON."""
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if hasattr(value, "tolist"):
        return value.tolist()
    if hasattr(value, "item"):
        return value.item()
    raise TypeError(f"cannot record {type(value).__name__} as JSON")


def dumps(value: Any) -> bytes:
    """JSON bytes; dataclasses (Frame, RoadMap) and numpy values encode natively, inf/nan as null."""
    return orjson.dumps(value, default=_json_default, option=orjson.OPT_SERIALIZE_NUMPY)
