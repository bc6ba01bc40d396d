"""Every session to MCAP: the project's JSON channels plus Foxglove's well-known ones (recordings/README.md).

Log time is simulation time (nanoseconds since the episode's reset), so a replay or Foxglove's timeline
runs in simulated seconds whatever the wall-clock pace was. If a recorder is handed a frame whose time
goes backwards (the session restarted the episode into the same file) later log times are offset to stay
increasing and a `/events` "episode_start" marks the seam.

Where the work happens: a step only queues its messages (a Frame or Risk as the object, small messages as
JSON bytes). They are JSON-encoded (orjson, ~20 µs a frame with 45 road users) either in the real-time loop's
spare time (`Recorder.idle()`, which Session.run calls before it sleeps) or, when steps run back to back
(`--headless`), at the hand-over from inside a step. Hand-overs to the recording process (one per app,
started on first use, at SCHED_IDLE priority) come every SEND_INTERVAL wall seconds (or SEND_BATCH
messages), each a non-blocking socket write from the calling thread. The recording process builds the
Foxglove scene, writes the MCAP (`McapSink`) and compresses: ~0.3 ms of CPU per step, about a bare SUMO step,
on another core. The JSON encoding cannot leave the session's process: it holds the GIL wherever in that
process it runs, and no cheaper way to get a Frame out of the process exists here (pickle and marshal take
longer). Measured side by side by benchmarks/recording.py (benchmarks/results/recording.md).
`Recorder(..., background=False)` writes in the calling thread instead.

Crash safety: the sink writes small zstd chunks and, at least every `flush_interval` wall seconds (0.5 s),
finishes the open chunk, writes it and fsyncs. If the app is killed with SIGKILL the recording process sees
its socket close, writes what it was sent and finishes the file properly, so at most the last hand-over
interval (0.1 s) is lost (plus, when the recording process lags behind a `--headless` run, what the socket
had not taken yet); if both die (or the machine does), the complete chunks read back
(`app.replay.load_recording` tolerates the missing summary and footer) and at most the last flush interval
is lost. The metadata record and the road map are written and synced first.
"""
from __future__ import annotations

import atexit
import dataclasses
import hashlib
import math
import os
import pickle
import signal
import socket
import subprocess
import struct
import sys
import threading
import time
import weakref
from datetime import datetime
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import orjson
from mcap.writer import CompressionType, Writer

import gtr2l
from app import foxglove
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import Frame, RoadMap

RECORDINGS_DIR = Path("recordings")
PROFILE = "gtr2l"
METADATA_NAME = "session"
SEND_INTERVAL = 0.1  # wall seconds between hand-overs to the recording process
SEND_BATCH = 1024  # ... or this many messages, whichever comes first (bounds what a step keeps queued)
REPLY_TIMEOUT = 60.0  # seconds to wait for the recording process to open / close a file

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


class McapSink:
    """Writes one MCAP file from messages already serialised to JSON bytes (the recording process runs these).

    `write(kind, t, payload)`: kind is "frame" | "action" | "input" | "risk" | "event", `t` the simulation
    time, `payload` the message's JSON bytes (a frame, risk or event also becomes Foxglove messages).
    """

    def __init__(self, path: str, road_map_json: bytes, metadata: dict[str, str],
                 flush_interval: float = 0.5, chunk_size: int = 256 * 1024) -> None:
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
                self._add("/events", self._offset + t,
                          dumps({"time": t, "kind": "episode_start", "detail": "", "actor_id": ""}))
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


# -- the recording process ---------------------------------------------------------------------------------
def _background_priority() -> None:
    """Run only on a CPU nothing else wants (Linux SCHED_IDLE; elsewhere nice 19): the session, its rendering
    and its agent always go first."""
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return
    except (AttributeError, OSError):
        pass
    try:
        os.nice(19)
    except (AttributeError, OSError):
        pass


def _serve(conn) -> None:
    """The recording process: open / write / close sinks as told; finish every file when the app goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the app's to handle; it then closes us cleanly
    _background_priority()
    sinks: dict[int, McapSink] = {}
    failed: dict[int, str] = {}
    while True:
        try:
            if not conn.poll(0.1):
                for sink in sinks.values():
                    sink.maybe_flush()
                continue
            msg = conn.recv()
        except (EOFError, OSError):  # the app died (SIGKILL...): keep everything it sent
            break
        op, rid = msg[0], msg[1]
        if op == "stop":
            break
        try:
            if op == "batch":
                if rid in sinks:
                    for kind, t, payload in msg[2]:
                        sinks[rid].write(kind, t, payload)
                continue
            if op == "open":
                sinks[rid] = McapSink(*msg[2:])
            elif op == "flush" and rid in sinks:
                sinks[rid].flush()
            elif op == "close" and rid in sinks:
                sinks.pop(rid).close()
            conn.send(("error", rid, failed.pop(rid)) if rid in failed else ("ok", rid, ""))
        except Exception as err:  # disk full, permission denied...: drop the file, tell the app when it asks
            failed[rid] = f"{type(err).__name__}: {err}"
            sinks.pop(rid, None)
            if op != "batch":
                conn.send(("error", rid, failed.pop(rid)))
    for sink in sinks.values():
        try:
            sink.close()
        except Exception:
            pass


class _RecordingService:
    """The app's handle on its recording process (`python -m app.recorder FD`, talking over a socket pair).

    A plain subprocess rather than multiprocessing: "spawn" re-imports the parent's main script, which breaks
    any script without an `if __name__ == "__main__"` guard. Messages are framed as multiprocessing's
    Connection frames them (the process reads them with Connection.recv) and written without blocking from the
    caller's thread: what the socket does not take now waits in `outgoing` and goes with the next message (or
    when `drain` blocks for it: before a request, at close). No sender thread: one woken per hand-over has to
    take the GIL from the session's thread to pickle and send.
    """

    def __init__(self) -> None:
        ours, theirs = socket.socketpair()
        root = str(Path(__file__).resolve().parent.parent)
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        self.proc = subprocess.Popen([sys.executable, "-m", "app.recorder", str(theirs.fileno())],
                                     pass_fds=(theirs.fileno(),), env=env, stdin=subprocess.DEVNULL)
        theirs.close()
        self.sock = ours
        self.conn = Connection(os.dup(ours.fileno()))  # the replies (open / flush / close)
        self.outgoing = bytearray()
        self.broken = ""
        self.send_lock = threading.Lock()
        self.request_lock = threading.Lock()
        self.next_id = 0
        self.open: weakref.WeakSet = weakref.WeakSet()

    def alive(self) -> bool:
        return self.proc.poll() is None and not self.broken

    def drain(self, block: bool) -> None:
        """Write what is waiting; with `block`, all of it."""
        flags = 0 if block else socket.MSG_DONTWAIT
        while self.outgoing and not self.broken:
            try:
                sent = self.sock.send(self.outgoing, flags)
            except BlockingIOError:
                return
            except OSError as err:
                self.broken = f"{type(err).__name__}: {err}"
                return
            del self.outgoing[:sent]

    def post(self, msg, path) -> None:
        if self.broken:
            raise UserError(f"recording {path}: the recording process has stopped ({self.broken})")
        data = pickle.dumps(msg, pickle.HIGHEST_PROTOCOL)
        with self.send_lock:
            self.outgoing += struct.pack("!i", len(data))  # Connection's frame header (messages < 2 GiB)
            self.outgoing += data
            self.drain(block=False)

    def request(self, msg, path) -> None:
        """Send (after everything posted before) and wait for the answer; a failure is a UserError."""
        with self.request_lock:
            self.post(msg, path)
            with self.send_lock:
                self.drain(block=True)
            deadline = time.monotonic() + REPLY_TIMEOUT
            try:
                while True:
                    if not self.conn.poll(0.2):
                        if self.proc.poll() is not None:
                            raise UserError(f"recording {path}: the recording process has stopped "
                                            f"(exit code {self.proc.returncode})")
                        if time.monotonic() > deadline:
                            raise UserError(f"recording {path}: the recording process did not answer")
                        continue
                    status, rid, text = self.conn.recv()
                    if rid == msg[1]:
                        break
            except (EOFError, OSError):
                raise UserError(f"recording {path}: the recording process has stopped") from None
        if status == "error":
            raise UserError(f"cannot record to {path} ({text}); check the folder is writable and has space")

    def stop(self) -> None:
        """Finish any file still open, then end the process (at exit)."""
        for sink in list(self.open):
            try:
                sink.close()
            except Exception:
                pass
        try:
            self.post(("stop", -1), "")
            with self.send_lock:
                self.drain(block=True)
        except UserError:
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()


_SERVICE: _RecordingService | None = None
_SERVICE_LOCK = threading.Lock()


def _service() -> _RecordingService:
    global _SERVICE
    with _SERVICE_LOCK:
        if _SERVICE is None or not _SERVICE.alive():
            _SERVICE = _RecordingService()
            atexit.register(_SERVICE.stop)  # finish open files when the app exits
        return _SERVICE


class _RemoteSink:
    """The app's side of one file in the recording process: batches messages and hands them over.

    Frames and Risks arrive as the objects (not changed afterwards) and are JSON-encoded in the real-time
    loop's spare time (`hand_over`, from Recorder.idle), else at the hand-over from inside `write`. Either way
    they go to the recording process every SEND_INTERVAL wall seconds (or SEND_BATCH messages). The encoding
    costs the same either way; done in the spare time it stays out of the steps.
    """

    def __init__(self, path: Path, *open_args) -> None:
        self.service = _service()
        self.path = path
        with _SERVICE_LOCK:
            self.id = self.service.next_id
            self.service.next_id += 1
        self.pending: list[tuple[str, float, Any]] = []
        self.lock = threading.Lock()
        self.last_send = time.monotonic()
        self.closed = False
        self.service.request(("open", self.id, str(path), *open_args), path)
        self.service.open.add(self)

    def write(self, kind: str, t: float, payload) -> None:
        with self.lock:
            self.pending.append((kind, t, payload))
            if kind == "frame" and (len(self.pending) >= SEND_BATCH
                                    or time.monotonic() - self.last_send >= SEND_INTERVAL):
                self._send()

    def hand_over(self) -> None:
        """Encode what is queued now; send it once SEND_INTERVAL has passed since the last hand-over (each socket
        write wakes the recording process, which costs the session's next step more than a write per step saves)."""
        with self.lock:
            self._encode_pending()
            if time.monotonic() - self.last_send >= SEND_INTERVAL:
                self._send()

    def _encode_pending(self) -> None:
        """The queued Frames and Risks as their JSON bytes (what is bytes already stays as it is)."""
        self.pending = [(kind, t, p if type(p) is bytes else dumps(p)) for kind, t, p in self.pending]

    def _send(self) -> None:
        if self.pending:
            self._encode_pending()
            batch, self.pending = self.pending, []
            self.service.post(("batch", self.id, batch), self.path)
        self.last_send = time.monotonic()

    def flush(self) -> None:
        with self.lock:
            self._send()
            self.service.request(("flush", self.id), self.path)

    def close(self) -> None:
        with self.lock:
            if self.closed:
                return
            self.closed = True
            self._send()
            self.service.open.discard(self)
            self.service.request(("close", self.id), self.path)


class Recorder:
    """Records one session to `path`. Methods take simulation time `t` (seconds); call `close()` at the end.

    The file is complete (summary and footer written) when `close()` returns.
    """

    def __init__(self, path: str | Path, road_map: RoadMap, metadata: dict[str, Any], flush_interval: float = 0.5,
                 chunk_size: int = 256 * 1024, background: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.metadata = self._metadata(metadata)
        args = (dumps(road_map), self.metadata, flush_interval, chunk_size)
        if background and os.name != "nt":  # the recording process inherits a socket: POSIX only
            self._sink = _RemoteSink(self.path, *args)
        else:
            try:
                self._sink = McapSink(str(self.path), *args)
            except OSError as err:
                raise UserError(f"cannot record to {self.path} ({err}); check the folder is writable") from None
        self.closed = False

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

    def write_frame(self, frame: Frame) -> None:
        """/frame, the Foxglove scene (/scene) and the ego transform (/tf) for one simulation step.

        The frame's events stay inside /frame; the session reports them through `write_event` (as the app
        contract has it), which puts them on /events and Foxglove's /log once.
        """
        self._sink.write("frame", frame.time, frame)  # encoded as Frame.to_dict() JSON (inf goal -> null) by the sink

    def write_action(self, t: float, action, driver: str) -> None:
        self._sink.write("action", t, dumps({"time": t, "action": action, "driver": driver}))

    def write_input(self, t: float, raw: dict[str, Any]) -> None:
        self._sink.write("input", t, dumps({"time": t, "raw": raw}))

    def write_risk(self, t: float, risk) -> None:
        """An app.risk_monitor.Risk (not changed afterwards: it is encoded later, as Risk.to_dict() JSON) or such
        a dict; also recolours road users by their risk share and draws the predicted path."""
        if isinstance(risk, dict):
            self._sink.write("risk", t, dumps({**risk, "time": t}))
        else:
            self._sink.write("risk", t, risk if risk.time == t else dataclasses.replace(risk, time=t))

    def write_event(self, t: float, event: dict[str, Any]) -> None:
        """A session event (pause, driver switch, device lost/back, ...) on /events and Foxglove's /log."""
        self._sink.write("event", t, dumps({"time": t, "kind": "event", "detail": "", "actor_id": "", **event}))

    def idle(self) -> None:
        """Encode what the steps queued, and hand it over if SEND_INTERVAL has passed since the last hand-over.
        The real-time loop calls this in its spare time before it sleeps, so a step only queues its messages (the
        encoding, ~20 µs a frame, and the socket write run between steps)."""
        self._sink.hand_over()

    def flush(self) -> None:
        """Make everything written so far durable now (it happens by itself every flush interval)."""
        self._sink.flush()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._sink.close()
            from app.recordings_index import index_in_background

            index_in_background(self.path)  # the library lists it without reading the file again

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


if __name__ == "__main__":  # the recording process: python -m app.recorder FD
    _serve(Connection(int(sys.argv[1])))
