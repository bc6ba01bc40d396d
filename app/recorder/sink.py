"""`McapSink`: one MCAP file, written in small zstd chunks that are fsync'd as they go.

At least every `flush_interval` wall seconds (0.5 s) the sink finishes the open chunk, writes it and fsyncs,
so if the process dies (or the machine does) the complete chunks read back (`app.replay.load_recording`
tolerates the missing summary and footer) and at most the last flush interval is lost;
tests/app/test_recorder.py kills a session mid-recording to check it. It runs in the recording process
(app/recorder/process.py), or in the session's own thread with `Recorder(..., background=False)`.
"""

from __future__ import annotations

import math
import os
import time

import orjson
from mcap.writer import CompressionType, Writer

import gtr2l
from app import foxglove
from app.recorder.schemas import CHANNELS, METADATA_NAME, PROFILE, dumps


class McapSink:
    """Writes one MCAP file from messages already serialised to JSON bytes (or a Frame / Risk, encoded here).

    `write(kind, t, payload)`: kind is "frame" | "action" | "input" | "risk" | "event", `t` the simulation
    time, `payload` the message's JSON bytes (a frame, risk or event also becomes Foxglove messages).
    """

    def __init__(
        self,
        path: str,
        road_map_json: bytes,
        metadata: dict[str, str],
        flush_interval: float = 0.5,
        chunk_size: int = 256 * 1024,
    ) -> None:
        self.flush_interval = flush_interval
        self._file = open(path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=f"gtr2l-driving-lab {gtr2l.__version__}")
        self._writer.add_metadata(METADATA_NAME, metadata)
        self._channels = {}
        for topic, (name, schema) in CHANNELS.items():
            schema_id = self._writer.register_schema(name, "jsonschema", dumps(schema))
            self._channels[topic] = self._writer.register_channel(topic, "json", schema_id)
        self._scene = foxglove.SceneWriter()
        self._offset = 0.0  # added to simulation time after an episode restart in the same file
        self._last_t = 0.0
        self._last_frame_t = -math.inf
        self._dirty = False
        self.closed = False
        self._add("/road_map", 0.0, road_map_json)
        self._add("/scene/map", 0.0, foxglove.map_scene(orjson.loads(road_map_json)))
        self.flush()

    def _add(self, topic: str, log_t: float, data: bytes) -> None:
        ns = max(0, int(round(log_t * 1e9)))
        self._writer.add_message(self._channels[topic], log_time=ns, data=data, publish_time=ns)
        self._last_t = max(self._last_t, log_t)
        self._dirty = True

    def write(self, kind: str, t: float, payload) -> None:
        if type(payload) is not bytes:  # a Frame or Risk handed over as the object (Recorder(background=False))
            payload = dumps(payload)
        if kind == "frame":
            if t < self._last_frame_t - 1e-9:  # a new episode into the same file
                self._offset = self._last_t + 0.1 - t
                self._add(
                    "/events",
                    self._offset + t,
                    dumps({"time": t, "kind": "episode_start", "detail": "", "actor_id": ""}),
                )
            self._last_frame_t = t
            lt = self._offset + t
            frame = orjson.loads(payload)
            self._add("/frame", lt, payload)
            self._add("/scene", lt, self._scene.frame_scene(frame, lt))
            self._add("/tf", lt, foxglove.frame_transform(frame, lt))
        elif kind == "risk":
            lt = self._offset + t
            risk = orjson.loads(payload)
            self._add("/risk", lt, payload)
            self._add("/scene/risk", lt, foxglove.risk_scene(risk, lt))
            self._scene.actor_risk = dict(risk.get("actor_risk") or {})
        elif kind == "event":
            lt = self._offset + t
            self._add("/events", lt, payload)
            self._add("/log", lt, foxglove.log_message(lt, orjson.loads(payload)))
        else:  # "action" | "input"
            self._add("/" + kind, self._offset + t, payload)
        self.maybe_flush()

    def hand_over(self) -> None:  # written as they come: nothing waits
        self.maybe_flush()

    def maybe_flush(self) -> None:
        if self._dirty and time.monotonic() - self._last_flush >= self.flush_interval:
            self.flush()

    def flush(self) -> None:
        """Finish the open chunk, write it and fsync: everything so far survives a crash."""
        self._writer.flush()
        os.fsync(self._file.fileno())
        self._last_flush = time.monotonic()
        self._dirty = False

    def close(self) -> None:
        """Write the summary (indexes, statistics) and footer; the file is then complete."""
        if self.closed:
            return
        self.closed = True
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
