"""The TD3 networks as flat parameter vectors: layout, hand-written passes, fused Adam, numpy actor snapshots.

A snapshot (:class:`NumpyActor`) is evaluated by :func:`akhcfs_sumo.policy.act`, the package's one actor forward
pass.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import torch

from akhcfs_sumo.policy import ActorNet, act, actor_net

Activation = Literal["tanh", "relu"]

_TORCH_ACT: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {"tanh": torch.tanh, "relu": torch.relu}


def _relu_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = relu(z), given h."""
    dz: torch.Tensor = torch.ops.aten.threshold_backward.default(grad, out, 0.0)
    return dz


def _tanh_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = tanh(z), given h."""
    dz: torch.Tensor = torch.ops.aten.tanh_backward.default(grad, out)
    return dz


_TORCH_ACT_BWD: dict[str, Callable[[torch.Tensor, torch.Tensor], torch.Tensor]] = {
    "tanh": _tanh_backward, "relu": _relu_backward}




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

    def net(self, normalised: bool = False) -> ActorNet:
        """The actor as an :class:`~akhcfs_sumo.policy.ActorNet` (output in env units, or in [-1, 1])."""
        lo, hi = (-1.0, 1.0) if normalised else (self.act_low, self.act_high)
        return actor_net(self.weights, self.biases, self.activation, None, lo, hi)

    def forward(self, obs: np.ndarray) -> np.ndarray:
        """Normalised action in [-1, 1] for ``(obs_dim,)`` or ``(batch, obs_dim)`` observations."""
        return act(self.net(normalised=True), obs)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action in env units (the agent's ``act(obs, explore=False)``)."""
        return act(self.net(), obs).astype(np.float32)

