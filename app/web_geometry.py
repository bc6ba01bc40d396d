"""Plain-numpy geometry for the browser view (app/web.py): road meshes from a RoadMap, poses between Frames.

Kept apart from the viser code so it can be tested without a server. Coordinates are the map frame of
gtr2l/scenarios/frame.py (metres, x east, y north, z up); headings are radians counter-clockwise from +x.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np

from gtr2l.scenarios.frame import Frame, RoadUser, wrap_angle

Mesh = tuple[np.ndarray, np.ndarray]  # vertices (V, 3) float32, faces (F, 3) uint32
Points = Sequence[Sequence[float]] | np.ndarray  # (N, 2) x, y


class Pose(NamedTuple):
    x: float
    y: float
    heading: float


def heading_wxyz(heading: float) -> tuple[float, float, float, float]:
    """The quaternion (w, x, y, z) of a rotation by `heading` about the +z axis."""
    return (math.cos(heading / 2.0), 0.0, 0.0, math.sin(heading / 2.0))


def lerp_pose(a: Pose, b: Pose, t: float) -> Pose:
    """The pose a fraction `t` of the way from `a` to `b` (heading along the shorter arc)."""
    return Pose(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.heading + wrap_angle(b.heading - a.heading) * t)


def interpolated_poses(frame_prev: Frame, frame: Frame, alpha: float) -> tuple[Pose, dict[str, tuple[RoadUser, Pose]]]:
    """Ego and road-user poses `alpha` of a step after `frame_prev` towards `frame` (the session's alpha).

    A road user only in `frame` (it just appeared) is drawn where `frame` has it; one only in `frame_prev`
    has left and is not returned.
    """
    t = min(max(float(alpha), 0.0), 1.0)
    e0, e1 = frame_prev.ego, frame.ego
    ego = lerp_pose(Pose(e0.x, e0.y, e0.heading), Pose(e1.x, e1.y, e1.heading), t)
    before = {a.id: a for a in frame_prev.actors}
    actors: dict[str, tuple[RoadUser, Pose]] = {}
    for a in frame.actors:
        now = Pose(a.x, a.y, a.heading)
        old = before.get(a.id)
        actors[a.id] = (a, now if old is None else lerp_pose(Pose(old.x, old.y, old.heading), now, t))
    return ego, actors


def _distinct(points: Points) -> np.ndarray:
    """A mask keeping each point that differs from the one before it."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(p, axis=0), axis=1) > 1e-6
    return keep


def _polyline(points: Points) -> np.ndarray:
    """The points as an (N, 2) array with consecutive duplicates removed."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    return p[_distinct(p)]


def densify(points: Points, max_step: float) -> np.ndarray:
    """The polyline with extra points so no piece is longer than `max_step` metres.

    Browsers draw long thin triangles and line pieces that reach behind the camera badly (a line segment
    crossing the near plane can vanish, a 200 m triangle shades unevenly in software WebGL), so the road is
    sent in short pieces.
    """
    p = _polyline(points)
    if len(p) < 2:
        return p
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(int(math.ceil(np.linalg.norm(b - a) / max_step)), 1)
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def grid(bounds: tuple[float, float, float, float], cell: float, z: float) -> Mesh:
    """A flat rectangle (xmin, ymin, xmax, ymax) made of square cells of about `cell` metres."""
    x0, y0, x1, y1 = bounds
    nx, ny = max(int(math.ceil((x1 - x0) / cell)), 1), max(int(math.ceil((y1 - y0) / cell)), 1)
    xs, ys = np.linspace(x0, x1, nx + 1), np.linspace(y0, y1, ny + 1)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")
    vertices = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)]).astype(np.float32)
    i = (np.arange(ny)[:, None] * (nx + 1) + np.arange(nx)[None, :]).ravel().astype(np.uint32)
    faces = np.concatenate([np.stack([i, i + 1, i + nx + 2], 1), np.stack([i, i + nx + 2, i + nx + 1], 1)])
    return vertices, faces


def ribbon(points: Points, width: float | Sequence[float], z: float) -> Mesh:
    """A flat strip `width` wide (one value, or one per point) centred on a polyline, at height z.

    The offset at an interior point follows the mean of its two segments' normals, so joints have no gaps.
    """
    raw = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    w = np.asarray(width, dtype=np.float64)
    w = np.full(len(raw), float(w)) if w.ndim == 0 else w.reshape(-1)
    if len(w) != len(raw):
        raise ValueError(f"ribbon: {len(w)} widths for {len(raw)} points")
    keep = _distinct(raw)
    p, w = raw[keep], w[keep]
    if len(p) < 2:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    seg = np.diff(p, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    normals = np.stack([-seg[:, 1], seg[:, 0]], axis=1)
    n = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-9)
    # Scale interior offsets so the strip keeps its width at a bend (limited, like a miter limit).
    cos_half = np.clip(np.einsum("ij,ij->i", n, np.vstack([normals, normals[-1:]])), 0.5, 1.0)
    off = n * (w / 2.0 / cos_half)[:, None]
    left, right = p + off, p - off
    vertices = np.empty((2 * len(p), 3), dtype=np.float32)
    vertices[0::2, :2], vertices[1::2, :2] = left, right
    vertices[:, 2] = z
    i = np.arange(len(p) - 1, dtype=np.uint32) * 2
    faces = np.concatenate([np.stack([i, i + 1, i + 2], 1), np.stack([i + 1, i + 3, i + 2], 1)])
    return vertices, faces


def dashes(points: Points, on: float, off: float) -> list[np.ndarray]:
    """The pieces of a polyline drawn as a dashed line: `on` metres drawn, `off` metres skipped, repeating."""
    p = _polyline(points)
    if len(p) < 2:
        return []
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    pieces, start = [], 0.0
    while start < s[-1]:
        end = min(start + on, s[-1])
        inner = (s > start) & (s < end)
        pts = [np.array([np.interp(start, s, p[:, 0]), np.interp(start, s, p[:, 1])])]
        pts += list(p[inner])
        pts.append(np.array([np.interp(end, s, p[:, 0]), np.interp(end, s, p[:, 1])]))
        pieces.append(np.array(pts))
        start += on + off
    return pieces


def polygon(shape: Points, z: float) -> Mesh:
    """A flat, possibly concave, simple polygon triangulated by ear clipping, at height z."""
    p = _polyline(shape)
    if len(p) > 3 and np.allclose(p[0], p[-1]):
        p = p[:-1]
    if len(p) < 3:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    area2 = float(np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1]))
    order = list(range(len(p))) if area2 > 0 else list(range(len(p)))[::-1]  # counter-clockwise
    faces: list[tuple[int, int, int]] = []
    guard = 0
    while len(order) > 3 and guard < 10 * len(p):
        guard += 1
        for k in range(len(order)):
            i, j, n = order[k - 1], order[k], order[(k + 1) % len(order)]
            if _is_ear(p, order, i, j, n):
                faces.append((i, j, n))
                order.pop(k)
                break
        else:  # no ear (self-touching or degenerate input): close the rest as a fan
            break
    faces += [(order[0], order[m], order[m + 1]) for m in range(1, len(order) - 1)]
    vertices = np.column_stack([p, np.full(len(p), z)]).astype(np.float32)
    return vertices, np.asarray(faces, dtype=np.uint32).reshape(-1, 3)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))


def _is_ear(p: np.ndarray, order: list[int], i: int, j: int, n: int) -> bool:
    a, b, c = p[i], p[j], p[n]
    if _cross(a, b, c) <= 1e-12:  # reflex or flat corner
        return False
    for m in order:
        if m in (i, j, n):
            continue
        q = p[m]
        if _cross(a, b, q) >= 0 and _cross(b, c, q) >= 0 and _cross(c, a, q) >= 0:
            return False
    return True


def merge(meshes: Sequence[Mesh]) -> Mesh:
    """Several meshes as one (one scene node instead of many)."""
    verts, faces, base = [], [], 0
    for v, f in meshes:
        if len(f) == 0:
            continue
        verts.append(v)
        faces.append(f + base)
        base += len(v)
    if not verts:
        return np.zeros((0, 3), np.float32), np.zeros((0, 3), np.uint32)
    return np.concatenate(verts).astype(np.float32), np.concatenate(faces).astype(np.uint32)


def segments(points: Points, z: float) -> np.ndarray:
    """A polyline as (N-1, 2, 3) line segments at height z, the layout viser's add_line_segments takes."""
    p = _polyline(points)
    if len(p) < 2:
        return np.zeros((0, 2, 3), np.float32)
    out = np.empty((len(p) - 1, 2, 3), dtype=np.float32)
    out[:, 0, :2], out[:, 1, :2] = p[:-1], p[1:]
    out[:, :, 2] = z
    return out


def lane_borders(points: Points, width: float) -> list[np.ndarray]:
    """The left and right edges of a lane as polylines (for its markings)."""
    v, _ = ribbon(points, width, 0.0)
    if len(v) == 0:
        return []
    return [v[0::2, :2].astype(np.float64), v[1::2, :2].astype(np.float64)]
