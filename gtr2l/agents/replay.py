"""Replay buffers: the real experience buffer D and the imagined (world-model) buffer D' of Algorithm 1.

They live under agents/, below training/ (as SB3 keeps its buffers in `common/` below the algorithms): each
agent owns its buffers, and the training loop only drives the agent.

One ring-buffer class serves both: it holds named float32 columns (``obs``, ``act``, ``rew``, ...) of fixed
widths, so D stores (s, a, r, c, s', done) and D' stores (s^m, a^m, c^m, s^{m+1}, f) without two copies of the
same code. Sampling takes the caller's ``numpy.random.Generator`` so a run is reproducible and resumable: the
generator's state is checkpointed by the agent, the buffer's contents by ``state_dict``.

``state_dict`` holds torch tensors and ints only, so checkpoints load with ``torch.load(weights_only=True)``.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
import torch


class ReplayBuffer:
    """A fixed-capacity FIFO of transitions with named columns; the oldest rows are overwritten when full."""

    def __init__(self, capacity: int, columns: Mapping[str, int]):
        if capacity <= 0:
            raise ValueError(f"replay capacity must be positive, got {capacity}")
        self.capacity = int(capacity)
        self.columns = dict(columns)
        self.data = {name: np.zeros((self.capacity, width), dtype=np.float32) for name, width in self.columns.items()}
        self.size = 0  # rows filled
        self.head = 0  # next row to write

    def __len__(self) -> int:
        return self.size

    def add(self, **row: np.ndarray | float) -> None:
        """Append one transition; every column must be given."""
        self.add_batch(**{k: np.asarray(v, dtype=np.float32).reshape(1, -1) for k, v in row.items()})

    def add_batch(self, **rows: np.ndarray | torch.Tensor) -> None:
        """Append n transitions given as [n, width] arrays (or tensors) per column."""
        missing = set(self.columns) - set(rows)
        if missing:
            raise KeyError(f"missing replay columns: {sorted(missing)}")
        arrays = {k: _as_numpy(rows[k]).reshape(len(_as_numpy(rows[k])), self.columns[k]) for k in self.columns}
        n = len(next(iter(arrays.values())))
        if n == 0:
            return
        if n > self.capacity:  # keep only the newest rows that fit
            arrays = {k: v[-self.capacity :] for k, v in arrays.items()}
            n = self.capacity
        idx = (self.head + np.arange(n)) % self.capacity
        for k, v in arrays.items():
            self.data[k][idx] = v
        self.head = int((self.head + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """A uniform random mini-batch (with replacement) as a dict of [batch, width] arrays."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=batch_size)
        return {k: v[idx] for k, v in self.data.items()}

    def latest(self, n: int) -> dict[str, np.ndarray]:
        """The newest min(n, size) rows, oldest first (e.g. the recent data a world model is fitted on)."""
        n = min(int(n), self.size)
        idx = (self.head - n + np.arange(n)) % self.capacity
        return {k: v[idx] for k, v in self.data.items()}

    def clear(self) -> None:
        self.size = 0
        self.head = 0

    # -- checkpointing ---------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """The filled rows in storage order plus the write head, as tensors (exact: resumed sampling picks
        the same rows as an uninterrupted run; safe for ``weights_only`` loading)."""
        return {
            "capacity": self.capacity,
            "columns": dict(self.columns),
            "size": self.size,
            "head": self.head,
            "data": {k: torch.from_numpy(v[: self.size].copy()) for k, v in self.data.items()},
        }

    def load_state_dict(self, state: dict) -> None:
        if dict(state["columns"]) != self.columns:
            raise ValueError(f"replay columns differ: checkpoint {state['columns']} vs buffer {self.columns}")
        if int(state["capacity"]) != self.capacity:
            raise ValueError(f"replay capacity differs: checkpoint {state['capacity']} vs buffer {self.capacity}")
        self.size, self.head = int(state["size"]), int(state["head"])
        for k in self.columns:
            self.data[k][: self.size] = state["data"][k].numpy()


def _as_numpy(x) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float32)
