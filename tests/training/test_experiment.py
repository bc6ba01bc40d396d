"""`main.py experiment` and `main.py report`: the smoke grid runs through Ray and its report has every table;
a rerun skips finished runs and resumes an interrupted one; a run that raises is reported and the others go on;
bad grid files exit 2; `train --episodes 1` exits 0. One local Ray session serves the whole module."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import main
from gtr2l.training.experiment import RESULT_NAME, load_grid, start_ray
from gtr2l.training.report import hierarchical_ci, iqm

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "experiments" / "smoke.toml"


@pytest.fixture(scope="module")
def ray_session():
    import ray

    start_ray(workers=2, address=None)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def smoke(ray_session, tmp_path_factory) -> Path:
    """The smoke grid, run once through Ray into a temporary folder."""
    out = tmp_path_factory.mktemp("experiments")
    assert main.main(["experiment", str(SMOKE), "--out", str(out), "--no-progress"]) == 0
    return out / "smoke"


def status(exp_dir: Path) -> dict[str, dict[str, str]]:
    return {row["run"]: row for row in csv.DictReader((exp_dir / "status.csv").open())}


def test_smoke_grid_runs_through_ray_and_its_report_has_every_table(smoke):
    grid = load_grid(SMOKE)
    assert len(grid.runs) == 4
    for run in grid.runs:
        d = smoke / run.rel_dir
        result = json.loads((d / RESULT_NAME).read_text())
        assert result["train"]["episodes"] == 3 and result["test"]["episodes"] == 2
        seeds = json.loads((d / "config.json").read_text())["experiment"]["episode_seeds"]
        ranges = [range(a, b + 1) for a, b in seeds.values()]
        assert all(not set(x) & set(y) for i, x in enumerate(ranges) for y in ranges[i + 1 :])  # disjoint
        assert (d / "progress.csv").read_text().count("\n") == 2  # header + the one (short) window
    assert {r["status"] for r in status(smoke).values()} == {"done"}
    pids = {(smoke / r.rel_dir / "run.log").read_text().split(" pid ")[1].split()[0] for r in grid.runs}
    assert len(pids) == 4  # every run in its own worker process (libsumo: one simulation per process)

    assert main.main(["report", str(smoke)]) == 0
    text = (smoke / "report" / "report.md").read_text()
    for heading in (
        "## Table II — training",
        "## Table III — held-out test seeds",
        "## Statistics (test seeds)",
        "## Model selection",
        "## Training curves (Fig. 6)",
        "**All configs**",
    ):
        assert heading in text, heading
    assert "| GTR2L | DS |" in text and "|  | TNC |" in text and "| S3 two-signals flow 1 | IDM |" in text
    assert "SR: GTR2L − method" in text  # the test of GTR2L against IDM
    assert (smoke / "report" / "curves-two-signals-flow1.png").stat().st_size > 10_000
    rows = list(csv.DictReader((smoke / "report" / "table3.csv").open()))
    assert {r["method"] for r in rows} == {"GTR2L", "IDM"} and all(r["seeds"] == "2" for r in rows)


def test_rerun_skips_finished_runs_and_resumes_an_interrupted_one(smoke):
    interrupted = smoke / "two-signals-flow1" / "gtr2l" / "seed-1"
    (interrupted / RESULT_NAME).unlink()  # as if stopped after training, before its evaluation was written
    finished = {p: p.stat().st_mtime_ns for p in smoke.glob(f"*/*/*/{RESULT_NAME}")}
    assert len(finished) == 3
    assert main.main(["experiment", str(smoke / "grid.toml"), "--out", str(smoke.parent), "--no-progress"]) == 0
    assert {p: p.stat().st_mtime_ns for p in finished} == finished  # not run again
    states = {k: v["status"] for k, v in status(smoke).items()}
    assert states.pop("two-signals-flow1/gtr2l/seed-1") == "done" and set(states.values()) == {"skipped"}
    assert "resuming from latest.pt (3 episodes logged)" in (interrupted / "run.log").read_text()
    assert (interrupted / RESULT_NAME).is_file()
    assert (interrupted / "progress.csv").read_text().count("\n") == 2  # training was not repeated


def test_a_run_that_raises_is_reported_and_the_grid_goes_on(ray_session, tmp_path, capsys):
    grid = tmp_path / "fails.toml"
    grid.write_text(
        'name = "fails"\nseeds = [0, 1]\nepisodes = 1\nvalidation_episodes = 1\ntest_episodes = 1\n'
        '[[group]]\nmethods = ["sac"]\nscenarios = ["two-signals"]\nset = { hidden_sizes = [16] }\n'
    )
    broken = tmp_path / "out" / "fails" / "two-signals-flow1" / "sac" / "seed-0"
    broken.mkdir(parents=True)
    (broken / "config.json").write_text(
        json.dumps(
            {
                "method": "sac",
                "scenario": "two-signals",
                "flow": "1",
                "episodes": 1,
                "seed": 0,
                "overrides": {"hidden_sizes": [16]},
            }
        )
    )
    (broken / "latest.pt").write_bytes(b"not a checkpoint")  # a run whose checkpoint was damaged
    assert main.main(["experiment", str(grid), "--out", str(tmp_path / "out"), "--no-progress"]) == 1
    out = capsys.readouterr().out
    assert "failed two-signals-flow1/sac/seed-0" in out and str(broken / "run.log") in out
    assert "Traceback" in (broken / "run.log").read_text()
    rows = status(tmp_path / "out" / "fails")
    assert rows["two-signals-flow1/sac/seed-0"]["status"] == "failed" and rows["two-signals-flow1/sac/seed-0"]["error"]
    assert rows["two-signals-flow1/sac/seed-1"]["status"] == "done"
    assert main.main(["report", str(tmp_path / "out" / "fails")]) == 0
    report = (tmp_path / "out" / "fails" / "report" / "report.md").read_text()
    assert "1 of 2 runs finished" in report and "- two-signals-flow1/sac/seed-0: " in report
    sac_ds = next(line for line in report.splitlines() if line.startswith("| SAC | DS |"))
    assert sac_ds.endswith(" (n=1) |")  # one seed: no std in the summary column, not a misleading (0.00)


@pytest.mark.parametrize(
    "body, message",
    [
        (None, "not found"),
        ("name = [", "is not valid TOML"),
        ('name = "x"\n[[group]]\nmethods = ["ppo"]\nscenarios = ["crossing"]\n', "unknown method 'ppo'"),
        ('name = "x"\n[[group]]\nmethods = ["sac"]\nscenarios = ["moon"]\n', "unknown scenario 'moon'"),
        (
            'name = "x"\n[[group]]\nmethods = ["sac"]\nscenarios = ["crossing"]\nflows = ["mixed"]\n',
            "unknown flow 'mixed'",
        ),
        ('name = "x"\n[[group]]\nmethods = ["sac"]\nscenarios = ["crossing"]\nset = { nope = 1 }\n', "bad `set`"),
        ('name = "x"\n[[group]]\nmethods = ["sac"]\nscenarios = ["crossing"]\nseeds = [100]\n', "`seeds`"),
        (
            'name = "x"\nbudget = 3\n[[group]]\nmethods = ["sac"]\nscenarios = ["crossing"]\n',
            "unknown key(s) ['budget']",
        ),
        ('name = "x"\n', "no [[group]]"),
    ],
)
def test_bad_grid_files_exit_2_with_one_clear_line(tmp_path, capsys, body, message):
    path = tmp_path / "grid.toml"
    if body is not None:
        path.write_text(body)
    assert main.main(["experiment", str(path), "--out", str(tmp_path / "out"), "--list"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


def test_shipped_grids_load_with_the_papers_cells():
    grids = {p.stem: load_grid(p) for p in (ROOT / "experiments").glob("*.toml")}
    assert {"paper-sumo", "ablation", "safety-critical", "smoke"} <= set(grids)
    paper = grids["paper-sumo"].runs
    cells = {(r.scenario, r.flow) for r in paper if r.method == "gtr2l"}
    assert len(cells) == 7 and all(len({r.seed for r in paper if r.method == m}) == 3 for m in ("gtr2l", "sac", "idm"))
    assert {r.episodes for r in paper if r.scenario == "composite"} == {2000}
    others = {(r.scenario, r.flow) for r in paper if r.method in ("sac-lag", "smbpo", "fni-rl")}
    assert others == {("left-turn", "1"), ("two-signals", "2"), ("composite", "mixed")}
    ablation = grids["ablation"].runs
    assert {r.variant for r in ablation} == {"Full", "w/o AH", "w/o GR", "w/o A/G", "w/o RC"}
    assert {r.seed for r in ablation} == {0, 1}
    assert next(r for r in ablation if r.variant == "w/o A/G").overrides == {
        "adaptive_horizon": False,
        "game_reasoning": False,
    }
    assert {r.scenario for r in grids["safety-critical"].runs} == {"ped-left-turn", "highway"}
    s1 = grids["ablation-s1"].runs
    assert {r.variant for r in s1} >= {"Full", "w/o RC", "Full (hinge)", "w/o RC (hinge)"}
    hinge = next(r for r in s1 if r.variant == "w/o RC (hinge)")
    assert hinge.overrides == {"constraint": "hinge", "risk_budget": 0.0003, "reachability": False}


def test_statistics_helpers():
    rng = np.random.default_rng(1)
    assert hierarchical_ci([np.ones(5), np.ones(5)], rng) == (1.0, 1.0)
    lo, hi = hierarchical_ci([np.array([0, 1, 1, 0, 1.0]), np.array([1, 1, 0, 1, 1.0])], rng)
    assert 0.0 <= lo < 0.7 < hi <= 1.0
    assert iqm(np.array([0.0, 1, 2, 3, 100])) == pytest.approx(2.0)  # the outliers are trimmed


def test_train_one_episode_exits_0_with_its_plot(tmp_path):
    assert (
        main.main(
            [
                "train",
                "--method",
                "sac",
                "--scenario",
                "two-signals",
                "--episodes",
                "1",
                "--no-progress",
                "--runs-dir",
                str(tmp_path),
                "--set",
                "hidden_sizes=[16]",
            ]
        )
        == 0
    )
    run_dir = next(tmp_path.glob("sac-two-signals/seed-0-*"))
    rows = list(csv.DictReader((run_dir / "progress.csv").open()))
    assert [r["episode"] for r in rows] == ["1"]
    assert (run_dir / "training.png").is_file() and (run_dir / "final.pt").is_file()


def test_list_and_only_select_runs_without_running_them(tmp_path, capsys):
    assert main.main(["experiment", str(SMOKE), "--out", str(tmp_path), "--list", "--only", "*/idm/*"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == ["two-signals-flow1/idm/seed-0", "two-signals-flow1/idm/seed-1"]
    assert all(ln.endswith("0/3 episodes") for ln in lines) and not any(tmp_path.iterdir())
    assert main.main(["experiment", str(SMOKE), "--out", str(tmp_path), "--list", "--only", "nope/*"]) == 2
    assert "matches none of the 4 runs" in capsys.readouterr().err
