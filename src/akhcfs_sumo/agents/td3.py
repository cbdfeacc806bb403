"""TD3 (Fujimoto et al. 2018): twin critics, clipped double-Q, target policy smoothing, delayed updates.

:class:`TD3Agent` learns on any observation size and any finite ``Box`` action bounds (actions in [-1, 1]
internally), with OpenAI SpinningUp's hyperparameter names and a global ``policy_delay`` counter, built for speed on
one CPU thread; :func:`configure_torch` sets the process-wide torch settings that speed asks for (the agent itself
changes none). The conventions and the speed techniques: docs/td3.md, section "The agent
(`akhcfs_sumo.agents.td3`)".
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from akhcfs_sumo.agents.checkpoint import _check_match, _digest, _one_line, _read_checkpoint
from akhcfs_sumo.agents.networks import NumpyActor, _Adam, _forward, _Layout, _Pass
from akhcfs_sumo.agents.replay import ReplayBuffer
from akhcfs_sumo.agents.td3_config import CHECKPOINT_FORMAT, CHECKPOINT_VERSION, TD3Config
from akhcfs_sumo.errors import CheckpointError, ConfigError
from akhcfs_sumo.jit import Kernel
from akhcfs_sumo.policy import ActorNet, act, actor_batch, actor_net, actor_workspace

PASSES_KEPT = 8
"""training passes (buffers per network and input size) an agent keeps"""


def configure_torch(threads: int | None = 1, flush_denormal: bool | None = True) -> int:
    """Set torch's process-wide settings for fast training of small networks; returns the previous thread count.

    ``threads``: ``torch.set_num_threads`` (None leaves it). ``flush_denormal``: ``torch.set_flush_denormal``
    for the calling thread (None leaves it): Adam's moment estimates of dead units otherwise decay into
    subnormal floats, which made each optimiser step 10x slower on x86. :class:`TD3Agent` never calls this
    itself; ``akhcfs train`` does.
    """
    previous = torch.get_num_threads()
    if threads is not None:
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(int(threads))
    if flush_denormal is not None:
        torch.set_flush_denormal(bool(flush_denormal))
    return previous


def _clip_unit(x: np.ndarray) -> np.ndarray:
    """``np.clip(x, -1, 1)`` in place: the same values (the max, then the min; NaN stays), a third of its call cost."""
    clipped: np.ndarray = np.minimum(np.maximum(x, -1.0, out=x), 1.0, out=x)
    return clipped


class TD3Agent:
    """A TD3 learner for any continuous-action task with finite bounds.

    Usage per env step: ``a = agent.act(obs, explore=True)``, step the env, ``agent.observe(obs, a, r,
    next_obs, terminated)`` (``terminated`` only for true terminal states, never for a time-limit cut),
    then ``agent.maybe_update()``. ``act(obs, explore=False)`` is the deterministic policy.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_low: float | Sequence[float] | np.ndarray,
                 act_high: float | Sequence[float] | np.ndarray, cfg: TD3Config | None = None) -> None:
        """Networks, optimisers, replay buffer and random streams, all seeded from ``cfg.seed``.

        No process-wide torch setting is changed; call :func:`configure_torch` first for one thread and
        flushed subnormals (the speed ``docs/td3.md`` reports).
        """
        self.cfg = cfg if cfg is not None else TD3Config()
        if int(obs_dim) < 1 or int(act_dim) < 1:
            raise ValueError(f"obs_dim and act_dim must be >= 1, got {obs_dim} and {act_dim}")
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        low = np.broadcast_to(np.asarray(act_low, dtype=np.float64), (self.act_dim,)).copy()
        high = np.broadcast_to(np.asarray(act_high, dtype=np.float64), (self.act_dim,)).copy()
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high)) and np.all(high > low)):
            raise ValueError(f"action bounds must be finite with high > low, got low={low}, high={high}")
        self.act_low, self.act_high = low, high
        self._center = (high + low) / 2.0
        self._half = (high - low) / 2.0

        cfg_ = self.cfg
        s_act, s_replay, s_torch = np.random.SeedSequence(cfg_.seed).spawn(3)
        self._rng_act = np.random.Generator(np.random.PCG64(s_act))
        """warm-up actions and exploration noise"""
        self._rng_replay = np.random.Generator(np.random.PCG64(s_replay))
        """replay sampling"""
        self._gen = torch.Generator().manual_seed(int(s_torch.generate_state(1, np.uint64)[0] >> np.uint64(1)))
        """initial weights, then target-policy smoothing noise"""

        self._a_layout = _Layout([self.obs_dim, *cfg_.actor_hidden, self.act_dim], 1)
        self._c_layout = _Layout([self.obs_dim + self.act_dim, *cfg_.critic_hidden, 1], 2)
        # flat parameter vectors (online, target) and gradient buffers; everything else is views of them
        self.actor = self._a_layout.init(self._gen)
        self.critic = self._c_layout.init(self._gen)
        self.actor_target = self.actor.clone()
        self.critic_target = self.critic.clone()
        self._actor_grad = torch.zeros_like(self.actor)
        self._critic_grad = torch.zeros_like(self.critic)
        self._aw, self._ab = self._a_layout.views(self.actor)
        self._cw, self._cb = self._c_layout.views(self.critic)
        self._aw_t, self._ab_t = self._a_layout.views(self.actor_target)
        self._cw_t, self._cb_t = self._c_layout.views(self.critic_target)
        self._agw, self._agb = self._a_layout.views(self._actor_grad)
        self._cgw, self._cgb = self._c_layout.views(self._critic_grad)
        self._q1w = [w[0] for w in self._cw]  # first critic head as a plain MLP (actor loss)
        self._q1b = [b[0] for b in self._cb]
        a_act, c_act = cfg_.actor_activation, cfg_.critic_activation
        self._nets: dict[str, tuple[list[torch.Tensor], list[torch.Tensor], str, bool]] = {
            "actor": (self._aw, self._ab, a_act, True), "actor_target": (self._aw_t, self._ab_t, a_act, True),
            "critic": (self._cw, self._cb, c_act, False), "critic_target": (self._cw_t, self._cb_t, c_act, False),
            "q1": (self._q1w, self._q1b, c_act, False)}
        """each network's layers, hidden activation and output tanh, by name (see :meth:`_pass`)"""
        self._passes: dict[tuple[str, int], _Pass] = {}
        self.actor_opt = _Adam(self.actor, self._actor_grad, cfg_.actor_lr)
        self.critic_opt = _Adam(self.critic, self._critic_grad, cfg_.critic_lr)
        self.buffer = ReplayBuffer(self.obs_dim, self.act_dim, cfg_.buffer_size)
        self._dq1 = torch.full((cfg_.batch_size, 1), -1.0 / cfg_.batch_size)
        # the hot loop's scalars as 0-dim float32 tensors: the values a Python number is rounded to there, without
        # wrapping one in a tensor at every op
        self._td_scale = torch.tensor(2.0 / cfg_.batch_size)
        self._one, self._gamma = torch.tensor(1.0), torch.tensor(cfg_.gamma)

        self.env_steps = 0
        """transitions observed so far"""
        self.critic_updates = 0
        """gradient steps of the critics so far"""
        self.actor_updates = 0
        """gradient steps of the actor (= target-network updates) so far"""
        # numpy views sharing memory with the actor's parameters (updated in place by Adam and restore)
        self._np_w = tuple(w.numpy() for w in self._aw)
        self._np_b = tuple(b.numpy() for b in self._ab)
        self._net: ActorNet | None = None  # the packed actor, rebuilt when actor_updates moves (see _actor)
        self._net_key = -1
        self._act_kernel: Kernel | None = None  # the compiled forward and its workspace, from the first action on
        self._act_work: np.ndarray | None = None
        self._last_td: torch.Tensor | None = None
        self._last_q1: torch.Tensor | None = None

    # ------------------------------------------------------------------------------------------ acting

    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Action in env units for ``(obs_dim,)`` (or ``(batch, obs_dim)``) observations.

        ``explore=False``: the deterministic actor output, no noise and no random stream touched.
        ``explore=True``: uniform random over the bounds during the first ``start_steps`` observed steps,
        afterwards the actor output plus N(0, act_noise) (fraction of the half-range), clipped to bounds.
        """
        if explore and self.env_steps < self.cfg.start_steps:
            shape = (*np.shape(obs)[:-1], self.act_dim)
            a = self._rng_act.uniform(-1.0, 1.0, size=shape)
        else:
            a = self._actor(obs)
            if explore and self.cfg.act_noise > 0.0:
                a = _clip_unit(a + self._rng_act.normal(0.0, self.cfg.act_noise, size=a.shape))
        return (self._center + self._half * a).astype(np.float32)

    def _actor(self, obs: np.ndarray) -> np.ndarray:
        """The actor's normalised output in [-1, 1] through the package's one forward pass.

        The packed network is rebuilt only after the actor's weights changed (an update or a restore).
        """
        if self._net_key != self.actor_updates or self._net is None:
            self._net = actor_net(self._np_w, self._np_b, self.cfg.actor_activation)
            self._net_key = self.actor_updates
        if self._act_kernel is None:  # here, not in __init__: building it makes numba's one-time set-up (~0.6 s)
            self._act_kernel, self._act_work = Kernel(actor_batch), actor_workspace(self._net)
        return act(self._net, obs, self._act_work, self._act_kernel)

    def normalize_action(self, act: np.ndarray) -> np.ndarray:
        """Env-unit action -> [-1, 1] (clipped)."""
        return _clip_unit((np.asarray(act, dtype=np.float64) - self._center) / self._half)

    def scale_action(self, act_norm: np.ndarray) -> np.ndarray:
        """[-1, 1] action -> env units."""
        return (self._center + self._half * np.asarray(act_norm, dtype=np.float64)).astype(np.float32)

    def observe(self, obs: np.ndarray, act: np.ndarray, reward: float, next_obs: np.ndarray,
                terminated: bool) -> None:
        """Store a transition and count an env step.

        ``act`` is the action actually executed, in env units (it may differ from :meth:`act`'s output,
        e.g. a blended command). ``next_obs`` is the observation the step returned (also at a time-limit
        cut, never the reset observation). ``terminated`` marks true terminal states only: the TD target
        bootstraps through time-limit truncations.
        """
        self.buffer.add(obs, self.normalize_action(act), float(reward), next_obs, bool(terminated))
        self.env_steps += 1

    # ------------------------------------------------------------------------------------------ learning

    def maybe_update(self, step: int | None = None) -> int:
        """Run ``update_every`` gradient steps if ``step >= update_after`` and ``step % update_every == 0``.

        SpinningUp's schedule. ``step`` defaults to the observed env steps; returns the gradient steps run.
        """
        step = self.env_steps if step is None else int(step)
        cfg = self.cfg
        if step >= cfg.update_after and step % cfg.update_every == 0 and len(self.buffer) > 0:
            self.update(cfg.update_every)
            return cfg.update_every
        return 0

    def update(self, n_steps: int = 1) -> None:
        """Run ``n_steps`` critic gradient steps (with the delayed actor/target updates they trigger)."""
        if n_steps < 1:
            return
        cfg = self.cfg
        rows = self.buffer.sample(self._rng_replay, n_steps, cfg.batch_size)
        noise = torch.randn((n_steps, cfg.batch_size, self.act_dim), generator=self._gen)
        noise.mul_(cfg.target_noise).clamp_(-cfg.noise_clip, cfg.noise_clip)
        with torch.inference_mode():  # no autograd bookkeeping at all: cheaper per op than no_grad
            batches = rows.unbind(0)
            critic_in = rows[:, :, self.buffer.sl_obs_act].unsqueeze(1).expand(-1, 2, -1, -1).unbind(0)
            i = 0
            while i < n_steps:
                # the critic steps up to the next actor/target update all use the same target networks:
                # their TD targets are computed in one batched forward
                seg = min(cfg.policy_delay - self.critic_updates % cfg.policy_delay, n_steps - i)
                y = self._td_targets(rows[i:i + seg], noise[i:i + seg]).unbind(0)
                for j in range(seg):
                    self._critic_step(critic_in[i + j], y[j])
                i += seg
                if self.critic_updates % cfg.policy_delay == 0:
                    self._actor_step(batches[i - 1])

    def _pass(self, net: str, rows: int) -> _Pass:
        """The training pass of network ``net`` (a key of ``_nets``) on ``rows`` inputs, built at its first use.

        At most :data:`PASSES_KEPT` are kept (the oldest goes first): the sizes of the TD-target passes follow the
        segments between target updates, of which a large ``policy_delay`` makes many.
        """
        p = self._passes.get((net, rows))
        if p is None:
            ws, bs, activation, out_tanh = self._nets[net]
            lead = (ws[0].shape[0], rows) if ws[0].dim() == 3 else (rows,)
            if len(self._passes) >= PASSES_KEPT:
                del self._passes[next(iter(self._passes))]
            with torch.inference_mode(False):  # plain tensors: a step called outside update writes them too
                p = self._passes[(net, rows)] = _Pass(ws, bs, activation, out_tanh, lead)
        return p

    def _td_targets(self, rows: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """``r + gamma (1 - terminated) min_i Q'_i(s', clip(pi'(s') + eps))`` for ``(k, batch, width)`` rows.

        ``noise`` ``(k, batch, act_dim)`` is the already clipped smoothing noise eps. Returns ``(k, batch, 1)``.
        """
        buf = self.buffer
        k, b = rows.shape[0], rows.shape[1]
        next_obs = rows[:, :, buf.sl_next_obs].reshape(k * b, self.obs_dim)
        a2 = self._pass("actor_target", k * b).forward(next_obs)
        a2 = a2.add_(noise.reshape(k * b, self.act_dim)).clamp_(-1.0, 1.0)
        x = torch.cat((next_obs, a2), dim=1).unsqueeze(0).expand(2, -1, -1)
        q = self._pass("critic_target", k * b).forward(x)
        q_min = torch.minimum(q[0], q[1]).view(k, b, 1)
        not_done = rows[:, :, buf.col_done:buf.col_done + 1].neg().add_(self._one).mul_(self._gamma)
        return torch.addcmul(rows[:, :, buf.col_rew:buf.col_rew + 1], not_done, q_min)

    def _critic_step(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """One Adam step on ``sum_i mean_batch (Q_i(s, a) - y)^2`` (both critics, gradients by hand).

        ``x``: the batch's ``(s, a)`` for both heads, ``(2, batch, obs_dim + act_dim)``; ``y``: its TD targets.
        """
        b = x.shape[1]
        critic = self._pass("critic", b)
        td = critic.forward(x) - y
        scale = self._td_scale if b == self.cfg.batch_size else torch.tensor(2.0 / b)
        critic.backward(td * scale, self._cgw, self._cgb)
        self.critic_opt.step()
        self.critic_updates += 1
        self._last_td = td

    def _actor_step(self, rows: torch.Tensor) -> None:
        """One Adam step on ``-mean Q1(s, pi(s))`` (gradients by hand), then Polyak averaging of all targets."""
        obs = rows[:, self.buffer.sl_obs]
        b = obs.shape[0]
        actor, q1_pass = self._pass("actor", b), self._pass("q1", b)
        pi = actor.forward(obs)
        q1 = q1_pass.forward(torch.cat((obs, pi), dim=1))
        dq = self._dq1 if b == self._dq1.shape[0] else torch.full((b, 1), -1.0 / b)
        dx = q1_pass.backward(dq, need_input_grad=True)
        assert dx is not None
        actor.backward(dx[:, self.obs_dim:], self._agw, self._agb)
        self.actor_opt.step()
        torch._foreach_lerp_([self.actor_target, self.critic_target], [self.actor, self.critic], self.cfg.tau)
        self.actor_updates += 1
        self._last_q1 = q1

    def losses(self) -> dict[str, float]:
        """Last critic loss (sum of both MSEs) and actor loss (-mean Q1); NaN before the first update.

        Reading them synchronises; call it for logging only.
        """
        td, q1 = self._last_td, self._last_q1
        return {"critic_loss": float(td.square().sum() / td.shape[1]) if td is not None else math.nan,
                "actor_loss": float(-q1.mean()) if q1 is not None else math.nan}

    # ------------------------------------------------------------------------------------------ export

    def export_actor_numpy(self) -> NumpyActor:
        """Snapshot of the actor as numpy arrays, evaluated by the package's one actor forward pass."""
        return NumpyActor(tuple(w.copy() for w in self._np_w), tuple(b.copy() for b in self._np_b),
                          self.cfg.actor_activation, self.act_low.copy(), self.act_high.copy())

    def actor_torch(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """The actor's normalised output computed by torch, ``(batch, act_dim)`` (reference for numpy)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.obs_dim)
        with torch.no_grad():
            return _forward(self._aw, self._ab, self.cfg.actor_activation, True, x)

    def critic_torch(self, obs: np.ndarray, act: np.ndarray, target: bool = False) -> torch.Tensor:
        """Both critics' Q(obs, act) for env-unit actions, shape ``(2, batch, 1)`` (online or target nets)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.obs_dim)
        a = torch.as_tensor(self.normalize_action(act).astype(np.float32)).reshape(-1, self.act_dim)
        ws, bs = (self._cw_t, self._cb_t) if target else (self._cw, self._cb)
        with torch.no_grad():
            return _forward(ws, bs, self.cfg.critic_activation, False,
                            torch.cat((o, a), 1).unsqueeze(0).expand(2, -1, -1))

    # ------------------------------------------------------------------------------------------ checkpoints

    def state_dict(self) -> dict[str, Any]:
        """Everything needed for an exact resume, as tensors and plain Python types only."""
        return {
            "config": self.cfg.to_dict(),
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "act_low": torch.from_numpy(self.act_low.copy()),
            "act_high": torch.from_numpy(self.act_high.copy()),
            "actor": self.actor.clone(),
            "critic": self.critic.clone(),
            "actor_target": self.actor_target.clone(),
            "critic_target": self.critic_target.clone(),
            "actor_opt": self.actor_opt.state_dict(),
            "critic_opt": self.critic_opt.state_dict(),
            "replay": self.buffer.state_dict(),
            "rng": {"numpy_act": self._rng_act.bit_generator.state,
                    "numpy_replay": self._rng_replay.bit_generator.state,
                    "torch": self._gen.get_state()},
            "counters": {"env_steps": self.env_steps, "critic_updates": self.critic_updates,
                         "actor_updates": self.actor_updates},
        }

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write a checkpoint atomically (temp file in the same folder, fsync, ``os.replace``)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        state = self.state_dict()
        payload = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "checksum": _digest(state),
                   "state": state}
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                torch.save(payload, f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, p)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, obs_dim: int | None = None, act_dim: int | None = None,
             cfg: TD3Config | None = None) -> TD3Agent:
        """A new agent from a checkpoint (``torch.load(weights_only=True)``), in the exact saved state.

        Given ``obs_dim`` / ``act_dim`` / ``cfg`` must match the file. CheckpointError naming the file on
        a missing, corrupt, truncated, foreign or mismatched file.
        """
        p = Path(path)
        state = _read_checkpoint(p)
        try:
            file_cfg = TD3Config.from_dict(dict(state["config"]))
            f_obs, f_act = int(state["obs_dim"]), int(state["act_dim"])
            low, high = state["act_low"].numpy(), state["act_high"].numpy()
        except (ConfigError, KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CheckpointError(f"checkpoint {p}: malformed header ({_one_line(exc)})") from None
        _check_match(p, f_obs, f_act, file_cfg, obs_dim, act_dim, cfg)
        try:
            agent = cls(f_obs, f_act, low, high, file_cfg)
        except ValueError as exc:
            raise CheckpointError(f"checkpoint {p}: malformed header ({_one_line(exc)})") from None
        agent._load_state(state, p)
        return agent

    def restore(self, path: str | os.PathLike[str]) -> None:
        """Load a checkpoint into this agent; its dims, bounds and whole config must equal this agent's."""
        p = Path(path)
        state = _read_checkpoint(p)
        try:
            file_cfg = TD3Config.from_dict(dict(state["config"]))
            f_obs, f_act = int(state["obs_dim"]), int(state["act_dim"])
        except (ConfigError, KeyError, TypeError, ValueError) as exc:
            raise CheckpointError(f"checkpoint {p}: malformed header ({_one_line(exc)})") from None
        _check_match(p, f_obs, f_act, file_cfg, self.obs_dim, self.act_dim, self.cfg)
        self._load_state(state, p)

    def _load_state(self, state: dict[str, Any], p: Path) -> None:
        """Copy a verified checkpoint state into this (structurally identical) agent."""
        self._net = None  # the weights change under the packed actor
        try:
            low, high = state["act_low"].numpy(), state["act_high"].numpy()
            if not (np.array_equal(low, self.act_low) and np.array_equal(high, self.act_high)):
                raise ValueError(f"action bounds [{low}, {high}] differ from [{self.act_low}, {self.act_high}]")
            names = ("actor", "critic", "actor_target", "critic_target")
            for name in names:
                mine, theirs = getattr(self, name), state[name]
                if not isinstance(theirs, torch.Tensor) or theirs.shape != mine.shape or theirs.dtype != mine.dtype:
                    raise ValueError(f"{name}: tensor of shape {tuple(getattr(theirs, 'shape', ()))}, "
                                     f"expected {tuple(mine.shape)} float32")
            for name in names:
                getattr(self, name).copy_(state[name])
            self.actor_opt.load_state_dict(state["actor_opt"])
            self.critic_opt.load_state_dict(state["critic_opt"])
            self.buffer.load_state_dict(state["replay"])
            rng = state["rng"]
            self._rng_act.bit_generator.state = rng["numpy_act"]
            self._rng_replay.bit_generator.state = rng["numpy_replay"]
            self._gen.set_state(rng["torch"])
            c = state["counters"]
            self.env_steps = int(c["env_steps"])
            self.critic_updates = int(c["critic_updates"])
            self.actor_updates = int(c["actor_updates"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            raise CheckpointError(f"checkpoint {p}: inconsistent content ({_one_line(exc)})") from None

