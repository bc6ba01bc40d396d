"""`main.py draw-map`: a scenario's RoadMap with one Frame of traffic, drawn with matplotlib to a PNG.

Draws from the RoadMap and the Frame only (as every view does): lanes at their widths, junction and walking-area
polygons, crossings, the roundabout island, stop lines coloured by the ego's light state, the ego's route and
goal, the ego (red) and the other vehicles and pedestrians as oriented rectangles. The frame is taken after
`--steps` decision steps of seed `--seed` with a constant action (`--accel`, normalised, and no lane change).
A close-up of the ego goes beside (or below) the whole map.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from gtr2l.scenarios.frame import PEDESTRIAN, Frame, RoadMap
from gtr2l.scenarios.geometry import rectangle_corners
from gtr2l.scenarios.observation import SENSOR_RANGE

LANE_COLOURS = {"driving": "#5a5a5e", "internal": "#5a5a5e", "sidewalk": "#c9c4b8", "crossing": "#5a5a5e"}
AREA_COLOURS = {"junction": "#5a5a5e", "walkingarea": "#c9c4b8", "roundabout": "#7fae6a"}
LIGHT_COLOURS = {"r": "#e02020", "y": "#f0c020", "g": "#20c040"}
INSET_ABOVE = 600.0  # metres of map extent above which the whole-map panel leaves out lane markings
INSET_HALF = 60.0  # half side of the close-up, metres


def lane_polygon(shape, width: float) -> np.ndarray:
    """The outline of a centre line widened to `width` (mitred joints), as an (n, 2) array."""
    pts = np.asarray(shape, dtype=float)
    if len(pts) < 2:
        return pts
    seg = np.diff(pts, axis=0)
    seg /= np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-9)
    normals = np.stack([-seg[:, 1], seg[:, 0]], axis=1)
    vertex_n = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    vertex_n /= np.maximum(np.linalg.norm(vertex_n, axis=1, keepdims=True), 1e-9)
    cos_half = np.ones(len(pts))
    cos_half[1:-1] = np.clip(np.sum(vertex_n[1:-1] * normals[:-1], axis=1), 0.3, 1.0)
    offset = vertex_n * (width / 2 / cos_half)[:, None]
    return np.vstack([pts + offset, (pts - offset)[::-1]])


def draw_scene(ax, road_map: RoadMap, frame: Frame | None, detail: bool = True) -> None:
    """Draw the map (and the frame's traffic) into matplotlib axes `ax`."""
    from matplotlib.patches import Polygon

    for area in road_map.areas:
        if area.kind != "roundabout":
            ax.add_patch(Polygon(area.shape, closed=True, fc=AREA_COLOURS.get(area.kind, "#777"), ec="none", zorder=1))
    for lane in road_map.lanes:
        colour = LANE_COLOURS.get(lane.kind, "#5a5a5e")
        z = 1.5 if lane.kind in ("internal", "crossing") else 1.2
        ax.add_patch(Polygon(lane_polygon(lane.shape, lane.width), closed=True, fc=colour, ec="none", zorder=z))
        if lane.kind == "driving" and detail:
            edge = lane_polygon(lane.shape, lane.width)
            half = len(edge) // 2
            ax.plot(edge[:half, 0], edge[:half, 1], color="#d8d8d8", lw=0.4, ls=(0, (4, 4)), zorder=1.6)
        if lane.kind == "crossing":
            _zebra(ax, lane)
    for area in road_map.areas:
        if area.kind == "roundabout":
            ax.add_patch(Polygon(area.shape, closed=True, fc=AREA_COLOURS["roundabout"], ec="#4d7040", zorder=2))
    states = {lt.id: lt.state for lt in frame.lights} if frame else {}
    for sl in road_map.stop_lines:
        colour = LIGHT_COLOURS.get(states.get(sl.light_id, ""), "#f4f4f4")
        ax.plot(
            [sl.a[0], sl.b[0]],
            [sl.a[1], sl.b[1]],
            color=colour,
            lw=2.2 if sl.light_id in states else 1.2,
            solid_capstyle="butt",
            zorder=3,
        )
    if road_map.route:
        r = np.asarray(road_map.route)
        ax.plot(r[:, 0], r[:, 1], color="#2a7fff", lw=1.3, ls="--", alpha=0.9, zorder=3.5)
    if road_map.goal:
        ax.plot(*road_map.goal, marker="*", ms=14, color="#ffd700", mec="k", zorder=6)
    if frame is None:
        return
    for a in frame.actors:
        if a.kind == PEDESTRIAN:  # a dot of fixed screen size around the footprint, or walkers vanish
            ax.plot(a.x, a.y, marker="o", ms=4 if detail else 2.5, mfc="#ff8c00", mec="#7a3d00", mew=0.5, zorder=5)
            continue
        ax.add_patch(
            Polygon(
                rectangle_corners(a.x, a.y, a.heading, a.length, a.width),
                closed=True,
                fc="#9ec9ff",
                ec="k",
                lw=0.4,
                zorder=5,
            )
        )
    e = frame.ego
    ax.add_patch(
        Polygon(
            rectangle_corners(e.x, e.y, e.heading, e.length, e.width),
            closed=True,
            fc="#ff2020",
            ec="k",
            lw=0.8,
            zorder=5.5,
        )
    )


def _zebra(ax, lane) -> None:
    """White bars across a pedestrian crossing."""
    pts = np.asarray(lane.shape, dtype=float)
    (x0, y0), (x1, y1) = pts[0], pts[-1]
    length = math.hypot(x1 - x0, y1 - y0)
    if length < 1e-6:
        return
    ux, uy = (x1 - x0) / length, (y1 - y0) / length
    nx, ny = -uy, ux
    for d in np.arange(0.5, length, 1.0):
        cx, cy = x0 + ux * d, y0 + uy * d
        ax.plot(
            [cx - nx * lane.width / 2, cx + nx * lane.width / 2],
            [cy - ny * lane.width / 2, cy + ny * lane.width / 2],
            color="white",
            lw=1.2,
            solid_capstyle="butt",
            zorder=1.7,
        )


def render(road_map: RoadMap, frame: Frame | None, path: Path, title: str = "") -> Path:
    """Write the scene to a PNG at `path`: the whole map and, with a frame, a close-up of the ego (below a wide
    map, beside a square one).

    The Frame lists the road users within the observation's sensor range (dashed circle) only.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    xmin, ymin, xmax, ymax = road_map.bounds
    pad = 10.0
    width, height = xmax - xmin + 2 * pad, ymax - ymin + 2 * pad
    large = max(width, height) > INSET_ABOVE
    if frame is None:
        fig, ax = plt.subplots(figsize=(10, 10 * height / width + 0.6), dpi=130)
        axes_list = [ax]
    elif height / width < 0.6:  # a wide map: the close-up goes below it
        fig, axes_list = plt.subplots(
            2,
            1,
            figsize=(10, 10 * height / width + 5.6),
            dpi=130,
            gridspec_kw={"height_ratios": [10 * height / width, 5.0]},
        )
    else:  # a square map: the close-up goes beside it
        fig, axes_list = plt.subplots(1, 2, figsize=(15, 7.9), dpi=130, gridspec_kw={"width_ratios": [1.0, 1.0]})
    ax = axes_list[0]
    panels = [(ax, (xmin - pad, xmax + pad), (ymin - pad, ymax + pad), not large)]
    if frame is not None:
        e = frame.ego
        panels.append((axes_list[1], (e.x - INSET_HALF, e.x + INSET_HALF), (e.y - INSET_HALF, e.y + INSET_HALF), True))
    for axes, xl, yl, detail in panels:
        axes.set_facecolor("#dfe8d6")
        draw_scene(axes, road_map, frame, detail=detail)
        axes.set_xlim(*xl)
        axes.set_ylim(*yl)
        axes.set_aspect("equal", adjustable="box")
        axes.tick_params(labelsize=8)
    if frame is not None:
        ax.add_patch(
            Circle((frame.ego.x, frame.ego.y), SENSOR_RANGE, fill=False, ls="--", lw=0.8, ec="#2a7fff", zorder=4)
        )
        ax.add_patch(
            plt.Rectangle(
                (frame.ego.x - INSET_HALF, frame.ego.y - INSET_HALF),
                2 * INSET_HALF,
                2 * INSET_HALF,
                fill=False,
                ec="k",
                lw=0.8,
                zorder=7,
            )
        )
        light = frame.next_light()
        text = (
            f"t = {frame.time:.1f} s   ego {frame.ego.speed * 3.6:.0f} km/h   road users in range {len(frame.actors)}"
        )
        if light is not None:
            text += f"   next light {light.state} in {light.distance:.0f} m"
        title = f"{title}\n{text}" if title else text
    ax.set_title(title, fontsize=10)
    if frame is not None:
        axes_list[1].set_title("close-up of the ego (red); route dashed blue, goal star", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario", nargs="+", default=["left-turn"], help="scenario name(s), see `main.py scenarios`"
    )
    parser.add_argument("--flow", default=None, help="flow option (default: the scenario's first)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=12, help="decision steps to drive before drawing")
    parser.add_argument("--accel", type=float, default=0.0, help="constant normalised acceleration in [-1, 1]")
    parser.add_argument("--out", default=None, help="PNG path (default docs/scenarios/<scenario>.png)")


def run(args: argparse.Namespace) -> int:
    from gtr2l.errors import UserError
    from gtr2l.scenarios.registry import get_spec, make_env

    names = [get_spec(name).name for name in args.scenario]
    if not -1.0 <= args.accel <= 1.0:
        raise UserError(f"--accel {args.accel} is outside [-1, 1]")
    if args.steps < 0:
        raise UserError(f"--steps must be >= 0, got {args.steps}")
    for name in names:
        env = make_env(name, flow=args.flow)
        try:
            _, info = env.reset(seed=args.seed)
            frame = info["frame"]
            shape = env.action_space.shape
            assert shape is not None, "a Box action space"
            action = np.zeros(shape, dtype=np.float32)
            action[0] = args.accel
            for _ in range(args.steps):
                _, _, term, trunc, info = env.step(action)
                frame = info["frame"]
                if term or trunc:
                    break
            out = Path(args.out) if args.out and len(names) == 1 else Path("docs/scenarios") / f"{name}.png"
            spec = env.scenario
            render(
                env.road_map(), frame, out, f"Scenario {spec.paper_index}: {name} (flow {env.flow}, seed {args.seed})"
            )
            print(out)
        finally:
            env.close()
    return 0
