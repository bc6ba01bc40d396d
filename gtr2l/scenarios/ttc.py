"""The kinematic baselines beside the world model's risk, from a Frame: inverse time-to-collision, and the
inverse of the closest predicted gap (which also grades near misses).

They need no learning and see only the current positions and velocities, so they are what the world model's
risk is judged against (gtr2l.training.risk_quality); inverse TTC is also what the app's overlay shows next to
it, labelled, where it warns and the model does not. The one piece of the risk code that reads a Frame rather
than an observation.
"""

from __future__ import annotations

import math

from gtr2l.scenarios.frame import Frame

TTC_CAP = 0.1  # inverse TTC of a current overlap (TTC taken as this many seconds)
GAP_FLOOR = 0.1  # metres: a predicted overlap scores as a gap of this size


def _relative_boxes(frame: Frame):
    """Per road user: position p and velocity v relative to the ego, in the ego's axes, and the half-extents
    (hx, hy) of the Minkowski sum of the two boxes along those axes (the user's box turned by its relative
    heading). Two boxes overlap when |p_x| <= hx and |p_y| <= hy."""
    ego = frame.ego
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    for u in frame.actors:
        dx_w, dy_w = u.x - ego.x, u.y - ego.y
        rel = u.heading - ego.heading
        cr, sr = abs(math.cos(rel)), abs(math.sin(rel))
        yield (
            (c * dx_w + s * dy_w, -s * dx_w + c * dy_w),
            (u.speed * math.cos(rel) - ego.speed, u.speed * math.sin(rel)),
            (
                0.5 * ego.length + 0.5 * (u.length * cr + u.width * sr),
                0.5 * ego.width + 0.5 * (u.length * sr + u.width * cr),
            ),
        )


def inverse_ttc(frame: Frame) -> float:
    """max over road users of 1 / TTC, 0 when nobody is on a collision course.

    Each user is a box of its length and width, seen in the ego's frame (its extent along the ego's axes from
    its relative heading); both keep their current velocity. TTC is the first time the two boxes overlap on
    both axes (slab test); a current overlap counts as TTC_CAP seconds.
    """
    best = 0.0
    for (px, py), (vx, vy), (hx, hy) in _relative_boxes(frame):
        enter, leave = 0.0, math.inf
        for p, v, h in ((px, vx, hx), (py, vy, hy)):
            if abs(v) < 1e-9:
                if abs(p) > h:
                    enter = math.inf
                continue
            t0, t1 = (-h - p) / v, (h - p) / v
            enter, leave = max(enter, min(t0, t1)), min(leave, max(t0, t1))
        if enter <= leave and leave > 0 and math.isfinite(enter):
            best = max(best, 1.0 / max(enter, TTC_CAP))
    return best


def closest_gap(frame: Frame, horizon: float = 3.0) -> float:
    """The smallest predicted gap (m) to any road user within `horizon` seconds, both keeping their velocity;
    math.inf with nobody around, <= 0 for a predicted overlap.

    The gap of a pair at time t is max(|p_x + v_x t| − hx, |p_y + v_y t| − hy) in the ego's axes (the larger
    of the two axis gaps of the boxes; <= 0 exactly when they overlap). It is convex in t, so its minimum over
    [0, horizon] lies at an end, where an axis gap has its kink (p + v t = 0) or where the two axis gaps cross.
    Unlike inverse TTC it grades near misses: a car passing 1 m away scores a 1 m gap, not "no collision".
    """
    best = math.inf
    for (px, py), (vx, vy), (hx, hy) in _relative_boxes(frame):

        def gap(t: float) -> float:
            return max(abs(px + vx * t) - hx, abs(py + vy * t) - hy)

        times = [0.0, horizon]
        for p, v in ((px, vx), (py, vy)):
            if abs(v) > 1e-9:
                times.append(-p / v)
        for sx in (1.0, -1.0):  # sx (px + vx t) - hx = sy (py + vy t) - hy
            for sy in (1.0, -1.0):
                dv = sx * vx - sy * vy
                if abs(dv) > 1e-9:
                    times.append((hx - hy + sy * py - sx * px) / dv)
        best = min(best, min(gap(t) for t in times if 0.0 <= t <= horizon))
    return best


def inverse_gap(frame: Frame, horizon: float = 3.0) -> float:
    """1 / closest_gap (1/m, higher = riskier; overlaps score 1 / GAP_FLOOR), 0 with nobody around."""
    g = closest_gap(frame, horizon)
    return 0.0 if math.isinf(g) else 1.0 / max(g, GAP_FLOOR)
