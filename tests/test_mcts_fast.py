"""The faster AK-HCFS searches against the reference, result for result (``akhcfs.mcts_kernel``).

``mcts_search_lazy`` must return what ``mcts_search`` (Pseudo-code 4 as written) returns, the chosen R index
and every root visit count, on every decision: on platoon states recorded from real runs (the shipped test
events, the model backend, as ``bench_akhcfs_latency`` records them), at depth N and depth M, and on synthetic
states under other search settings. ``fast_tanh`` (an approximate tanh below the root) and ``decided_fast_tanh``
(that tanh and the ``decided`` stop) are held to the same comparison, and the tanh to a measured error bound.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.akhcfs import mix_seed
from akhcfs_sumo.controllers.akhcfs.kalman import kalman_pn
from akhcfs_sumo.controllers.akhcfs.mcts import (
    LOG_COUNTS,
    SQRT_LOG_COUNTS,
    SearchParams,
    mcts_search,
    mcts_search_lazy,
)
from akhcfs_sumo.controllers.lookahead import front_rollout, lookahead_params, new_prediction
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.jit import compiled, formula
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.policy import (
    ActorNet,
    actor_batch,
    actor_forward,
    actor_forward_fast_tanh,
    actor_net,
    actor_workspace,
    fast_tanh,
)
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.vehicles.platoon import PlatoonState

FAST_TANH_MAX_ULP = 3.0
"""fast_tanh against the correctly rounded tanh (measured: 2.50 ulp on 4e5 points in [-25, 25], near 0 and on
the shipped actor's pre-activations, which reach +-23; libm's own tanh: 2.08 ulp)"""
FAST_TANH_MAX_ABS = 3.0e-16
"""... and in absolute terms (measured 2.8e-16)"""

Decision = tuple[PlatoonState, int]


def recorded_decisions(scenario: str, n_events: int, max_steps: int | None = None) -> list[Decision]:
    """(state, AV) of every AV decision of AK-HCFS runs of the first shipped test events (model backend)."""
    cfg = Config()
    ak: Any = make_controller("akhcfs", cfg)
    out: list[Decision] = []
    for ev in list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n_events]:
        res = run_event(ev, scenario, ak, cfg, backend=make_backend("model", cfg), max_steps=max_steps)
        tr = res.trace
        for k in range(res.steps):
            s = PlatoonState(k, list(tr.x[k]), list(tr.v[k]), list(tr.a[k]), tr.is_av, tr.length, tr.dt)
            out.extend((s, i) for i, f in enumerate(tr.is_av) if f)
    return out


def compare_kernels(decisions: Sequence[Decision], depth: str) -> dict[str, int]:
    """Every kernel's decision against the reference's at ``mcts_depth: depth``: records and root counts equal.

    Returns the number of decisions, of those that ran the search (N > 0), and of identical ones per kernel.
    """
    cfg = Config()
    kernels = ("reference", "lazy", "fast_tanh", "decided", "decided_fast_tanh")
    ctl: dict[str, Any] = {k: make_controller("akhcfs", cfg, mcts_depth=depth, mcts_kernel=k) for k in kernels}
    counts = {"decisions": 0, "searched": 0, "lazy": 0, "fast_tanh": 0, "decided": 0, "decided_stopped": 0,
              "decided_fast_tanh": 0}
    for s, ego in decisions:
        ref = ctl["reference"].decide(s, ego)
        ref_visits = ctl["reference"]._ws.root_visits.copy()
        counts["decisions"] += 1
        searched = ref[1] > 0
        counts["searched"] += int(searched)
        for k in kernels[1:]:
            out = ctl[k].decide(s, ego)
            same = np.array_equal(out, ref, equal_nan=True)
            visits = ctl[k]._ws.root_visits
            if searched and k.startswith("decided"):  # stopped early: fewer visits, none above the reference's
                stopped = visits.sum() < ref_visits.sum()
                counts["decided_stopped"] += int(stopped and k == "decided")
                same = same and bool(np.all(visits <= ref_visits)) and (stopped or np.array_equal(visits, ref_visits))
            elif searched:
                same = same and np.array_equal(visits, ref_visits)
            counts[k] += int(same)
    return counts


@pytest.fixture(scope="module")
def first_steps() -> list[Decision]:
    return recorded_decisions("HAAA", 1, max_steps=120)


@pytest.mark.parametrize("depth", ["N", "M"])
def test_kernels_match_the_reference_on_recorded_states(first_steps, depth):
    c = compare_kernels(first_steps, depth)
    assert c["searched"] > 100, c
    assert c["lazy"] == c["decisions"], c
    assert c["fast_tanh"] == c["decisions"], c
    assert c["decided"] == c["decisions"] and c["decided_stopped"] > c["searched"] // 2, c
    assert c["decided_fast_tanh"] == c["decisions"], c


@pytest.mark.slow
@pytest.mark.parametrize("depth", ["N", "M"])
def test_kernels_match_the_reference_on_thousands_of_decisions(depth):
    """About 8000 decisions (four HAAA and three AHAA test events, whole runs) at depth N and at depth M."""
    decisions = recorded_decisions("HAAA", 4) + recorded_decisions("AHAA", 3)
    c = compare_kernels(decisions, depth)
    assert c["decisions"] > 7000 and c["searched"] > 5000, c
    assert c["lazy"] == c["decisions"], c
    assert c["fast_tanh"] == c["decisions"], c
    assert c["decided"] == c["decisions"], c
    assert c["decided_fast_tanh"] == c["decisions"], c


def synthetic_states(n: int, seed: int) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, Any]]:
    """Random 4-follower platoons (close and wide gaps, some standing, some in contact ahead) and head speeds."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        x = np.cumsum(rng.uniform(5.5 if k % 4 else 5.0, 30.0, 5))[::-1].copy()
        v = rng.uniform(0.0, 20.0, 5)
        if k % 5 == 0:
            v[:2] = 0.0
        a = np.concatenate(([0.0], rng.uniform(-2.0, 2.0, 4)))
        is_av = np.array([False, bool(k % 2), True, True, True])
        head_v = np.maximum(v[0] + np.cumsum(rng.uniform(-0.5, 0.3, 10)), 0.0)
        yield x, v, a, is_av, head_v


SETTINGS = [  # (iterations, c0, c_decay, p_random, r_actions, jerk_only, depth): every branch of the selection
    (1000, 7.0, 0.995, 0.1, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), False, 10),
    (300, 7.0, 0.995, 0.1, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), True, 6),
    (400, 0.5, 1.0, 0.0, (1e-4, 1e-2, 1.0), False, 10),  # greedy only, no decay
    (200, 7.0, 0.995, 1.0, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), False, 4),  # random only
    (300, 0.0, 0.995, 0.1, (1e-3, 1e-1), False, 10),  # C = 0: means alone
    (300, -1.0, 0.995, 0.1, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), False, 10),  # C < 0: no bound, every u computed
    (5000, 7.0, 0.999, 0.1, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), False, 3),  # counts beyond LOG_COUNTS
    (50, 7.0, 0.995, 0.1, (0.01,), False, 10),  # one action
    (20, 7.0, 0.995, 0.1, (1e-4, 1e-3, 1e-2, 1e-1, 1.0), False, 1),
]


@pytest.mark.parametrize("setting", SETTINGS, ids=range(len(SETTINGS)))
def test_lazy_search_matches_the_reference_under_other_settings(setting):
    iterations, c0, c_decay, p_random, r_actions, jerk_only, depth = setting
    cfg = Config()
    lp = lookahead_params(cfg)
    net = TD3Controller(cfg).policy.net
    ref, lazy = compiled(mcts_search), compiled(mcts_search_lazy)
    n_fast_same = n = 0
    for k, (x, v, a, is_av, head_v) in enumerate(synthetic_states(12, seed=len(r_actions) * 100 + depth)):
        pred = new_prediction(10)
        compiled(front_rollout)(x, v, a, is_av, 4, head_v, lp, pred)
        p_n = kalman_pn(1 + k % 10, 0.01, 0.01, 1.0, False)
        seed = mix_seed(k, depth)
        sp = SearchParams(np.array(r_actions), iterations, c0, c_decay, p_random, 0.99, jerk_only)
        visits = [np.zeros(len(r_actions)) for _ in range(5)]
        args = (x[4], v[4], a[4], pred, depth, p_n)
        best = [ref(*args, sp, seed, net, actor_workspace(net), lp, visits[0]),
                lazy(*args, sp, seed, net, actor_workspace(net), lp, visits[1]),
                lazy(*args, sp._replace(fast_tanh=True), seed, net, actor_workspace(net), lp, visits[2]),
                lazy(*args, sp._replace(stop_decided=True), seed, net, actor_workspace(net), lp, visits[3]),
                lazy(*args, sp._replace(fast_tanh=True, stop_decided=True), seed, net, actor_workspace(net), lp,
                     visits[4])]
        assert best[1] == best[0], (setting, k)
        np.testing.assert_array_equal(visits[1], visits[0])
        assert best[3] == best[0] and np.all(visits[3] <= visits[0]), (setting, k)  # the stop keeps the choice
        n_fast_same += int(best[2] == best[0] and np.array_equal(visits[2], visits[0])
                           and best[4] == best[0] and bool(np.all(visits[4] <= visits[0])))
        n += 1
    assert n_fast_same == n, (setting, n_fast_same, n)


@pytest.mark.parametrize("fast", [False, True])
def test_lazy_search_twin_bit_identical(fast):
    """mcts_search_lazy compiled = plain Python (few iterations), and both = the reference."""
    cfg = Config()
    lp = lookahead_params(cfg)
    net = TD3Controller(cfg).policy.net
    sp = SearchParams(np.array([1e-4, 1e-3, 1e-2, 1e-1, 1.0]), 60, 7.0, 0.995, 0.1, 0.99, False, fast)
    for k, (x, v, a, is_av, head_v) in enumerate(synthetic_states(3, seed=7)):
        pred = new_prediction(10)
        compiled(front_rollout)(x, v, a, is_av, 4, head_v, lp, pred)
        p_n, seed = kalman_pn(3, 0.01, 0.01, 1.0, False), mix_seed(k)
        vis_nb, vis_py, vis_ref = np.zeros(5), np.zeros(5), np.zeros(5)
        args = (x[4], v[4], a[4], pred, 10, p_n, sp, seed, net, actor_workspace(net), lp)
        best_nb = compiled(mcts_search_lazy)(*args, vis_nb)
        with np.errstate(over="ignore"):  # uint64 arithmetic wraps on purpose
            best_py = mcts_search_lazy(*args, vis_py)
        best_ref = compiled(mcts_search)(*args, vis_ref)
        assert best_nb == best_py == best_ref
        np.testing.assert_array_equal(vis_nb, vis_py)
        np.testing.assert_array_equal(vis_nb, vis_ref)


@formula
def _log_loop(n: Any, out: Any) -> None:
    for i in range(n.shape[0]):
        out[i] = math.log(n[i])
        out[n.shape[0] + i] = math.sqrt(out[i])


def test_log_tables_are_the_compiled_libm_values():
    n = np.arange(1.0, LOG_COUNTS.shape[0])
    out = np.empty(2 * n.shape[0])
    compiled(_log_loop)(n, out)
    np.testing.assert_array_equal(LOG_COUNTS[1:], out[: n.shape[0]])
    np.testing.assert_array_equal(SQRT_LOG_COUNTS[1:], out[n.shape[0]:])
    assert LOG_COUNTS[0] == SQRT_LOG_COUNTS[0] == 0.0 and not LOG_COUNTS.flags.writeable


@formula
def _fast_tanh_loop(z: Any, out: Any) -> None:
    for i in range(z.shape[0]):
        out[i] = fast_tanh(z[i])


def tanh_points(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-25.0, 25.0, n), rng.uniform(-2.0, 2.0, n),
                           np.sign(rng.uniform(-1.0, 1.0, n)) * 10.0 ** rng.uniform(-20.0, 0.0, n),
                           [0.0, -0.0, 1e-300, -5e-324, 19.0, 20.0, 21.0, -40.0, 1e300, math.inf, -math.inf]])


def test_fast_tanh_error_bound():
    mpmath = pytest.importorskip("mpmath")
    z = tanh_points(4000, seed=11)
    vec = np.empty_like(z)
    compiled(_fast_tanh_loop)(z, vec)  # the vectorised loop, as in the actor
    worst_ulp = worst_abs = 0.0
    for zi, f in zip(z, vec, strict=True):
        assert f == fast_tanh(float(zi)) == compiled(fast_tanh)(float(zi))  # formula = twin = vectorised loop
        with mpmath.workprec(160):
            exact = mpmath.tanh(mpmath.mpf(float(zi)))
            err = abs(mpmath.mpf(float(f)) - exact)
            worst_abs = max(worst_abs, float(err))
            ref = float(exact)
            if abs(ref) >= 1e-290:  # ulps of normal numbers (the suite flushes subnormals: conftest.py)
                worst_ulp = max(worst_ulp, float(err / mpmath.mpf(math.ulp(ref))))
    assert worst_ulp <= FAST_TANH_MAX_ULP and worst_abs <= FAST_TANH_MAX_ABS, (worst_ulp, worst_abs)
    assert math.isnan(fast_tanh(math.nan))


def random_net(hidden: Sequence[int], activation: str, seed: int) -> ActorNet:
    rng = np.random.default_rng(seed)
    dims = [5, *hidden, 1]
    ws = [rng.normal(0.0, 1.5 / math.sqrt(i), (i, o)) for i, o in itertools.pairwise(dims)]
    bs = [rng.normal(0.0, 0.5, o) for o in dims[1:]]
    return actor_net(ws, bs, activation, (20.0, 5.0, 20.0, 80.0, 5.0), -3.0, 3.0)


NETS = [("shipped", None), ("tanh 7-3", random_net((7, 3), "tanh", 1)), ("relu 33-9", random_net((33, 9), "relu", 2)),
        ("tanh 64-64", random_net((64, 64), "tanh", 3))]


@pytest.mark.parametrize("name_net", NETS, ids=[n for n, _ in NETS])
def test_fast_tanh_actor_is_actor_forward_with_another_tanh(name_net):
    """The same code as actor_forward (one source): only the tanh differs, by a few ulp."""
    net = name_net[1] or TD3Controller(Config()).policy.net
    assert actor_forward_fast_tanh.__code__ is actor_forward.__code__
    rng = np.random.default_rng(3)
    obs = np.column_stack([rng.uniform(-2, 60, 3000), rng.uniform(-8, 8, 3000), rng.uniform(0, 35, 3000),
                           rng.uniform(-2, 200, 3000), rng.uniform(-10, 10, 3000)])
    ref = np.empty((obs.shape[0], 1))
    compiled(actor_batch)(obs, net, actor_workspace(net), ref)
    work = actor_workspace(net)
    fwd = compiled(actor_forward_fast_tanh)
    fast = np.empty(obs.shape[0])
    for i, o in enumerate(obs):
        fwd(o, net, work)
        fast[i] = work[2, 0]
    assert np.max(np.abs(fast - ref[:, 0])) < 1e-13  # m/s^2, against actions of up to +-3
    assert np.mean(fast == ref[:, 0]) > 0.2  # often the same double
    for o in obs[:3]:  # the formula runs as plain Python too (calling the compiled fast_tanh), to the same bits
        work_py = actor_workspace(net)
        actor_forward_fast_tanh(o, net, work_py)
        fwd(o, net, work)
        assert work_py[2, 0] == work[2, 0]
