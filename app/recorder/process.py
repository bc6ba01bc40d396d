"""The recording process: one per app, started on first use, writing every file the app records.

The session's side only queues its messages: a Frame or a Risk as the object, small messages as JSON bytes.
`RemoteSink` JSON-encodes them in the real-time loop's spare time (`Recorder.idle()`, which Session.run calls
before it sleeps) or, when steps run back to back (`--headless`), at the hand-over from inside a step.
Hand-overs come every SEND_INTERVAL wall seconds (or SEND_BATCH messages), each a non-blocking socket write
from the calling thread. The recording process (`serve`, at SCHED_IDLE priority on another core) builds the
Foxglove scene, writes the MCAP (`McapSink`) and compresses. The JSON encoding stays in the session's process:
a Frame has to become bytes before another process can write it. Why this is the default rather than writing
in the session's thread (`Recorder(..., background=False)`): measured side by side by benchmarks/recording.py
(benchmarks/results/recording.md).

Crash safety: if the app is killed with SIGKILL the recording process sees its socket close, writes what it
was sent and finishes the file properly, so at most the last hand-over interval is lost (plus, when the
recording process lags behind a `--headless` run, what the socket had not taken yet); if both die, the
sink's fsync'd chunks read back. tests/app/test_recorder.py kills the app, and the app with this process,
and checks that at most the last second is lost.
"""

from __future__ import annotations

import atexit
import os
import pickle
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import weakref
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from app.recorder.schemas import dumps
from app.recorder.sink import McapSink
from gtr2l.errors import UserError

SEND_INTERVAL = 0.1  # wall seconds between hand-overs to the recording process
SEND_BATCH = 1024  # ... or this many messages, whichever comes first (bounds what a step keeps queued)
REPLY_TIMEOUT = 60.0  # seconds to wait for the recording process to open / close a file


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


def serve(conn) -> None:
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


class RecordingService:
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
        root = str(Path(__file__).resolve().parents[2])  # the repository, for `-m app.recorder`
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.recorder", str(theirs.fileno())],
            pass_fds=(theirs.fileno(),),
            env=env,
            stdin=subprocess.DEVNULL,
        )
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
                            raise UserError(
                                f"recording {path}: the recording process has stopped "
                                f"(exit code {self.proc.returncode})"
                            )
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


_SERVICE: RecordingService | None = None
_SERVICE_LOCK = threading.Lock()


def service() -> RecordingService:
    global _SERVICE
    with _SERVICE_LOCK:
        if _SERVICE is None or not _SERVICE.alive():
            _SERVICE = RecordingService()
            atexit.register(_SERVICE.stop)  # finish open files when the app exits
        return _SERVICE


class RemoteSink:
    """The app's side of one file in the recording process: batches messages and hands them over.

    Frames and Risks arrive as the objects (not changed afterwards) and are JSON-encoded in the real-time
    loop's spare time (`hand_over`, from Recorder.idle), else at the hand-over from inside `write`. Either way
    they go to the recording process every SEND_INTERVAL wall seconds (or SEND_BATCH messages). The encoding
    costs the same either way; done in the spare time it stays out of the steps.
    """

    def __init__(self, path: Path, *open_args) -> None:
        self.service = service()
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
            if kind == "frame" and (
                len(self.pending) >= SEND_BATCH or time.monotonic() - self.last_send >= SEND_INTERVAL
            ):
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
