"""Every session to MCAP: the project's JSON channels plus Foxglove's well-known ones (recordings/README.md).

Log time is simulation time (nanoseconds since the episode's reset), so a replay or Foxglove's timeline
runs in simulated seconds whatever the wall-clock pace was. If a recorder is handed a frame whose time
goes backwards (the session restarted the episode into the same file) later log times are offset to stay
increasing and a `/events` "episode_start" marks the seam.

Crash safety: messages go into small zstd chunks; at least every `flush_interval` wall seconds (0.5 s) the
open chunk is finished, written and fsync'ed. A process killed with SIGKILL therefore leaves a file whose
complete chunks read back (`app.replay.load_recording` tolerates the missing summary and footer) and loses
at most the last flush interval. The metadata record and the road map are written and synced first.
"""
from __future__ import annotations

import hashlib
import math
import os
import threading
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

import gtr2l
from app import foxglove
from gtr2l.scenarios.frame import Frame, RoadMap

RECORDINGS_DIR = Path("recordings")
PROFILE = "gtr2l"
METADATA_NAME = "session"

# topic -> (schema name, JSON schema); the project's own channels (documented in recordings/README.md)
_NUM, _STR, _INT = {"type": "number"}, {"type": "string"}, {"type": "integer"}
_NUMS = {"type": "array", "items": _NUM}
_XY = {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2}
_EVENT = {"type": "object", "properties": {"kind": _STR, "detail": _STR, "actor_id": _STR}}
FRAME_SCHEMA = {
    "title": "gtr2l.Frame", "type": "object",
    "description": "One simulation step (gtr2l.scenarios.frame.Frame.to_dict); map frame, metres, radians, m/s",
    "properties": {
        "time": _NUM, "step": _INT,
        "ego": {"type": "object", "properties": {k: _NUM for k in (
            "x", "y", "speed", "accel", "heading", "length", "width", "route_progress")} | {
            "lane_id": _STR, "lane_index": _INT, "lane_change": _INT}},
        "actors": {"type": "array", "items": {"type": "object", "properties": {
            "id": _STR, "kind": {"enum": ["vehicle", "pedestrian"]}} | {k: _NUM for k in (
                "x", "y", "speed", "heading", "length", "width", "accel")}}},
        "lights": {"type": "array", "items": {"type": "object", "properties": {
            "id": _STR, "x": _NUM, "y": _NUM, "state": {"enum": ["r", "y", "g"]}, "distance": _NUM}}},
        "goal_distance": {"type": ["number", "null"], "description": "null = no goal (infinite)"},
        "events": {"type": "array", "items": _EVENT},
    },
    "required": ["time", "step", "ego"],
}
ROAD_MAP_SCHEMA = {
    "title": "gtr2l.RoadMap", "type": "object",
    "description": "The scenario's static road network (RoadMap.to_dict), written once at log time 0",
    "properties": {"name": _STR, "lanes": {"type": "array"}, "areas": {"type": "array"},
                   "stop_lines": {"type": "array"}, "route": {"type": "array", "items": _XY},
                   "goal": {"type": ["array", "null"]}, "bounds": _NUMS},
    "required": ["name"],
}
ACTION_SCHEMA = {
    "title": "gtr2l.Action", "type": "object",
    "description": "The driver's normalised action in [-1,1]^act_dim applied from this simulation time",
    "properties": {"time": _NUM, "action": _NUMS, "driver": _STR}, "required": ["time", "action", "driver"],
}
INPUT_SCHEMA = {
    "title": "gtr2l.Input", "type": "object",
    "description": "Raw device input behind the action (keys, joystick axes, CAN signals, shield info)",
    "properties": {"time": _NUM, "raw": {"type": "object"}}, "required": ["time", "raw"],
}
RISK_SCHEMA = {
    "title": "gtr2l.Risk", "type": "object",
    "description": "app.risk_monitor.Risk.to_dict(): the world model's risk for one decision step",
    "properties": {"time": _NUM, "f": _NUM, "cost": _NUM, "sigma": _NUM, "aleatoric": _NUM, "epistemic": _NUM,
                   "m_star": _INT, "barrier": _NUM, "shadow_action": {"type": ["array", "null"]},
                   "shadow_f": {"type": ["number", "null"]}, "path": {"type": "array", "items": _XY},
                   "path_sigma": _NUMS, "actor_risk": {"type": "object", "additionalProperties": _NUM}},
    "required": ["time", "f"],
}
EVENTS_SCHEMA = {
    "title": "gtr2l.Event", "type": "object",
    "description": "Something that happened: a Frame event (collision, red light, goal, emergency) or a session "
                   "event (pause, driver switch, device lost...)",
    "properties": {"time": _NUM, "kind": _STR, "detail": _STR, "actor_id": _STR}, "required": ["time", "kind"],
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


def checkpoint_sha256(path: str | Path | None) -> str:
    """sha256 of a checkpoint file ("" when there is none), so a recording names the exact weights that drove."""
    if not path:
        return ""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def recording_path(scenario: str, driver: str, seed: int, root: str | Path = RECORDINGS_DIR) -> Path:
    """recordings/<date>-<scenario>-<driver>-<seed>.mcap (date to the second; -2, -3... if taken)."""
    stem = f"{datetime.now():%Y%m%d-%H%M%S}-{scenario}-{driver}-{seed}"
    root = Path(root)
    path, n = root / f"{stem}.mcap", 2
    while path.exists():
        path, n = root / f"{stem}-{n}.mcap", n + 1
    return path


class Recorder:
    """Writes one session. Methods take simulation time `t` (seconds); call `close()` at the end."""

    def __init__(self, path: str | Path, road_map: RoadMap, metadata: dict[str, Any],
                 flush_interval: float = 0.5, chunk_size: int = 256 * 1024) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.flush_interval = flush_interval
        self._file = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"gtr2l-driving-lab {gtr2l.__version__}")
        self._lock = threading.Lock()
        self.metadata = self._metadata(metadata)
        self._writer.add_metadata(METADATA_NAME, self.metadata)
        self._channels = {}
        for topic, (name, schema) in CHANNELS.items():
            schema_id = self._writer.register_schema(name, "jsonschema", dumps(schema))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        self._scene = foxglove.SceneWriter()
        self._offset = 0.0  # added to simulation time after an episode restart in the same file
        self._last_t = -math.inf
        self._last_frame_t = -math.inf
        self.closed = False
        self.messages = 0
        self._add("/road_map", 0.0, dumps(road_map))
        self._add("/scene/map", 0.0, foxglove.map_scene(road_map))
        self.flush()

    @staticmethod
    def _metadata(metadata: dict[str, Any]) -> dict[str, str]:
        md = {"scenario": "", "flow": "", "seed": "", "driver": "", "participant": "",
              "software_version": gtr2l.__version__, "checkpoint_sha256": "",
              "started_at": datetime.now().astimezone().isoformat(timespec="seconds")}
        for k, v in metadata.items():
            md[str(k)] = v if isinstance(v, str) else dumps(v).decode()
        if not md["checkpoint_sha256"] and md.get("checkpoint"):
            md["checkpoint_sha256"] = checkpoint_sha256(metadata["checkpoint"])
        return md

    # -- writing ----------------------------------------------------------------------------------------
    def _log_time(self, t: float) -> float:
        return self._offset + float(t)

    def _add(self, topic: str, log_t: float, data: bytes) -> None:
        ns = max(0, int(round(log_t * 1e9)))
        self._writer.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns)
        self.messages += 1
        self._last_t = max(self._last_t, log_t)

    def _maybe_flush(self) -> None:
        if time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Finish the open chunk, write it and fsync: everything so far survives a crash."""
        with self._lock:
            if self.closed:
                return
            self._writer.flush()
            os.fsync(self._file.fileno())
            self._last_flush = time.monotonic()

    def write_frame(self, frame: Frame) -> None:
        """/frame, the Foxglove scene (/scene) and the ego transform (/tf) for one simulation step.

        The frame's events stay inside /frame; the session reports them through `write_event` (as the app
        contract has it), which puts them on /events and Foxglove's /log once.
        """
        with self._lock:
            if frame.time < self._last_frame_t - 1e-9:  # a new episode into the same file
                self._offset = self._last_t + 0.1 - frame.time
                self._add("/events", self._log_time(frame.time),
                          dumps({"time": frame.time, "kind": "episode_start", "detail": "", "actor_id": ""}))
            self._last_frame_t = frame.time
            t = self._log_time(frame.time)
            self._add("/frame", t, dumps(frame))  # == Frame.to_dict() as JSON (inf goal -> null)
            self._add("/scene", t, self._scene.frame_scene(frame, t))
            self._add("/tf", t, foxglove.frame_transform(frame, t))
        self._maybe_flush()

    def write_action(self, t: float, action, driver: str) -> None:
        with self._lock:
            self._add("/action", self._log_time(t),
                      dumps({"time": t, "action": np.asarray(action, dtype=float).reshape(-1).tolist(), "driver": driver}))
        self._maybe_flush()

    def write_input(self, t: float, raw: dict[str, Any]) -> None:
        with self._lock:
            self._add("/input", self._log_time(t), dumps({"time": t, "raw": raw}))
        self._maybe_flush()

    def write_risk(self, t: float, risk: dict[str, Any]) -> None:
        """A Risk.to_dict(); also recolours road users by their risk share and draws the predicted path."""
        with self._lock:
            lt = self._log_time(t)
            self._add("/risk", lt, dumps({**risk, "time": t}))
            self._add("/scene/risk", lt, foxglove.risk_scene(risk, lt))
            self._scene.actor_risk = dict(risk.get("actor_risk") or {})
        self._maybe_flush()

    def write_event(self, t: float, event: dict[str, Any]) -> None:
        """A session event (pause, driver switch, device lost/back, ...) on /events and Foxglove's /log."""
        body = {"time": t, "kind": "event", "detail": "", "actor_id": "", **event}
        with self._lock:
            lt = self._log_time(t)
            self._add("/events", lt, dumps(body))
            self._add("/log", lt, foxglove.log_message(lt, body))
        self._maybe_flush()

    def close(self) -> None:
        """Write the summary (indexes, statistics) and footer; the file is then complete."""
        with self._lock:
            if self.closed:
                return
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self.closed = True

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
