"""Session loop over the fake backend: stepping, scoring like DrivingEnv, pause/restart/seed, driver status."""

import numpy as np
import pytest
from app_fakes import FakeAgent, ScriptedDriver
from fake_backend import FakeBackend, fake_spec

from app import session as cmd
from app.risk_monitor import RiskMonitor
from app.session import Session
from gtr2l.scenarios.env import DrivingEnv


class ScriptedView:
    """Returns one scripted list of commands per frame (QUIT when the script runs out); records draws."""

    def __init__(self, script):
        self.script = list(script)
        self.draws = []
        self.maps = 0

    def set_map(self, road_map, spec):
        self.maps += 1

    def handle_events(self):
        return self.script.pop(0) if self.script else [cmd.QUIT]

    def draw(self, prev, frame, alpha, risk, hud):
        self.draws.append((frame.step, alpha, hud["paused"]))

    def close(self):
        pass


class FakeRecorder:
    def __init__(self, seed):
        self.seed, self.frames, self.actions, self.risks, self.events, self.inputs = seed, [], [], [], [], []
        self.closed = False
        self.path = f"fake-{seed}.mcap"

    def write_frame(self, f):
        self.frames.append(f)

    def write_action(self, t, a, driver):
        self.actions.append((t, list(a), driver))

    def write_input(self, t, raw):
        self.inputs.append((t, raw))

    def write_risk(self, t, r):
        self.risks.append((t, r))

    def write_event(self, t, e):
        self.events.append((t, e))

    def idle(self):
        pass

    def close(self):
        self.closed = True


def make(actions=([0.2],), seed=3, n_cars=3, **kw):
    spec = fake_spec()
    return Session(spec, seed=seed, driver=ScriptedDriver(actions), backend=FakeBackend(n_cars=n_cars), **kw)


def test_steps_advance_and_score_like_the_env():
    s = make(actions=([0.4],), seed=5)
    for _ in range(20):
        s.step()
    assert s.frame.step == 20 and s.frame.time == pytest.approx(2.0)
    assert s.frame.ego.x > s.prev_frame.ego.x > 0.0
    env = DrivingEnv(fake_spec(), backend=FakeBackend())
    env.reset(seed=5)
    env_return = sum(
        env.step(np.array([0.4], dtype=np.float32))[1] for _ in range(4)
    )  # 4 decision intervals of 5 steps
    assert s.episode.ret == pytest.approx(env_return)
    assert env.frame == s.frame


def test_same_seed_same_frames_next_seed_other_traffic():
    s = make(seed=2)
    first = [s.step() for _ in range(10)]
    s.handle(cmd.RESTART)
    assert s.frame.step == 0 and s.seed == 2
    assert [s.step() for _ in range(10)] == first
    s.handle(cmd.NEXT_SEED)
    assert s.seed == 3 and s.frame.actors != first[0].actors


def test_pause_stops_the_simulation_but_keeps_drawing():
    view = ScriptedView([[cmd.PAUSE]] + [[]] * 5)
    s = make(views=[view])
    s.run()
    assert s.frame.step == 0 and len(view.draws) >= 6 and all(p for _, _, p in view.draws)
    assert view.maps == 1


def test_collision_ends_episode_and_headless_moves_to_next_seed():
    recs = []
    factory = lambda spec, flow, seed, driver, rm: recs.append(FakeRecorder(seed)) or recs[-1]  # noqa: E731
    s = make(actions=([1.0],), n_cars=1, seed=0, recorder=factory)
    s.run_headless(seconds=12.0)
    assert s.sim_seconds == pytest.approx(12.0)
    assert len(recs) >= 2 and [r.seed for r in recs[:2]] == [0, 1] and all(r.closed for r in recs)
    first = recs[0]
    assert first.frames[-1].collided and len(first.frames) == len(first.actions) + 1
    assert any(e["kind"] == "collision" for _, e in first.events)


def test_driver_not_ready_pauses_until_keyboard_takes_over():
    class Setup:
        driver_names = ("scripted", "keyboard")

        def make_driver(self, name, spec):
            return ScriptedDriver([[0.5]], name=name, human=name == "keyboard")

        def make_risk_monitor(self, spec):
            return None

        def notice(self, spec, driver):
            return ""

    unplugged = ScriptedDriver([[0.5]], name="wheel", human=True)
    unplugged.ok = False
    view = ScriptedView([[]] * 3 + [[cmd.DRIVER + "keyboard"]] + [[]] * 3)
    recs = []
    s = make(views=[view], setup=Setup(), recorder=lambda *a: recs.append(FakeRecorder(0)) or recs[-1])
    s.driver = unplugged
    s.driver_choice = "wheel"
    hud = s.hud()
    assert "unplugged" in hud["status_message"] and hud["mode"] == "human"
    s.run(seconds=0.3)
    assert s.driver.name == "keyboard" and s.driver_choice == "keyboard"
    assert view.draws[0][0] == 0  # nothing simulated while the wheel was missing
    kinds = [e["kind"] for _, e in recs[0].events]
    assert kinds[:3] == ["device_lost", "driver_switch", "device_back"]


def test_risk_is_scored_each_decision_step_with_shadow_for_humans():
    spec = fake_spec()
    recs = []
    monitor = RiskMonitor(None, spec, agent=FakeAgent(spec))
    s = Session(
        spec,
        seed=1,
        driver=ScriptedDriver([[0.3]], human=True),
        backend=FakeBackend(),
        risk_monitor=monitor,
        recorder=lambda *a: recs.append(FakeRecorder(1)) or recs[-1],
    )
    s.sync_risk = True
    for _ in range(10):
        s.step()
    assert [t for t, _ in s.risk_history] == pytest.approx([0.0, 0.5])
    assert s.risk.shadow_action == pytest.approx([-0.2]) and s.risk.shadow_f is not None
    assert len(recs[0].risks) == 2 and recs[0].inputs  # human input recorded each step
    monitor.close()


def test_scenario_switch_that_fails_keeps_the_old_scenario():
    from gtr2l.errors import UserError

    def broken(**_):
        raise UserError("net not built")

    s = make(seed=4)
    good = s.spec
    s.step()
    s.switch_scenario(fake_spec(name="broken", make_backend=broken))
    assert s.spec is good and s.frame.step == 0 and "could not start broken: net not built" in s.hud()["flash"]
    s.step()  # and it still drives
    other = fake_spec(name="other")
    s.switch_scenario(other)
    assert s.spec is other and s.seed == 4 and s.frame.step == 0


def test_the_hud_carries_the_f0_of_the_loaded_agent():
    """f0 comes from the agent's checkpoint config, not the paper's 0.5; without a world model there is none."""
    import types

    spec = fake_spec()
    agent = FakeAgent(spec)
    agent.config = types.SimpleNamespace(f0=0.3)
    monitor = RiskMonitor(None, spec, agent=agent)
    try:
        assert make(risk_monitor=monitor).hud()["f0"] == 0.3
    finally:
        monitor.close()
    assert make().hud()["f0"] is None
