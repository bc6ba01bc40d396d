"""The kinematic baseline beside the world model's risk: inverse time-to-collision from a Frame.

It needs no learning and sees only the current positions and velocities, so it is what the world model's risk
is judged against (gtr2l.training.risk_quality) and what the app's overlay shows next to it, labelled, where it
warns and the model does not. The one piece of gtr2l.models that reads a Frame rather than an observation.
"""

from __future__ import annotations

import math

from gtr2l.scenarios.frame import Frame

TTC_CAP = 0.1  # inverse TTC of a current overlap (TTC taken as this many seconds)


def inverse_ttc(frame: Frame) -> float:
    """max over road users of 1 / TTC, 0 when nobody is on a collision course.

    Each user is a box of its length and width, seen in the ego's frame (its extent along the ego's axes from
    its relative heading); both keep their current velocity. TTC is the first time the two boxes overlap on
    both axes (slab test); a current overlap counts as TTC_CAP seconds.
    """
    ego = frame.ego
    c, s = math.cos(ego.heading), math.sin(ego.heading)
    best = 0.0
    for u in frame.actors:
        dx_w, dy_w = u.x - ego.x, u.y - ego.y
        px, py = c * dx_w + s * dy_w, -s * dx_w + c * dy_w
        rel = u.heading - ego.heading
        vx = u.speed * math.cos(rel) - ego.speed
        vy = u.speed * math.sin(rel)
        cr, sr = abs(math.cos(rel)), abs(math.sin(rel))
        hx = 0.5 * ego.length + 0.5 * (u.length * cr + u.width * sr)
        hy = 0.5 * ego.width + 0.5 * (u.length * sr + u.width * cr)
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
