"""Gymnasium environments of the car-following task, registered as ``akhcfs/CarFollowing-v0``.

``import akhcfs_sumo.envs`` registers them (gymnasium also finds them through the package's
``gymnasium.envs`` entry point), then ``gymnasium.make("akhcfs/CarFollowing-v0")``.
"""

from __future__ import annotations

import gymnasium

ENV_ID = "akhcfs/CarFollowing-v0"


def register_envs() -> None:
    """Register the environments with gymnasium (idempotent)."""
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(id=ENV_ID, entry_point="akhcfs_sumo.envs.car_following:CarFollowingEnv")


register_envs()
