"""`main.py app`: headless runs write readable recordings; bad options exit 2; no display falls back to the browser view."""

import json

import pytest
from fake_backend import fake_spec
from mcap.reader import make_reader

import main
from gtr2l.scenarios import registry


@pytest.fixture
def fake_scenario(monkeypatch, tmp_path):
    monkeypatch.setitem(registry.SCENARIOS, "fake", fake_spec())
    monkeypatch.chdir(tmp_path)  # recordings/ lands here
    return tmp_path


def frames_in(path):
    with open(path, "rb") as fh:
        return [json.loads(m.data) for _, ch, m in make_reader(fh).iter_messages(topics=["/frame"])]


def test_headless_run_records_each_episode(fake_scenario, capsys):
    assert main.main(["--headless", "--seconds", "4", "-s", "fake", "--seed", "7"]) == 0
    out = capsys.readouterr()
    assert "no trained agent" in out.err and "seed 7:" in out.out
    (rec,) = sorted((fake_scenario / "recordings").glob("*-fake-idm-7.mcap"))
    frames = frames_in(rec)
    assert len(frames) == 41 and frames[-1]["time"] == pytest.approx(4.0)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--size", "big"], "WIDTHxHEIGHT"),
        (["--headless", "--driver", "keyboard"], "needs the window"),
        (["--seconds", "-1"], "positive"),
        (["-s", "nowhere"], "unknown scenario"),
        (["--checkpoint", "missing.pt"], "does not exist"),
    ],
)
def test_bad_options_exit_2_with_one_line(fake_scenario, capsys, argv, message):
    assert main.main(["-s", "fake", "--headless", "--no-record"] + argv if "-s" not in argv else argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and message in err[0]


def test_no_display_serves_the_browser_view(fake_scenario, monkeypatch, capsys):
    for var in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(var, raising=False)
    assert main.main(["-s", "fake", "--seconds", "1", "--no-record"]) == 0
    out, err = capsys.readouterr()
    assert "no display found" in err and "browser view" in err
    assert "browser view: open http://127.0.0.1:" in out
    assert not (fake_scenario / "recordings").exists()
