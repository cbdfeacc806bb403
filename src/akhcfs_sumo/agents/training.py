"""Training a TD3 agent on any gymnasium-style environment: the loop, noise-free evaluation, the history, hooks.

The hooks keep what training found: step-based snapshots (:class:`PolicySnapshots`, a policy file every N env
steps) and best-checkpoint selection on held-back episodes (:class:`BestCheckpoint`): car-following policies
drift toward collisions late in training, so the last actor is often not the one to keep.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from akhcfs_sumo.agents.networks import NumpyActor
from akhcfs_sumo.agents.td3 import TD3Agent
from akhcfs_sumo.export import export_td3_agent
from akhcfs_sumo.io import atomic_write_json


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
    snapshot_steps: list[int] = field(default_factory=list)
    """env step of each snapshot (every ``snapshot_every`` steps, and at the last step)"""
    snapshot_paths: list[str | None] = field(default_factory=list)
    """what the snapshot hook returned at each snapshot (the file it wrote), as text"""
    best: dict[str, Any] | None = None
    """the best snapshot by the :class:`BestCheckpoint` rule (step, failures, mean_return, path), if selecting"""
    steps: int = 0
    """training env steps run"""
    wall_time_s: float = 0.0
    """total wall time, evaluations included [s]"""
    train_time_s: float = 0.0
    """wall time without evaluations, snapshots and selection [s]"""
    steps_per_second: float = 0.0
    """training throughput, env steps (with their gradient updates) per second of train_time_s"""
    stopped_early: bool = False
    """a callback asked to stop"""

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for JSON."""
        return dataclasses.asdict(self)


class Learner(Protocol):
    """What :func:`explore_step` uses of an agent (:class:`~akhcfs_sumo.agents.td3.TD3Agent` has it)."""

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions in env units for a batch of observations."""

    def observe(self, obs: np.ndarray, act: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool) -> None:
        """Store one transition."""

    def maybe_update(self, step: int | None = None) -> int:
        """Gradient steps as scheduled; how many ran."""


def explore_step(env: Any, agent: Learner, obs: np.ndarray) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
    """One step of ``env`` with the agent's exploring actions: every row's transition stored, then its update.

    ``env`` has one row per agent driven by the one policy (:class:`~akhcfs_sumo.envs.car_following.
    CarFollowingPlatoonEnv`; :class:`OneRow` for a gymnasium env): ``obs`` ``(n, obs_dim)`` in,
    ``step(actions (n, act_dim))`` returns ``(next_obs, rewards, terminated, truncated, info)`` with one entry per
    row. Row j's transition ``(obs[j], action[j], rewards[j], next_obs[j], terminated[j])`` is stored (truncated
    ones as not terminal: their value is bootstrapped), each followed by the agent's scheduled update, in row
    order. Returns what the step returned.
    """
    acts = agent.act(obs, explore=True)
    next_obs, rewards, terminated, truncated, info = env.step(acts)
    for j in range(len(acts)):
        agent.observe(obs[j], acts[j], rewards[j], next_obs[j], bool(terminated[j]))
        agent.maybe_update()
    return next_obs, rewards, terminated, truncated, info


class OneRow:
    """A single-agent gymnasium env seen with one row (the form :func:`explore_step` steps).

    ``step(actions (1, act_dim))`` steps the env with ``actions[0]`` and returns its observation ``(1, obs_dim)``,
    reward, terminated and truncated as one-element sequences and its info.
    """

    def __init__(self, env: Any) -> None:
        self.env = env

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, list[float], list[bool], list[bool], dict[str, Any]]:
        """One step of the env with ``actions[0]``."""
        obs, r, terminated, truncated, info = self.env.step(actions[0])
        return np.asarray(obs)[None], [r], [terminated], [truncated], info


def run_episodes(env: Any, agent: TD3Agent, episodes: int = 10, seed: int | None = 10_000,
                 max_steps: int = 1_000_000) -> list[tuple[float, bool, dict[str, Any]]]:
    """Noise-free episodes, episode i reset with ``seed + i``: per episode ``(return, terminated, last info)``."""
    out = []
    for i in range(episodes):
        obs, _ = env.reset(seed=None if seed is None else seed + i)
        total, n = 0.0, 0
        while True:
            obs, r, terminated, truncated, info = env.step(agent.act(obs, explore=False))
            total += float(r)
            n += 1
            if terminated or truncated or n >= max_steps:
                break
        out.append((total, bool(terminated), dict(info)))
    return out


def evaluate(env: Any, agent: TD3Agent, episodes: int = 10, seed: int | None = 10_000,
             max_steps: int = 1_000_000) -> list[float]:
    """Noise-free returns of ``episodes`` episodes; episode i resets with ``seed + i`` (same starts each call)."""
    return [ret for ret, _, _ in run_episodes(env, agent, episodes, seed, max_steps)]


class PolicySnapshots:
    """A snapshot hook for :func:`train_on_env`: writes the actor as a car-following policy file per call.

    Each call ``(step, agent)`` writes ``<folder>/<prefix><step>.pt`` (:func:`akhcfs_sumo.export.
    export_td3_agent`; ``obs`` says what the env gave the agent, ``"normalised"`` for ``akhcfs/CarFollowing-v0``)
    and returns its path; ``akhcfs experiment --policy FILE`` runs any of them.
    """

    def __init__(self, folder: str | Path, obs: str | Sequence[float] = "normalised",
                 meta: dict[str, Any] | None = None, prefix: str = "policy_step") -> None:
        self.folder, self.obs, self.meta, self.prefix = Path(folder), obs, dict(meta or {}), prefix
        self.paths: list[Path] = []

    def __call__(self, step: int, agent: TD3Agent) -> Path:
        """Write the snapshot of ``step``; its path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        p = export_td3_agent(self.folder / f"{self.prefix}{step:09d}.pt", agent, obs=self.obs,
                             meta={**self.meta, "snapshot_step": step})
        self.paths.append(p)
        return p


@dataclass(frozen=True)
class Candidate:
    """One snapshot as :class:`BestCheckpoint` scored it."""

    step: int
    """env step of the snapshot"""
    failures: int
    """held-back episodes that failed (default: ended by ``terminated`` or a collision, ``info["collision"]``)"""
    mean_return: float
    """mean noise-free return of the held-back episodes"""
    path: str | None
    """the snapshot's file, if the snapshot hook wrote one"""


def _ended_by_termination(terminated: bool, info: dict[str, Any]) -> bool:
    """The default failure: the episode ended by ``terminated``, or by a collision (``info["collision"]``).

    In the car-following env a collision the ego did not cause is ``truncated`` under the default terminal rule.
    """
    return bool(terminated or info.get("collision", False))


class BestCheckpoint:
    """Best-checkpoint selection on held-back episodes, at every snapshot of :func:`train_on_env`.

    Rule (:attr:`RULE`): the fewest failed episodes, then the highest mean noise-free return; a tie keeps the
    earlier snapshot. An episode failed when ``failed(terminated, last info)`` says so (default: it ended by
    ``terminated`` or with ``info["collision"]``, the car-following env's collisions). Episode i resets with
    ``seed + i``, the same starts for every candidate: give an env over held-back events (e.g.
    ``CarFollowingEnv(events=held)``). A new best is written to ``path`` by ``save(agent, path)`` (default: a
    car-following policy file of an agent trained on observations ``obs``) with ``<path>.json`` (the rule, the best
    and every candidate); :attr:`best_actor` keeps the best weights in memory either way.
    """

    RULE = "fewest failed held-back episodes (collisions), then highest mean noise-free return; ties: the earlier"

    def __init__(self, env: Any, episodes: int = 10, seed: int = 20_000, path: str | Path | None = None,
                 obs: str | Sequence[float] = "normalised",
                 failed: Callable[[bool, dict[str, Any]], bool] | None = None,
                 save: Callable[[TD3Agent, Path], Any] | None = None, max_steps: int = 1_000_000) -> None:
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        self.env, self.episodes, self.seed, self.max_steps = env, episodes, seed, max_steps
        self.path = None if path is None else Path(path)
        self.obs = obs
        self.failed = failed or _ended_by_termination
        self.save = save
        self.candidates: list[Candidate] = []
        self.best: Candidate | None = None
        self.best_actor: NumpyActor | None = None

    def score(self, agent: TD3Agent) -> tuple[int, float]:
        """``(failed episodes, mean return)`` of the agent's greedy policy on the held-back episodes."""
        eps = run_episodes(self.env, agent, self.episodes, self.seed, self.max_steps)
        return sum(int(self.failed(term, info)) for _, term, info in eps), float(np.mean([r for r, _, _ in eps]))

    def __call__(self, step: int, agent: TD3Agent, snapshot_path: Any = None) -> bool:
        """Score the agent now (the snapshot of ``step``); True if it is the new best (then written)."""
        fails, mean = self.score(agent)
        cand = Candidate(step, fails, mean, None if snapshot_path is None else str(snapshot_path))
        self.candidates.append(cand)
        better = self.best is None or (fails, -mean) < (self.best.failures, -self.best.mean_return)
        if better:
            self.best, self.best_actor = cand, agent.export_actor_numpy()
            if self.path is not None:
                if self.save is not None:
                    self.save(agent, self.path)
                else:
                    export_td3_agent(self.path, agent, obs=self.obs,
                                     meta={"best": dataclasses.asdict(cand), "rule": self.RULE})
        if self.path is not None:
            atomic_write_json(self.path.with_name(self.path.name + ".json"), self.record())
        return better

    def record(self) -> dict[str, Any]:
        """The rule, the best candidate and every candidate, as plain types."""
        return {"rule": self.RULE, "episodes": self.episodes, "seed": self.seed,
                "best": None if self.best is None else dataclasses.asdict(self.best),
                "path": None if self.path is None else str(self.path),
                "candidates": [dataclasses.asdict(c) for c in self.candidates]}


def train_on_env(env: Any, agent: TD3Agent, total_steps: int, eval_env: Any | None = None,
                 eval_every: int = 5000, eval_episodes: int = 10, callback: Callable[..., Any] | None = None,
                 seed: int | None = None, eval_seed: int = 10_000, *, snapshot_every: int = 0,
                 snapshot: Callable[[int, TD3Agent], Any] | None = None,
                 best: BestCheckpoint | None = None) -> TrainHistory:
    """Train ``agent`` for ``total_steps`` steps of a gymnasium env (reset with ``seed``, default cfg.seed).

    Terminal flags: ``terminated`` is stored as terminal, ``truncated`` (time limit) is not, and the
    stored next observation is the one the step returned. Every ``eval_every`` steps (and at the end), if
    ``eval_env`` is given, runs :func:`evaluate` noise-free with seeds ``eval_seed + i``. ``callback(step,
    agent, history)`` is called after every episode and every evaluation; returning ``False`` stops.

    Snapshots: every ``snapshot_every`` env steps, and at the last step (the end, or a stop), ``snapshot(step,
    agent)`` is called (e.g. :class:`PolicySnapshots`, which writes a policy file), then ``best(step, agent,
    what snapshot returned)`` (a :class:`BestCheckpoint`: it scores the greedy policy on held-back episodes and
    keeps the best); ``history.best`` is the winner. Snapshot and selection time is not training time.
    """
    if (snapshot is not None or best is not None) and snapshot_every < 1:
        raise ValueError("snapshot / best need snapshot_every >= 1 (env steps between snapshots)")
    hist = TrainHistory()
    t0 = time.perf_counter()
    eval_time = 0.0
    obs, _ = env.reset(seed=agent.cfg.seed if seed is None else seed)
    one = OneRow(env)
    ep_ret, ep_len = 0.0, 0
    stop = False
    for t in range(1, total_steps + 1):
        next_obs, rs, term, trunc, _ = explore_step(one, agent, np.asarray(obs)[None])
        r, terminated, truncated = rs[0], term[0], trunc[0]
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
            obs = next_obs[0]
        if eval_env is not None and (t % eval_every == 0 or (t == total_steps and not hist.eval_steps)):
            te = time.perf_counter()
            rets = evaluate(eval_env, agent, eval_episodes, eval_seed)
            eval_time += time.perf_counter() - te
            hist.eval_steps.append(t)
            hist.eval_returns.append(rets)
            hist.eval_mean.append(float(np.mean(rets)))
            if callback is not None and callback(t, agent, hist) is False:
                stop = True
        if snapshot_every > 0 and (t % snapshot_every == 0 or t == total_steps or stop):
            ts = time.perf_counter()
            out = snapshot(t, agent) if snapshot is not None else None
            if best is not None:
                best(t, agent, out)
            hist.snapshot_steps.append(t)
            hist.snapshot_paths.append(None if out is None else str(out))
            eval_time += time.perf_counter() - ts
        if stop:
            hist.stopped_early = True
            break
    if best is not None and best.best is not None:
        hist.best = dataclasses.asdict(best.best)
    hist.wall_time_s = time.perf_counter() - t0
    hist.train_time_s = hist.wall_time_s - eval_time
    hist.steps_per_second = hist.steps / hist.train_time_s if hist.train_time_s > 0 else 0.0
    return hist
