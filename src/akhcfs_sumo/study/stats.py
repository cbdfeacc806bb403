"""The study's tables: per policy the controllers' rows and the hybrids' rescue rows, their checks, the peer tests.

The numbers come from :mod:`akhcfs_sumo.stats` (the bootstrap over events, the paired comparison, the permutation
test) with the study's one :class:`~akhcfs_sumo.stats.EventBootstrap`, so every policy's and controller's
intervals come from the same draws.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.stats import METRICS, EventBootstrap, controller_row, permutation_p, rescue_row

HYBRIDS = ("hcfs", "akhcfs")
"""the controllers compared with TD3 alone"""
PEER_TEST_MEASURES = {"heldback_return": "held-back mean return", "heldback_collisions": "held-back collisions",
                      "test_collisions": "test collisions of TD3 alone"}
"""the ``peer.csv`` measures compared between the two learners across seeds (:func:`peer_tests`), with labels"""
PEER_TEST_ALPHA = 0.05
"""two-sided level at which :func:`peer_tests` calls a difference between the learners detected"""


def policy_tables(boot: EventBootstrap, runs: pd.DataFrame, results: pd.DataFrame,
                  controllers: Sequence[str] = ("td3", *HYBRIDS)) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """For one policy's sweep: the per-controller rows and the per-hybrid rescue rows."""
    rows = [controller_row(boot, runs, results, c) for c in controllers]
    rescue = [rescue_row(boot, runs, h) for h in HYBRIDS if h in controllers and "td3" in controllers]
    return rows, rescue


def check_tables(spectrum: pd.DataFrame, rescue: pd.DataFrame) -> list[str]:
    """What is inconsistent in the two tables (empty: nothing); the study refuses to write a table that is not.

    Counts within their runs; every interval around its point estimate; rescued <= TD3 collisions, harmed <=
    hybrid collisions, both + rescued = TD3 collisions, both + harmed = hybrid collisions (over the pairs).
    """
    bad: list[str] = []
    tol = 1e-9
    for _, r in spectrum.iterrows():
        who = f"{r['policy']}/{r['controller']}"
        if not 0 <= r["collisions"] <= r["runs"]:
            bad.append(f"{who}: {r['collisions']} collisions in {r['runs']} runs")
        for m in ("collisions", *METRICS):
            v, lo, hi = r[m], r[f"{m}_lo"], r[f"{m}_hi"]
            if math.isfinite(v) and not lo - tol <= v <= hi + tol:
                bad.append(f"{who}: {m} {v} outside its interval [{lo}, {hi}]")
    for _, r in rescue.iterrows():
        who = f"{r['policy']}/{r['hybrid']}"
        if r["rescued"] > r["td3_collisions"] or r["harmed"] > r["hybrid_collisions"]:
            bad.append(f"{who}: rescued {r['rescued']} / harmed {r['harmed']} exceed the collisions")
        if r["both"] + r["rescued"] != r["td3_collisions"] or r["both"] + r["harmed"] != r["hybrid_collisions"]:
            bad.append(f"{who}: both + rescued / harmed do not add up to the collisions")
        if r["net"] != r["harmed"] - r["rescued"]:
            bad.append(f"{who}: net {r['net']} != harmed - rescued")
        for m in ("rescued", "harmed", "net"):
            if not r[f"{m}_lo"] - tol <= r[m] <= r[f"{m}_hi"] + tol:
                bad.append(f"{who}: {m} {r[m]} outside its interval")
    return bad


def peer_tests(peer: pd.DataFrame) -> pd.DataFrame:
    """The two learners of ``peer.csv`` compared across seeds, per kind and measure (``peer_tests.csv``).

    Unpaired: the project's ``s<seed>`` and Stable-Baselines3's ``sb3_s<seed>`` share the seed's number but no random
    stream (same update rule, different generators: ``tests/agents/test_td3_equivalence.py``), so a seed does not
    pair them; each learner's seeds are a sample of its training outcomes. Per kind and measure of
    :data:`PEER_TEST_MEASURES`: the seeds compared, each side's mean over them, the difference (project - SB3) and
    :func:`permutation_p`; ``detected`` when p < :data:`PEER_TEST_ALPHA`.
    """
    rows: list[dict[str, Any]] = []
    for kind in dict.fromkeys(peer["kind"]):
        g = peer[peer["kind"] == kind]
        for m in PEER_TEST_MEASURES:
            a = g[f"project_{m}"].to_numpy(float)
            b = g[f"sb3_{m}"].to_numpy(float)
            ok = np.isfinite(a) & np.isfinite(b)
            a, b = a[ok], b[ok]
            p = permutation_p(a, b)
            rows.append({"kind": kind, "measure": m, "n_seeds": int(ok.sum()),
                         "project_mean": float(a.mean()) if a.size else math.nan,
                         "sb3_mean": float(b.mean()) if b.size else math.nan,
                         "difference": float(a.mean() - b.mean()) if a.size else math.nan, "p": p,
                         "detected": bool(p < PEER_TEST_ALPHA) if math.isfinite(p) else False})
    return pd.DataFrame(rows, columns=["kind", "measure", "n_seeds", "project_mean", "sb3_mean", "difference", "p",
                                       "detected"])
