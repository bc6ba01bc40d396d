"""RiskMonitor: the fields it reports, the predicted path, actor shares, latest-wins and never blocking."""

import dataclasses
import json
import math
import threading

import numpy as np
import pytest
from app_fakes import FakeAgent
from fake_backend import FakeBackend, fake_spec

from app.risk_monitor import PATH_SUBSTEPS, Risk, RiskMonitor
from gtr2l.scenarios.frame import Control
from gtr2l.scenarios.observation import build_observation


def first_frame(seed=0):
    b = FakeBackend()
    return b.reset(seed)


def test_fields_path_and_actor_risk_hand_computed():
    spec = fake_spec()
    mon = RiskMonitor(None, spec, agent=FakeAgent(spec))
    frame = first_frame()
    obs = build_observation(frame, spec)
    r = mon.compute(frame, obs, np.array([0.3]), shadow=True)
    f_expected = 0.5 * (1 - obs[0]) / 2 + 0.1 * 0.3  # the fake model's formula (the distance never changes)
    assert r.f == pytest.approx(f_expected, abs=1e-6) and r.cost == pytest.approx(0.8 * f_expected, abs=1e-6)
    assert (r.sigma, r.aleatoric, r.epistemic, r.m_star, r.barrier) == pytest.approx((0.3, 0.2, 0.1, 4, 0.4))
    # the path probability over m* = 4 steps of ĉ = 0.8 f each; no calibration: shown as it is, alarm at 0.5
    path_p = lambda f: 1 - (1 - 0.8 * f) ** 4  # noqa: E731
    assert r.p_path == pytest.approx(path_p(f_expected), abs=1e-6) and r.p_collision == r.p_path
    assert not r.calibrated and r.alarm == (r.p_collision > 0.5) and r.alarm_threshold == 0.5
    # the cumulative probability 1 - (1 - ĉ)^k first exceeds 0.5 at step k: lead k·Δt
    k = next(k for k in range(1, 5) if 1 - (1 - 0.8 * f_expected) ** k > 0.5)
    assert r.lead_s == pytest.approx(k * spec.decision_interval)
    assert r.shadow_action == pytest.approx([-0.2]) and r.shadow_f == pytest.approx(path_p(f_expected - 0.05), abs=1e-6)
    # path: speed grows by a*a_max*dt/2 per decision step, held for m* = 4 steps, straight east
    assert len(r.path) == 4 * PATH_SUBSTEPS + 1 and r.path[0] == (frame.ego.x, frame.ego.y)
    v0, dv, dt, m = frame.ego.speed, 0.3 * spec.a_max * spec.decision_interval / 2, spec.decision_interval, 4
    distance = m * dt * v0 + dv * dt * m * m / 2  # integral of a linearly growing speed
    assert r.path[-1][0] - frame.ego.x == pytest.approx(distance, abs=0.15)
    assert all(y == pytest.approx(0.0) for _, y in r.path)
    assert np.all(np.diff(r.path_sigma) > 0) and r.path_sigma[0] == 0.0
    # longitudinal spread after 4 steps: sqrt(4) * dt * 0.02 * v_max (plus a tiny heading term)
    assert r.path_sigma[-1] >= 2 * dt * 0.02 * spec.v_max
    # the car in front fills the front sector: removing it drops f from its distance term to the empty value
    front = min((a for a in frame.actors if abs(a.y) < 2), key=lambda a: a.x)
    assert r.actor_risk[front.id] == pytest.approx(0.5 * (1 - obs[0]) / 2, abs=1e-6)
    back = Risk.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back == r


def test_submit_never_blocks_and_latest_wins():
    spec = fake_spec()
    gate = threading.Event()
    agent = FakeAgent(spec, gate=gate)
    mon = RiskMonitor(None, spec, agent=agent)
    b = FakeBackend()
    frames = [b.reset(0)] + [b.step(Control(0.0)) for _ in range(3)]
    mon.submit(frames[0], build_observation(frames[0], spec), np.array([0.0]))
    assert agent.world_model.entered.wait(5.0)  # the worker has taken the first job and is now stuck in the model
    for f in frames[1:]:  # every submit must still return at once
        mon.submit(f, build_observation(f, spec), np.array([0.0]))
    assert mon.latest() is None and not gate.is_set()
    gate.set()
    assert mon.wait_idle(5.0)
    assert mon.latest().time == frames[-1].time  # the newest submission was scored, the middle ones dropped
    # the first job and the last were scored (one batched occlusion call each); the middle ones were dropped
    assert sum(n > 1 for n in agent.world_model.batch_sizes) == 2
    mon.clear()
    assert mon.latest() is None
    mon.close()


def test_worker_failure_surfaces_on_latest():
    spec = fake_spec()
    agent = FakeAgent(spec)
    agent.world_model.predict = lambda o, a: (_ for _ in ()).throw(RuntimeError("model broke"))
    mon = RiskMonitor(None, spec, agent=agent)
    f = first_frame()
    mon.submit(f, build_observation(f, spec), np.array([0.0]))
    mon.wait_idle(5.0)
    with pytest.raises(RuntimeError, match="model broke"):
        mon.latest()
    mon.close()


def test_real_world_model_gives_bounded_values():
    torch = pytest.importorskip("torch")
    torch.set_num_threads(1)
    from gtr2l.agents import make_agent

    spec = fake_spec(lane_change=True)
    mon = RiskMonitor(None, spec, agent=make_agent("gtr2l", spec))
    f = first_frame()
    r = mon.compute(f, build_observation(f, spec), np.array([0.2, 0.0]), shadow=True)
    assert 0.0 <= r.f <= 1.0 and 0.0 <= r.barrier <= 1.0 and 1 <= r.m_star <= 5
    assert len(r.path) == r.m_star * PATH_SUBSTEPS + 1 and all(math.isfinite(s) for s in r.path_sigma)
    assert len(r.shadow_action) == 2 and set(r.actor_risk) <= {a.id for a in f.actors}
    # the overlay's path probability is the benchmark's and the shield's: WorldModel.lookahead of the held action
    obs = build_observation(f, spec)
    la = mon.model.lookahead(obs[None], np.array([[0.2, 0.0]], dtype=np.float32))
    assert r.p_path == pytest.approx(float(la.path_probability()[0]), abs=1e-5)
    assert r.f == pytest.approx(float(la.final_risk()[0]), abs=1e-5) and r.m_star == int(la.m_star[0])


def test_calibration_alarm_lead_and_the_ttc_channel():
    from gtr2l.models.calibration import RiskCalibration

    spec = fake_spec()
    agent = FakeAgent(spec)
    agent.risk_calibration = RiskCalibration(
        np.array([0.0, 1.0]), np.array([0.0, 0.5]), threshold=0.1, ttc_threshold=1e-3
    )
    mon = RiskMonitor(None, spec, agent=agent)
    frame = first_frame()
    r = mon.compute(frame, build_observation(frame, spec), np.array([0.3]))
    assert r.calibrated and r.p_collision == pytest.approx(0.5 * r.p_path) and r.alarm_threshold == 0.1
    assert r.alarm == (r.p_collision > 0.1)
    from gtr2l.scenarios.ttc import inverse_ttc

    inv = inverse_ttc(frame)
    assert (r.ttc_s is None) == (inv == 0) and r.ttc_alarm == (inv > 1e-3)
    assert r.ttc_only == (r.ttc_alarm and not r.alarm)
    assert Risk.from_dict(json.loads(json.dumps(r.to_dict()))) == r


def test_overlay_lines_show_the_lead_and_label_the_ttc_gap():
    from app.hud import risk_lines, shown_risk

    base = Risk(time=0.0, f=0.3, cost=0.1, sigma=0.1, aleatoric=0.0, epistemic=0.0, m_star=3, barrier=0.0)
    assert risk_lines(base) == [] and shown_risk(base) == (0.3, "risk f")  # a recording from before
    r = Risk(
        time=0.0,
        f=0.3,
        cost=0.1,
        sigma=0.1,
        aleatoric=0.0,
        epistemic=0.0,
        m_star=3,
        barrier=0.0,
        p_path=0.7,
        p_collision=0.42,
        calibrated=True,
        horizon_s=2.0,
        alarm=True,
        alarm_threshold=0.2,
        lead_s=1.5,
        ttc_s=3.2,
        ttc_alarm=False,
    )
    texts = [t for t, _ in risk_lines(r)]
    assert texts == ["model: P(crash ≤ 2 s) 0.42 (alarm 0.20)", "model: risk in ~1.5 s", "kinematic TTC 3.2 s"]
    assert shown_risk(r) == (0.42, "P(collision)")
    gap = dataclasses.replace(r, alarm=False, lead_s=None, ttc_s=0.9, ttc_alarm=True)
    assert risk_lines(gap)[-1] == ("TTC warns, the world model does not", "warn") and gap.ttc_only
