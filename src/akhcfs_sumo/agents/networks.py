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

_THRESHOLD_BACKWARD = torch.ops.aten.threshold_backward.default
_TANH_BACKWARD = torch.ops.aten.tanh_backward.default


def _relu_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = relu(z), given h."""
    dz: torch.Tensor = _THRESHOLD_BACKWARD(grad, out, 0.0)
    return dz


def _tanh_backward(grad: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
    """dL/dz from dL/dh for h = tanh(z), given h."""
    dz: torch.Tensor = _TANH_BACKWARD(grad, out)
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


class _Pass:
    """An MLP's forward pass and its hand-written backward at one input shape, in buffers allocated once.

    Layer i computes ``act(x @ W_i + b_i)`` (``addmm``; ``baddbmm`` on ``(heads, batch, in)`` for stacked
    heads), the hidden activation on every layer but the last, ``tanh`` or nothing there (``out_tanh``). Each
    layer writes into its own buffer, the activation applied in place: the kernels of the functional ops
    (``torch.addmm`` then ``torch.tanh``), hence their bits, without allocating per layer and call. The buffers
    are the backward's cache; what :meth:`forward` and :meth:`backward` return lives in them and is valid until
    the pass runs again. The transposed views of the weights follow every in-place update of the parameters.
    """

    def __init__(self, ws: Sequence[torch.Tensor], bs: Sequence[torch.Tensor], activation: str, out_tanh: bool,
                 lead: tuple[int, ...]) -> None:
        """A pass of the layers ``ws`` / ``bs`` (views) on inputs of shape ``(*lead, in)``."""
        self.ws, self.bs, self.out_tanh = tuple(ws), tuple(bs), out_tanh
        self.stacked = self.ws[0].dim() == 3
        self._mm = torch.baddbmm if self.stacked else torch.addmm
        self._bmm = torch.bmm if self.stacked else torch.mm
        self._act_bwd = _TORCH_ACT_BWD[activation]
        self._w_t = tuple(w.mT for w in self.ws)
        self.outs = tuple(torch.empty(*lead, w.shape[-1]) for w in self.ws)
        """every layer's output, after its activation"""
        self._outs_t = tuple(h.mT for h in self.outs)
        self._grads_in = tuple(torch.empty(*lead, w.shape[-2]) for w in self.ws)  # dL/d(input) of each layer
        last = len(self.ws) - 1
        acts = [getattr(h, f"{activation}_") if i < last else (h.tanh_ if out_tanh else None)
                for i, h in enumerate(self.outs)]
        self._layers = tuple(zip(self.bs, self.ws, self.outs, acts, strict=True))
        self._x: torch.Tensor | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """The output for input ``x`` (kept for :meth:`backward`), in this pass's last buffer."""
        self._x = x
        mm = self._mm
        for b, w, h, activate in self._layers:
            mm(b, x, w, out=h)
            if activate is not None:
                activate()
            x = h
        return x

    def backward(self, grad_out: torch.Tensor, gws: Sequence[torch.Tensor] | None = None,
                 gbs: Sequence[torch.Tensor] | None = None, need_input_grad: bool = False) -> torch.Tensor | None:
        """Backward of the last :meth:`forward` (autograd's result, without the autograd engine's cost).

        Writes dL/dW and dL/db into ``gws`` / ``gbs`` when given; returns dL/dinput if ``need_input_grad``.
        """
        x, outs, bmm = self._x, self.outs, self._bmm
        assert x is not None, "backward before forward"
        n = len(self.ws)
        d = _tanh_backward(grad_out, outs[n - 1]) if self.out_tanh else grad_out
        for i in range(n - 1, -1, -1):
            if i < n - 1:
                d = self._act_bwd(d, outs[i])
            if gws is not None and gbs is not None:
                bmm(x.mT if i == 0 else self._outs_t[i - 1], d, out=gws[i])
                if self.stacked:
                    torch.sum(d, dim=1, keepdim=True, out=gbs[i])
                else:
                    torch.sum(d, dim=0, out=gbs[i])
            if i > 0 or need_input_grad:
                d = bmm(d, self._w_t[i], out=self._grads_in[i])
        return d if need_input_grad else None


def _forward(ws: Sequence[torch.Tensor], bs: Sequence[torch.Tensor], activation: str, out_tanh: bool,
             x: torch.Tensor) -> torch.Tensor:
    """The output of the MLP ``ws`` / ``bs`` for ``x``, in a tensor of its own (a fresh :class:`_Pass`)."""
    return _Pass(ws, bs, activation, out_tanh, tuple(x.shape[:-1])).forward(x)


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
        self._one = torch.ones((), dtype=torch.float32)  # a 0-dim tensor: no Python number wrapped at every step

    def step(self) -> None:
        """One Adam update of ``param`` from ``grad``."""
        self.step_count.add_(self._one)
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

