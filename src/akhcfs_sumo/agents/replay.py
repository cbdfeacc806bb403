"""Preallocated numpy replay buffer with one-row transitions and batched index sampling.

Each transition is one float32 row ``[obs | act | reward | next_obs | terminated]`` of a single
``(capacity, 2 * obs_dim + act_dim + 2)`` array, so a whole burst of mini-batches is gathered with one
``np.take`` and handed to torch without a copy (``torch.from_numpy``). ``obs | act`` are adjacent, so the
critic's input ``(s, a)`` is a strided view of the gathered rows and needs no concatenation.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


class ReplayBuffer:
    """Ring buffer of the last ``capacity`` transitions (actions stored normalised to [-1, 1])."""

    def __init__(self, obs_dim: int, act_dim: int, capacity: int) -> None:
        """Allocate ``capacity`` rows for ``obs_dim``-dimensional observations and ``act_dim`` actions."""
        if obs_dim < 1 or act_dim < 1 or capacity < 1:
            raise ValueError(f"ReplayBuffer needs positive sizes, got obs_dim={obs_dim}, act_dim={act_dim}, "
                             f"capacity={capacity}")
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.capacity = int(capacity)
        self.width = 2 * self.obs_dim + self.act_dim + 2
        o, a = self.obs_dim, self.act_dim
        # column slices of one row
        self.sl_obs = slice(0, o)
        self.sl_obs_act = slice(0, o + a)
        self.sl_act = slice(o, o + a)
        self.col_rew = o + a
        self.sl_next_obs = slice(o + a + 1, 2 * o + a + 1)
        self.col_done = 2 * o + a + 1
        self.data = np.zeros((self.capacity, self.width), dtype=np.float32)
        self.ptr = 0
        """index of the row the next transition is written to"""
        self.size = 0
        """number of valid rows"""

    def __len__(self) -> int:
        """Number of stored transitions."""
        return self.size

    def add(self, obs: np.ndarray, act_norm: np.ndarray, reward: float, next_obs: np.ndarray,
            terminated: bool) -> None:
        """Store one transition; ``terminated`` only for a true terminal state (never a time-limit cut)."""
        row = self.data[self.ptr]
        row[self.sl_obs] = obs
        row[self.sl_act] = act_norm
        row[self.col_rew] = reward
        row[self.sl_next_obs] = next_obs
        row[self.col_done] = 1.0 if terminated else 0.0
        self.ptr = (self.ptr + 1) % self.capacity
        if self.size < self.capacity:
            self.size += 1

    def sample(self, rng: np.random.Generator, n_batches: int, batch_size: int) -> torch.Tensor:
        """``n_batches`` mini-batches (uniform, with replacement) as one ``(n, batch, width)`` float32 tensor."""
        if self.size == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        idx = rng.integers(0, self.size, size=n_batches * batch_size)
        rows = np.take(self.data, idx, axis=0)
        return torch.from_numpy(rows).view(n_batches, batch_size, self.width)

    def state_dict(self) -> dict[str, Any]:
        """Checkpoint content: the filled rows only (as a tensor), the write pointer and the fill level."""
        return {"data": torch.from_numpy(self.data[: self.size].copy()), "ptr": self.ptr, "size": self.size,
                "capacity": self.capacity, "width": self.width}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state_dict` wrote; ValueError on any inconsistency."""
        size, ptr = int(state["size"]), int(state["ptr"])
        data = state["data"]
        if int(state["capacity"]) != self.capacity or int(state["width"]) != self.width:
            raise ValueError(f"replay buffer of capacity {state['capacity']} and row width {state['width']}, "
                             f"expected {self.capacity} and {self.width}")
        if not isinstance(data, torch.Tensor) or tuple(data.shape) != (size, self.width):
            raise ValueError(f"replay data of shape {getattr(data, 'shape', None)}, expected ({size}, {self.width})")
        if not 0 <= size <= self.capacity or not 0 <= ptr < self.capacity:
            raise ValueError(f"replay pointer {ptr} / size {size} outside capacity {self.capacity}")
        self.data[:] = 0.0
        self.data[:size] = data.to(torch.float32).numpy()
        self.size, self.ptr = size, ptr
