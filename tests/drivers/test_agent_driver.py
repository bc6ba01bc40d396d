"""Agent-type drivers decide once per decision interval and hold the action; the shield is used when present."""

import numpy as np
import pytest
from fake_backend import FakeBackend, fake_spec

from drivers import make_driver
from drivers.agent import AgentDriver, IDMDriverAdapter
from gtr2l.errors import UserError
from gtr2l.scenarios.env import action_to_control
from gtr2l.scenarios.observation import build_observation


class CountingAgent:
    def __init__(self):
        self.calls = 0

    def act(self, obs, deterministic=False):
        assert deterministic
        self.calls += 1
        return np.array([0.1 * self.calls])


class ShieldedAgent(CountingAgent):
    def shielded_act(self, obs):
        self.calls += 1
        return np.array([-0.5]), {"shielded": True, "f": np.float32(0.7)}


def run(driver, spec, steps=12):
    backend = FakeBackend()
    frame = backend.reset(0)
    driver.reset(spec)
    outs = []
    for _ in range(steps):
        out = driver.act(frame, build_observation(frame, spec))
        outs.append(out)
        frame = backend.step(action_to_control(out.action, spec))
    return outs


def test_agent_decides_every_decision_interval_and_holds():
    spec = fake_spec()
    agent = CountingAgent()
    outs = run(AgentDriver(spec, agent=agent), spec, steps=12)  # 1.2 s at 0.1 s, decisions at 0, 0.5, 1.0
    assert agent.calls == 3
    assert [o.raw["decided"] for o in outs].count(True) == 3
    assert [round(float(o.action[0]), 3) for o in outs[:6]] == [0.1] * 5 + [0.2]


def test_agent_uses_the_risk_shield_when_it_has_one():
    spec = fake_spec()
    agent = ShieldedAgent()
    driver = AgentDriver(spec, agent=agent)
    outs = run(driver, spec, steps=1)
    assert outs[0].action[0] == pytest.approx(-0.5)
    assert outs[0].raw["shield_info"] == {"shielded": True, "f": pytest.approx(0.7)}
    plain = AgentDriver(spec, agent=ShieldedAgent(), shield=False)
    assert run(plain, spec, steps=1)[0].action[0] == pytest.approx(0.1)


def test_agent_needs_a_checkpoint(tmp_path):
    with pytest.raises(UserError, match="checkpoint"):
        make_driver("agent", fake_spec())
    with pytest.raises(UserError, match="does not exist"):
        make_driver("agent", fake_spec(), checkpoint=tmp_path / "missing.pt")


def test_idm_adapter_holds_over_the_decision_interval():
    spec = fake_spec()
    driver = make_driver("idm", spec)
    assert isinstance(driver, IDMDriverAdapter) and not driver.human
    outs = run(driver, spec, steps=10)
    decided = [o.raw["decided"] for o in outs]
    assert decided == [True, False, False, False, False] * 2
    assert all(np.array_equal(outs[i].action, outs[0].action) for i in range(5))


def test_unknown_driver_and_option():
    with pytest.raises(UserError, match="keyboard, wheel, can, agent, idm"):
        make_driver("joystick", fake_spec())
    with pytest.raises(UserError, match="no option"):
        make_driver("keyboard", fake_spec(), wheel="yes")
    with pytest.raises(UserError, match="no option"):
        make_driver("idm", fake_spec(), speed=3)


def test_shipped_checkpoint_drives_with_the_shield():
    from pathlib import Path

    import torch

    from gtr2l.scenarios.registry import get_spec

    torch.set_num_threads(1)
    ckpt = Path(__file__).resolve().parents[2] / "gtr2l" / "pretrained" / "left-turn.pt"
    if not ckpt.is_file():
        pytest.skip("no shipped left-turn checkpoint")
    spec = get_spec("left-turn")
    driver = make_driver("agent", spec, checkpoint=ckpt)
    assert driver.shield  # a GTR2L checkpoint has the risk shield
    frame = FakeBackend().reset(0)
    obs = build_observation(frame, spec)
    out = driver.act(frame, obs)
    assert out.action.shape == (spec.act_dim,) and np.all(np.abs(out.action) <= 1.0)
    assert set(out.raw["shield_info"]) >= {"f_before", "f_after", "shield_used"}


def test_decision_boundaries_survive_floating_point_clocks():
    from drivers.base import DecisionHold

    hold, decided = DecisionHold(), []
    for k in range(11):
        t = k * 0.1 - (2e-5 if k else 0.0)  # after the start the clock reads a hair early (summed steps)
        if hold.due(t):
            hold.hold(np.zeros(1), t, 0.5)
            decided.append(k)
    assert decided == [0, 5, 10]
