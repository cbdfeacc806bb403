"""The actor network of a TD3 policy: one forward pass for every user, and the policy file format.

:func:`actor_forward` is the package's one actor forward pass over an :class:`ActorNet` record (with
:data:`actor_forward_fast_tanh`, the same code on :func:`fast_tanh`); :func:`save_policy` and :class:`Policy` write
and read the checked policy file, the only two places that import torch. The formula, the tanh variants and the
file format: docs/gymnasium.md, section "The actor network and the policy file (`akhcfs_sumo.policy`)".
"""

from __future__ import annotations

import io
import json
import math
import types
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.errors import CheckpointError
from akhcfs_sumo.io import atomic_write_bytes
from akhcfs_sumo.jit import Kernel, build_twin, compiled, depends_on, formula, twin_factory
from akhcfs_sumo.libm_tanh import libm_tanh, matches_libm
from akhcfs_sumo.mdp import OBS_SCALE

POLICY_FORMAT = "akhcfs_sumo.td3_policy"
"""value of the ``format`` key of a policy file"""
POLICY_VERSION = 1


class ActorNet(NamedTuple):
    """An actor network as the forward pass reads it (see the module docstring for the packing)."""

    weights_t: tuple[np.ndarray, ...]
    """per layer, the transpose of its ``(in, out)`` weight matrix, float64 C-contiguous ``(out, in)``: unit j's
    input weights are row j"""
    biases: tuple[np.ndarray, ...]
    """per layer, the bias ``(out,)``, float64"""
    dims: np.ndarray
    """layer widths, int64: ``[n_in, hidden_1, ..., n_out]``"""
    obs_scale: np.ndarray
    """the input is divided by this, float64 ``(n_in,)``"""
    relu: bool
    """hidden activation ReLU (True) or tanh (False); the output is always tanh"""
    center: np.ndarray
    """``(act_high + act_low) / 2``, float64 ``(n_out,)``"""
    half: np.ndarray
    """``(act_high - act_low) / 2``, float64 ``(n_out,)``"""


def actor_net(weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], activation: str,
              obs_scale: Sequence[float] | np.ndarray | None = None, act_low: Any = -1.0,
              act_high: Any = 1.0) -> ActorNet:
    """Pack layers (``weights[i]`` of shape (in, out), ``biases[i]`` of shape (out,)) into an :class:`ActorNet`."""
    if activation not in ("tanh", "relu"):
        raise ValueError(f"unknown activation {activation!r} (tanh or relu)")
    w_t = tuple(np.ascontiguousarray(np.asarray(w, dtype=np.float64).T) for w in weights)
    b = tuple(np.ascontiguousarray(np.asarray(x, dtype=np.float64).ravel()) for x in biases)
    if len(w_t) != len(b) or not w_t:
        raise ValueError(f"an actor needs as many bias vectors as weight matrices (>= 1), got {len(w_t)}, {len(b)}")
    dims = np.array([w_t[0].shape[1]] + [w.shape[0] for w in w_t], dtype=np.int64)
    n_in, n_out = int(dims[0]), int(dims[-1])
    scale = np.ones(n_in) if obs_scale is None else np.asarray(obs_scale, dtype=np.float64).reshape(n_in)
    low = np.broadcast_to(np.asarray(act_low, dtype=np.float64), (n_out,))
    high = np.broadcast_to(np.asarray(act_high, dtype=np.float64), (n_out,))
    return ActorNet(w_t, b, dims, np.ascontiguousarray(scale), activation == "relu",
                    np.ascontiguousarray(0.5 * (high + low)), np.ascontiguousarray(0.5 * (high - low)))


def actor_workspace(net: ActorNet) -> np.ndarray:
    """Scratch for :func:`actor_forward`: rows 0-1 hold hidden layers, row 2 the output."""
    return np.zeros((3, int(net.dims.max())))


@formula
def actor_forward(obs: Any, net: ActorNet, work: Any) -> None:
    """The actor's deterministic action for one raw observation, written into ``work[2, :n_out]``.

    Unit j of a layer computes ``z = b_j + h_0 W_0j + h_1 W_1j + ...``, summed from the bias in input order;
    four units are summed side by side (independent sums, each in that order, so the result is the same).
    """
    weights_t, biases, scale = net.weights_t, net.biases, net.obs_scale  # locals: cheaper than field reads in loops
    relu, center, half = net.relu, net.center, net.half
    n_layers = len(weights_t)
    for m in range(scale.shape[0]):
        work[0, m] = obs[m] / scale[m]
    src = 0
    for layer in range(n_layers):
        w = weights_t[layer]
        b = biases[layer]
        n_out, n_in = w.shape
        last = layer == n_layers - 1
        dst = 2 if last else 1 - src
        j = 0
        while j + 4 <= n_out:
            z0, z1, z2, z3 = b[j], b[j + 1], b[j + 2], b[j + 3]
            for m in range(n_in):
                hm = work[src, m]
                z0 += hm * w[j, m]
                z1 += hm * w[j + 1, m]
                z2 += hm * w[j + 2, m]
                z3 += hm * w[j + 3, m]
            work[dst, j], work[dst, j + 1], work[dst, j + 2], work[dst, j + 3] = z0, z1, z2, z3
            j += 4
        while j < n_out:
            z = b[j]
            for m in range(n_in):
                z += work[src, m] * w[j, m]
            work[dst, j] = z
            j += 1
        row = work[dst]  # one loop per activation: a loop without branches vectorises its tanh
        if last:
            for j in range(n_out):
                row[j] = center[j] + half[j] * math.tanh(row[j])
        elif relu:
            for j in range(n_out):
                row[j] = max(row[j], 0.0)
        else:
            for j in range(n_out):
                row[j] = math.tanh(row[j])
        src = dst


@formula(inline=True)
def fast_tanh(z: float) -> float:
    """The tanh of the search tree's actor: no libm call and no branch (a loop over a layer's units vectorises).

    ``tanh|z| = -e / (e + 2)`` with ``e = expm1(-2|z|)`` (``|z|`` capped at 20, where tanh is 1 to the last
    bit); ``expm1(y) = 2^k expm1(r) + (2^k - 1)`` with ``y = k ln2 + r`` (Cody-Waite split of ln2, |r| <= ln2/2),
    ``expm1(r)`` by its Taylor series to degree 13 (truncation below ``|r|^14 / 14! < 1.2e-17 |expm1(r)|``),
    ``2^k`` exactly as a product of selected powers of two; the sign is copied from ``z``. IEEE operations only
    (no ``fastmath``), so the formula and its twin agree. Error against the correctly rounded tanh: at most 3
    units in the last place and 3e-16 (measured 2.5 ulp, 2.8e-16; libm's tanh: 2.1 ulp), checked in
    ``tests/test_mcts_fast.py``.
    """
    y = -2.0 * min(abs(z), 20.0)
    k = np.floor(y * 1.4426950408889634 + 0.5)  # round(y / ln2) as a float (no int: vectorises), in [-58, 0]
    r = (y - k * 6.93147180369123816490e-01) - k * 1.90821492927058770002e-10  # ln2 = hi + lo, k hi exact
    r2 = r * r
    r4 = r2 * r2
    # expm1(r) = r + r^2 (c_0 + c_1 r + ... + c_11 r^11), c_i = 1 / (i + 2)!, summed by Estrin's scheme
    q0 = 1.0 / 2.0 + r * (1.0 / 6.0) + r2 * (1.0 / 24.0 + r * (1.0 / 120.0))
    q1 = 1.0 / 720.0 + r * (1.0 / 5040.0) + r2 * (1.0 / 40320.0 + r * (1.0 / 362880.0))
    q2 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0) + r2 * (1.0 / 479001600.0 + r * (1.0 / 6227020800.0))
    p = r + r2 * (q0 + r4 * (q1 + r4 * q2))
    n = -k  # 2^k = 2^-n, n in [0, 58], from its binary digits (exact products)
    s = 1.0
    s = s * 2.3283064365386963e-10 if n >= 32.0 else s
    n = n - 32.0 if n >= 32.0 else n
    s = s * 1.52587890625e-05 if n >= 16.0 else s
    n = n - 16.0 if n >= 16.0 else n
    s = s * 0.00390625 if n >= 8.0 else s
    n = n - 8.0 if n >= 8.0 else n
    s = s * 0.0625 if n >= 4.0 else s
    n = n - 4.0 if n >= 4.0 else n
    s = s * 0.25 if n >= 2.0 else s
    n = n - 2.0 if n >= 2.0 else n
    s = s * 0.5 if n >= 1.0 else s
    e = s * p + (s - 1.0)  # expm1(y)
    return math.copysign(np.divide(-e, e + 2.0), z)  # e + 2 >= 1; np.divide: no zero check (vectorises)


def _with_tanh(fn: Callable[..., Any], name: str, tanh: Callable[[float], float], doc: str) -> Callable[..., Any]:
    """Formula ``fn`` itself (the same code object) with ``math.tanh`` bound to formula ``tanh``'s twin, as ``name``.

    For compiled use only: its Python form would call the twin.
    """
    tree_math = types.ModuleType(f"{__name__}.{name}_math")
    tree_math.__dict__.update({k: v for k, v in vars(math).items() if not k.startswith("__")})
    tree_math.tanh = compiled(tanh)  # type: ignore[attr-defined]
    clone = types.FunctionType(fn.__code__, {**fn.__globals__, "math": tree_math}, name, fn.__defaults__,
                               fn.__closure__)
    clone.__qualname__, clone.__module__, clone.__doc__ = name, fn.__module__, doc
    return depends_on(formula(clone), tanh)


actor_forward_fast_tanh = _with_tanh(actor_forward, "actor_forward_fast_tanh", fast_tanh, """\
:func:`actor_forward` with :func:`fast_tanh` for every tanh (hidden and output): the search tree's actor.

The same source, code object and sums as :func:`actor_forward` (its code runs with ``math.tanh`` bound to the
compiled :func:`fast_tanh`, which the kernels inline), so the two differ only by the tanh: by less than 1e-13
m/s^2 on the shipped actor (``tests/test_mcts_fast.py``).
""")
"""The actor of the AK-HCFS search tree below its root with ``akhcfs.mcts_kernel: fast_tanh``."""

actor_forward_libm_tanh = _with_tanh(actor_forward, "actor_forward_libm_tanh", libm_tanh, """\
:func:`actor_forward` with :func:`~akhcfs_sumo.libm_tanh.libm_tanh`, libm's tanh written out: the same doubles.

The twin of :func:`actor_forward` wherever :func:`~akhcfs_sumo.libm_tanh.matches_libm` holds (checked once per
process): a loop over a layer's units then vectorises its tanh instead of calling libm once per unit.
""")
"""the twin of :func:`actor_forward` where libm's tanh and its written-out form agree"""


def _actor_forward_twin() -> Any:
    """The twin of :func:`actor_forward`: with the written-out tanh where it equals libm's here, else libm's."""
    return build_twin(actor_forward_libm_tanh if matches_libm() else actor_forward)


twin_factory(actor_forward, _actor_forward_twin)


@formula
def actor_action(obs: Any, net: ActorNet, work: Any) -> float:
    """The first (for car following: the only) output of :func:`actor_forward`."""
    actor_forward(obs, net, work)
    return float(work[2, 0])


@formula
def actor_batch(obs: Any, net: ActorNet, work: Any, out: Any) -> None:
    """:func:`actor_forward` for every row of ``obs`` (batch, n_in) into ``out`` (batch, n_out)."""
    n_out = net.center.shape[0]
    for r in range(obs.shape[0]):
        actor_forward(obs[r], net, work)
        for j in range(n_out):
            out[r, j] = work[2, j]


def act(net: ActorNet, obs: Any, work: np.ndarray | None = None, kernel: Kernel | None = None) -> np.ndarray:
    """The actor's action(s) for observations of shape ``(n_in,)`` or ``(batch, n_in)`` (compiled).

    ``work``: a workspace of :func:`actor_workspace` to reuse. ``kernel``: a :class:`~akhcfs_sumo.jit.Kernel` of
    :func:`actor_batch`, for a caller that acts at every step with networks of one shape (the learner): it skips
    numba's resolution of the argument types at every call.
    """
    x = np.asarray(obs, dtype=np.float64)
    w = actor_workspace(net) if work is None else work
    rows = np.ascontiguousarray(x.reshape(-1, int(net.dims[0])))
    out = np.empty((rows.shape[0], int(net.dims[-1])))
    (compiled(actor_batch) if kernel is None else kernel)(rows, net, w, out)
    return out[0] if x.ndim == 1 else out


def save_policy(path: str | Path, weights: Sequence[np.ndarray], biases: Sequence[np.ndarray], activation: str,
                act_low: float, act_high: float, meta: dict[str, Any]) -> Path:
    """Write a policy file atomically (tensors and plain types only)."""
    import torch  # deferred: torch is needed only to read/write policy files (~1 s import)

    p = Path(path)
    payload = {
        "format": POLICY_FORMAT, "version": POLICY_VERSION, "activation": activation,
        "weights": [torch.from_numpy(np.ascontiguousarray(w, dtype=np.float64)) for w in weights],
        "biases": [torch.from_numpy(np.ascontiguousarray(b, dtype=np.float64)) for b in biases],
        "obs_scale": list(OBS_SCALE), "act_low": float(act_low), "act_high": float(act_high),
        "meta_json": json.dumps(meta, sort_keys=True, default=str),
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    atomic_write_bytes(p, buf.getvalue())
    return p


class Policy:
    """A loaded actor: weights (in, out), biases, activation, bounds, training metadata and its :class:`ActorNet`."""

    def __init__(self, path: str | Path, expect_hidden: Sequence[int] | None = None) -> None:
        import torch  # deferred: torch is needed only to read/write policy files (~1 s import)

        p = Path(path)
        self.path = p
        if not p.is_file():
            raise CheckpointError(f"policy file {p} does not exist (train one with `make train`)")
        try:
            d = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for corrupt / foreign files
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(f"policy file {p}: not a readable checkpoint ({msg[:160]})") from None
        if not isinstance(d, dict) or d.get("format") != POLICY_FORMAT:
            raise CheckpointError(f"policy file {p}: not an akhcfs TD3 policy (format key missing or wrong)")
        if d.get("version") != POLICY_VERSION:
            raise CheckpointError(f"policy file {p}: version {d.get('version')!r}, this code reads {POLICY_VERSION}")
        try:
            self.weights = [t.numpy().astype(np.float64) for t in d["weights"]]
            self.biases = [t.numpy().astype(np.float64) for t in d["biases"]]
            self.activation = str(d["activation"])
            self.obs_scale = np.asarray(d["obs_scale"], dtype=np.float64)
            self.act_low, self.act_high = float(d["act_low"]), float(d["act_high"])
            self.meta = json.loads(d["meta_json"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CheckpointError(f"policy file {p}: malformed ({exc})") from None
        dims = [w.shape for w in self.weights]
        ok = (len(self.weights) == len(self.biases) >= 1 and all(len(s) == 2 for s in dims)
              and dims[0][0] == 5 and dims[-1][1] == 1
              and all(dims[i][1] == dims[i + 1][0] for i in range(len(dims) - 1))
              and all(b.shape == (w.shape[1],) for w, b in zip(self.weights, self.biases, strict=True))
              and self.activation in ("tanh", "relu") and self.obs_scale.shape == (5,))
        if not ok:
            raise CheckpointError(f"policy file {p}: inconsistent network shapes {dims}")
        hidden = tuple(s[1] for s in dims[:-1])
        if expect_hidden and tuple(expect_hidden) != hidden:
            raise CheckpointError(f"policy file {p}: actor hidden layers {list(hidden)}, the configuration expects "
                                  f"{list(expect_hidden)}")
        if not all(np.all(np.isfinite(w)) for w in self.weights + self.biases):
            raise CheckpointError(f"policy file {p}: non-finite weights")
        self.hidden = hidden
        self.net = actor_net(self.weights, self.biases, self.activation, self.obs_scale, self.act_low, self.act_high)

    def __call__(self, obs_raw: Any) -> np.ndarray:
        """Action(s) in m/s^2 for raw Eq. (6) states of shape (5,) or (batch, 5)."""
        return act(self.net, obs_raw)
