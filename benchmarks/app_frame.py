"""Desktop-view frame time with the full risk overlay vs overlay off, and RiskMonitor latency per decision step,
measured side by side in one run (the recorder's overhead on a step has its own benchmark, recording.py).

    SDL_VIDEODRIVER=offscreen .venv/bin/python benchmarks/app_frame.py [--scenario left-turn] [--seconds 30]

1. A session (IDM driving, RiskMonitor scoring every decision step) runs `--seconds` of simulated time and keeps
   every step's (previous frame, frame, risk, hud). Those snapshots are then drawn at 1280x720, six display
   frames per simulation step (60 fps over a 10 Hz simulation, alpha 0..5/6), alternating overlay on / off
   frame by frame so both see the same scenes under the same machine load; a third pass draws with the overlay
   while the RiskMonitor's worker thread scores in the background (as in the live app). The map tiles are
   warmed by one untimed pass first. Render (the view's own work) and present (pygame.display.flip, which
   depends on the display server) are timed apart; wall time and thread CPU time (without preemption by other
   processes) are both reported.
2. RiskMonitor.compute per decision step, agent mode (driver's action) and human mode (+ shadow suggestion).

The RiskMonitor uses the shipped GTR2L checkpoint for the scenario when there is one, otherwise an untrained
GTR2L agent of the same architecture (same cost per call; the table says which).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # no display: draw into SDL's offscreen window
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402

FRAMES_PER_STEP = 6


def pct(xs, q) -> float:
    return float(np.percentile(np.asarray(xs) * 1e3, q))


def make_monitor(spec):
    from app.risk_monitor import RiskMonitor
    from app.session_setup import PRETRAINED
    from gtr2l.agents import make_agent

    path = PRETRAINED / f"{spec.name}.pt"
    if path.is_file():
        return RiskMonitor(path, spec), f"shipped checkpoint {path.name}"
    return RiskMonitor(None, spec, agent=make_agent("gtr2l", spec)), "untrained GTR2L agent (no checkpoint shipped)"


def collect(spec, seconds: float, seed: int):
    """Drive `seconds` of simulated time; return per-step snapshots and per-decision RiskMonitor latencies."""
    from app.session import Session
    from drivers import make_driver
    from gtr2l.scenarios.observation import build_observation

    monitor, source = make_monitor(spec)
    session = Session(spec, seed=seed, driver=make_driver("idm", spec), risk_monitor=monitor)
    session.sync_risk = True
    snaps, agent_t, human_t = [], Timer(), Timer()
    while session.sim_seconds < seconds:
        if session.done:
            session.restart(next_seed=True)
        frame = session.frame
        if frame.step % session.steps_per_decision == 0:
            obs = build_observation(frame, spec)
            action = session.driver.act(frame, obs).action
            session.driver.reset(spec)  # the timed call below must not see a held action from this probe
            for shadow, timer in ((False, agent_t), (True, human_t)):
                timer(monitor.compute, frame, obs, action, shadow)
        session.step()
        snaps.append((session.prev_frame, session.frame, session.risk, session.hud(), session.road_map))
    return session, monitor, source, snaps, agent_t, human_t


class Timer:
    """Wall and thread-CPU durations of repeated calls (CPU time leaves out preemption on a shared machine)."""

    def __init__(self):
        self.wall, self.cpu = [], []

    def __call__(self, fn, *args):
        w0, c0 = time.perf_counter(), time.thread_time()
        fn(*args)
        self.cpu.append(time.thread_time() - c0)
        self.wall.append(time.perf_counter() - w0)


def frame_times(view, snaps, spec, monitor=None):
    """Render every snapshot FRAMES_PER_STEP times, overlay on and off alternating, then present it.

    Returns Timers: render with overlay, render without, render with overlay while `monitor`'s worker scores
    in the background (when given), and the display flip.
    """
    import pygame

    from gtr2l.scenarios.observation import build_observation

    on, off, live, flip = Timer(), Timer(), Timer(), Timer()
    for k, (prev, frame, risk, hud, rm) in enumerate(snaps):
        view.set_map(rm)
        for i in range(FRAMES_PER_STEP):
            alpha = i / FRAMES_PER_STEP
            order = ((True, on), (False, off)) if (k + i) % 2 == 0 else ((False, off), (True, on))
            for overlay, timer in order:
                view.overlay = overlay
                timer(view.render, prev, frame, alpha, risk, hud)
            flip(pygame.display.flip)
        if monitor is not None:
            monitor.submit(frame, build_observation(frame, spec), np.zeros(spec.act_dim), True)
            view.overlay = True
            for i in range(FRAMES_PER_STEP):
                live(view.render, prev, frame, i / FRAMES_PER_STEP, risk, hud)
                if i == 0:
                    time.sleep(0.0005)  # let the worker pick the job up, so the frames overlap its work
    return on, off, live, flip


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="left-turn")
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds of scenes to draw")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(1)

    import pygame

    from app.desktop import DesktopView
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(args.scenario)
    session, monitor, source, snaps, agent_t, human_t = collect(spec, args.seconds, args.seed)
    session.close()
    view = DesktopView((1280, 720))
    frame_times(view, snaps[:: max(1, len(snaps) // 60)], spec)  # warm the tile and text caches, untimed
    monitor, _ = make_monitor(spec)
    on, off, live, flip = frame_times(view, snaps, spec, monitor)
    monitor.close()
    video_driver = pygame.display.get_driver()
    pygame.display.quit()

    med_on, med_off = pct(on.wall, 50), pct(off.wall, 50)
    frames = [a + b for a, b in zip(on.wall, flip.wall)]
    print(
        f"## App frame benchmark: {spec.name}, {len(snaps)} simulation steps, {len(on.wall)} frames per variant, "
        f"1280x720"
    )
    print(
        f"RiskMonitor model: {source}; torch threads 1; SDL video driver {video_driver}; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs\n"
    )
    print("| measurement | median ms | p99 ms | median CPU ms | p99 CPU ms | target |")
    print("|---|---:|---:|---:|---:|---|")
    row = lambda name, tm, target="": print(  # noqa: E731
        f"| {name} | {pct(tm.wall, 50):.2f} | {pct(tm.wall, 99):.2f} | {pct(tm.cpu, 50):.2f} | {pct(tm.cpu, 99):.2f} "
        f"| {target} |"
    )
    row("render, full overlay", on, "p99 <= 16.7")
    row("render, overlay off", off)
    row("render, full overlay, RiskMonitor worker busy", live, "p99 <= 16.7")
    row("present (display flip)", flip)
    print(f"| frame = render with overlay + flip | {pct(frames, 50):.2f} | {pct(frames, 99):.2f} | | | p99 <= 16.7 |")
    row("RiskMonitor per decision step, agent mode", agent_t, "<= 5")
    row("RiskMonitor per decision step, human + shadow", human_t, "<= 5")
    print()
    overlay_share = (med_on - med_off) / med_on
    print("| ratio | value | target |")
    print("|---|---:|---|")
    print(f"| overlay share of the render time, median (on - off) / on | {overlay_share:.1%} | <= 30% |")
    print(f"| render time on / off, median | {med_on / med_off:.2f}x | |")
    print("\nRecording overhead on the session's step: benchmarks/recording.py (headless, real-time, desktop loop).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
