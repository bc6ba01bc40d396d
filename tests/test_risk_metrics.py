"""The risk-quality metrics against hand (scikit-learn-equivalent) values on fixed data, and the TTC baseline."""

import math

import numpy as np
import pytest

from gtr2l.scenarios.frame import EgoState, Frame, RoadUser
from gtr2l.scenarios.ttc import closest_gap, inverse_gap, inverse_ttc
from gtr2l.training import risk_metrics as M
from gtr2l.training.risk_quality import load_logs, save_logs


def test_auroc_and_average_precision_match_scikit_learn_values():
    # scikit-learn's docstring examples: roc_auc_score -> 0.75, average_precision_score -> 0.8333...
    y, s = np.array([0, 0, 1, 1]), np.array([0.1, 0.4, 0.35, 0.8])
    assert M.auroc(s, y) == pytest.approx(0.75)
    assert M.average_precision(s, y) == pytest.approx(0.833333, abs=1e-6)
    # ties: pos {0.5, 0.9}, neg {0.5, 0.2}: pairs 0.5 + 1 + 1 + 1 -> 3.5 / 4; AP = 0.5·1 + 0.5·(2/3)
    y, s = np.array([1, 0, 0, 1]), np.array([0.5, 0.5, 0.2, 0.9])
    assert M.auroc(s, y) == pytest.approx(0.875)
    assert M.average_precision(s, y) == pytest.approx(0.5 + 0.5 * 2 / 3)
    assert math.isnan(M.auroc(s, np.zeros(4))) and math.isnan(M.average_precision(s, np.zeros(4)))


def episodes():
    crash = M.EpisodeLog(
        1,
        "d",
        np.arange(0.0, 5.0, 0.5),
        {"r": np.array([0, 0, 0.6, 0, 0, 0, 0.7, 0.8, 0.9, 0.9])},
        collision_time=5.1,
        duration=5.1,
    )
    late = M.EpisodeLog(
        2, "d", np.arange(0.0, 3.0, 0.5), {"r": np.array([0.9, 0, 0, 0, 0, 0])}, collision_time=3.2, duration=3.2
    )
    safe = M.EpisodeLog(
        3, "d", np.arange(0.0, 60.0, 0.5), {"r": np.where(np.arange(120) % 40 == 5, 0.65, 0.1)}, duration=60.0
    )
    return [crash, late, safe]


def test_labels_leads_and_false_alarms_by_hand():
    crash, late, safe = episodes()
    # collision at 5.1 s: steps at 3.5, 4.0, 4.5 are within 2 s (5.1 - 3.0 = 2.1 is not)
    assert np.nonzero(crash.labels(2.0))[0].tolist() == [7, 8, 9]
    # the alarm run on at the last step starts at t = 3.0 s: lead 2.1 s; the late crash is not warned at its end
    assert M.lead_times([crash, late, safe], "r", 0.5).tolist() == pytest.approx([2.1, 0.0])
    # the safe episode has 3 onsets (steps 5, 45, 85) in one minute
    assert M.false_alarms_per_minute(episodes(), "r", 0.5) == pytest.approx(3.0)
    assert M.false_alarms_per_minute(episodes(), "r", 0.65) == 0.0
    assert M.threshold_for_false_alarms(episodes(), "r", 1.0) == pytest.approx(0.65)
    assert M.alarm_onsets(np.array([1, 1, 0, 1, 0, 0, 1], dtype=bool)) == 3


def test_bootstrap_over_episodes_and_reliability():
    logs = episodes()
    stat = lambda L: M.auroc(*M.pooled(L, "r", 2.0))  # noqa: E731
    value, lo, hi = M.bootstrap(logs, stat, n=200)
    assert value == pytest.approx(stat(logs)) and lo <= value <= hi
    rel = M.reliability(np.array([0.05, 0.15, 0.12, 0.95]), np.array([0, 1, 0, 1]), bins=10)
    assert rel == [(0.0, 0.05, 0.0, 1), (0.1, pytest.approx(0.135), 0.5, 2), (0.9, 0.95, 1.0, 1)]
    # ECE = (1·0.05 + 2·|0.135 - 0.5| + 1·0.05) / 4
    assert M.expected_calibration_error(np.array([0.05, 0.15, 0.12, 0.95]), np.array([0, 1, 0, 1])) == pytest.approx(
        (0.05 + 2 * 0.365 + 0.05) / 4
    )


def frame_with(*actors, speed=10.0):
    return Frame(time=0.0, step=0, ego=EgoState(x=0.0, y=0.0, speed=speed, accel=0.0, heading=0.0), actors=actors)


def car(x, y, speed, heading=0.0, cid="c"):
    return RoadUser(cid, "vehicle", x, y, speed, heading, 4.5, 1.8)


def test_inverse_ttc_by_hand():
    # 24.5 m centre to centre, boxes 4.5 m long: 20 m gap closing at 5 m/s -> TTC 4 s
    assert inverse_ttc(frame_with(car(24.5, 0.0, 5.0))) == pytest.approx(0.25)
    # the same car one lane over (3.5 m > 1.8 m of half widths) never touches; a faster car ahead pulls away
    assert inverse_ttc(frame_with(car(24.5, 3.5, 5.0), car(30.0, 0.0, 15.0))) == 0.0
    # crossing from the right: 20 m ahead, 20 m to the side, 10 m/s north: enters the ego's path together with it
    cross = car(20.0, -20.0, 10.0, heading=math.pi / 2)
    t = inverse_ttc(frame_with(cross))
    # lateral slab |y| <= 0.9 + 2.25 entered at (20 - 3.15) / 10 = 1.685 s; longitudinal |x| <= 2.25 + 0.9
    # entered at (20 - 3.15) / 10 = 1.685 s too
    assert t == pytest.approx(1 / 1.685, rel=1e-3)
    assert inverse_ttc(frame_with(car(3.0, 0.0, 10.0))) == pytest.approx(10.0)  # overlapping now: capped


def test_closest_gap_by_hand():
    # same lane, 20 m bumper gap closing at 5 m/s: after 3 s the gap is 20 - 15 = 5 m
    assert closest_gap(frame_with(car(24.5, 0.0, 5.0)), horizon=3.0) == pytest.approx(5.0)
    # one lane over, passing: the lateral gap 3.5 - (0.9 + 0.9) = 1.7 m stays once the longitudinal one closes
    # (x gap 20 - 5 t <= 1.7 from t = 3.66 s on): the near miss inverse TTC scores 0
    passing = frame_with(car(24.5, 3.5, 5.0))
    assert inverse_ttc(passing) == 0.0
    assert closest_gap(passing, horizon=6.0) == pytest.approx(1.7)
    assert inverse_gap(passing, horizon=6.0) == pytest.approx(1 / 1.7)
    # the crossing car of the TTC test overlaps from 1.685 s on: gap <= 0, scored at the floor
    cross = frame_with(car(20.0, -20.0, 10.0, heading=math.pi / 2))
    assert closest_gap(cross, horizon=3.0) <= 0.0 and inverse_gap(cross, horizon=3.0) == pytest.approx(10.0)
    # at t = 1 s it is still 10 m short in both axes: gap max(10 - 3.15, 10 - 3.15) = 6.85
    assert closest_gap(cross, horizon=1.0) == pytest.approx(6.85)
    assert math.isinf(closest_gap(frame_with())) and inverse_gap(frame_with()) == 0.0


def test_logs_round_trip_through_npz(tmp_path):
    logs = episodes()
    save_logs(tmp_path / "s.npz", logs[:1], logs[1:])
    back = load_logs(tmp_path / "s.npz")
    assert [lg.seed for lg in back["val"]] == [1] and [lg.seed for lg in back["test"]] == [2, 3]
    assert back["test"][1].collision_time is None and back["val"][0].collision_time == pytest.approx(5.1)
    assert np.array_equal(back["test"][1].scores["r"], logs[2].scores["r"])


def test_readings_derived_from_the_logged_steps_by_hand():
    from gtr2l.training.risk_quality import derive_readings, parse_reading

    c = np.array([[0.1, 0.5], [0.2, 0.0], [0.5, 0.5]])  # ĉ at steps 1..3 (rows) for two decision steps
    f = np.array([[0.2, 0.6], [0.3, 0.1], [0.6, 0.6]])
    scores = {
        "m_star": np.array([2.0, 1.0]),
        **{f"c{t + 1}": c[t] for t in range(3)},
        **{f"f{t + 1}": f[t] for t in range(3)},
        "pc1": c[0],
        "pc2": np.array([0.0, 0.0]),
        "pc3": np.array([0.5, 0.5]),
    }
    out = derive_readings(scores)
    # the paper's path: m* = 2 -> 1 - 0.9·0.8; m* = 1 -> 0.5; f(s^m, a^m) = f at step m*
    assert out["path"].tolist() == pytest.approx([1 - 0.9 * 0.8, 0.5]) and out["f_m"].tolist() == [0.3, 0.6]
    assert out["path_h3"].tolist() == pytest.approx([1 - 0.9 * 0.8 * 0.5, 1 - 0.5 * 1.0 * 0.5])
    assert out["max_h2"].tolist() == [0.2, 0.5] and out["f_h3"].tolist() == [0.6, 0.6]
    assert out["pi_path_h3"].tolist() == pytest.approx([1 - 0.9 * 1.0 * 0.5, 1 - 0.5 * 1.0 * 0.5])
    assert parse_reading("path") == (None, "hold") and parse_reading("path_h4") == (4, "hold")
    assert parse_reading("pi_path_h3") == (3, "policy")
    with pytest.raises(Exception, match="warning-reading"):
        parse_reading("max_h4")
