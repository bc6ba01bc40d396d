"""`main.py risk-quality`: bad input is one clear line and exit code 2."""

from pathlib import Path

import pytest

from main import main

PRETRAINED = Path(__file__).resolve().parents[1] / "gtr2l" / "pretrained"


def test_missing_checkpoint_is_exit_2(tmp_path, capsys):
    assert main(["risk-quality", "--checkpoint", str(tmp_path / "none.pt"), "--out", str(tmp_path)]) == 2
    assert "none.pt" in capsys.readouterr().err


def test_shield_alone_needs_a_calibrated_checkpoint(tmp_path, capsys):
    args = [
        "risk-quality",
        "--checkpoint",
        str(PRETRAINED / "crossing.pt"),  # a shipped agent that carries no calibration
        "--drivers",
        "--shield-episodes",
        "2",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 2
    assert "carries no risk calibration" in capsys.readouterr().err


def test_unknown_world_model_override_is_exit_2(tmp_path, capsys):
    args = [
        "risk-quality",
        "--checkpoint",
        str(PRETRAINED / "highway.pt"),
        "--set",
        "no_such_field=1",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 2
    assert "no_such_field" in capsys.readouterr().err


def test_unknown_warning_reading_is_exit_2(tmp_path, capsys):
    args = [
        "risk-quality",
        "--checkpoint",
        str(PRETRAINED / "highway.pt"),
        "--warning-reading",
        "max_h4",
        "--out",
        str(tmp_path),
    ]
    assert main(args) == 2
    assert "--warning-reading" in capsys.readouterr().err


def test_report_from_pooled_logs_and_the_written_checkpoint(tmp_path):
    """Two saved runs pooled with --from-logs: calibration on their validation episodes, the warning reading and
    its calibration written into the checkpoint (loads with weights_only; the overlay reads 3 fixed steps)."""
    import numpy as np
    import torch

    from gtr2l.agents import load_agent
    from gtr2l.training import risk_metrics as M
    from gtr2l.training.risk_quality import save_logs

    rng = np.random.default_rng(0)

    def episode(seed, crash):
        t = np.arange(0.0, 20.0, 0.5)
        c = rng.uniform(0, 0.05, (3, len(t)))
        if crash:
            c[:, -4:] = 0.6
        scores = {
            "m_star": np.full(len(t), 2.0),
            **{f"c{k + 1}": c[k] for k in range(3)},
            **{f"f{k + 1}": c[k] for k in range(3)},
            "f_one_step": c[0],
            "inv_ttc": c[0],
            **{k: np.zeros(len(t)) for k in ("kappa", "sigma_hat", "aleatoric", "epistemic")},
            "nearest_m": np.full(len(t), 10.0),
        }
        return M.EpisodeLog(seed, "idm", t, scores, 20.2 if crash else None, 20.2 if crash else 20.0)

    for run in ("a", "b"):
        save_logs(
            tmp_path / f"{run}.npz",
            [episode(i, i % 3 == 0) for i in range(9)],
            [episode(100 + i, i % 3 == 0) for i in range(6)],
        )
    out = tmp_path / "report"
    args = [
        "risk-quality",
        "--checkpoint",
        str(PRETRAINED / "highway.pt"),
        "--from-logs",
        str(tmp_path / "a.npz"),
        str(tmp_path / "b.npz"),
        "--warning-reading",
        "path_h3",
        "--bootstrap",
        "0",
        "--out",
        str(out),
        "--write-checkpoint",
        str(tmp_path / "cal.pt"),
    ]
    assert main(args) == 0
    assert (out / "tradeoff.md").is_file() and "| all | warning |" in (out / "table.md").read_text()
    raw = torch.load(tmp_path / "cal.pt", weights_only=True)
    assert raw["extra"]["risk_calibration"]["reading"] == "path_h3"
    agent = load_agent(tmp_path / "cal.pt")
    assert agent.world_model.config.warning_steps == 3 and agent.config.warning_rollout == "hold"
    # the shield scores the calibrated risk, so it acts at the calibrated alarm threshold
    assert agent.config.shield_threshold == pytest.approx(agent.risk_calibration.threshold)
    grid = np.linspace(0, 1, 11)
    assert np.all(np.diff(agent.calibrated(grid)) >= 0)
