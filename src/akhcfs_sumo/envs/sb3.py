"""Stable-Baselines3's view of the all-AV vector env (needs the ``sb3`` extra: ``pip install -e '.[sb3]'``).

:class:`CarFollowingSB3VecEnv` is :class:`~akhcfs_sumo.envs.car_following.CarFollowingVecEnv` as an SB3 ``VecEnv``
(one slot per AV, each AV's own transition stored); it is imported only by its users, so the package runs without
Stable-Baselines3. An example: docs/gymnasium.md, section "The SB3 vector env (`akhcfs_sumo.envs.sb3`)".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from akhcfs_sumo.envs.car_following import CarFollowingVecEnv


class CarFollowingSB3VecEnv(VecEnv):  # type: ignore[misc,unused-ignore]  # VecEnv is Any without the sb3 extra
    """:class:`CarFollowingVecEnv` as a Stable-Baselines3 ``VecEnv``; keyword arguments go to it."""

    def __init__(self, **kwargs: Any) -> None:
        self.venv = CarFollowingVecEnv(**kwargs)
        super().__init__(self.venv.num_envs, self.venv.observation_space, self.venv.action_space)

    def reset(self) -> np.ndarray:
        """Start every platoon (seeded by the last :meth:`seed`, as SB3 does)."""
        seeds = getattr(self, "_seeds", None) or [None]
        obs = self.venv.reset(seed=seeds[0])
        self._reset_seeds()
        self.reset_infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions of every slot."""
        self.venv.step_async(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """Move every platoon one step: ``(obs, rewards, dones, infos)``."""
        return self.venv.step_wait()

    def close(self) -> None:
        """Release the platoon backends."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of the underlying environment, once per slot asked for."""
        return self.venv.get_attr(attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute of the underlying environment."""
        self.venv.set_attr(attr_name, value, indices)

    def env_method(self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any) -> list[Any]:
        """Call a method of the underlying environment once per slot asked for."""
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: Any, indices: Any = None) -> list[bool]:
        """No slot is wrapped."""
        return self.venv.env_is_wrapped(wrapper_class, indices)

    def get_images(self) -> Sequence[np.ndarray | None]:
        """No rendering."""
        return [None] * self.num_envs
