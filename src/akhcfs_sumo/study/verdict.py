"""The study's verdict on the paper's claims: reproduced, not reproduced or inconclusive.

:data:`CLAIMS` lists the seven comparisons of the paper's claims; :func:`collision_verdict`, :func:`metric_verdict`
and :func:`overall_verdict` judge them by the rules :data:`COLLISION_RULE`, :data:`COMFORT_RULE`,
:data:`EFFICIENCY_RULE` and :data:`OVERALL_RULE` on paired differences from :mod:`akhcfs_sumo.stats`; pure
functions of DataFrames. The claims and where the differences come from: docs/study.md, section "The verdict's rules
in the code (`akhcfs_sumo.study.verdict`)".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from akhcfs_sumo.stats import EventBootstrap, paired_metric_row, rescue_row

MARGIN = 0.05
"""the non-inferiority margin of the comfort and efficiency claims, relative to the comparator's mean"""

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
INCONCLUSIVE = "inconclusive"
UNTESTABLE = "untestable"
"""a flavour of inconclusive: the data cannot test the claim (the per-policy verdict says why in brackets)"""
OVERALL = "overall"
"""the ``policy`` of a claim's row over the whole spectrum in :func:`verdict_table`"""

NAMES = {"td3": "TD3", "hcfs": "HCFS", "akhcfs": "AK-HCFS"}
"""how the verdict names the controllers"""
COLLISIONS = "collisions"
"""the ``metric`` of a collision claim (runs with a collision); the others are AV metrics of ``results.csv``"""
DIRECTIONS = {"mean_abs_jerk": "lower", "mean_speed": "higher"}
"""which way is better for each AV metric a claim is about"""


@dataclass(frozen=True)
class Claim:
    """One of the paper's claims: ``controller`` against ``comparator`` on ``metric``."""

    key: str
    group: str
    statement: str
    controller: str
    comparator: str
    metric: str


CLAIMS = (
    Claim("collisions_hcfs_td3", "safety", "HCFS has fewer collisions than TD3 (paper: 58 -> 1)", "hcfs", "td3",
          COLLISIONS),
    Claim("collisions_akhcfs_td3", "safety", "AK-HCFS has fewer collisions than TD3 (paper: 58 -> 0)", "akhcfs",
          "td3", COLLISIONS),
    Claim("collisions_akhcfs_hcfs", "safety", "AK-HCFS has fewer collisions than HCFS (paper: 1 -> 0)", "akhcfs",
          "hcfs", COLLISIONS),
    Claim("jerk_akhcfs_td3", "comfort", "AK-HCFS's mean |jerk| is not worse than TD3's", "akhcfs", "td3",
          "mean_abs_jerk"),
    Claim("jerk_akhcfs_hcfs", "comfort", "AK-HCFS's mean |jerk| is not worse than HCFS's", "akhcfs", "hcfs",
          "mean_abs_jerk"),
    Claim("speed_akhcfs_td3", "efficiency", "AK-HCFS's mean speed is not lower than TD3's", "akhcfs", "td3",
          "mean_speed"),
    Claim("speed_akhcfs_hcfs", "efficiency", "AK-HCFS's mean speed is not lower than HCFS's", "akhcfs", "hcfs",
          "mean_speed"),
)
"""the claims, in the order of the page and of ``verdict.csv``"""

COLLISION_RULE = (
    "Safety, \"X has fewer collisions than Y\", per policy: d = X's collisions - Y's collisions over the runs both "
    "finished, paired on (event, scenario, seed), with its 95 % event-bootstrap interval [lo, hi]; C = Y's "
    "collisions over those runs. **reproduced** if hi < 0; **not reproduced** if lo > 0, or if lo >= 0 and C > 0 "
    "(Y had collisions to avoid, and X avoided no more of them than it caused in 97.5 % of the resamples); "
    "**untestable (no Y collision)** if C = 0 and lo <= 0 (nothing to avoid; untestable (no paired runs) if no run "
    "is paired); **inconclusive** otherwise.")
"""the rule of the collision claims (:func:`collision_verdict`), as the page prints it"""
COMFORT_RULE = (
    "Comfort, \"AK-HCFS's mean |jerk| is not worse than Y's\", per policy: d = the mean |jerk| of AK-HCFS's AVs - "
    "Y's, over the AVs of the runs both finished, paired on (event, scenario, seed, follower), with its 95 % "
    f"event-bootstrap interval [lo, hi]; margin m = {MARGIN * 100:g} % of Y's mean over the same AVs. "
    "**reproduced** if hi <= m; **not reproduced** if lo > m; **inconclusive** otherwise (**untestable** if no AV "
    "is paired).")
"""the rule of the comfort claims (:func:`metric_verdict`, lower is better), as the page prints it"""
EFFICIENCY_RULE = (
    "Efficiency, \"AK-HCFS's mean speed is not lower than Y's\", per policy: d = the mean speed of AK-HCFS's AVs "
    "- Y's, paired as for comfort, with its 95 % event-bootstrap interval [lo, hi]; margin m = "
    f"{MARGIN * 100:g} % of Y's mean over the same AVs. **reproduced** if lo >= -m; **not reproduced** if "
    "hi < -m; **inconclusive** otherwise (**untestable** if no AV is paired).")
"""the rule of the efficiency claims (:func:`metric_verdict`, higher is better), as the page prints it"""
OVERALL_RULE = (
    "Overall, per claim, over the distinct policies of the spectrum (a policy with the same weights as an earlier "
    "one counts once): the testable policies are those whose verdict is not untestable. **not reproduced** if it "
    "is not reproduced for at least one testable policy; **reproduced** if at least one policy is testable and it "
    "is reproduced for every testable one; **untestable** if no policy is testable; **inconclusive** otherwise. "
    "k of n: the testable policies for which it is reproduced. A 95 % interval misses the truth on each side in "
    "about 2.5 % of studies, per policy and claim: over many policies near the edge of a rule, one not reproduced "
    "or inconclusive verdict by chance is more likely than that, so the counts are shown beside the overall "
    "verdict.")
"""how a claim's per-policy verdicts combine over the spectrum (:func:`overall_verdict`), as the page prints it"""
RULES = (COLLISION_RULE, COMFORT_RULE, EFFICIENCY_RULE, OVERALL_RULE)
"""every rule, in the order the page prints them"""

COLUMNS = ["claim", "group", "statement", "controller", "comparator", "metric", "policy", "verdict", "testable",
           "estimate", "lo", "hi", "margin", "comparator_value", "controller_value", "pairs", "n_policies",
           "n_testable", "n_reproduced", "n_not_reproduced", "n_inconclusive", "n_untestable"]
"""the columns of ``verdict.csv``: ``estimate`` [``lo``, ``hi``] is d of the rules, ``margin`` m (0 for
collisions), ``comparator_value`` / ``controller_value`` Y's and X's collisions or means over the pairs, ``pairs``
the paired runs (collisions) or AVs (metrics); the ``n_`` counts only on the ``overall`` rows"""


def _finite(*v: float) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)


def collision_verdict(lo: float, hi: float, comparator_collisions: float, pairs: int, comparator: str) -> str:
    """The verdict of a collision claim on one policy by :data:`COLLISION_RULE`.

    Args:
        lo: 2.5th percentile of d (X's collisions - Y's over the paired runs).
        hi: 97.5th percentile of d.
        comparator_collisions: C, Y's collisions over the paired runs.
        pairs: the paired runs.
        comparator: Y (a controller key), named in the untestable flavour.
    """
    if pairs <= 0:
        return f"{UNTESTABLE} (no paired runs)"
    if hi < 0:
        return REPRODUCED
    if lo > 0 or (lo >= 0 and comparator_collisions > 0):
        return NOT_REPRODUCED
    if comparator_collisions <= 0:
        return f"{UNTESTABLE} (no {NAMES.get(comparator, comparator)} collision)"
    return INCONCLUSIVE


def metric_verdict(direction: str, lo: float, hi: float, margin: float) -> str:
    """The verdict of a comfort (``direction`` lower) or efficiency (higher) claim on one policy.

    By :data:`COMFORT_RULE` / :data:`EFFICIENCY_RULE`: ``lo``, ``hi`` the interval of d = AK-HCFS - Y, ``margin``
    m (>= 0); NaN bounds (no paired AV) are untestable.
    """
    if not _finite(lo, hi, margin):
        return f"{UNTESTABLE} (no paired AV)"
    if direction == "lower":
        if hi <= margin:
            return REPRODUCED
        return NOT_REPRODUCED if lo > margin else INCONCLUSIVE
    if direction == "higher":
        if lo >= -margin:
            return REPRODUCED
        return NOT_REPRODUCED if hi < -margin else INCONCLUSIVE
    raise ValueError(f"direction must be 'lower' or 'higher', got {direction!r}")


def is_testable(verdict: str) -> bool:
    """Whether a verdict counts as testable in :data:`OVERALL_RULE` (all but the untestable flavours)."""
    return not verdict.startswith(UNTESTABLE)


def overall_verdict(verdicts: Sequence[str]) -> dict[str, Any]:
    """A claim's verdict over the spectrum from its per-policy verdicts, by :data:`OVERALL_RULE`, with the counts.

    Keys: ``verdict``, ``testable``, ``n_policies``, ``n_testable``, ``n_reproduced``, ``n_not_reproduced``,
    ``n_inconclusive``, ``n_untestable``.
    """
    testable = [v for v in verdicts if is_testable(v)]
    n = {"n_policies": len(verdicts), "n_testable": len(testable),
         "n_reproduced": sum(v == REPRODUCED for v in testable),
         "n_not_reproduced": sum(v == NOT_REPRODUCED for v in testable),
         "n_inconclusive": sum(v == INCONCLUSIVE for v in testable), "n_untestable": len(verdicts) - len(testable)}
    if n["n_not_reproduced"]:
        v = NOT_REPRODUCED
    elif not testable:
        v = UNTESTABLE
    elif n["n_reproduced"] == len(testable):
        v = REPRODUCED
    else:
        v = INCONCLUSIVE
    return {"verdict": v, "testable": bool(testable), **n}


def claim_evidence(boot: EventBootstrap, runs: pd.DataFrame, results: pd.DataFrame, claim: Claim,
                   margin: float = MARGIN) -> dict[str, Any]:
    """One claim on one policy's sweep (its ``runs.csv`` and ``results.csv``): d, its interval and the verdict."""
    row: dict[str, Any] = {"claim": claim.key, "group": claim.group, "statement": claim.statement,
                           "controller": claim.controller, "comparator": claim.comparator, "metric": claim.metric}
    if claim.metric == COLLISIONS:
        r = rescue_row(boot, runs, claim.controller, base=claim.comparator)
        row.update({"estimate": float(r["net"]), "lo": float(r["net_lo"]), "hi": float(r["net_hi"]), "margin": 0.0,
                    "comparator_value": float(r["td3_collisions"]), "controller_value": float(r["hybrid_collisions"]),
                    "pairs": int(r["pairs"])})
        row["verdict"] = collision_verdict(row["lo"], row["hi"], row["comparator_value"], row["pairs"],
                                           claim.comparator)
    else:
        m = paired_metric_row(boot, results, claim.metric, claim.controller, claim.comparator)
        row.update({"estimate": m["diff"], "lo": m["diff_lo"], "hi": m["diff_hi"],
                    "margin": margin * abs(m["base_mean"]) if _finite(m["base_mean"]) else math.nan,
                    "comparator_value": m["base_mean"], "controller_value": m["mean"], "pairs": int(m["pairs"])})
        row["verdict"] = metric_verdict(DIRECTIONS[claim.metric], row["lo"], row["hi"], row["margin"])
    row["testable"] = is_testable(row["verdict"])
    return row


def policy_evidence(boot: EventBootstrap, runs: pd.DataFrame, results: pd.DataFrame, margin: float = MARGIN
                    ) -> list[dict[str, Any]]:
    """Every claim of :data:`CLAIMS` on one policy's sweep, in order (:func:`claim_evidence`)."""
    return [claim_evidence(boot, runs, results, c, margin) for c in CLAIMS]


def verdict_table(evidence: pd.DataFrame) -> pd.DataFrame:
    """``verdict.csv``: per claim of :data:`CLAIMS`, its ``overall`` row, then one row per policy of ``evidence``.

    ``evidence``: the rows of :func:`policy_evidence` of every distinct policy, with a ``policy`` column.
    """
    if not len(evidence):
        return pd.DataFrame(columns=COLUMNS)
    out: list[dict[str, Any]] = []
    for c in CLAIMS:
        g = evidence[evidence["claim"] == c.key]
        if not len(g):
            continue
        over = overall_verdict([str(v) for v in g["verdict"]])
        out.append({"claim": c.key, "group": c.group, "statement": c.statement, "controller": c.controller,
                    "comparator": c.comparator, "metric": c.metric, "policy": OVERALL, **over})
        out += [dict(r) for _, r in g.iterrows()]
    return pd.DataFrame(out).reindex(columns=COLUMNS)


def check_verdict(verdict: pd.DataFrame, rescue: pd.DataFrame) -> list[str]:
    """What is inconsistent in ``verdict.csv`` (empty: nothing); the study refuses to write it otherwise.

    Every interval around its estimate; every verdict what its rule gives on the row's numbers; the overall rows
    what :func:`overall_verdict` gives on the policy rows; the "than TD3" collision claims equal to ``rescue``'s
    ``net`` of the same policy and hybrid.
    """
    bad: list[str] = []
    tol = 1e-9
    claims = {c.key: c for c in CLAIMS}
    net = {(str(r["policy"]), str(r["hybrid"])): r for _, r in rescue.iterrows()} if len(rescue) else {}
    for key, g in verdict.groupby("claim", sort=False):
        c = claims[str(key)]
        pol = g[g["policy"] != OVERALL]
        for _, r in pol.iterrows():
            who = f"{r['policy']}/{key}"
            if _finite(r["estimate"]) and not r["lo"] - tol <= r["estimate"] <= r["hi"] + tol:
                bad.append(f"{who}: estimate {r['estimate']} outside its interval [{r['lo']}, {r['hi']}]")
            want = (collision_verdict(r["lo"], r["hi"], r["comparator_value"], int(r["pairs"]), c.comparator)
                    if c.metric == COLLISIONS else metric_verdict(DIRECTIONS[c.metric], r["lo"], r["hi"], r["margin"]))
            if r["verdict"] != want:
                bad.append(f"{who}: verdict {r['verdict']!r}, its rule gives {want!r}")
            if c.metric == COLLISIONS and c.comparator == "td3":
                n = net.get((str(r["policy"]), c.controller))
                if n is None:
                    bad.append(f"{who}: no row in the rescue table")
                elif any(abs(float(r[a]) - float(n[b])) > tol for a, b in (("estimate", "net"), ("lo", "net_lo"),
                                                                              ("hi", "net_hi"),
                                                                              ("comparator_value", "td3_collisions"))):
                    bad.append(f"{who}: differs from the rescue table's net")
        over = g[g["policy"] == OVERALL]
        if len(over) != 1:
            bad.append(f"{key}: {len(over)} overall rows")
            continue
        want_over = overall_verdict([str(v) for v in pol["verdict"]])
        got = over.iloc[0]
        if any(got[k] != v for k, v in want_over.items()):
            bad.append(f"{key}: overall {got['verdict']!r}, its policies give {want_over['verdict']!r}")
    return bad
