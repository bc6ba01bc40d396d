"""What the world model needs to know about the observation vector: where distances and speeds live."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import torch


@dataclass(frozen=True)
class StateSemantics:
    """Indices and scales of the features that κ (Eq. 10) and the barrier (Eq. 14) read.

    speed feature f <-> (f + 1) * v_max m/s; distance feature d <-> (d + 1) / 2 * sensor_range metres.
    `distance_indices[i]` and `speed_indices[i]` describe the same road user (sector i). Without speed
    indices (a synthetic system) κ is u1; without distance indices the barrier adjusts nothing.
    """

    distance_indices: tuple[int, ...] = ()
    speed_indices: tuple[int, ...] = ()
    ego_speed_index: int | None = None
    v_max: float = 1.0
    sensor_range: float = 1.0

    def __post_init__(self) -> None:
        if self.speed_indices and self.distance_indices and len(self.speed_indices) != len(self.distance_indices):
            raise ValueError("StateSemantics: speed_indices and distance_indices must describe the same users")

    @staticmethod
    def from_layout(layout: Any) -> "StateSemantics":
        """From a `gtr2l.scenarios.observation.ObservationLayout` (duck-typed, so models stay simulator-free)."""
        return StateSemantics(
            distance_indices=tuple(layout.distance_indices),
            speed_indices=tuple(layout.speed_indices),
            ego_speed_index=layout.speed_index,
            v_max=float(layout.v_max),
            sensor_range=float(layout.sensor_range),
        )

    def check(self, obs_dim: int) -> None:
        indices = [*self.distance_indices, *self.speed_indices]
        if self.ego_speed_index is not None:
            indices.append(self.ego_speed_index)
        bad = [i for i in indices if not 0 <= i < obs_dim]
        if bad:
            raise ValueError(f"StateSemantics indices {bad} are outside an observation of {obs_dim} features")

    # --- unit conversions -----------------------------------------------------------------------------------
    @cached_property
    def distance_index(self) -> torch.Tensor:
        """distance_indices as a tensor, built once (indexing with a list builds one on every call); built
        outside inference mode, or a first use inside it would make it unusable in autograd later."""
        with torch.inference_mode(False):
            return torch.tensor(self.distance_indices, dtype=torch.long)

    @cached_property
    def speed_index(self) -> torch.Tensor:
        with torch.inference_mode(False):
            return torch.tensor(self.speed_indices, dtype=torch.long)

    def distances_m(self, obs: torch.Tensor) -> torch.Tensor:
        """[B, users] metres of each sector's road user."""
        return (obs[..., self.distance_index] + 1.0) * (0.5 * self.sensor_range)

    def occupied(self, obs: torch.Tensor, range_fraction: float) -> torch.Tensor:
        """[B, users] bool: a road user is present (closer than range_fraction of the sensor range)."""
        return self.present(obs[..., self.distance_index], range_fraction)

    @staticmethod
    def present(distance_features: torch.Tensor, range_fraction: float) -> torch.Tensor:
        """`occupied` on the distance features themselves: d <-> (d + 1) / 2 · range metres, so "closer than
        range_fraction · range" is d < 2·range_fraction - 1 (no conversion to metres needed)."""
        return distance_features < 2.0 * range_fraction - 1.0

    # --- serialisation ---------------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "distance_indices": list(self.distance_indices),
            "speed_indices": list(self.speed_indices),
            "ego_speed_index": self.ego_speed_index,
            "v_max": self.v_max,
            "sensor_range": self.sensor_range,
        }

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "StateSemantics":
        return StateSemantics(
            distance_indices=tuple(int(i) for i in data["distance_indices"]),
            speed_indices=tuple(int(i) for i in data["speed_indices"]),
            ego_speed_index=None if data["ego_speed_index"] is None else int(data["ego_speed_index"]),
            v_max=float(data["v_max"]),
            sensor_range=float(data["sensor_range"]),
        )
