"""What distinguishes one scenario from another, as data (paper §IV-A/B, DESIGN.md §4)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

from gtr2l.scenarios.frame import Control, Frame, RoadMap


class Backend(Protocol):
    """A simulator behind the Frame. The only code that talks to SUMO or highway-env.

    It advances one simulation step (``dt`` seconds) per ``step`` call, so the gymnasium environment can hold
    an action over a decision interval and the app can drive it step by step in real time.

    Optional: a backend whose class sets ``partial_frames = True`` also accepts ``step(control, observe=False)``,
    after which the Frame may list only the road users near the ego (a Frame with an event stays complete).
    DrivingEnv uses it for the steps inside a decision interval, whose Frames it reads only for their events, so
    that the backend need not list every road user in range every simulation step.

    Optional: a backend with ``advance(control, steps) -> (Frame, events)`` runs a whole decision interval in
    one call: ``steps`` simulation steps, or fewer when one has a collision or the goal, returning the last
    step's complete Frame and the events of all of them, in order (what DrivingEnv would collect from the
    Frames of ``step``). DrivingEnv then uses it instead of calling ``step`` per simulation step.
    """

    dt: float

    def reset(self, seed: int) -> Frame:
        """Start a fresh episode; the same seed gives the same traffic."""

    def step(self, control: Control) -> Frame:
        """Apply the ego control for one simulation step and return the new Frame."""

    def road_map(self) -> RoadMap:
        """The static road network (valid after the first reset)."""

    def close(self) -> None:
        """Release the simulator."""


@dataclass(frozen=True)
class ScenarioSpec:
    """The paper's per-scenario settings; everything else (obs, reward, cost) is shared code."""

    name: str  # CLI name, e.g. "left-turn"
    env_id: str  # gymnasium id, e.g. "gtr2l/LeftTurn-v0"
    paper_index: int  # Scenario 1..6 of the paper
    description: str
    make_backend: Callable[..., Backend]  # (flow=..., **options) -> Backend
    flows: tuple[str, ...] = ("1", "2")  # valid `flow` options; the first is the default
    lane_change: bool = False  # action [acc, L] when True, [acc] otherwise
    has_goal_feature: bool = False  # d_goal in the observation (S3-S6)
    has_light_feature: bool = False  # (d_tl, z_tl) in the observation (S3-S4)
    omega1: float = 5.0  # speed-reward divisor: 10 for S1-S2, 5 otherwise
    goal_reward: bool = False  # +100 at goal / -log(1 + d_goal/d_max) otherwise (S3-S6)
    d_max: float = 500.0  # maximum goal distance, metres (normalises d_goal)
    v_max: float = 13.89  # speed that maps to 1.0 in DS and in the observation
    a_max: float = 3.0  # |acc| bound, m/s² (action 1.0 -> a_max)
    decision_interval: float = 0.5  # seconds the agent's action is held
    time_limit: float = 60.0  # simulated seconds per episode
    options: dict[str, Any] = field(default_factory=dict)  # extra backend kwargs
    sector_choice: str = "nearest"  # which road user fills an observation sector (observation.sector_users)
    sector_band: str = "straight"  # "straight" | "arc": the lane band on curves (observation.lateral_offset)
    # Bumped whenever the scenario's net, traffic or observation changes; checkpoints record the version they were
    # trained on (absent: 1), and the app says so when an agent was trained on an earlier one.
    version: int = 1

    @property
    def obs_dim(self) -> int:
        return 26 + int(self.has_goal_feature) + 2 * int(self.has_light_feature)

    @property
    def act_dim(self) -> int:
        return 2 if self.lane_change else 1
