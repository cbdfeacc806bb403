"""The report's figures (PNG): Figs. 3-13 as the paper's captions describe them, and the string-stability plot.

Each ``figure_*`` draws one figure to ``path`` (matplotlib's ``Figure`` API: no pyplot state, no backend switch)
and returns the numbers it drew (where the report prints them).
Figs. 12 and 13 read the run records (collision windows, speed traces) from the sweep folder.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from akhcfs_sumo.report.paper import COLORS, name_of


def _color(c: str, i: int) -> str:
    """Matplotlib colour of controller ``c`` (the ``i``-th of the report)."""
    return COLORS.get(c, f"C{(i + 4) % 10}")


def _color_name(c: str) -> str:
    """Caption name of a controller's colour."""
    return {"td3": "blue", "hcfs": "green", "akhcfs": "red", "cacc": "purple"}.get(c, "other colours:")


def _grouped_bars(ax: Any, labels: Sequence[str], series: Mapping[str, Sequence[float]],
                  controllers: Sequence[str]) -> None:
    """Bars of each controller side by side per label."""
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
    return np.floor(np.asarray(values, dtype=float) / width) * width


def figure_hist(res: pd.DataFrame, controllers: Sequence[str], metric: str, edges: Sequence[float], path: Path,
                xlabel: str, overflow: bool = False) -> dict[str, list[int]]:
    """Figs. 3, 6, 9: per-vehicle values of the AVs counted in intervals (grouped bars per controller)."""
    labels = [f"{edges[i]:g}-{edges[i + 1]:g}" for i in range(len(edges) - 1)]
    if overflow:
        labels.append(f">={edges[-1]:g}")
    series: dict[str, list[int]] = {}
    for c in controllers:
        v = res[(res["controller"] == c) & (res["kind"] == "A")][metric].astype(float).dropna().to_numpy()
        counts, _ = np.histogram(v, bins=np.asarray(edges, dtype=float))
        series[c] = counts.tolist() + ([int((v >= edges[-1]).sum())] if overflow else [])
    fig = Figure(figsize=(9, 4))
    ax = fig.subplots()
    _grouped_bars(ax, labels, series, controllers)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("number of following vehicles (AVs)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    return series


def figure_box(res: pd.DataFrame, controllers: Sequence[str], metric: str, path: Path, ylabel: str) -> None:
    """Figs. 4, 7, 10: box plots of the per-vehicle values of the AVs per controller (whiskers at min/max)."""
    data = [res[(res["controller"] == c) & (res["kind"] == "A")][metric].astype(float).dropna().to_numpy()
            for c in controllers]
    fig = Figure(figsize=(6, 4))
    ax = fig.subplots()
    ax.boxplot([d if len(d) else [math.nan] for d in data], whis=(0, 100))
    ax.set_xticks(range(1, len(controllers) + 1))
    ax.set_xticklabels([name_of(c) for c in controllers])
    ax.set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def figure_by_leader_speed(res: pd.DataFrame, controllers: Sequence[str], metric: str, path: Path, ylabel: str,
                           how: str) -> dict[str, dict[float, float]]:
    """Figs. 5, 8, 11: per 1 m/s bin of the leader's mean speed, a count or a mean over the AVs.

    ``how="count"``: the number of AVs with a value (for the mean TTC: with a mean TTC in range); ``how="mean"``:
    the mean of the AVs' per-vehicle values.
    """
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
    fig = Figure(figsize=(9, 4))
    ax = fig.subplots()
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
    return table


def _read_json(path: Path) -> dict[str, Any] | None:
    """The JSON at ``path``, or None if it is missing or unreadable."""
    try:
        data: dict[str, Any] = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data


def figure_case1(sweep_dir: Path, case: dict[str, Any], path: Path) -> dict[str, Any] | None:
    """Fig. 12: gap, speeds and accelerations of the colliding pair, beside the partner at the same steps."""
    rec = _read_json(sweep_dir / "runs" / f"{case['run']['key']}.json")
    if rec is None or not rec.get("collision_window"):
        return None
    w = rec["collision_window"]
    comp = _read_json(sweep_dir / "cases" / f"{case['companion']['key']}.json") if case.get("companion") else None
    cw = comp["window"] if comp else None
    cols = [(name_of(case["controller"]), w)] + ([(name_of(case["partner"]), cw)] if cw else [])
    fig = Figure(figsize=(6 * len(cols), 8))
    axes = fig.subplots(3, len(cols), squeeze=False, sharex=True)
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
    detail["last_avoidable_step"] = w.get("last_avoidable_step")
    detail["collision_step"] = w["collision_step"]
    detail["follower"] = w["follower"]
    return detail


CASE2_XLABEL = "time [s]"
"""Fig. 13's x-axis label (under the bottom panel of every column)."""


def figure_case2(sweep_dir: Path, runs: pd.DataFrame, event_id: str, controllers: Sequence[str],
                 scenarios: Sequence[str], path: Path) -> int:
    """Fig. 13: (a) the leader's speed; (b)-(p) the last follower's speed in every scenario, per controller.

    Drawn by :func:`case2_figure`; returns the number of curves drawn.
    """
    fig, drawn = case2_figure(sweep_dir, runs, event_id, controllers, scenarios)
    fig.savefig(path, dpi=100)
    return drawn


def case2_figure(sweep_dir: Path, runs: pd.DataFrame, event_id: str, controllers: Sequence[str],
                 scenarios: Sequence[str]) -> tuple[Figure, int]:
    """Fig. 13 as a matplotlib ``Figure`` and the number of curves on it (see :func:`figure_case2`).

    Every panel's y axis is the speed [m/s]; the bottom panel of each column carries the time axis
    (:data:`CASE2_XLABEL`) with its tick labels.
    """
    g = runs[runs["event_id"] == event_id]
    n = len(scenarios) + 1
    ncol = 4
    nrow = math.ceil(n / ncol)
    fig = Figure(figsize=(4 * ncol, 2.6 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False, sharex=True)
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
    for j in range(min(ncol, n)):  # the lowest drawn panel of each column (the last row may be partly empty)
        ax = axes[(n - 1 - j) // ncol, j]
        ax.set_xlabel(CASE2_XLABEL, fontsize=8)
        ax.xaxis.set_tick_params(labelbottom=True)
    fig.tight_layout()
    return fig, drawn


def figure_string_stability(res: pd.DataFrame, controllers: Sequence[str], path: Path) -> None:
    """Box plots of the per-follower speed-disturbance ratio ||d_i|| / ||d_{i-1}|| by position, per controller."""
    pos = sorted(int(p) for p in res["follower"].unique()) if len(res) else []
    fig = Figure(figsize=(3.5 * max(len(controllers), 1), 3.5))
    axes = fig.subplots(1, max(len(controllers), 1), squeeze=False, sharey=True)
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
