"""Recording overhead on a session step, and replay seek time in a 30-minute recording, in one run.

    .venv/bin/python benchmarks/recording.py [--scenario left-turn] [--seeds 0 1 ... 9] [--rounds 6] [--minutes 30]

1. Overhead. One Session drives the same seeds with and without a Recorder. A repetition is one seed's episode
   driven in ten arms in rotating order (same traffic, same machine load, milliseconds apart):
   - off / headless / floor, steps back to back as `main.py --headless` runs them: no recording; the Recorder
     (messages encoded and handed over every SEND_BATCH messages, inside the steps); `EncodeOnly`, a recorder
     that only JSON-encodes each message when written and keeps nothing -- the share of recording that cannot
     leave the session's process (the frame has to become bytes before another process can write it, and
     encoding holds the GIL wherever it runs);
   - off, paced / real-time, as the real-time loop (Session.run) runs them: after each step the recorder's
     idle() (the loop's spare time, where the encoding and hand-over happen; timed on its own) and a
     PACE_SLEEP sleep, against the same paced loop without recording;
   - off, desktop / desktop: the same with the desktop view (1280x720, offscreen SDL without a display)
     drawing each frame with its HUD and risk overlay before idle(), as Session.run does;
   - headless / real-time / desktop, in-process: the same three loops with `Recorder(..., background=False)`,
     which writes the MCAP (Foxglove scene, compression, fsync'd chunks) in the session's own thread: the
     measurement that decides which of the two is the default.
   Per repetition, overhead = (mean step time with - without) / mean step time without; reported: the median
   over all repetitions with its interquartile range, for two step times: (a) the bare simulation step (IDM
   driving, no RiskMonitor: the cheapest step, so the recorder's largest share) and (b) the app's decision
   step as the app runs it: the simulation steps of one decision interval, the shipped GTR2L agent's policy
   with its risk shield and the RiskMonitor scoring on the stepping thread, risk recorded (the same ratio as
   per simulation step, since both arms run the same steps). Also per episode end to end (reset .. file
   closed), which adds opening the file and waiting for the recording process to finish it. The time inside
   the Recorder's calls (the session thread's direct cost) is measured in a separate pass. Target: overhead
   <= 5 % of a step.
2. Seek. Frames of one recorded episode are re-timed into a `--minutes` long recording (10 Hz frames,
   actions, inputs, a risk every decision step), written with the Recorder, loaded with `load_recording`,
   then a ReplayPlayer seeks to `--seeks` random times; each seek = seek + the two frames and the Risk to
   draw + the HUD dict. Target: <= 100 ms.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import random
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402
import torch  # noqa: E402


class TimedRecorder:
    """A Recorder whose write_* / close calls are timed (the direct measure of recording cost)."""

    def __init__(self, recorder):
        self.inner = recorder
        self.path = recorder.path
        self.seconds = 0.0

    def __getattr__(self, name):
        fn = getattr(self.inner, name)
        if not callable(fn):
            return fn

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        return timed


class EncodeOnly:
    """The floor: what any recorder fed from the session's thread does at least -- orjson-encode each message
    as the Recorder does (the fastest encoder of a Frame we found; pickle takes ~3x as long) -- and nothing
    else, each message when it is written."""

    path = None

    def __init__(self) -> None:
        from app.recorder.schemas import dumps

        self.dumps = dumps

    def write_frame(self, frame) -> None:
        self.dumps(frame)

    def write_action(self, t, action, driver) -> None:
        self.dumps({"time": t, "action": action, "driver": driver})

    def write_input(self, t, raw) -> None:
        self.dumps({"time": t, "raw": raw})

    def write_risk(self, t, risk) -> None:
        self.dumps(risk)

    def write_event(self, t, event) -> None:
        self.dumps({"time": t, **event})

    def idle(self) -> None:
        pass

    def close(self) -> None:
        pass


def make_session(spec, config: str):
    from app.risk_monitor import RiskMonitor
    from app.session import Session
    from app.session_setup import PRETRAINED
    from drivers import make_driver

    ckpt = PRETRAINED / f"{spec.name}.pt"
    if config == "app" and ckpt.is_file():
        driver, monitor = make_driver("agent", spec, checkpoint=ckpt), RiskMonitor(ckpt, spec)
        label = f"agent ({ckpt.name}, shield) + RiskMonitor"
    else:
        driver, monitor = make_driver("idm", spec), None
        label = "IDM, no RiskMonitor" + (" (no checkpoint shipped)" if config == "app" else "")
    session = Session(spec, seed=0, driver=driver, risk_monitor=monitor)
    session.sync_risk = True  # score on the stepping thread, as the headless app does
    return session, label, ckpt if ckpt.is_file() else None


def drive(session, seed: int, steps: int, factory, keep: dict | None = None, paced: bool = False, view=None):
    """Run one episode (at most `steps`): (per-step seconds, seconds inside recorder writes, close seconds,
    episode seconds from reset to the file closed, seconds in the recorder's idle()).

    `paced`: after each step, call the recorder's idle() and sleep PACE_SLEEP, as the real-time loop does in its
    spare time (idle() timed on its own, not in the step); with `view`, the loop first draws the frame with the
    HUD and the risk overlay, as Session.run does between its steps. With `keep`, the episode's (frame, risk
    dict, action) per step and its road map are kept for the seek test.
    """
    t_start = time.perf_counter()
    session.recorder_factory = factory
    session.reset(seed)
    if keep is not None:
        keep["map"] = session.road_map
    rec = session.recorder
    if isinstance(rec, TimedRecorder):
        rec.seconds = 0.0  # the first frame, written by reset(), is outside the timed steps
    times, idle_s = [], 0.0
    while len(times) < steps and not session.done:
        t0 = time.perf_counter()
        session.step()
        t1 = time.perf_counter()
        times.append(t1 - t0)
        if view is not None:
            view.draw(session.prev_frame, session.frame, 1.0, session.risk, session.hud())
        if paced:
            if rec is not None and hasattr(rec, "idle"):  # (recorders before 2026-12-13 had no idle())
                rec.idle()
                idle_s += time.perf_counter() - t1
            time.sleep(PACE_SLEEP)
        if keep is not None:
            keep["steps"].append(
                (session.frame, None if session.risk is None else session.risk.to_dict(), session.last_action.tolist())
            )
    inside = close = 0.0
    if rec is not None:
        inside = getattr(rec, "seconds", 0.0)
        t0 = time.perf_counter()
        session._close_recorder()  # waits until the recording process has finished the file
        close = time.perf_counter() - t0
    return times, inside, close, time.perf_counter() - t_start, idle_s


def process_cpu(pid: int) -> float:
    """CPU seconds (user + system) a process has used so far (Linux /proc; nan elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return float("nan")


def recording_process_cpu() -> float:
    from app.recorder import process

    service = process._SERVICE
    return process_cpu(service.proc.pid) if service is not None else float("nan")


def spread(xs) -> dict:
    xs = np.asarray(xs)
    return {
        "median": float(np.median(xs)),
        "q25": float(np.percentile(xs, 25)),
        "q75": float(np.percentile(xs, 75)),
        "min": float(xs.min()),
        "max": float(xs.max()),
    }


ARMS = (
    "off",
    "headless",
    "floor",
    "off, paced",
    "real-time",
    "off, desktop",
    "desktop",
    "headless, in-process",
    "real-time, in-process",
    "desktop, in-process",
)
VIEW_ARMS = {"off, desktop", "desktop", "desktop, in-process"}
PAIRS = (
    ("headless", "off"),
    ("floor", "off"),
    ("real-time", "off, paced"),
    ("desktop", "off, desktop"),
    ("headless, in-process", "off"),
    ("real-time, in-process", "off, paced"),
    ("desktop, in-process", "off, desktop"),
)  # (recording arm, its arm without recording)
PACE_SLEEP = 0.001  # s the paced arms sleep after each step (the real-time loop sleeps ~99 % of its time)


def desktop_view():
    """The app's desktop view at 1280x720 (SDL's offscreen driver without a display)."""
    from app.desktop import DesktopView

    return DesktopView((1280, 720))


def overhead(spec, config: str, steps: int, rounds: int, seeds, tmp: Path, keep: dict | None = None):
    """Paired repetitions (same seed; the four ARMS in rotating order): see the module docstring.

    With `keep`, the first recorded episode's steps are kept there for the seek benchmark.
    """
    from app.recorder import Recorder

    session, label, ckpt = make_session(spec, config)
    counter = [0]

    def plain(spec_, flow, seed, driver, road_map, background=True):
        counter[0] += 1
        md = {"scenario": spec_.name, "flow": flow, "seed": seed, "driver": driver, "checkpoint": str(ckpt or "")}
        return Recorder(tmp / f"{config}-{counter[0]}.mcap", road_map, md, background=background)

    def in_process(*args):
        return plain(*args, background=False)

    factories = {
        "off": None,
        "headless": plain,
        "floor": lambda *args: EncodeOnly(),
        "off, paced": None,
        "real-time": plain,
        "off, desktop": None,
        "desktop": plain,
        "headless, in-process": in_process,
        "real-time, in-process": in_process,
        "desktop, in-process": in_process,
    }
    paced = {"off, paced", "real-time", "off, desktop", "desktop", "real-time, in-process", "desktop, in-process"}
    reps = {arm: [] for arm, _ in PAIRS} | {"episode": [], "episode, in-process": []}
    view = desktop_view()
    step_ms = {arm: [] for arm in ARMS}
    closes, idle_s = [], 0.0
    try:
        for seed in seeds[:2]:  # warm-up: imports, the recording process, first model calls
            for arm in ARMS:
                drive(session, seed, steps, factories[arm], paced=arm in paced, view=view if arm in VIEW_ARMS else None)
        cpu0 = recording_process_cpu()
        for r in range(rounds):
            for i, seed in enumerate(seeds):
                k = (r + i) % len(ARMS)
                got = {
                    arm: drive(
                        session,
                        seed,
                        steps,
                        factories[arm],
                        paced=arm in paced,
                        view=view if arm in VIEW_ARMS else None,
                        keep=keep if (keep is not None and arm == "headless" and not keep["steps"]) else None,
                    )
                    for arm in ARMS[k:] + ARMS[:k]
                }
                for arm, base in PAIRS:
                    off = np.mean(got[base][0])
                    reps[arm].append(100.0 * (np.mean(got[arm][0]) - off) / off)
                for key, arm in (("episode", "headless"), ("episode, in-process", "headless, in-process")):
                    reps[key].append(100.0 * (got[arm][3] - got["off"][3]) / got["off"][3])
                closes.append(got["headless"][2])
                idle_s += got["real-time"][4]
                for arm in ARMS:
                    step_ms[arm] += got[arm][0]
        child_cpu = recording_process_cpu() - cpu0
        inside, n_inside = 0.0, 0
        for seed in seeds:  # the session thread's time inside the Recorder's calls (wrapped: not in the above)
            t, ins, *_ = drive(session, seed, steps, lambda *args: TimedRecorder(plain(*args)))
            inside, n_inside = inside + ins, n_inside + len(t)
    finally:
        session.close()
        view.close()
    off_s = float(np.mean(step_ms["off"]))
    return {
        "config": label,
        "reps": len(reps["headless"]),
        "steps": len(step_ms["off"]),
        "episode_steps": len(step_ms["off"]) / len(reps["headless"]),
        **{f"{arm}_ms": float(np.mean(v)) * 1e3 for arm, v in step_ms.items()},
        **{arm: spread(v) for arm, v in reps.items()},
        "inside_us": inside / n_inside * 1e6,
        "inside_pct": 100.0 * inside / n_inside / off_s,
        "idle_us": idle_s / len(step_ms["real-time"]) * 1e6,
        "close_ms": float(np.mean(closes)) * 1e3,
        "child_us": child_cpu / (3 * len(step_ms["off"])) * 1e6,
    }


def seek_benchmark(spec, sample: dict, minutes: float, n_seeks: int, tmp: Path):
    from app.recorder import Recorder
    from app.replay import ReplayPlayer, load_recording

    dt = 0.1
    n = int(round(minutes * 60 / dt))
    spd = max(1, round(spec.decision_interval / dt))
    path = tmp / "long.mcap"
    episode, road_map = sample["steps"], sample["map"]
    risks = [r for _, r, _ in episode if r is not None] or [None]
    t0 = time.perf_counter()
    rec = Recorder(path, road_map, {"scenario": spec.name, "seed": 0, "driver": "agent"})
    for k in range(n):
        frame, _, action = episode[k % len(episode)]
        frame = dataclasses.replace(frame, time=round(k * dt, 6), step=k)
        rec.write_frame(frame)
        rec.write_action(frame.time, action, "agent")
        rec.write_input(frame.time, {"decided": k % spd == 0, "shield": True})
        if k % spd == 0 and risks[0] is not None:
            rec.write_risk(frame.time, {**risks[(k // spd) % len(risks)], "time": frame.time})
    rec.close()
    write_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    loaded = load_recording(path)
    load_s = time.perf_counter() - t0
    player = ReplayPlayer(loaded)
    player.playing = False
    rng = random.Random(0)
    times = []
    for _ in range(n_seeks):
        target = rng.uniform(loaded.start, loaded.end)
        t0 = time.perf_counter()
        player.seek(target)
        player.view_state()
        player.hud()
        times.append(time.perf_counter() - t0)
    ms = np.asarray(times) * 1e3
    return {
        "frames": len(loaded.frames),
        "size_mb": path.stat().st_size / 1e6,
        "write_s": write_s,
        "load_s": load_s,
        "median_ms": float(np.median(ms)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "actors": float(np.mean([len(f.actors) for f, _, _ in episode])),
    }


NAMES = ("(a) bare simulation step", "(b) app decision step")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left-turn")
    p.add_argument("--steps", type=int, default=300, help="at most this many simulation steps per episode")
    p.add_argument("--rounds", type=int, default=6, help="repetitions per seed")
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    p.add_argument("--minutes", type=float, default=30.0, help="length of the seek benchmark's recording")
    p.add_argument("--seeks", type=int, default=200)
    args = p.parse_args()
    torch.set_num_threads(1)
    from gtr2l.scenarios.registry import get_spec

    spec = get_spec(args.scenario)
    sample: dict = {"steps": [], "map": None}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        rows = [
            overhead(spec, "bare", args.steps, args.rounds, args.seeds, tmp),
            overhead(spec, "app", args.steps, args.rounds, args.seeds, tmp, sample),
        ]
        seek = seek_benchmark(spec, sample, args.minutes, args.seeks, tmp)
    print(
        f"\n## Recording overhead on Session.step, {spec.name} ({len(args.seeds)} seeds x {args.rounds} rounds, "
        f"paired; load average {load:.2f} at the start on {os.cpu_count()} CPUs)\n"
    )

    def cell(d: dict) -> str:
        return f"**{d['median']:+.1f} %** | {d['q25']:+.1f} .. {d['q75']:+.1f}"

    print(
        "| step time | repetitions | ms per step: off / headless // paced: off / real-time // desktop: off / "
        "recording | headless: overhead, median | IQR % | real-time loop: overhead, median | IQR % | real-time "
        "loop with the desktop view: overhead, median | IQR % | floor (encode only), median | IQR % | episode end "
        "to end (headless), median | IQR % |"
    )
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name, r in zip(NAMES, rows):
        print(
            f"| {name}: {r['config']} | {r['reps']} | {r['off_ms']:.3f} / {r['headless_ms']:.3f} // "
            f"{r['off, paced_ms']:.3f} / {r['real-time_ms']:.3f} // {r['off, desktop_ms']:.3f} / "
            f"{r['desktop_ms']:.3f} | {cell(r['headless'])} | {cell(r['real-time'])} | {cell(r['desktop'])} | "
            f"{cell(r['floor'])} | {cell(r['episode'])} |"
        )
    print(
        "\n| step time | steps per episode | in Recorder calls µs/step (share of step) | real-time loop: idle() "
        "µs/step (share of step) | close ms/episode | recording process CPU µs/step |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    for name, r in zip(NAMES, rows):
        print(
            f"| {name} | {r['episode_steps']:.0f} | {r['inside_us']:.1f} ({r['inside_pct']:.1f} %) | "
            f"{r['idle_us']:.1f} ({r['idle_us'] / 10 / r['off_ms']:.1f} %) | {r['close_ms']:.1f} | "
            f"{r['child_us']:.0f} |"
        )
    print(
        "\noverhead = (mean step recording - mean step not) / mean step not, per repetition (one seed's episode in "
        "each arm). headless: the Recorder as `main.py --headless` runs it, steps back to back, the messages "
        "encoded and handed over every SEND_INTERVAL wall seconds (or SEND_BATCH messages) inside a step. "
        "real-time loop: the Recorder as Session.run drives it, each step followed by the recorder's idle() (the "
        "loop's spare time before it sleeps, timed on its own in the second table), which encodes what the step "
        f"queued and hands it over when due, then a {PACE_SLEEP * 1e3:g} ms sleep; against the same paced loop "
        "without recording (a step after a sleep is slower than one back to back: caches and the CPU cool down). "
        "Real-time loop with the desktop view: the same, the loop also drawing the frame (1280x720, HUD and risk "
        "overlay) before idle(), as Session.run does; against the same loop without recording. floor: "
        "EncodeOnly, orjson-encoding each message when written, nothing sent. Episode end to end = reset .. file "
        "closed. In Recorder calls = the session thread's time inside write_* (separate pass, headless). "
        "Recording process CPU = what the other process (SCHED_IDLE) spent per recorded step: Foxglove scene, "
        "compression, writes. Target: overhead <= 5 %."
    )
    print("\n### The default: the recording process or in-process writing (Recorder(..., background=False))\n")
    print(
        "| step time | loop | ms per step: off / recording process / in-process | recording process: overhead, "
        "median | IQR % | in-process: overhead, median | IQR % |"
    )
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, r in zip(NAMES, rows):
        for loop, arm, base in (
            ("headless", "headless", "off"),
            ("real-time", "real-time", "off, paced"),
            ("real-time + desktop view", "desktop", "off, desktop"),
        ):
            print(
                f"| {name} | {loop} | {r[base + '_ms']:.3f} / {r[arm + '_ms']:.3f} / "
                f"{r[arm + ', in-process_ms']:.3f} | {cell(r[arm])} | {cell(r[arm + ', in-process'])} |"
            )
        print(f"| {name} | episode end to end (headless) | | {cell(r['episode'])} | {cell(r['episode, in-process'])} |")
    print(
        f"\n## Replay seek, {args.minutes:g}-minute recording ({seek['frames']} frames, "
        f"{seek['actors']:.1f} road users per frame on average, {seek['size_mb']:.1f} MB)\n"
    )
    print("| write s | load s | seek median ms | seek p99 ms | seek max ms |")
    print("|---|---|---|---|---|")
    print(
        f"| {seek['write_s']:.2f} | {seek['load_s']:.2f} | {seek['median_ms']:.3f} | {seek['p99_ms']:.3f} | "
        f"{seek['max_ms']:.3f} |"
    )
    print(
        f"\nseek = ReplayPlayer.seek + view_state (two frames + Risk) + hud, {args.seeks} random times "
        f"(target <= 100 ms)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
