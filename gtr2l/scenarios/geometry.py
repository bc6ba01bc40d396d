"""Plane geometry the backends share: oriented rectangles (vehicle footprints) and their overlap."""

from __future__ import annotations

import math

Point = tuple[float, float]


def rectangle_corners(x: float, y: float, heading: float, length: float, width: float) -> tuple[Point, ...]:
    """Corners (counter-clockwise) of a footprint centred at (x, y) whose long side points along `heading`."""
    c, s = math.cos(heading), math.sin(heading)
    hl, hw = 0.5 * length, 0.5 * width
    return tuple(
        [(x + c * dx - s * dy, y + s * dx + c * dy) for dx, dy in ((hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw))]
    )


def _extent(axis_c: float, axis_s: float, corners: tuple[Point, ...]) -> tuple[float, float]:
    """(min, max) of the four corners projected on the axis; written out, it runs once per candidate pair."""
    (x0, y0), (x1, y1), (x2, y2), (x3, y3) = corners
    p0, p1 = axis_c * x0 + axis_s * y0, axis_c * x1 + axis_s * y1
    p2, p3 = axis_c * x2 + axis_s * y2, axis_c * x3 + axis_s * y3
    return min(p0, p1, p2, p3), max(p0, p1, p2, p3)


def _separated(axis_c: float, axis_s: float, a: tuple[Point, ...], b: tuple[Point, ...]) -> bool:
    lo_a, hi_a = _extent(axis_c, axis_s, a)
    lo_b, hi_b = _extent(axis_c, axis_s, b)
    return hi_a < lo_b or hi_b < lo_a


def rectangles_overlap(
    a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]
) -> bool:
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
