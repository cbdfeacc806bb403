"""The comparison of the two learners across seeds (``peer_tests.csv``): the permutation test and its page lines."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd

from akhcfs_sumo import stats
from akhcfs_sumo.stats import permutation_p
from akhcfs_sumo.study.render import peer_test_lines
from akhcfs_sumo.study.stats import PEER_TEST_MEASURES, peer_tests


def brute_force_p(a: list[float], b: list[float]) -> float:
    """Every split of the pooled values, written out the long way."""
    x = a + b
    obs = abs(np.mean(a) - np.mean(b))
    hits = total = 0
    for idx in itertools.combinations(range(len(x)), len(a)):
        ga = [x[i] for i in idx]
        gb = [x[i] for i in range(len(x)) if i not in idx]
        total += 1
        hits += abs(np.mean(ga) - np.mean(gb)) >= obs - 1e-12
    return hits / total


def test_exact_permutation_p_by_hand_and_by_brute_force():
    # [1, 2, 3] vs [4, 5, 6]: of the 20 splits only the observed one and its mirror reach |difference| 3
    assert permutation_p([1, 2, 3], [4, 5, 6]) == 2 / 20
    # identical samples: every split is at least as extreme as a zero difference
    assert permutation_p([2.0, 2.0], [2.0, 2.0]) == 1.0
    rng = np.random.default_rng(3)
    for _ in range(5):
        a, b = rng.normal(size=5).round(2).tolist(), rng.normal(0.5, size=5).round(2).tolist()
        assert math.isclose(permutation_p(a, b), brute_force_p(a, b))
    # 5 against 5 (the study's seeds): the smallest p the test can give is 2 / 252, so it can detect a difference
    assert permutation_p([0, 1, 2, 3, 4], [10, 11, 12, 13, 14]) == 2 / math.comb(10, 5)


def test_permutation_p_samples_when_enumeration_is_too_long(monkeypatch):
    monkeypatch.setattr(stats, "PERM_EXACT_MAX", 10)
    a, b = [0.0, 1.0, 2.0, 3.0], [2.5, 3.5, 4.5, 5.5]
    p = permutation_p(a, b)
    assert p == permutation_p(a, b)  # seeded: the same draws every time
    assert abs(p - brute_force_p(a, b)) < 0.02  # 20,000 draws: within a few standard errors of the exact value
    assert p > 0  # the observed split is counted


def test_permutation_p_is_nan_without_two_finite_samples():
    assert math.isnan(permutation_p([], [1.0]))
    assert math.isnan(permutation_p([1.0, math.nan], [1.0]))


def peer_frame(project_return: list[float], sb3_return: list[float]) -> pd.DataFrame:
    """A peer.csv of 5 seeds x best/last with the given held-back returns (the same on both kinds)."""
    rows = []
    for kind in ("best", "last"):
        for seed, (rp, rs) in enumerate(zip(project_return, sb3_return, strict=True)):
            rows.append({"seed": seed, "kind": kind, "project_heldback_return": rp, "sb3_heldback_return": rs,
                         "project_heldback_collisions": 0, "sb3_heldback_collisions": 0,
                         "project_test_collisions": 10 + seed, "sb3_test_collisions": 12 - seed})
    return pd.DataFrame(rows)


def test_peer_tests_detects_a_clear_gap_and_not_seed_noise():
    far = peer_tests(peer_frame([-40, -41, -42, -43, -44], [-20, -21, -22, -23, -24]))
    assert list(far.columns[:3]) == ["kind", "measure", "n_seeds"]
    assert set(far["measure"]) == set(PEER_TEST_MEASURES) and set(far["kind"]) == {"best", "last"}
    ret = far[(far["measure"] == "heldback_return") & (far["kind"] == "best")].iloc[0]
    assert ret["n_seeds"] == 5 and ret["difference"] == -20.0 and ret["detected"]
    assert ret["p"] == 2 / 252
    col = far[far["measure"] == "heldback_collisions"]
    assert (col["p"] == 1.0).all() and not col["detected"].any()
    mixed = peer_tests(peer_frame([-20, -30, -25, -22, -28], [-21, -29, -24, -23, -27]))
    assert not mixed["detected"].any()


def test_page_lines_state_the_rule_the_table_and_a_conclusion_per_kind():
    far = peer_tests(peer_frame([-40, -41, -42, -43, -44], [-20, -21, -22, -23, -24]))
    text = "\n".join(peer_test_lines(far))
    assert "added after the study had run" in text and "permutation test" in text
    assert "| best | held-back mean return | 5 | -42.0 | -22.0 | -20.0 | 0.008 |" in text
    assert "- best: the two learners differ in held-back mean return (lower for the project's agent, p = 0.008)." \
        in text
    same = peer_tests(peer_frame([-20, -30, -25, -22, -28], [-21, -29, -24, -23, -27]))
    text = "\n".join(peer_test_lines(same))
    assert "- last: no difference between the two learners detected over 5 seeds (every p >= 0.05" in text
