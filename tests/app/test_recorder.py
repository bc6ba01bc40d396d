"""Recorder: round trip of every channel, the Foxglove channels' JSON, metadata, and crash safety (SIGKILL)."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from recording_helpers import FOXGLOVE_REQUIRED, ROAD_MAP, make_frame, write_session

import gtr2l
from app.recorder import Recorder, checkpoint_sha256, recording_path
from app.recorder.schemas import CHANNELS
from app.replay import load_recording
from gtr2l.errors import UserError

REPO = Path(__file__).resolve().parents[2]


def test_round_trip_frames_and_channels(tmp_path):
    path = tmp_path / "s.mcap"
    frames = write_session(path, n_steps=40)
    rec = load_recording(path)
    assert rec.complete and not rec.problem
    assert list(rec.frames) == frames  # frames back equal to the Frames written (inf goal included)
    assert rec.times == pytest.approx([f.time for f in frames])  # simulation time is log time
    assert rec.road_map == ROAD_MAP
    assert len(rec.risks) == 8 and rec.risks[0][1]["actor_risk"] == {"veh0": 0.6}
    assert [a["action"] for _, a in rec.actions][:2] == [[pytest.approx(0.49)], [pytest.approx(0.48)]]
    assert rec.inputs[0][1]["raw"] == {"keys": ["up"], "pedal": 0.5}
    assert [(t, e["kind"], e["actor_id"]) for t, e in rec.events] == [(pytest.approx(3.0), "collision", "veh0")]
    assert rec.duration == pytest.approx(4.0)
    md = rec.metadata
    assert md["scenario"] == "left-turn" and md["seed"] == "7" and md["participant"] == "P-017"
    assert md["software_version"] == gtr2l.__version__ and md["driver"] == "keyboard"


def test_file_is_a_standard_mcap_with_summary(tmp_path):
    path = tmp_path / "s.mcap"
    write_session(path, n_steps=20)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == set(CHANNELS)
        schemas = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert {"foxglove.SceneUpdate", "foxglove.FrameTransform", "foxglove.Log"} <= schemas
        assert all(c.message_encoding == "json" for c in summary.channels.values())
        assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
        assert summary.statistics.message_count > 0
        metadata = list(reader.iter_metadata())
        assert [m.name for m in metadata] == ["session"]


def _messages(path, topic):
    with open(path, "rb") as fh:
        return [(m.log_time, json.loads(m.data)) for _, _, m in make_reader(fh).iter_messages(topics=[topic])]


def test_foxglove_messages_decode_with_expected_fields(tmp_path):
    path = tmp_path / "s.mcap"
    frames = write_session(path, n_steps=40)
    scenes = _messages(path, "/scene")
    assert len(scenes) == len(frames)
    log_time, first = scenes[0]
    assert log_time == 0 and set(first) == {"deletions", "entities"}
    ids = [e["id"] for e in first["entities"]]
    assert ids == ["ego", "actor/veh0", "actor/veh1", "actor/veh2", "light/tl0"]
    for e in first["entities"]:
        assert set(e) >= set(FOXGLOVE_REQUIRED["foxglove.SceneEntity"])
        assert e["frame_id"] == "map"
    ego = first["entities"][0]["cubes"][0]
    assert ego["pose"]["position"]["x"] == pytest.approx(frames[0].ego.x)
    assert ego["size"] == {"x": 4.5, "y": 1.8, "z": 1.5}
    # stable ids: veh1 leaves at step 10 (a deletion by id), comes back at step 20 under the same id
    assert scenes[10][1]["deletions"] == [{"timestamp": {"sec": 1, "nsec": 0}, "type": 0, "id": "actor/veh1"}]
    assert "actor/veh1" not in [e["id"] for e in scenes[15][1]["entities"]]
    assert "actor/veh1" in [e["id"] for e in scenes[20][1]["entities"]]
    # risk colours a road user once the risk names it (veh0 risk 0.6 -> redder than the default grey)
    c_before = scenes[0][1]["entities"][1]["cubes"][0]["color"]
    c_after = scenes[2][1]["entities"][1]["cubes"][0]["color"]
    assert c_after["r"] > c_before["r"] and c_after["g"] < c_before["g"]
    tf = _messages(path, "/tf")[5][1]
    assert tf["parent_frame_id"] == "map" and tf["child_frame_id"] == "ego"
    assert tf["translation"]["x"] == pytest.approx(frames[5].ego.x) and set(tf["rotation"]) == {"x", "y", "z", "w"}
    assert tf["timestamp"] == {"sec": 0, "nsec": 500_000_000}
    logs = _messages(path, "/log")
    assert len(logs) == 1 and logs[0][1]["level"] == 4 and "collision" in logs[0][1]["message"]
    assert set(logs[0][1]) == {"timestamp", "level", "message", "name", "file", "line"}
    road = _messages(path, "/scene/map")
    assert len(road) == 1 and {e["id"] for e in road[0][1]["entities"]} >= {"map/lanes/driving", "map/route"}
    path_line = _messages(path, "/scene/risk")[0][1]["entities"][0]["lines"][0]
    assert len(path_line["points"]) == 6 and path_line["thickness"] > 0


def test_fast_scene_text_matches_the_dict_route():
    from app import foxglove

    frame = make_frame(3)
    fast = json.loads(foxglove.SceneWriter().frame_scene(frame.to_dict(), frame.time))
    a = frame.actors[0]
    slow = foxglove.entity(
        frame.time,
        "actor/veh0",
        {"kind": "vehicle"},
        cubes=[foxglove.box(a.x, a.y, a.heading, a.length, a.width, foxglove.VEHICLE_HEIGHT, foxglove.VEHICLE_COLOR)],
    )
    got = fast["entities"][1]
    assert got.keys() == slow.keys()
    assert got["cubes"][0]["size"] == slow["cubes"][0]["size"] and got["timestamp"] == slow["timestamp"]
    for k in ("x", "y", "z"):
        assert got["cubes"][0]["pose"]["position"][k] == pytest.approx(
            slow["cubes"][0]["pose"]["position"][k], abs=1e-3
        )
    for k in ("x", "y", "z", "w"):
        assert got["cubes"][0]["pose"]["orientation"][k] == pytest.approx(
            slow["cubes"][0]["pose"]["orientation"][k], abs=1e-5
        )


def test_metadata_checkpoint_hash_and_paths(tmp_path):
    ckpt = tmp_path / "agent.pt"
    ckpt.write_bytes(b"weights")
    assert checkpoint_sha256(ckpt) == hashlib.sha256(b"weights").hexdigest()
    rec = Recorder(tmp_path / "m.mcap", ROAD_MAP, {"scenario": "highway", "seed": 3, "checkpoint": str(ckpt)})
    rec.write_frame(make_frame(0))
    rec.close()
    assert load_recording(tmp_path / "m.mcap").metadata["checkpoint_sha256"] == hashlib.sha256(b"weights").hexdigest()
    p = recording_path("left-turn", "agent", 4, root=tmp_path)
    assert p.parent == tmp_path and p.name.endswith("-left-turn-agent-4.mcap")
    p.write_bytes(b"")
    assert recording_path("left-turn", "agent", 4, root=tmp_path) != p  # never overwrites


def test_restarted_episode_keeps_log_time_increasing(tmp_path):
    path = tmp_path / "two.mcap"
    rec = Recorder(path, ROAD_MAP, {})
    for k in range(10):
        rec.write_frame(make_frame(k))
    for k in range(5):  # the session restarted into the same file: simulation time starts again at 0
        rec.write_frame(make_frame(k))
    rec.close()
    loaded = load_recording(path)
    assert len(loaded.frames) == 15 and loaded.times == sorted(loaded.times)
    assert [f.time for f in loaded.frames][10] == 0.0
    assert [e["kind"] for _, e in loaded.events] == ["episode_start"]


CHILD = textwrap.dedent("""
    import sys, time
    sys.path[:0] = [{repo!r}, {tests!r}]
    from app.recorder import Recorder
    from recording_helpers import ROAD_MAP, make_frame
    rec = Recorder({path!r}, ROAD_MAP, {{"scenario": "left-turn", "seed": 1}}, background={background})
    k = 0
    while True:  # 40 simulation steps per wall second, never closed
        rec.write_frame(make_frame(k))
        rec.write_action(k * 0.1, [0.1], "agent")
        print(k, repr(time.time()), flush=True)
        k += 1
        time.sleep(0.025)
""")


@pytest.mark.parametrize(
    "background, kill_group",
    [(True, False), (True, True), (False, False)],
    ids=["app-killed", "app-and-recorder-killed", "in-process-recorder"],
)
def test_sigkill_mid_session_leaves_a_readable_recording(tmp_path, background, kill_group):
    """kill -9 after ~1.8 s of recording: every frame handed over more than 1 s before the kill reads back."""
    path = tmp_path / "killed.mcap"
    code = CHILD.format(repo=str(REPO), tests=str(REPO / "tests" / "app"), path=str(path), background=background)
    proc = subprocess.Popen(
        [sys.executable, "-c", code],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONHASHSEED": "0"},
    )
    written = []  # (step, wall time it was handed to the recorder)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            k, t = line.split()
            written.append((int(k), float(t)))
            if written[-1][1] - written[0][1] >= 1.8:
                break
        killed_at = time.time()
        if kill_group:
            os.killpg(proc.pid, signal.SIGKILL)  # the recording process dies too
        else:
            os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert len(written) > 20, "the child did not get going"
    deadline = time.time() + 10
    while True:  # a surviving recording process finishes the file on its own, give it a moment
        rec = load_recording(path)
        if kill_group or not background or rec.complete or time.time() > deadline:
            break
        time.sleep(0.2)
    if background and not kill_group:
        assert rec.complete  # the recording process saw the app die and finished the file
    kept = len(rec.frames)
    assert kept > 0 and list(rec.frames) == [make_frame(k) for k in range(kept)]  # intact, in order
    lost = [t for k, t in written if k >= kept]
    lost_span = killed_at - min(lost) if lost else 0.0
    assert lost_span <= 1.0 + 0.2, f"lost the last {lost_span:.2f} s of the recording"


@pytest.mark.parametrize("background", [True, False])
def test_unwritable_path_is_a_user_error(tmp_path, background):
    target = tmp_path / "taken.mcap"
    target.mkdir()  # a folder where the file should go
    with pytest.raises(UserError, match="cannot record to .*taken.mcap"):
        Recorder(target, ROAD_MAP, {}, background=background)


def test_a_dead_recording_process_is_replaced(tmp_path):
    from app.recorder import process

    write_session(tmp_path / "a.mcap", n_steps=3)
    old = process.service()
    old.proc.kill()
    old.proc.wait()
    frames = write_session(tmp_path / "b.mcap", n_steps=3)  # a fresh process takes over
    assert process.service() is not old
    assert list(load_recording(tmp_path / "b.mcap").frames) == frames


@pytest.mark.parametrize("background", [True, False])
def test_a_risk_object_records_as_its_dict(tmp_path, background):
    """The session hands the Risk itself (encoded later, at the hand-over): the file holds Risk.to_dict()."""
    from recording_helpers import risk_dict

    from app.risk_monitor import Risk

    risk = Risk.from_dict(risk_dict(0.5))
    rec = Recorder(tmp_path / "r.mcap", ROAD_MAP, {}, background=background)
    rec.write_frame(make_frame(0))
    rec.write_risk(0.5, risk)
    rec.write_risk(0.7, risk)  # another time than the Risk's own: recorded at 0.7, the Risk left as it was
    rec.write_frame(make_frame(1))
    rec.close()
    got = [r for _, r in load_recording(tmp_path / "r.mcap").risks]
    assert got == [risk.to_dict(), {**risk.to_dict(), "time": 0.7}] and risk.time == 0.5


CHILD_IDLE = textwrap.dedent("""
    import sys, time
    sys.path[:0] = [{repo!r}, {tests!r}]
    from app.recorder import Recorder
    from recording_helpers import ROAD_MAP, make_frame
    rec = Recorder({path!r}, ROAD_MAP, {{"scenario": "left-turn", "seed": 1}})
    for k in range(5):  # fewer messages than a batch, well within the hand-over interval
        rec.write_frame(make_frame(k))
    rec.idle()  # the real-time loop's spare time: encoded now, not yet due for a hand-over
    time.sleep(0.15)
    rec.idle()  # due now (SEND_INTERVAL passed): handed over without another write
    print("handed over", flush=True)
    time.sleep(60)
""")


def test_idle_hands_pending_frames_over(tmp_path):
    """Frames queued by the steps reach the recording process at the loop's next idle(): an app killed right
    after loses none of them."""
    path = tmp_path / "idle.mcap"
    code = CHILD_IDLE.format(repo=str(REPO), tests=str(REPO / "tests" / "app"), path=str(path))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "handed over"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    deadline = time.time() + 10
    while True:  # the recording process finishes the file once it sees the app gone
        try:
            rec = load_recording(path)
            if rec.complete or time.time() > deadline:
                break
        except UserError:  # not written that far yet
            if time.time() > deadline:
                raise
        time.sleep(0.1)
    assert rec.complete and list(rec.frames) == [make_frame(k) for k in range(5)]
