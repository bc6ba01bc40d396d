"""The recordings library: an SQLite index of every MCAP file under a recordings folder, and `main.py recordings`.

The index is a cache, never the truth: `recordings/index.sqlite` holds one row per `.mcap` file under the
folder (any depth: trial drives live in `recordings/trials/<protocol>/<participant>/`), with the file's size and
modification time, its session metadata and its drive score (app/drive_scoring.py: outcome, min TTC, peak f,
the EpisodeRecord the trial report needs). Every listing first compares the folder with the index by size and
mtime (a stat per file), re-reads files that are new or changed and drops rows of files that are gone, so the
index is correct after files are added, deleted or truncated behind its back; a missing, damaged or
older-schema index file is rebuilt from the MCAP files. When the app finishes a recording, Recorder.close
hands it to `index_in_background`, so the next listing usually has nothing to read.

A file that cannot be read (not MCAP, damaged before its first frame) is listed with outcome "unreadable" and
the reason; every other file is unaffected. Nothing here ever writes to or deletes a recording.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sqlite3
import sys
import threading
from dataclasses import asdict
from pathlib import Path
from typing import Iterable

from gtr2l.errors import UserError

INDEX_NAME = "index.sqlite"
SCHEMA_VERSION = 1
UNREADABLE = "unreadable"
OUTCOMES = ("collision", "goal", "time limit", "unfinished", UNREADABLE)
COLUMNS = (  # name, SQL type; the order of `rows()` dicts and of the CSV export
    ("path", "TEXT PRIMARY KEY"),
    ("size", "INTEGER"),
    ("mtime_ns", "INTEGER"),
    ("readable", "INTEGER"),
    ("problem", "TEXT"),
    ("started_at", "TEXT"),
    ("scenario", "TEXT"),
    ("flow", "TEXT"),
    ("seed", "TEXT"),
    ("driver", "TEXT"),
    ("participant", "TEXT"),
    ("duration", "REAL"),
    ("outcome", "TEXT"),
    ("min_ttc", "REAL"),
    ("peak_f", "REAL"),
    ("reaction_time", "REAL"),
    ("emergency", "TEXT"),
    ("complete", "INTEGER"),
    ("protocol", "TEXT"),
    ("block", "TEXT"),
    ("drive", "INTEGER"),
    ("phase", "TEXT"),
    ("record", "TEXT"),
    ("moments", "TEXT"),
    ("metadata", "TEXT"),
)
NAMES = tuple(name for name, _ in COLUMNS)
HEAVY = ("record", "moments", "metadata")  # JSON columns only the trial report reads (`rows(full=True)`)


def index_root(path: str | Path) -> Path:
    """The recordings folder a file belongs to: the nearest folder above it with an index, else the nearest
    called `recordings`, else its own folder."""
    path = Path(path).resolve()
    parents = list(path.parents)
    for folder in parents:
        if (folder / INDEX_NAME).exists():
            return folder
    return next((folder for folder in parents if folder.name == "recordings"), path.parent)


def summarize(path: Path, root: Path) -> dict:
    """One index row for the file at `path` (read and scored now); an unreadable file gets a row saying why."""
    from app.drive_scoring import score_recording
    from app.replay import load_recording

    st = path.stat()
    row = dict.fromkeys(NAMES)
    row.update(
        path=path.relative_to(root).as_posix(),
        size=st.st_size,
        mtime_ns=st.st_mtime_ns,
        readable=0,
        outcome=UNREADABLE,
        metadata="{}",
    )
    try:
        rec = load_recording(path)
        score = score_recording(rec)
    except UserError as err:
        row["problem"] = str(err)
        return row
    except Exception as err:  # a file the loader accepted but that does not score (damaged frames...)
        row["problem"] = f"{path.name}: {type(err).__name__}: {err}"
        return row
    md = rec.metadata
    row.update(
        readable=1,
        problem=rec.problem,
        started_at=md.get("started_at", ""),
        scenario=md.get("scenario", ""),
        flow=md.get("flow", ""),
        seed=md.get("seed", ""),
        driver=md.get("driver", ""),
        participant=md.get("participant", ""),
        duration=rec.duration,
        outcome=score.outcome,
        min_ttc=None if math.isinf(score.min_ttc) else score.min_ttc,
        peak_f=score.peak_f,
        reaction_time=score.reaction_time,
        emergency=score.emergency,
        complete=int(rec.complete),
        protocol=md.get("trial_protocol", ""),
        block=md.get("trial_block", ""),
        drive=int(md["trial_drive"]) if md.get("trial_drive", "").isdigit() else None,
        phase=md.get("trial_phase", ""),
        record=None if score.record is None else json.dumps(asdict(score.record)),
        moments=json.dumps(score.moments),
        metadata=json.dumps(md),
    )
    return row


class RecordingsIndex:
    """The index of one recordings folder (see the module docstring)."""

    def __init__(self, root: str | Path = "recordings") -> None:
        self.root = Path(root).resolve()
        self.path = self.root / INDEX_NAME
        self._lock = threading.Lock()

    # -- the database file ------------------------------------------------------------------------------
    def _connect(self) -> sqlite3.Connection:
        self.root.mkdir(parents=True, exist_ok=True)
        for attempt in range(3):
            db = None
            try:
                db = sqlite3.connect(self.path, timeout=30.0)
                if db.execute("PRAGMA user_version").fetchone()[0] != SCHEMA_VERSION:
                    db.execute("DROP TABLE IF EXISTS recordings")
                    db.execute(f"CREATE TABLE recordings ({', '.join(f'{n} {t}' for n, t in COLUMNS)})")
                    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
                    db.commit()
                db.execute("SELECT count(*) FROM recordings").fetchone()
                return db
            except sqlite3.DatabaseError:  # not a database / damaged: it is only a cache, rebuild it
                if db is not None:
                    db.close()
                if attempt == 2:
                    raise UserError(f"cannot open or rebuild the recordings index {self.path}; delete it and retry")
                sides = [self.path.with_name(self.path.name + suffix) for suffix in ("-journal", "-wal", "-shm")]
                for stale in (self.path, *sides):
                    stale.unlink(missing_ok=True)  # with its journal: a leftover one would not match a new file
        raise AssertionError("unreachable")

    def files(self) -> dict[str, tuple[int, int]]:
        """(size, mtime_ns) of every .mcap file under the folder, by its path relative to the folder."""
        out: dict[str, tuple[int, int]] = {}
        stack: list[tuple[str | Path, str]] = [(self.root, "")]
        while stack:
            folder, prefix = stack.pop()
            try:
                entries = list(os.scandir(folder))
            except OSError:  # removed meanwhile
                continue
            for e in entries:
                try:
                    if e.is_dir(follow_symlinks=False):
                        stack.append((e.path, f"{prefix}{e.name}/"))
                    elif e.name.endswith(".mcap"):
                        st = e.stat()
                        out[prefix + e.name] = (st.st_size, st.st_mtime_ns)
                except OSError:  # deleted meanwhile
                    pass
        return out

    def refresh(self) -> int:
        """Bring the index up to date with the folder; returns how many files were (re-)read."""
        with self._lock:
            db = self._connect()
            try:
                known = {p: (s, m) for p, s, m in db.execute("SELECT path, size, mtime_ns FROM recordings")}
                on_disk = self.files()
                gone = [p for p in known if p not in on_disk]
                changed = [p for p, stamp in on_disk.items() if known.get(p) != stamp]
                if gone:
                    db.executemany("DELETE FROM recordings WHERE path = ?", [(p,) for p in gone])
                for rel in changed:
                    self._put(db, summarize(self.root / rel, self.root))
                db.commit()
                return len(changed)
            finally:
                db.close()

    def add(self, path: str | Path) -> None:
        """Index one file now (a recording just finished)."""
        path = Path(path).resolve()
        with self._lock:
            db = self._connect()
            try:
                self._put(db, summarize(path, self.root))
                db.commit()
            finally:
                db.close()

    @staticmethod
    def _put(db: sqlite3.Connection, row: dict) -> None:
        db.execute(
            f"INSERT OR REPLACE INTO recordings ({', '.join(NAMES)}) VALUES ({', '.join('?' * len(NAMES))})",
            [row[n] for n in NAMES],
        )

    # -- queries ----------------------------------------------------------------------------------------
    def rows(self, refresh: bool = True, full: bool = False, **where: str | None) -> list[dict]:
        """Index rows, newest first, where each given column equals its value (None / "" = any); `full` adds the
        HEAVY columns (the scored record, key moments, all metadata)."""
        if refresh:
            self.refresh()
        clauses = [(k, v) for k, v in where.items() if v not in (None, "")]
        for k, _ in clauses:
            if k not in NAMES:
                raise ValueError(f"no column {k!r}")
        names = NAMES if full else tuple(n for n in NAMES if n not in HEAVY)
        sql = f"SELECT {', '.join(names)} FROM recordings" + (
            " WHERE " + " AND ".join(f"{k} = ?" for k, _ in clauses) if clauses else ""
        )
        with self._lock:
            db = self._connect()
            try:
                db.row_factory = sqlite3.Row
                found = [
                    dict(r) for r in db.execute(sql + " ORDER BY started_at DESC, path DESC", [v for _, v in clauses])
                ]
            finally:
                db.close()
        return found


def index_in_background(path: str | Path) -> None:
    """Index a finished recording on a daemon thread (Recorder.close calls this); a failure only means the next
    listing reads the file itself."""

    def work() -> None:
        try:
            RecordingsIndex(index_root(path)).add(path)
        except Exception:
            pass

    threading.Thread(target=work, name="recordings-index", daemon=True).start()


# -- main.py recordings -------------------------------------------------------------------------------------
LIST_COLUMNS = (
    ("date", 19),
    ("scenario", 13),
    ("seed", 8),
    ("driver", 17),
    ("participant", 11),
    ("duration", 8),
    ("outcome", 10),
    ("min TTC", 7),
    ("peak f", 6),
)


def _cells(row: dict) -> list[str]:
    date = (row["started_at"] or "")[:19].replace("T", " ")
    num = lambda v, fmt: "-" if v is None else format(v, fmt)  # noqa: E731
    return [
        date,
        row["scenario"] or "-",
        row["seed"] or "-",
        row["driver"] or "-",
        row["participant"] or "-",
        num(row["duration"], ".1f"),
        row["outcome"] or "-",
        num(row["min_ttc"], ".2f"),
        num(row["peak_f"], ".2f"),
    ]


def format_table(rows: Iterable[dict]) -> str:
    head = "  ".join(f"{name:<{w}}" for name, w in LIST_COLUMNS) + "  file"
    lines = [head]
    for row in rows:
        cells = _cells(row)
        line = "  ".join(f"{c:<{w}}" for c, (_, w) in zip(cells, LIST_COLUMNS)) + "  " + row["path"]
        if row["outcome"] == UNREADABLE:
            line += f"  ({row['problem']})"
        lines.append(line)
    return "\n".join(lines)


CSV_FIELDS = (
    "path",
    "started_at",
    "scenario",
    "flow",
    "seed",
    "driver",
    "participant",
    "duration",
    "outcome",
    "min_ttc",
    "peak_f",
    "reaction_time",
    "emergency",
    "protocol",
    "block",
    "drive",
    "phase",
    "complete",
    "problem",
)


def write_csv(rows: Iterable[dict], out) -> None:
    w = csv.writer(out)
    w.writerow(CSV_FIELDS)
    for row in rows:
        w.writerow(["" if row[k] is None else row[k] for k in CSV_FIELDS])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dir", type=Path, default=Path("recordings"), help="recordings folder (default: recordings)")
    parser.add_argument("--participant", default=None, help="only this participant pseudonym")
    parser.add_argument("--scenario", default=None, help="only this scenario (name or gymnasium id)")
    parser.add_argument("--driver", default=None, help="only this driver (keyboard, wheel, agent, idm, ...)")
    parser.add_argument("--outcome", default=None, choices=OUTCOMES, help="only drives with this outcome")
    parser.add_argument("--protocol", default=None, help="only drives of this trial protocol")
    parser.add_argument("--csv", type=Path, default=None, metavar="FILE", help="write the list as CSV ('-' = stdout)")
    parser.add_argument("--rebuild", action="store_true", help="throw the index away and re-read every file")
    parser.add_argument(
        "--web", action="store_true", help="serve the library in the browser: open any recording there and replay it"
    )
    parser.add_argument("--host", default="127.0.0.1", help="--web: address to bind (0.0.0.0 exposes it on purpose)")
    parser.add_argument("--port", type=int, default=8080, help="--web: port (the next free one if taken)")


def run(args: argparse.Namespace) -> int:
    if not args.dir.is_dir():
        raise UserError(f"recordings folder {args.dir} does not exist; record a session first or pass --dir")
    scenario = args.scenario
    if scenario:
        from gtr2l.scenarios.registry import get_spec

        scenario = get_spec(scenario).name
    index = RecordingsIndex(args.dir)
    if args.rebuild:
        index.path.unlink(missing_ok=True)
    where = dict(
        participant=args.participant,
        scenario=scenario,
        driver=args.driver,
        outcome=args.outcome,
        protocol=args.protocol,
    )
    if args.web:
        from app.replay import play_library
        from app.web import WebView

        try:
            view = WebView(host=args.host, port=args.port, title="GTR2L recordings library")
        except OSError as err:
            raise UserError(f"cannot serve the library on {args.host}:{args.port} ({err}); pick another --port")
        print(f"recordings library: open {view.url} - Ctrl+C stops", flush=True)
        try:
            play_library(index, view, where=where)
        finally:
            view.close()
        return 0
    rows = index.rows(**where)
    if args.csv is not None:
        if str(args.csv) == "-":
            write_csv(rows, sys.stdout)
        else:
            with open(args.csv, "w", newline="") as fh:
                write_csv(rows, fh)
            print(f"wrote {len(rows)} recordings to {args.csv}")
        return 0
    print(format_table(rows))
    unreadable = sum(r["outcome"] == UNREADABLE for r in rows)
    print(f"\n{len(rows)} recordings" + (f", {unreadable} unreadable" if unreadable else "") + f" (index {index.path})")
    return 0
