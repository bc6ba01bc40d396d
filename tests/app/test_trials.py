"""Trials: protocol files, pseudonyms, counterbalancing, the runner with synthetic participants end to end (headless),
resuming after SIGKILL, the participant's view, and the report's statistics."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pygame
import pytest

import main
from app.protocol import MEASURED, PRACTICE, check_pseudonym, latin_square, load_protocol, participant_index, plan
from app.recordings_index import RecordingsIndex
from app.replay import load_recording
from app.trial_report import DriveValues, compare, wilcoxon
from app.trials import TrialRunner, TrialScreens, TrialView, run_headless
from gtr2l.errors import UserError
from gtr2l.training.metrics import EpisodeRecord

REPO = Path(__file__).resolve().parents[2]
PED = """
name = "{name}"
title = "test protocol"
[[blocks]]
name = "S5"
scenario = "ped-left-turn"
practice_seeds = [900]
seeds = [10000000, 10000001, 10000002]
{extra}
"""


def _protocol(tmp_path, name="t-ped", extra="", text=PED) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text.format(name=name, extra=extra))
    return path


@pytest.mark.parametrize(
    "bad", ["Jane Doe", "jane doe", "jane.doe@uni-example.org", "Jane.Doe", "Anne-Marie_Smith", "", "x", "P 07"]
)
def test_real_looking_names_and_e_mails_are_rejected(bad):
    with pytest.raises(UserError, match="pseudonym|real name|e-mail"):
        check_pseudonym(bad)


def test_a_rejected_name_exits_2_with_one_clear_line(tmp_path, capsys):
    code = main.main(
        [
            "trial",
            "run",
            str(_protocol(tmp_path)),
            "--participant",
            "Jane Doe",
            "--synthetic",
            "careful",
            "--headless",
            "--recordings",
            str(tmp_path / "rec"),
        ]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2 and "looks like a real name" in err and "P07" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "rec").exists()  # nothing recorded under that name


def test_pseudonyms_and_their_index():
    assert check_pseudonym("P07") == "P07" and participant_index("P07", None) == 7
    assert participant_index("lab-b-12", None) == 12 and participant_index("ZETA", 3) == 3
    with pytest.raises(UserError, match="--index"):
        participant_index("ZETA", None)


@pytest.mark.parametrize("n", [2, 3, 4, 6])
def test_latin_square_puts_every_block_once_in_every_position(n):
    rows = latin_square(n)
    assert all(sorted(r) == list(range(n)) for r in rows)
    assert all(sorted(col) == list(range(n)) for col in zip(*rows))
    if n % 2 == 0:  # Williams: each block follows each other block exactly once
        pairs = [(r[i], r[i + 1]) for r in rows for i in range(n - 1)]
        assert len(set(pairs)) == len(pairs) == n * (n - 1)


def test_the_shipped_protocol_is_the_s5_s6_study_unaided_and_counterbalanced():
    p = load_protocol("s5-s6-study")
    assert [b.scenario for b in p.blocks] == ["ped-left-turn", "highway"]
    assert all(not b.show_overlay and not b.show_shadow and b.practice_seeds for b in p.blocks)
    first, second = plan(p, 1), plan(p, 2)
    assert first[0].block.scenario != second[0].block.scenario  # the order alternates by participant index
    for drives in (first, second):
        phases = [(d.block_position, d.phase) for d in drives]
        assert phases == sorted(phases, key=lambda x: (x[0], x[1] != PRACTICE))  # practice before measured
        assert [d.index for d in drives] == list(range(len(drives)))


@pytest.mark.parametrize(
    "extra, match",
    [
        ('colour = "red"', "unknown key"),
        ('show_overlay = true\ninstructions = "x"\nflow = "9"', "flow"),
    ],
)
def test_bad_protocols_name_the_key_and_the_fix(tmp_path, extra, match):
    with pytest.raises(UserError, match=match):
        load_protocol(_protocol(tmp_path, extra=extra))


def test_bad_protocol_files(tmp_path):
    with pytest.raises(UserError, match="not found"):
        load_protocol(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("name = [")
    with pytest.raises(UserError, match="not valid TOML"):
        load_protocol(tmp_path / "bad.toml")
    with pytest.raises(UserError, match="both a practice and a measured"):
        load_protocol(_protocol(tmp_path, text=PED.replace("[900]", "[10000001]")))
    with pytest.raises(UserError, match="unknown scenario|scenario"):
        load_protocol(_protocol(tmp_path, text=PED.replace('"ped-left-turn"', '"moon-base"')))


def _synthetic(kind):
    from app.synthetic_participants import SyntheticParticipant

    return lambda spec, drive: SyntheticParticipant(spec, kind, seed=drive.seed)


def test_two_synthetic_participants_run_the_protocol_and_the_report_compares_them(tmp_path, capsys):
    proto = load_protocol(_protocol(tmp_path, text=PED.replace(", 10000002]", "]")))
    root = tmp_path / "recordings"
    for participant, kind in (("P01", "careful"), ("P02", "reckless")):
        runner = TrialRunner(proto, participant, participant_index(participant, None), _synthetic(kind), root)
        try:
            assert run_headless(runner, log=lambda s: None) == 3
            assert runner.remaining() == []
        finally:
            runner.close()
    rows = RecordingsIndex(root).rows(protocol="t-ped", full=True)
    assert len(rows) == 6
    for row in rows:
        md = json.loads(row["metadata"])
        assert md["trial_protocol"] == "t-ped" and md["trial_block"] == "S5" and md["participant"] in ("P01", "P02")
        assert md["trial_phase"] in (PRACTICE, MEASURED) and md["trial_drive"].isdigit()
        assert md["trial_overlay"] == md["trial_shadow"] == "hidden"
        assert row["driver"] == f"synthetic-{'careful' if md['participant'] == 'P01' else 'reckless'}"
    practice = [r for r in rows if r["phase"] == PRACTICE]
    assert len(practice) == 2 and all(r["drive"] == 0 for r in practice)

    out = tmp_path / "report"
    assert main.main(["trial", "report", str(root / "trials" / "t-ped"), "--out", str(out), "--agents", "idm"]) == 0
    report = (out / "report.md").read_text()
    assert "| P01 |" in report and "| P02 |" in report and "humans (pooled)" in report and "| idm |" in report
    assert "Wilcoxon" in report and "Welch" in report
    for name in ("fig_8_9.png", "fig_safety.png"):
        assert pygame.image.load(str(out / name)).get_width() > 400
    drives = (out / "drives.csv").read_text().splitlines()
    humans = [d for d in drives[1:] if d.startswith(("P01", "P02"))]
    assert len(humans) == 4  # measured only: practice drives are not scored
    reckless = [d.split(",") for d in humans if d.startswith("P02")]
    careful = [d.split(",") for d in humans if d.startswith("P01")]
    assert sum(int(r[4]) for r in reckless) > sum(int(r[4]) for r in careful)  # collisions
    # the agents' drives are recorded once and reused by the next report
    agent_files = sorted((root / "trials" / "t-ped" / "agents").rglob("*.mcap"))
    assert agent_files
    assert main.main(["trial", "report", "t-ped", "--recordings", str(root), "--out", str(out)]) == 2  # no such file
    assert main.main(["trial", "report", str(root / "trials" / "t-ped"), "--out", str(out), "--agents", "idm"]) == 0
    assert sorted((root / "trials" / "t-ped" / "agents").rglob("*.mcap")) == agent_files
    assert main.main(["trial", "report", str(root / "trials" / "t-ped"), "--agents", "idm,human"]) == 2


def _record(success: bool, speed: float, seed: int) -> EpisodeRecord:
    return EpisodeRecord(seed, success, not success, False, speed, 0.5, 0.0, 0.0, 10, 10.0)


def test_the_statistics_find_a_clearly_worse_driver_and_not_an_equal_one():
    seeds = range(12)
    agent = [DriveValues("idm", "highway", s, _record(True, 20.0, s), 3.0, 1.0, "") for s in seeds]
    bad = [DriveValues("P02", "highway", s, _record(s % 4 == 0, 15.0 + 0.1 * s, s), 0.5, 2.0, "") for s in seeds]
    same = [DriveValues("P01", "highway", s, _record(True, 20.0, s), 3.0, 1.0, "") for s in seeds]
    result = compare(bad + same, agent, {"highway": 25.0})
    worse = {(c.group, c.metric) for c in result if c.verdict == "worse"}
    assert {("P02", "DS"), ("P02", "success"), ("P02", "collision"), ("P02", "min_ttc")} <= worse
    assert not any(c.verdict for c in result if c.group == "P01")
    assert wilcoxon([1, 2, 3], [1, 2, 3]) == (1.0, 0.0)


def test_resume_in_process_keeps_finished_drives_and_redoes_the_interrupted_one(tmp_path):
    proto = load_protocol(_protocol(tmp_path))
    root = tmp_path / "recordings"

    class Crash(Exception):
        pass

    from app.synthetic_participants import SyntheticParticipant

    class CrashingParticipant(SyntheticParticipant):
        def act(self, frame, obs):
            if self.seed == 10000001 and frame.step == 20:
                raise Crash()
            return super().act(frame, obs)

    runner = TrialRunner(proto, "P03", 3, lambda spec, d: CrashingParticipant(spec, "careful", seed=d.seed), root)
    with pytest.raises(Crash):
        run_headless(runner, log=lambda s: None)
    runner.close()
    finished = runner.done()
    assert sorted(finished) == [0, 1]
    kept = {i: hashlib.sha256((root / row["path"]).read_bytes()).hexdigest() for i, row in finished.items()}
    runner = TrialRunner(proto, "P03", 3, _synthetic("careful"), root)
    try:
        assert [d.index for d in runner.remaining()] == [2, 3]
        assert run_headless(runner, log=lambda s: None) == 2
    finally:
        runner.close()
    rows = RecordingsIndex(root).rows(participant="P03")
    assert sorted(r["outcome"] == "unfinished" for r in rows) == [False] * 4 + [True]  # the partial drive is kept
    for i, row in runner.done().items():
        if i in kept:
            assert hashlib.sha256((root / row["path"]).read_bytes()).hexdigest() == kept[i]


HIGHWAY = """
name = "t-kill"
[[blocks]]
scenario = "highway"
seeds = [10000000, 10000001]
"""


def _has_frames(paths) -> bool:
    """Whether one of these (possibly still being written) recordings already holds a readable frame."""
    for path in paths:
        try:
            if load_recording(path).frames:
                return True
        except UserError:
            pass  # not a whole chunk yet
    return False


def test_a_protocol_killed_mid_drive_resumes_with_nothing_finished_lost(tmp_path):
    proto = _protocol(tmp_path, name="t-kill", text=HIGHWAY)
    root = tmp_path / "recordings"
    folder = root / "trials" / "t-kill" / "P04"
    cmd = [
        sys.executable,
        str(REPO / "main.py"),
        "trial",
        "run",
        str(proto),
        "--participant",
        "P04",
        "--synthetic",
        "careful",
        "--headless",
        "--recordings",
        str(root),
    ]
    env = {**os.environ, "SDL_VIDEODRIVER": "offscreen", "SDL_AUDIODRIVER": "dummy"}
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 240
    while not _has_frames(folder.glob("*-d01-*.mcap")) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)  # until the second drive has recorded something (on a busy machine that takes a while)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = sorted(folder.glob("*-d00-*.mcap"))
    assert len(first) == 1
    digest = hashlib.sha256(first[0].read_bytes()).hexdigest()
    rows = {r["drive"]: r for r in RecordingsIndex(root).rows(participant="P04")}
    assert rows[0]["outcome"] in ("goal", "collision", "time limit")
    assert rows[1]["outcome"] == "unfinished"  # killed mid-drive
    assert load_recording(root / rows[1]["path"]).frames  # ... and what it had recorded is readable

    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "resuming: 1 of 2 drives already done" in done.stdout and "2 of 2 drives done" in done.stdout
    assert hashlib.sha256(first[0].read_bytes()).hexdigest() == digest  # the finished drive is untouched
    rows = RecordingsIndex(root).rows(participant="P04")
    assert sorted(r["outcome"] == "unfinished" for r in rows) == [False, False, True]


class _FakeView:
    def __init__(self, items):
        self.items, self.drawn, self.overlay, self.overlay_hint = items, [], True, True

    def handle_events(self):
        return self.items

    def draw(self, prev, frame, alpha, risk, hud):
        self.drawn.append((risk, hud, self.overlay))


def test_the_participant_view_passes_only_driving_and_quitting_and_hides_the_overlay():
    from app import session as cmd

    key = object()
    view = _FakeView([cmd.RESTART, cmd.NEXT_SEED, cmd.DRIVER + "next", cmd.SCENARIO + "2", cmd.PAUSE, key, cmd.QUIT])
    shown = TrialView(view, show_overlay=False)
    assert shown.handle_events() == [key, cmd.QUIT]
    view.overlay = True  # O pressed
    shown.draw(None, None, 1.0, "a risk", {"notice": "agent only briefly trained"})
    risk, hud, overlay = view.drawn[-1]
    assert risk is None and overlay is False and hud["notice"] == "" and view.overlay_hint is False


def test_instruction_screen_draws_and_is_saved(tmp_path):
    from app.desktop import DesktopView

    view = DesktopView((960, 600), window=False)
    screens = TrialScreens(view, auto_advance=0.0, screenshot_dir=tmp_path)
    blank = pygame.image.tostring(view.screen, "RGB")
    assert screens.wait("instructions", "S5: drive 1 of 3", ["Turn left at the junction."])
    assert pygame.image.tostring(view.screen, "RGB") != blank
    assert pygame.image.load(str(tmp_path / "instructions.png")).get_size() == (960, 600)


def test_one_participant_cannot_run_twice_at_once(tmp_path):
    proto = load_protocol(_protocol(tmp_path))
    first = TrialRunner(proto, "P05", 5, _synthetic("careful"), tmp_path / "rec")
    second = TrialRunner(proto, "P05", 5, _synthetic("careful"), tmp_path / "rec")
    first.lock()
    try:
        with pytest.raises(UserError, match="already driving"):
            second.lock()
    finally:
        first.close()
    second.lock()  # free again once the first has stopped
    second.close()


def test_the_browser_screens_wait_for_ready_and_take_the_session_controls_away():
    import threading

    from app.trials import WebTrialScreens
    from app.web import WebView

    view = WebView(port=0)
    try:
        screens = WebTrialScreens(view)
        assert not view.restart.visible and not view.scenario.visible and not view.overlay.visible
        result = []
        waiting = threading.Thread(
            target=lambda: result.append(screens.wait("instructions", "S5: drive 1 of 3", ["Turn left."]))
        )
        waiting.start()
        time.sleep(0.3)
        assert not result and "S5: drive 1 of 3" in screens.text.content and "Turn left." in screens.text.content
        view.post(WebTrialScreens.READY)  # what the Ready button sends
        waiting.join(timeout=10)
        assert result == [True]
    finally:
        view.close()


def test_the_shadow_suggestion_is_only_asked_for_where_the_protocol_shows_it():
    from app.trials import _TrialRisk

    class Monitor:
        def __init__(self):
            self.calls = []

        def submit(self, frame, obs, action, shadow=False):
            self.calls.append(shadow)

        def compute(self, frame, obs, action, shadow=False):
            self.calls.append(shadow)

        def close(self):
            raise AssertionError("one monitor serves every drive: the runner closes it, not a drive's session")

    m = Monitor()
    hidden, shown = _TrialRisk(m, shadow=False), _TrialRisk(m, shadow=True)
    hidden.submit(None, None, None, shadow=True)
    hidden.compute(None, None, None, shadow=True)
    shown.submit(None, None, None, shadow=True)
    hidden.close()
    assert m.calls == [False, False, True]
