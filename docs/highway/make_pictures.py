"""Draw Scenario 6's two emergencies top-down from Frames + the RoadMap: docs/highway/cut_in.png, sudden_stop.png.

Each picture is a strip of the highway around the ego at the moment the emergency fires and at two later
moments, with the IDM driver at the wheel (as in `main.py evaluate --method idm`). The ego is red, the emergency
vehicle orange with its id and speed, the others blue; the dashed blue line is the ego's route.

    .venv/bin/python docs/highway/make_pictures.py [--out docs/highway]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from gtr2l.agents.idm import IDMDriver  # noqa: E402
from gtr2l.scenarios import get_spec  # noqa: E402
from gtr2l.scenarios.frame import EMERGENCY, Frame  # noqa: E402
from gtr2l.scenarios.geometry import rectangle_corners  # noqa: E402
from gtr2l.scenarios.highway import emergency as em  # noqa: E402
from gtr2l.scenarios.highway.backend import HighwayBackend  # noqa: E402
from gtr2l.scenarios.plot import draw_scene  # noqa: E402

BEHIND, AHEAD = 35.0, 85.0  # metres of road shown behind and ahead of the ego
LATER = (1.5, 3.0)  # seconds after the emergency fires of the second and third panel
A_MAX = get_spec("highway").a_max
TITLES = {em.CUT_IN: "sudden cut-in", em.STOP: "sudden emergency stop"}


def first_seed(kind: str) -> int:
    backend = HighwayBackend(a_max=A_MAX)
    for seed in range(200):
        backend.reset(seed)
        if backend.plan.kind == kind and backend.plan.arm_time < 15.0:
            return seed
    raise RuntimeError(f"no early {kind} episode in 200 seeds")


def frames_around_emergency(seed: int) -> tuple[HighwayBackend, list[Frame]]:
    """The frame at which the emergency fires and the frames LATER seconds after it (IDM driving)."""
    backend = HighwayBackend(a_max=A_MAX)
    idm = IDMDriver(get_spec("highway"))
    frame = backend.reset(seed)
    while not frame.has_event(EMERGENCY):
        frame = backend.step(idm.control(frame))
    shots = [frame]
    for later in LATER:
        while frame.time < backend.emergency.fired_at + later - 1e-6 and not frame.collided:
            frame = backend.step(idm.control(frame))
        shots.append(frame)
    return backend, shots


def draw_panel(ax, backend: HighwayBackend, frame: Frame, label: str) -> None:
    rec = backend.emergency
    road_map = backend.road_map()
    draw_scene(ax, road_map, frame)
    bottom = road_map.lanes[0].shape[0][1] - 0.5 * road_map.lanes[0].width
    top = road_map.lanes[-1].shape[0][1] + 0.5 * road_map.lanes[-1].width
    actor = next(a for a in frame.actors if a.id == rec.actor_id)
    ax.add_patch(
        Polygon(
            rectangle_corners(actor.x, actor.y, actor.heading, actor.length, actor.width),
            closed=True,
            fc="#ff9900",
            ec="k",
            lw=1.0,
            zorder=5.6,
        )
    )
    box = {"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85}
    ax.annotate(
        f"{TITLES[rec.kind]}: {actor.id}, {actor.speed * 3.6:.0f} km/h, a = {actor.accel + 0.0:+.1f} m/s²",
        (actor.x, actor.y),
        xytext=(actor.x + 4.0, top + 3.5),
        fontsize=8,
        color="#7a3d00",
        bbox=box,
        arrowprops={"arrowstyle": "->", "color": "#7a3d00", "lw": 0.9},
        zorder=8,
    )
    e = frame.ego
    ax.annotate(
        f"ego {e.speed * 3.6:.0f} km/h, a = {e.accel + 0.0:+.1f} m/s²",
        (e.x, e.y),
        xytext=(e.x - BEHIND + 2.0, bottom - 4.0),
        fontsize=8,
        color="#900000",
        bbox=box,
        arrowprops={"arrowstyle": "->", "color": "#900000", "lw": 0.9},
        zorder=8,
    )
    gap = actor.x - e.x - 0.5 * (actor.length + e.length)
    state = "COLLISION" if frame.collided else f"gap ego -> {actor.id} {gap:.1f} m"
    ax.set_title(f"{label}: t = {frame.time:.1f} s, {state}", fontsize=9, loc="left")
    ax.set_xlim(e.x - BEHIND, e.x + AHEAD)
    ax.set_ylim(bottom - 6.5, top + 6.5)
    ax.set_aspect("equal", adjustable="box")
    ax.set_facecolor("#dfe8d6")
    ax.tick_params(labelsize=7)


def picture(kind: str, path: Path) -> Path:
    seed = first_seed(kind)
    backend, shots = frames_around_emergency(seed)
    rec = backend.emergency
    fig, axes = plt.subplots(len(shots), 1, figsize=(11, 2.7 * len(shots)), dpi=130)
    labels = ["fires"] + [f"+{later:.1f} s" for later in LATER]
    for ax, frame, label in zip(axes, shots, labels):
        draw_panel(ax, backend, frame, label)
    fig.suptitle(
        f"Scenario 6 (highway-env), seed {seed}: {TITLES[kind]} by {rec.actor_id} at t = {rec.fired_at:.1f} s "
        f"(armed at {rec.armed_at:.1f} s), gap {rec.gap:.1f} m, ego {rec.ego_speed * 3.6:.0f} km/h, "
        f"actor {rec.actor_speed * 3.6:.0f} km/h; IDM driving",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    args = p.parse_args()
    for kind, name in ((em.CUT_IN, "cut_in.png"), (em.STOP, "sudden_stop.png")):
        print(picture(kind, args.out / name))


if __name__ == "__main__":
    main()
