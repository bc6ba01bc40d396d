"""The reference driver: a careful, privileged rule-based driver that certifies a scenario as passable.

It is not a paper baseline. It reads the ground-truth Frame (every road user's true position, speed and
heading) and the static RoadMap, never the observation, and drives the ego along its route by these rules:

1. **Car following, curves and lights** — IDM (`gtr2l.agents.idm`) behind the leader on its route, with a
   red or yellow light it can still stop for as a standing leader at the stop line (it obeys lights), and a
   desired speed that slows it down (at `approach_decel`) to what each curve of its route allows
   (`lateral_accel`), so it turns at junctions at a turning speed.
2. **Prediction** — every other road user is predicted for `horizon` seconds at its current speed: a vehicle
   along the lanes of the RoadMap it is on (every branch where its lane splits, so a turn it might take counts),
   a pedestrian (or a vehicle off every lane) in a straight line along its heading.
3. **Gap acceptance** — the ego's plan is to go on along its route (accelerating at up to `go_accel` towards
   its desired speed). The plan is accepted only if, at every instant of the horizon, the ego's footprint stays
   `margin` clear of every predicted road user as predicted up to `time_buffer` seconds earlier or later (it may
   be faster or slower than predicted), except its leader (car following handles it) and those behind it in
   its own lane, now or where it merges, with room to brake (they follow it).
4. **Yielding** — if the plan conflicts, the ego first tries gentler plans (`gentler_accels`: slower on, so the
   other passes first; at a merge, into the gap behind it), none of which may leave it standing inside a
   junction. If none is clear, it stops short of the first conflict: at the entry of the
   junction in which it lies (it yields at the stop line, not inside the junction), or `stop_gap` before the
   conflict elsewhere (a crossing pedestrian), provided that waiting there is clear too, or conflicts no
   sooner than going on. Otherwise (too late to stop with `max_brake`, or standing in someone's way inside a
   junction) it commits: full acceleration (never more than car following allows) if that is clear, else
   whichever of full acceleration and hardest braking meets a conflict later.
5. It never changes lanes.

Every rule reads only the Frame and the RoadMap, so the same driver runs on every scenario and in the app.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gtr2l.agents.idm import IDMParams, idm_acceleration
from gtr2l.scenarios.env import control_to_action
from gtr2l.scenarios.frame import PEDESTRIAN, Control, Frame, RoadMap
from gtr2l.scenarios.spec import ScenarioSpec


@dataclass(frozen=True)
class ReferenceParams:
    """The reference driver's constants (chosen on training seeds, never on the evaluation seeds)."""

    horizon: float = 8.0
    """s, how far ahead the plan and the other road users are predicted."""
    dt: float = 0.25
    """s, time step of that prediction."""
    go_accel: float = 3.0
    """m/s², the plan's acceleration towards the desired speed."""
    max_brake: float = 4.5
    """m/s², the hardest braking it plans with."""
    margin: float = 0.5
    """m, clearance kept from every predicted road user (footprints as 3 circles each) ..."""
    standing_margin: float = 0.15
    """m, ... or from one standing still (nothing uncertain about where it will be) ..."""
    time_buffer: float = 0.5
    """s, ... wherever it is predicted to be up to this much earlier or later."""
    stop_gap: float = 2.0
    """m, where it stops short of a conflict outside junctions."""
    gentler_accels: tuple[float, ...] = (1.0, 0.0, -1.0, -2.0)
    """m/s², the plans tried when going on would conflict."""
    lateral_accel: float = 3.0
    """m/s², the most it takes in a curve: its speed there is sqrt(that · radius)."""
    approach_decel: float = 1.5
    """m/s², how it slows down before a curve."""
    lane_match: float = 1.6
    """m, how far from a lane's centre line a vehicle counts as on it."""
    heading_match: float = math.radians(35.0)
    """rad, how far a vehicle's heading may differ from the lane's for it to count as on it."""
    idm: IDMParams = IDMParams(max_accel=2.0, comfortable_decel=2.5, time_headway=1.2)
    """Its car following (IDM with these constants)."""


CURVE_WINDOW = 8.0  # m either side over which the route's curvature is measured (ReferenceDriver._curve_speeds)
ROUTE_BAND = 1.6  # m, how far from the ego's route line a road user counts as driving along it
GRID = 4.0  # m, cell size of the lane-point grid (larger than ReferenceParams.lane_match)


class _Polyline:
    """A polyline resampled every `step` metres: points, headings and arc length."""

    def __init__(self, shape, step: float = 0.5):
        pts = np.asarray(shape, dtype=float)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        self.length = float(s[-1])
        n = max(int(self.length / step) + 1, 2)
        self.s = np.linspace(0.0, self.length, n)
        self.xy = np.stack([np.interp(self.s, s, pts[:, 0]), np.interp(self.s, s, pts[:, 1])], axis=1)
        d = np.gradient(self.xy, axis=0)
        self.heading = np.arctan2(d[:, 1], d[:, 0])
        self._unwrapped = np.unwrap(self.heading)

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points and headings at arc lengths `s` (clamped to the polyline)."""
        s = np.clip(s, 0.0, self.length)
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        h = np.interp(s, self.s, self._unwrapped)
        return np.stack([x, y], axis=1), h


def _inside(polygon: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon test for many points."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), dtype=bool)
    xj, yj = polygon[-1]
    for xi, yi in polygon:
        crosses = ((yi > y) != (yj > y)) & (x < (xj - xi) * (y - yi) / (yj - yi + 1e-12) + xi)
        inside ^= crosses
        xj, yj = xi, yi
    return inside


def _circles(xy: np.ndarray, heading: np.ndarray, length: float, width: float) -> tuple[np.ndarray, float]:
    """Three circles covering a length x width footprint centred at `xy`: centres [..., 3, 2] and radius."""
    offsets = np.array([-length / 3.0, 0.0, length / 3.0])
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    centres = np.stack([xy[..., 0:1] + c * offsets, xy[..., 1:2] + s * offsets], axis=-1)
    return centres, math.hypot(length / 6.0, width / 2.0)


class ReferenceDriver:
    """The careful ground-truth driver (rules in the module docstring): `act(frame)` -> normalised action."""

    name = "reference"

    def __init__(self, spec: ScenarioSpec, road_map: RoadMap, params: ReferenceParams = ReferenceParams()):
        self.spec = spec
        self.params = params
        self.route = _Polyline(road_map.route)
        self.speed_cap = self._curve_speeds(spec.v_max)  # per route point: the most it drives from there on
        on_route = self.route.xy
        self.junctions: list[tuple[float, float]] = []  # route arc-length intervals inside a junction
        for area in road_map.areas:
            if area.kind in ("junction", "roundabout") and len(area.shape) >= 3:
                inside = _inside(np.asarray(area.shape, dtype=float), on_route)
                if area.kind == "junction" and inside.any():
                    idx = np.flatnonzero(inside)
                    for run in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1):
                        self.junctions.append((float(self.route.s[run[0]]), float(self.route.s[run[-1]])))
        self.junctions.sort()
        lanes = [ln for ln in road_map.lanes if ln.kind in ("driving", "internal") and len(ln.shape) >= 2]
        self.lanes = [_Polyline(ln.shape) for ln in lanes]
        starts = np.array([p.xy[0] for p in self.lanes]) if lanes else np.zeros((0, 2))
        self.successors = [np.flatnonzero(np.linalg.norm(starts - p.xy[-1], axis=1) < 0.5).tolist() for p in self.lanes]
        if lanes:
            self._pts = np.concatenate([p.xy for p in self.lanes])
            self._pts_heading = np.concatenate([p.heading for p in self.lanes])
            self._pts_lane = np.concatenate([np.full(len(p.s), k) for k, p in enumerate(self.lanes)])
            self._pts_s = np.concatenate([p.s for p in self.lanes])
            # a grid of lane points (cells of GRID metres), so a vehicle's lane is looked up among the points near it
            cells = np.floor(self._pts / GRID).astype(int)
            order = np.lexsort((cells[:, 1], cells[:, 0]))
            keys, starts_at = np.unique(cells[order], axis=0, return_index=True)
            bounds = np.append(starts_at, len(order))
            self._grid = {(int(kx), int(ky)): order[bounds[k] : bounds[k + 1]] for k, (kx, ky) in enumerate(keys)}
        self._s: float | None = None  # the ego front's arc length along the route, tracked between calls
        self.times = np.arange(0.0, params.horizon + 1e-9, params.dt)

    def _curve_speeds(self, v_max: float) -> np.ndarray:
        """The desired speed at each route point: what the route's curvature allows there and, slowing down at
        approach_decel, what the curves ahead allow."""
        h = self.route._unwrapped
        # curvature over +-CURVE_WINDOW metres: a junction's turn, not the sideways shift of a lane that merges
        k = max(int(CURVE_WINDOW / max(self.route.s[1], 1e-6)), 1)
        turn = np.abs(h[np.minimum(np.arange(len(h)) + k, len(h) - 1)] - h[np.maximum(np.arange(len(h)) - k, 0)])
        span = (
            self.route.s[np.minimum(np.arange(len(h)) + k, len(h) - 1)]
            - self.route.s[np.maximum(np.arange(len(h)) - k, 0)]
        )
        curvature = turn / np.maximum(span, 1e-6)
        v = np.minimum(np.sqrt(self.params.lateral_accel / np.maximum(curvature, 1e-9)), v_max)
        ds = np.diff(self.route.s, prepend=0.0)
        for i in range(len(v) - 2, -1, -1):  # backwards: slow down in time for what comes
            v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * self.params.approach_decel * ds[i + 1]))
        return v

    def _cap_at(self, s: float | np.ndarray):
        return np.interp(s, self.route.s, self.speed_cap)

    # -- public --------------------------------------------------------------------------------------------
    def reset(self) -> None:
        self._s = None

    def act(self, frame: Frame, obs: np.ndarray | None = None) -> np.ndarray:
        return control_to_action(self.control(frame), self.spec)

    def control(self, frame: Frame) -> Control:
        p, ego = self.params, frame.ego
        if frame.step == 0:
            self._s = None
        s = self._locate(frame)
        a_follow = self._follow(frame, float(self._cap_at(s)))
        others = self._predictions(frame)
        go = self._first_conflict(s, ego, p.go_accel, others)
        if go is None:
            return self._control(a_follow)
        for accel in p.gentler_accels:  # slower on, to let someone pass first (at a merge, into the gap behind)
            if (
                accel < a_follow
                and self._first_conflict(s, ego, accel, others) is None
                and not self._stands_in_a_junction(s, ego.speed, accel)
            ):
                return self._control(accel)
        target = max(self._stop_target(s, go[1]), s)
        room = target - s
        max_brake = min(p.max_brake, self.spec.a_max)
        need = ego.speed**2 / (2.0 * room) if room > 0.05 else (0.0 if ego.speed < 0.3 else math.inf)
        if need <= max_brake:
            stop = self._first_conflict(s, ego, 0.0, others, stop_at=target)
            if stop is None or stop[0] >= go[0]:  # waiting there is no worse than going on
                if room <= 0.05:
                    return self._control(min(a_follow, -max_brake))  # standing at the stop point: stay
                return self._control(min(a_follow, -need if need > 0.3 else min(0.0, a_follow)))
        rush = self._first_conflict(s, ego, self.spec.a_max, others)
        if rush is None:  # stopping is too late or no safer: clear it as fast as its leader lets it
            return self._control(min(self.spec.a_max, a_follow))
        brake = self._first_conflict(s, ego, -max_brake, others)
        if brake is None or brake[0] > rush[0]:
            return self._control(-max_brake)
        return self._control(min(self.spec.a_max, a_follow))

    # -- the parts -----------------------------------------------------------------------------------------
    def _control(self, accel: float) -> Control:
        return Control(accel=float(np.clip(accel, -self.spec.a_max, self.spec.a_max)), lane_change=0)

    def _locate(self, frame: Frame) -> float:
        """The ego front's arc length along the route: the nearest route point (near the last one found)."""
        ego = frame.ego
        front = np.array(
            [ego.x + math.cos(ego.heading) * ego.length / 2, ego.y + math.sin(ego.heading) * ego.length / 2]
        )
        d = np.linalg.norm(self.route.xy - front, axis=1)
        if self._s is not None:  # it moves forward: search from a little behind the last position
            d = np.where((self.route.s >= self._s - 5.0) & (self.route.s <= self._s + 40.0), d, np.inf)
        self._s = float(self.route.s[int(np.argmin(d))])
        return self._s

    def _follow(self, frame: Frame, v0: float) -> float:
        """IDM behind the leader in its lane band and before a red or yellow light it can stop for."""
        p, ego = self.params.idm, frame.ego
        candidates = []
        lead = self._route_leader(frame)
        if lead is not None:
            candidates.append((lead[0], ego.speed - lead[1]))
        light = frame.next_light()
        if light is not None and light.state in ("r", "y"):
            stop_gap = light.distance - 0.5 * ego.length
            max_brake = min(self.params.max_brake, self.spec.a_max)  # what the ego can brake, not more
            if light.state == "r" or ego.speed**2 / (2.0 * max(stop_gap, 0.1)) <= max_brake:
                candidates.append((max(stop_gap, 0.0), ego.speed))
        if not candidates:
            return idm_acceleration(ego.speed, v0, None, 0.0, p)
        gap, dv = min(candidates)
        return idm_acceleration(ego.speed, v0, gap, dv, p)

    def _on_route(self, a, window: tuple[float, float]) -> float | None:
        """The route arc length of road user `a` if it drives along the ego's route within `window` (its centre
        within half a lane of the route line, heading within 45 degrees of it), else None."""
        sel = (self.route.s >= window[0]) & (self.route.s <= window[1])
        if not sel.any():
            return None
        d = np.hypot(self.route.xy[sel, 0] - a.x, self.route.xy[sel, 1] - a.y)
        i = int(np.argmin(d))
        dh = abs((self.route.heading[sel][i] - a.heading + math.pi) % (2 * math.pi) - math.pi)
        if d[i] > ROUTE_BAND or dh > math.radians(45.0):
            return None
        return float(self.route.s[sel][i])

    def _route_leader(self, frame: Frame) -> tuple[float, float] | None:
        """(bumper-to-bumper gap along the route, speed) of the nearest road user ahead on the ego's route, so
        a leader in a curve (a roundabout) is followed too; IDM's straight lane band loses it there."""
        ego, s = frame.ego, self._s
        assert s is not None, "_locate() first"
        best = None
        for a in frame.actors:
            if math.hypot(a.x - ego.x, a.y - ego.y) > self.params.idm.look_ahead + 10.0:
                continue
            sa = self._on_route(a, (s - 1.0, s + self.params.idm.look_ahead))
            if sa is None:
                continue
            gap = sa - s - 0.5 * a.length
            if best is None or gap < best[0]:
                best = (gap, a.speed)
        return best

    def _predictions(self, frame: Frame) -> list[tuple[np.ndarray, float, float]]:
        """Per road user that may conflict: (its predicted footprint circles [branches, T, 3, 2], their radius,
        the clearance to keep from it)."""
        ego = frame.ego
        horizon = self.params.horizon
        s_ego = self._s if self._s is not None else 0.0
        plan_end = s_ego + max(ego.speed, self.spec.v_max) * horizon + 5.0
        ahead = (self.route.s >= s_ego - ego.length - 2.0) & (self.route.s <= plan_end)
        lo, hi = self.route.xy[ahead].min(axis=0), self.route.xy[ahead].max(axis=0)  # the box the ego's plan stays in
        out = []
        for a in frame.actors:
            reach = a.speed * horizon + a.length + 5.0
            if a.x < lo[0] - reach or a.x > hi[0] + reach or a.y < lo[1] - reach or a.y > hi[1] + reach:
                continue  # cannot come near the ego's plan within the horizon
            if self._on_route(a, (s_ego - 60.0, s_ego + self.params.idm.look_ahead)) is not None:
                continue  # its leader (car following) or a follower on its route (it keeps its own distance)
            tracks = self._tracks(a)
            length, width = (max(a.length, 0.5), max(a.width, 0.5))
            centres, radius = _circles(tracks[..., :2], tracks[..., 2], length, width)
            out.append((centres, radius, self.params.standing_margin if a.speed < 0.1 else self.params.margin))
        return out

    def _tracks(self, a) -> np.ndarray:
        """Predicted (x, y, heading) of road user `a` at self.times: [branches, T, 3]."""
        dist = a.speed * self.times
        lane = None if a.kind == PEDESTRIAN or a.speed < 0.1 or not self.lanes else self._lane_of(a)
        if lane is None:
            xy = np.stack([a.x + math.cos(a.heading) * dist, a.y + math.sin(a.heading) * dist], axis=1)
            return np.concatenate([xy, np.full((len(dist), 1), a.heading)], axis=1)[None]
        k, s0 = lane
        branches: list[list[int]] = []
        self._follow_lanes(k, s0, float(dist[-1]), [], branches)
        tracks = []
        for chain in branches[:8]:
            xs, hs = np.zeros((len(dist), 2)), np.zeros(len(dist))
            offset = -s0
            for lane_k in chain:
                poly = self.lanes[lane_k]
                sel = (dist >= offset) & (dist <= offset + poly.length + 1e-9)
                if sel.any():
                    xs[sel], hs[sel] = poly.at(dist[sel] - offset)
                offset += poly.length
            beyond = dist > offset
            if beyond.any():  # past the known lanes: straight on
                last = self.lanes[chain[-1]]
                end, h = last.xy[-1], last.heading[-1]
                extra = dist[beyond] - offset
                xs[beyond] = np.stack([end[0] + math.cos(h) * extra, end[1] + math.sin(h) * extra], axis=1)
                hs[beyond] = h
            tracks.append(np.concatenate([xs, hs[:, None]], axis=1))
        return np.stack(tracks)

    def _lane_of(self, a) -> tuple[int, float] | None:
        """(lane index, arc length on it) of the lane a vehicle is driving on, or None when it is on none."""
        cx, cy = int(math.floor(a.x / GRID)), int(math.floor(a.y / GRID))
        near = [self._grid[c] for c in ((cx + i, cy + j) for i in (-1, 0, 1) for j in (-1, 0, 1)) if c in self._grid]
        if not near:
            return None
        idx = np.concatenate(near)
        d = np.hypot(self._pts[idx, 0] - a.x, self._pts[idx, 1] - a.y)
        dh = np.abs((self._pts_heading[idx] - a.heading + math.pi) % (2 * math.pi) - math.pi)
        d = np.where(dh <= self.params.heading_match, d, np.inf)
        i = int(np.argmin(d))
        if not np.isfinite(d[i]) or d[i] > self.params.lane_match:
            return None
        return int(self._pts_lane[idx[i]]), float(self._pts_s[idx[i]])

    def _follow_lanes(self, k: int, s0: float, distance: float, chain: list[int], out: list[list[int]]) -> None:
        """Every chain of successor lanes from lane k that covers `distance` metres beyond arc length s0."""
        chain = chain + [k]
        remaining = distance - (self.lanes[k].length - s0)
        nexts = [n for n in self.successors[k] if n not in chain]
        if remaining <= 0.0 or not nexts or len(out) >= 8:
            out.append(chain)
            return
        for n in nexts:
            self._follow_lanes(n, 0.0, remaining, chain, out)

    def _first_conflict(self, s: float, ego, accel: float, others, stop_at: float | None = None):
        """(time index, ego front arc length) of the first instant the ego's plan comes within the margin of a
        predicted road user, or None when the plan is clear. The plan: change speed at `accel` (within 0 and the
        desired speed of each point of the route), or with `stop_at`, brake evenly to stand there."""
        if not others:
            return None
        p, t = self.params, self.times
        front_s, v, pos = np.empty(len(t)), ego.speed, s
        if stop_at is not None:
            accel = -v * v / (2.0 * (stop_at - s)) if stop_at - s > 0.05 else -math.inf
        for i in range(len(t)):
            front_s[i] = pos
            v_next = min(max(v + accel * p.dt, 0.0), max(float(self._cap_at(pos)), 0.0))
            pos += 0.5 * (v + v_next) * p.dt
            if stop_at is not None:
                pos = min(pos, max(stop_at, s))
            v = v_next
        xy, heading = self.route.at(front_s - ego.length / 2)
        mine, r_me = _circles(xy, heading, ego.length, ego.width)  # [T, 3, 2]
        first = None
        w = int(round(p.time_buffer / p.dt))
        reach = r_me + p.margin + ego.length  # an ego centre farther than this from a track's centres cannot touch
        lo, hi = xy.min(axis=0) - reach, xy.max(axis=0) + reach
        for centres, radius, margin in others:
            mid = centres[:, :, 1]
            if ((mid < lo - radius) | (mid > hi + radius)).any(axis=-1).all():
                continue  # every predicted position lies outside the box around the ego's plan
            close = np.zeros(len(t), dtype=bool)
            for shift in range(-w, w + 1):  # the other road user `shift` steps earlier or later than predicted
                j = np.clip(np.arange(len(t)) + shift, 0, len(t) - 1)
                other = centres[:, j]  # [B, T, 3, 2]
                gap = np.linalg.norm(mine[None, :, :, None, :] - other[:, :, None, :, :], axis=-1).min(axis=(2, 3))
                hit = gap < r_me + radius + margin
                # behind the ego and going its way with room to brake: it follows (and SUMO's drivers brake)
                rel = other[:, :, 1] - xy[None]
                along = rel[..., 0] * np.cos(heading)[None] + rel[..., 1] * np.sin(heading)[None]
                d_other = np.diff(other[:, :, 1], axis=1, append=other[:, -1:, 1])
                same_way = d_other[..., 0] * np.cos(heading)[None] + d_other[..., 1] * np.sin(heading)[
                    None
                ] > 0.9 * np.linalg.norm(d_other, axis=-1)
                follows = same_way & (along < -(ego.length + 1.0))
                close |= (hit & ~follows).any(axis=0)
            if close.any():
                i = int(np.argmax(close))
                first = i if first is None else min(first, i)
        return None if first is None else (first, float(front_s[first]))

    def _stands_in_a_junction(self, s: float, v: float, accel: float) -> bool:
        """Whether holding `accel` (< 0) from speed v brings the ego to a stop inside a junction."""
        if accel >= 0.0:
            return False
        stop = s + v * v / (-2.0 * accel)
        return any(start - 0.5 <= stop <= end + self.params.idm.min_gap for start, end in self.junctions)

    def _stop_target(self, s: float, conflict_s: float) -> float:
        """Where the ego front stops for a conflict at arc length conflict_s: before the junction it lies in
        (if not yet entered), else stop_gap short of it."""
        for start, end in self.junctions:
            if start - 1.0 <= conflict_s <= end + self.params.stop_gap and s < start - 0.5:
                return start - 1.0
        return conflict_s - self.params.stop_gap
