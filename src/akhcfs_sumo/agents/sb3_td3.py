"""Stable-Baselines3's TD3 behind the interface the trainer uses from :class:`~akhcfs_sumo.agents.td3.TD3Agent`.

:class:`SB3TD3Agent` (``train.agent: sb3``, the optional ``sb3`` extra) learns with SB3's ``TD3Policy``,
``ReplayBuffer`` and ``TD3.train`` while the trainer keeps its own environment, evaluations, snapshots and
checkpoints; it acts through :func:`akhcfs_sumo.policy.act`, keeps SB3's random streams to itself and resumes
exactly. How :class:`~akhcfs_sumo.agents.td3_config.TD3Config` maps onto SB3 and what differs from ``TD3Agent``:
docs/td3.md, section "Stable-Baselines3's TD3 behind the trainer (`akhcfs_sumo.agents.sb3_td3`)".
"""

from __future__ import annotations

import contextlib
import io
import math
import random
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.logger import Logger
from torch import nn

from akhcfs_sumo.agents.checkpoint import _digest, _one_line, read_verified
from akhcfs_sumo.agents.networks import NumpyActor
from akhcfs_sumo.agents.td3 import TD3Agent
from akhcfs_sumo.agents.td3_config import TD3Config
from akhcfs_sumo.errors import CheckpointError, ConfigError
from akhcfs_sumo.export import mlp_layers
from akhcfs_sumo.io import atomic_write_bytes
from akhcfs_sumo.policy import ActorNet, act, actor_net

if TYPE_CHECKING:
    from stable_baselines3.common.buffers import ReplayBuffer

SB3_CHECKPOINT_FORMAT = "akhcfs_sumo.sb3_td3"
"""value of the ``format`` key of every :class:`SB3TD3Agent` checkpoint"""
SB3_CHECKPOINT_VERSION = 1
"""version of the checkpoint layout written by :meth:`SB3TD3Agent.save`"""
_ACT_MODULES: dict[str, type[nn.Module]] = {"tanh": nn.Tanh, "relu": nn.ReLU}


class _Streams:
    """The process-wide random states SB3 draws from, kept for one agent and installed only while :meth:`active`.

    Python's ``random``, numpy's legacy ``np.random`` and torch's default CPU generator.
    """

    def __init__(self) -> None:
        self.python: tuple[Any, ...] | None = None
        self.numpy: tuple[Any, ...] | None = None
        self.torch: torch.Tensor | None = None

    @contextlib.contextmanager
    def active(self) -> Iterator[None]:
        """Run the block with this agent's states installed; keep what it leaves them at, restore the caller's.

        Before the first block (no states kept yet) the current states are left as they are.
        """
        saved = (random.getstate(), _np_state(), torch.get_rng_state())
        if self.python is not None and self.numpy is not None and self.torch is not None:
            random.setstate(self.python)
            np.random.set_state(self.numpy)
            torch.set_rng_state(self.torch)
        try:
            yield
        finally:
            self.python, self.numpy, self.torch = random.getstate(), _np_state(), torch.get_rng_state()
            random.setstate(saved[0])
            np.random.set_state(saved[1])
            torch.set_rng_state(saved[2])

    def state_dict(self) -> dict[str, Any]:
        """The three states as tensors and plain values (``torch.load(weights_only=True)`` reads them)."""
        assert self.python is not None and self.numpy is not None and self.torch is not None
        version, internal, gauss = self.python
        name, keys, pos, has_gauss, cached = self.numpy
        return {"python": {"version": int(version), "internal": torch.tensor(list(internal), dtype=torch.int64),
                           "gauss_next": gauss},
                "numpy": {"name": str(name), "keys": torch.from_numpy(np.asarray(keys).astype(np.int64)),
                          "pos": int(pos), "has_gauss": int(has_gauss), "cached_gaussian": float(cached)},
                "torch": self.torch.clone()}

    def load_state_dict(self, s: dict[str, Any]) -> None:
        """Take the states of :meth:`state_dict` (checked by installing them once)."""
        p, n = s["python"], s["numpy"]
        py = (int(p["version"]), tuple(int(x) for x in p["internal"].tolist()), p["gauss_next"])
        npy = (str(n["name"]), n["keys"].numpy().astype(np.uint32), int(n["pos"]), int(n["has_gauss"]),
               float(n["cached_gaussian"]))
        th = s["torch"]
        if not isinstance(th, torch.Tensor) or th.dtype != torch.uint8:
            raise ValueError("torch generator state: not a uint8 tensor")
        saved = (random.getstate(), _np_state(), torch.get_rng_state())
        try:  # validates the states: each setter raises on a malformed one
            random.setstate(py)
            np.random.set_state(npy)
            torch.set_rng_state(th.clone())
        finally:
            random.setstate(saved[0])
            np.random.set_state(saved[1])
            torch.set_rng_state(saved[2])
        self.python, self.numpy, self.torch = py, npy, th.clone()


def _np_state() -> tuple[Any, ...]:
    """The legacy global numpy state as its tuple ``('MT19937', keys, pos, has_gauss, cached_gaussian)``."""
    return cast(tuple[Any, ...], np.random.get_state(legacy=True))


def _clone(o: Any) -> Any:
    """A deep copy of nested dicts / lists / tuples whose tensors are cloned (a state that later updates leave)."""
    if isinstance(o, torch.Tensor):
        return o.detach().clone()
    if isinstance(o, dict):
        return {k: _clone(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_clone(v) for v in o]
    if isinstance(o, tuple):
        return tuple(_clone(v) for v in o)
    return o


class SB3TD3Agent:
    """Stable-Baselines3's TD3 with the interface of :class:`~akhcfs_sumo.agents.td3.TD3Agent` (module docstring).

    Usage per env step, as for TD3Agent: ``a = agent.act(obs, explore=True)``, step the env,
    ``agent.observe(obs, a, r, next_obs, terminated)``, ``agent.maybe_update()``. The SB3 model is ``agent.model``
    (``agent.model.policy``, ``agent.model.replay_buffer``); call SB3's methods that draw random numbers inside
    ``agent.streams.active()``.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_low: float | Sequence[float] | np.ndarray,
                 act_high: float | Sequence[float] | np.ndarray, cfg: TD3Config | None = None) -> None:
        """The SB3 model (policy, optimisers, replay buffer), seeded by ``cfg.seed``."""
        self.cfg = cfg if cfg is not None else TD3Config()
        if int(obs_dim) < 1 or int(act_dim) < 1:
            raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim} and {act_dim}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        low = np.broadcast_to(np.asarray(act_low, dtype=np.float64), (self.act_dim,)).copy()
        high = np.broadcast_to(np.asarray(act_high, dtype=np.float64), (self.act_dim,)).copy()
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError(f"action bounds must be finite with high > low, got low={low}, high={high}")
        self.act_low, self.act_high = low, high
        self._center = (high + low) / 2.0
        self._half = (high - low) / 2.0
        cfg_ = self.cfg
        self._rng_act = np.random.Generator(np.random.PCG64(np.random.SeedSequence(cfg_.seed).spawn(3)[0]))
        """warm-up actions and exploration noise (TD3Agent's stream of the same name and seed)"""
        self.streams = _Streams()
        """SB3's process-wide random states, this agent's copy"""
        kwargs: dict[str, Any] = dict(
            learning_rate=cfg_.actor_lr, buffer_size=cfg_.buffer_size, learning_starts=cfg_.update_after,
            batch_size=cfg_.batch_size, tau=cfg_.tau, gamma=cfg_.gamma, train_freq=(cfg_.update_every, "step"),
            gradient_steps=cfg_.update_every, action_noise=None, policy_delay=cfg_.policy_delay,
            target_policy_noise=cfg_.target_noise, target_noise_clip=cfg_.noise_clip,
            replay_buffer_kwargs={"handle_timeout_termination": False},
            policy_kwargs=dict(net_arch=dict(pi=list(cfg_.actor_hidden), qf=list(cfg_.critic_hidden)),
                               activation_fn=_ACT_MODULES[cfg_.critic_activation], n_critics=2),
            seed=cfg_.seed, device="cpu", verbose=0)
        with self.streams.active():
            # no env (the trainer steps the task): spaces set by hand, then SB3's own setup, as its `load` does
            model = TD3("MlpPolicy", cast(Any, None), _init_setup_model=False, **kwargs)
            model.observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
            model.action_space = spaces.Box(low.astype(np.float32), high.astype(np.float32), (self.act_dim,),
                                            np.float32)
            model.n_envs = 1
            model._setup_model()  # seeds python / numpy / torch with cfg.seed, then builds buffer and policy
        self.model: TD3 = model
        hidden = _ACT_MODULES[cfg_.actor_activation]
        for actor in (model.actor, model.actor_target):  # SB3's one activation_fn: the actor gets its own
            mu = actor.mu
            for i in range(len(mu) - 1):  # the last module is the output tanh (squash_output), kept
                if isinstance(mu[i], tuple(_ACT_MODULES.values())):
                    mu[i] = hidden()
            actor.activation_fn = hidden
        model.set_logger(Logger(None, []))  # losses land in logger.name_to_value; nothing is written
        # SB3's train() sets one learning_rate for every optimiser; this sets actor_lr and critic_lr instead
        setattr(model, "_update_learning_rate", self._set_learning_rates)  # noqa: B010
        self._set_learning_rates([model.actor.optimizer, model.critic.optimizer])
        self.env_steps = 0
        """transitions observed so far"""
        self._net: ActorNet | None = None  # the packed actor, rebuilt when SB3's update counter moves (_actor)
        self._net_key = -1

    # ------------------------------------------------------------------------------------------ counters

    @property
    def critic_updates(self) -> int:
        """Gradient steps of the critics so far (SB3's ``_n_updates``)."""
        return int(self.model._n_updates)

    @property
    def actor_updates(self) -> int:
        """Gradient steps of the actor (= target-network updates) so far.

        SB3 runs one at every ``_n_updates`` divisible by ``policy_delay``, counted over the whole run.
        """
        return self.critic_updates // self.cfg.policy_delay

    @property
    def _buffer(self) -> ReplayBuffer:
        """SB3's replay buffer (built with the model)."""
        rb = self.model.replay_buffer
        assert rb is not None
        return rb

    def _set_learning_rates(self, optimizers: Any = None) -> None:
        """Actor optimiser at ``actor_lr``, critic optimiser at ``critic_lr`` (replaces SB3's one-rate update)."""
        for opt, lr in ((self.model.actor.optimizer, self.cfg.actor_lr),
                        (self.model.critic.optimizer, self.cfg.critic_lr)):
            for group in opt.param_groups:
                group["lr"] = lr

    # ------------------------------------------------------------------------------------------ acting

    act = TD3Agent.act
    """Action in env units, exactly TD3Agent's rule (warm-up uniform, then actor + N(0, act_noise) in the
    normalised space, clipped, mapped onto the bounds), on this agent's own random stream and actor."""

    def _actor(self, obs: np.ndarray) -> np.ndarray:
        """SB3's actor's normalised output in [-1, 1], by the package's actor forward on SB3's current weights."""
        if self._net is None or self._net_key != self.critic_updates:
            a = self.export_actor_numpy()
            self._net = actor_net(a.weights, a.biases, a.activation)
            self._net_key = self.critic_updates
        return act(self._net, obs)

    def actor_torch(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """SB3's actor's own torch forward, normalised ``(batch, act_dim)`` (the reference for :meth:`act`)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.obs_dim)
        with torch.no_grad():
            out: torch.Tensor = self.model.actor(x)
        return out

    def normalize_action(self, act: np.ndarray) -> np.ndarray:
        """Env-unit action -> [-1, 1] (clipped): SB3's ``policy.scale_action``, the space its buffer holds."""
        return np.clip((np.asarray(act, dtype=np.float64) - self._center) / self._half, -1.0, 1.0)

    def scale_action(self, act_norm: np.ndarray) -> np.ndarray:
        """[-1, 1] action -> env units (SB3's ``policy.unscale_action``)."""
        return (self._center + self._half * np.asarray(act_norm, dtype=np.float64)).astype(np.float32)

    def observe(self, obs: np.ndarray, act: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool) -> None:
        """Store a transition in SB3's replay buffer (action normalised, done = ``terminated``); count a step."""
        self._buffer.add(
            np.asarray(obs, dtype=np.float32).reshape(1, self.obs_dim),
            np.asarray(next_obs, dtype=np.float32).reshape(1, self.obs_dim),
            self.normalize_action(act).reshape(1, self.act_dim), np.array([reward], dtype=np.float32),
            np.array([float(bool(terminated))], dtype=np.float32), [{}])
        self.env_steps += 1

    # ------------------------------------------------------------------------------------------ learning

    def maybe_update(self, step: int | None = None) -> int:
        """``update_every`` gradient steps if ``step >= update_after`` and ``step % update_every == 0``.

        TD3Agent's schedule (SpinningUp's). ``step`` defaults to the observed env steps; returns the steps run.
        """
        step = self.env_steps if step is None else int(step)
        cfg = self.cfg
        if step >= cfg.update_after and step % cfg.update_every == 0 and self._buffer.size() > 0:
            self.update(cfg.update_every)
            return cfg.update_every
        return 0

    def update(self, n_steps: int = 1) -> None:
        """``n_steps`` gradient steps of SB3's ``TD3.train`` (critics each step, actor and targets delayed)."""
        if n_steps < 1:
            return
        with self.streams.active():
            self.model.train(gradient_steps=int(n_steps), batch_size=self.cfg.batch_size)

    def losses(self) -> dict[str, float]:
        """SB3's logged losses; NaN before the first.

        The critic loss (sum of both MSEs) averaged over the last burst, the actor loss (-mean Q1) over the actor
        steps of the last burst that had one.
        """
        v = self.model.logger.name_to_value
        return {"critic_loss": float(v["train/critic_loss"]) if "train/critic_loss" in v else math.nan,
                "actor_loss": float(v["train/actor_loss"]) if "train/actor_loss" in v else math.nan}

    # ------------------------------------------------------------------------------------------ export

    def export_actor_numpy(self) -> NumpyActor:
        """SB3's actor in the project's format: weights ``(in, out)``, biases, hidden activation, bounds."""
        ws, bs, hidden = mlp_layers(self.model.actor.mu, self.cfg.actor_activation, "tanh")
        return NumpyActor(tuple(w.astype(np.float32) for w in ws), tuple(b.astype(np.float32) for b in bs), hidden,
                          self.act_low.copy(), self.act_high.copy())

    # ------------------------------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict[str, Any]:
        """Everything an exact resume needs, as tensors and plain Python values (copies)."""
        rb = self._buffer
        n = rb.buffer_size if rb.full else rb.pos
        replay: dict[str, Any] = {k: torch.from_numpy(np.array(getattr(rb, k)[:n])) for k in
                                  ("observations", "next_observations", "actions", "rewards", "dones")}
        replay.update({"pos": int(rb.pos), "full": bool(rb.full), "buffer_size": int(rb.buffer_size)})
        return {
            "config": self.cfg.to_dict(), "obs_dim": self.obs_dim, "act_dim": self.act_dim,
            "act_low": torch.from_numpy(self.act_low.copy()), "act_high": torch.from_numpy(self.act_high.copy()),
            "policy": {k: v.detach().clone() for k, v in self.model.policy.state_dict().items()},
            "actor_opt": _clone(self.model.actor.optimizer.state_dict()),
            "critic_opt": _clone(self.model.critic.optimizer.state_dict()),
            "replay": replay,
            "rng": {"act": self._rng_act.bit_generator.state, "sb3": self.streams.state_dict()},
            "counters": {"env_steps": self.env_steps, "critic_updates": self.critic_updates},
            "losses": self.losses(),
        }

    def save(self, path: str | Path) -> Path:
        """Write a checkpoint atomically (``format`` :data:`SB3_CHECKPOINT_FORMAT`, with a checksum)."""
        p = Path(path)
        state = self.state_dict()
        payload = {"format": SB3_CHECKPOINT_FORMAT, "version": SB3_CHECKPOINT_VERSION, "checksum": _digest(state),
                   "state": state}
        buf = io.BytesIO()
        torch.save(payload, buf)
        atomic_write_bytes(p, buf.getvalue())
        return p

    @staticmethod
    def _read(p: Path) -> dict[str, Any]:
        """The verified ``state`` of a checkpoint; CheckpointError naming ``p`` and the problem."""
        return read_verified(p, SB3_CHECKPOINT_FORMAT, SB3_CHECKPOINT_VERSION, "Stable-Baselines3 TD3 agent")

    @classmethod
    def load(cls, path: str | Path) -> SB3TD3Agent:
        """A new agent in the exact state of a checkpoint (dims, bounds and config from the file)."""
        p = Path(path)
        state = cls._read(p)
        try:
            cfg = TD3Config.from_dict(dict(state["config"]))
            agent = cls(int(state["obs_dim"]), int(state["act_dim"]), state["act_low"].numpy(),
                        state["act_high"].numpy(), cfg)
        except (ConfigError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CheckpointError(f"checkpoint {p}: malformed header ({_one_line(exc)})") from None
        agent._load_state(state, p)
        return agent

    def restore(self, path: str | Path) -> None:
        """Load a checkpoint into this agent; its dims, bounds and whole config must equal this agent's."""
        p = Path(path)
        self._load_state(self._read(p), p)

    def _load_state(self, state: dict[str, Any], p: Path) -> None:
        """Copy a verified checkpoint state into this agent (CheckpointError naming what does not match)."""
        try:
            diffs = []
            if int(state["obs_dim"]) != self.obs_dim or int(state["act_dim"]) != self.act_dim:
                diffs.append(f"obs_dim / act_dim {state['obs_dim']} / {state['act_dim']} in the file, "
                             f"{self.obs_dim} / {self.act_dim} expected")
            if not (np.array_equal(state["act_low"].numpy(), self.act_low)
                    and np.array_equal(state["act_high"].numpy(), self.act_high)):
                diffs.append("other action bounds")
            a, b = dict(state["config"]), self.cfg.to_dict()
            diffs += [f"{k} {a.get(k)} in the file, {b[k]} expected" for k in b if a.get(k) != b[k]]
            if diffs:
                raise CheckpointError(f"checkpoint {p}: does not match this agent: " + "; ".join(diffs))
            self._net = None  # the weights change under the packed actor
            self.model.policy.load_state_dict(state["policy"], strict=True)
            self.model.actor.optimizer.load_state_dict(state["actor_opt"])
            self.model.critic.optimizer.load_state_dict(state["critic_opt"])
            rb, r = self._buffer, state["replay"]
            if int(r["buffer_size"]) != rb.buffer_size:
                raise ValueError(f"replay capacity {r['buffer_size']}, this agent's is {rb.buffer_size}")
            for k in ("observations", "next_observations", "actions", "rewards", "dones"):
                arr = getattr(rb, k)
                rows = r[k].numpy()
                if rows.shape[1:] != arr.shape[1:] or rows.dtype != arr.dtype or len(rows) > len(arr):
                    raise ValueError(f"replay {k}: rows of shape {rows.shape} {rows.dtype}, expected "
                                     f"(n, {', '.join(map(str, arr.shape[1:]))}) {arr.dtype}")
                arr[:] = 0
                arr[:len(rows)] = rows
            rb.timeouts[:] = 0
            rb.pos, rb.full = int(r["pos"]), bool(r["full"])
            self._rng_act.bit_generator.state = state["rng"]["act"]
            self.streams.load_state_dict(state["rng"]["sb3"])
            c = state["counters"]
            self.env_steps = int(c["env_steps"])
            self.model._n_updates = int(c["critic_updates"])
            values = self.model.logger.name_to_value
            for key, name in (("critic_loss", "train/critic_loss"), ("actor_loss", "train/actor_loss")):
                v = float(state["losses"][key])
                if math.isnan(v):
                    values.pop(name, None)
                else:
                    values[name] = v
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError, AttributeError) as exc:
            raise CheckpointError(f"checkpoint {p}: inconsistent content ({_one_line(exc)})") from None
