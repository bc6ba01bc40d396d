"""Safety pieces shared by the constrained methods: the c* penalty (Eq. 21), reward bounds, the dual step
(Eq. 26) and the reward of an imagined state.

c* (paper Eq. 21, after SMBPO's horizon-limited safety condition):

    c* = (r̄ − r̲) / (γ^H (1 − γ)) + λ / γ^H − r̄ / (1 − γ)

With y = −c* as the target of an unsafe transition, any policy that reaches an unsafe state within H steps
scores below one that never does, whatever the rewards in between.

Reward bounds of a scenario are those of the task reward r (paper §IV-B, before the cost is subtracted:
unsafe transitions get −c* in place of their cost): r̄ = v_max / ω1 (driving at the speed limit) and
r̲ = −log 2 in goal scenarios (the goal-distance term at d_max), 0 otherwise (speed is never negative).
With these bounds c* is exactly SMBPO's condition: crashing within H steps scores below standing still
forever. The one-off +100 goal bonus is left out of r̄: it is paid once per episode, not per step, and
counting it would make c* ~10⁴ and swamp the critics.
"""

from __future__ import annotations

import math

import torch

from gtr2l.scenarios.observation import ObservationLayout
from gtr2l.scenarios.spec import ScenarioSpec


def c_star(r_max: float, r_min: float, gamma: float, horizon: int, lam: float = 0.0) -> float:
    """Eq. 21: the penalty target magnitude for unsafe transitions (the target is −c*)."""
    gh = gamma**horizon
    return (r_max - r_min) / (gh * (1.0 - gamma)) + lam / gh - r_max / (1.0 - gamma)


def reward_bounds(spec: ScenarioSpec | None) -> tuple[float, float]:
    """(r̄, r̲) of the task reward per decision step for `spec` (module docstring); (1, 0) without a scenario."""
    if spec is None:
        return 1.0, 0.0
    r_max = spec.v_max / spec.omega1
    r_min = -math.log(2.0) if spec.goal_reward else 0.0
    return r_max, r_min


def dual_step(lam: float, lr: float, violation: float) -> float:
    """Projected gradient step on a Lagrange multiplier: λ ← max(0, λ + lr·violation).

    For GTR2L's Eq. 26, J_d(λ) = E[λ (f₀ − f)], so dJ_d/dλ = f₀ − E[f] and descent gives violation = E[f] − f₀:
    λ grows while the mean risk exceeds f₀ and shrinks (to 0 at most) while it is below.
    """
    return max(0.0, lam + lr * violation)


class ObservationReward:
    """The paper's task reward r(s') recomputed from an (imagined) next observation.

    r = v_ego/ω1 (+ −log(1 + d_goal/d_max) in goal scenarios); the speed and goal distance are read back from
    their normalised features. Model-based baselines use it to give imagined transitions a reward, since the
    world model predicts the state change and the cost only. The goal bonus is not predicted.
    """

    def __init__(self, spec: ScenarioSpec):
        self.layout = ObservationLayout.for_spec(spec)
        self.spec = spec

    def __call__(self, next_obs: torch.Tensor) -> torch.Tensor:
        lay, spec = self.layout, self.spec
        speed = ((next_obs[..., lay.speed_index] + 1.0) * lay.v_max).clamp_min(0.0)
        r = speed / spec.omega1
        if spec.goal_reward and lay.goal_index is not None:
            d_goal = ((next_obs[..., lay.goal_index] + 1.0) * 0.5 * spec.d_max).clamp(0.0, spec.d_max)
            r = r - torch.log1p(d_goal / spec.d_max)
        return r
