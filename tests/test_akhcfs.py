"""AK-HCFS algebra and kernels: Kalman sequence, Eq. (17), MCTS, H in [0, 1], determinism, kernel = reference."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import fastmodel as fm
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.akhcfs import AKHCFSController
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.controllers.lookahead import Lookahead
from akhcfs_sumo.controllers.td3 import Policy, save_policy
from akhcfs_sumo.sim.run import ModelBackend, run_event
from akhcfs_sumo.vehicles.platoon import PlatoonModel, PlatoonState


def constant_policy(tmp_path: Path, a: float) -> Path:
    """A 5-32-16-1 actor whose output is the constant ``a`` (zero weights, tanh^-1 output bias)."""
    ws = [np.zeros((5, 32)), np.zeros((32, 16)), np.zeros((16, 1))]
    bs = [np.zeros(32), np.zeros(16), np.array([math.atanh(a / 3.0)])]
    return save_policy(tmp_path / f"const_{a}.pt", ws, bs, "tanh", -3.0, 3.0, {"env_steps": 0})


def kalman_reference(N: int) -> float:
    A, q, r = 1.0, 0.01, 0.01
    P = A + q
    for _ in range(N - 1):
        K = P / (P + r)
        A = (1 - K) * P
        P = A + q
    return P


def test_kalman_sequence_eqs_18_to_20():
    assert fm.kalman_pn(1, 0.01, 0.01, 1.0, False) == pytest.approx(1.01)  # P_1 = A_1 + Q
    p2 = 1.01 * (1 - 1.01 / 1.02) + 0.01  # A_2 = (1 - K_1) P_1, P_2 = A_2 + Q
    assert fm.kalman_pn(2, 0.01, 0.01, 1.0, False) == pytest.approx(p2)
    for n in range(1, 12):
        assert fm.kalman_pn(n, 0.01, 0.01, 1.0, False) == pytest.approx(kalman_reference(n), rel=1e-14)
        # the literal `while kal_n < N-1` loop stops two updates short (P_1 for N <= 2)
        assert fm.kalman_pn(n, 0.01, 0.01, 1.0, True) == pytest.approx(kalman_reference(max(n - 1, 1)), rel=1e-14)
    # the sequence decreases to the fixed point of P = (1 - P/(P+R)) P + Q
    seq = [kalman_reference(n) for n in range(1, 40)]
    assert all(a >= b for a, b in itertools.pairwise(seq))
    p = seq[-1]
    assert p == pytest.approx((1 - p / (p + 0.01)) * p + 0.01, rel=1e-9)


@pytest.fixture(scope="module")
def cfg() -> Config:
    return Config()


def state_following(gap: float, v: float, n_followers: int = 2) -> PlatoonState:
    x = [500.0 - i * (gap + 5.0) for i in range(n_followers + 1)]
    return PlatoonState(0, x, [v] * (n_followers + 1), [0.0] * (n_followers + 1),
                        (False, *([True] * n_followers)), 5.0, 0.1)


def test_kernels_equal_python_reference(cfg):
    """front_rollout and the rollout sums equal PlatoonModel / Lookahead (the exact-vs-SUMO physics)."""
    P = fm.pack_params(cfg)
    rng = np.random.default_rng(1)
    model, cacc = PlatoonModel(cfg), CACCController(cfg)
    for _ in range(20):
        n = 4
        s = PlatoonState(0, list(np.cumsum(rng.uniform(8, 25, n + 1))[::-1].copy()), list(rng.uniform(3, 20, n + 1)),
                         [0.0, *list(rng.uniform(-1, 1, n))], (False, True, False, True, True), 5.0, 0.1)
        ego, M = 4, 10
        kind = np.array([0, 2, 1, 2, 2])
        xp, vp, vh, xh = (np.zeros(M + 1) for _ in range(4))
        fm.front_rollout(np.array(s.x), np.array(s.v), np.array(s.a), kind, ego, np.full(M, s.v[0]), P, xp, vp,
                         vh, xh)
        ref = s.copy()
        for t in range(M):
            cmds = [None] + [cacc.act_stateless(ref, i) if ref.is_av[i] else None for i in range(1, n + 1)]
            model.step(ref, s.v[0], cmds)
            assert abs(ref.x[ego - 1] - xp[t + 1]) <= 1e-9 and abs(ref.v[ego - 1] - vp[t + 1]) <= 1e-9
        sums = np.zeros(M)
        w = [np.zeros(1)] * 6
        fm.ego_rollout_sums(s.x[ego], s.v[ego], s.a[ego], xp, vp, vh, xh, False, np.zeros((5, 1)), w[0],
                            np.zeros((1, 1)), w[1], np.zeros((1, 1)), w[2], np.ones(5), False, 0.0, 3.0, P, 0.99,
                            sums, np.zeros(1), np.zeros(1))
        ref_sums = Lookahead(cfg).rollout(s, ego, cacc.act_stateless, M, 0.99)
        np.testing.assert_allclose(sums, ref_sums, rtol=1e-9, atol=1e-9)


def test_actor_kernel_equals_policy(tmp_path, cfg):
    from akhcfs_sumo.agents.td3 import TD3Agent, TD3Config

    actor = TD3Agent(5, 1, -3.0, 3.0, TD3Config(seed=5)).export_actor_numpy()
    path = save_policy(tmp_path / "p.pt", list(actor.weights), list(actor.biases), "tanh", -3.0, 3.0, {})
    pol = Policy(path)
    rng = np.random.default_rng(0)
    h1, h2 = np.zeros(32), np.zeros(16)
    for o in rng.normal(size=(200, 5)) * 10:
        k = fm.actor_nb(*o, pol.weights[0], pol.biases[0], pol.weights[1], pol.biases[1], pol.weights[2],
                        pol.biases[2], pol.obs_scale, False, 0.0, 3.0, h1, h2)
        assert k == pytest.approx(float(pol(o)[0]), abs=1e-12)


def test_mcts_finds_the_known_best_r(tmp_path, cfg):
    """TD3 brakes at -2.9 behind a steady leader: the best blend is (almost) pure CACC, i.e. the smallest R."""
    P = fm.pack_params(cfg)
    s = state_following(gap=2.0 + 0.6 * 15.0, v=15.0, n_followers=1)  # CACC is at equilibrium (a_CACC = 0)
    M = 10
    xp, vp, vh, xh = (np.zeros(M + 1) for _ in range(4))
    fm.front_rollout(np.array(s.x), np.array(s.v), np.array(s.a), np.array([0, 2]), 1, np.full(M, 15.0), P, xp,
                     vp, vh, xh)
    pol = Policy(constant_policy(tmp_path, -2.9))
    r_actions = np.array([1e-4, 1e-3, 1e-2, 1e-1, 1.0])
    visits = np.zeros(5)
    args = (pol.weights[0], pol.biases[0], pol.weights[1], pol.biases[1], pol.weights[2], pol.biases[2],
            pol.obs_scale, False, 0.0, 3.0, P, np.zeros(32), np.zeros(16), visits)
    for depth in (1, 3, 6):
        best = fm.mcts_search(s.x[1], s.v[1], s.a[1], xp, vp, vh, xh, depth, fm.kalman_pn(depth, .01, .01, 1., False),
                              r_actions, 1000, 7.0, 0.995, 0.1, 0.99, False, np.uint64(7), *args)
        assert best == 0, (depth, visits)
        assert visits.sum() == pytest.approx(999.0)  # every iteration but the root's first visit reaches a child
    # With the jerk-only reward (the vehicle is at rest in acceleration, CACC asks +3 with a large gap, TD3 asks 0),
    # the smoothest command, i.e. the largest R (H -> 0, a -> a_TD3 = 0), is best. With the normalised comfort
    # term the differences (about 0.06) are small against C = 7 and the counts stay close to uniform; the
    # printed (literal) scaling of Eq. (9) makes them 100 times larger and the case unambiguous.
    from akhcfs_sumo.config import load_config

    P = fm.pack_params(load_config(None, ["reward.comfort_scale=literal"]))
    s2 = state_following(gap=40.0, v=15.0, n_followers=1)
    fm.front_rollout(np.array(s2.x), np.array(s2.v), np.array(s2.a), np.array([0, 2]), 1, np.full(M, 15.0), P, xp,
                     vp, vh, xh)
    pol0 = Policy(constant_policy(tmp_path, 0.0))
    args0 = (pol0.weights[0], pol0.biases[0], pol0.weights[1], pol0.biases[1], pol0.weights[2], pol0.biases[2],
             pol0.obs_scale, False, 0.0, 3.0, P, np.zeros(32), np.zeros(16), visits)
    best = fm.mcts_search(s2.x[1], s2.v[1], s2.a[1], xp, vp, vh, xh, 1, 1.01, r_actions, 1000, 7.0, 0.995, 0.1, 0.99,
                          True, np.uint64(3), *args0)
    assert best == 4, visits


def test_h_zero_when_td3_sum_is_not_below_cacc_and_h_in_unit_interval(catalogue, cfg):
    ak = make_controller("akhcfs", cfg, trace_decisions=True)
    assert isinstance(ak, AKHCFSController)
    ev = list(catalogue.subset("test"))[3]
    res = run_event(ev, "AHAA", ak, cfg, backend=ModelBackend(cfg))
    d = np.array(res.extras["decisions"])  # k, ego, N, P_N, R, H, a_td3, a_cacc, a
    assert len(d) == 3 * res.steps
    H = d[:, 5]
    assert np.all((H >= 0.0) & (H <= 1.0))
    no_mcts = d[:, 2] == 0
    assert no_mcts.any() and (~no_mcts).any()
    np.testing.assert_array_equal(H[no_mcts], 0.0)
    np.testing.assert_array_equal(d[no_mcts, 8], d[no_mcts, 6])  # TD3 alone
    blend = d[~no_mcts, 6] + H[~no_mcts] * (d[~no_mcts, 7] - d[~no_mcts, 6])
    np.testing.assert_allclose(d[~no_mcts, 8], blend, rtol=0, atol=1e-12)  # Eq. (16)
    # Eq. (17)'s condition, checked from the kernel's own rollout sums on a few recorded states
    from akhcfs_sumo.vehicles.platoon import PlatoonState

    tr = res.trace
    for k in range(0, res.steps, 37):
        s = PlatoonState(k, list(tr.x[k]), list(tr.v[k]), list(tr.a[k]), tr.is_av, tr.length, tr.dt)
        for ego in (1, 3, 4):
            out = ak.decide(s, ego)
            r_td3, r_cacc = ak._work[4, :10], ak._work[5, :10]
            n = int(out[1])
            if n == 0:
                assert np.all(r_cacc <= r_td3) and out[4] == 0.0
            else:
                assert r_cacc[n - 1] > r_td3[n - 1] and np.all(r_cacc[: n - 1] <= r_td3[: n - 1])


def test_bit_identical_reruns(catalogue, cfg):
    ev = list(catalogue.subset("test"))[5]
    runs = [run_event(ev, "HAAA", make_controller("akhcfs", cfg), cfg, seed=11) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].trace.x, runs[1].trace.x)
    np.testing.assert_array_equal(runs[0].trace.u, runs[1].trace.u)


def test_decision_trace_written_by_the_experiment(tmp_path, capsys):
    import pandas as pd

    from akhcfs_sumo.cli import main

    out = tmp_path / "exp"
    assert main(["experiment", "--controller", "akhcfs", "--events", "1", "--controller-set", "trace_decisions=true",
                 "--out", str(out), "--no-progress"]) == 0
    (f,) = list((out / "traces").glob("*.decisions.csv"))
    d = pd.read_csv(f)
    assert list(d.columns) == ["step", "vehicle", "N", "P_N", "R", "H", "a_td3", "a_cacc", "a"]
    assert set(d["vehicle"]) == {2, 3, 4} and d["H"].between(0, 1).all()
