"""`main.py` itself: mistyped commands, `pretrained` as a command, `evaluate`'s checkpoint checks, crash causes."""

from __future__ import annotations

import subprocess
import sys
import types
from pathlib import Path

import pytest

import main
from gtr2l.scenarios.sumo.backend import SumoCrashError

ROOT = Path(__file__).resolve().parent.parent
HIGHWAY = str(ROOT / "gtr2l" / "pretrained" / "highway.pt")  # a shipped GTR2L agent trained on highway


@pytest.mark.parametrize(
    "word, suggestion",
    [("trian", "train"), ("evalute", "evaluate"), ("wbe", "web"), ("scenario", "scenarios"), ("draw-mpa", "draw-map")],
)
def test_a_mistyped_command_names_the_closest_one(capsys, word, suggestion):
    assert main.main([word, "--scenario", "left-turn"]) == 2
    assert capsys.readouterr().err.strip() == f"error: unknown command '{word}' — did you mean '{suggestion}'?"


def test_a_word_like_no_command_lists_them_all(capsys):
    assert main.main(["banana"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: unknown command 'banana'; choose one of:") and "train" in err and "web" in err


def test_typo_distance_counts_a_swap_as_half_an_edit():
    assert main.typo_distance("train", "train") == 0
    assert main.typo_distance("trian", "train") == 0.5  # swapped neighbours
    assert main.typo_distance("trian", "trial") == 1  # one letter changed
    assert main.typo_distance("", "web") == 3


def test_pretrained_is_a_command_and_still_a_module(capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_:
        main.main(["pretrained", "--help"])
    assert exit_.value.code == 0 and "run_dir" in capsys.readouterr().out
    assert main.main(["pretrained", str(tmp_path / "no-such-run")]) == 2
    assert "no-such-run" in capsys.readouterr().err
    done = subprocess.run(
        [sys.executable, "-m", "gtr2l.training.pretrained", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0 and "run_dir" in done.stdout


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ["--method", "sac", "--scenario", "highway", "--checkpoint", HIGHWAY],
            "is a gtr2l checkpoint, not sac; pass --method gtr2l",
        ),
        (
            ["--method", "gtr2l", "--scenario", "left-turn", "--checkpoint", HIGHWAY],
            "was trained on highway, not left-turn; pass --scenario highway",
        ),
        (["--method", "idm", "--scenario", "highway", "--checkpoint", HIGHWAY], "--method idm needs no checkpoint"),
        (
            ["--method", "gtr2l", "--scenario", "highway", "--checkpoint", HIGHWAY, HIGHWAY, "--seeds", "4"],
            "2 checkpoint(s) but 1 run seed(s) in --seeds",
        ),
    ],
)
def test_evaluate_says_when_the_checkpoint_does_not_match(capsys, argv, message):
    assert main.main(["evaluate", "--episodes", "1", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_evaluate_run_seeds_follow_the_checkpoints_unless_given():
    from gtr2l.training.evaluate import run_seeds

    assert run_seeds(None, None) == [0]
    assert run_seeds(None, ["a.pt", "b.pt"]) == [0, 1]
    assert run_seeds([3, 5], ["a.pt", "b.pt"]) == [3, 5]
    assert run_seeds([3, 5], None) == [3, 5]


def test_a_simulator_crash_shows_its_cause(capsys, monkeypatch):
    """SumoCrashError is raised `from` libsumo's error: the cause and where it happened are printed, exit 1."""

    def run(args):
        try:
            raise ConnectionError("connection closed by SUMO")  # stands in for libsumo's FatalTraCIError
        except ConnectionError as err:
            raise SumoCrashError("SUMO failed at t=3.0s of the 'left-turn' episode; call reset()") from err

    module = types.ModuleType("crashing_command")
    module.add_arguments, module.run = lambda parser: None, run
    monkeypatch.setitem(sys.modules, "crashing_command", module)
    monkeypatch.setitem(main.COMMANDS, "crash", ("crashing_command", "a command whose simulator dies"))
    assert main.main(["crash"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "ConnectionError: connection closed by SUMO" in err
    assert err.strip().splitlines()[-1] == "error: SUMO failed at t=3.0s of the 'left-turn' episode; call reset()"


def test_bad_input_stays_one_line(capsys):
    assert main.main(["evaluate", "--scenario", "moon-base"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
