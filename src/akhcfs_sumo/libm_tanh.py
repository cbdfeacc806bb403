"""libm's tanh written out: the same doubles as this machine's ``math.tanh``, at half its cost in a compiled loop.

:func:`libm_tanh` is glibc 2.36's ``tanh`` algorithm (x86-64 with FMA, :func:`fma`) as a branch-free formula that
vectorises; :func:`matches_libm` checks on the machine it runs on that it gives ``math.tanh``'s bits, and where it
does not the actor keeps calling ``math.tanh``. The algorithm, its cost and the check: docs/architecture.md,
section "libm's tanh written out (`akhcfs_sumo.libm_tanh`)".
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np
from llvmlite import ir  # type: ignore[import-untyped]
from numba import types
from numba.extending import intrinsic

from akhcfs_sumo.jit import compiled, formula, primitive

LN2_HI = 6.93147180369123816490e-01
"""ln 2, high part (fdlibm's ``ln2_hi``: its last 32 bits are zero, so k ln2_hi is exact for |k| < 2^20)"""
LN2_LO = 1.90821492927058770002e-10
"""ln 2 - ln2_hi (fdlibm's ``ln2_lo``)"""
INV_LN2 = 1.44269504088896338700e00
"""1 / ln 2 (fdlibm's ``invln2``)"""
Q1, Q2, Q3, Q4, Q5 = (-3.33333333333331316428e-02, 1.58730158725481460165e-03, -7.93650757867487942473e-05,
                      4.00821782732936239552e-06, -2.01099218183624371326e-07)
"""fdlibm's expm1 coefficients"""
K0_BOUND = float.fromhex("0x1.62e4300000000p-2")
"""|y| below this (high word <= 0x3fd62e42, about ln2 / 2): expm1 without argument reduction (k = 0)"""
K1_BOUND = float.fromhex("0x1.0a2b200000000p+0")
"""|y| below this (high word <= 0x3ff0a2b1, about 1.5 ln2): k = +-1"""
TINY_TANH = 2.0 ** -55
"""|x| below this: tanh(x) = x (1 + x)"""
BIG_TANH = 22.0
"""|x| from this on: tanh(x) = +-1"""
BOUNDARIES = (1.0, BIG_TANH, TINY_TANH, K0_BOUND / 2, K1_BOUND / 2, 19.5 * math.log(2) / 2, 20 * math.log(2) / 2,
              56 * math.log(2) / 2, 57 * math.log(2) / 2)
"""tanh arguments where the algorithm changes branch (expm1's argument 2|x| crosses its bounds and k's cases)"""


def _fma_python(a: float, b: float, c: float) -> float:
    """``a b + c`` rounded once (exact rational arithmetic; Python 3.11 has no ``math.fma``)."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c
    return float(Fraction(a) * Fraction(b) + Fraction(c))


@intrinsic
def _fma_compiled(typingctx: Any, a: Any, b: Any, c: Any) -> Any:  # pragma: no cover - runs at compile time
    """LLVM's ``llvm.fma.f64``: one fused multiply-add instruction (a library call on a CPU without FMA)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


fma = primitive(_fma_compiled)(_fma_python)
"""``a b + c`` with one rounding; compiled twins call the CPU's fused multiply-add"""


@formula(inline=True)
def pow2(n: float) -> float:
    """``2^n`` exactly for an integral ``n`` in [-63, 63]: the product of the powers of two of its binary digits."""
    m = abs(n)
    neg = n < 0.0
    p = 1.0
    p = p * (2.3283064365386963e-10 if neg else 4294967296.0) if m >= 32.0 else p
    m = m - 32.0 if m >= 32.0 else m
    p = p * (1.52587890625e-05 if neg else 65536.0) if m >= 16.0 else p
    m = m - 16.0 if m >= 16.0 else m
    p = p * (0.00390625 if neg else 256.0) if m >= 8.0 else p
    m = m - 8.0 if m >= 8.0 else m
    p = p * (0.0625 if neg else 16.0) if m >= 4.0 else p
    m = m - 4.0 if m >= 4.0 else m
    p = p * (0.25 if neg else 4.0) if m >= 2.0 else p
    m = m - 2.0 if m >= 2.0 else m
    return p * (0.5 if neg else 2.0) if m >= 1.0 else p


@formula(inline=True)
def libm_tanh(z: float) -> float:
    """The tanh of glibc 2.36 on x86-64 with FMA, every branch computed and the one it takes selected.

    ``tanh|z| = 1 - 2 / (expm1(2|z|) + 2)`` for 1 <= |z| < 22, ``-t / (t + 2)`` with ``t = expm1(-2|z|)`` below 1,
    ``z (1 + z)`` below 2^-55, 1 from 22 on, the sign copied from z. ``expm1(y)``: ``y = k ln2 + r`` (k = 0 below
    about ln2 / 2, +-1 below 1.5 ln2, else the nearest integer to y / ln2 with ``hi = fma(-k, ln2_hi, y)``),
    fdlibm's rational correction on ``r``, and the reconstruction of its case of k, each as the library has it.
    """
    ax = abs(z)
    big = ax >= 1.0
    y = ax + ax if big else -2.0 * ax  # expm1's argument: in [2, 44) or (-2, 0]
    ay = abs(y)
    pos = y > 0.0
    kf = np.trunc(y * INV_LN2 + (0.5 if pos else -0.5))  # k of the general case (cvttsd2si: toward zero)
    hi_k = fma(-kf, LN2_HI, y)
    lo_k = kf * LN2_LO
    no_reduction = ay < K0_BOUND
    k_one = (not no_reduction) and ay < K1_BOUND
    hi = (y - LN2_HI if pos else y + LN2_HI) if k_one else hi_k
    lo = (LN2_LO if pos else -LN2_LO) if k_one else lo_k
    k = 0.0 if no_reduction else ((1.0 if pos else -1.0) if k_one else kf)
    xr = hi - lo
    c = (hi - xr) - lo
    x = y if no_reduction else xr
    hfx = x * 0.5
    hxs = x * hfx
    r2 = fma(hxs, Q3, Q2)
    r3 = fma(hxs, Q5, Q4)
    h2 = hxs * hxs
    r1 = fma(hxs, Q1, 1.0)
    h4 = h2 * h2
    rr = fma(h4, r3, fma(h2, r2, r1))
    t = fma(-rr, hfx, 3.0)
    e0 = hxs * np.divide(rr - t, fma(-x, t, 6.0))  # np.divide: no zero check (the loop vectorises)
    f_k0 = x - fma(e0, x, -hxs)
    e = fma(e0 - c, x, -c) - hxs
    f_km1 = fma(0.5, x - e, -0.5)
    f_k1 = -2.0 * (e - (x + 0.5)) if x < -0.25 else fma(x - e, 2.0, 1.0)
    p2k = pow2(k)
    p2mk = pow2(-k)
    f_far = (1.0 - (e - x)) * p2k - 1.0  # k <= -2 or k > 56
    f_mid = ((1.0 - p2mk) - (e - x)) * p2k  # 2 <= k <= 19
    f_high = ((x - (e + p2mk)) + 1.0) * p2k  # 20 <= k <= 56
    em1 = f_k0 if k == 0.0 else (f_km1 if k == -1.0 else (f_k1 if k == 1.0 else (
        f_far if (k <= -2.0 or k > 56.0) else (f_mid if k < 20.0 else f_high))))
    d = np.divide(2.0 if big else -em1, em1 + 2.0)
    r = 1.0 - d if big else d
    r = r if ax < BIG_TANH else 1.0
    r = math.copysign(r, z)
    r = z * (1.0 + z) if ax < TINY_TANH else r
    return z if z != z else r  # NaN stays NaN


def check_points() -> np.ndarray:
    """A fixed sample of tanh arguments: every branch of :func:`libm_tanh`, each side of every boundary."""
    rng = np.random.default_rng(20261218)
    parts = [rng.uniform(-25.0, 25.0, 20000), rng.uniform(-1.5, 1.5, 20000), rng.normal(0.0, 3.0, 20000),
             np.exp(rng.uniform(math.log(1e-20), math.log(30.0), 10000)) * rng.choice([-1.0, 1.0], 10000),
             np.array([0.0, -0.0, math.inf, -math.inf, TINY_TANH, BIG_TANH])]
    for edge in BOUNDARIES:
        ulps = np.arange(-200, 201, dtype=np.float64)
        near = edge + ulps * math.ulp(edge)
        parts += [near, -near]
    return np.concatenate(parts)


@formula
def tanh_mismatches(xs: Any) -> int:
    """How many points of ``xs`` where :func:`libm_tanh` and libm's ``math.tanh`` differ in a bit (NaN = NaN)."""
    bad = 0
    for i in range(xs.shape[0]):
        a, b = libm_tanh(xs[i]), math.tanh(xs[i])
        if a != b and not (a != a and b != b):
            bad += 1
    return bad


_MATCHES: list[bool] = []


def matches_libm() -> bool:
    """Whether :func:`libm_tanh`, compiled, equals this machine's compiled ``math.tanh`` on :func:`check_points`.

    Checked once per process (a few milliseconds once the kernels are in numba's cache).
    """
    if not _MATCHES:
        _MATCHES.append(int(compiled(tanh_mismatches)(check_points())) == 0)
    return _MATCHES[0]
