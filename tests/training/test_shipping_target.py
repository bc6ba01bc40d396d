"""A shipped agent is judged by its held-out evaluation against issue 15's target, in the app and the README."""

from __future__ import annotations

import argparse
import json
import shutil
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import torch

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


def test_training_budget_names_the_command_that_trained_the_run(tmp_path):
    from gtr2l.training.pretrained import training_budget

    cfg = {
        "method": "gtr2l",
        "scenario": "left-turn",
        "flow": "1",
        "episodes": 20,
        "seed": 3,
        "overrides": {"tau": 0.9},
    }
    plain = tmp_path / "runs" / "gtr2l-left-turn" / "seed-3-x"
    grid = tmp_path / "runs" / "experiments" / "g" / "left-turn-flow1" / "gtr2l" / "seed-3"
    for run_dir, extra in ((plain, {}), (grid, {"command": "main.py experiment g.toml", "experiment": {}})):
        run_dir.mkdir(parents=True)
        (run_dir / "config.json").write_text(json.dumps({**cfg, **extra}))
        (run_dir / "progress.csv").write_text("episode,steps,wall_s,TNC\n10,300,12.5,2\n20,610,25.0,3\n")
    assert training_budget(plain)["command"] == (
        "python main.py train --method gtr2l --scenario left-turn --flow 1 --episodes 20 --seed 3 --set tau=0.9"
    )
    budget = training_budget(grid)
    assert budget["command"] == "python main.py experiment g.toml --only 'left-turn-flow1/gtr2l/seed-3'"
    assert (budget["episodes"], budget["env_steps"], budget["training_collisions_TNC"]) == (20, 610, 3)


def test_a_calibration_of_the_shipped_agent_is_shipped_and_recorded(tmp_path, monkeypatch, capsys):
    import numpy as np
    import pytest
    import torch

    from gtr2l.agents import load_agent
    from gtr2l.errors import UserError
    from gtr2l.models.calibration import RiskCalibration
    from gtr2l.training import pretrained

    shipped = tmp_path / "pretrained"
    shipped.mkdir()
    shutil.copy(ROOT / "gtr2l" / "pretrained" / "left-turn.pt", shipped / "left-turn.pt")
    info = json.loads((ROOT / "gtr2l" / "pretrained" / "left-turn.json").read_text())
    info["evaluation"]["episodes"] = 2  # re-evaluated on the json's own (first two) seeds: quick
    (shipped / "left-turn.json").write_text(json.dumps(info))
    monkeypatch.setattr(pretrained, "PRETRAINED_DIR", shipped)

    agent = load_agent(shipped / "left-turn.pt")
    agent.risk_calibration = RiskCalibration(np.array([0.0, 1.0]), np.array([0.0, 0.5]), 0.3, reading="path_h4")
    agent.config.shield_threshold = 0.3
    agent.save(tmp_path / "calibrated.pt")
    assert pretrained.main(["--calibrated", str(tmp_path / "calibrated.pt"), "--calibration-command", "rq ..."]) == 0

    raw = torch.load(shipped / "left-turn.pt", weights_only=True)
    assert raw["extra"]["risk_calibration"]["threshold"] == 0.3 and raw["config"]["shield_threshold"] == 0.3
    got = json.loads((shipped / "left-turn.json").read_text())
    assert got["risk_calibration"]["reading"] == "path_h4" and got["risk_calibration"]["command"] == "rq ..."
    assert got["evaluation"]["metrics"]["gtr2l (shield)"]["episodes"] == 2
    assert got["evaluation"]["metrics"]["idm"] == info["evaluation"]["metrics"]["idm"]  # comparison rows stay
    readme = (shipped / "README.md").read_text()
    assert "risk calibrated (path_h4" in readme and "risk calibration: `rq ...`" in readme

    # another agent's networks, or no calibration at all: one clear message, exit code 2, nothing shipped
    with torch.no_grad():
        next(agent.actor.parameters()).add_(1.0)
    agent.save(tmp_path / "other.pt")
    agent.risk_calibration = None
    agent.save(tmp_path / "plain.pt")
    before = (shipped / "left-turn.pt").read_bytes()
    assert pretrained.main(["--calibrated", str(tmp_path / "other.pt")]) == 2
    assert "does not hold the networks of the shipped left-turn.pt" in capsys.readouterr().err
    assert pretrained.main(["--calibrated", str(tmp_path / "plain.pt")]) == 2
    assert "carries no risk calibration" in capsys.readouterr().err
    assert (shipped / "left-turn.pt").read_bytes() == before
    with pytest.raises(UserError, match="give one of"):
        pretrained.run(
            argparse.Namespace(
                run_dir=Path("x"),
                calibrated=Path("y"),
                reevaluate=None,
                calibration_command="",
                episodes=1,
                compare=[],
                note="",
            )
        )


def test_a_resaved_agent_keeps_the_scenario_version_it_was_trained_on(tmp_path, monkeypatch):
    import numpy as np
    import torch

    from gtr2l.agents import load_agent
    from gtr2l.models.calibration import RiskCalibration
    from gtr2l.training import pretrained

    shipped = tmp_path / "pretrained"
    shipped.mkdir()
    raw = torch.load(ROOT / "gtr2l" / "pretrained" / "left-turn.pt", weights_only=True)
    raw["scenario_version"] = 1  # as if trained before the scenario's current version
    torch.save(raw, shipped / "left-turn.pt")
    info = json.loads((ROOT / "gtr2l" / "pretrained" / "left-turn.json").read_text())
    (shipped / "left-turn.json").write_text(json.dumps(info))
    monkeypatch.setattr(pretrained, "PRETRAINED_DIR", shipped)

    agent = load_agent(shipped / "left-turn.pt")
    assert agent.scenario_version == 1 != get_spec("left-turn").version
    agent.risk_calibration = RiskCalibration(np.array([0.0, 1.0]), np.array([0.0, 0.5]), 0.3, reading="path_h4")
    agent.save(tmp_path / "calibrated.pt")
    assert torch.load(tmp_path / "calibrated.pt", weights_only=True)["scenario_version"] == 1
    assert pretrained.main(["--calibrated", str(tmp_path / "calibrated.pt")]) == 0
    assert torch.load(shipped / "left-turn.pt", weights_only=True)["scenario_version"] == 1
    got = json.loads((shipped / "left-turn.json").read_text())
    # measured on version 1 beside version-1 comparison rows: not re-run on today's version, and it says so
    assert got["evaluation"]["metrics"] == info["evaluation"]["metrics"]
    assert got["risk_calibration"]["rows_reevaluated"] is False
    assert "its rows were measured before the calibration" in (shipped / "README.md").read_text()


def test_reevaluate_measures_an_old_agent_on_the_scenario_as_it_is_now(tmp_path, monkeypatch):
    from app import session_setup
    from gtr2l.training import pretrained

    shipped = tmp_path / "pretrained"
    shipped.mkdir()
    # the shipped S2 agent, relabelled as trained on version 1 (today's is trained on the current version)
    state = torch.load(ROOT / "gtr2l" / "pretrained" / "crossing.pt", map_location="cpu", weights_only=True)
    torch.save({**state, "scenario_version": 1}, shipped / "crossing.pt")
    info = json.loads((ROOT / "gtr2l" / "pretrained" / "crossing.json").read_text())
    row = info["evaluation"]["metrics"]["gtr2l (shield)"]
    # the json as written when the agent was shipped: measured on its own version 1, beside a SAC row
    info["evaluation"] = {
        "episodes": 40,
        "episode_seeds": "evaluate.episode_seeds(0, 40)",
        "metrics": {"gtr2l (shield)": row, "gtr2l (no shield)": row, "idm": row, "sac (same budget)": row},
    }
    info["note"] = "one seed; evaluated on 40 episodes"
    (shipped / "crossing.json").write_text(json.dumps(info))
    monkeypatch.setattr(pretrained, "PRETRAINED_DIR", shipped)
    spec = get_spec("crossing")
    setup = session_setup.AppSetup(argparse.Namespace(checkpoint=None), "crossing")
    monkeypatch.setattr(setup, "checkpoint", lambda spec: shipped / "crossing.pt")
    driver = SimpleNamespace(name="agent", human=False)
    assert "trained on an earlier version" in setup.notice(spec, driver)

    assert pretrained.main(["--reevaluate", "crossing", "--episodes", "2"]) == 0
    got = json.loads((shipped / "crossing.json").read_text())["evaluation"]
    assert got["scenario_version"] == spec.version and got["episodes"] == 2
    note = json.loads((shipped / "crossing.json").read_text())["note"]
    assert "evaluated on 40 episodes" not in note and f"re-evaluated on 2 episodes of version {spec.version}" in note
    assert set(got["metrics"]) == {"gtr2l (shield)", "gtr2l (no shield)", "idm", "reference"}
    # SAC's checkpoint is not kept: its row stays, with the version and size it was measured on
    assert (
        got["earlier"]["version 1, 40 episodes"]["sac (same budget)"]
        == info["evaluation"]["metrics"]["sac (same budget)"]
    )
    readme = (shipped / "README.md").read_text()
    assert f"| crossing | 1 / {spec.version} / {spec.version} |" in readme
    assert "sac (same budget) (version 1, 40 episodes, not re-measured)" in readme
    # measured on today's version, the agent is judged by its target, not by the version it was trained on
    notice = setup.notice(spec, driver)
    assert "earlier version" not in notice
    assert notice == "" or "below its target" in notice
