"""A shipped agent is judged by its held-out evaluation against issue 15's target, in the app and the README."""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

from gtr2l.scenarios import get_spec
from gtr2l.training.pretrained import shipped_evaluation, target_shortfall

ROOT = Path(__file__).resolve().parents[2]


def test_target_shortfall_by_hand():
    s1, s5 = get_spec("left-turn"), get_spec("ped-left-turn")
    assert target_shortfall(s1, {"SR": 0.96, "CR": 0.02}) == ""
    assert target_shortfall(s1, {"SR": 0.95, "CR": 0.03}) == ""  # the bounds themselves meet it
    assert target_shortfall(s1, {"SR": 0.84, "CR": 0.10}) == "SR 0.84 < 0.95, CR 0.10 > 0.03"
    assert target_shortfall(s5, {"SR": 0.91, "CR": 0.09}) == ""  # S4-S6 have no CR bound
    assert target_shortfall(s5, {"SR": 0.65, "CR": 0.35}) == "SR 0.65 < 0.9"


def _shipped_copy(tmp_path: Path, sr: float, cr: float) -> Path:
    """The shipped S1 checkpoint beside a json whose agent row has these held-out SR / CR."""
    ckpt = tmp_path / "left-turn.pt"
    shutil.copy(ROOT / "gtr2l" / "pretrained" / "left-turn.pt", ckpt)
    info = json.loads((ROOT / "gtr2l" / "pretrained" / "left-turn.json").read_text())
    first = next(iter(info["evaluation"]["metrics"]))
    info["evaluation"]["metrics"][first]["mean"].update(SR=sr, CR=cr)
    ckpt.with_suffix(".json").write_text(json.dumps(info))
    return ckpt


def test_the_app_notice_follows_the_target(tmp_path, monkeypatch):
    from app import session_setup

    # the version the copied checkpoint was trained on, so that the notice is about the target, not the version
    spec = replace(get_spec("left-turn"), version=1)
    setup = session_setup.AppSetup(argparse.Namespace(checkpoint=None), "left-turn")
    driver = SimpleNamespace(name="agent", human=False)
    for sr, cr, expected in ((0.84, 0.10, "below its target (SR 0.84 < 0.95, CR 0.10 > 0.03"), (0.97, 0.0, "")):
        ckpt = _shipped_copy(tmp_path, sr, cr)
        monkeypatch.setattr(setup, "checkpoint", lambda spec, ckpt=ckpt: ckpt)
        notice = setup.notice(spec, driver)
        assert (expected in notice) if expected else notice == ""
    assert shipped_evaluation(tmp_path / "missing.pt") is None
