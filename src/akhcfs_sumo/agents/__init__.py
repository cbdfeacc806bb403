"""Reinforcement-learning agents: TD3 (environment-agnostic) and its training helpers."""

from akhcfs_sumo.agents.networks import NumpyActor
from akhcfs_sumo.agents.replay import ReplayBuffer
from akhcfs_sumo.agents.td3 import TD3Agent
from akhcfs_sumo.agents.td3_config import TD3Config
from akhcfs_sumo.agents.training import TrainHistory, evaluate, train_on_env

__all__ = [
    "NumpyActor",
    "ReplayBuffer",
    "TD3Agent",
    "TD3Config",
    "TrainHistory",
    "evaluate",
    "train_on_env",
]
