"""The one gymnasium environment class, shared by all six scenarios.

A backend yields one Frame per simulation step; this class holds the agent's action for one decision interval
(`spec.decision_interval`, 0.5 s by default), builds the observation, reward and cost from the Frames, and ends
the episode on collision, goal or time limit. A red-light violation costs 1 but does not end the episode.

``info`` carries ``cost``, ``events`` (every event of the interval, as dicts), ``frame`` (the last Frame),
``collision`` / ``violation`` / ``goal`` flags for this step, and ``episode`` flags accumulated so far
(``success`` means goal reached with no collision and no violation).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import gymnasium as gym
import numpy as np

from gtr2l.scenarios.frame import COLLISION, GOAL, RED_LIGHT, Control, Event, Frame, RoadMap
from gtr2l.scenarios.observation import ObservationLayout, build_observation
from gtr2l.scenarios.reward import StepOutcome, outcome
from gtr2l.scenarios.spec import Backend, ScenarioSpec


def action_to_control(action: np.ndarray, spec: ScenarioSpec) -> Control:
    """Map a normalised action in [-1, 1]^d to physical units: acc = a0 * a_max; L from a1 in thirds."""
    # As Python floats (exactly the float64 values; tolist skips building a float64 array for a float action).
    if isinstance(action, np.ndarray) and action.dtype.kind == "f":
        a = action.ravel().tolist()
    else:
        a = np.asarray(action, dtype=np.float64).ravel().tolist()
    lane = 0
    if spec.lane_change:  # clipping a1 to [-1, 1] would not change these comparisons
        lane = 1 if a[1] > 1.0 / 3.0 else (-1 if a[1] < -1.0 / 3.0 else 0)
    # Python's min/max on the one scalar clip as np.clip does (NaN stays NaN) at a fraction of its cost.
    return Control(accel=min(max(a[0], -1.0), 1.0) * spec.a_max, lane_change=lane)


def control_to_action(control: Control, spec: ScenarioSpec) -> np.ndarray:
    """Inverse of `action_to_control` (used by rule-based and human drivers)."""
    acc = float(np.clip(control.accel / spec.a_max, -1.0, 1.0))
    if spec.lane_change:
        return np.array([acc, 0.67 * control.lane_change], dtype=np.float32)
    return np.array([acc], dtype=np.float32)


def new_episode_flags() -> dict[str, bool]:
    return {"collision": False, "violation": False, "goal": False, "success": False}


class IntervalResult(NamedTuple):
    """Reward, cost, event flags and termination of one decision interval (a NamedTuple: built every step)."""

    outcome: StepOutcome
    collision: bool
    violation: bool
    goal: bool
    terminated: bool
    truncated: bool


def close_interval(frame: Frame, events, spec: ScenarioSpec, episode: dict[str, bool]) -> IntervalResult:
    """Score a decision interval that ended in `frame` with these events; updates `episode` flags in place.

    Shared by DrivingEnv and the app's step-by-step session so both score a drive the same way.
    """
    kinds = [e.kind for e in events] if events else ()  # most intervals have none
    collision, violation, goal = COLLISION in kinds, RED_LIGHT in kinds, GOAL in kinds
    result = outcome(frame, spec, collision, violation, goal)
    episode["collision"] |= collision
    episode["violation"] |= violation
    episode["goal"] |= goal and not collision
    episode["success"] = episode["goal"] and not episode["collision"] and not episode["violation"]
    terminated = collision or goal
    truncated = not terminated and frame.time >= spec.time_limit - 1e-9
    return IntervalResult(result, collision, violation, goal, terminated, truncated)


class DrivingEnv(gym.Env):
    """Scenario `spec` on its backend, with the paper's observation, action, reward and cost."""

    metadata = {"render_modes": []}

    def __init__(self, spec: ScenarioSpec, flow: str | None = None, backend: Backend | None = None, **options):
        flow = spec.flows[0] if flow is None else str(flow)
        self.scenario = spec
        self.flow = flow
        self.layout = ObservationLayout.for_spec(spec)
        self.backend = backend if backend is not None else spec.make_backend(flow=flow, **{**spec.options, **options})
        self.observation_space = gym.spaces.Box(-1.5, 1.5, shape=(spec.obs_dim,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(spec.act_dim,), dtype=np.float32)
        self._sim_steps_per_decision = max(1, round(spec.decision_interval / self.backend.dt))
        self.frame: Frame | None = None
        self._episode: dict[str, bool] = {}

    # -- gymnasium API -------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self.seed_used = int(seed)
        self.frame = self.backend.reset(self.seed_used)
        self._episode = new_episode_flags()
        return self.observe(self.frame), self._info(self.frame, (), 0.0, False, False, False)

    def step(self, action):
        assert self.frame is not None, "call reset() first"
        control = action_to_control(action, self.scenario)
        n = self._sim_steps_per_decision
        advance = getattr(self.backend, "advance", None)
        if advance is not None:  # the whole interval in one call (see Backend in spec.py)
            frame, events = advance(control, n)
        else:
            frame, events = self._step_interval(control, n)
        self.frame = frame
        res = close_interval(frame, events, self.scenario, self._episode)
        info = self._info(frame, events, res.outcome.cost, res.collision, res.violation, res.goal)
        info["task_reward"] = res.outcome.task_reward
        return self.observe(frame), float(res.outcome.reward), bool(res.terminated), bool(res.truncated), info

    def close(self):
        self.backend.close()

    # -- helpers ---------------------------------------------------------------------------------------
    def _step_interval(self, control: Control, n: int) -> tuple[Frame, list[Event]]:
        """Up to n backend steps (fewer after a collision or the goal): the last Frame and every event."""
        events: list[Event] = []
        frame = self.frame
        assert frame is not None, "call reset() first"
        partial = getattr(self.backend, "partial_frames", False)
        step: Callable[..., Frame] = self.backend.step  # with `partial_frames` it also takes observe=
        for k in range(n):
            # Frames inside the interval are read only for their events: a backend with `partial_frames` may
            # then skip listing the road users far from the ego (see Backend in spec.py).
            frame = step(control, observe=False) if partial and k < n - 1 else step(control)
            if frame.events:  # most steps have none, and then nothing below can be true
                events.extend(frame.events)
                if frame.collided or frame.reached_goal:
                    break
        return frame, events

    def observe(self, frame: Frame) -> np.ndarray:
        return build_observation(frame, self.scenario)

    def road_map(self) -> RoadMap:
        return self.backend.road_map()

    def _info(self, frame, events, cost, collision, violation, goal) -> dict[str, Any]:
        return {
            "cost": float(cost),
            "events": [
                {"kind": e.kind, "detail": e.detail, "actor_id": e.actor_id, "time": frame.time} for e in events
            ],
            "collision": collision,
            "violation": violation,
            "goal": goal,
            "episode": dict(self._episode),
            "frame": frame,
            "seed": getattr(self, "seed_used", None),
        }
