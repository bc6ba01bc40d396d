"""Reading a built SUMO net with sumolib: the static RoadMap and the geometry of the ego's route.

Both are computed once per net (sumolib is far too slow for per-step use). Route coordinates ("s") are metres
along the ego's nominal lane chain from the start of its first edge, in SUMO's lane-length units, so that on a
normal edge ``s = start[route_index] + lane_position`` exactly.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass
from pathlib import Path

from gtr2l.scenarios.frame import Area, Lane, Point, RoadMap, StopLine
from gtr2l.scenarios.sumo.binaries import sumo_home
from gtr2l.scenarios.sumo.layouts import SumoLayout
from gtr2l.scenarios.sumo.netbuild import NetBuildError


@dataclass(frozen=True)
class SignalStop:
    """A signalised stop line on the ego's route (the end of approach edge `edge_index`)."""

    tls_id: str
    edge_index: int
    s: float  # route coordinate of the stop line
    links: dict[int, int]  # approach lane index -> the TLS link index of its connection along the route
    nominal_link: int  # link of the nominal lane (used while the ego is not on the approach edge)
    point: Point  # stop line centre on the nominal lane

    def link_for_lane(self, lane_index: int) -> int:
        return self.links.get(lane_index, self.nominal_link)

    def light_id(self, link: int) -> str:
        return signal_id(self.tls_id, link)


@dataclass(frozen=True)
class RouteGeometry:
    """The ego's route: edge starts in route coordinates, the polyline, signalised stops and the goal."""

    edges: tuple[str, ...]
    starts: tuple[float, ...]  # route coordinate of each edge's start
    driving_lanes: tuple[tuple[int, int], ...]  # per edge, (lowest, highest) lane index cars may use
    points: tuple[Point, ...]  # route polyline
    points_s: tuple[float, ...]  # route coordinate of each polyline point
    stops: tuple[SignalStop, ...]
    goal_s: float

    def point_at(self, s: float) -> Point:
        """The polyline point at route coordinate s (clamped to the route)."""
        ps, pts = self.points_s, self.points
        if s <= ps[0]:
            return pts[0]
        if s >= ps[-1]:
            return pts[-1]
        i = bisect.bisect_right(ps, s) - 1
        t = (s - ps[i]) / max(ps[i + 1] - ps[i], 1e-9)
        return (pts[i][0] + t * (pts[i + 1][0] - pts[i][0]), pts[i][1] + t * (pts[i + 1][1] - pts[i][1]))


def signal_id(tls_id: str, link: int) -> str:
    """The id shared by a StopLine and the LightState of the signal governing it."""
    return f"{tls_id}:{link}"


@functools.lru_cache(maxsize=8)
def load_net(path: Path):
    sumo_home()
    import sumolib

    return sumolib.net.readNet(str(path), withInternal=True, withPedestrianConnections=True)


def _polyline_length(shape) -> float:
    return sum(math.dist(a, b) for a, b in zip(shape, shape[1:]))


def route_geometry(net, layout: SumoLayout) -> RouteGeometry:
    """Follow the ego's nominal lanes (its start lane, then the connection from that lane where there is one)."""
    edges = [net.getEdge(e) for e in layout.ego_route]
    lane = edges[0].getLanes()[layout.ego_lane]
    points: list[Point] = []
    starts, points_s, stops = [0.0], [], []
    s = 0.0

    def add_lane(ln, s0: float) -> float:
        shape = ln.getShape()
        scale = ln.getLength() / max(_polyline_length(shape), 1e-9)
        acc = 0.0
        for k, p in enumerate(shape):
            if k:
                acc += math.dist(shape[k - 1], p) * scale
            if not points or math.dist(points[-1], p) > 1e-6:
                points.append((float(p[0]), float(p[1])))
                points_s.append(s0 + acc)
        return s0 + ln.getLength()

    for i, edge in enumerate(edges):
        end = add_lane(lane, s)
        if i + 1 == len(edges):
            break
        conns = edge.getOutgoing().get(edges[i + 1], [])
        if not conns:
            raise NetBuildError(f"{layout.name}: route edge {edge.getID()} has no connection to {edges[i + 1].getID()}")
        conn = min(conns, key=lambda c: abs(c.getFromLane().getIndex() - lane.getIndex()))
        if conn.getTLSID():
            links = {c.getFromLane().getIndex(): c.getTLLinkIndex() for c in conns}
            stops.append(SignalStop(conn.getTLSID(), i, end, links, conn.getTLLinkIndex(), points[-1]))
        s = end
        via = conn.getViaLaneID()
        while via:  # a connection may run over several internal lanes (an internal junction splits it)
            internal = net.getLane(via)
            s = add_lane(internal, s)
            outs = internal.getOutgoing()
            via = outs[0].getViaLaneID() if outs else ""
        starts.append(s)
        lane = conn.getToLane()
    goal_index = layout.ego_route.index(layout.goal_edge)
    goal_s = starts[goal_index] + edges[goal_index].getLength() - layout.goal_before_end
    return RouteGeometry(
        edges=tuple(layout.ego_route),
        starts=tuple(starts),
        driving_lanes=tuple(_driving_lanes(e) for e in edges),
        points=tuple(points),
        points_s=tuple(points_s),
        stops=tuple(stops),
        goal_s=goal_s,
    )


def _driving_lanes(edge) -> tuple[int, int]:
    """The range of lane indices a car may use (sidewalks, where netconvert added them, are lane 0)."""
    usable = [lane.getIndex() for lane in edge.getLanes() if lane.allows("passenger")]
    return min(usable), max(usable)


def _lane_kind(lane) -> str:
    function = lane.getEdge().getFunction()
    if function in ("crossing", "walkingarea", "internal"):
        return function
    if lane.allows("pedestrian") and not lane.allows("passenger"):
        return "sidewalk"
    return "driving"


def _pts(shape) -> tuple[Point, ...]:
    return tuple((round(float(x), 3), round(float(y), 3)) for x, y in shape)


def _stop_line(lane) -> tuple[Point, Point]:
    """A segment across the end of `lane`, as wide as the lane."""
    (x0, y0), (x1, y1) = lane.getShape()[-2], lane.getShape()[-1]
    d = math.hypot(x1 - x0, y1 - y0) or 1.0
    nx, ny = -(y1 - y0) / d * lane.getWidth() / 2, (x1 - x0) / d * lane.getWidth() / 2
    return (round(x1 + nx, 3), round(y1 + ny, 3)), (round(x1 - nx, 3), round(y1 - ny, 3))


def _roundabout_island(net, roundabout) -> tuple[Point, ...]:
    """The central island: the ring's innermost lane centre line pulled in by half a lane width."""
    pts, half = [], 1.6
    for edge_id in roundabout.getEdges():
        inner = net.getEdge(edge_id).getLanes()[-1]
        pts += inner.getShape()
        half = inner.getWidth() / 2
    cx, cy = sum(p[0] for p in pts) / len(pts), sum(p[1] for p in pts) / len(pts)
    out = []
    for x, y in sorted(pts, key=lambda p: math.atan2(p[1] - cy, p[0] - cx)):
        r = math.hypot(x - cx, y - cy)
        k = max(r - half, 0.0) / r if r > 0 else 0.0
        out.append((cx + (x - cx) * k, cy + (y - cy) * k))
    return _pts(out)


def build_road_map(net, layout: SumoLayout, route: RouteGeometry) -> RoadMap:
    """The static RoadMap of a built net, with the ego's route and goal."""
    lanes, areas, stop_lines = [], [], []
    for edge in net.getEdges(withInternal=True):
        for lane in edge.getLanes():
            kind = _lane_kind(lane)
            if kind == "walkingarea":
                areas.append(Area(lane.getID(), _pts(lane.getShape()), "walkingarea"))
            else:
                lanes.append(
                    Lane(lane.getID(), _pts(lane.getShape()), float(lane.getWidth()), kind, float(lane.getSpeed()))
                )
    for node in net.getNodes():
        if node.getType() != "dead_end" and len(node.getShape()) >= 3:
            areas.append(Area(node.getID(), _pts(node.getShape()), "junction"))
    for k, ring in enumerate(net.getRoundabouts()):
        areas.append(Area(f"roundabout{k}", _roundabout_island(net, ring), "roundabout"))
    route_links = {(stop.tls_id, layout.ego_route[stop.edge_index]): stop for stop in route.stops}
    for tls in net.getTrafficLights():
        seen = set()
        for in_lane, _out, link in tls.getConnections():
            if in_lane.getID() in seen:
                continue
            seen.add(in_lane.getID())
            stop = route_links.get((tls.getID(), in_lane.getEdge().getID()))
            if stop is not None:
                link = stop.link_for_lane(in_lane.getIndex())
            a, b = _stop_line(in_lane)
            stop_lines.append(StopLine(signal_id(tls.getID(), link), a, b))
    (xmin, ymin), (xmax, ymax) = net.getBBoxXY()
    return RoadMap(
        name=layout.name,
        lanes=tuple(lanes),
        areas=tuple(areas),
        stop_lines=tuple(stop_lines),
        route=_pts(route.points),
        goal=_pts([route.point_at(route.goal_s)])[0],
        bounds=(float(xmin), float(ymin), float(xmax), float(ymax)),
    )
