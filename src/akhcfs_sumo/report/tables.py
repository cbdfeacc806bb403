"""The report's tables, computed from a sweep's ``results.csv`` and ``runs.csv`` (no drawing, no text).

Only recorded (NGSIM) events enter the paper's tables; stress events are reported apart (:func:`split_sets`).
Quartiles are numpy's default (linear interpolation between order statistics).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.metrics import START_WINDOW, start_steps
from akhcfs_sumo.report.paper import JERK_COMFORT, METRICS


def five_numbers(values: Any) -> list[float]:
    """Minimum, Q1, median, Q3, maximum (numpy's linear quantiles) of the finite values; NaNs if none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return [math.nan] * 5
    return [float(np.min(v)), float(np.quantile(v, 0.25)), float(np.median(v)), float(np.quantile(v, 0.75)),
            float(np.max(v))]


def split_sets(res: pd.DataFrame, runs: pd.DataFrame) -> dict[str, pd.DataFrame]:
    """Recorded-event rows/runs (the paper's set) and stress rows/runs."""
    stress_r = res["event_id"].astype(str).str.startswith("stress:")
    stress_u = runs["event_id"].astype(str).str.startswith("stress:")
    return {"res": res[~stress_r], "runs": runs[~stress_u], "res_stress": res[stress_r], "runs_stress": runs[stress_u]}


def collision_tables(runs: pd.DataFrame, controllers: Sequence[str], scenarios: Sequence[str]) -> dict[str, Any]:
    """Table 3 and its breakdowns: collisions per controller, per follower position, per scenario."""
    total = {c: int(runs.loc[runs["controller"] == c, "collision"].astype(bool).sum()) for c in controllers}
    n_runs = {c: int((runs["controller"] == c).sum()) for c in controllers}
    col = runs[runs["collision"].astype(bool)]
    positions = sorted({int(p) for p in col["collision_follower"].dropna()}) if len(col) else []
    by_pos = {c: {p: int(((col["controller"] == c) & (col["collision_follower"] == p)).sum()) for p in positions}
              for c in controllers}
    by_sc = {c: {s: int(((col["controller"] == c) & (col["scenario"] == s)).sum()) for s in scenarios}
             for c in controllers}
    return {"total": total, "runs": n_runs, "positions": positions, "by_position": by_pos, "by_scenario": by_sc}


def stats_tables(res: pd.DataFrame, controllers: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Tables 4-6: five-number summaries per controller over AVs and over all followers, with counts."""
    out: dict[str, dict[str, Any]] = {}
    for m in METRICS:
        t: dict[str, Any] = {"av": {}, "all": {}, "n_av": {}, "n_av_total": {}, "n_all": {}, "n_all_total": {}}
        for c in controllers:
            g = res[res["controller"] == c]
            av = g[g["kind"] == "A"][m].astype(float)
            al = g[m].astype(float)
            t["av"][c] = five_numbers(av)
            t["all"][c] = five_numbers(al)
            t["n_av"][c], t["n_av_total"][c] = int(av.notna().sum()), len(av)
            t["n_all"][c], t["n_all_total"][c] = int(al.notna().sum()), len(al)
        out[m] = t
    return out


def headway_tables(res: pd.DataFrame, controllers: Sequence[str]) -> dict[str, Any]:
    """Per controller, five numbers of the AVs' mean |time headway - t_hw| [s] (``mean_abs_thw_error``) and counts.

    Beyond the paper (which reports no headway error); an AV that never drove faster than 1 m/s has none.
    """
    out: dict[str, Any] = {"av": {}, "n_av": {}, "n_av_total": {}}
    for c in controllers:
        g = res[(res["controller"] == c) & (res["kind"] == "A")]
        v = g["mean_abs_thw_error"].astype(float) if "mean_abs_thw_error" in g else pd.Series(dtype=float)
        out["av"][c] = five_numbers(v)
        out["n_av"][c], out["n_av_total"][c] = int(v.notna().sum()), len(g)
    return out


def jerk_counts(res: pd.DataFrame, controllers: Sequence[str]) -> dict[str, dict[str, int]]:
    """Per controller: AVs whose mean |jerk| exceeds 2 m/s^3, and AVs whose largest |jerk| does (any step)."""
    out = {}
    for c in controllers:
        av = res[(res["controller"] == c) & (res["kind"] == "A")]
        out[c] = {"mean_above": int((av["mean_abs_jerk"] > JERK_COMFORT).sum()),
                  "max_above": int((av["max_abs_jerk"] > JERK_COMFORT).sum()), "n": len(av)}
    return out


def string_stability_tables(res: pd.DataFrame, runs: pd.DataFrame, controllers: Sequence[str],
                            scenarios: Sequence[str]) -> dict[str, Any]:
    """Per controller and follower position (and kind), and per controller and scenario: median ratios, share > 1."""
    pos = sorted(int(p) for p in res["follower"].unique()) if len(res) else []
    by_pos: dict[str, dict[int, dict[str, float]]] = {}
    for c in controllers:
        by_pos[c] = {}
        for p in pos:
            g = res[(res["controller"] == c) & (res["follower"] == p)]
            r = g["ss_l2"].astype(float).dropna()
            q = g["ss_inf"].astype(float).dropna()
            by_pos[c][p] = {"median_l2": float(np.median(r)) if len(r) else math.nan,
                            "share_l2_above_1": float((r > 1.0).mean()) if len(r) else math.nan,
                            "median_inf": float(np.median(q)) if len(q) else math.nan, "n": len(r)}
    by_kind: dict[str, dict[str, dict[str, float]]] = {}
    for c in controllers:
        by_kind[c] = {}
        for k in ("A", "H"):
            r = res[(res["controller"] == c) & (res["kind"] == k)]["ss_l2"].astype(float).dropna()
            by_kind[c][k] = {"median_l2": float(np.median(r)) if len(r) else math.nan,
                             "share_l2_above_1": float((r > 1.0).mean()) if len(r) else math.nan, "n": len(r)}
    by_sc: dict[str, dict[str, float]] = {}
    for c in controllers:
        by_sc[c] = {}
        for s in scenarios:
            r = runs[(runs["controller"] == c) & (runs["scenario"] == s)]["ss_l2_platoon"].astype(float).dropna()
            by_sc[c][s] = float(np.median(r)) if len(r) else math.nan
    return {"positions": pos, "by_position": by_pos, "by_kind": by_kind, "by_scenario": by_sc}


def energy_tables(res: pd.DataFrame, controllers: Sequence[str], scenarios: Sequence[str]) -> dict[str, Any]:
    """Fuel and CO2 per vehicle-km (sum of mg over sum of m = g/km): AVs, humans, all followers, per scenario."""
    out: dict[str, Any] = {"overall": {}, "by_scenario": {}}

    def rate(g: pd.DataFrame) -> tuple[float, float, float]:
        d = g["distance_m"].astype(float).sum()
        if not d > 0:
            return math.nan, math.nan, 0.0
        return float(g["fuel_mg"].astype(float).sum() / d), float(g["co2_mg"].astype(float).sum() / d), d / 1000.0

    for c in controllers:
        g = res[res["controller"] == c]
        out["overall"][c] = {k: rate(sub) for k, sub in (("A", g[g["kind"] == "A"]), ("H", g[g["kind"] == "H"]),
                                                          ("all", g))}
        out["by_scenario"][c] = {s: rate(g[g["scenario"] == s]) for s in scenarios}
    return out


def stress_tables(res_s: pd.DataFrame, runs_s: pd.DataFrame, controllers: Sequence[str]) -> dict[str, Any]:
    """Stress runs: collisions on avoidable vs unavoidable events, per controller; per event; colliding vehicles.

    A run's event is avoidable or not under that run's own configuration (``first_follower_avoidable``: it depends
    on ``av.a_bound`` and the lag), so controllers with different bounds may classify an event differently.
    """
    out: dict[str, Any] = {"per_controller": {}, "per_event": {}, "events": [], "event_avoidable": {}}
    if not len(runs_s):
        return out
    out["events"] = sorted(runs_s["event_id"].unique())
    for c in controllers:
        g = runs_s[runs_s["controller"] == c]
        av = g["first_follower_avoidable"].map(truthy).astype(bool)
        col = g["collision"].astype(bool)
        vehicle_av = []
        for _, r in g[col].iterrows():
            m = res_s[(res_s["controller"] == c) & (res_s["scenario"] == r["scenario"]) &
                      (res_s["event_id"] == r["event_id"]) & (res_s["seed"] == r["seed"]) &
                      (res_s["follower"] == r["collision_follower"])]
            vehicle_av.append(truthy(m["avoidable_full_brake"].iloc[0]) if len(m) else False)
        out["per_controller"][c] = {
            "runs_avoidable": int(av.sum()), "collisions_avoidable": int((col & av).sum()),
            "runs_unavoidable": int((~av).sum()), "collisions_unavoidable": int((col & ~av).sum()),
            "colliding_vehicle_could_avoid": int(sum(vehicle_av)),
            "colliding_vehicle_could_not": int(len(vehicle_av) - sum(vehicle_av)),
        }
        out["per_event"][c] = {e: (int(((g["event_id"] == e) & col).sum()), int((g["event_id"] == e).sum()))
                               for e in out["events"]}
        out["event_avoidable"][c] = {e: bool(av[g["event_id"] == e].all()) if (g["event_id"] == e).any() else None
                                     for e in out["events"]}
    out["hybrid_worse"] = [hybrid_worse_runs(runs_s, controllers, h) for h in HYBRIDS_CHECKED if h in controllers]
    return out


HYBRIDS_CHECKED = ("akhcfs", "akhcfs_sf")
"""the controllers whose collisions on avoidable stress events are checked against TD3's and CACC's alone"""


def hybrid_worse_runs(runs_s: pd.DataFrame, controllers: Sequence[str], hybrid: str = "akhcfs",
                      bases: Sequence[str] = ("td3", "cacc")) -> dict[str, Any]:
    """Runs on avoidable stress events where ``hybrid`` collides and a base controller alone does not.

    Runs are paired on (event, scenario, seed); an event counts as avoidable when it is so in the hybrid's own
    configuration. Returns ``{"checked": bool, "pairs": n, "rows": [...]}`` (``checked`` False when the hybrid or
    no base ran), each row the event, scenario, seed, the hybrid's collision step and follower, and which bases
    did not collide.
    """
    present = set(runs_s["controller"]) if len(runs_s) else set()
    use = [b for b in bases if b in controllers and b in present]
    if hybrid not in controllers or hybrid not in present or not use:
        return {"checked": False, "hybrid": hybrid, "bases": use, "pairs": 0, "rows": []}
    keys = ["event_id", "scenario", "seed"]
    h = runs_s[runs_s["controller"] == hybrid]
    h = h[h["first_follower_avoidable"].map(truthy).astype(bool)]
    merged = h[[*keys, "collision", "collision_step", "collision_follower"]].copy()
    for b in use:
        g = runs_s[runs_s["controller"] == b][[*keys, "collision"]].rename(columns={"collision": f"col_{b}"})
        merged = merged.merge(g, on=keys, how="inner")
    rows = []
    for _, r in merged.sort_values(keys).iterrows():
        if not truthy(r["collision"]):
            continue
        safe = [b for b in use if not truthy(r[f"col_{b}"])]
        if safe:
            follower = r["collision_follower"]
            rows.append({"event_id": r["event_id"], "scenario": r["scenario"], "seed": int(r["seed"]),
                         "collision_step": int(r["collision_step"]),
                         "collision_follower": int(follower) if pd.notna(follower) else None,
                         "no_collision": safe})
    return {"checked": True, "hybrid": hybrid, "bases": use, "pairs": len(merged), "rows": rows}


def truthy(v: Any) -> bool:
    """CSV booleans ('True', True, 1.0) -> bool; NaN/None -> False."""
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    if v is None:
        return False
    try:
        return bool(v) and not (isinstance(v, float) and math.isnan(v))
    except (TypeError, ValueError):
        return False


def choose_case1(runs: pd.DataFrame, cases: pd.DataFrame, controllers: Sequence[str]) -> dict[str, Any]:
    """Fig. 12's case: a collision of HCFS (else of the first controller with one) beside AK-HCFS (else another).

    Among the colliding controller's collisions on recorded events, the first (by scenario, event, seed) whose
    companion run did not collide in the window, else the first with a companion, else the first collision.
    """
    col = runs[runs["collision"].astype(bool)].sort_values(["scenario", "event_id", "seed"])
    if not len(col):
        return {"status": "none"}
    order = (["hcfs"] if "hcfs" in controllers else []) + [c for c in controllers if c != "hcfs"]
    who = next(c for c in order if (col["controller"] == c).any())
    mine = col[col["controller"] == who]
    others = [c for c in ["akhcfs", *controllers] if c != who and c in controllers]
    partner = others[0] if others else None
    best = None
    for _, r in mine.iterrows():
        if not (len(cases) and partner):
            break
        comp = cases[(cases["of"] == r["key"]) & (cases["controller"] == partner)]
        if len(comp):
            cand = (r, comp.iloc[0])
            if not truthy(comp.iloc[0]["collision"]) or int(comp.iloc[0]["collision_step"]) > int(r["collision_step"]):
                best = cand
                break
            best = best or cand
    if best is None:
        return {"status": "no_companion", "controller": who, "partner": partner, "run": mine.iloc[0].to_dict()}
    return {"status": "ok", "controller": who, "partner": partner, "run": best[0].to_dict(),
            "companion": best[1].to_dict()}


def sim_settings(manifest: dict[str, Any]) -> dict[str, Any]:
    """The ``sim`` section the sweep's controllers ran with: one dict of every setting the controllers share."""
    sims = [c.get("sim", {}) for c in (manifest.get("configs") or {}).values() if isinstance(c, dict)]
    if not sims:
        return {}
    return {k: v for k, v in sims[0].items() if all(s.get(k) == v for s in sims[1:])}


def transient_tables(res: pd.DataFrame, runs: pd.DataFrame, controllers: Sequence[str],
                     sim: dict[str, Any], onsets: dict[str, int] | None = None) -> dict[str, Any]:
    """The start-up transient's share per controller (R33): what falls in the first ``START_WINDOW`` seconds.

    Per controller: the collisions at a step k < ``start_steps(dt)`` among all its collisions; over its AVs and
    over its human drivers, the share of sum |jerk| and of TTC-window steps in the window, beside the share of
    the transitions that lie in the window (what a uniform spread would give). ``covered`` counts the follower
    rows that carry the window's columns (records written before the columns existed lack them). ``sim`` is the
    sweep's :func:`sim_settings` (its step length; its initial condition, ``paper`` where not recorded).
    ``onsets`` (stress events: event id -> the manoeuvre's onset step) counts the events whose manoeuvre starts
    inside the window (``manoeuvre_in_window`` of ``events``), where the window holds more than the start.
    """
    n_w = start_steps(float(sim.get("dt", 0.1)))
    out: dict[str, Any] = {"window_s": START_WINDOW, "window_steps": n_w, "controllers": {},
                           "initial_condition": sim.get("initial_condition", "paper"),
                           "events": len(onsets) if onsets is not None else None,
                           "manoeuvre_in_window": sum(v < n_w for v in onsets.values()) if onsets is not None else None}
    have = {"sum_abs_jerk", "sum_abs_jerk_start", "n_ttc_steps_start"} <= set(res.columns)
    for c in controllers:
        ru = runs[runs["controller"] == c]
        hit = ru[ru["collision"].astype(bool)]
        early = int((hit["collision_step"].astype(int) < n_w).sum()) if len(hit) else 0
        row: dict[str, Any] = {"collisions": len(hit), "collisions_start": early, "runs": len(ru)}
        g = res[res["controller"] == c]
        for kind in ("A", "H"):
            gk = g[g["kind"] == kind]
            ok = gk.dropna(subset=["sum_abs_jerk", "sum_abs_jerk_start", "n_ttc_steps_start"]) if have else gk.iloc[:0]
            steps = ok["steps"].astype(float)
            jerk_all = float(ok["sum_abs_jerk"].sum()) if have else 0.0
            ttc_all = float(ok["n_ttc_steps"].sum()) if have else 0.0
            row[kind] = {
                "vehicles": len(gk), "covered": len(ok),
                "jerk_share": float(ok["sum_abs_jerk_start"].sum()) / jerk_all if jerk_all > 0 else math.nan,
                "ttc_share": float(ok["n_ttc_steps_start"].sum()) / ttc_all if ttc_all > 0 else math.nan,
                "ttc_steps": int(ttc_all),
                "time_share": float(np.minimum(steps, n_w).sum() / steps.sum()) if steps.sum() > 0 else math.nan,
            }
        out["controllers"][c] = row
    return out
