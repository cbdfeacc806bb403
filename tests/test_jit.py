"""Every formula and its numba twin (akhcfs_sumo.jit): the twin exists, and runs the formula to the last bit.

The Python callers (co-simulation loop, model backend, single-AV controller paths) call a formula directly; the
compiled lookahead, Kalman and MCTS kernels call its twin. Both must give the same IEEE doubles, or the
hybrids' predictions would drift from the physics the SUMO comparison holds exact.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import pkgutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import akhcfs_sumo
from akhcfs_sumo.config import Config, load_config
from akhcfs_sumo.controllers.akhcfs.kalman import blend, kalman_gain, kalman_pn
from akhcfs_sumo.controllers.cacc import (
    cacc_acceleration,
    cacc_command,
    cacc_params,
    spacing_error,
    spacing_error_rate,
)
from akhcfs_sumo.jit import compiled, formula, is_formula
from akhcfs_sumo.mdp import comfort_term, reward, reward_params, reward_terms, state_vector, ttc
from akhcfs_sumo.vehicles.idm import idm_candidate_speed, idm_next_speed, idm_params
from akhcfs_sumo.vehicles.lag import clip_command, lag_params, lag_step

N = 3000
"""random inputs per formula and parameter set"""
NAN, INF = math.nan, math.inf


def package_formulas() -> dict[str, Callable[..., Any]]:
    """Every @formula function defined in a module of the package, by ``module.qualname``.

    Every module of the package is visited; those whose source never mentions ``formula`` cannot define one and
    are not imported (the application layer does not need to import for this test).
    """
    found: dict[str, Callable[..., Any]] = {}
    for info in pkgutil.walk_packages(akhcfs_sumo.__path__, akhcfs_sumo.__name__ + ".", onerror=lambda name: None):
        spec = importlib.util.find_spec(info.name)
        origin = spec.origin if spec is not None else None
        if not origin or not origin.endswith(".py") or "formula" not in Path(origin).read_text(encoding="utf-8"):
            continue
        mod = importlib.import_module(info.name)
        for obj in vars(mod).values():
            if is_formula(obj) and obj.__module__ == mod.__name__:
                found[f"{obj.__module__}.{obj.__qualname__}"] = obj
    return found


FORMULAS = package_formulas()


def test_formulas_are_discovered():
    names = {k.rsplit(".", 1)[1] for k in FORMULAS}
    assert names >= {
        "idm_candidate_speed", "idm_next_speed", "clip_command", "lag_step", "move_platoon", "platoon_step",
        "spacing_error", "spacing_error_rate", "cacc_command", "cacc_acceleration", "state_vector", "ttc",
        "comfort_term", "reward_terms", "reward", "actor_forward", "actor_action", "actor_batch", "front_rollout",
        "ego_observation", "ego_step", "one_step_rewards", "ego_rollout_sums", "kalman_pn", "kalman_gain", "blend",
        "xorshift_uniform", "mcts_search", "decide",
    }, sorted(names)


@pytest.mark.parametrize("name", sorted(FORMULAS))
def test_every_formula_has_a_twin(name):
    fn = FORMULAS[name]
    twin = compiled(fn)
    assert twin is compiled(fn)  # memoised
    assert twin.py_func.__code__ is fn.__code__  # the same source, not a copy of it
    for ref in fn.__code__.co_names:  # inside the twin, every formula it calls is that formula's twin
        obj = fn.__globals__.get(ref)
        if is_formula(obj):
            assert twin.py_func.__globals__[ref] is compiled(obj), (name, ref)
    assert fn.__globals__ is not twin.py_func.__globals__  # the Python formula keeps calling Python formulas


def test_compiled_refuses_an_unmarked_function():
    def plain(x: float) -> float:
        return 2.0 * x

    with pytest.raises(TypeError, match="not marked with @formula"):
        compiled(plain)
    assert formula(plain) is plain and is_formula(plain)
    assert compiled(plain).py_func.__code__ is plain.__code__  # accepted once marked (not compiled here: no cache)
    assert not is_formula(math.sqrt) and not is_formula(None)


# ---------------------------------------------------------------------------------------------------------------
# bit-for-bit agreement


def bits(z: Any) -> Any:
    """A float's exact identity (NaNs of any payload are one value); tuples element-wise."""
    if isinstance(z, tuple):
        return tuple(bits(e) for e in z)
    f = float(z)
    return "nan" if f != f else np.float64(f).view(np.int64).item()


def assert_twin_agrees(fn: Callable[..., Any], cases: Iterable[tuple[Any, ...]]) -> int:
    """The formula and its twin give identical results on every argument tuple; returns the count."""
    twin = compiled(fn)
    n = 0
    for args in cases:
        py, nb = fn(*args), twin(*args)
        assert bits(py) == bits(nb), (fn.__name__, args, py, nb)
        n += 1
    return n


def draws(rng: np.random.Generator, n: int, lo: float, hi: float, specials: Iterable[float] = ()) -> list[float]:
    """``n`` uniform draws in [lo, hi), the first ones replaced by the special values."""
    out = [float(z) for z in rng.uniform(lo, hi, n)]
    for i, s in enumerate(specials):
        out[i] = float(s)
    return out


def shuffled(rng: np.random.Generator, values: list[float]) -> list[float]:
    return [values[i] for i in rng.permutation(len(values))]


IDM_CONFIGS = [Config(), load_config(None, ["sim.dt=0.05"]),
               load_config(None, ["idm.decel=1.2", "idm.emergency_decel=1.4", "idm.min_gap=0.0"]),
               load_config(None, ["idm.accel=0.8", "idm.v_desired=14.0", "idm.tau=2.0", "sim.dt=0.25"])]


@pytest.mark.parametrize("cfg", IDM_CONFIGS, ids=range(len(IDM_CONFIGS)))
def test_idm_twins_bit_identical(cfg):
    p = idm_params(cfg)
    rng = np.random.default_rng(1)
    v = shuffled(rng, draws(rng, N, 0.0, 45.0, [0.0] * 300 + [1e-7] * 20 + [p.v_desired] * 20))  # standstill, v0
    vl = shuffled(rng, draws(rng, N, 0.0, 45.0, [0.0] * 300))
    gap = shuffled(rng, draws(rng, N, -5.0, 150.0, [0.0] * 100 + [-1e-9] * 20 + [-3.0] * 20 + [1e-7] * 20
                              + [1e6] * 50 + [p.min_gap] * 50))
    cases = list(zip(v, vl, gap, [p] * N, strict=True))
    assert assert_twin_agrees(idm_next_speed, cases) == N
    assert assert_twin_agrees(idm_candidate_speed, [(*c, True) for c in cases]) == N
    assert assert_twin_agrees(idm_candidate_speed, [(*c, False) for c in cases]) == N
    # the physics the twins share: never negative, never faster than max(v, v_desired), brakes at contact
    assert all(0.0 <= idm_next_speed(*c) <= max(c[0], p.v_desired) for c in cases)
    assert compiled(idm_next_speed)(10.0, 0.0, 0.0, p) == idm_next_speed(10.0, 0.0, 0.0, p) < 10.0


@pytest.mark.parametrize("disc", ["euler", "exact"])
def test_lag_twins_bit_identical(disc):
    rng = np.random.default_rng(2)
    cmd = shuffled(rng, draws(rng, N, -6.0, 6.0, [NAN] * 50 + [INF, -INF] * 10 + [3.0, -3.0] * 20 + [0.0] * 20))
    bound = draws(rng, N, 0.5, 5.0)
    assert assert_twin_agrees(clip_command, zip(cmd, bound, strict=True)) == N
    for cfg in (load_config(None, [f"av.lag_discretisation={disc}"]),
                load_config(None, [f"av.lag_discretisation={disc}", "av.lag_tau=0.1", "sim.dt=0.2"])):
        p = lag_params(cfg)
        v = shuffled(rng, draws(rng, N, 0.0, 40.0, [0.0] * 300 + [0.05] * 100))  # standstill, about to stop
        a = draws(rng, N, -4.0, 4.0, [0.0] * 50)
        cases = list(zip(v, a, cmd, [p] * N, strict=True))
        assert assert_twin_agrees(lag_step, cases) == N
        for c in cases:  # the vehicle never reverses; NaN brakes
            vn, an = lag_step(*c)
            assert vn >= 0.0 and math.isfinite(an)
            if c[2] != c[2]:
                assert an <= max(c[1], 0.0)


@pytest.mark.parametrize("cfg", [Config(), load_config(None, ["cacc.standstill_gap=0", "cacc.kp=1.3", "sim.dt=0.05"])],
                         ids=["default", "literal"])
def test_cacc_twins_bit_identical(cfg):
    p = cacc_params(cfg)
    rng = np.random.default_rng(3)
    gap = shuffled(rng, draws(rng, N, -3.0, 80.0, [0.0] * 100 + [-1.0] * 20))
    vf = shuffled(rng, draws(rng, N, 0.0, 35.0, [0.0] * 200))
    v = shuffled(rng, draws(rng, N, 0.0, 35.0, [0.0] * 200))
    a = shuffled(rng, draws(rng, N, -3.0, 3.0, [0.0] * 100))
    e = shuffled(rng, draws(rng, N, -30.0, 30.0, [0.0] * 100 + [NAN] * 20))
    e_dot = shuffled(rng, draws(rng, N, -10.0, 10.0, [0.0] * 100 + [NAN] * 20))
    assert assert_twin_agrees(spacing_error, zip(gap, v, [p] * N, strict=True)) == N
    assert assert_twin_agrees(spacing_error_rate, zip(vf, v, a, [p] * N, strict=True)) == N
    assert assert_twin_agrees(cacc_command, zip(e, e_dot, v, [p] * N, strict=True)) == N
    assert assert_twin_agrees(cacc_acceleration, zip(gap, vf, v, a, [p] * N, strict=True)) == N
    assert all(abs(cacc_acceleration(*c)) <= p.a_bound for c in zip(gap, vf, v, a, [p] * N, strict=True))


@pytest.mark.parametrize("scale", ["max_jerk", "literal"])
def test_reward_twins_bit_identical(scale):
    p = reward_params(load_config(None, [f"reward.comfort_scale={scale}"]))
    rng = np.random.default_rng(4)
    xe = shuffled(rng, draws(rng, N, -2.0, 60.0, [0.0] * 200 + [-0.5] * 50 + [1e-12] * 20))  # contact, overlap
    ve = shuffled(rng, draws(rng, N, -10.0, 10.0, [0.0] * 300 + [-1e-12] * 20))  # v_error = 0: TTC inf
    v = shuffled(rng, draws(rng, N, 0.0, 35.0, [0.0] * 200))
    ve0 = draws(rng, N, -10.0, 10.0, [0.0] * 100)
    jerk = shuffled(rng, draws(rng, N, -80.0, 80.0, [0.0] * 100))
    assert assert_twin_agrees(ttc, zip(xe, ve, strict=True)) == N
    assert assert_twin_agrees(comfort_term, zip(jerk, [p] * N, strict=True)) == N
    cases = list(zip(xe, ve, v, ve0, jerk, [p] * N, strict=True))
    assert assert_twin_agrees(reward_terms, cases) == N
    assert assert_twin_agrees(reward, cases) == N
    for c in cases:  # Eq. (15) is the sum of the four terms; every term is finite and <= 0
        terms = reward_terms(*c)
        assert reward(*c) == terms[0] + terms[1] + terms[2] + terms[3]
        assert all(math.isfinite(t) and t <= 0.0 for t in terms)


def test_state_vector_twin_bit_identical():
    rng = np.random.default_rng(5)
    cols = [draws(rng, N, lo, hi) for lo, hi in ((0, 500), (0, 35), (0, 500), (0, 35), (0, 500), (0, 35))]
    length = draws(rng, N, 3.0, 12.0)
    assert assert_twin_agrees(state_vector, zip(*cols, length, strict=True)) == N


def test_kalman_twins_bit_identical():
    rng = np.random.default_rng(6)
    cases = [(int(n), float(q), float(r), float(a1), bool(lit))
             for n, q, r, a1, lit in zip(rng.integers(1, 60, N), rng.uniform(1e-4, 1.0, N), rng.uniform(1e-4, 1.0, N),
                                         rng.uniform(0.0, 5.0, N), rng.integers(0, 2, N), strict=True)]
    cases += [(n, 0.01, 0.01, 1.0, lit) for n in range(1, 12) for lit in (False, True)]
    assert assert_twin_agrees(kalman_pn, cases) == len(cases)
    p_n = draws(rng, N, 1e-4, 2.0)
    r = draws(rng, N, 1e-4, 1.0, [1e-4, 1.0])
    assert assert_twin_agrees(kalman_gain, zip(p_n, r, strict=True)) == N
    a_td3, a_cacc, h = draws(rng, N, -3.0, 3.0), draws(rng, N, -3.0, 3.0), draws(rng, N, 0.0, 1.0, [0.0, 1.0])
    assert assert_twin_agrees(blend, zip(a_td3, a_cacc, h, strict=True)) == N


def test_platoon_step_twin_bit_identical():
    """The platoon step on Python lists (model backend, PlatoonModel) = its twin on arrays (the lookahead)."""
    from akhcfs_sumo.vehicles.platoon import platoon_params, platoon_step

    rng = np.random.default_rng(7)
    for cfg in (Config(), load_config(None, ["av.lag_discretisation=exact", "sim.dt=0.05"])):
        p = platoon_params(cfg)
        for k in range(300):
            n = int(rng.integers(2, 6))
            x = [float(z) for z in np.cumsum(rng.uniform(4.0, 30.0, n))[::-1]]
            if k % 10 == 0:
                x[-1] = x[-2] - cfg.vehicle.length  # touching its leader: zero gap
            v = [0.0 if k % 7 == 0 else float(z) for z in rng.uniform(0.0, 30.0, n)]  # some at standstill
            a = [float(z) for z in rng.uniform(-3.0, 3.0, n)]
            is_av = [False, *(bool(b) for b in rng.integers(0, 2, n - 1))]
            cmds = [float(z) for z in rng.uniform(-5.0, 5.0, n)]
            if k % 5 == 0:
                cmds[-1] = NAN
            head = float(rng.uniform(0.0, 30.0))
            xs, vs, as_ = np.array(x), np.array(v), np.array(a)
            compiled(platoon_step)(xs, vs, as_, np.array(is_av), head, np.array(cmds), np.zeros(n), p)
            platoon_step(x, v, a, is_av, head, cmds, [0.0] * n, p)
            assert bits(tuple(x + v + a)) == bits(tuple(xs.tolist() + vs.tolist() + as_.tolist())), k
