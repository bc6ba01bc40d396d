"""The static road network pre-rendered into tiles, per zoom level, so a frame only blits a few surfaces.

The RoadMap (lanes with widths, junction / roundabout / walking-area polygons, crossings, stop lines, the
ego's route) is turned once into world-space primitives; a tile of TILE x TILE pixels at one zoom level is
drawn from the primitives whose bounding box touches it, the first time it is needed, and kept in an LRU
cache. Lane markings follow the lane ids (SUMO's <edge>_<index>, or <road><index>; index 0 = rightmost): solid at a road's outer
borders, dashed between its lanes. Things that change (light states, vehicles) are drawn by the view on top.

Pixel convention: a world point (x, y) in metres sits at global pixel (x * ppm, -y * ppm) of a zoom level
with `ppm` pixels per metre; tile (i, j) covers global pixels [i T, (i+1) T) x [j T, (j+1) T).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import pygame

from app import theme
from gtr2l.scenarios.frame import RoadMap

TILE = 512
ZOOMS = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 11.0, 16.0)  # pixels per metre
MAX_TILES = 160  # LRU cache size (~1 MB each)


@dataclass
class Prim:
    """A world-space drawing primitive with its bounding box."""

    layer: int
    colour: tuple
    points: list  # [(x, y)] world metres
    kind: str  # "poly" | "line" | "dash"
    width: float = 0.0  # metres, for lines
    bbox: tuple = (0.0, 0.0, 0.0, 0.0)


def offset_polyline(shape, d: float) -> list[tuple[float, float]]:
    """The polyline shifted `d` metres to its left (negative: right), with mitred vertices."""
    pts = [tuple(p) for p in shape]
    pts = [p for i, p in enumerate(pts) if i == 0 or p != pts[i - 1]]
    if len(pts) < 2:
        return pts
    normals = []
    for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
        L = math.hypot(x1 - x0, y1 - y0) or 1.0
        normals.append((-(y1 - y0) / L, (x1 - x0) / L))
    out = []
    for i, (x, y) in enumerate(pts):
        if i == 0:
            nx, ny = normals[0]
        elif i == len(pts) - 1:
            nx, ny = normals[-1]
        else:
            ax, ay = normals[i - 1]
            bx, by = normals[i]
            nx, ny = ax + bx, ay + by
            n = math.hypot(nx, ny)
            if n < 1e-6:
                nx, ny = ax, ay
            else:
                nx, ny = nx / n, ny / n
                cos_half = max(nx * ax + ny * ay, 0.35)  # limit mitres on sharp corners
                nx, ny = nx / cos_half, ny / cos_half
        out.append((x + d * nx, y + d * ny))
    return out


def strip_polygon(shape, width: float) -> list[tuple[float, float]]:
    """The area a lane of this width covers, as one polygon."""
    left = offset_polyline(shape, width / 2.0)
    right = offset_polyline(shape, -width / 2.0)
    return left + right[::-1]


def _bbox(points, pad: float = 0.0):
    xs = [p[0] for p in points]
    ys = [p[1] for p in points]
    return (min(xs) - pad, min(ys) - pad, max(xs) + pad, max(ys) + pad)


def _edge_and_index(lane_id: str) -> tuple[str, int | None]:
    """("E1", 0) for SUMO's "E1_0"; ("lane", 2) for highway-style "lane2"; (id, None) otherwise."""
    head, _, tail = lane_id.rpartition("_")
    if head and tail.isdigit():
        return head, int(tail)
    stem = lane_id.rstrip("0123456789")
    if stem and stem != lane_id:
        return stem, int(lane_id[len(stem) :])
    return lane_id, None


def _dashes(points, on: float, off: float):
    """Split a polyline into dash segments of `on` metres every `on + off` metres."""
    cur: list[tuple[float, float]] = []
    out, pos, drawing = [], 0.0, True
    period_left = on
    for (x0, y0), (x1, y1) in zip(points, points[1:]):
        seg = math.hypot(x1 - x0, y1 - y0)
        s = 0.0
        while seg - s > 1e-9:
            take = min(period_left, seg - s)
            t0, t1 = s / seg, (s + take) / seg
            p0 = (x0 + (x1 - x0) * t0, y0 + (y1 - y0) * t0)
            p1 = (x0 + (x1 - x0) * t1, y0 + (y1 - y0) * t1)
            if drawing:
                if not cur:
                    cur = [p0]
                cur.append(p1)
            s += take
            period_left -= take
            if period_left <= 1e-9:
                if drawing and len(cur) > 1:
                    out.append(cur)
                cur = []
                drawing = not drawing
                period_left = on if drawing else off
        pos += seg
    if drawing and len(cur) > 1:
        out.append(cur)
    return out


def build_prims(road_map: RoadMap) -> list[Prim]:
    """World-space primitives of the whole map, in drawing order."""
    prims: list[Prim] = []

    def add(layer, colour, points, kind="poly", width=0.0):
        if len(points) < (3 if kind == "poly" else 2):
            return
        prims.append(Prim(layer, colour, list(points), kind, width, _bbox(points, width)))

    for area in road_map.areas:
        if area.kind == "roundabout":
            add(1, theme.GRASS, area.shape)
        elif area.kind == "walkingarea":
            add(2, theme.SIDEWALK, area.shape)
        else:
            add(3, theme.JUNCTION, area.shape)
    edges: dict[str, list] = {}
    for lane in road_map.lanes:
        if len(lane.shape) < 2:
            continue
        poly = strip_polygon(lane.shape, lane.width)
        if lane.kind == "sidewalk":
            add(2, theme.SIDEWALK, poly)
        elif lane.kind == "walkingarea":
            add(2, theme.SIDEWALK, poly)
        elif lane.kind == "crossing":
            add(7, theme.ASPHALT, poly)
            for stripe in _zebra(lane.shape, lane.width):
                add(8, theme.MARKING, stripe)
        elif lane.kind == "internal":
            add(3, theme.JUNCTION, poly)
        else:
            add(4, theme.ASPHALT, poly)
            edge, idx = _edge_and_index(lane.id)
            edges.setdefault(edge, []).append((idx if idx is not None else 0, lane))
    if len(road_map.route) >= 2:
        add(5, theme.ROUTE, list(road_map.route), "line", 1.6)
    for edge, lanes in edges.items():
        lanes.sort(key=lambda t: t[0])
        for k, (_, lane) in enumerate(lanes):
            half = lane.width / 2.0
            if k == 0:
                add(6, theme.MARKING_DIM, offset_polyline(lane.shape, -half + 0.15), "line", 0.15)
            if k == len(lanes) - 1:
                add(6, theme.MARKING, offset_polyline(lane.shape, half - 0.1), "line", 0.15)
            else:
                left = offset_polyline(lane.shape, half)
                for dash in _dashes(left, 3.0, 6.0):
                    add(6, theme.MARKING, dash, "line", 0.15)
    for sl in road_map.stop_lines:
        add(9, theme.STOP_LINE, [sl.a, sl.b], "line", 0.5)
    prims.sort(key=lambda p: p.layer)
    return prims


def _zebra(shape, width: float):
    """Zebra stripes along a crossing's centre line: 0.5 m bars every 1 m, spanning its width."""
    stripes = []
    pts = list(shape)
    for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
        L = math.hypot(x1 - x0, y1 - y0)
        if L < 1e-6:
            continue
        ux, uy = (x1 - x0) / L, (y1 - y0) / L
        nx, ny = -uy, ux
        h = 0.45 * width
        s = 0.5
        while s + 0.5 <= L:
            ax, ay = x0 + ux * s, y0 + uy * s
            bx, by = ax + ux * 0.5, ay + uy * 0.5
            stripes.append(
                [
                    (ax + nx * h, ay + ny * h),
                    (bx + nx * h, by + ny * h),
                    (bx - nx * h, by - ny * h),
                    (ax - nx * h, ay - ny * h),
                ]
            )
            s += 1.0
    return stripes


class MapTiles:
    """Tile cache of one RoadMap; `blit` draws the static map for a camera position and zoom."""

    def __init__(self, road_map: RoadMap):
        self.road_map = road_map
        self.prims = build_prims(road_map)
        xmin, ymin, xmax, ymax = road_map.bounds
        for p in self.prims:
            xmin, ymin = min(xmin, p.bbox[0]), min(ymin, p.bbox[1])
            xmax, ymax = max(xmax, p.bbox[2]), max(ymax, p.bbox[3])
        self.bounds = (xmin, ymin, xmax, ymax)
        self._cache: OrderedDict[tuple[int, int, int], pygame.Surface] = OrderedDict()  # LRU of drawn tiles
        self._empty: set[tuple[int, int, int]] = set()  # tiles with nothing on them

    def tile(self, zoom: int, i: int, j: int) -> pygame.Surface | None:
        """Tile (i, j) at zoom index `zoom`; None where the map has nothing (the view's background shows)."""
        key = (zoom, i, j)
        if key in self._empty:
            return None
        if key in self._cache:
            self._cache.move_to_end(key)
            return self._cache[key]
        surf = self._render(zoom, i, j)
        if surf is None:
            self._empty.add(key)
            return None
        self._cache[key] = surf
        if len(self._cache) > MAX_TILES:
            self._cache.popitem(last=False)
        return surf

    def _render(self, zoom: int, i: int, j: int) -> pygame.Surface | None:
        ppm = ZOOMS[zoom]
        x0, x1 = i * TILE / ppm, (i + 1) * TILE / ppm
        y1, y0 = -j * TILE / ppm, -(j + 1) * TILE / ppm
        hits = [p for p in self.prims if p.bbox[0] <= x1 and p.bbox[2] >= x0 and p.bbox[1] <= y1 and p.bbox[3] >= y0]
        if not hits:
            return None
        surf = pygame.Surface((TILE, TILE))
        surf.fill(theme.BACKGROUND)
        ox, oy = -i * TILE, -j * TILE
        for p in hits:
            pts = [(x * ppm + ox, -y * ppm + oy) for x, y in p.points]
            if p.kind == "poly":
                pygame.draw.polygon(surf, p.colour, pts)
            else:
                w = max(1, int(round(p.width * ppm)))
                if w <= 1:
                    pygame.draw.aalines(surf, p.colour, False, pts)
                else:
                    pygame.draw.lines(surf, p.colour, False, pts, w)
                    if w >= 3:
                        r = w / 2.0
                        for q in pts[1:-1]:
                            pygame.draw.circle(surf, p.colour, q, r)
        return surf.convert() if pygame.display.get_surface() is not None else surf

    def blit(self, screen: pygame.Surface, zoom: int, ox: int, oy: int) -> None:
        """Blit the tiles covering the screen; (ox, oy) is the screen position of global pixel (0, 0)."""
        w, h = screen.get_size()
        ppm = ZOOMS[zoom]
        gx0, gy0 = -ox, -oy
        i0, i1 = math.floor(gx0 / TILE), math.floor((gx0 + w - 1) / TILE)
        j0, j1 = math.floor(gy0 / TILE), math.floor((gy0 + h - 1) / TILE)
        xmin, ymin, xmax, ymax = self.bounds
        i_lo, i_hi = math.floor(xmin * ppm / TILE), math.floor(xmax * ppm / TILE)
        j_lo, j_hi = math.floor(-ymax * ppm / TILE), math.floor(-ymin * ppm / TILE)
        for i in range(max(i0, i_lo), min(i1, i_hi) + 1):
            for j in range(max(j0, j_lo), min(j1, j_hi) + 1):
                surf = self.tile(zoom, i, j)
                if surf is not None:
                    screen.blit(surf, (i * TILE + ox, j * TILE + oy))

    def warm(self, zoom: int, route, size: tuple[int, int]) -> int:
        """Render ahead of time every tile a screen of `size` can show while its centre follows `route` (a polyline
        in metres), so driving the route never waits for a tile. Returns the number of tiles rendered."""
        ppm = ZOOMS[zoom]
        w, h = size
        pts = list(route) or [((self.bounds[0] + self.bounds[2]) / 2, (self.bounds[1] + self.bounds[3]) / 2)]
        step = TILE / 2 / ppm  # metres between samples
        samples = [pts[0]]
        for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
            n = max(1, int(math.hypot(x1 - x0, y1 - y0) / step))
            samples += [(x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n) for k in range(1, n + 1)]
        keys = set()
        for x, y in samples:
            gx, gy = x * ppm, -y * ppm
            for i in range(math.floor((gx - w) / TILE), math.floor((gx + w) / TILE) + 1):
                for j in range(math.floor((gy - h) / TILE), math.floor((gy + h) / TILE) + 1):
                    keys.add((zoom, i, j))
        for key in sorted(keys):
            self.tile(*key)
        return len(self._cache)
