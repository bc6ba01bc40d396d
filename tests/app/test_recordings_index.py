"""The recordings library: the SQLite index follows the folder (added, deleted, truncated, corrupt files), the
recorder's hook, `main.py recordings` filters and CSV, and the drive scoring it stores."""

from __future__ import annotations

import csv
import io
import math
import os
import shutil

from polling import wait_until
from recording_helpers import write_session

import main
from app.drive_scoring import frame_ttc, key_moments, reaction_time
from app.recordings_index import INDEX_NAME, RecordingsIndex, index_root
from gtr2l.scenarios.frame import EgoState, Frame, RoadUser


def _folder(tmp_path, n=3):
    """n recordings; returns once the recorder's background indexing of them has finished (tests change the files)."""
    import threading

    root = tmp_path / "recordings"
    for i in range(n):
        write_session(root / f"drive-{i}.mcap", metadata={"seed": str(i), "participant": f"P0{i}"}, background=False)
    for thread in threading.enumerate():
        if thread.name == "recordings-index":
            thread.join()
    return root


def test_listing_follows_added_deleted_and_truncated_files(tmp_path):
    root = _folder(tmp_path)
    index = RecordingsIndex(root)
    rows = index.rows()
    assert sorted(r["path"] for r in rows) == ["drive-0.mcap", "drive-1.mcap", "drive-2.mcap"]
    assert all(r["outcome"] == "collision" and r["scenario"] == "left-turn" for r in rows)  # the helper's step-30 crash
    assert (root / INDEX_NAME).is_file() and index.refresh() == 0  # nothing to re-read

    write_session(root / "sub" / "drive-3.mcap", metadata={"seed": "3"}, background=False)
    (root / "drive-0.mcap").unlink()
    data = (root / "drive-1.mcap").read_bytes()
    (root / "drive-1.mcap").write_bytes(data[: len(data) // 2])
    rows = {r["path"]: r for r in index.rows()}
    assert sorted(rows) == ["drive-1.mcap", "drive-2.mcap", "sub/drive-3.mcap"]
    assert rows["drive-1.mcap"]["complete"] == 0 or rows["drive-1.mcap"]["outcome"] == "unreadable"
    assert rows["drive-2.mcap"]["complete"] == 1 and rows["sub/drive-3.mcap"]["seed"] == "3"


def test_a_corrupt_recording_is_listed_as_unreadable_and_the_others_are_unaffected(tmp_path, capsys):
    root = _folder(tmp_path, n=2)
    (root / "broken.mcap").write_bytes(b"this is not an mcap file at all")
    assert main.main(["recordings", "--dir", str(root)]) == 0
    out = capsys.readouterr().out
    broken = next(line for line in out.splitlines() if "broken.mcap" in line)
    assert "unreadable" in broken and "not an MCAP recording" in broken
    assert sum("collision" in line for line in out.splitlines()) == 2
    assert "3 recordings, 1 unreadable" in out


def test_a_damaged_or_missing_index_file_is_rebuilt_from_the_recordings(tmp_path):
    root = _folder(tmp_path, n=2)
    RecordingsIndex(root).rows()
    (root / INDEX_NAME).write_bytes(b"garbage" * 100)
    assert len(RecordingsIndex(root).rows()) == 2
    (root / INDEX_NAME).unlink()
    assert len(RecordingsIndex(root).rows()) == 2


def test_filters_and_csv_export(tmp_path, capsys):
    root = _folder(tmp_path)
    assert main.main(["recordings", "--dir", str(root), "--participant", "P01", "--csv", "-"]) == 0
    rows = list(csv.DictReader(io.StringIO(capsys.readouterr().out)))
    assert [r["participant"] for r in rows] == ["P01"] and rows[0]["outcome"] == "collision"
    assert main.main(["recordings", "--dir", str(root), "--outcome", "goal"]) == 0
    assert "0 recordings" in capsys.readouterr().out
    assert main.main(["recordings", "--dir", str(root), "--scenario", "no-such-scenario"]) == 2
    assert main.main(["recordings", "--dir", str(tmp_path / "nowhere")]) == 2


def test_the_recorder_indexes_a_recording_when_it_is_finished(tmp_path):
    root = tmp_path / "recordings"
    RecordingsIndex(root).rows()  # the folder has an index: new recordings go into it
    path = root / "new.mcap"
    write_session(path, background=False)
    assert index_root(path) == root.resolve()
    index = RecordingsIndex(root)
    wait_until(lambda: any(r["path"] == "new.mcap" for r in index.rows(refresh=False)), timeout=20)


def test_index_rows_survive_a_moved_folder(tmp_path):
    root = _folder(tmp_path, n=1)
    RecordingsIndex(root).rows()
    moved = tmp_path / "elsewhere" / "recordings"
    shutil.move(str(root), str(moved))
    assert [r["path"] for r in RecordingsIndex(moved).rows()] == ["drive-0.mcap"]


def _frame(actors, speed=10.0):
    return Frame(time=0.0, step=0, ego=EgoState(x=0.0, y=0.0, speed=speed, accel=0.0, heading=0.0), actors=actors)


def test_ttc_is_box_to_box_under_constant_velocity():
    car = lambda x, y, v, hd=0.0: RoadUser("a", "vehicle", x, y, v, hd, 4.5, 1.8)  # noqa: E731
    assert math.isclose(frame_ttc(_frame((car(24.5, 0.0, 0.0),))), 2.0)  # 20 m bumper gap closing at 10 m/s
    assert math.isclose(frame_ttc(_frame((car(-30.0, 0.0, 20.0),), speed=10.0)), 2.55)  # from behind, 25.5 m at 10
    assert frame_ttc(_frame((car(10.0, 3.5, 0.0),))) == math.inf  # a car standing in the next lane: no conflict
    assert frame_ttc(_frame((car(2.0, 0.5, 0.0),))) == 0.0  # overlapping: a collision
    assert math.isclose(frame_ttc(_frame((car(34.5, 0.0, 10.0, math.pi),))), 1.5)  # head-on: 30 m at 20 m/s
    ped = RoadUser("p", "pedestrian", 50.0, -6.0, 1.5, math.pi / 2, 0.5, 0.5)  # walks into the ego's path
    assert math.isclose(frame_ttc(_frame((ped,))), 4.75, abs_tol=1e-6)  # x overlap from 4.75 s, y from 3.23 s
    assert frame_ttc(_frame(())) == math.inf


def test_reaction_time_and_moments():
    actions = [(t / 10, {"action": [0.3 if t < 25 else -0.6]}) for t in range(40)]
    assert math.isclose(reaction_time(2.0, actions), 0.5)
    assert reaction_time(5.0, actions) is None
    moments = key_moments(
        [0.0, 0.1, 0.2, 0.3],
        [3.0, 1.2, 1.0, 2.0],
        [(0.3, {"kind": "collision"})],
        [(0.0, {"f": 0.2}), (0.5, {"f": 0.8}), (1.0, {"f": 0.3})],
    )
    assert moments == [(0.1, "near_miss"), (0.3, "collision"), (0.5, "risk_peak")]


def test_mtime_change_alone_re_reads_a_file(tmp_path):
    root = _folder(tmp_path, n=1)
    index = RecordingsIndex(root)
    index.rows()
    os.utime(root / "drive-0.mcap", ns=(1, 1))
    assert index.refresh() == 1


def test_replay_jumps_between_key_moments(tmp_path):
    from app.replay import MOMENT_LEAD, NEXT_MOMENT, PREVIOUS_MOMENT, ReplayPlayer, load_recording

    path = tmp_path / "r.mcap"
    write_session(path, n_steps=60, background=False)
    player = ReplayPlayer(load_recording(path))
    moments = player.moments
    assert (3.0, "collision") in moments
    visited = []
    while (m := player.jump(+1)) is not None:
        visited.append(m)
        assert abs(player.t - (m[0] - MOMENT_LEAD)) < 1e-9 or player.t == player.rec.start
    assert visited == [m for m in moments if m[0] - MOMENT_LEAD > player.rec.start + 1e-3]
    player.seek(player.rec.end)
    player.handle(PREVIOUS_MOMENT)
    assert player.moment == moments[-1]
    player.seek(1.5)
    player.handle(NEXT_MOMENT)
    assert player.moment == (3.0, "collision") and "collision at 3.0 s" in player.hud()["notice"]


def test_the_browser_library_lists_recordings_and_opens_one(tmp_path):
    import threading

    from app.replay import play_library
    from app.web import OPEN, WebView

    root = _folder(tmp_path, n=2)
    (root / "broken.mcap").write_bytes(b"not mcap")
    view = WebView(port=0)
    index = RecordingsIndex(root)
    opened, stop = [], threading.Event()
    worker = threading.Thread(
        target=play_library,
        args=(index, view),
        kwargs={"stop": stop, "on_frame": lambda p: opened.append(p.rec.path.name)},
    )
    try:
        worker.start()
        wait_until(
            lambda: getattr(view, "library_pick", None) is not None and len(view.library_pick.options) == 3, timeout=20
        )
        assert "unreadable" in view.library_table.content
        view.post(OPEN + "broken.mcap")
        wait_until(lambda: "cannot open" in view.library_note.content, timeout=20)
        view.post(OPEN + "drive-1.mcap")
        wait_until(lambda: "drive-1.mcap" in opened, timeout=20)
        assert view.road_map is not None and "playing" in view.library_note.content
    finally:
        stop.set()
        worker.join(timeout=30)
        view.close()


def test_a_real_browser_shows_the_library_and_opens_a_recording_from_it(tmp_path):
    import threading

    import pytest
    from headless_chromium import Chromium, chromium_path

    if chromium_path() is None:
        pytest.skip("Debian chromium is not installed (apt-get install -y chromium; .ci/run does)")
    from app.replay import play_library
    from app.web import WebView

    root = _folder(tmp_path, n=2)
    (root / "broken.mcap").write_bytes(b"not mcap")
    view = WebView(port=0)
    opened, stop = [], threading.Event()
    worker = threading.Thread(
        target=play_library,
        args=(RecordingsIndex(root), view),
        kwargs={"stop": stop, "on_frame": lambda p: opened.append(p.rec.path.name)},
    )
    worker.start()
    browser = Chromium(view.url)
    try:
        assert browser.wait_for(lambda: "unreadable" in browser.text() and "P01" in browser.text(), timeout=40)
        clicked = browser.evaluate(
            "(() => { const b = [...document.querySelectorAll('button')].find(b => b.innerText.trim() === 'Open');"
            " if (b) b.click(); return !!b; })()"
        )
        assert clicked
        wait_until(lambda: bool(opened), timeout=30)  # the recording picked in the menu plays in the page
        assert browser.wait_for(lambda: "playing" in browser.text(), timeout=20)
    finally:
        browser.close()
        stop.set()
        worker.join(timeout=30)
        view.close()


def test_a_recorded_drive_scores_exactly_as_the_agents_evaluation_of_that_seed(tmp_path):
    """The human baseline's metric code is the agents': a Session's recording scores to evaluate.run_episode's record."""
    from app.drive_scoring import score_recording
    from app.recorder import Recorder, recording_path
    from app.replay import load_recording
    from app.session import Session
    from drivers import make_driver
    from gtr2l.scenarios import make_env
    from gtr2l.scenarios.registry import get_spec
    from gtr2l.training.evaluate import make_policy, run_episode

    spec, seed = get_spec("ped-left-turn"), 10000003

    def factory(spec, flow, seed, driver, road_map):
        return Recorder(
            recording_path(spec.name, driver, seed, tmp_path),
            road_map,
            {"scenario": spec.name, "seed": str(seed), "driver": driver},
            background=False,
        )

    session = Session(spec, None, seed, make_driver("idm", spec), (), factory)
    try:
        while not session.done:
            session.step()
    finally:
        session.close()
    score = score_recording(load_recording(session.recording_paths[0]))
    env = make_env(spec.name)
    try:
        expected = run_episode(env, make_policy("idm", env, None, shield=False), seed)
    finally:
        env.close()
    assert score.record == expected and score.outcome == session.episode.outcome
