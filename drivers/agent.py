"""Agent-type drivers: a trained checkpoint (with the test-time risk shield) and the rule-based IDM.

Both decide once per decision interval (`spec.decision_interval`, the interval the agents were trained
with) and hold the action over the simulation steps in between, exactly as `DrivingEnv` does, so an agent
driving the app behaves as it did in training and evaluation.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Protocol

import numpy as np

from drivers.base import DecisionHold, DriverOutput, DriverStatus
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec


def _plain(value: Any) -> Any:
    """Shield info as JSON-able values (numbers, lists, dicts) for the recorder."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if hasattr(value, "detach"):
        value = value.detach().cpu().numpy()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


class AgentDriver:
    """A trained agent (any method, via `gtr2l.agents.load_agent`) driving deterministically.

    With `shield` (the default) an agent that has the paper's test-time risk shield (`shielded_act`, GTR2L)
    uses it: when the chosen action's predicted risk exceeds the threshold, the lowest-risk perturbed
    candidate replaces it. Methods without a world model act plainly.
    """

    name = "agent"
    human = False

    def __init__(self, spec: ScenarioSpec, checkpoint: str | Path | None = None, agent=None, shield: bool = True):
        if agent is None:
            from gtr2l.agents import load_agent

            if checkpoint is None:
                from gtr2l.errors import UserError

                raise UserError(
                    "the agent driver needs a checkpoint; pass --checkpoint PATH (written by `main.py train`)"
                )
            agent = load_agent(checkpoint, spec)
        self.agent = agent
        self.checkpoint = None if checkpoint is None else Path(checkpoint)
        self.spec = spec
        self.shield = bool(shield) and hasattr(agent, "shielded_act")
        self.hold = DecisionHold()
        self.last_info: dict[str, Any] = {}

    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.hold.reset()

    def handle_event(self, event) -> None:
        pass

    def decide(self, obs: np.ndarray) -> np.ndarray:
        if self.shield:
            action, info = self.agent.shielded_act(obs)
            self.last_info = _plain(info or {})
        else:
            action = self.agent.act(obs, deterministic=True)
            self.last_info = {}
        return np.clip(np.asarray(action, dtype=np.float32).reshape(-1), -1.0, 1.0)

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        decided = self.hold.due(frame.time)
        if decided:
            self.hold.hold(self.decide(obs), frame.time, self.spec.decision_interval)
        raw: dict[str, Any] = {"decided": decided, "shield": self.shield}
        if decided and self.last_info:
            raw["shield_info"] = self.last_info
        assert self.hold.action is not None  # (decided at the first frame)
        return DriverOutput(self.hold.action.copy(), raw)

    def status(self) -> DriverStatus:
        return DriverStatus(True, "")

    def close(self) -> None:
        pass


class _FramePolicy(Protocol):
    def act(self, frame: Frame, obs: np.ndarray) -> np.ndarray: ...


class _RuleDriver:
    """What the rule-based app drivers share: `self.policy` (anything with `act(frame, obs)`) decides once per
    decision interval and the action is held in between, as DrivingEnv holds it."""

    human = False
    spec: ScenarioSpec
    policy: _FramePolicy | None
    hold: DecisionHold

    def handle_event(self, event) -> None:
        pass

    def _held_action(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        decided = self.hold.due(frame.time)
        if decided:
            assert self.policy is not None, "the subclass sets its policy first"
            self.hold.hold(self.policy.act(frame, obs), frame.time, self.spec.decision_interval)
        assert self.hold.action is not None  # (decided at the first frame)
        return DriverOutput(self.hold.action.copy(), {"decided": decided})

    def status(self) -> DriverStatus:
        return DriverStatus(True, "")

    def close(self) -> None:
        pass


class IDMDriverAdapter(_RuleDriver):
    """The rule-based IDM baseline (`gtr2l.agents.idm.IDMDriver`) as an app driver."""

    name = "idm"

    def __init__(self, spec: ScenarioSpec, **params) -> None:
        import dataclasses

        from gtr2l.agents.idm import IDMDriver, IDMParams
        from gtr2l.errors import UserError

        valid = [f.name for f in dataclasses.fields(IDMParams)]
        unknown = sorted(set(params) - set(valid))
        if unknown:
            raise UserError(f"the idm driver has no option(s) {', '.join(unknown)}; valid: {', '.join(valid)}")
        self.spec = spec
        self.params = IDMParams(**params)
        self.policy = IDMDriver(spec, self.params)
        self.hold = DecisionHold()

    def reset(self, spec: ScenarioSpec) -> None:
        from gtr2l.agents.idm import IDMDriver

        self.spec = spec
        self.policy = IDMDriver(spec, self.params)
        self.hold.reset()

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        return self._held_action(frame, obs)


class ReferenceDriverAdapter(_RuleDriver):
    """The reference driver (`gtr2l.agents.reference.ReferenceDriver`, the ground-truth gap-acceptance driver
    that certifies a scenario passable) as an app driver, deciding once per decision interval like IDM. It reads
    the RoadMap, which the session hands it (`road_map`) before each reset."""

    name = "reference"

    def __init__(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.road_map = None
        self.policy = None
        self.hold = DecisionHold()

    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.policy = None  # built at the first frame, from the map of this episode's scenario
        self.hold.reset()

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        from gtr2l.agents.reference import ReferenceDriver
        from gtr2l.errors import UserError

        if self.policy is None:
            if self.road_map is None:
                raise UserError("the reference driver needs the scenario's road map; run it in a Session")
            self.policy = ReferenceDriver(self.spec, self.road_map)
        return self._held_action(frame, obs)
