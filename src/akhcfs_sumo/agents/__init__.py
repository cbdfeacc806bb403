"""Reinforcement-learning agents: TD3 (environment-agnostic) and its training helpers."""

from akhcfs_sumo.agents.replay import ReplayBuffer
from akhcfs_sumo.agents.td3 import (
    NumpyActor,
    TD3Agent,
    TD3Config,
    TrainHistory,
    evaluate,
    numpy_actor_forward,
    train_on_env,
)

__all__ = [
    "NumpyActor",
    "ReplayBuffer",
    "TD3Agent",
    "TD3Config",
    "TrainHistory",
    "evaluate",
    "numpy_actor_forward",
    "train_on_env",
]
