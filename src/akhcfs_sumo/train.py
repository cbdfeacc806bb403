"""``make train``: the paper's TD3 training (Section 4.2) on the train split with 3 followers.

The trainer steps :class:`~akhcfs_sumo.envs.car_following.CarFollowingPlatoonEnv` with every AV sharing one policy
and one replay buffer, evaluates held-back train events, logs, writes snapshots, ``best_policy.pt`` and exact-resume
checkpoints; the learner is ``train.agent`` (``td3`` or ``sb3``). The task, the outputs and the torch settings:
docs/td3.md, section "The trainer (`akhcfs_sumo.train`)".
"""

from __future__ import annotations

import csv
import importlib
import io
import json
import math
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.figure import Figure
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from akhcfs_sumo.agents.checkpoint import _one_line
from akhcfs_sumo.agents.networks import NumpyActor
from akhcfs_sumo.agents.td3 import TD3Agent
from akhcfs_sumo.agents.td3_config import TD3Config
from akhcfs_sumo.agents.training import explore_step
from akhcfs_sumo.config import Config, config_hash
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.envs.car_following import TERMINAL_RULES, CarFollowingPlatoonEnv
from akhcfs_sumo.errors import CheckpointError, ConfigError, Terminated, UserError
from akhcfs_sumo.io import atomic_write_bytes, atomic_write_text
from akhcfs_sumo.policy import save_policy
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.run import PlatoonRun


@dataclass(frozen=True)
class TrainConfig:
    """Training schedule (the TD3 hyperparameters are in ``td3``)."""

    total_steps: int = 300_000
    """AV transitions to train for (every AV step of a platoon is one transition) [steps]"""
    n_followers: int = 3
    """followers per platoon during training (Section 4.2: 3)"""
    holdout_fraction: float = 0.1
    """share of the train split held back for noise-free evaluation [-]"""
    eval_every: int = 20_000
    """evaluate every this many transitions [steps]"""
    eval_events: int = 20
    """held-back events per evaluation (each in all mixed scenarios) [events]"""
    checkpoint_every: int = 20_000
    """write a checkpoint every this many transitions [steps]"""
    backend: str = "model"
    """platoon stepping: 'model' (exact platoon model) or 'sumo' (libsumo)"""
    collision_penalty: str = "none"
    """terminal reward added at a collision: 'contact_forever' = gamma/(1-gamma) x the contact safety reward
    log(ttc_floor/2.7) (the value of staying in contact), or 'none' (the paper's reward only); R25"""
    terminal: str = "colliding"
    """which transitions a collision ends (the environment's ``terminal`` rule): 'colliding' (only the AV that ran
    into its predecessor; the others are truncated: stored as not terminal, so their value is bootstrapped) or 'all'
    (every AV of the platoon, the paper's literal reading, as the policy shipped before 2026-12-17 was trained; with
    all rewards negative it raises the value of the AVs not involved); R26"""
    agent: str = "td3"
    """the learner: 'td3' (the package's TD3Agent) or 'sb3' (Stable-Baselines3's TD3, the optional sb3 extra, with
    the same td3 hyperparameters: akhcfs_sumo.agents.sb3_td3)"""
    seed: int = 0
    """seed of the trainer (event/scenario sampling, held-back split) and of the agent"""
    td3: TD3Config = field(default_factory=TD3Config)
    """TD3 hyperparameters"""


AGENTS = ("td3", "sb3")
"""the values of ``train.agent``"""
SB3_AGENT_MODULE = "akhcfs_sumo.agents.sb3_td3"
"""the module of the ``sb3`` learner (it imports Stable-Baselines3: loaded only when used, :func:`sb3_agent_class`)"""
SB3_MISSING = ("Stable-Baselines3 (the optional `sb3` extra) does not import; install it with `make .venv/.extras` "
               "(or pip install -e '.[sb3]')")
"""the message where the ``sb3`` learner is asked for and Stable-Baselines3 does not import"""


class Agent(Protocol):
    """What the trainer uses of a learner.

    :class:`~akhcfs_sumo.agents.td3.TD3Agent` and :class:`~akhcfs_sumo.agents.sb3_td3.SB3TD3Agent` have it.
    """

    @property
    def env_steps(self) -> int:
        """Transitions observed so far."""

    @property
    def critic_updates(self) -> int:
        """Critic gradient steps so far."""

    @property
    def actor_updates(self) -> int:
        """Actor gradient steps so far."""

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Actions in env units for a batch of observations."""

    def observe(self, obs: np.ndarray, act: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool) -> None:
        """Store one transition."""

    def maybe_update(self, step: int | None = None) -> int:
        """Gradient steps as scheduled; how many ran."""

    def losses(self) -> dict[str, float]:
        """The last losses."""

    def save(self, path: Path) -> Path:
        """Write a checkpoint."""

    def restore(self, path: Path) -> None:
        """Load a checkpoint into this learner."""

    def export_actor_numpy(self) -> NumpyActor:
        """The actor in the package's format."""


def make_agent(agent: str, obs_dim: int, act_dim: int, low: float, high: float, cfg: TD3Config) -> Agent:
    """The learner ``train.agent`` names, with hyperparameters ``cfg``.

    ConfigError for an unknown name; UserError naming the ``sb3`` extra where Stable-Baselines3 is missing.
    """
    if agent == "td3":
        return TD3Agent(obs_dim, act_dim, low, high, cfg)
    if agent == "sb3":
        agent_: Agent = sb3_agent_class()(obs_dim, act_dim, low, high, cfg)
        return agent_
    raise ConfigError(f"config key 'agent': must be one of {', '.join(repr(a) for a in AGENTS)}, got {agent!r}")


def sb3_agent_class(hint: str = "or train with train.agent: td3") -> Any:
    """:class:`~akhcfs_sumo.agents.sb3_td3.SB3TD3Agent`, its module loaded now (Stable-Baselines3 is optional).

    UserError on one line (the ``sb3`` extra, why the import failed, then ``hint``) where Stable-Baselines3 does not
    import. Loaded with :func:`importlib.import_module` so that importing this module never needs SB3.
    """
    try:
        importlib.import_module("stable_baselines3")
    except Exception as exc:  # ImportError, or a broken install failing on import in any other way
        raise UserError(f"{SB3_MISSING} ({_one_line(exc)})" + (f"; {hint}" if hint else "")) from None
    return importlib.import_module(SB3_AGENT_MODULE).SB3TD3Agent


def hparams_key(hparams: dict[str, Any]) -> dict[str, Any]:
    """The hyperparameters as compared on resume: without ``train.agent`` where it is ``td3``.

    A training recorded before ``train.agent`` existed has no such key and is a ``td3`` training: both forms are
    the same hyperparameters.
    """
    train = dict(hparams.get("train") or {})
    if train.get("agent", "td3") == "td3":
        train.pop("agent", None)
    return {**hparams, "train": train}


def hparams_hash(hparams: dict[str, Any]) -> str:
    """The hash of :func:`hparams_key` (``trainer_state.json``'s ``hparams_hash``; the study's check of a record)."""
    return config_hash(hparams_key(hparams))


def split_holdout(train: Catalogue, fraction: float, seed: int) -> tuple[list[Event], list[Event]]:
    """Deterministic split of the train events into (fit, held-back) by a seeded permutation."""
    events = list(train)
    rng = np.random.default_rng(seed + 7919)
    order = rng.permutation(len(events))
    n_hold = max(1, round(fraction * len(events))) if fraction > 0 else 0
    hold = sorted(order[:n_hold].tolist())
    fit = sorted(order[n_hold:].tolist())
    return [events[i] for i in fit], [events[i] for i in hold]


def evaluate_policy(agent: Agent, events: list[Event], scenarios: list[str], cfg: Config) -> dict[str, float]:
    """Noise-free returns of the greedy policy on ``events`` x ``scenarios`` (platoon model, every AV by the policy)."""
    returns: list[float]
    returns, collisions, steps, jerks = [], 0, 0, []
    env = CarFollowingPlatoonEnv(events, scenarios, cfg=cfg)
    for ev in events:
        for sc in scenarios:
            obs, _ = env.reset(options={"event": ev, "scenario": sc})
            ret = [0.0] * len(env.avs)
            while not env.done:
                obs, rewards, _, _, info = env.step(agent.act(obs, explore=False))
                for j, r in enumerate(rewards.tolist()):
                    ret[j] += r
                jerks.extend(info["jerk"].tolist())
                steps += 1
            assert env.run is not None
            collisions += int(env.run.collision)
            returns.extend(ret)
    return {"eval_mean_return": float(np.mean(returns)), "eval_collisions": float(collisions),
            "eval_runs": float(len(events) * len(scenarios)), "eval_mean_abs_jerk": float(np.mean(jerks)),
            "eval_steps": float(steps)}


class Trainer:
    """Runs (and resumes) one training of the shared-policy TD3 on the car-following task."""

    def __init__(self, tcfg: TrainConfig, cfg: Config, catalogue: Catalogue, out_dir: Path,
                 data_version: str = "", progress: bool = True) -> None:
        if tcfg.n_followers not in (3, 4):
            raise ConfigError(f"config key 'n_followers': must be 3 or 4, got {tcfg.n_followers}")
        if tcfg.backend not in ("model", "sumo"):
            raise ConfigError(f"config key 'backend': must be 'model' or 'sumo', got {tcfg.backend!r}")
        self.tcfg, self.cfg, self.out = tcfg, cfg, Path(out_dir)
        train = catalogue.subset("train") if catalogue.split_of else catalogue
        self.fit_events, self.eval_events = split_holdout(train, tcfg.holdout_fraction, tcfg.seed)
        self.eval_events = self.eval_events[: tcfg.eval_events]
        self.scenarios = mixed_scenarios(tcfg.n_followers)
        self.data_version = data_version or catalogue.data_version
        self.progress = progress
        if tcfg.collision_penalty not in ("contact_forever", "none"):
            raise ConfigError(f"config key 'collision_penalty': 'contact_forever' or 'none', got "
                              f"{tcfg.collision_penalty!r}")
        if tcfg.terminal not in TERMINAL_RULES:
            raise ConfigError(f"config key 'terminal': 'colliding' or 'all', got {tcfg.terminal!r}")
        if tcfg.agent not in AGENTS:
            raise ConfigError(f"config key 'agent': must be one of {', '.join(repr(a) for a in AGENTS)}, got "
                              f"{tcfg.agent!r}")
        td3 = TD3Config.from_dict({**tcfg.td3.to_dict(), "seed": tcfg.seed})
        g, rc = td3.gamma, cfg.reward
        self.terminal_penalty = (g / (1.0 - g) * math.log(rc.ttc_floor / rc.ttc_threshold)
                                 if tcfg.collision_penalty == "contact_forever" and g < 1.0 else 0.0)
        self.agent: Agent = make_agent(tcfg.agent, 5, 1, -cfg.av.a_bound, cfg.av.a_bound, td3)
        self.env = CarFollowingPlatoonEnv(self.fit_events, self.scenarios, cfg=cfg, terminal=tcfg.terminal,
                                          terminal_reward=self.terminal_penalty, backend=tcfg.backend, seed=tcfg.seed)
        """the task: one platoon per episode, event and scenario sampled by its generator seeded with ``seed``"""
        self._obs: np.ndarray | None = None  # the observations of the episode in progress, once known
        self.episodes = 0
        self.ep_return = 0.0
        self.ep_returns: list[float] = []
        self.log: list[dict[str, Any]] = []
        self.wall_s = 0.0
        self.best: dict[str, Any] | None = None
        """best held-back evaluation so far: fewest collisions, then highest return (its actor is best_policy.pt)"""
        self.hparams = {"train": {k: v for k, v in tcfg.__dict__.items() if k != "td3"}, "td3": td3.to_dict(),
                        "config": cfg.to_dict()}

    # ------------------------------------------------------------------ episodes
    @property
    def run(self) -> PlatoonRun | None:
        """The platoon of the episode in progress (None between episodes)."""
        return None if self.env.done else self.env.run

    def _platoon_step(self) -> None:
        """One step of the task: every AV acts (with noise), all transitions stored, updates as scheduled."""
        env = self.env
        if env.done:
            self._obs, _ = env.reset()
            self.ep_return = 0.0
        elif self._obs is None:
            self._obs = env.observations()
        self._obs, _, _, _, info = explore_step(env, self.agent, self._obs)
        eq15 = info["eq15_reward"].tolist()  # the return logged is the paper's reward's, as the evaluations'
        for r in eq15:
            self.ep_return += r / len(eq15)
        if env.done:
            self.episodes += 1
            self.ep_returns.append(self.ep_return)

    # ------------------------------------------------------------------ checkpoints
    def _trainer_state(self) -> dict[str, Any]:
        ep = self.env.episode_state()
        if ep is not None:
            ep["ep_return"] = self.ep_return
        return {"format": "akhcfs_sumo.trainer", "version": 1, "rng": self.env.rng.bit_generator.state,
                "episodes": self.episodes, "ep_returns": self.ep_returns, "log": self.log, "episode": ep,
                "env_steps": self.agent.env_steps, "wall_s": self.wall_s, "best": self.best,
                "hparams_hash": hparams_hash(self.hparams)}

    def save(self) -> None:
        """Write checkpoint.pt (agent) then trainer_state.json (both atomic; cross-checked on resume)."""
        self.agent.save(self.out / "checkpoint.pt")
        atomic_write_text(self.out / "trainer_state.json", json.dumps(self._trainer_state()))

    def resume(self) -> None:
        """Restore the agent and the trainer from ``out_dir``; CheckpointError if absent or inconsistent."""
        sp = self.out / "trainer_state.json"
        if not sp.is_file():
            raise CheckpointError(f"nothing to resume in {self.out} (no trainer_state.json)")
        try:
            s = json.loads(sp.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CheckpointError(f"{sp}: corrupt ({exc})") from None
        if s.get("format") != "akhcfs_sumo.trainer":
            raise CheckpointError(f"{sp}: not a trainer state")
        if s.get("hparams_hash") != hparams_hash(self.hparams):
            raise CheckpointError(f"{sp}: saved with other hyperparameters or data; resume with the same config")
        self.agent.restore(self.out / "checkpoint.pt")
        if self.agent.env_steps != s["env_steps"]:
            raise CheckpointError(f"{self.out}: checkpoint.pt ({self.agent.env_steps} steps) and trainer_state.json "
                                  f"({s['env_steps']} steps) disagree (interrupted while saving?)")
        self.env.rng.bit_generator.state = s["rng"]
        self.episodes, self.ep_returns, self.log, self.wall_s = s["episodes"], s["ep_returns"], s["log"], s["wall_s"]
        self.best = s.get("best")
        ep = s["episode"]
        try:
            self.env.restore_episode(ep)
        except ValueError:
            raise CheckpointError(f"{sp}: event {ep['event_id']} is not in the training data") from None
        self._obs = None
        self.ep_return = ep["ep_return"] if ep is not None else 0.0

    # ------------------------------------------------------------------ main loop
    def train(self, until: int | None = None) -> None:
        """Train until ``until`` (default total_steps) transitions; checkpoints, evaluations, logs as scheduled."""
        target = self.tcfg.total_steps if until is None else min(until, self.tcfg.total_steps)
        self.out.mkdir(parents=True, exist_ok=True)
        writer = _tb_writer(self.out / "tb")
        a = self.agent
        next_eval = (a.env_steps // self.tcfg.eval_every + 1) * self.tcfg.eval_every
        next_ckpt = (a.env_steps // self.tcfg.checkpoint_every + 1) * self.tcfg.checkpoint_every
        bar = tqdm(total=target, initial=a.env_steps, desc=f"train {self.tcfg.agent}", unit="step",
                   disable=not self.progress, mininterval=1.0, dynamic_ncols=True)
        t_seg, s_seg = time.perf_counter(), a.env_steps
        stop: list[int] = []
        restore = _defer_signals(stop)  # Ctrl-C / SIGTERM take effect between platoon steps only
        try:
            while a.env_steps < target:
                if stop:
                    raise Terminated() if stop[0] == signal.SIGTERM else KeyboardInterrupt()
                before = a.env_steps
                self._platoon_step()
                bar.update(a.env_steps - before)
                if a.env_steps >= next_eval or a.env_steps >= target:
                    now = time.perf_counter()
                    sps = (a.env_steps - s_seg) / max(now - t_seg, 1e-9)
                    self.wall_s += now - t_seg
                    row = self._evaluate_and_log(sps, writer)
                    if "eval_mean_return" in row:  # none without held-back events
                        bar.set_postfix(ret=f"{row['eval_mean_return']:.1f}", col=int(row["eval_collisions"]))
                    next_eval += self.tcfg.eval_every
                    t_seg, s_seg = time.perf_counter(), a.env_steps
                if a.env_steps >= next_ckpt or a.env_steps >= target:
                    self.wall_s += time.perf_counter() - t_seg
                    t_seg, s_seg_keep = time.perf_counter(), a.env_steps
                    self.save()
                    s_seg = s_seg_keep
                    next_ckpt += self.tcfg.checkpoint_every
        except KeyboardInterrupt:
            self.wall_s += time.perf_counter() - t_seg
            self.save()
            raise
        finally:
            restore()
            bar.close()
            if writer is not None:
                writer.close()
        self.write_reports()

    def _evaluate_and_log(self, sps: float, writer: Any) -> dict[str, Any]:
        ev = evaluate_policy(self.agent, self.eval_events, self.scenarios, self.cfg) if self.eval_events else {}
        losses = self.agent.losses() if self.agent.critic_updates else {}
        recent = self.ep_returns[-50:]
        row = {"env_steps": self.agent.env_steps, "episodes": self.episodes,
               "train_return": float(np.mean(recent)) if recent else math.nan, **ev,
               **{k: float(v) for k, v in losses.items()}, "steps_per_s": sps, "wall_s": self.wall_s}
        self.log.append(row)
        if ev:  # every held-back evaluation's actor, so a policy from any point of the training can be kept
            export_policy(self, self.out / "snapshots" / f"step_{self.agent.env_steps}.pt")
        if ev and (self.best is None or (row["eval_collisions"], -row["eval_mean_return"])
                   < (self.best["eval_collisions"], -self.best["eval_mean_return"])):
            self.best = {k: row[k] for k in ("env_steps", "eval_collisions", "eval_mean_return")}
            export_policy(self, self.out / "best_policy.pt")
        if writer is not None:
            for k, v in row.items():
                if k != "env_steps" and isinstance(v, float) and math.isfinite(v):
                    writer.add_scalar(k, v, self.agent.env_steps)
            writer.flush()
        return row

    def write_reports(self) -> None:
        """train_log.csv, learning_curve.png, train.json."""
        if self.log:
            buf = io.StringIO()
            keys = list(dict.fromkeys(k for r in self.log for k in r))
            w = csv.DictWriter(buf, fieldnames=keys)
            w.writeheader()
            w.writerows(self.log)
            atomic_write_text(self.out / "train_log.csv", buf.getvalue())
            plot_learning_curve(self.log, self.out / "learning_curve.png",
                                "TD3 car following: learning curve" + (
                                    " (Stable-Baselines3's TD3)" if self.tcfg.agent == "sb3" else ""))
        atomic_write_text(self.out / "train.json", json.dumps(self.record(), indent=2, default=str) + "\n")

    def record(self) -> dict[str, Any]:
        """The training record: hyperparameters, seed, data/code versions, steps, wall time, evaluations."""
        return {"best_eval": self.best, "hyperparameters": self.hparams, "seed": self.tcfg.seed,
                "data_version": self.data_version,
                "code_version": code_version(), "versions": versions(), "env_steps": self.agent.env_steps,
                "critic_updates": self.agent.critic_updates, "actor_updates": self.agent.actor_updates,
                "episodes": self.episodes, "wall_s": round(self.wall_s, 2), "finished": now_iso(),
                "fit_events": len(self.fit_events), "eval_events": [e.event_id for e in self.eval_events],
                "last_eval": self.log[-1] if self.log else None}


def _defer_signals(stop: list[int]) -> Any:
    """Turn SIGINT/SIGTERM into a flag (appended to ``stop``) until the returned restore function is called.

    A signal in the middle of a platoon step would leave some AV transitions of that step unstored; deferring it
    to the step boundary keeps the checkpoint consistent, so ``--resume`` continues exactly.
    """
    try:
        old = {s: signal.signal(s, lambda signum, frame: stop.append(signum)) for s in (signal.SIGINT,
                                                                                       signal.SIGTERM)}
    except ValueError:  # not the main thread: leave signals alone
        return lambda: None

    def restore() -> None:
        for s, h in old.items():
            signal.signal(s, h)

    return restore


def _tb_writer(path: Path) -> SummaryWriter:
    """A TensorBoard SummaryWriter logging into ``path``."""
    return SummaryWriter(str(path))


def plot_learning_curve(log: list[dict[str, Any]], path: Path,
                        title: str = "TD3 car following: learning curve") -> None:
    """Evaluation return and collisions against training steps, as a PNG."""
    steps = [r["env_steps"] for r in log]
    fig = Figure(figsize=(10, 3.6))
    ax = fig.subplots(1, 2)
    ax[0].plot(steps, [r.get("eval_mean_return", math.nan) for r in log], "o-", label="held-back, noise-free")
    ax[0].plot(steps, [r.get("train_return", math.nan) for r in log], ".-", alpha=0.6, label="training (noisy)")
    ax[0].set_xlabel("AV transitions")
    ax[0].set_ylabel("return per AV and episode")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    ax[1].plot(steps, [r.get("eval_collisions", math.nan) for r in log], "s-", color="tab:red")
    ax[1].set_xlabel("AV transitions")
    ax[1].set_ylabel("collisions in held-back runs")
    ax[1].grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())


def export_policy(trainer: Trainer, path: Path) -> Path:
    """Write the current actor as a small policy file for the ``td3`` controller."""
    actor = trainer.agent.export_actor_numpy()
    meta = {**trainer.record(), "exported": now_iso()}
    return save_policy(path, list(actor.weights), list(actor.biases), actor.activation,
                       float(actor.act_low[0]), float(actor.act_high[0]), meta)
