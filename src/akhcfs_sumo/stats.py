"""Statistics of sweep tables: collisions, paired rescue / harm and AV metrics with intervals; a permutation test.

Every interval is a percentile bootstrap over the events (:class:`EventBootstrap`, :data:`N_BOOT` resamples seeded
by :data:`BOOT_SEED`), shared by every policy and controller compared on the same events; the paired comparison
counts rescued and harmed runs (:func:`rescue_row`) and compares AV metrics per AV (:func:`paired_metric_row`).
The definitions: docs/study.md, section "The event bootstrap and the paired comparison (`akhcfs_sumo.stats`)".
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

N_BOOT = 2000
"""bootstrap resamples of the events"""
BOOT_SEED = 20_240_610
"""seed of the bootstrap's generator (fixed: the same draws for every policy and every rerun)"""
RUN_KEYS = ["event_id", "scenario", "seed"]
"""what identifies one run of a controller (the pairing of the paired comparison)"""
METRICS = {"mean_ttc": "mean TTC in 0-2.7 s [s]", "mean_abs_jerk": "mean |jerk| [m/s^3]",
           "mean_speed": "mean speed [m/s]"}
"""AV metrics of the sweep's ``results.csv`` that the study and the sites' page report, with their labels"""
PERM_EXACT_MAX = 20_000
"""the permutation test enumerates every split of the pooled values up to this many, else draws :data:`PERM_DRAWS`"""
PERM_DRAWS = 20_000
"""random splits of the permutation test when there are more than :data:`PERM_EXACT_MAX` (seeded by BOOT_SEED)"""


@dataclass(frozen=True)
class Estimate:
    """A point estimate and its bootstrap 95 % interval."""

    value: float
    lo: float
    hi: float

    def as_dict(self, prefix: str) -> dict[str, float]:
        """``{prefix: value, prefix_lo: lo, prefix_hi: hi}``."""
        return {prefix: self.value, f"{prefix}_lo": self.lo, f"{prefix}_hi": self.hi}


class EventBootstrap:
    """Percentile bootstrap over a fixed list of events: one matrix of draws, reused for every statistic."""

    def __init__(self, event_ids: Sequence[str], n_boot: int = N_BOOT, seed: int = BOOT_SEED) -> None:
        self.event_ids = list(dict.fromkeys(str(e) for e in event_ids))
        n = len(self.event_ids)
        if n == 0:
            raise ValueError("the bootstrap needs at least one event")
        self.index = {e: i for i, e in enumerate(self.event_ids)}
        draws = np.random.default_rng(seed).integers(0, n, size=(n_boot, n))
        flat = (draws + n * np.arange(n_boot)[:, None]).ravel()
        self.weights = np.bincount(flat, minlength=n_boot * n).reshape(n_boot, n).astype(float)
        """(n_boot, n_events): how often each event is in each resample"""

    def per_event(self, df: pd.DataFrame, column: str) -> np.ndarray:
        """Sum of ``df[column]`` per event, aligned with :attr:`event_ids` (events without rows: 0)."""
        out = np.zeros(len(self.event_ids))
        if len(df):
            sums = df.groupby(df["event_id"].astype(str))[column].sum()
            for e, v in sums.items():
                if e in self.index:
                    out[self.index[str(e)]] = float(v)
        return out

    def count(self, per_event: np.ndarray) -> Estimate:
        """The total of a per-event count, and its interval."""
        boot = self.weights @ per_event
        lo, hi = np.percentile(boot, [2.5, 97.5])
        return Estimate(float(per_event.sum()), float(lo), float(hi))

    def mean(self, sums: np.ndarray, counts: np.ndarray) -> Estimate:
        """A mean over items grouped by event (``sums`` / ``counts`` per event), and its interval; NaN if empty."""
        total = counts.sum()
        if total <= 0:
            return Estimate(math.nan, math.nan, math.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            boot = (self.weights @ sums) / (self.weights @ counts)
        boot = boot[np.isfinite(boot)]
        lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size else (math.nan, math.nan)
        return Estimate(float(sums.sum() / total), float(lo), float(hi))

    def mean_difference(self, sums_a: np.ndarray, counts_a: np.ndarray, sums_b: np.ndarray, counts_b: np.ndarray
                        ) -> Estimate:
        """Mean a - mean b (each as in :meth:`mean`), paired: both from the same resamples; NaN if either is empty.

        The value is ``sums_a.sum() / counts_a.sum() - sums_b.sum() / counts_b.sum()``; its interval the percentiles
        of that difference recomputed on each resample of the events (every resample draws a and b together).
        """
        if counts_a.sum() <= 0 or counts_b.sum() <= 0:
            return Estimate(math.nan, math.nan, math.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            w = self.weights
            boot = (w @ sums_a) / (w @ counts_a) - (w @ sums_b) / (w @ counts_b)
        boot = boot[np.isfinite(boot)]
        lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size else (math.nan, math.nan)
        value = sums_a.sum() / counts_a.sum() - sums_b.sum() / counts_b.sum()
        return Estimate(float(value), float(lo), float(hi))


def collision_runs(runs: pd.DataFrame, controller: str) -> pd.DataFrame:
    """One row per run of ``controller``: the :data:`RUN_KEYS` and ``collision`` (0/1)."""
    g = runs[runs["controller"] == controller]
    return pd.DataFrame({**{k: g[k].astype(str) if k != "seed" else g[k].astype(int) for k in RUN_KEYS},
                         "collision": g["collision"].astype(bool).astype(int)})


def controller_row(boot: EventBootstrap, runs: pd.DataFrame, results: pd.DataFrame, controller: str
                   ) -> dict[str, Any]:
    """Runs, collisions (with interval) and the AV metrics (with intervals) of one controller of one sweep."""
    cr = collision_runs(runs, controller)
    row: dict[str, Any] = {"controller": controller, "runs": len(cr)}
    row.update(boot.count(boot.per_event(cr, "collision")).as_dict("collisions"))
    av = results[(results["controller"] == controller) & (results["kind"] == "A")]
    for m in METRICS:
        vals = av[["event_id", m]].copy()
        vals[m] = pd.to_numeric(vals[m], errors="coerce")
        vals = vals[np.isfinite(vals[m])]
        vals["one"] = 1.0
        row.update(boot.mean(boot.per_event(vals, m), boot.per_event(vals, "one")).as_dict(m))
        row[f"n_{m}"] = len(vals)
    return row


def rescue_row(boot: EventBootstrap, runs: pd.DataFrame, hybrid: str, base: str = "td3") -> dict[str, Any]:
    """The paired comparison of ``hybrid`` with ``base`` (TD3 alone) on the runs both finished."""
    a = collision_runs(runs, base).rename(columns={"collision": "c_base"})
    b = collision_runs(runs, hybrid).rename(columns={"collision": "c_hyb"})
    p = a.merge(b, on=RUN_KEYS, how="inner")
    p["rescued"] = ((p["c_base"] == 1) & (p["c_hyb"] == 0)).astype(int)
    p["harmed"] = ((p["c_base"] == 0) & (p["c_hyb"] == 1)).astype(int)
    p["both"] = ((p["c_base"] == 1) & (p["c_hyb"] == 1)).astype(int)
    p["net"] = p["c_hyb"] - p["c_base"]
    row: dict[str, Any] = {"hybrid": hybrid, "pairs": len(p), "td3_collisions": int(p["c_base"].sum()),
                           "hybrid_collisions": int(p["c_hyb"].sum()), "both": int(p["both"].sum())}
    for k in ("rescued", "harmed", "net"):
        row.update(boot.count(boot.per_event(p, k)).as_dict(k))
    row["rescued_share"] = row["rescued"] / row["td3_collisions"] if row["td3_collisions"] else math.nan
    return row


AV_KEYS = [*RUN_KEYS, "follower"]
"""what identifies one AV of one run (the pairing of :func:`paired_metric_row`)"""


def paired_metric_row(boot: EventBootstrap, results: pd.DataFrame, metric: str, controller: str, base: str
                      ) -> dict[str, Any]:
    """An AV metric of ``controller`` against ``base``, paired per AV: both means and their difference.

    The AVs (``kind`` A) of ``results`` that both controllers have, with a finite ``metric``, matched on
    :data:`AV_KEYS` (the same event, scenario, seed and follower position); the means over them (as in
    :func:`controller_row`) and the difference ``controller - base`` with its interval from the same resamples
    (:meth:`EventBootstrap.mean_difference`). Keys: ``pairs`` (AVs), ``base_mean``, ``mean``, ``diff``,
    ``diff_lo``, ``diff_hi``.
    """
    def side(c: str) -> pd.DataFrame:
        g = results[(results["controller"] == c) & (results["kind"] == "A")]
        return pd.DataFrame({"event_id": g["event_id"].astype(str), "scenario": g["scenario"].astype(str),
                             "seed": g["seed"].astype(int), "follower": g["follower"].astype(int),
                             c: pd.to_numeric(g[metric], errors="coerce")})

    p = side(base).rename(columns={base: "v_base"}).merge(side(controller).rename(columns={controller: "v"}),
                                                          on=AV_KEYS, how="inner")
    p = p[np.isfinite(p["v_base"]) & np.isfinite(p["v"])].copy()
    p["one"] = 1.0
    counts = boot.per_event(p, "one")
    sums_base, sums = boot.per_event(p, "v_base"), boot.per_event(p, "v")
    row: dict[str, Any] = {"pairs": len(p), "base_mean": boot.mean(sums_base, counts).value,
                           "mean": boot.mean(sums, counts).value}
    row.update(boot.mean_difference(sums, counts, sums_base, counts).as_dict("diff"))
    return row


def permutation_p(a: Sequence[float], b: Sequence[float]) -> float:
    """Two-sided p-value of ``mean(a) - mean(b)`` for two independent samples (permutation test).

    Under the null hypothesis that both samples come from one distribution every split of the pooled values into
    groups of ``len(a)`` and ``len(b)`` is equally likely; p is the share of splits whose |difference of means| is
    at least the observed one (every split when there are at most :data:`PERM_EXACT_MAX`, else
    :data:`PERM_DRAWS` random splits from a generator seeded by :data:`BOOT_SEED`, the observed split counted).
    NaN when either sample is empty or holds a non-finite value.
    """
    x = np.asarray(list(a) + list(b), dtype=float)
    n_a = len(a)
    if n_a == 0 or len(b) == 0 or not np.all(np.isfinite(x)):
        return math.nan
    total = float(x.sum())
    n = len(x)

    def diff(sum_a: np.ndarray) -> np.ndarray:
        d: np.ndarray = sum_a / n_a - (total - sum_a) / (n - n_a)
        return d

    observed = abs(float(diff(np.array(x[:n_a].sum()))))
    tol = 1e-9 * max(1.0, float(np.abs(x).max()))
    if math.comb(n, n_a) <= PERM_EXACT_MAX:
        sums = np.array([x[list(idx)].sum() for idx in itertools.combinations(range(n), n_a)])
        return float(np.mean(np.abs(diff(sums)) >= observed - tol))
    rng = np.random.default_rng(BOOT_SEED)
    sums = np.array([x[rng.permutation(n)[:n_a]].sum() for _ in range(PERM_DRAWS)])
    return float((1 + np.sum(np.abs(diff(sums)) >= observed - tol)) / (PERM_DRAWS + 1))
