"""`main.py risk-quality`: bad input is one clear line and exit code 2."""
from pathlib import Path

from main import main

PRETRAINED = Path(__file__).resolve().parents[1] / "gtr2l" / "pretrained"


def test_missing_checkpoint_is_exit_2(tmp_path, capsys):
    assert main(["risk-quality", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)]) == 2
    assert "none.pt" in capsys.readouterr().err


def test_shield_alone_needs_a_calibrated_checkpoint(tmp_path, capsys):
    args = ["risk-quality", "--checkpoint", str(PRETRAINED / "highway.pt"), "--drivers", "--shield-episodes", "2",
            "--out", str(tmp_path)]
    assert main(args) == 2
    assert "carries no risk calibration" in capsys.readouterr().err


def test_unknown_world_model_override_is_exit_2(tmp_path, capsys):
    args = ["risk-quality", "--checkpoint", str(PRETRAINED / "highway.pt"), "--set", "no_such_field=1",
            "--out", str(tmp_path)]
    assert main(args) == 2
    assert "no_such_field" in capsys.readouterr().err
