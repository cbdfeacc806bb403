"""libm's tanh written out (akhcfs_sumo.libm_tanh) against libm's own, bit for bit, and the actor's choice of it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from akhcfs_sumo import libm_tanh as lt
from akhcfs_sumo import policy
from akhcfs_sumo.jit import compiled
from akhcfs_sumo.policy import actor_forward, actor_net, actor_workspace

pytestmark = pytest.mark.skipif(not lt.matches_libm(), reason="this machine's libm computes tanh otherwise "
                                                                "(the actor keeps math.tanh here)")


def boundary_neighbourhoods(n_ulps: int = 3000) -> np.ndarray:
    """Both sides of every branch boundary of the algorithm, ulp by ulp, with both signs."""
    out = []
    for edge in lt.BOUNDARIES:
        for direction in (0.0, math.inf):
            v, pts = edge, []
            for _ in range(n_ulps):
                pts.append(v)
                v = math.nextafter(v, direction)
            out += [np.array(pts), -np.array(pts)]
    return np.concatenate(out)


def test_the_same_bits_as_libm_on_sixteen_million_points_and_every_boundary():
    rng = np.random.default_rng(7)
    xs = np.concatenate([rng.uniform(-25.0, 25.0, 4_000_000), rng.uniform(-1.5, 1.5, 4_000_000),
                         rng.uniform(-0.4, 0.4, 2_000_000),
                         np.exp(rng.uniform(math.log(1e-20), math.log(30.0), 2_000_000))
                         * rng.choice([-1.0, 1.0], 2_000_000),
                         rng.normal(0.0, 3.0, 4_000_000), boundary_neighbourhoods(),
                         np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 5e-324, -5e-324, 1e308, -1e308])])
    assert compiled(lt.tanh_mismatches)(xs) == 0
    twin = compiled(lt.libm_tanh)
    assert math.copysign(1.0, twin(-0.0)) == -1.0 and twin(math.inf) == 1.0 and math.isnan(twin(math.nan))


def test_the_python_formula_gives_the_twin_s_bits():
    xs = np.concatenate([np.random.default_rng(3).normal(0.0, 4.0, 1500), boundary_neighbourhoods(20)])
    twin = compiled(lt.libm_tanh)
    for x in xs:
        assert float(lt.libm_tanh(float(x))) == twin(float(x)) == math.tanh(float(x)), x


def test_fma_rounds_once():
    a, b = 1.0 + 2.0 ** -30, 1.0 - 2.0 ** -30  # a b = 1 - 2^-60: a b - 1 is -2^-60 fused, 0 unfused
    assert lt.fma(a, b, -1.0) == -(2.0 ** -60) and a * b - 1.0 == 0.0
    assert njit(lambda x, y, z: lt._fma_compiled(x, y, z))(a, b, -1.0) == -(2.0 ** -60)  # the CPU's instruction
    rng = np.random.default_rng(5)
    for a, b, c in rng.normal(0.0, 10.0, (200, 3)):
        exact = float(lt.Fraction(float(a)) * lt.Fraction(float(b)) + lt.Fraction(float(c)))
        assert lt.fma(float(a), float(b), float(c)) == exact


def test_pow2_is_exact():
    for n in range(-63, 64):
        assert lt.pow2(float(n)) == 2.0 ** n and compiled(lt.pow2)(float(n)) == 2.0 ** n


def test_the_actor_uses_it_only_where_it_matches(monkeypatch):
    assert compiled(actor_forward).py_func.__qualname__.startswith("actor_forward_libm_tanh_")
    monkeypatch.setattr(policy, "matches_libm", lambda: False)
    fallback = policy._actor_forward_twin()
    assert fallback.py_func.__qualname__.startswith("actor_forward_") and "libm" not in fallback.py_func.__qualname__
    assert fallback.py_func.__globals__["math"] is math  # libm's tanh itself
    rng = np.random.default_rng(11)
    ws = [rng.normal(0.0, 1.0, (5, 32)), rng.normal(0.0, 1.0, (32, 16)), rng.normal(0.0, 1.0, (16, 1))]
    bs = [rng.normal(0.0, 0.3, 32), rng.normal(0.0, 0.3, 16), rng.normal(0.0, 0.3, 1)]
    net = actor_net(ws, bs, "tanh", np.ones(5), -3.0, 2.0)
    w1, w2, w3 = actor_workspace(net), actor_workspace(net), actor_workspace(net)
    for obs in rng.normal(0.0, 3.0, (300, 5)):
        compiled(actor_forward)(obs, net, w1)
        fallback(obs, net, w2)
        actor_forward(obs, net, w3)  # the Python formula: math.tanh
        assert w1[2, 0] == w2[2, 0] == w3[2, 0]
