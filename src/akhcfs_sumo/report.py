"""``akhcfs report``: the paper's Section 4.3 from an evaluation sweep, as Markdown + PNG figures.

Reads a sweep folder (``akhcfs evaluate``: ``results.csv``, ``runs.csv``, ``sweep.json``, the run records) and
writes ``report.md`` and ``figures/*.png`` (by default into the same ``experiments/results/<name>/``):

* Table 3 (collisions per controller, by follower position and by scenario), Tables 4-6 (minimum, Q1, median,
  Q3, maximum of the per-vehicle mean TTC within 0-2.7 s, mean |jerk| and mean speed over the AVs, and over every
  follower), each beside the paper's numbers, and the count of vehicles with |jerk| above 2 m/s^3;
* Figures 3-11 as the paper's captions describe them, Figure 12 (a collision of HCFS beside AK-HCFS at the same
  steps), Figure 13 (the last follower's speed in every scenario for the Case-2 event);
* beyond the paper: string stability, energy (SUMO's fuel and CO2 per vehicle-km), the stress events
  (collisions on avoidable and on unavoidable events apart);
* a "differences from the paper" section generated from the numbers, and the provenance.

Only recorded (NGSIM) events enter the paper's tables and figures; stress events are reported apart. Quartiles
are numpy's default (linear interpolation between order statistics).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from akhcfs_sumo.errors import UserError

if TYPE_CHECKING:
    import pandas as pd

PAPER_COLLISIONS = {"td3": 58, "hcfs": 1, "akhcfs": 0}
"""Table 3 of the paper (456 test events x 15 scenarios)."""

PAPER_STATS: dict[str, dict[str, list[float]]] = {
    "mean_ttc": {"td3": [0.0, 0.0, 0.9148, 2.2981, 2.6999], "hcfs": [1.0250, 1.9145, 2.2639, 2.5075, 2.6999],
                 "akhcfs": [0.8921, 1.8500, 2.2122, 2.4889, 2.6999]},
    "mean_abs_jerk": {"td3": [0.1294, 0.3027, 0.3947, 0.5405, 0.8972], "hcfs": [0.1295, 0.3052, 0.3947, 0.5363, 0.8827],
                      "akhcfs": [0.1296, 0.3079, 0.4134, 0.5928, 1.0201]},
    "mean_speed": {"td3": [4.8851, 8.5053, 10.6468, 12.2359, 15.8922],
                   "hcfs": [4.8851, 8.5085, 10.6503, 12.2324, 15.8922],
                   "akhcfs": [4.8855, 8.5273, 10.6676, 12.2495, 15.8922]},
}
"""Tables 4 (mean TTC in 0-2.7 s), 5 (mean |jerk|) and 6 (mean speed): min, Q1, median, Q3, max."""

STAT_NAMES = ["minimum", "Q1", "median", "Q3", "maximum"]
"""Row names of Tables 4-6."""

DISPLAY = {"td3": "TD3", "hcfs": "HCFS", "akhcfs": "AK-HCFS", "cacc": "CACC"}
"""How controllers are named in the report (the paper's tables call AK-HCFS "K-HCFS")."""

COLORS = {"leader": "#e6b800", "td3": "tab:blue", "hcfs": "tab:green", "akhcfs": "tab:red", "cacc": "tab:purple"}
"""Fig. 13's colours: leader yellow, TD3 blue, HCFS green, AK-HCFS red (others: matplotlib's cycle)."""

TTC_MAX = 2.7
"""Upper end of the TTC range of Table 4 [s]."""

JERK_COMFORT = 2.0
"""Comfort limit on |jerk| quoted by the paper [m/s^3]."""

METRICS = {"mean_ttc": ("mean TTC within 0-2.7 s", "s", 4), "mean_abs_jerk": ("mean |jerk|", "m/s^3", 5),
           "mean_speed": ("mean speed", "m/s", 6)}
"""Per-vehicle quantity -> (title, unit, paper table number)."""


def name_of(controller: str) -> str:
    """Display name of a controller."""
    return DISPLAY.get(controller, controller)


def five_numbers(values: Any) -> list[float]:
    """Minimum, Q1, median, Q3, maximum (numpy's linear quantiles) of the finite values; NaNs if none."""
    import numpy as np

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return [math.nan] * 5
    return [float(np.min(v)), float(np.quantile(v, 0.25)), float(np.median(v)), float(np.quantile(v, 0.75)),
            float(np.max(v))]


def _f(v: Any, nd: int = 4) -> str:
    """Format a number for a table (``-`` for missing)."""
    if v is None:
        return "-"
    if isinstance(v, (bool,)):
        return "yes" if v else "no"
    if isinstance(v, (int,)) and not isinstance(v, bool):
        return str(v)
    try:
        x = float(v)
    except (TypeError, ValueError):
        return str(v)
    if math.isnan(x):
        return "-"
    if float(x).is_integer() and abs(x) < 1e12 and nd == 0:
        return str(int(x))
    return f"{x:.{nd}f}"


def md_table(header: Sequence[str], rows: Sequence[Sequence[Any]], nd: int = 4) -> str:
    """A Markdown table; numbers with ``nd`` decimals (integers as they are)."""
    out = ["| " + " | ".join(str(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in rows:
        out.append("| " + " | ".join(v if isinstance(v, str) else _f(v, nd) for v in r) + " |")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------------------------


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
    import numpy as np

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
        av = g["first_follower_avoidable"].map(_truthy).astype(bool)
        col = g["collision"].astype(bool)
        vehicle_av = []
        for _, r in g[col].iterrows():
            m = res_s[(res_s["controller"] == c) & (res_s["scenario"] == r["scenario"]) &
                      (res_s["event_id"] == r["event_id"]) & (res_s["seed"] == r["seed"]) &
                      (res_s["follower"] == r["collision_follower"])]
            vehicle_av.append(_truthy(m["avoidable_full_brake"].iloc[0]) if len(m) else False)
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
    return out


def _verdict(stress: dict[str, Any], event_id: str, controllers: Sequence[str]) -> str:
    """'yes' / 'no' when every controller's configuration agrees, else the verdict per controller."""
    v = {c: stress["event_avoidable"].get(c, {}).get(event_id) for c in controllers}
    vals = {x for x in v.values() if x is not None}
    if len(vals) == 1:
        return "yes" if vals.pop() else "no"
    return ", ".join(f"{name_of(c)}: {'yes' if x else 'no'}" for c, x in v.items() if x is not None)


def _truthy(v: Any) -> bool:
    """CSV booleans ('True', True, 1.0) -> bool; NaN/None -> False."""
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    if v is None:
        return False
    try:
        return bool(v) and not (isinstance(v, float) and math.isnan(v))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------------------------


def _plt() -> Any:
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _color(c: str, i: int) -> str:
    """Matplotlib colour of controller ``c`` (the ``i``-th of the report)."""
    return COLORS.get(c, f"C{(i + 4) % 10}")


def _color_name(c: str) -> str:
    """Caption name of a controller's colour."""
    return {"td3": "blue", "hcfs": "green", "akhcfs": "red", "cacc": "purple"}.get(c, "other colours:")


def _grouped_bars(ax: Any, labels: Sequence[str], series: dict[str, Sequence[float]],
                  controllers: Sequence[str]) -> None:
    """Bars of each controller side by side per label."""
    import numpy as np

    n = max(len(controllers), 1)
    x = np.arange(len(labels))
    w = 0.8 / n
    for i, c in enumerate(controllers):
        ax.bar(x - 0.4 + w * (i + 0.5), series[c], width=w, label=name_of(c), color=_color(c, i))
    ax.set_xticks(x)
    ax.set_xticklabels(labels, rotation=45, ha="right", fontsize=8)
    ax.legend(fontsize=8)


def speed_bins(values: Any, width: float = 1.0) -> Any:
    """1 m/s bins (floor) of leader mean speeds."""
    import numpy as np

    return np.floor(np.asarray(values, dtype=float) / width) * width


def figure_hist(res: pd.DataFrame, controllers: Sequence[str], metric: str, edges: Sequence[float], path: Path,
                xlabel: str, overflow: bool = False) -> dict[str, list[int]]:
    """Figs. 3, 6, 9: per-vehicle values of the AVs counted in intervals (grouped bars per controller)."""
    import numpy as np

    plt = _plt()
    labels = [f"{edges[i]:g}-{edges[i + 1]:g}" for i in range(len(edges) - 1)]
    if overflow:
        labels.append(f">={edges[-1]:g}")
    series: dict[str, list[int]] = {}
    for c in controllers:
        v = res[(res["controller"] == c) & (res["kind"] == "A")][metric].astype(float).dropna().to_numpy()
        counts, _ = np.histogram(v, bins=np.asarray(edges, dtype=float))
        series[c] = counts.tolist() + ([int((v >= edges[-1]).sum())] if overflow else [])
    fig, ax = plt.subplots(figsize=(9, 4))
    _grouped_bars(ax, labels, series, controllers)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("number of following vehicles (AVs)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return series


def figure_box(res: pd.DataFrame, controllers: Sequence[str], metric: str, path: Path, ylabel: str) -> None:
    """Figs. 4, 7, 10: box plots of the per-vehicle values of the AVs per controller (whiskers at min/max)."""
    plt = _plt()
    data = [res[(res["controller"] == c) & (res["kind"] == "A")][metric].astype(float).dropna().to_numpy()
            for c in controllers]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot([d if len(d) else [math.nan] for d in data], whis=(0, 100))
    ax.set_xticks(range(1, len(controllers) + 1))
    ax.set_xticklabels([name_of(c) for c in controllers])
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def figure_by_leader_speed(res: pd.DataFrame, controllers: Sequence[str], metric: str, path: Path, ylabel: str,
                           how: str) -> dict[str, dict[float, float]]:
    """Figs. 5, 8, 11: per 1 m/s bin of the leader's mean speed, a count or a mean over the AVs.

    ``how="count"``: the number of AVs with a value (for the mean TTC: with a mean TTC in range); ``how="mean"``:
    the mean of the AVs' per-vehicle values.
    """
    plt = _plt()
    av = res[res["kind"] == "A"].copy()
    av["bin"] = speed_bins(av["leader_mean_speed"])
    found = sorted(av["bin"].dropna().unique())
    bins = [float(b) for b in range(int(found[0]), int(found[-1]) + 1)] if found else []
    labels = [f"{b:g}-{b + 1:g}" for b in bins]
    series: dict[str, list[float]] = {}
    table: dict[str, dict[float, float]] = {}
    for c in controllers:
        g = av[av["controller"] == c]
        vals = []
        for b in bins:
            x = g[g["bin"] == b][metric].astype(float)
            vals.append(float(x.notna().sum()) if how == "count" else (float(x.mean()) if x.notna().any()
                                                                        else math.nan))
        series[c] = vals
        table[c] = dict(zip(bins, vals, strict=True))
    fig, ax = plt.subplots(figsize=(9, 4))
    if how == "count":
        _grouped_bars(ax, labels, series, controllers)
    else:
        for i, c in enumerate(controllers):
            ax.plot(range(len(bins)), series[c], marker="o", label=name_of(c), color=_color(c, i))
        ax.set_xticks(range(len(bins)))
        ax.set_xticklabels(labels, rotation=45, ha="right", fontsize=8)
        ax.legend(fontsize=8)
    ax.set_xlabel("mean speed of the leading vehicle [m/s]")
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return table


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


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
        comp = cases[(cases["of"] == r["key"]) & (cases["controller"] == partner)] if len(cases) and partner else []
        if len(comp):
            cand = (r, comp.iloc[0])
            if not _truthy(comp.iloc[0]["collision"]) or int(comp.iloc[0]["collision_step"]) > int(r["collision_step"]):
                best = cand
                break
            best = best or cand
    if best is None:
        return {"status": "no_companion", "controller": who, "partner": partner, "run": mine.iloc[0].to_dict()}
    return {"status": "ok", "controller": who, "partner": partner, "run": best[0].to_dict(),
            "companion": best[1].to_dict()}


def figure_case1(sweep_dir: Path, case: dict[str, Any], path: Path) -> dict[str, Any] | None:
    """Fig. 12: gap, speeds and accelerations of the colliding pair, beside the partner at the same steps."""
    import numpy as np

    rec = _read_json(sweep_dir / "runs" / f"{case['run']['key']}.json")
    if rec is None or not rec.get("collision_window"):
        return None
    w = rec["collision_window"]
    comp = _read_json(sweep_dir / "cases" / f"{case['companion']['key']}.json") if case.get("companion") else None
    cw = comp["window"] if comp else None
    plt = _plt()
    cols = [(name_of(case["controller"]), w)] + ([(name_of(case["partner"]), cw)] if cw else [])
    fig, axes = plt.subplots(3, len(cols), figsize=(6 * len(cols), 8), squeeze=False, sharex=True)
    detail: dict[str, Any] = {}
    for j, (title, win) in enumerate(cols):
        veh = {v["index"]: v for v in win["vehicles"]}
        ego_i = max(veh)
        ego, front = veh[ego_i], veh.get(ego_i - 1)
        if not ego["v"]:  # the partner's run ended (collided) before the window
            axes[0, j].set_title(f"{title}: its run ended before timestep {win['start']}", fontsize=9)
            continue
        steps = np.arange(win["start"], win["start"] + len(ego["v"]))
        axes[0, j].plot(steps, ego["gap"], color="tab:blue", label=f"gap of follower {ego_i} ({ego['kind']})")
        axes[0, j].axhline(0.0, color="k", lw=0.6)
        for row, q, unit in ((1, "v", "speed [m/s]"), (2, "a", "acceleration [m/s^2]")):
            axes[row, j].plot(steps, ego[q], color="tab:blue", label=f"ego: follower {ego_i} ({ego['kind']})")
            if front is not None:
                axes[row, j].plot(steps, front[q], "--", color="purple",
                                  label=f"front: {'head' if ego_i - 1 == 0 else 'follower ' + str(ego_i - 1)}")
            axes[row, j].set_ylabel(unit)
        axes[0, j].set_ylabel("clear distance [m]")
        axes[0, j].set_title(f"{title}: {case['run']['scenario']}, {case['run']['event_id']}", fontsize=9)
        axes[2, j].set_xlabel("timestep")
        for r in range(3):
            axes[r, j].axvline(w["collision_step"], color="r", lw=0.6, ls=":")
            axes[r, j].legend(fontsize=7)
        k = len(ego["v"]) - 2 if len(ego["v"]) >= 2 else 0
        detail[title] = {"step": int(steps[k]) if len(steps) else None, "gap": ego["gap"][k] if ego["gap"] else None,
                         "v_front": front["v"][k] if front else None, "v_ego": ego["v"][k], "a_ego": ego["a"][k]}
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    detail["last_avoidable_step"] = w.get("last_avoidable_step")
    detail["collision_step"] = w["collision_step"]
    detail["follower"] = w["follower"]
    return detail


def figure_case2(sweep_dir: Path, runs: pd.DataFrame, event_id: str, controllers: Sequence[str],
                 scenarios: Sequence[str], path: Path) -> int:
    """Fig. 13: (a) the leader's speed; (b)-(p) the last follower's speed in every scenario, per controller."""
    import numpy as np

    plt = _plt()
    g = runs[runs["event_id"] == event_id]
    n = len(scenarios) + 1
    ncol = 4
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4 * ncol, 2.6 * nrow), squeeze=False, sharex=True)
    letters = "abcdefghijklmnopqrstuvwxyz"
    drawn = 0
    head_done = False
    for si, sc in enumerate(scenarios):
        ax = axes.flat[si + 1]
        for ci, c in enumerate(controllers):
            r = g[(g["controller"] == c) & (g["scenario"] == sc)]
            if not len(r):
                continue
            rec = _read_json(sweep_dir / "runs" / f"{r.iloc[0]['key']}.json")
            tr = (rec or {}).get("traces")
            if not tr:
                continue
            t = np.arange(len(tr["v_last"])) * tr["dt"]
            if not head_done:
                axes.flat[0].plot(np.arange(len(tr["v_head"])) * tr["dt"], tr["v_head"], color=COLORS["leader"])
                head_done = True
            ax.plot(t, tr["v_head"], color=COLORS["leader"], lw=0.8)
            ax.plot(t, tr["v_last"], color=_color(c, ci), lw=1.0, label=name_of(c))
            drawn += 1
        ax.set_title(f"({letters[si + 1]}) ({', '.join(sc)})", fontsize=9)
    axes.flat[0].set_title(f"(a) leading vehicle, {event_id}", fontsize=9)
    for ax in axes.flat[n:]:
        ax.axis("off")
    handles, labels = [], []
    for ax in axes.flat[1:n]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    if handles:
        axes.flat[0].legend(handles, labels, fontsize=8, loc="best")
    for ax in axes.flat[:n]:
        ax.set_ylabel("speed [m/s]", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return drawn


def figure_string_stability(res: pd.DataFrame, controllers: Sequence[str], path: Path) -> None:
    """Box plots of the per-follower speed-disturbance ratio ||d_i|| / ||d_{i-1}|| by position, per controller."""
    plt = _plt()
    pos = sorted(int(p) for p in res["follower"].unique()) if len(res) else []
    fig, axes = plt.subplots(1, max(len(controllers), 1), figsize=(3.5 * max(len(controllers), 1), 3.5),
                             squeeze=False, sharey=True)
    for j, c in enumerate(controllers):
        g = res[res["controller"] == c]
        data = [g[g["follower"] == p]["ss_l2"].astype(float).dropna().to_numpy() for p in pos]
        axes[0, j].boxplot([d if len(d) else [math.nan] for d in data], showfliers=False)
        axes[0, j].axhline(1.0, color="r", lw=0.6)
        axes[0, j].set_xticks(range(1, len(pos) + 1))
        axes[0, j].set_xticklabels([str(p) for p in pos])
        axes[0, j].set_title(name_of(c), fontsize=9)
        axes[0, j].set_xlabel("follower position")
    axes[0, 0].set_ylabel("||v_i - mean|| / ||v_{i-1} - mean||")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# --------------------------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------------------------


def _paper_beside(metric: str, stats: dict[str, Any], controllers: Sequence[str], key: str = "av") -> str:
    """A Table 4-6 with our five numbers and the paper's side by side."""
    header = ["statistic"]
    for c in controllers:
        header.append(f"{name_of(c)} (here)")
        if c in PAPER_STATS[metric]:
            header.append(f"{'K-HCFS' if c == 'akhcfs' else name_of(c)} (paper)")
    rows = []
    for i, s in enumerate(STAT_NAMES):
        r: list[Any] = [s]
        for c in controllers:
            r.append(stats[metric][key][c][i])
            if c in PAPER_STATS[metric]:
                r.append(PAPER_STATS[metric][c][i])
        rows.append(r)
    n_key = "n_av" if key == "av" else "n_all"
    r = ["vehicles"]
    for c in controllers:
        r.append(f"{stats[metric][n_key][c]} of {stats[metric][n_key + '_total'][c]}")
        if c in PAPER_STATS[metric]:
            r.append("-")
    rows.append(r)
    return md_table(header, rows)


def differences(ctl: Sequence[str], col: dict[str, Any], stats: dict[str, Any], jerk: dict[str, Any],
                ttc_hist: dict[str, list[int]], n_events: int) -> list[str]:
    """The "differences from the paper" bullets, generated from the numbers (nothing is tuned to the paper)."""
    out: list[str] = []
    paper_ctl = [c for c in ("td3", "hcfs", "akhcfs") if c in ctl]
    if paper_ctl:
        here = ", ".join(f"{name_of(c)} {col['total'][c]} (paper {PAPER_COLLISIONS[c]})" for c in paper_ctl)
        out.append(f"**Collisions** (Table 3): {here}, on {n_events} recorded test events x "
                   f"{len(col['by_scenario'][paper_ctl[0]])} scenarios here against 456 x 15 in the paper.")
        order_paper = sorted(paper_ctl, key=lambda c: -PAPER_COLLISIONS[c])
        vals = [col["total"][c] for c in order_paper]
        if len(paper_ctl) > 1:
            if len(set(vals)) == 1:
                out.append(f"The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) cannot be seen here: all have "
                           f"{vals[0]}.")
            elif all(a > b for a, b in itertools.pairwise(vals)):
                out.append("The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) is reproduced.")
            elif all(a >= b for a, b in itertools.pairwise(vals)):
                out.append("The paper's ordering of collisions holds only weakly here (ties: "
                           + ", ".join(f"{name_of(c)} {col['total'][c]}" for c in order_paper) + ").")
            else:
                out.append("The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) is **not** reproduced ("
                           + ", ".join(f"{name_of(c)} {col['total'][c]}" for c in order_paper) + ").")
        positions = sorted({p for c in paper_ctl for p, n in col["by_position"][c].items() if n})
        if positions:
            out.append(f"Collisions happen at follower position(s) {', '.join(str(p) for p in positions)} "
                       "(the paper: all at the fourth vehicle).")
    for m, (title, unit, tab) in METRICS.items():
        parts = []
        for c in paper_ctl:
            ours, paper = stats[m]["av"][c][2], PAPER_STATS[m][c][2]
            if math.isfinite(ours):
                parts.append(f"{name_of(c)} {ours:.4f} vs {paper:.4f} ({ours - paper:+.4f})")
        if parts:
            out.append(f"**Median {title}** (Table {tab}) [{unit}], AVs here vs the paper: " + "; ".join(parts) + ".")
    if {"td3", "akhcfs"} <= set(ctl):
        n_in = {c: stats["mean_ttc"]["n_av"][c] for c in paper_ctl}
        fewest = min(n_in, key=lambda c: n_in[c])
        out.append("**AVs with a mean TTC in 0-2.7 s** (Fig. 3): " + ", ".join(f"{name_of(c)} {n_in[c]}"
                                                                            for c in paper_ctl)
                   + f"; the paper has AK-HCFS fewest and TD3 most; here {name_of(fewest)} has the fewest.")
        lo = {c: (ttc_hist[c][0] if ttc_hist.get(c) else 0) for c in paper_ctl}
        out.append("AVs with a mean TTC in 0-0.3 s (where the paper's TD3 vehicles concentrate): "
                   + ", ".join(f"{name_of(c)} {lo[c]}" for c in paper_ctl) + ".")
    if paper_ctl:
        out.append("**AVs with mean |jerk| > 2 m/s^3** (Fig. 6): " + ", ".join(
            f"{name_of(c)} {jerk[c]['mean_above']} of {jerk[c]['n']}" for c in paper_ctl)
            + " (the paper: many for TD3, a few for HCFS, none for AK-HCFS).")
        med = [stats["mean_speed"]["av"][c][2] for c in paper_ctl]
        med = [x for x in med if math.isfinite(x)]
        if len(med) > 1:
            out.append(f"**Mean speed** medians differ by {max(med) - min(med):.4f} m/s between the controllers here "
                       "(the paper: within 0.03 m/s, 'very close').")
    if "akhcfs" not in ctl:
        out.append("AK-HCFS is not part of this sweep; its columns are missing.")
    return out


REASONS = [
    "TD3 model selection: our TD3 is the policy of the best of 30 noise-free evaluations on held-back training "
    "events (R19); the paper does not say which policy it tested. The last policy of the same training collided in "
    "174 of 210 held-back runs (controllers/td3_learning_curve.png): the paper's reward has no collision term and "
    "ending an episode early raises the return (R25), so an unselected TD3 drifts towards collisions. This is the "
    "likeliest reason why our TD3 has far fewer collisions than the paper's 58, and why HCFS and AK-HCFS, which build "
    "on it, have none to remove.",
    "Data: NGSIM I-80 instead of US-101 (no US-101 data was obtainable offline; docs/paper_readings.md R12). I-80 "
    "4:00-4:15 pm is congested: the leaders are slower (mean AV speed here about 8 m/s against the paper's median "
    "10.6 m/s in Table 6) and there is stop-and-go, so the speeds, TTC and jerk distributions differ.",
    "Size: 143 test events instead of 456 (our catalogue has 475 events after the paper's filters and near-duplicate "
    "removal, split 70/30), so collision counts scale down and rare events may be missing altogether.",
    "Our readings of the paper's open points (docs/paper_readings.md), notably the CACC standstill distance (R7), "
    "the CACC output bounded before blending (R24), the comfort-term scale (R10), TD3's policy_delay (R16), the "
    "hybrids' constant-speed head prediction (R5), the MCTS reward and action set (R22, R23) and the vehicle length "
    "(R3).",
    "The paper's per-vehicle statistics may include colliding vehicles and human drivers differently from ours "
    "(here: AVs only in Tables 4-6, every follower in the 'all followers' tables; a colliding run ends at contact). "
    "The paper's TD3 row of Table 4 (minimum and Q1 of 0) suggests many vehicles at contact or nearly so.",
    "SUMO's IDM for the human drivers (R11) differs from Eqs. (23)-(24) at the free-road and braking limits.",
]
"""The likeliest reasons for differences, as text the lead refines (nothing in the code is tuned to the paper)."""


def build_report(sweep_dir: str | Path, out_dir: str | Path | None = None) -> dict[str, Any]:
    """Write ``report.md`` and ``figures/*.png`` for a sweep folder; return the computed tables and paths.

    Args:
        sweep_dir: a folder written by :func:`akhcfs_sumo.sweep.run_sweep`.
        out_dir: where to write (default: ``sweep_dir``).

    Returns:
        ``{"path": report.md, "figures": {name: path}, "collisions": ..., "stats": ..., ...}``.
    """
    from akhcfs_sumo.experiment import write_atomic
    from akhcfs_sumo.sweep import load_tables

    sdir = Path(sweep_dir)
    data = load_tables(sdir)
    out = Path(out_dir) if out_dir else sdir
    figs = out / "figures"
    try:
        figs.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"report folder {out} is not writable ({exc.strerror or exc})") from None
    man = data["manifest"]
    ctl = list(man["controllers"])
    scs = list(man["scenarios"])
    sets = split_sets(data["results"], data["runs"])
    res, runs = sets["res"], sets["runs"]
    n_events = int(runs["event_id"].nunique()) if len(runs) else 0
    fig: dict[str, Path] = {}

    col = collision_tables(runs, ctl, scs)
    stats = stats_tables(res, ctl)
    jerk = jerk_counts(res, ctl)
    ttc_edges = [round(0.3 * i, 1) for i in range(10)]
    fig["fig3"] = figs / "fig3_ttc_hist.png"
    ttc_hist = figure_hist(res, ctl, "mean_ttc", ttc_edges, fig["fig3"], "mean TTC within 0-2.7 s [s]")
    fig["fig4"] = figs / "fig4_ttc_box.png"
    figure_box(res, ctl, "mean_ttc", fig["fig4"], "mean TTC within 0-2.7 s [s]")
    fig["fig5"] = figs / "fig5_ttc_count_by_leader_speed.png"
    ttc_by = figure_by_leader_speed(res, ctl, "mean_ttc", fig["fig5"], "AVs with mean TTC in 0-2.7 s", "count")
    jerk_edges = [round(0.2 * i, 1) for i in range(11)]
    fig["fig6"] = figs / "fig6_jerk_hist.png"
    jerk_hist = figure_hist(res, ctl, "mean_abs_jerk", jerk_edges, fig["fig6"], "mean |jerk| [m/s^3]",
                            overflow=True)
    fig["fig7"] = figs / "fig7_jerk_box.png"
    figure_box(res, ctl, "mean_abs_jerk", fig["fig7"], "mean |jerk| [m/s^3]")
    fig["fig8"] = figs / "fig8_jerk_by_leader_speed.png"
    jerk_by = figure_by_leader_speed(res, ctl, "mean_abs_jerk", fig["fig8"], "mean of the mean |jerk| [m/s^3]",
                                     "mean")
    vmax = float(res["mean_speed"].max()) if len(res) else 1.0
    speed_edges = list(range(0, math.floor(vmax if math.isfinite(vmax) else 1.0) + 2))
    fig["fig9"] = figs / "fig9_speed_hist.png"
    speed_hist = figure_hist(res, ctl, "mean_speed", speed_edges, fig["fig9"], "mean speed [m/s]")
    fig["fig10"] = figs / "fig10_speed_box.png"
    figure_box(res, ctl, "mean_speed", fig["fig10"], "mean speed [m/s]")
    fig["fig11"] = figs / "fig11_speed_by_leader_speed.png"
    speed_by = figure_by_leader_speed(res, ctl, "mean_speed", fig["fig11"], "mean of the mean speed [m/s]", "mean")
    case1 = choose_case1(runs, data["cases"], ctl)
    case1_detail = None
    if case1["status"] == "ok" or case1["status"] == "no_companion":
        fig["fig12"] = figs / "fig12_collision_case.png"
        case1_detail = figure_case1(sdir, case1, fig["fig12"])
        if case1_detail is None:
            fig.pop("fig12")
    case2 = man.get("case2")
    n13 = 0
    if case2:
        fig["fig13"] = figs / "fig13_case2_last_follower.png"
        n13 = figure_case2(sdir, runs, case2["event_id"], ctl, scs, fig["fig13"])
    ss = string_stability_tables(res, runs, ctl, scs)
    fig["string_stability"] = figs / "string_stability_by_position.png"
    figure_string_stability(res, ctl, fig["string_stability"])
    energy = energy_tables(res, ctl, scs)
    stress = stress_tables(sets["res_stress"], sets["runs_stress"], ctl)

    md = _render(man, data, ctl, scs, n_events, col, stats, jerk, ttc_hist, jerk_hist, speed_hist, ttc_by, jerk_by,
                 speed_by, case1, case1_detail, case2, n13, ss, energy, stress, fig, out)
    path = out / "report.md"
    write_atomic(path, md)
    return {"path": path, "figures": fig, "collisions": col, "stats": stats, "jerk": jerk, "ttc_hist": ttc_hist,
            "jerk_hist": jerk_hist, "speed_hist": speed_hist, "ttc_by_leader_speed": ttc_by,
            "jerk_by_leader_speed": jerk_by, "speed_by_leader_speed": speed_by, "case1": case1,
            "case1_detail": case1_detail, "case2": case2, "string_stability": ss, "energy": energy,
            "stress": stress, "markdown": md}


def _rel(p: Path, base: Path) -> str:
    try:
        return str(p.relative_to(base))
    except ValueError:
        return str(p)


def _render(man: dict[str, Any], data: dict[str, Any], ctl: list[str], scs: list[str], n_events: int,
            col: dict[str, Any], stats: dict[str, Any], jerk: dict[str, Any], ttc_hist: dict[str, list[int]],
            jerk_hist: dict[str, list[int]], speed_hist: dict[str, list[int]], ttc_by: dict[str, Any],
            jerk_by: dict[str, Any], speed_by: dict[str, Any], case1: dict[str, Any], case1_detail: Any,
            case2: dict[str, Any] | None, n13: int, ss: dict[str, Any], energy: dict[str, Any],
            stress: dict[str, Any], fig: dict[str, Path], out: Path) -> str:
    """The Markdown text of the report."""
    s = man.get("summary", {})
    L: list[str] = []

    def img(key: str, caption: str) -> None:
        if key in fig:
            L.extend([f"![{key}]({_rel(fig[key], out)})", "", f"*{caption}*", ""])

    L += [f"# Evaluation report: {', '.join(name_of(c) for c in ctl)}", "",
          f"Sweep status: **{man.get('status', '?')}**; {s.get('n_ok', '?')} of {s.get('n_tasks', '?')} runs "
          f"finished, {s.get('n_failed', 0)} failed"
          + (f" (see `failed.csv`: {', '.join(sorted(set(data['failed']['reason'].astype(str))))[:300]})"
             if len(data["failed"]) else "") + ".", "",
          (f"Recorded events: {n_events} ({man.get('data', {}).get('split', '?')} split of "
           f"`{man.get('data', {}).get('data', '?')}`)" if n_events else "Recorded events: none (stress events only)")
          + f", {len(scs)} scenarios, seeds "
          f"{', '.join(str(x) for x in man['seeds'])}: {len(data['runs'])} runs in all "
          f"({int(data['runs']['steps'].sum()) if len(data['runs']) else 0:,} simulation steps; the paper: "
          "4,157,745 per controller). The paper's tables and figures below use the recorded events only; the "
          "stress events are reported apart. Per-vehicle statistics are over the **AVs** (the vehicles the "
          "controllers drive) unless a table says 'all followers'."
          + (f" **Every run was cut at {man['max_steps']} steps** (`--max-steps`): not the paper's evaluation."
             if man.get("max_steps") else ""), ""]

    # Table 3
    L += ["## Table 3: collisions", ""]
    hdr = ["", *[name_of(c) for c in ctl]]
    rows: list[list[Any]] = [["collisions (here)", *[col["total"][c] for c in ctl]],
                             ["runs (here)", *[col["runs"][c] for c in ctl]],
                             ["collisions (paper)", *[PAPER_COLLISIONS.get(c, "-") if c in PAPER_COLLISIONS else "-"
                                                      for c in ctl]]]
    L += [md_table(hdr, rows, 0), "",
          "A collision ends a run, so each run has at most one. The paper found every collision at the fourth "
          "vehicle (none in 3-follower scenarios).", ""]
    if col["positions"]:
        L += ["By follower position of the colliding vehicle:", "",
              md_table(["follower", *[name_of(c) for c in ctl]],
                       [[p, *[col["by_position"][c][p] for c in ctl]] for p in col["positions"]], 0), ""]
    sc_rows = [[sc, *[col["by_scenario"][c][sc] for c in ctl]] for sc in scs
               if any(col["by_scenario"][c][sc] for c in ctl)]
    if sc_rows:
        L += ["By scenario (scenarios without any collision omitted):", "",
              md_table(["scenario", *[name_of(c) for c in ctl]], sc_rows, 0), ""]

    # Tables 4-6
    for m, (title, unit, tab) in METRICS.items():
        L += [f"## Table {tab}: {title} [{unit}]", "",
              f"Per AV: the mean over its run of {'TTC (Eq. 12) over the steps with 0 <= TTC <= 2.7 s' if m == 'mean_ttc' else title}; "  # noqa: E501
              "then minimum, Q1, median, Q3, maximum over the AVs.", "",
              _paper_beside(m, stats, ctl), ""]
        if m == "mean_ttc":
            L += ["AVs never in the TTC range are excluded: " + ", ".join(
                f"{name_of(c)} {stats[m]['n_av_total'][c] - stats[m]['n_av'][c]} of {stats[m]['n_av_total'][c]}"
                for c in ctl) + ".", ""]
        L += ["All followers (AVs and human drivers):", "",
              md_table(["statistic", *[name_of(c) for c in ctl]],
                       [[STAT_NAMES[i], *[stats[m]["all"][c][i] for c in ctl]] for i in range(5)]
                       + [["vehicles", *[f"{stats[m]['n_all'][c]} of {stats[m]['n_all_total'][c]}" for c in ctl]]]),
              ""]
    L += ["AVs whose mean |jerk| is above the 2 m/s^3 comfort limit (the count of Fig. 6's last bar):", "",
          md_table(["", *[name_of(c) for c in ctl]],
                   [["mean |jerk| > 2 m/s^3", *[jerk[c]["mean_above"] for c in ctl]],
                    ["AVs", *[jerk[c]["n"] for c in ctl]]], 0), ""]

    # Figures 3-11
    L += ["## Figures 3-11", ""]
    img("fig3", "Fig. 3. Number of following vehicles (AVs) whose mean TTC lies in 0-2.7 s, per 0.3 s interval of "
                "the mean TTC, per controller.")
    img("fig4", "Fig. 4. Box plot of the mean TTC values within 0-2.7 s per controller (whiskers: min and max; "
                "the five numbers are Table 4).")
    img("fig5", "Fig. 5. Number of following vehicles (AVs) whose mean TTC lies in 0-2.7 s, per 1 m/s interval of "
                "the leading vehicle's mean speed.")
    img("fig6", "Fig. 6. Number of following vehicles (AVs) per interval of the mean |jerk| (the last bar: 2 m/s^3 "
                "and above).")
    img("fig7", "Fig. 7. Box plot of the mean |jerk| per controller (Table 5).")
    img("fig8", "Fig. 8. Mean of the AVs' mean |jerk| per 1 m/s interval of the leading vehicle's mean speed.")
    img("fig9", "Fig. 9. Number of following vehicles (AVs) per 1 m/s interval of their mean speed.")
    img("fig10", "Fig. 10. Box plot of the mean speed per controller (Table 6).")
    img("fig11", "Fig. 11. Mean of the AVs' mean speed per 1 m/s interval of the leading vehicle's mean speed.")
    if ttc_hist:
        edges = [f"{0.3 * i:.1f}-{0.3 * (i + 1):.1f}" for i in range(9)]
        L += ["Counts of Fig. 3:", "", md_table(["mean TTC [s]", *[name_of(c) for c in ctl]],
                                               [[e, *[ttc_hist[c][i] for c in ctl]] for i, e in enumerate(edges)], 0),
              ""]

    # Fig 12
    L += ["## Case 1 (Fig. 12): a collision beside the other controller at the same steps", ""]
    if case1["status"] == "none":
        L += ["No controller had a collision on the recorded events, so there is no Case 1 here (the paper's HCFS "
              "had one, at timestep 479).", ""]
    else:
        who, partner, r = case1["controller"], case1.get("partner"), case1["run"]
        note = "" if who == "hcfs" else (f" HCFS had no collision here, so the case is {name_of(who)}'s."
                                         if "hcfs" in ctl else f" HCFS is not in this sweep; the case is "
                                                               f"{name_of(who)}'s.")
        L += [f"{name_of(who)} collides in scenario {r['scenario']} on event `{r['event_id']}` (seed {r['seed']}): "
              f"follower {int(r['collision_follower'])} hits its predecessor at timestep {int(r['collision_step'])}."
              + note, ""]
        if case1_detail:
            d = case1_detail.get(name_of(who), {})
            L += [f"One step before the contact (timestep {d.get('step')}): clear distance {_f(d.get('gap'))} m, "
                  f"front vehicle {_f(d.get('v_front'))} m/s, ego {_f(d.get('v_ego'))} m/s, ego acceleration "
                  f"{_f(d.get('a_ego'))} m/s^2. "
                  + (f"Full braking (-a_bound through the lag) from the actual state would still have avoided the "
                     f"contact up to timestep {case1_detail['last_avoidable_step']}; from the next timestep on it "
                     "was unavoidable."
                     if case1_detail.get("last_avoidable_step") is not None else
                     "Full braking from the actual state could not avoid the contact from any of the 200 timesteps "
                     "before it."), ""]
            if partner and name_of(partner) in case1_detail:
                p = case1_detail[name_of(partner)]
                comp = case1.get("companion") or {}
                L += [f"{name_of(partner)} at the same timesteps: clear distance {_f(p.get('gap'))} m, front "
                      f"{_f(p.get('v_front'))} m/s, ego {_f(p.get('v_ego'))} m/s, acceleration {_f(p.get('a_ego'))} "
                      f"m/s^2; " + ("it collides too in this window." if _truthy(comp.get("collision")) and
                                    int(comp.get("collision_step", -1)) <= int(r["collision_step"])
                                    else "no collision."), ""]
            img("fig12", f"Fig. 12. Clear distance, speed and acceleration around the collision of {name_of(who)} "
                         f"(left) and of {name_of(partner) if partner else '-'} (right) at the same timesteps; dashed: "
                         "the front vehicle, solid: the ego (the colliding follower); dotted red: the collision "
                         "timestep.")
        else:
            L += ["(The collision record or its companion window is missing; rerun the sweep to complete it.)", ""]

    # Fig 13
    L += ["## Case 2 (Fig. 13): the last follower's speed in every scenario", ""]
    if case2:
        L += [f"Representative event `{case2['event_id']}`, chosen by the paper's rule (`akhcfs_sumo.sweep."
              f"case2_event`): the {case2['n_events']} recorded events fall into {case2['n_mean_bins']} 1-m/s groups "
              f"of the leader's mean speed; the largest has {case2['n_in_mean_bin']} events "
              f"({case2['mean_bin'][0]:g}-{case2['mean_bin'][1]:g} m/s; the paper: 13 groups, 86 events at 12-13 "
              f"m/s). Within it, {case2['n_min_bins']} groups by minimum speed (largest {case2['n_in_min_bin']} at "
              f"{case2['min_bin'][0]:g}-{case2['min_bin'][1]:g} m/s; paper 9, 27 at 5-6) and {case2['n_max_bins']} "
              f"by maximum speed (largest {case2['n_in_max_bin']} at {case2['max_bin'][0]:g}-"
              f"{case2['max_bin'][1]:g} m/s; paper 11, 20 at 22-23). Of the {case2['n_candidates']} events in both "
              f"modal groups{' (none: the modal minimum-speed group instead)' if case2['fallback'] else ''}, the "
              f"one with the largest minimum and then maximum speed: mean {case2['mean_speed']:.2f}, min "
              f"{case2['min_speed']:.2f}, max {case2['max_speed']:.2f} m/s.", ""]
        img("fig13", "Fig. 13. Speed of the last following vehicle in Case 2 under every mixed-traffic scenario. (a) "
                     "the leading vehicle; (b)-(p) the last follower per scenario (A: autonomous, H: human; e.g. (H, "
                     "A, A, A): the first follower is human). Yellow: the leading vehicle; blue TD3, green HCFS, red "
                     "AK-HCFS" + (", purple CACC" if "cacc" in ctl else "") + f". {n13} curves drawn.")
    else:
        L += ["No recorded events in this sweep.", ""]

    # Beyond the paper
    L += ["## Beyond the paper: string stability", "",
          "Per follower i, with the mean removed from each speed trace, the ratio ||v_i - mean||_2 / ||v_{i-1} - "
          "mean||_2 (the ratio of the standard deviations) of its speed disturbance to its predecessor's (the head "
          "for follower 1): <= 1 damps the disturbance vehicle to vehicle (string stable), > 1 amplifies it. "
          "Median and share of vehicles above 1 (all followers):", "",
          md_table(["follower", *[f"{name_of(c)} median" for c in ctl], *[f"{name_of(c)} share > 1" for c in ctl]],
                   [[p, *[ss["by_position"][c][p]["median_l2"] for c in ctl],
                     *[ss["by_position"][c][p]["share_l2_above_1"] for c in ctl]] for p in ss["positions"]], 3), "",
          "By kind of the vehicle (A: AV, H: human driver), median ratio (share > 1):", "",
          md_table(["kind", *[name_of(c) for c in ctl]],
                   [[k, *[f"{_f(ss['by_kind'][c][k]['median_l2'], 3)} "
                          f"({_f(ss['by_kind'][c][k]['share_l2_above_1'], 2)})" for c in ctl]] for k in ("A", "H")]),
          "",
          "Per scenario, median over events of the platoon ratio ||v_last - mean|| / ||v_head - mean||:", "",
          md_table(["scenario", *[name_of(c) for c in ctl]], [[sc, *[ss["by_scenario"][c][sc] for c in ctl]]
                                                              for sc in scs], 3), ""]
    img("string_stability", "Speed-disturbance ratio to the predecessor by follower position (boxes without "
                            "outliers; red: ratio 1).")
    ec = next((x for x in data["runs"].get("emission_class", []) if isinstance(x, str) and x), "")
    L += ["## Beyond the paper: energy", "",
          f"SUMO's emission model ({ec or 'the vTypes default'}) integrated over each run; per vehicle-km = total "
          "mg over total m (= g/km). Runs that end in a collision count up to the contact.", "",
          md_table(["controller", "AV fuel [g/km]", "AV CO2 [g/km]", "human fuel [g/km]", "all fuel [g/km]",
                    "all CO2 [g/km]", "vehicle-km"],
                   [[name_of(c), energy["overall"][c]["A"][0], energy["overall"][c]["A"][1],
                     energy["overall"][c]["H"][0], energy["overall"][c]["all"][0], energy["overall"][c]["all"][1],
                     energy["overall"][c]["all"][2]] for c in ctl], 2), "",
          "Fuel of all followers per scenario [g/km]:", "",
          md_table(["scenario", *[name_of(c) for c in ctl]],
                   [[sc, *[energy["by_scenario"][c][sc][0] for c in ctl]] for sc in scs], 2), ""]

    # Stress
    L += ["## Beyond the paper: stress events", ""]
    if stress.get("events"):
        L += ["Synthetic leader manoeuvres (`akhcfs_sumo.stress`): emergency braking to a stop, stop-and-go waves, "
              "sudden speed drops, each from the paper's initial condition. An event is **avoidable** when an AV "
              "bounded at a_bound with the lag of Eq. (22), right behind the head, avoids contact by braking fully "
              "from step 0 (exact; full braking is the best case, so otherwise no admissible command avoids it).",
              "", md_table(["controller", "runs on avoidable events", "collisions", "runs on unavoidable events",
                            "collisions", "colliding vehicle could have avoided it", "could not"],
                           [[name_of(c), *[stress["per_controller"][c][k] for k in
                                           ("runs_avoidable", "collisions_avoidable", "runs_unavoidable",
                                            "collisions_unavoidable", "colliding_vehicle_could_avoid",
                                            "colliding_vehicle_could_not")]] for c in ctl], 0), "",
              "'Could have avoided it' is the colliding vehicle's own check: full braking from step 0 against its "
              "predecessor's actual trajectory (the head's replay for follower 1; for later followers the run's "
              "trace, then the hardest physical stop after the contact).", "",
              "Collisions per event (out of the runs of all scenarios):", "",
              md_table(["event", "avoidable", *[name_of(c) for c in ctl]],
                       [[e, _verdict(stress, e, ctl),
                         *[f"{stress['per_event'][c][e][0]}/{stress['per_event'][c][e][1]}" for c in ctl]]
                        for e in stress["events"]]), ""]
    else:
        L += ["No stress events in this sweep (run `akhcfs evaluate --stress`).", ""]

    # Differences
    L += ["## Differences from the paper", "", "Generated from the numbers above:", ""]
    L += [f"- {x}" for x in differences(ctl, col, stats, jerk, ttc_hist, n_events)]
    L += ["", "Likeliest reasons (to be refined; nothing here was tuned to match the paper):", ""]
    L += [f"- {x}" for x in REASONS]
    L += [""]

    # Provenance
    tim = data.get("timings")
    code_versions = sorted(set(tim["code_version"].dropna().astype(str))) if tim is not None and len(tim) and \
        "code_version" in tim else []
    mach = man.get("machine", {})
    L += ["## Provenance", "",
          "- config hashes: " + ", ".join(f"{name_of(c)} `{man['config_hash'][c]}`" for c in ctl),
          f"- seeds: {', '.join(str(x) for x in man['seeds'])}; scenarios: {', '.join(scs)}",
          f"- data: `{man.get('data', {}).get('data', '-')}`, version `{man.get('data', {}).get('data_version', '-')}`"
          f", split {man.get('data', {}).get('split', '-')}; {man.get('n_ngsim_events', 0)} recorded + "
          f"{man.get('n_stress_events', 0)} stress events",
          f"- code: sweep started at `{man.get('code_version')}`; runs recorded by "
          + (", ".join(f"`{v}`" for v in code_versions) or "-")
          + (" (**more than one code version**: the runs do not all come from the same code)"
             if len(code_versions) > 1 else ""),
          "- versions: " + ", ".join(f"{k} {v}" for k, v in man.get("versions", {}).items()),
          f"- machine: {mach.get('cpu', '?')}, {mach.get('cores', '?')} cores, {mach.get('memory_gib', '?')} GiB, "
          f"{mach.get('os', '?')}; backend {man.get('backend')} with {man.get('workers')} workers",
          f"- sweep: started {man.get('started')}, finished {man.get('finished', '-')}; max_steps "
          f"{man.get('max_steps') or 'none'}", ""]
    return "\n".join(L)


# --------------------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------------------


def add_report_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand to an argparse subparsers object (``akhcfs report``)."""
    r = sub.add_parser("report", help="the paper's tables and figures from an evaluation sweep (report.md + PNGs)",
                       description="Build report.md and figures/*.png from an `akhcfs evaluate` results folder.")
    r.add_argument("--name", default="evaluation", help="sweep name (experiments/results/<name>)")
    r.add_argument("--results", default=None, metavar="DIR", help="sweep folder (default experiments/results/<name>)")
    r.add_argument("--out", default=None, metavar="DIR", help="where to write (default: the sweep folder)")
    r.set_defaults(func=cmd_report)
    return r


def cmd_report(args: argparse.Namespace) -> int:
    """``akhcfs report``: build the report and print where it is."""
    from akhcfs_sumo.paths import EXPERIMENTS_DIR

    name = args.name
    if not args.results and (not name or any(c in name for c in "/\\") or name.startswith(".")):
        raise UserError(f"--name {name!r}: must be a plain folder name")
    sdir = Path(args.results) if args.results else EXPERIMENTS_DIR / "results" / name
    rep = build_report(sdir, args.out)
    print(f"report: {rep['path']} ({len(rep['figures'])} figures in {Path(rep['path']).parent / 'figures'})")
    return 0
