"""The recordings library with many files: listing time, first build, and correctness after files change.

    .venv/bin/python benchmarks/recordings_index.py [--files 1000] [--steps 100] [--rounds 7] [--out DIR]

Generates `--files` recordings (written by the app's Recorder, each a made-up `--steps`-step drive with a few
road users, a risk every decision step, some ending in a collision) into a fresh folder, then measures, side by
side in one run:

1. build: `main.py recordings` on a folder with no index (every file read and scored);
2. listing: `RecordingsIndex.rows()` (what `main.py recordings` lists) with the index up to date: the staleness
   check (a stat per file) plus the query, median over `--rounds`; and the query alone (`refresh=False`);
   target < 0.5 s for 1,000 files;
3. after 10 files are added, 10 deleted and 10 truncated behind the index's back: the listing's time, and whether
   its rows equal those of an index built from nothing (correctness, not just speed).
"""

from __future__ import annotations

import argparse
import math
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.recorder import Recorder  # noqa: E402
from app.recordings_index import INDEX_NAME, RecordingsIndex  # noqa: E402
from gtr2l.scenarios.frame import COLLISION, EgoState, Event, Frame, Lane, RoadMap, RoadUser  # noqa: E402

ROAD = RoadMap(
    name="bench",
    lanes=(Lane("l0", ((0.0, 0.0), (500.0, 0.0)), 3.5),),
    route=((0.0, 0.0), (500.0, 0.0)),
    goal=(500.0, 0.0),
    bounds=(0.0, -20.0, 500.0, 20.0),
)


def write_drive(path: Path, i: int, steps: int) -> None:
    """One made-up drive: the ego follows three cars; every third drive rear-ends the first at the end."""
    crash = i % 3 == 0
    md = {
        "scenario": "highway",
        "flow": "default",
        "seed": str(i),
        "driver": ("keyboard", "wheel", "agent")[i % 3],
        "participant": f"P{i % 20:02d}",
    }
    with Recorder(path, ROAD, md, background=False) as rec:
        for k in range(steps + 1):
            t = round(0.1 * k, 6)
            ego = EgoState(x=10.0 * t, y=0.0, speed=10.0, accel=0.0, heading=0.0)
            gap = 40.0 - (35.0 * t / (0.1 * steps) if crash else 0.0)
            cars = tuple(
                RoadUser(f"v{j}", "vehicle", 10.0 * t + gap + 30.0 * j, 3.5 * (j % 2), 10.0, 0.0, 4.5, 1.8)
                for j in range(3)
            )
            events = (Event(COLLISION, "rear-end", "v0"),) if crash and k == steps else ()
            frame = Frame(time=t, step=k, ego=ego, actors=cars, goal_distance=500.0 - 10.0 * t, events=events)
            rec.write_frame(frame)
            if k:
                rec.write_action(t, [0.1], md["driver"])
            if k % 5 == 0:
                rec.write_risk(t, {"f": 0.2 + 0.6 * math.sin(k / 9.0) ** 2, "path": [], "actor_risk": {}})
            for ev in events:
                rec.write_event(t, {"kind": ev.kind, "detail": ev.detail, "actor_id": ev.actor_id})


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--files", type=int, default=1000)
    p.add_argument("--steps", type=int, default=100)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--out", type=Path, default=None, help="folder to generate into (default: a temporary one)")
    args = p.parse_args(argv)
    root = (args.out or Path(tempfile.mkdtemp(prefix="gtr2l-index-bench-"))) / "recordings"
    root.mkdir(parents=True, exist_ok=True)
    t_gen = timed(
        lambda: [
            write_drive(root / f"s{i // 100:02d}" / f"drive-{i:05d}.mcap", i, args.steps) for i in range(args.files)
        ]
    )
    print(
        f"generated {args.files} recordings of {args.steps} steps in {t_gen:.1f} s "
        f"({sum(f.stat().st_size for f in root.rglob('*.mcap')) / 1e6:.1f} MB) under {root}"
    )

    for thread in threading.enumerate():  # the Recorder's hook indexes each file as it closes: let it finish,
        if thread.name == "recordings-index":  # then measure a build from nothing
            thread.join()
    index = RecordingsIndex(root)
    index.path.unlink(missing_ok=True)
    t_build = timed(index.rows)
    rows = index.rows()
    listing = [timed(index.rows) for _ in range(args.rounds)]
    query = [timed(lambda: index.rows(refresh=False)) for _ in range(args.rounds)]
    print(f"build from nothing: {t_build:.2f} s ({len(rows)} rows, {1000 * t_build / len(rows):.1f} ms a file)")
    print(
        f"listing, index up to date: median {statistics.median(listing) * 1000:.0f} ms "
        f"(min {min(listing) * 1000:.0f}, max {max(listing) * 1000:.0f}) over {args.rounds} rounds; "
        f"query alone {statistics.median(query) * 1000:.0f} ms; target < 500 ms: "
        f"{'met' if statistics.median(listing) < 0.5 else 'NOT met'}"
    )

    files = sorted(root.rglob("*.mcap"))
    for i in range(10):
        write_drive(root / "new" / f"added-{i}.mcap", 10_000 + i, args.steps)
        files[2 * i].unlink()
        data = files[2 * i + 1].read_bytes()
        files[2 * i + 1].write_bytes(data[: len(data) // 3])
    t_changed = timed(index.rows)
    after = {r["path"]: r for r in index.rows()}
    fresh_root = root.parent / "fresh" / "recordings"
    shutil.copytree(root, fresh_root, ignore=shutil.ignore_patterns(INDEX_NAME))
    truth = {r["path"]: r for r in RecordingsIndex(fresh_root).rows()}
    keys = ("outcome", "seed", "driver", "participant", "duration", "min_ttc", "peak_f", "complete", "readable")
    same = after.keys() == truth.keys() and all(all(after[k][c] == truth[k][c] for c in keys) for k in after)
    truncated = [after[f.relative_to(root).as_posix()] for f in files[1:20:2]]
    print(
        f"after 10 added, 10 deleted, 10 truncated: listing {t_changed:.2f} s (20 files re-read); {len(after)} rows; "
        f"equal to an index built from nothing: {same}; truncated files now "
        f"{sorted({(r['outcome'], r['complete']) for r in truncated})} (outcome, complete)"
    )
    if args.out is None:
        shutil.rmtree(root.parent, ignore_errors=True)
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
