"""The paper's reward and cost (§IV-B), computed from Frames only.

r_v = v_ego / omega1;  r = r_v + (100 at the goal, else -log(1 + d_goal / d_max))  [goal scenarios];
c = c_collision + c_violation (each 0 or 1);  the training reward is r~ = r - c.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

GOAL_BONUS = 100.0


class StepOutcome(NamedTuple):
    """One decision step's reward and cost (a NamedTuple: built every step, cheaper than a frozen dataclass)."""

    reward: float  # r~ = r - c, what the agent is trained on
    task_reward: float  # r, before the cost is subtracted
    cost: float  # c = c_collision + c_violation
    collision: bool
    violation: bool
    goal: bool


def speed_reward(speed: float, spec: ScenarioSpec) -> float:
    return speed / spec.omega1


def navigation_reward(frame: Frame, spec: ScenarioSpec, goal: bool) -> float:
    if goal:
        return GOAL_BONUS
    return -math.log(1.0 + min(max(frame.goal_distance, 0.0), spec.d_max) / spec.d_max)


def outcome(frame: Frame, spec: ScenarioSpec, collision: bool, violation: bool, goal: bool) -> StepOutcome:
    """Reward and cost of one decision step that ended in `frame` with these events in its interval."""
    r = speed_reward(frame.ego.speed, spec)
    if spec.goal_reward:
        r += navigation_reward(frame, spec, goal)
    c = float(collision) + float(violation)
    return StepOutcome(r - c, r, c, collision, violation, goal)
