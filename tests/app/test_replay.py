"""Replay: loading (complete, truncated, bad files), the player's play/pause/seek/speed, and `main.py replay`."""

import pytest
from recording_helpers import write_session

import main
from app import session as cmd
from app.replay import SPEEDS, ReplayPlayer, load_recording
from gtr2l.errors import UserError


@pytest.fixture
def recording(tmp_path):
    path = tmp_path / "s.mcap"
    frames = write_session(path, n_steps=60, chunk_size=2048)  # many small chunks
    return path, frames


def test_bad_files_exit_2_with_one_clear_line(tmp_path, capsys):
    text = tmp_path / "notes.mcap"
    text.write_text("these are my notes, not a recording\n")
    cases = {text: "is not an MCAP recording", tmp_path / "missing.mcap": "not found", tmp_path: "is not a file"}
    for path, words in cases.items():
        assert main.main(["replay", str(path), "--info"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and words in err and "\n" not in err


def test_file_cut_before_its_first_frame_is_a_user_error(recording, tmp_path, capsys):
    path, _ = recording
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:40])
    with pytest.raises(UserError, match="damaged before its first frame"):
        load_recording(cut)
    assert main.main(["replay", str(cut)]) == 2
    assert "damaged" in capsys.readouterr().err


def test_truncated_file_replays_up_to_its_last_complete_chunk(tmp_path, capsys):
    path = tmp_path / "unclosed.mcap"
    frames = write_session(path, n_steps=60, chunk_size=2048, close=False, background=False)  # a crash: no summary
    data = path.read_bytes()
    for fraction in (0.3, 0.55, 0.8):
        cut = tmp_path / f"cut{fraction}.mcap"
        cut.write_bytes(data[: int(len(data) * fraction)])
        rec = load_recording(cut)
        assert rec.truncated and 0 < len(rec.frames) < len(frames)
        assert list(rec.frames) == frames[: len(rec.frames)]
    assert main.main(["replay", str(cut), "--info"]) == 0
    out = capsys.readouterr()
    assert "truncated" in out.err and f"{len(rec.frames)} frames" in out.out


def test_corrupt_middle_keeps_what_came_before(recording, tmp_path):
    path, frames = recording
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + 64] = b"\x00" * 64
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    rec = load_recording(bad)
    assert rec.truncated and rec.problem
    assert list(rec.frames) == frames[: len(rec.frames)]


def test_player_play_pause_seek_speed(recording):
    path, frames = recording
    player = ReplayPlayer(load_recording(path))
    assert player.playing and player.t == 0.0 and player.speed == 1.0
    player.advance(1.25)
    prev, frame, alpha, risk = player.view_state()
    assert (prev, frame) == (frames[12], frames[13]) and alpha == pytest.approx(0.5)
    assert risk.time == pytest.approx(1.0) and risk.actor_risk == {"veh0": 0.6}  # recorded risk, as a Risk
    player.handle(cmd.PAUSE)
    player.advance(10.0)
    assert player.t == pytest.approx(1.25)  # paused: the clock stands
    player.handle("seek:5")
    assert player.t == pytest.approx(6.0) and player.view_state()[1] == frames[-1]  # clamped to the end
    player.handle("seek:-5")
    player.handle("seek-to-fraction:0.5")
    assert player.t == pytest.approx(3.0)
    for _ in range(10):
        player.handle("speed:up")
    assert player.speed == SPEEDS[-1] == 8.0
    for _ in range(10):
        player.handle("speed:down")
    assert player.speed == 0.25
    player.handle(cmd.PAUSE)
    player.advance(2.0)
    assert player.t == pytest.approx(3.5)  # x0.25
    player.handle("speed:up"), player.handle("speed:up"), player.handle("speed:up"), player.handle("speed:up")
    player.advance(10.0)
    assert player.t == pytest.approx(6.0) and not player.playing  # stops at the end
    player.handle(cmd.PAUSE)
    assert player.playing and player.t == 0.0  # play again from the start
    player.handle(cmd.QUIT)
    assert player.quit


def test_hud_reports_the_recorded_state(recording):
    path, frames = recording
    player = ReplayPlayer(load_recording(path))
    player.seek(3.05)
    hud = player.hud()
    assert hud["mode"] == "replay" and hud["scenario"] == "left-turn" and hud["paper_index"] == 1
    assert hud["seed"] == 7 and hud["driver"] == "keyboard" and hud["time"] == pytest.approx(3.0)
    assert hud["outcome"] == "collision" and hud["cost"] == 1.0
    assert hud["event_marks"] == [(pytest.approx(3.0), "collision")]
    assert [t for t, _ in hud["risk_history"]] == pytest.approx([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])
    tl = hud["timeline"]
    assert tl["time"] == pytest.approx(3.05) and tl["duration"] == pytest.approx(6.0) and tl["events"]
    assert hud["action"] == [pytest.approx(0.5 - 0.01 * 30)]
    player.seek(0.0)
    assert player.hud()["outcome"] == "" and player.risk() is not None


def test_replay_draws_through_the_desktop_view(recording, tmp_path, capsys):
    path, _ = recording
    png = tmp_path / "replay.png"
    assert main.main(["replay", str(path), "--start", "2.0", "--screenshot", str(png), "--size", "640x360"]) == 0
    assert png.stat().st_size > 1000
    import pygame

    assert pygame.image.load(str(png)).get_size() == (640, 360)


def test_replay_loop_with_scripted_view(recording):
    from app.replay import play

    path, frames = recording

    class View:
        replay = False

        def __init__(self):
            self.script = [["speed:up", "speed:up", "speed:up"], [], [], ["seek-to-fraction:0.9"], [], [cmd.QUIT]]
            self.drawn = []

        def set_map(self, road_map, spec):
            self.road_map = road_map

        def handle_events(self):
            return self.script.pop(0) if self.script else [cmd.QUIT]

        def draw(self, prev, frame, alpha, risk, hud):
            self.drawn.append((frame, hud["timeline"]["time"]))

        def close(self):
            pass

    view = View()
    play(ReplayPlayer(load_recording(path)), view, fps=1000.0)
    assert view.replay and len(view.drawn) == 5
    assert view.drawn[-1][1] >= 0.9 * 6.0 - 1e-6
