"""Small shared pieces for the world-model tests: a one-user state layout and synthetic systems."""

import numpy as np
import torch

from gtr2l.models import StateSemantics

# one road user: [d, v_other, v_ego, extra]; sensor range 200 m, v_max 10 m/s
ONE_USER = StateSemantics(distance_indices=(0,), speed_indices=(1,), ego_speed_index=2, v_max=10.0, sensor_range=200.0)


def dist_feature(metres: float) -> float:
    return 2.0 * metres / 200.0 - 1.0


def speed_feature(ms: float, v_max: float = 10.0) -> float:
    return ms / v_max - 1.0


def noisy_1d(n: int, noise: float, rng: np.random.Generator):
    """s' = s + 0.5 sin(3s) + 0.3 a + N(0, noise²), s and a uniform in [-1, 1]."""
    s = rng.uniform(-1, 1, (n, 1))
    a = rng.uniform(-1, 1, (n, 1))
    return s, a, s + 0.5 * np.sin(3 * s) + 0.3 * a + noise * rng.standard_normal((n, 1))


def reacting_pair(n: int, rng: np.random.Generator):
    """Two agents on a line: the ego moves by 0.5 a, the other reacts to where the ego *will* be.

    state (x_ego, x_other); x_ego' = x_ego + 0.5 a; x_other' = x_other + 0.5 tanh(5 (x_ego' - x_other)).
    """
    s = rng.uniform(-1, 1, (n, 2))
    a = rng.uniform(-1, 1, (n, 1))
    ego = s[:, :1] + 0.5 * a
    other = s[:, 1:] + 0.5 * np.tanh(5.0 * (ego - s[:, 1:]))
    return s, a, np.concatenate([ego, other], 1) + 0.01 * rng.standard_normal((n, 2))


def t(x) -> torch.Tensor:
    return torch.as_tensor(np.asarray(x), dtype=torch.float32)
