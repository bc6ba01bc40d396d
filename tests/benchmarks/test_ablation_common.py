"""benchmarks/ablation_common.py: per-variant pooling of held_out.py episodes by hand, and bad run names."""

from __future__ import annotations

import csv

import numpy as np
import pytest


def write_episodes(path, rows):
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["run", "split", "seed", "success", "collision"])
        w.writeheader()
        for run, split, seed, success in rows:
            w.writerow({"run": run, "split": split, "seed": seed, "success": success, "collision": 1 - success})


@pytest.fixture
def episodes(tmp_path):
    a = tmp_path / "a.csv"
    write_episodes(
        a,
        [("A seed 0", "test", s, v) for s, v in zip(range(4), [1, 1, 0, 0])]
        + [("A seed 0", "validation", 99, 1)]  # validation rows are ignored
        + [("B seed 0", "test", s, v) for s, v in zip(range(4), [0, 1, 0, 0])],
    )
    b = tmp_path / "b.csv"
    write_episodes(b, [("A seed 1", "test", s, v) for s, v in zip(range(4), [1, 1, 1, 0])])
    return a, b


def test_variants_pool_their_seeds_on_the_common_episodes(load_benchmark, episodes, tmp_path):
    mod = load_benchmark("ablation_common")
    a, b = episodes
    variants = {
        "A": [mod.read_outcomes(f"{a}::A seed 0"), mod.read_outcomes(f"{b}::A seed 1")],
        "B": [mod.read_outcomes(f"{a}::B seed 0")],
    }
    rows = mod.summarize(variants, np.random.default_rng(0))
    assert rows[0]["seed_sr"] == [0.5, 0.75] and rows[0]["sr"] == pytest.approx(0.625)
    assert rows[0]["cr"] == pytest.approx(0.375)
    assert rows[1]["sr"] == pytest.approx(0.25)
    # per episode, A's seeds averaged: 1, 1, 0.5, 0; B: 0, 1, 0, 0 -> differences -1, 0, -0.5, 0
    d, lo, hi = rows[1]["diff"]
    assert d == pytest.approx(-0.375) and -1.0 <= lo <= d <= hi <= 0.0
    lo, hi = rows[0]["sr_ci"]
    assert 0.0 <= lo <= 0.625 <= hi <= 1.0
    argv = ["--out", str(tmp_path / "o"), "--variant", "A", f"{a}::A seed 0", f"{b}::A seed 1"]
    assert mod.main(argv + ["--variant", "B", f"{a}::B seed 0"]) == 0
    text = (tmp_path / "o" / "table.md").read_text()
    assert "| A | 2 | 0.500, 0.750 | 0.625" in text and "| B | 1 | 0.250 |" in text
    assert (tmp_path / "o" / "ablation.png").stat().st_size > 0


@pytest.mark.parametrize(
    "source, message",
    [
        ("{a}::nobody", "no test rows labelled 'nobody'"),
        ("{a}", "EPISODES_CSV::ROW_LABEL"),
        ("{a}.missing::A seed 0", "No such file"),
    ],
)
def test_a_bad_run_name_is_one_message_and_exit_2(load_benchmark, episodes, tmp_path, capsys, source, message):
    mod = load_benchmark("ablation_common")
    a, _ = episodes
    assert mod.main(["--out", str(tmp_path / "o"), "--variant", "A", source.format(a=a)]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
