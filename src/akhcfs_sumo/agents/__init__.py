"""Reinforcement-learning agents: TD3 (environment-agnostic) and its training helpers."""

from akhcfs_sumo.agents.networks import NumpyActor
from akhcfs_sumo.agents.replay import ReplayBuffer
from akhcfs_sumo.agents.td3 import TD3Agent, configure_torch
from akhcfs_sumo.agents.td3_config import TD3Config
from akhcfs_sumo.agents.training import (
    BestCheckpoint,
    OneRow,
    PolicySnapshots,
    TrainHistory,
    evaluate,
    explore_step,
    train_on_env,
)

__all__ = [
    "BestCheckpoint",
    "NumpyActor",
    "OneRow",
    "PolicySnapshots",
    "ReplayBuffer",
    "TD3Agent",
    "TD3Config",
    "TrainHistory",
    "configure_torch",
    "evaluate",
    "explore_step",
    "train_on_env",
]
