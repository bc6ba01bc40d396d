"""`main.py evaluate`: the metrics table and CSVs for IDM on a SUMO scenario; bad input exits 2."""

import csv

import main


def test_evaluate_idm_prints_table_and_writes_csv(tmp_path, capsys):
    out = tmp_path / "idm.csv"
    assert (
        main.main(
            [
                "evaluate",
                "--method",
                "idm",
                "--scenario",
                "left-turn",
                "--flow",
                "2",
                "--episodes",
                "2",
                "--csv",
                str(out),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "| left-turn (flow 2) | idm |" in text and "DS" in text
    rows = list(csv.DictReader(out.open()))
    assert rows[0]["method"] == "idm" and rows[0]["episodes"] == "2"
    episodes = list(csv.DictReader((tmp_path / "idm-episodes.csv").open()))
    assert len(episodes) == 2 and all(float(e["mean_speed"]) > 0 for e in episodes)


def test_evaluate_bad_input_exits_2(capsys):
    assert main.main(["evaluate", "--scenario", "moon-base"]) == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'moon-base'" in err and "left-turn" in err
    assert main.main(["evaluate", "--scenario", "left-turn", "--flow", "7"]) == 2
    assert "unknown flow '7'" in capsys.readouterr().err
    assert main.main(["evaluate", "--method", "sac", "--scenario", "left-turn"]) == 2
    assert "--checkpoint" in capsys.readouterr().err
