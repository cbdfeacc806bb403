"""The Stable-Baselines3 worker of the TD3 throughput comparison (``akhcfs_sumo.bench.pendulum``), one per subprocess.

Only this module imports Stable-Baselines3 (the optional ``sb3`` extra), and only the subprocess that runs it:
``python -m akhcfs_sumo.bench.sb3_worker '{"kind": "speed_sb3", "kwargs": ...}'`` prints its JSON result.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

from akhcfs_sumo.agents import TD3Config
from akhcfs_sumo.bench.pendulum_worker import make_env, run_worker, setup_process


def worker_speed_sb3(cfg_dict: dict[str, Any], steps: int, flush_denormal: bool,
                     env_id: str = "Pendulum-v1") -> dict[str, Any]:
    """Env steps per second of Stable-Baselines3's TD3 with the same hyperparameters, one thread."""
    setup_process()
    torch.set_flush_denormal(flush_denormal)
    cfg = TD3Config.from_dict(cfg_dict)
    if cfg.actor_activation != cfg.critic_activation or cfg.actor_lr != cfg.critic_lr:
        raise SystemExit("SB3 has one activation and one learning rate for actor and critic")
    if cfg.start_steps != cfg.update_after:
        raise SystemExit("SB3's learning_starts is both the random warm-up and the first update")
    env = make_env(env_id)
    space = cast(gym.spaces.Box, env.action_space)
    half = (space.high - space.low) / 2.0
    act_fn = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[cfg.actor_activation]
    model = TD3("MlpPolicy", env, learning_rate=cfg.actor_lr, buffer_size=cfg.buffer_size,
                learning_starts=cfg.update_after, batch_size=cfg.batch_size, tau=cfg.tau, gamma=cfg.gamma,
                train_freq=(cfg.update_every, "step"), gradient_steps=cfg.update_every,
                # SB3 adds the action noise to its *normalised* action in [-1, 1] (then clips and rescales), the
                # space our act_noise is a fraction of: sigma is act_noise itself, not act_noise x half-range
                # (that would be half x the intended noise, e.g. 3x on a [-3, 3] action range)
                action_noise=NormalActionNoise(np.zeros_like(half), np.full_like(half, cfg.act_noise)),
                policy_delay=cfg.policy_delay, target_policy_noise=cfg.target_noise,
                target_noise_clip=cfg.noise_clip, seed=cfg.seed, device="cpu", verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=list(cfg.actor_hidden), qf=list(cfg.critic_hidden)),
                                   activation_fn=act_fn))
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t0
    return {"steps": steps, "wall_time_s": wall, "steps_per_second": steps / wall,
            "gradient_steps": int(model._n_updates), "flush_denormal": flush_denormal}


WORKERS: dict[str, Callable[..., dict[str, Any]]] = {"speed_sb3": worker_speed_sb3}
"""The workers of this module by kind."""


def main(argv: list[str] | None = None) -> int:
    """Run one of this module's workers (see :func:`~akhcfs_sumo.bench.pendulum_worker.run_worker`)."""
    return run_worker(WORKERS, argv)


if __name__ == "__main__":
    raise SystemExit(main())
