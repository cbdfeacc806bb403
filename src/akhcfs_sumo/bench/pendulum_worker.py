"""The workers of the TD3 benchmark on this package's agent (``akhcfs_sumo.bench.pendulum``), one per subprocess.

``python -m akhcfs_sumo.bench.pendulum_worker '{"kind": ..., "kwargs": ...}'`` runs one and prints its JSON result
on the last line of stdout.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import torch

import akhcfs_sumo.envs  # noqa: F401 (registers akhcfs/CarFollowing-v0 with gymnasium)
from akhcfs_sumo.agents import TD3Agent, TD3Config, configure_torch, train_on_env
from akhcfs_sumo.jit import warm_up


def setup_process() -> None:
    """The one-time set-up of a measurement's process, before anything is timed: one torch thread, numba's target.

    Every measurement runs single-threaded. The first compiled call of a process loads numba's target registries
    (:func:`akhcfs_sumo.jit.warm_up`, ~0.6 s): this package's TD3 makes it at its first action from the actor
    (after the random warm-up), so it landed in the timed training; the sweep workers do it in their initializer
    for the same reason. Stable-Baselines3's worker does the same set-up, which it does not need.
    """
    torch.set_num_threads(1)
    warm_up()


def _boxes(env: gym.Env[Any, Any]) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """The action and observation spaces of a continuous-control env."""
    return cast(gym.spaces.Box, env.action_space), cast(gym.spaces.Box, env.observation_space)


def worker_learn(cfg_dict: dict[str, Any], steps: int, eval_every: int, eval_episodes: int) -> dict[str, Any]:
    """One seeded learning run; returns the evaluation curve and timings."""
    setup_process()
    cfg = TD3Config.from_dict(cfg_dict)
    env = gym.make("Pendulum-v1")
    eval_env = gym.make("Pendulum-v1")
    space, obs = _boxes(env)
    configure_torch(threads=1, flush_denormal=True)  # as `akhcfs train` does (the agent itself changes neither)
    agent = TD3Agent(obs.shape[0], space.shape[0], space.low, space.high, cfg)
    hist = train_on_env(env, agent, steps, eval_env=eval_env, eval_every=eval_every, eval_episodes=eval_episodes,
                        seed=cfg.seed, eval_seed=10_000 + 1000 * cfg.seed)
    return {"seed": cfg.seed, "steps": hist.steps, "final_eval_mean": hist.eval_mean[-1],
            "final_eval_returns": hist.eval_returns[-1], "best_eval_mean": max(hist.eval_mean),
            "eval_steps": hist.eval_steps, "eval_mean": hist.eval_mean, "wall_time_s": hist.wall_time_s,
            "train_time_s": hist.train_time_s, "steps_per_second": hist.steps_per_second,
            "critic_updates": agent.critic_updates, "actor_updates": agent.actor_updates}


def make_env(env_id: str) -> gym.Env[Any, Any]:
    """A gymnasium env by id (the project's car-following env is registered by this module's imports)."""
    return gym.make(env_id)


def worker_speed_ours(cfg_dict: dict[str, Any], steps: int, env_id: str = "Pendulum-v1") -> dict[str, Any]:
    """Env steps per second of this package's TD3 (updates included, no evaluation)."""
    setup_process()
    cfg = TD3Config.from_dict(cfg_dict)
    env = make_env(env_id)
    space, obs = _boxes(env)
    configure_torch(threads=1, flush_denormal=True)  # as `akhcfs train` does (the agent itself changes neither)
    agent = TD3Agent(obs.shape[0], space.shape[0], space.low, space.high, cfg)
    t0 = time.perf_counter()
    train_on_env(env, agent, steps, seed=cfg.seed)
    wall = time.perf_counter() - t0
    return {"steps": steps, "wall_time_s": wall, "steps_per_second": steps / wall,
            "gradient_steps": agent.critic_updates}


WORKERS: dict[str, Callable[..., dict[str, Any]]] = {"learn": worker_learn, "speed_ours": worker_speed_ours}
"""The workers of this module by kind."""


def run_worker(workers: dict[str, Callable[..., dict[str, Any]]], argv: list[str] | None = None) -> int:
    """Run the worker a JSON argument names (``{"kind": ..., "kwargs": {...}}``) and print its result as JSON."""
    spec = json.loads((argv if argv is not None else sys.argv[1:])[0])
    print(json.dumps(workers[spec["kind"]](**spec["kwargs"])))
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one of this module's workers (see :func:`run_worker`)."""
    return run_worker(WORKERS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
