"""The TD3 hyperparameters (:class:`TD3Config`) and the checkpoint format's identifiers."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from akhcfs_sumo.config import from_dict
from akhcfs_sumo.errors import ConfigError

CHECKPOINT_FORMAT = "akhcfs_sumo.td3"
"""value of the ``format`` key of every TD3 checkpoint"""
CHECKPOINT_VERSION = 1
"""version of the checkpoint layout written by :meth:`TD3Agent.save`"""

Activation = Literal["tanh", "relu"]
ACTIVATIONS = ("tanh", "relu")
"""the hidden activations the networks support"""



@dataclass(frozen=True)
class TD3Config:
    """TD3 hyperparameters (defaults: the paper's Table 2, SpinningUp's td3 defaults for the rest)."""

    actor_hidden: tuple[int, ...] = (32, 16)
    """actor hidden layer widths [units] (Section 4.2: 32 and 16)"""
    actor_activation: Activation = "tanh"
    """activation of the actor's hidden layers (Section 4.2: tanh); the output layer is always tanh"""
    critic_hidden: tuple[int, ...] = (64, 64)
    """hidden widths of each twin critic [units] (the paper gives none; see docs/td3.md)"""
    critic_activation: Activation = "relu"
    """activation of the critics' hidden layers (the output layer is linear)"""
    buffer_size: int = 20000
    """replay memory capacity [transitions] (Table 2: Memory_size; SpinningUp: replay_size)"""
    actor_lr: float = 1e-3
    """Adam learning rate of the actor [-] (Table 2: learning rate; SpinningUp: pi_lr)"""
    critic_lr: float = 1e-3
    """Adam learning rate of the twin critics [-] (Table 2: learning rate; SpinningUp: q_lr)"""
    batch_size: int = 100
    """mini-batch size of one gradient step [transitions] (SpinningUp default)"""
    gamma: float = 0.99
    """discount factor per environment step [-]"""
    tau: float = 0.005
    """Polyak coefficient of the target update, target <- (1 - tau) target + tau online [-] (1 - polyak)"""
    act_noise: float = 0.1
    """std of the Gaussian exploration noise, as a fraction of the action half-range [-] (Table 2)"""
    target_noise: float = 0.2
    """std of the target-policy smoothing noise, as a fraction of the action half-range [-] (Table 2)"""
    noise_clip: float = 0.5
    """the smoothing noise is clipped to +-noise_clip, as a fraction of the action half-range [-]"""
    policy_delay: int = 2
    """the actor and all target networks are updated once every policy_delay critic updates [updates]"""
    start_steps: int = 10000
    """the first start_steps exploring actions are uniform random over the bounds [env steps]"""
    update_after: int = 1000
    """no gradient step before this many transitions are stored [env steps]"""
    update_every: int = 50
    """every update_every env steps, run update_every gradient steps (1: one step per env step) [env steps]"""
    seed: int = 0
    """seed of every random stream of the agent (initial weights, noises, warm-up actions, replay sampling)"""

    def __post_init__(self) -> None:
        """Range checks; ConfigError naming the key."""
        for name in ("actor_hidden", "critic_hidden"):
            v = getattr(self, name)
            if len(v) == 0 or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in v):
                raise ConfigError(f"config key '{name}': expected a non-empty list of positive integers, got {v!r}")
        for name in ("actor_activation", "critic_activation"):
            if getattr(self, name) not in ACTIVATIONS:
                raise ConfigError(f"config key '{name}': {getattr(self, name)!r} is not one of {list(ACTIVATIONS)}")
        for name in ("buffer_size", "batch_size", "policy_delay", "update_every"):
            if getattr(self, name) < 1:
                raise ConfigError(f"config key '{name}': must be >= 1, got {getattr(self, name)}")
        for name in ("start_steps", "update_after"):
            if getattr(self, name) < 0:
                raise ConfigError(f"config key '{name}': must be >= 0, got {getattr(self, name)}")
        for name in ("actor_lr", "critic_lr"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"config key '{name}': must be > 0, got {getattr(self, name)}")
        for name in ("act_noise", "target_noise", "noise_clip"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"config key '{name}': must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"config key 'gamma': must be in (0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"config key 'tau': must be in (0, 1], got {self.tau}")
        if self.seed < 0:
            raise ConfigError(f"config key 'seed': must be >= 0, got {self.seed}")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> TD3Config:
        """Build from a mapping; unknown keys and wrong types raise ConfigError naming the key."""
        return from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists), accepted back by :meth:`from_dict`."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}




