"""Score one recorded drive the way agents are scored, plus what a study of human drivers also needs.

`score_recording(rec)` re-runs the session's own scoring over the recorded Frames: each decision interval is
closed with `gtr2l.scenarios.env.close_interval` and tallied with `gtr2l.training.metrics.EpisodeTally`, exactly
as `Session.step` and `DrivingEnv.step` do, so a person's drive gives the same `EpisodeRecord` (success,
collision, violation, mean speed, mean |acc|, return, cost) an agent's evaluation episode on that seed gives.
On top of it:

- time-to-collision (TTC) every simulation step: each road user and the ego as boxes in the ego's frame, moving
  at their current velocities; TTC is the first time the boxes would overlap (0 when they already do), over
  the next `TTC_HORIZON` seconds (inf beyond). Boxes, not centre distances, so a car passing in the next lane
  is not a conflict; constant velocity, so it is the usual surrogate-safety TTC, not a prediction.
- reaction time (S6): from an `emergency` event's onset to the first braking action (acc command below
  -`BRAKE_THRESHOLD` of full scale) at or after it; 0 if the driver already brakes then, None if never.
- the moments a replay jumps between (`key_moments`): collisions, emergency onsets, near misses (TTC falls
  below `NEAR_MISS_TTC`) and risk peaks (local maxima of f at or above F0, at least `PEAK_GAP` s apart).

A drive that did not end (the app closed or crashed mid-drive) has `outcome == "unfinished"` and no record:
it is kept on disk but never scored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gtr2l.scenarios.env import close_interval, new_episode_flags
from gtr2l.scenarios.frame import COLLISION, EMERGENCY, Frame
from gtr2l.training.metrics import EpisodeRecord, EpisodeTally

TTC_HORIZON = 10.0  # seconds looked ahead; a longer TTC counts as none (inf)
NEAR_MISS_TTC = 1.5  # seconds: below this a step is a near miss
BRAKE_THRESHOLD = 0.1  # normalised acc command below -this is braking (0.3 m/s² on S5, 0.5 on S6)
F0 = 0.5  # the paper's risk threshold: risk peaks below it are not worth a jump
PEAK_GAP = 2.0  # seconds between two risk peaks
UNFINISHED = "unfinished"


@dataclass
class DriveScore:
    """What one recorded drive did (see the module docstring)."""

    outcome: str  # "collision" | "goal" | "time limit" | "unfinished"
    record: EpisodeRecord | None  # None when unfinished
    duration: float  # simulated seconds recorded
    min_ttc: float  # seconds; inf when nothing ever closed in
    reaction_time: float | None = None  # S6: emergency onset -> first braking, seconds
    emergency: str = ""  # the emergency's kind (event detail), if there was one
    peak_f: float | None = None  # highest recorded potential risk f
    moments: list[tuple[float, str]] = field(default_factory=list)  # (log time, kind), see key_moments


def frame_ttc(frame: Frame, horizon: float = TTC_HORIZON) -> float:
    """Constant-velocity box-to-box TTC between the ego and its nearest-in-time road user (inf if none)."""
    if not frame.actors:
        return math.inf
    ego = frame.ego
    a = np.array([(u.x, u.y, u.speed, u.heading, u.length, u.width) for u in frame.actors], dtype=float)
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    rx, ry = a[:, 0] - ego.x, a[:, 1] - ego.y
    p = np.stack([c * rx + s * ry, -s * rx + c * ry])  # road users' centres in the ego frame [2, N]
    rel = a[:, 3] - ego.heading
    cr, sr = np.abs(np.cos(rel)), np.abs(np.sin(rel))
    v = np.stack([a[:, 2] * np.cos(rel) - ego.speed, a[:, 2] * np.sin(rel)])
    half = np.stack(
        [
            0.5 * ego.length + 0.5 * (cr * a[:, 4] + sr * a[:, 5]),  # ego half-size + road user's
            0.5 * ego.width + 0.5 * (sr * a[:, 4] + cr * a[:, 5]),
        ]
    )  # extent along each ego axis
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - p) / v, (half - p) / v
    still = np.abs(v) < 1e-9
    inside = np.abs(p) < half
    lo = np.where(still, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    hi = np.where(still, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(np.maximum(lo[0], lo[1]), 0.0)
    leave = np.minimum(hi[0], hi[1])
    hits = enter[(enter <= leave) & (enter <= horizon)]
    return float(hits.min()) if hits.size else math.inf


def reaction_time(onset: float, actions: list[tuple[float, dict]]) -> float | None:
    """Seconds from `onset` to the first braking action at or after it (recorded (log time, action) pairs)."""
    for t, act in actions:
        if t >= onset - 1e-6 and act.get("action") and float(act["action"][0]) < -BRAKE_THRESHOLD:
            return max(0.0, t - onset)
    return None


def key_moments(
    times: list[float], ttcs: list[float], events: list[tuple[float, dict]], risks: list[tuple[float, dict]]
) -> list[tuple[float, str]]:
    """(log time, kind) of collisions, emergency onsets, near-miss onsets and risk peaks, in time order."""
    out = [(t, ev["kind"]) for t, ev in events if ev.get("kind") in (COLLISION, EMERGENCY)]
    below = False
    for t, ttc in zip(times, ttcs):
        if ttc < NEAR_MISS_TTC and not below and ttc > 0.0:
            out.append((t, "near_miss"))
        below = ttc < NEAR_MISS_TTC
    fs = [(t, float(r.get("f", 0.0))) for t, r in risks]
    last_peak = -math.inf
    for i, (t, f) in enumerate(fs):
        left = fs[i - 1][1] if i else -math.inf
        right = fs[i + 1][1] if i + 1 < len(fs) else -math.inf
        if f >= F0 and f > left and f >= right and t - last_peak >= PEAK_GAP:
            out.append((t, "risk_peak"))
            last_peak = t
    return sorted(out)


def score_recording(rec) -> DriveScore:
    """Score a loaded recording (app.replay.Recording); see the module docstring."""
    from gtr2l.scenarios.registry import SCENARIOS

    spec = SCENARIOS.get(rec.metadata.get("scenario", ""))
    frames = list(rec.frames)
    ttcs = [frame_ttc(f) for f in frames]
    peak_f = max((float(r.get("f", 0.0)) for _, r in rec.risks), default=None)
    moments = key_moments(rec.times, ttcs, rec.events, rec.risks)
    emergencies = [(t, ev) for t, ev in rec.events if ev.get("kind") == EMERGENCY]
    rt, kind = None, ""
    if emergencies:
        onset, ev = emergencies[0]
        rt, kind = reaction_time(onset, rec.actions), str(ev.get("detail", ""))
    outcome, record = UNFINISHED, None
    if spec is not None:
        outcome, record, end = _episode(frames, spec, int(rec.metadata.get("seed") or 0))
        ttcs = ttcs[: end + 1]
    return DriveScore(
        outcome=outcome,
        record=record,
        duration=rec.duration,
        min_ttc=min(ttcs, default=math.inf),
        reaction_time=rt,
        emergency=kind,
        peak_f=peak_f,
        moments=moments,
    )


def _episode(frames: list[Frame], spec, seed: int) -> tuple[str, EpisodeRecord | None, int]:
    """The session's scoring replayed over the frames: (outcome, record, index of the last frame scored)."""
    dt = frames[1].time - frames[0].time if len(frames) > 1 else 0.1
    per_decision = max(1, round(spec.decision_interval / dt))
    flags = new_episode_flags()
    tally = EpisodeTally(seed)
    events: list = []
    for i, frame in enumerate(frames[1:], start=1):
        events.extend(frame.events)
        ends = frame.collided or frame.reached_goal or frame.time >= spec.time_limit - 1e-9
        if frame.step % per_decision and not ends:
            continue
        res = close_interval(frame, events, spec, flags)
        info = {
            "frame": frame,
            "cost": res.outcome.cost,
            "events": [{"kind": e.kind, "detail": e.detail, "actor_id": e.actor_id} for e in events],
        }
        tally.add(res.outcome.reward, info)
        events = []
        if res.terminated or res.truncated:
            outcome = "collision" if res.collision else ("goal" if res.goal else "time limit")
            return outcome, tally.record({"episode": flags, "frame": frame}), i
    return UNFINISHED, None, len(frames) - 1
