"""The platoon-model backend: the co-simulation's physics in Python instead of SUMO (training, tests, lookahead).

It moves the platoon with :func:`~akhcfs_sumo.vehicles.platoon.move_platoon`, the same formulas the SUMO
comparison in ``tests/test_cosim.py`` holds to SUMO within 1e-9 m over whole events.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.vehicles.platoon import PlatoonState, move_platoon, platoon_params


class ModelBackend:
    """Steps the platoon with the platoon model (humans by SUMO's IDM, AV speeds given, Euler positions).

    With ``head_x``/``head_v`` given, the head's state is overwritten from them after every step (to feed the
    model SUMO's actual head trajectory in the exactness test).
    """

    road_length = math.inf
    """the model's road has no end"""

    def __init__(self, cfg: Config, head_x: np.ndarray | None = None, head_v: np.ndarray | None = None) -> None:
        self.cfg = cfg
        self.params = platoon_params(cfg)
        self.head_x = head_x
        self.head_v = head_v

    def reset(self, state: PlatoonState, scenario: str) -> None:
        """Nothing to start; the state is the model's state."""
        if self.head_x is not None and self.head_v is not None:
            state.x[0] = float(self.head_x[0])
            state.v[0] = float(self.head_v[0])

    def step(self, state: PlatoonState, head_v_next: float, v_next: list[float]) -> bool:
        """One model step: the head's and the AVs' next speeds given, humans by IDM, Euler positions."""
        vn = list(v_next)
        vn[0] = head_v_next
        move_platoon(state.x, state.v, state.a, state.is_av, vn, self.params)
        state.k += 1
        if self.head_x is not None and self.head_v is not None:
            state.x[0] = float(self.head_x[state.k])
            state.v[0] = float(self.head_v[state.k])
        return False

    def place_head(self, state: PlatoonState, x: float) -> None:
        """The head's front bumper to ``x`` (the model holds no other state).

        With ``head_x`` given the head stays where that trajectory puts it (it already holds the jump).
        """
        if self.head_x is None:
            state.x[0] = float(x)

    def colliding_followers(self) -> list[int]:
        """The model reports no collisions itself (the run checks gaps)."""
        return []

    def energy(self) -> dict[str, Any] | None:
        """The model has no emission model."""
        return None

    def close(self) -> None:
        """Nothing to close."""
