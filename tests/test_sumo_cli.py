"""`main.py scenarios` and `main.py draw-map`."""

import main


def test_scenarios_lists_every_environment(capsys):
    assert main.main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for env_id, dim in (
        ("gtr2l/LeftTurn-v0", "26"),
        ("gtr2l/TwoSignals-v0", "29"),
        ("gtr2l/PedLeftTurn-v0", "27"),
        ("gtr2l/HighwayEmergency-v0", "27"),
    ):
        line = next(ln for ln in out.splitlines() if env_id in ln)
        assert f"| {dim} " in line
    assert "[acc, L]" in out and "mixed, 1, 2" in out


def test_draw_map_writes_a_png(tmp_path, capsys):
    out = tmp_path / "s1.png"
    assert main.main(["draw-map", "--scenario", "left-turn", "--steps", "2", "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_draw_map_bad_input_exits_2(capsys):
    assert main.main(["draw-map", "--scenario", "nowhere"]) == 2
    assert "unknown scenario 'nowhere'" in capsys.readouterr().err
    assert main.main(["draw-map", "--accel", "2"]) == 2
    assert "--accel" in capsys.readouterr().err
