"""Recordings open in Foxglove: the foxglove.SceneUpdate / foxglove.FrameTransform channels of an MCAP file
written by app/recorder/, read back with the `mcap` reader and decoded with the schemas stored in the file.

Checked: every message validates against its channel's JSON schema (jsonschema), carries the fields Foxglove's
published schemas require, entity ids stay the same from frame to frame (a road user is one entity for as
long as it is present; one that leaves is deleted by id and comes back under the same id), and the poses are
the Frames' poses.
"""

from __future__ import annotations

import json
import math
from collections import defaultdict

import pytest
from jsonschema import Draft202012Validator
from mcap.reader import make_reader
from recording_helpers import FOXGLOVE_REQUIRED as REQUIRED
from recording_helpers import write_session

FOXGLOVE_TOPICS = {
    "/scene": "foxglove.SceneUpdate",
    "/scene/map": "foxglove.SceneUpdate",
    "/scene/risk": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransform",
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("fox") / "session.mcap"
    frames = write_session(path, n_steps=40)
    decoded: dict[str, list[tuple[int, dict]]] = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        validators = {}
        for schema, channel, message in reader.iter_messages(topics=list(FOXGLOVE_TOPICS)):
            assert schema.name == FOXGLOVE_TOPICS[channel.topic]
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            if schema.id not in validators:
                body = json.loads(schema.data)
                Draft202012Validator.check_schema(body)
                validators[schema.id] = Draft202012Validator(body)
            data = json.loads(message.data)
            validators[schema.id].validate(data)  # raises with the offending field
            decoded[channel.topic].append((message.log_time, data))
    return frames, decoded


def _has(obj: dict, kind: str) -> None:
    missing = [k for k in REQUIRED[kind] if k not in obj]
    assert not missing, f"{kind} lacks {missing}"


def test_messages_carry_foxglove_required_fields(recording):
    frames, decoded = recording
    assert len(decoded["/scene"]) == len(frames) and len(decoded["/tf"]) == len(frames)
    assert len(decoded["/scene/map"]) == 1 and decoded["/scene/risk"]
    for topic in ("/scene", "/scene/map", "/scene/risk"):
        for _, update in decoded[topic]:
            _has(update, "foxglove.SceneUpdate")
            for deletion in update["deletions"]:
                _has(deletion, "foxglove.SceneEntityDeletion")
            for entity in update["entities"]:
                _has(entity, "foxglove.SceneEntity")
                for cube in entity["cubes"]:
                    _has(cube, "foxglove.CubePrimitive")
    for _, tf in decoded["/tf"]:
        _has(tf, "foxglove.FrameTransform")
        assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("map", "ego")


def test_entity_ids_are_stable_and_leavers_are_deleted_by_id(recording):
    frames, decoded = recording
    scenes = decoded["/scene"]
    shown_before: set[str] = set()
    for frame, (log_time, update) in zip(frames, scenes):
        assert log_time == round(frame.time * 1e9)
        ids = [e["id"] for e in update["entities"]]
        assert len(ids) == len(set(ids))
        expected = {"ego"} | {f"actor/{a.id}" for a in frame.actors} | {f"light/{lt.id}" for lt in frame.lights}
        assert set(ids) == expected  # the same id for the same road user in every frame
        assert {d["id"] for d in update["deletions"]} == shown_before - expected
        assert all(d["type"] == 0 for d in update["deletions"])  # MATCHING_ID
        shown_before = expected
    # veh1 leaves at step 10 and returns at step 20 under the same id
    assert any(d["id"] == "actor/veh1" for d in scenes[10][1]["deletions"])
    assert "actor/veh1" in {e["id"] for e in scenes[20][1]["entities"]}


def test_poses_match_the_frames(recording):
    frames, decoded = recording
    for frame, (_, update), (_, tf) in zip(frames, decoded["/scene"], decoded["/tf"]):
        entities = {e["id"]: e for e in update["entities"]}
        users = [("ego", frame.ego)] + [(f"actor/{a.id}", a) for a in frame.actors]
        for eid, user in users:
            (cube,) = entities[eid]["cubes"]
            p, q = cube["pose"]["position"], cube["pose"]["orientation"]
            assert p["x"] == pytest.approx(user.x, abs=1e-3) and p["y"] == pytest.approx(user.y, abs=1e-3)
            assert p["z"] == pytest.approx(cube["size"]["z"] / 2)  # standing on the ground
            assert (q["x"], q["y"]) == (0.0, 0.0)
            assert q["z"] == pytest.approx(math.sin(user.heading / 2), abs=1e-5)
            assert q["w"] == pytest.approx(math.cos(user.heading / 2), abs=1e-5)
            assert (cube["size"]["x"], cube["size"]["y"]) == pytest.approx((user.length, user.width))
        t, r = tf["translation"], tf["rotation"]
        assert (t["x"], t["y"]) == pytest.approx((frame.ego.x, frame.ego.y))
        assert r["z"] == pytest.approx(math.sin(frame.ego.heading / 2)) and r["w"] == pytest.approx(
            math.cos(frame.ego.heading / 2)
        )
        for lt in frame.lights:
            (ball,) = entities[f"light/{lt.id}"]["spheres"]
            assert (ball["pose"]["position"]["x"], ball["pose"]["position"]["y"]) == pytest.approx((lt.x, lt.y))
