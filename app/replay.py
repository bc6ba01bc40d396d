"""Replay a recorded session: `load_recording` reads an MCAP file, `ReplayPlayer` plays it through the views.

Loading streams the file record by record (mcap's StreamReader, chunk CRCs checked), so it needs neither the
summary nor the footer: a file cut short by a crash replays up to its last complete chunk, with a warning.
A missing file, a file that is not MCAP, or one damaged before its first frame is a UserError (one line,
exit code 2).

Seeking: the loader keeps every frame's log time in a sorted array (the index) and the frames as their JSON
bytes, decoded on demand with a small cache, so seeking anywhere in a long recording is a binary search and
one or two decodes, and loading does not pay for decoding every frame.

`main.py replay FILE`: Space plays/pauses, Left/Right seek 5 s, Home/End, [ and ] change speed (x0.25-x8),
N / B jump to the next / previous key moment (collision, emergency onset, near miss, risk peak), a click on
the timeline seeks; the desktop view draws the recorded risk as it did live.
"""

from __future__ import annotations

import bisect
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import orjson

from gtr2l.errors import UserError
from gtr2l.scenarios.frame import COLLISION, GOAL, RED_LIGHT, Frame, RoadMap

MCAP_MAGIC = b"\x89MCAP0\r\n"
SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0)
SEEK_STEP = 5.0  # seconds per Left/Right
NEXT_MOMENT, PREVIOUS_MOMENT = "moment:next", "moment:previous"  # jump between key moments (N / B)
MOMENT_LEAD = 1.0  # a jump lands this many seconds before the moment, to see it happen
MOMENT_LABEL = {
    "collision": "collision",
    "emergency": "emergency onset",
    "near_miss": "near miss (TTC < 1.5 s)",
    "risk_peak": "risk peak",
}
OUTCOMES = {COLLISION: "collision", GOAL: "goal"}


class FrameSequence(Sequence[Frame]):
    """The recording's frames in log-time order, decoded from JSON when first looked at (LRU cache)."""

    def __init__(self, payloads: list[bytes], cache_size: int = 256) -> None:
        self._payloads = payloads
        self._cache: OrderedDict[int, Frame] = OrderedDict()
        self._cache_size = cache_size

    def __len__(self) -> int:
        return len(self._payloads)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[j] for j in range(*i.indices(len(self)))]
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(i)
        frame = self._cache.get(i)
        if frame is None:
            frame = Frame.from_dict(orjson.loads(self._payloads[i]))
            self._cache[i] = frame
            if len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(i)
        return frame

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self[i]


@dataclass
class Recording:
    """A loaded recording. Times (`times`, `frame_at`, the (t, dict) lists) are log times in seconds."""

    path: Path
    metadata: dict[str, str]
    road_map: RoadMap
    frames: FrameSequence
    times: list[float]  # log time of each frame, ascending: the seek index
    risks: list[tuple[float, dict]] = field(default_factory=list)
    actions: list[tuple[float, dict]] = field(default_factory=list)
    inputs: list[tuple[float, dict]] = field(default_factory=list)
    events: list[tuple[float, dict]] = field(default_factory=list)
    complete: bool = True  # summary and footer present (closed cleanly)
    problem: str = ""  # why reading stopped early, if it did

    @property
    def start(self) -> float:
        return self.times[0]

    @property
    def end(self) -> float:
        return self.times[-1]

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def truncated(self) -> bool:
        return not self.complete

    def index_at(self, t: float) -> int:
        """The last frame at or before log time t (the first frame before the start)."""
        return max(0, bisect.bisect_right(self.times, t + 1e-9) - 1)

    def frame_at(self, t: float) -> Frame:
        return self.frames[self.index_at(t)]

    def latest(self, items: list[tuple[float, dict]], t: float) -> dict | None:
        """The newest entry of a (t, dict) list at or before log time t."""
        k = bisect.bisect_right(items, t + 1e-9, key=lambda item: item[0])
        return items[k - 1][1] if k else None

    def risk_at(self, t: float) -> dict | None:
        return self.latest(self.risks, t)


def _problem(err: Exception) -> str:
    text = str(err).strip()
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def load_recording(path: str | Path) -> Recording:
    """Read a recording written by app/recorder/; see the module docstring for what is tolerated."""
    from mcap.records import Channel, Footer, Message, Metadata
    from mcap.stream_reader import StreamReader

    path = Path(path)
    fix = "pass a .mcap file written by the app (recordings/*.mcap)"
    if not path.exists():
        raise UserError(f"recording {path} not found; {fix}")
    if not path.is_file():
        raise UserError(f"recording {path} is not a file; {fix}")
    with open(path, "rb") as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise UserError(f"{path} is not an MCAP recording (no MCAP header); {fix}")
        fh.seek(0)
        topics: dict[int, str] = {}
        metadata: dict[str, str] = {}
        road_map = None
        payloads: list[bytes] = []
        times: list[float] = []
        lists: dict[str, list] = {"/risk": [], "/action": [], "/input": [], "/events": []}
        complete, problem = False, ""
        try:
            for record in StreamReader(fh, validate_crcs=True, record_size_limit=1 << 30).records:
                if isinstance(record, Message):
                    topic = topics.get(record.channel_id)
                    t = record.log_time / 1e9
                    if topic == "/frame":
                        if times and t < times[-1]:
                            raise ValueError(f"/frame log time goes backwards at {t:.3f} s")
                        payloads.append(record.data)
                        times.append(t)
                    elif topic in lists:
                        lists[topic].append((t, orjson.loads(record.data)))
                    elif topic == "/road_map":
                        road_map = RoadMap.from_dict(orjson.loads(record.data))
                elif isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Metadata) and record.name == "session":
                    metadata = dict(record.metadata)
                elif isinstance(record, Footer):
                    complete = True
        except Exception as err:  # a cut or damaged file fails in many ways (EOF, struct, CRC, zstd, JSON)
            problem = _problem(err)
        if payloads:  # the last frame must decode too, or the player would fail on it
            try:
                Frame.from_dict(orjson.loads(payloads[-1]))
            except Exception as err:
                payloads.pop(), times.pop()
                problem = problem or _problem(err)
    if not payloads:
        if problem:
            raise UserError(f"recording {path} is damaged before its first frame ({problem}); it cannot be replayed")
        raise UserError(f"{path} holds no /frame channel: not a GTR2L Driving Lab recording; {fix}")
    if road_map is None:
        road_map = RoadMap(name=metadata.get("scenario", "unknown"))
    for items in lists.values():
        items.sort(key=lambda item: item[0])
    return Recording(
        path=path,
        metadata=metadata,
        road_map=road_map,
        frames=FrameSequence(payloads),
        times=times,
        risks=lists["/risk"],
        actions=lists["/action"],
        inputs=lists["/input"],
        events=lists["/events"],
        complete=complete and not problem,
        problem=problem,
    )


class ReplayPlayer:
    """Play / pause / seek / speed over a Recording, and what the views need at the current time."""

    def __init__(self, recording: Recording, speed: float = 1.0, start: float = 0.0) -> None:
        self.rec = recording
        self.t = recording.start
        self.playing = True
        self.speed_index = SPEEDS.index(speed) if speed in SPEEDS else SPEEDS.index(1.0)
        self.quit = False
        self.spec = self._spec()
        self._risk_cache: tuple[int, Any] | None = None
        self._f_series = [(float(r.get("time", t)), float(r.get("f", 0.0))) for t, r in recording.risks]
        self._risk_times = [t for t, _ in recording.risks]
        self._marks = [(t, ev.get("kind", "event")) for t, ev in recording.events]
        self._mark_times = [t for t, _ in self._marks]
        self._moments: list[tuple[float, str]] | None = None  # key moments, found on the first jump
        self.moment: tuple[float, str] | None = None  # the one jumped to last
        self.seek(recording.start + start)

    def _spec(self):
        from gtr2l.scenarios.registry import SCENARIOS

        return SCENARIOS.get(self.rec.metadata.get("scenario", ""))

    # -- controls -----------------------------------------------------------------------------------------
    @property
    def speed(self) -> float:
        return SPEEDS[self.speed_index]

    def toggle(self) -> None:
        if not self.playing and self.t >= self.rec.end - 1e-9:
            self.t = self.rec.start  # play again from the start once at the end
        self.playing = not self.playing

    def seek(self, t: float) -> None:
        self.t = min(max(float(t), self.rec.start), self.rec.end)

    @property
    def moments(self) -> list[tuple[float, str]]:
        """Collisions, emergency onsets, near misses (TTC < 1.5 s) and risk peaks (app/drive_scoring.py)."""
        if self._moments is None:
            from app.drive_scoring import frame_ttc, key_moments

            rec = self.rec
            self._moments = key_moments(rec.times, [frame_ttc(f) for f in rec.frames], rec.events, rec.risks)
        return self._moments

    def jump(self, direction: int) -> tuple[float, str] | None:
        """Seek to MOMENT_LEAD seconds before the next (direction +1) or previous (-1) key moment, if any."""
        if direction > 0:
            found = next((m for m in self.moments if m[0] - MOMENT_LEAD > self.t + 1e-3), None)
        else:
            found = next((m for m in reversed(self.moments) if m[0] - MOMENT_LEAD < self.t - 1e-3), None)
        if found is not None:
            self.seek(found[0] - MOMENT_LEAD)
            self.moment = found
        return found

    def seek_fraction(self, frac: float) -> None:
        self.seek(self.rec.start + min(max(frac, 0.0), 1.0) * self.rec.duration)

    def faster(self) -> None:
        self.speed_index = min(self.speed_index + 1, len(SPEEDS) - 1)

    def slower(self) -> None:
        self.speed_index = max(self.speed_index - 1, 0)

    def advance(self, wall_dt: float) -> None:
        """Move the clock by `wall_dt` real seconds at the current speed; stop at the end."""
        if self.playing:
            self.seek(self.t + wall_dt * self.speed)
            if self.t >= self.rec.end - 1e-9:
                self.playing = False

    def handle(self, item) -> None:
        """A command string from the desktop view (raw events are ignored: nobody drives a replay)."""
        from app import session as cmd

        if not isinstance(item, str):
            return
        if item == cmd.QUIT:
            self.quit = True
        elif item == cmd.PAUSE:
            self.toggle()
        elif item.startswith("seek-to-fraction:"):
            self.seek_fraction(float(item.split(":", 1)[1]))
        elif item.startswith("seek:"):
            self.seek(self.t + float(item.split(":", 1)[1]))
        elif item == "speed:up":
            self.faster()
        elif item in (NEXT_MOMENT, PREVIOUS_MOMENT):
            self.jump(+1 if item == NEXT_MOMENT else -1)
        elif item == "speed:down":
            self.slower()
        elif item.startswith("speed:"):  # an absolute factor (the browser view's speed menu)
            factor = float(item.split(":", 1)[1])
            self.speed_index = min(range(len(SPEEDS)), key=lambda i: abs(SPEEDS[i] - factor))

    # -- what to draw ---------------------------------------------------------------------------------------
    def view_state(self) -> tuple[Frame, Frame, float, Any]:
        """(frame_prev, frame, alpha, risk) at the current time: the two frames around it, the recorded Risk."""
        rec = self.rec
        i = rec.index_at(self.t)
        if i + 1 < len(rec.times):
            t0, t1 = rec.times[i], rec.times[i + 1]
            alpha = min(max((self.t - t0) / (t1 - t0), 0.0), 1.0) if t1 > t0 else 1.0
            prev, frame = rec.frames[i], rec.frames[i + 1]
        else:
            prev = frame = rec.frames[i]
            alpha = 1.0
        return prev, frame, alpha, self.risk()

    def risk(self):
        """The newest recorded Risk at the current time, as the Risk object the views draw."""
        k = bisect.bisect_right(self._risk_times, self.t + 1e-9)
        if k == 0:
            return None
        if self._risk_cache is None or self._risk_cache[0] != k:
            from app.risk_monitor import Risk

            self._risk_cache = (k, Risk.from_dict(self.rec.risks[k - 1][1]))
        return self._risk_cache[1]

    def hud(self) -> dict[str, Any]:
        rec, spec = self.rec, self.spec
        frame = rec.frame_at(self.t)
        md = rec.metadata
        k_ev = bisect.bisect_right(self._mark_times, self.t + 1e-9)
        events = [ev for _, ev in rec.events[:k_ev]]
        kinds = [ev.get("kind") for ev in events]
        action = rec.latest(rec.actions, self.t) or {}
        light = frame.next_light()
        outcome = next((OUTCOMES[k] for k in reversed(kinds) if k in OUTCOMES), "")
        if not outcome and spec is not None and frame.time >= spec.time_limit - 1e-9:
            outcome = "time limit"
        notice = f"truncated recording: replaying its first {rec.duration:.1f} s" if rec.truncated else ""
        if self.moment is not None and abs(self.t - (self.moment[0] - MOMENT_LEAD)) < MOMENT_LEAD + 3.0:
            t, kind = self.moment
            notice = (notice + " · " if notice else "") + f"{MOMENT_LABEL.get(kind, kind)} at {t - rec.start:.1f} s"
        seed = md.get("seed", "")
        return {
            "scenario": md.get("scenario", rec.road_map.name),
            "paper_index": spec.paper_index if spec else 0,
            "description": spec.description if spec else "",
            "flow": md.get("flow", ""),
            "seed": int(seed) if seed.isdigit() else seed,
            "driver": action.get("driver", md.get("driver", "")),
            "mode": "replay",
            "time": frame.time,
            "time_limit": spec.time_limit if spec else rec.duration,
            "speed": frame.ego.speed,
            "accel": frame.ego.accel,
            "lane_change": frame.ego.lane_change,
            "lane_index": frame.ego.lane_index,
            "has_lane_change": spec.lane_change if spec else False,
            "goal_distance": frame.goal_distance,
            "light": None if light is None else {"id": light.id, "state": light.state, "distance": light.distance},
            "recording": None,
            "paused": False,
            "status_message": "",
            "notice": notice,
            "outcome": outcome,
            "cost": float(sum(k in (COLLISION, RED_LIGHT) for k in kinds)),
            "action": [float(v) for v in action.get("action", ())],
            "a_max": spec.a_max if spec else 3.0,
            "risk_available": bool(rec.risks),
            "risk_history": self._f_series[: bisect.bisect_right(self._risk_times, self.t + 1e-9)],
            "event_marks": [(float(ev.get("time", t)), kind) for (t, kind), ev in zip(self._marks[:k_ev], events)],
            "decision_interval": spec.decision_interval if spec else 0.5,
            "timeline": {
                "time": self.t - rec.start,
                "duration": rec.duration,
                "playing": self.playing,
                "speed": self.speed,
                "events": [(t - rec.start, kind) for t, kind in self._marks],
            },
            "participant": md.get("participant", ""),
        }


def play(player: ReplayPlayer, view, seconds: float | None = None, fps: float = 60.0, on_frame=None) -> None:
    """Run the replay in `view` until quit (or `seconds` of wall time), at up to `fps` frames per second."""
    view.replay = True
    view.set_map(player.rec.road_map, player.spec)
    began = last = time.perf_counter()
    while not player.quit and (seconds is None or time.perf_counter() - began < seconds):
        for item in view.handle_events():
            player.handle(item)
        if player.quit:
            break
        now = time.perf_counter()
        player.advance(now - last)
        last = now
        prev, frame, alpha, risk = player.view_state()
        view.draw(prev, frame, alpha, risk, player.hud())
        if on_frame is not None:
            on_frame(player)
        spare = 1.0 / fps - (time.perf_counter() - now)
        if spare > 0:
            time.sleep(spare)


def play_library(
    index,
    view,
    seconds: float | None = None,
    fps: float = 30.0,
    refresh_every: float = 5.0,
    on_frame=None,
    where: dict | None = None,
    stop=None,
) -> None:
    """The browser's recordings library (app/recordings_index.py): the list, and any recording opened from it
    replayed in the same page. A file that cannot be opened is said so under the list; nothing else changes.
    Runs until Ctrl+C, `seconds` of wall time, or `stop` (a threading.Event) is set."""
    from app.web import OPEN

    view.show_library(index.rows(**(where or {})))
    view.library_message("pick a recording and press Open")
    player, shown_at = None, time.perf_counter()
    began = last = time.perf_counter()
    while (seconds is None or time.perf_counter() - began < seconds) and not (stop is not None and stop.is_set()):
        for item in view.handle_events():
            if isinstance(item, str) and item.startswith(OPEN):
                rel = item[len(OPEN) :]
                try:
                    if not rel:
                        raise UserError("no recording picked")
                    player = ReplayPlayer(load_recording(index.root / rel))
                except UserError as err:
                    view.library_message(f"cannot open: {err}")
                    continue
                view.replay = True
                view.set_map(player.rec.road_map, player.spec)
                view.library_message(f"playing **{rel}**")
            elif player is not None:
                player.handle(item)
        now = time.perf_counter()
        if now - shown_at >= refresh_every:  # recordings written meanwhile appear
            view.show_library(index.rows(**(where or {})))
            shown_at = now
        if player is not None:
            player.advance(now - last)
            prev, frame, alpha, risk = player.view_state()
            view.draw(prev, frame, alpha, risk, player.hud())
            if on_frame is not None:
                on_frame(player)
        last = now
        spare = 1.0 / fps - (time.perf_counter() - now)
        if spare > 0:
            time.sleep(spare)


def describe(rec: Recording) -> str:
    md = rec.metadata
    lines = [
        f"{rec.path}: {len(rec.frames)} frames, {rec.duration:.1f} s"
        + ("" if rec.complete else f" (truncated: {rec.problem or 'no footer'})"),
        "  "
        + ", ".join(
            f"{k}={md[k]}"
            for k in ("scenario", "flow", "seed", "driver", "participant", "software_version")
            if md.get(k)
        ),
        f"  risk steps {len(rec.risks)}, actions {len(rec.actions)}, events {len(rec.events)}: "
        + (", ".join(sorted({ev.get("kind", "?") for _, ev in rec.events})) or "none"),
    ]
    if md.get("checkpoint_sha256"):
        lines.append(f"  checkpoint sha256 {md['checkpoint_sha256']}")
    return "\n".join(lines)


# -- main.py replay --------------------------------------------------------------------------------------------
def add_arguments(parser) -> None:
    parser.add_argument("file", type=Path, help="a recording (.mcap) written by the app")
    parser.add_argument("--speed", type=float, default=1.0, choices=SPEEDS, help="playback speed")
    parser.add_argument("--start", type=float, default=0.0, help="seconds into the recording to start at")
    parser.add_argument("--info", action="store_true", help="print what the recording holds and exit (no window)")
    parser.add_argument("--screenshot", type=Path, help="draw the frame at --start into this PNG and exit")
    parser.add_argument("--size", default="1280x720", help="window size WxH")
    parser.add_argument(
        "--web", action="store_true", help="replay in the browser view (app/web.py) instead of a window"
    )
    parser.add_argument("--host", default="127.0.0.1", help="--web: address to bind (0.0.0.0 exposes it deliberately)")
    parser.add_argument("--port", type=int, default=8080, help="--web: port (the next free one if taken)")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise UserError(f"--size {text!r} is not WxH (e.g. 1280x720)") from None
    return w, h


def run(args) -> int:
    import sys

    rec = load_recording(args.file)
    if rec.truncated:
        print(
            f"warning: {rec.path} is truncated ({rec.problem or 'no footer'}); replaying its first "
            f"{rec.duration:.1f} s",
            file=sys.stderr,
        )
    if args.info:
        print(describe(rec))
        return 0
    from app.desktop import DesktopView, has_display

    player = ReplayPlayer(rec, speed=args.speed, start=args.start)
    if args.screenshot is not None:
        view = DesktopView(_size(args.size), window=False)
        view.replay = True
        view.set_map(rec.road_map, player.spec)
        player.playing = False
        prev, frame, alpha, risk = player.view_state()
        view.render(prev, frame, alpha, risk, player.hud())
        print(f"wrote {view.screenshot(args.screenshot)}")
        return 0
    if args.web:
        from app.web import WebView

        web = WebView(host=args.host, port=args.port, title=f"GTR2L replay - {rec.path.name}")
        print(f"replay in the browser: open {web.url} - Ctrl+C stops", flush=True)
        try:
            play(player, web)
        finally:
            web.close()
        return 0
    if not has_display():
        raise UserError(
            "no display for the replay window; use --web (browser), --info or --screenshot PNG, "
            "run under Xvfb, or open the file in Foxglove"
        )
    view = DesktopView(_size(args.size), title=f"GTR2L replay - {rec.path.name}")
    try:
        play(player, view)
    finally:
        view.close()
    return 0
