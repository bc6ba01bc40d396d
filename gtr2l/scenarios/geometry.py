"""Plane geometry the backends share: oriented rectangles (vehicle footprints) and their overlap."""
from __future__ import annotations

import math

Point = tuple[float, float]


def rectangle_corners(x: float, y: float, heading: float, length: float, width: float) -> tuple[Point, ...]:
    """Corners (counter-clockwise) of a footprint centred at (x, y) whose long side points along `heading`."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    return tuple((x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)))


def _separated(axis_c: float, axis_s: float, a: tuple[Point, ...], b: tuple[Point, ...]) -> bool:
    pa = [axis_c * px + axis_s * py for px, py in a]
    pb = [axis_c * px + axis_s * py for px, py in b]
    return max(pa) < min(pb) or max(pb) < min(pa)


def rectangles_overlap(a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]) -> bool:
    """Whether two oriented rectangles (x, y, heading, length, width) overlap (separating-axis test).

    A cheap bounding-circle test first: most pairs are rejected without computing a corner.
    """
    ax, ay, ah, al, aw = a
    bx, by, bh, bl, bw = b
    reach = 0.5 * (math.hypot(al, aw) + math.hypot(bl, bw))
    dx, dy = bx - ax, by - ay
    if dx * dx + dy * dy > reach * reach:
        return False
    ca, cb = rectangle_corners(*a), rectangle_corners(*b)
    for h in (ah, bh):
        c, s = math.cos(h), math.sin(h)
        if _separated(c, s, ca, cb) or _separated(-s, c, ca, cb):
            return False
    return True
