"""Stand-ins for the app tests: a scripted driver and a small world-model agent with known outputs."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from drivers.base import DriverOutput, DriverStatus
from gtr2l.scenarios.observation import ObservationLayout


class ScriptedDriver:
    """Plays a fixed list of actions (the last one repeats); `human` decides the session's mode."""

    def __init__(self, actions, name: str = "scripted", human: bool = False):
        self.actions = [np.asarray(a, dtype=np.float32) for a in actions]
        self.name, self.human = name, human
        self.calls, self.events = 0, []
        self.ok = True

    def reset(self, spec) -> None:
        self.calls = 0

    def handle_event(self, event) -> None:
        self.events.append(event)

    def act(self, frame, obs) -> DriverOutput:
        a = self.actions[min(self.calls, len(self.actions) - 1)]
        self.calls += 1
        return DriverOutput(a, {"step": frame.step} if self.human else {})

    def status(self) -> DriverStatus:
        return DriverStatus(self.ok, "" if self.ok else "Scripted device unplugged - press K for keyboard")

    def close(self) -> None:
        pass


@dataclass
class Estimate:
    f: np.ndarray
    cost: np.ndarray
    sigma_hat: np.ndarray
    aleatoric: np.ndarray
    epistemic: np.ndarray
    m_star: np.ndarray


@dataclass
class Prediction:
    next_obs: np.ndarray
    aleatoric_var_obs: np.ndarray
    epistemic_var_obs: np.ndarray
    risk: np.ndarray
    cost: np.ndarray
    sigma_hat: np.ndarray
    aleatoric_var: np.ndarray
    epistemic_var: np.ndarray


@dataclass
class Lookahead:
    """gtr2l.models.world_model.Lookahead's fields and methods, as numpy, [M, B, ...]."""

    next_obs: np.ndarray
    var_obs: np.ndarray
    cost: np.ndarray
    sigma_hat: np.ndarray
    aleatoric: np.ndarray
    epistemic: np.ndarray
    risk: np.ndarray
    m_star: np.ndarray
    first_risk: np.ndarray

    def cumulative(self):
        return 1.0 - np.cumprod(1.0 - np.clip(self.cost, 0.0, 1.0), axis=0)

    def final_risk(self):
        return self.risk[-1]


class FakeWorldModel:
    """Risk grows as the front gap shrinks: f = 0.5 (1 - d_front) / 2 + 0.1 a; speed follows the action; m* = 4.

    `gate` (a threading.Event) lets a test hold the model mid-call to prove the monitor never blocks.
    """

    def __init__(self, spec, gate: threading.Event | None = None):
        self.lay = ObservationLayout.for_spec(spec)
        self.spec = spec
        self.gate = gate
        self.entered = threading.Event()  # set by the first call, before it waits at the gate
        self.calls = 0
        self.batch_sizes = []  # one entry per predict call (a lookahead makes one per step, all rows batched)

    def risk(self, obs, act):
        p = self.predict(obs, act)
        return Estimate(p.risk, p.cost, p.sigma_hat, p.aleatoric_var, p.epistemic_var, self.horizon(p.sigma_hat))

    def horizon(self, sigma_hat):
        return np.full(len(sigma_hat), 4)

    def predict(self, obs, act):
        self.entered.set()
        if self.gate is not None:
            self.gate.wait(5.0)
        obs, act = np.atleast_2d(obs), np.atleast_2d(act)
        self.calls += 1
        self.batch_sizes.append(len(obs))
        f = np.clip(0.5 * (1.0 - obs[:, 0]) / 2.0 + 0.1 * act[:, 0], 0.0, 1.0)
        n = len(obs)
        nxt = obs.copy()
        nxt[:, self.lay.speed_index] += act[:, 0] * self.spec.a_max * self.spec.decision_interval / self.lay.v_max / 2.0
        var = np.zeros_like(obs)
        var[:, self.lay.speed_index] = 0.02**2
        var[:, self.lay.speed_index + 1] = 0.005**2
        return Prediction(nxt, var / 2, var / 2, f, 0.8 * f, np.full(n, 0.3), np.full(n, 0.2), np.full(n, 0.1))

    def lookahead(self, obs, act, shared_horizon=False, roll_rows=None):
        """Each row's action held for m* = 4 steps through `predict` (WorldModel.lookahead's contract): one
        call per step, rows past `roll_rows` in the first call only."""
        steps, o, act = [], np.atleast_2d(obs), np.atleast_2d(act)
        first = self.predict(o, act)
        first_risk, k = first.risk, len(o) if roll_rows is None else roll_rows
        steps.append(Prediction(*(getattr(first, n)[:k] for n in Prediction.__dataclass_fields__)))
        o, act = steps[-1].next_obs, act[:k]
        for _ in range(3):
            steps.append(self.predict(o, act))
            o = steps[-1].next_obs
        col = lambda name: np.stack([getattr(p, name) for p in steps])  # noqa: E731
        return Lookahead(
            col("next_obs"),
            col("aleatoric_var_obs") + col("epistemic_var_obs"),
            col("cost"),
            col("sigma_hat"),
            col("aleatoric_var"),
            col("epistemic_var"),
            col("risk"),
            np.full(len(o), 4),
            first_risk,
        )


class FakeAgent:
    """An agent with a world model, a barrier and a fixed suggestion (brake gently); its shield never triggers."""

    def __init__(self, spec, gate=None):
        self.world_model = FakeWorldModel(spec, gate)
        self.act_dim = spec.act_dim

    def act(self, obs, deterministic=True):
        return np.full(self.act_dim, -0.2, dtype=np.float32)

    def shielded_act(self, obs):
        return self.act(obs), {"shield_used": False}

    def barrier(self, obs):
        return np.array([0.4])
