"""TD3 (Fujimoto et al. 2018): twin critics, clipped double-Q, target policy smoothing, delayed updates.

Environment-agnostic: any observation size, any finite ``Box`` action bounds. Internally every action lies
in [-1, 1] (the actor ends in ``tanh``) and is mapped affinely to ``[act_low, act_high]``; all noises are
therefore fractions of the action half-range. The hyperparameters carry OpenAI SpinningUp's names
(``replay_size`` is ``buffer_size`` here) and semantics, with one deliberate difference: ``policy_delay``
counts critic updates globally (the actor and the target networks are updated once every ``policy_delay``
critic updates, across update bursts), where SpinningUp's code restarts its counter at every burst of
``update_every`` updates. See ``docs/td3.md``.

Speed (one CPU thread; the networks are tiny, so the cost is per-operation overhead, not arithmetic): the
twin critics are one stacked network evaluating both heads with one ``baddbmm`` per layer; every network's
parameters, gradients, targets and Adam moments are single flat vectors (Adam is one fused-kernel call,
Polyak averaging one ``lerp_``); gradients are computed by a hand-written backward pass (checked against
autograd in the tests) instead of the autograd engine; acting uses numpy views of the actor weights (no
torch call per env step); the replay buffer is one preallocated float32 array from which a whole burst of
mini-batches is gathered at once; the TD targets of all critic steps between two target-network updates
are computed in one batched forward. No ``.item()`` on the hot path.

Creating a :class:`TD3Agent` calls ``torch.set_num_threads(1)`` (process-wide: these networks are far too
small for intra-op parallelism, which only adds synchronisation cost) and ``torch.set_flush_denormal(True)``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch

from akhcfs_sumo.agents.replay import ReplayBuffer
from akhcfs_sumo.errors import CheckpointError, ConfigError

CHECKPOINT_FORMAT = "akhcfs_sumo.td3"
"""value of the ``format`` key of every TD3 checkpoint"""
CHECKPOINT_VERSION = 1
"""version of the checkpoint layout written by :meth:`TD3Agent.save`"""

Activation = Literal["tanh", "relu"]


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
            if getattr(self, name) not in _TORCH_ACT:
                raise ConfigError(f"config key '{name}': {getattr(self, name)!r} is not one of {list(_TORCH_ACT)}")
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
        from akhcfs_sumo.config import from_dict

        return from_dict(cls, data)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (tuples as lists), accepted back by :meth:`from_dict`."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}


# ----------------------------------------------------------------------------------------------- networks

_TORCH_ACT: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"tanh": torch.tanh, "relu": torch.relu}


def _relu_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = relu(z), given h."""
    return torch.ops.aten.threshold_backward.default(grad, out, 0.0)


def _tanh_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = tanh(z), given h."""
    return torch.ops.aten.tanh_backward.default(grad, out)


_TORCH_ACT_BWD: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "tanh": _tanh_backward, "relu": _relu_backward}


def _np_relu(x: np.ndarray) -> np.ndarray:
    return np.maximum(x, 0.0, out=x)


def _np_tanh(x: np.ndarray) -> np.ndarray:
    return np.tanh(x, out=x)


_NUMPY_ACT: dict[str, Callable[[np.ndarray], np.ndarray]] = {"tanh": _np_tanh, "relu": _np_relu}


class _Layout:
    """An MLP's parameters as views of one flat float32 vector.

    ``heads == 1``: layer i has ``W (in, out)`` and ``b (out,)`` and computes ``x @ W + b``.
    ``heads > 1``: ``heads`` independent MLPs of the same shape stacked, ``W (heads, in, out)`` and
    ``b (heads, 1, out)``, evaluated together with one ``baddbmm`` per layer on ``(heads, batch, in)``.
    """

    def __init__(self, sizes: Sequence[int], heads: int) -> None:
        self.sizes = tuple(int(s) for s in sizes)
        self.heads = int(heads)
        self.shapes: list[tuple[tuple[int, ...], tuple[int, ...]]] = []
        for fan_in, fan_out in itertools.pairwise(self.sizes):
            if heads > 1:
                self.shapes.append(((heads, fan_in, fan_out), (heads, 1, fan_out)))
            else:
                self.shapes.append(((fan_in, fan_out), (fan_out,)))
        self.numel = sum(math.prod(w) + math.prod(b) for w, b in self.shapes)

    def views(self, flat: torch.Tensor) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """Weight and bias views into ``flat`` (they see every in-place update of ``flat``)."""
        ws, bs, o = [], [], 0
        for w_shape, b_shape in self.shapes:
            n = math.prod(w_shape)
            ws.append(flat[o:o + n].view(w_shape))
            o += n
            n = math.prod(b_shape)
            bs.append(flat[o:o + n].view(b_shape))
            o += n
        return ws, bs

    def init(self, gen: torch.Generator) -> torch.Tensor:
        """Fresh flat parameters, ``torch.nn.Linear``'s default law U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
        flat = torch.empty(self.numel, dtype=torch.float32)
        for w, b in zip(*self.views(flat), strict=True):
            bound = 1.0 / math.sqrt(w.shape[-2])
            w.copy_(torch.rand(w.shape, generator=gen).mul_(2.0 * bound).sub_(bound))
            b.copy_(torch.rand(b.shape, generator=gen).mul_(2.0 * bound).sub_(bound))
        return flat


def _forward(ws: Sequence[torch.Tensor], bs: Sequence[torch.Tensor], act: Callable[[torch.Tensor], torch.Tensor],
             out_tanh: bool, x: torch.Tensor, cache: list[torch.Tensor] | None = None) -> torch.Tensor:
    """MLP forward; with ``cache``, appends every layer input and finally the output (for the backward)."""
    n = len(ws)
    for i in range(n):
        if cache is not None:
            cache.append(x)
        w = ws[i]
        x = torch.baddbmm(bs[i], x, w) if w.dim() == 3 else torch.addmm(bs[i], x, w)
        if i < n - 1:
            x = act(x)
        elif out_tanh:
            x = torch.tanh(x)
    if cache is not None:
        cache.append(x)
    return x


def _backward(ws: Sequence[torch.Tensor], act_bwd: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
              out_tanh: bool, cache: list[torch.Tensor], grad_out: torch.Tensor,
              gws: Sequence[torch.Tensor] | None = None, gbs: Sequence[torch.Tensor] | None = None,
              need_input_grad: bool = False) -> torch.Tensor | None:
    """Hand-written backward of :func:`_forward` (autograd's result, without the autograd engine's cost).

    Writes dL/dW and dL/db into ``gws`` / ``gbs`` when given; returns dL/dinput if ``need_input_grad``.
    """
    n = len(ws)
    d = _tanh_backward(grad_out, cache[n]) if out_tanh else grad_out
    for i in range(n - 1, -1, -1):
        if i < n - 1:
            d = act_bwd(d, cache[i + 1])
        w = ws[i]
        stacked = w.dim() == 3
        if gws is not None and gbs is not None:
            if stacked:
                torch.bmm(cache[i].mT, d, out=gws[i])
                torch.sum(d, dim=1, keepdim=True, out=gbs[i])
            else:
                torch.mm(cache[i].mT, d, out=gws[i])
                torch.sum(d, dim=0, out=gbs[i])
        if i > 0 or need_input_grad:
            d = torch.bmm(d, w.mT) if stacked else torch.mm(d, w.mT)
    return d if need_input_grad else None


class _Adam:
    """Adam (Kingma and Ba; torch's defaults betas (0.9, 0.999), eps 1e-8) on one flat parameter vector.

    Runs torch's fused CPU Adam kernel directly (the same kernel as ``torch.optim.Adam(fused=True)``),
    without the optimiser wrapper's per-call bookkeeping; plain tensor ops where that kernel is missing.
    """

    def __init__(self, param: torch.Tensor, grad: torch.Tensor, lr: float, betas: tuple[float, float] = (0.9, 0.999),
                 eps: float = 1e-8) -> None:
        self.param, self.grad = param, grad
        self.lr, self.beta1, self.beta2, self.eps = float(lr), float(betas[0]), float(betas[1]), float(eps)
        self.exp_avg = torch.zeros_like(param)
        self.exp_avg_sq = torch.zeros_like(param)
        self.step_count = torch.zeros((), dtype=torch.float32)

    def step(self) -> None:
        """One Adam update of ``param`` from ``grad``."""
        self.step_count.add_(1.0)
        if _HAS_FUSED_ADAM:
            torch._fused_adam_([self.param], [self.grad], [self.exp_avg], [self.exp_avg_sq], [], [self.step_count],
                               lr=self.lr, beta1=self.beta1, beta2=self.beta2, weight_decay=0.0, eps=self.eps,
                               amsgrad=False, maximize=False)
            return
        t = float(self.step_count)
        self.exp_avg.lerp_(self.grad, 1.0 - self.beta1)
        self.exp_avg_sq.mul_(self.beta2).addcmul_(self.grad, self.grad, value=1.0 - self.beta2)
        denom = self.exp_avg_sq.sqrt().div_(math.sqrt(1.0 - self.beta2 ** t)).add_(self.eps)
        self.param.addcdiv_(self.exp_avg, denom, value=-self.lr / (1.0 - self.beta1 ** t))

    def state_dict(self) -> dict[str, Any]:
        """Moment estimates and step count."""
        return {"exp_avg": self.exp_avg.clone(), "exp_avg_sq": self.exp_avg_sq.clone(),
                "step": self.step_count.clone(), "lr": self.lr, "betas": (self.beta1, self.beta2), "eps": self.eps}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict`'s content (shapes must match)."""
        for name in ("exp_avg", "exp_avg_sq"):
            t = state[name]
            if not isinstance(t, torch.Tensor) or t.shape != self.param.shape:
                raise ValueError(f"optimiser {name} of shape {tuple(getattr(t, 'shape', ()))}, "
                                 f"expected {tuple(self.param.shape)}")
        self.exp_avg.copy_(state["exp_avg"])
        self.exp_avg_sq.copy_(state["exp_avg_sq"])
        self.step_count.copy_(state["step"])


_HAS_FUSED_ADAM = hasattr(torch, "_fused_adam_")


def numpy_actor_forward(weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], activation: str,
                        obs: np.ndarray) -> np.ndarray:
    """Pure-numpy actor: ``x <- act(x @ W + b)`` per hidden layer, ``tanh(x @ W + b)`` at the output.

    ``weights[i]`` has shape ``(in, out)`` and ``biases[i]`` shape ``(out,)``; ``obs`` is ``(obs_dim,)`` or
    ``(batch, obs_dim)``. Returns the normalised action in [-1, 1] (float32).
    """
    act = _NUMPY_ACT[activation]
    x = np.asarray(obs, dtype=np.float32)
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        x = x @ w
        x += b
        x = act(x) if i < last else np.tanh(x, out=x)
    return x


@dataclass(frozen=True)
class NumpyActor:
    """The actor as plain numpy arrays (a snapshot, independent of the agent) and its forward function."""

    weights: tuple[np.ndarray, ...]
    """weight matrices, ``weights[i]`` of shape ``(in, out)``: layer i computes ``x @ W + b``"""
    biases: tuple[np.ndarray, ...]
    """bias vectors, ``biases[i]`` of shape ``(out,)``"""
    activation: str
    """hidden-layer activation ("tanh" or "relu"); the output layer is tanh"""
    act_low: np.ndarray
    """lower action bound, env units"""
    act_high: np.ndarray
    """upper action bound, env units"""

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """Normalised action in [-1, 1] for ``(obs_dim,)`` or ``(batch, obs_dim)`` observations."""
        return numpy_actor_forward(self.weights, self.biases, self.activation, obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action in env units (the agent's ``act(obs, explore=False)``)."""
        center = (self.act_high + self.act_low) / 2.0
        half = (self.act_high - self.act_low) / 2.0
        return (center + half * self.forward(obs)).astype(np.float32)


# ----------------------------------------------------------------------------------------------- agent


class TD3Agent:
    """A TD3 learner for any continuous-action task with finite bounds.

    Usage per env step: ``a = agent.act(obs, explore=True)``, step the env, ``agent.observe(obs, a, r,
    next_obs, terminated)`` (``terminated`` only for true terminal states, never for a time-limit cut),
    then ``agent.maybe_update()``. ``act(obs, explore=False)`` is the deterministic policy.
    """

    def __init__(self, obs_dim: int, act_dim: int, act_low: float | Sequence[float] | np.ndarray,
                 act_high: float | Sequence[float] | np.ndarray, cfg: TD3Config | None = None) -> None:
        """Networks, optimisers, replay buffer and random streams, all seeded from ``cfg.seed``.

        Sets ``torch.set_num_threads(1)`` for the whole process and ``torch.set_flush_denormal(True)`` (this
        thread computes subnormal floats as zero: Adam's moment estimates of dead units otherwise decay into
        subnormals, which made each optimiser step 10x slower on x86).
        """
        torch.set_num_threads(1)
        torch.set_flush_denormal(True)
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
        self._a_act = _TORCH_ACT[cfg_.actor_activation]
        self._c_act = _TORCH_ACT[cfg_.critic_activation]
        self._a_act_bwd = _TORCH_ACT_BWD[cfg_.actor_activation]
        self._c_act_bwd = _TORCH_ACT_BWD[cfg_.critic_activation]
        self.actor_opt = _Adam(self.actor, self._actor_grad, cfg_.actor_lr)
        self.critic_opt = _Adam(self.critic, self._critic_grad, cfg_.critic_lr)
        self.buffer = ReplayBuffer(self.obs_dim, self.act_dim, cfg_.buffer_size)
        self._dq1 = torch.full((cfg_.batch_size, 1), -1.0 / cfg_.batch_size)

        self.env_steps = 0
        """transitions observed so far"""
        self.critic_updates = 0
        """gradient steps of the critics so far"""
        self.actor_updates = 0
        """gradient steps of the actor (= target-network updates) so far"""
        # numpy views sharing memory with the actor's parameters (updated in place by Adam and restore)
        self._np_w = tuple(w.numpy() for w in self._aw)
        self._np_b = tuple(b.numpy() for b in self._ab)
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
            a = numpy_actor_forward(self._np_w, self._np_b, self.cfg.actor_activation, obs)
            if explore and self.cfg.act_noise > 0.0:
                a = a + self._rng_act.normal(0.0, self.cfg.act_noise, size=a.shape)
                np.clip(a, -1.0, 1.0, out=a)
        return (self._center + self._half * a).astype(np.float32)

    def normalize_action(self, act: np.ndarray) -> np.ndarray:
        """Env-unit action -> [-1, 1] (clipped)."""
        return np.clip((np.asarray(act, dtype=np.float64) - self._center) / self._half, -1.0, 1.0)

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
        with torch.no_grad():
            i = 0
            while i < n_steps:
                # the critic steps up to the next actor/target update all use the same target networks:
                # their TD targets are computed in one batched forward
                seg = min(cfg.policy_delay - self.critic_updates % cfg.policy_delay, n_steps - i)
                y = self._td_targets(rows[i:i + seg], noise[i:i + seg])
                for j in range(seg):
                    self._critic_step(rows[i + j], y[j])
                i += seg
                if self.critic_updates % cfg.policy_delay == 0:
                    self._actor_step(rows[i - 1])

    def _td_targets(self, rows: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """``r + gamma (1 - terminated) min_i Q'_i(s', clip(pi'(s') + eps))`` for ``(k, batch, width)`` rows.

        ``noise`` ``(k, batch, act_dim)`` is the already clipped smoothing noise eps. Returns ``(k, batch, 1)``.
        """
        buf, cfg = self.buffer, self.cfg
        k, b = rows.shape[0], rows.shape[1]
        next_obs = rows[:, :, buf.sl_next_obs].reshape(k * b, self.obs_dim)
        a2 = _forward(self._aw_t, self._ab_t, self._a_act, True, next_obs)
        a2 = a2.add_(noise.reshape(k * b, self.act_dim)).clamp_(-1.0, 1.0)
        x = torch.cat((next_obs, a2), dim=1).unsqueeze(0).expand(2, -1, -1)
        q = _forward(self._cw_t, self._cb_t, self._c_act, False, x)
        q_min = torch.minimum(q[0], q[1]).view(k, b, 1)
        not_done = rows[:, :, buf.col_done:buf.col_done + 1].neg().add_(1.0).mul_(cfg.gamma)
        return torch.addcmul(rows[:, :, buf.col_rew:buf.col_rew + 1], not_done, q_min)

    def _critic_step(self, rows: torch.Tensor, y: torch.Tensor) -> None:
        """One Adam step on ``sum_i mean_batch (Q_i(s, a) - y)^2`` (both critics, gradients by hand)."""
        b = rows.shape[0]
        x = rows[:, self.buffer.sl_obs_act].unsqueeze(0).expand(2, -1, -1)
        cache: list[torch.Tensor] = []
        q = _forward(self._cw, self._cb, self._c_act, False, x, cache)
        td = q - y
        _backward(self._cw, self._c_act_bwd, False, cache, td * (2.0 / b), self._cgw, self._cgb)
        self.critic_opt.step()
        self.critic_updates += 1
        self._last_td = td

    def _actor_step(self, rows: torch.Tensor) -> None:
        """One Adam step on ``-mean Q1(s, pi(s))`` (gradients by hand), then Polyak averaging of all targets."""
        obs = rows[:, self.buffer.sl_obs]
        b = obs.shape[0]
        cache_a: list[torch.Tensor] = []
        pi = _forward(self._aw, self._ab, self._a_act, True, obs, cache_a)
        cache_q: list[torch.Tensor] = []
        q1 = _forward(self._q1w, self._q1b, self._c_act, False, torch.cat((obs, pi), dim=1), cache_q)
        dq = self._dq1 if b == self._dq1.shape[0] else torch.full((b, 1), -1.0 / b)
        dx = _backward(self._q1w, self._c_act_bwd, False, cache_q, dq, need_input_grad=True)
        assert dx is not None
        _backward(self._aw, self._a_act_bwd, True, cache_a, dx[:, self.obs_dim:], self._agw, self._agb)
        self.actor_opt.step()
        self.actor_target.lerp_(self.actor, self.cfg.tau)
        self.critic_target.lerp_(self.critic, self.cfg.tau)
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
        """Snapshot of the actor as numpy arrays plus its pure-numpy forward (equal to torch within 1e-6)."""
        return NumpyActor(tuple(w.copy() for w in self._np_w), tuple(b.copy() for b in self._np_b),
                          self.cfg.actor_activation, self.act_low.copy(), self.act_high.copy())

    def actor_torch(self, obs: np.ndarray | torch.Tensor) -> torch.Tensor:
        """The actor's normalised output computed by torch, ``(batch, act_dim)`` (reference for numpy)."""
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.obs_dim)
        with torch.no_grad():
            return _forward(self._aw, self._ab, self._a_act, True, x)

    def critic_torch(self, obs: np.ndarray, act: np.ndarray, target: bool = False) -> torch.Tensor:
        """Both critics' Q(obs, act) for env-unit actions, shape ``(2, batch, 1)`` (online or target nets)."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(-1, self.obs_dim)
        a = torch.as_tensor(self.normalize_action(act).astype(np.float32)).reshape(-1, self.act_dim)
        ws, bs = (self._cw_t, self._cb_t) if target else (self._cw, self._cb)
        with torch.no_grad():
            return _forward(ws, bs, self._c_act, False, torch.cat((o, a), 1).unsqueeze(0).expand(2, -1, -1))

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


# ----------------------------------------------------------------------------------------------- checkpoint io


def _one_line(exc: BaseException) -> str:
    """First line of an exception message, at most 200 characters, with its type when it says nothing."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    text = text[:200]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _digest(obj: Any) -> str:
    """sha256 over a canonical traversal of nested dicts / lists / tensors / plain values."""
    h = hashlib.sha256()

    def walk(o: Any) -> None:
        if isinstance(o, torch.Tensor):
            t = o.detach().contiguous()
            h.update(f"T{t.dtype}{tuple(t.shape)}".encode())
            h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
        elif isinstance(o, dict):
            h.update(b"{")
            for k in sorted(o, key=repr):
                h.update(repr(k).encode())
                walk(o[k])
            h.update(b"}")
        elif isinstance(o, (list, tuple)):
            h.update(b"[")
            for v in o:
                walk(v)
            h.update(b"]")
        else:
            h.update(f"{type(o).__name__}:{o!r};".encode())

    walk(obj)
    return h.hexdigest()


def _read_checkpoint(p: Path) -> dict[str, Any]:
    """Verified ``state`` dict of a TD3 checkpoint; CheckpointError naming ``p`` and the problem."""
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p}: no such file")
    try:
        payload = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types (RuntimeError, UnpicklingError, KeyError, EOFError...)
        raise CheckpointError(f"checkpoint {p}: not a readable torch checkpoint, corrupt or truncated "
                              f"({_one_line(exc)})") from None
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"checkpoint {p}: not a TD3 agent checkpoint (no format marker "
                              f"'{CHECKPOINT_FORMAT}')")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"checkpoint {p}: layout version {payload.get('version')!r}, this code reads "
                              f"{CHECKPOINT_VERSION}")
    state = payload.get("state")
    if not isinstance(state, dict) or payload.get("checksum") != _digest(state):
        raise CheckpointError(f"checkpoint {p}: checksum mismatch, the file is corrupt")
    return state


def _check_match(p: Path, f_obs: int, f_act: int, f_cfg: TD3Config, obs_dim: int | None,
                 act_dim: int | None, cfg: TD3Config | None) -> None:
    """CheckpointError naming what differs between the file and the expectation."""
    diffs = []
    if obs_dim is not None and obs_dim != f_obs:
        diffs.append(f"obs_dim {f_obs} in the file, {obs_dim} expected")
    if act_dim is not None and act_dim != f_act:
        diffs.append(f"act_dim {f_act} in the file, {act_dim} expected")
    if cfg is not None:
        a, b = f_cfg.to_dict(), cfg.to_dict()
        diffs += [f"{k} {a[k]} in the file, {b[k]} expected" for k in a if a[k] != b[k]]
    if diffs:
        raise CheckpointError(f"checkpoint {p}: does not match this agent: " + "; ".join(diffs))


# ----------------------------------------------------------------------------------------------- training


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
