"""The score card of one benchmark entry, computed from its sweep folders (``runs.csv``, ``results.csv``).

Per track and site, for the entry's controller and the reference beside it: run and collision counts, avoidability
on the stress track, AV metrics (TTC and gap percentiles, jerk, speed, headway error, string stability, fuel, CO2)
and the paired rescued / harmed comparison, each with the study's 95 % event-bootstrap interval. Every field and
how it is computed: docs/benchmark.md, section "The card's fields and intervals (`akhcfs_sumo.suite.card`)".
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.report.tables import stress_tables, truthy
from akhcfs_sumo.stats import Estimate, EventBootstrap, collision_runs, paired_metric_row, rescue_row
from akhcfs_sumo.suite.definition import STRESS_SITE
from akhcfs_sumo.sweep import load_tables

CARD_FORMAT = "akhcfs-card/1"
"""Format tag of ``card.json``."""
AV_MEANS = {"mean_abs_jerk": "mean |jerk| [m/s^3]", "mean_speed": "mean speed [m/s]",
            "mean_abs_thw_error": "time-headway error [s]", "ss_l2": "string stability (L2 ratio)"}
"""results.csv columns whose mean over the AVs a card holds, with their labels"""
AV_RATES = {"fuel_g_per_km": ("fuel_mg", "fuel [g/km]"), "co2_g_per_km": ("co2_mg", "CO2 [g/km]")}
"""per-km rates of a card: (results.csv column summed over the AVs, label), divided by the AVs' distance_m"""
AV_PERCENTILES = {"ttc_p5": ("mean_ttc", "TTC 5th pct (of AVs' mean TTC in 0-2.7 s) [s]"),
                  "min_gap_p5": ("min_gap", "min gap 5th pct [m]")}
"""5th percentiles over the AVs of a card: (results.csv column, label)"""
PERCENTILE = 5
"""the percentile of :data:`AV_PERCENTILES`"""
PAIRED_METRICS = ("mean_abs_jerk", "mean_speed", "mean_abs_thw_error", "ss_l2", "mean_ttc", "min_gap")
"""AV metrics compared pairwise with the reference"""


def estimate(e: Estimate) -> dict[str, float | None]:
    """``{"value", "lo", "hi"}`` with NaN as None."""
    return {k: (None if not math.isfinite(v) else float(v)) for k, v in (("value", e.value), ("lo", e.lo),
                                                                          ("hi", e.hi))}


def weighted_percentile(boot: EventBootstrap, df: pd.DataFrame, column: str, q: int = PERCENTILE) -> Estimate:
    """The inverted-CDF ``q``-th percentile of ``df[column]`` (finite values), and its event-bootstrap interval.

    Each value counts once in the estimate and, in a resample, as often as its event is drawn; the percentile is
    the smallest value whose cumulative count reaches ``q`` % of the total (integer arithmetic: exact).
    """
    v = pd.to_numeric(df[column], errors="coerce").to_numpy(float)
    ev = df["event_id"].astype(str).map(boot.index).to_numpy()
    ok = np.isfinite(v) & pd.notna(ev)
    v, ev = v[ok], ev[ok].astype(int)
    if v.size == 0:
        return Estimate(math.nan, math.nan, math.nan)
    order = np.argsort(v, kind="stable")
    vs = v[order]

    def pick(w: np.ndarray) -> np.ndarray:
        cum = np.cumsum(w, axis=-1)
        reach = cum * 100 >= q * cum[..., -1:]
        picked: np.ndarray = vs[np.argmax(reach, axis=-1)]
        return picked

    value = float(pick(np.ones(vs.size)))
    w = boot.weights[:, ev[order]]
    boot_v = pick(w)[w.sum(axis=1) > 0]
    lo, hi = np.percentile(boot_v, [2.5, 97.5]) if boot_v.size else (math.nan, math.nan)
    return Estimate(value, float(lo), float(hi))


def controller_metrics(boot: EventBootstrap, tables: dict[str, Any], controller: str,
                       suite_avoidable: dict[str, bool] | None) -> dict[str, Any]:
    """The card's numbers of one controller in one sweep folder (see the module docstring)."""
    runs, res, failed = tables["runs"], tables["results"], tables["failed"]
    cr = collision_runs(runs, controller)
    cr["one"] = 1
    out: dict[str, Any] = {"runs": len(cr),
                           "failed": int((failed["controller"] == controller).sum()) if len(failed) else 0}
    out["collisions"] = estimate(boot.count(boot.per_event(cr, "collision")))
    out["collision_rate"] = estimate(boot.mean(boot.per_event(cr, "collision"), boot.per_event(cr, "one")))
    if suite_avoidable is not None:
        g = runs[runs["controller"] == controller]
        st = stress_tables(res[res["controller"] == controller], g, [controller])["per_controller"].get(controller)
        flags = g["first_follower_avoidable"].map(truthy).astype(bool)
        av = pd.DataFrame({"event_id": g["event_id"].astype(str),
                           "hit": (g["collision"].astype(bool) & flags).astype(int), "one": flags.astype(int)})
        est = boot.count(boot.per_event(av, "hit"))
        assert st is None or st["collisions_avoidable"] == est.value, "avoidable collisions counted two ways"
        out["avoidable_runs"] = int(av["one"].sum())
        out["avoidable_collisions"] = estimate(est)
        per_event = av.assign(flag=flags.to_numpy()).groupby("event_id")["flag"].all()
        out["avoidability_disagreements"] = int(sum(bool(per_event[e]) != a for e, a in suite_avoidable.items()
                                                    if e in per_event.index))
    avs = res[(res["controller"] == controller) & (res["kind"] == "A")].copy()
    avs["event_id"] = avs["event_id"].astype(str)
    out["n_avs"] = len(avs)
    for key, (col, _) in AV_PERCENTILES.items():
        out[key] = estimate(weighted_percentile(boot, avs, col))
    for col in AV_MEANS:
        vals = avs[["event_id"]].assign(v=pd.to_numeric(avs[col], errors="coerce"), one=1.0)
        vals = vals[np.isfinite(vals["v"])]
        out[col] = estimate(boot.mean(boot.per_event(vals, "v"), boot.per_event(vals, "one")))
    for key, (col, _) in AV_RATES.items():
        vals = avs[["event_id"]].assign(v=pd.to_numeric(avs[col], errors="coerce"),
                                        d=pd.to_numeric(avs["distance_m"], errors="coerce"))
        vals = vals[np.isfinite(vals["v"]) & np.isfinite(vals["d"])]
        out[key] = estimate(boot.mean(boot.per_event(vals, "v"), boot.per_event(vals, "d")))
    return out


def paired_metrics(boot: EventBootstrap, tables: dict[str, Any], controller: str, reference: str) -> dict[str, Any]:
    """The entry against the reference in one sweep folder: collision pairs and AV metric differences."""
    r = rescue_row(boot, tables["runs"], controller, base=reference)
    out: dict[str, Any] = {"pairs": r["pairs"], "reference_collisions": r["td3_collisions"],
                           "entry_collisions": r["hybrid_collisions"], "both": r["both"]}
    for k in ("rescued", "harmed", "net"):
        out[k] = estimate(Estimate(r[k], r[f"{k}_lo"], r[f"{k}_hi"]))
    for m in PAIRED_METRICS:
        p = paired_metric_row(boot, tables["results"], m, controller, reference)
        out[m] = {"pairs": p["pairs"], **estimate(Estimate(p["diff"], p["diff_lo"], p["diff_hi"]))}
    return out


def sweep_card(folder: Path, site: str, controller: str, reference: str | None,
               suite: dict[str, Any]) -> dict[str, Any]:
    """One track and site of a card: the numbers of the entry (and reference) and the pairs, from ``folder``."""
    tables = load_tables(folder)
    man = tables["manifest"]
    boot = EventBootstrap([str(e) for e in man["event_ids"]])
    suite_av = ({r["id"]: bool(r["avoidable"]) for r in suite["stress"]["events"]} if site == STRESS_SITE
                else None)
    out: dict[str, Any] = {"folder": folder.name, "events": len(boot.event_ids), "scenarios": man["scenarios"],
                           "seeds": man["seeds"],
                           "sweep": {k: man.get("summary", {}).get(k) for k in ("n_tasks", "n_ok", "n_failed",
                                                                                  "n_resumed", "wall_s")},
                           "config_hash": man.get("config_hash", {}),
                           "entry": controller_metrics(boot, tables, controller, suite_av)}
    if reference is not None and reference != controller:
        out["reference"] = controller_metrics(boot, tables, reference, suite_av)
        out["paired"] = paired_metrics(boot, tables, controller, reference)
    return out


def build_card(entry_dir: Path, sweeps: list[dict[str, Any]], *, entry: dict[str, Any], suite: dict[str, Any],
               suite_file: dict[str, Any], partial: dict[str, Any], off_suite: list[str],
               provenance: dict[str, Any]) -> dict[str, Any]:
    """The whole card of an entry: the header and, per track and site, :func:`sweep_card` of its folder.

    Args:
        entry_dir: the entry's folder (holding one sweep folder per track and site).
        sweeps: per sweep ``{"track", "site", "folder"}`` (as :func:`akhcfs_sumo.suite.runner.run_benchmark` returns).
        entry: name, controller, reference, policy, plugins, configuration digests.
        suite: the suite as loaded.
        suite_file: the suite file's name and digest.
        partial: what subset ran (empty: the whole of the chosen tracks); ``partial`` is set when non-empty.
        off_suite: why the installation does not match the suite (empty: it does).
        provenance: code version, versions, machine, start, finish, wall time of this invocation, the runs in
            all and how many of them were reused from an earlier one (not in that wall time).
    """
    tracks: dict[str, dict[str, Any]] = {}
    for s in sweeps:
        tracks.setdefault(s["track"], {})[s["site"]] = sweep_card(entry_dir / s["folder"], s["site"],
                                                                 entry["controller"], entry.get("reference"), suite)
    complete = all(site[side]["failed"] == 0 for t in tracks.values() for site in t.values()
                   for side in ("entry", "reference") if side in site)
    return {"format": CARD_FORMAT, "suite": suite["suite"], **suite_file, "entry": entry,
            "partial": bool(partial), "subset": partial, "off_suite": bool(off_suite), "mismatches": off_suite,
            "complete": complete, **provenance, "tracks": tracks}
