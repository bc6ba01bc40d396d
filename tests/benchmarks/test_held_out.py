"""benchmarks/held_out.py: its paired statistics by hand, and a run folder that is not a finished run."""

from __future__ import annotations

import numpy as np
import pytest


def test_paired_difference_and_rate_by_hand(load_benchmark):
    mod = load_benchmark("held_out")
    rng = np.random.default_rng(0)
    a, b = np.array([1, 1, 0, 1]), np.array([1, 0, 0, 0])
    d, lo, hi = mod.paired_difference(a, b, 500, rng)
    assert d == pytest.approx(0.5)  # (0 + 1 + 0 + 1) / 4
    assert lo <= d <= hi and lo >= 0.0 and hi <= 1.0  # every paired difference is 0 or 1
    assert mod.rate_ci(np.ones(5), 100, rng) == (1.0, 1.0, 1.0)


def test_a_folder_that_is_not_a_finished_run_is_exit_2(load_benchmark, tmp_path, capsys):
    mod = load_benchmark("held_out")
    assert mod.main(["--scenario", "left-turn", "--runs", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "is not a finished run" in capsys.readouterr().err


def test_a_missing_or_broken_checkpoint_is_exit_2(load_benchmark, tmp_path, capsys, monkeypatch):
    mod = load_benchmark("held_out")
    missing = tmp_path / "none.pt"
    assert mod.main(["--scenario", "left-turn", "--checkpoints", str(missing), "--out", str(tmp_path / "o")]) == 2
    assert "none.pt: no such checkpoint file" in capsys.readouterr().err
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    monkeypatch.setattr(
        "sys.argv", ["held_out.py", "--scenario", "left-turn", "--checkpoints", str(junk), "--out", "x"]
    )
    assert mod.cli() == 2
    assert "junk.pt" in capsys.readouterr().err
