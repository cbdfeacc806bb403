"""Training a TD3 agent on any gymnasium-style environment: the loop, noise-free evaluation, the history."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from akhcfs_sumo.agents.td3 import TD3Agent


@dataclass
class TrainHistory:
    """What :func:`train_on_env` records."""

    episode_end_steps: list[int] = field(default_factory=list)
    """env step (1-based count) at which each training episode ended"""
    episode_returns: list[float] = field(default_factory=list)
    """undiscounted return of each training episode (with exploration)"""
    episode_lengths: list[int] = field(default_factory=list)
    """length of each training episode [steps]"""
    eval_steps: list[int] = field(default_factory=list)
    """env step after which each evaluation ran"""
    eval_returns: list[list[float]] = field(default_factory=list)
    """noise-free returns of every evaluation episode, per evaluation"""
    eval_mean: list[float] = field(default_factory=list)
    """mean noise-free return per evaluation"""
    steps: int = 0
    """training env steps run"""
    wall_time_s: float = 0.0
    """total wall time, evaluations included [s]"""
    train_time_s: float = 0.0
    """wall time without evaluations [s]"""
    steps_per_second: float = 0.0
    """training throughput, env steps (with their gradient updates) per second of train_time_s"""
    stopped_early: bool = False
    """a callback asked to stop"""

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return dataclasses.asdict(self)


def evaluate(env: Any, agent: TD3Agent, episodes: int = 10, seed: int | None = 10_000,
             max_steps: int = 1_000_000) -> list[float]:
    """Noise-free returns of ``episodes`` episodes; episode i resets with ``seed + i`` (same starts each call)."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=None if seed is None else seed + i)
        total, n = 0.0, 0
        while True:
            obs, r, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
            total += float(r)
            n += 1
            if terminated or truncated or n >= max_steps:
                break
        returns.append(total)
    return returns


def train_on_env(env: Any, agent: TD3Agent, total_steps: int, eval_env: Any | None = None,
                 eval_every: int = 5000, eval_episodes: int = 10, callback: Callable[..., Any] | None = None,
                 seed: int | None = None, eval_seed: int = 10_000) -> TrainHistory:
    """Train ``agent`` for ``total_steps`` steps of a gymnasium env (reset with ``seed``, default cfg.seed).

    Terminal flags: ``terminated`` is stored as terminal, ``truncated`` (time limit) is not, and the
    stored next observation is the one the step returned. Every ``eval_every`` steps (and at the end), if
    ``eval_env`` is given, runs :func:`evaluate` noise-free with seeds ``eval_seed + i``. ``callback(step,
    agent, history)`` is called after every episode and every evaluation; returning ``False`` stops.
    """
    hist = TrainHistory()
    t0 = time.perf_counter()
    eval_time = 0.0
    obs, _ = env.reset(seed=agent.cfg.seed if seed is None else seed)
    ep_ret, ep_len = 0.0, 0
    stop = False
    for t in range(1, total_steps + 1):
        a = agent.act(obs, explore=True)
        next_obs, r, terminated, truncated, _ = env.step(a)
        agent.observe(obs, a, r, next_obs, terminated)
        agent.maybe_update()
        ep_ret += float(r)
        ep_len += 1
        hist.steps = t
        if terminated or truncated:
            hist.episode_end_steps.append(t)
            hist.episode_returns.append(ep_ret)
            hist.episode_lengths.append(ep_len)
            obs, _ = env.reset()
            ep_ret, ep_len = 0.0, 0
            if callback is not None and callback(t, agent, hist) is False:
                stop = True
        else:
            obs = next_obs
        if eval_env is not None and (t % eval_every == 0 or (t == total_steps and not hist.eval_steps)):
            te = time.perf_counter()
            rets = evaluate(eval_env, agent, eval_episodes, eval_seed)
            eval_time += time.perf_counter() - te
            hist.eval_steps.append(t)
            hist.eval_returns.append(rets)
            hist.eval_mean.append(float(np.mean(rets)))
            if callback is not None and callback(t, agent, hist) is False:
                stop = True
        if stop:
            hist.stopped_early = True
            break
    hist.wall_time_s = time.perf_counter() - t0
    hist.train_time_s = hist.wall_time_s - eval_time
    hist.steps_per_second = hist.steps / hist.train_time_s if hist.train_time_s > 0 else 0.0
    return hist
