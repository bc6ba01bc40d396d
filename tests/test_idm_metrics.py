"""IDM equation and the paper's metrics against hand-computed values."""

import math

import numpy as np
import pytest
from fake_backend import fake_spec

from gtr2l.agents.idm import IDMDriver, IDMParams, idm_acceleration
from gtr2l.scenarios.env import DrivingEnv
from gtr2l.scenarios.frame import EgoState, Frame, LightState, RoadUser
from gtr2l.training.evaluate import run_episode
from gtr2l.training.metrics import EpisodeRecord, driving_score, run_metrics, summarize, training_windows, window_rates


def test_idm_equation_hand_computed():
    p = IDMParams()
    # free road: a = 1.5 (1 - (5/10)^4) = 1.40625
    assert idm_acceleration(5.0, 10.0, None, 0.0, p) == pytest.approx(1.40625)
    # v=10, v0=10, gap 20, dv=2: s* = 2 + 15 + 10*2/(2*sqrt(3)) = 22.7735; a = 1.5 (0 - (22.7735/20)^2)
    s_star = 2 + 15 + 20 / (2 * math.sqrt(3.0))
    assert idm_acceleration(10.0, 10.0, 20.0, 2.0, p) == pytest.approx(-1.5 * (s_star / 20) ** 2)


def _frame(actors=(), lights=(), speed=10.0):
    return Frame(0.0, 0, EgoState(0, 0, speed, 0, 0.0), actors=tuple(actors), lights=tuple(lights))


def test_idm_brakes_for_leader_and_red_light_but_not_side_traffic():
    spec = fake_spec()
    idm = IDMDriver(spec)
    free = idm.control(_frame()).accel
    side = idm.control(_frame([RoadUser("s", "vehicle", 10.0, 8.0, 0.0, 0.0, 4.5, 1.8)])).accel
    lead = idm.control(_frame([RoadUser("l", "vehicle", 12.0, 0.5, 0.0, 0.0, 4.5, 1.8)])).accel
    red = idm.control(_frame(lights=[LightState("tl", 0, 0, "r", 15.0)])).accel
    assert free > 0 and side == pytest.approx(free)
    assert lead == -spec.a_max and red < 0


def test_idm_follows_on_fake_road_without_collision():
    env = DrivingEnv(fake_spec(), n_cars=3)
    idm = IDMDriver(env.scenario)
    rec = run_episode(env, lambda obs, frame: idm.act(frame), seed=3)
    assert not rec.collision and rec.mean_speed > 0


def _rec(success=False, collision=False, violation=False, speed=5.0, seed=0):
    return EpisodeRecord(seed, success, collision, violation, speed, 1.0, 10.0, float(collision), 20, 10.0)


def test_metrics_windows_and_ds_hand_computed():
    recs = [_rec(success=i < 7, collision=i >= 8) for i in range(10)] + [
        _rec(success=i < 9, violation=i == 9) for i in range(10)
    ]
    rates = window_rates(recs)
    assert list(rates["SR"]) == [0.7, 0.9] and list(rates["CR"]) == [0.2, 0.0] and list(rates["VR"]) == [0.0, 0.1]
    m = run_metrics(recs, v_max=10.0)
    assert m["SR"] == pytest.approx(0.8)
    assert m["DS"] == pytest.approx(0.8 * 0.8 + 0.2 * 0.5)
    assert driving_score(1.0, 20.0, 10.0) == pytest.approx(1.0)  # speed ratio capped at 1
    s = summarize("idm", "x", {0: recs[:10], 1: recs[10:]}, v_max=10.0)
    assert s.mean["SR"] == pytest.approx(0.8) and s.std["SR"] == pytest.approx(np.std([0.7, 0.9], ddof=1))
    rows = training_windows(recs)
    assert [r["TNC"] for r in rows] == [2.0, 2.0] and rows[0]["SR"] == pytest.approx(0.7)
