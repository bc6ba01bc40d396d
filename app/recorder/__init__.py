"""Every session to MCAP: the project's JSON channels plus Foxglove's well-known ones (recordings/README.md).

`Recorder` is the one class the app uses. Log time is simulation time (nanoseconds since the episode's reset),
so a replay or Foxglove's timeline runs in simulated seconds whatever the wall-clock pace was. If a recorder is
handed a frame whose time goes backwards (the session restarted the episode into the same file) later log
times are offset to stay increasing and a `/events` "episode_start" marks the seam.

The parts, one job each:
  schemas.py   the topics, their JSON schemas and the JSON encoding of every message (what a file holds);
  sink.py      `McapSink`, writing one file with fsync'd chunks (a crash loses at most `flush_interval`);
  process.py   the recording process that runs the sinks beside the app, and the app's side of it.
By default the sink runs in the recording process; `Recorder(..., background=False)` runs it in the calling
thread. The metadata record and the road map are written and synced first.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from datetime import datetime
from pathlib import Path
from typing import Any

import gtr2l
from app.recorder.process import RemoteSink
from app.recorder.schemas import dumps
from app.recorder.sink import McapSink
from gtr2l.errors import UserError
from gtr2l.scenarios.frame import Frame, RoadMap

RECORDINGS_DIR = Path("recordings")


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
    """Records one session to `path`. Methods take simulation time `t` (seconds); call `close()` at the end.

    The file is complete (summary and footer written) when `close()` returns.
    """

    def __init__(
        self,
        path: str | Path,
        road_map: RoadMap,
        metadata: dict[str, Any],
        flush_interval: float = 0.5,
        chunk_size: int = 256 * 1024,
        background: bool = True,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.metadata = self._metadata(metadata)
        args = (dumps(road_map), self.metadata, flush_interval, chunk_size)
        if background and os.name != "nt":  # the recording process inherits a socket: POSIX only
            self._sink: RemoteSink | McapSink = RemoteSink(self.path, *args)
        else:
            try:
                self._sink = McapSink(str(self.path), *args)
            except OSError as err:
                raise UserError(f"cannot record to {self.path} ({err}); check the folder is writable") from None
        self.closed = False

    @staticmethod
    def _metadata(metadata: dict[str, Any]) -> dict[str, str]:
        md = {
            "scenario": "",
            "flow": "",
            "seed": "",
            "driver": "",
            "participant": "",
            "software_version": gtr2l.__version__,
            "checkpoint_sha256": "",
            "started_at": datetime.now().astimezone().isoformat(timespec="seconds"),
        }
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
        encoding and the socket write run between steps; tests/app/test_recorder.py checks that idle() alone
        hands queued frames over)."""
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
