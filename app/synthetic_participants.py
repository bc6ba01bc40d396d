"""Scripted stand-ins for a person, so a whole trial protocol runs headless in tests and demos.

They are app drivers (drivers/base.py's protocol) that say they are human (`human = True`): the session then
runs the agent in shadow and records them exactly as it records a keyboard or a wheel, and they act every
simulation step as a person's pedal does.

- `careful`: a ground-truth driver (`careful_policy`) seen through a person's limits: it reacts
  `reaction_delay` seconds late (the action applied now is the one decided from the frame that long ago) and
  its pedal carries Gaussian noise. Expected to drive about as safely as the agents.
- `reckless`: throttle to well above the speed limit and never brakes. Expected to collide often.

Noise comes from a generator seeded by the drive's seed and the participant, so a synthetic run repeats.
"""

from __future__ import annotations

import zlib
from collections import deque
from typing import TYPE_CHECKING

import numpy as np

from drivers.base import DriverOutput, DriverStatus, make_action
from gtr2l.scenarios.frame import Frame
from gtr2l.scenarios.spec import ScenarioSpec

if TYPE_CHECKING:
    from gtr2l.agents.reference import ReferenceDriver

KINDS = ("careful", "reckless")


def careful_policy(spec: ScenarioSpec, road_map) -> ReferenceDriver:
    """The ground-truth driver the careful participant imitates (anything with `control(frame) -> Control`)."""
    from gtr2l.agents.reference import ReferenceDriver

    return ReferenceDriver(spec, road_map)


class SyntheticParticipant:
    """A scripted participant (see the module docstring); `kind` is "careful" or "reckless"."""

    human = True
    road_map = None  # the session hands it over before each reset (the careful policy is built at the first frame)

    def __init__(
        self,
        spec: ScenarioSpec,
        kind: str = "careful",
        seed: int = 0,
        reaction_delay: float = 0.8,
        noise: float = 0.05,
        dt: float = 0.1,
    ) -> None:
        if kind not in KINDS:
            from gtr2l.errors import UserError

            raise UserError(f"unknown synthetic participant {kind!r}; choose one of: {', '.join(KINDS)}")
        self.kind, self.name = kind, f"synthetic-{kind}"
        self.seed, self.reaction_delay, self.noise, self.dt = seed, reaction_delay, noise, dt
        self.reset(spec)

    def reset(self, spec: ScenarioSpec) -> None:
        self.spec = spec
        self.policy: ReferenceDriver | None = None
        self.rng = np.random.default_rng(zlib.crc32(f"{self.kind}-{self.seed}".encode()))
        self.queue: deque[float] = deque([0.0] * max(0, round(self.reaction_delay / self.dt)))

    def handle_event(self, event) -> None:
        pass

    def pedal(self, frame: Frame) -> float:
        """This step's pedal in [-1, 1] before delay and noise."""
        if self.kind == "reckless":
            return 1.0 if frame.ego.speed < 1.4 * self.spec.v_max else 0.0
        if self.policy is None:
            self.policy = careful_policy(self.spec, self.road_map)
        return float(np.clip(self.policy.control(frame).accel / self.spec.a_max, -1.0, 1.0))

    def act(self, frame: Frame, obs: np.ndarray) -> DriverOutput:
        self.queue.append(self.pedal(frame))
        value = float(np.clip(self.queue.popleft() + self.rng.normal(0.0, self.noise), -1.0, 1.0))
        return DriverOutput(make_action(self.spec, value, 0), {"pedal": value, "synthetic": self.kind})

    def status(self) -> DriverStatus:
        return DriverStatus(True, "")

    def close(self) -> None:
        pass
