"""The summary pages (``summary.md``) of a sweep and of a single-controller experiment, and their Markdown tables.

Both are short provenance-and-counts pages written next to the tables; the full evaluation is ``akhcfs report``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pandas as pd

from akhcfs_sumo.markdown import md_table

MISSING = "-"
"""How a table shows an undefined value (NaN) instead of ``nan``."""

UNDEFINED_WHY: dict[str, str] = {
    "mean_ttc": "no step with 0 <= TTC <= 2.7 s (reward.ttc_threshold) in any run: the vehicles never closed in "
                "on their predecessor that fast",
    "mean_abs_thw_error": "the vehicles never drove faster than 1 m/s, where time headway is defined",
}
"""Why a metric column can be undefined (keys: the metric; a ``_av`` suffix, as in ``compare``, is the same)."""


def _undefined(v: Any) -> bool:
    """True for a missing scalar: NaN, None or pandas' NA."""
    return v is None or v is pd.NA or (isinstance(v, float) and math.isnan(v))


def undefined_note(columns: Sequence[str]) -> str:
    """One line saying why a value of ``columns`` is shown as ``-`` (empty without columns)."""
    if not columns:
        return ""
    why = []
    for c in columns:
        base = c[:-3] if c.endswith("_av") else c
        why.append(f"{c}: {UNDEFINED_WHY.get(base, 'no value')}")
    return f"`{MISSING}` = undefined: " + "; ".join(why) + "."


def format_table(df: pd.DataFrame, floatfmt: str = ".3f", note: bool = True) -> str:
    """A Markdown table of ``df`` (no extra dependency); ``-`` for undefined values.

    With ``note``, a line after the table (separated by a blank line) says why the columns holding a ``-`` are
    undefined (:data:`UNDEFINED_WHY`).
    """
    cols = [str(c) for c in df.columns]
    blank: list[str] = []

    def fmt(col: str, v: Any) -> str:
        if _undefined(v):
            if col not in blank:
                blank.append(col)
            return MISSING
        if isinstance(v, float):
            return format(v, floatfmt)
        return str(v)

    rows = [[fmt(c, v) for c, v in zip(cols, row, strict=True)] for row in df.itertuples(index=False)]
    lines = [md_table(cols, rows)]
    if note and blank:
        lines += ["", undefined_note([c for c in cols if c in blank])]
    return "\n".join(lines)


AGGREGATE = "all"
"""The scenario and follower cells of the aggregate rows of :func:`summary_table`."""


def summary_table(df: pd.DataFrame, aggregate: bool = True) -> pd.DataFrame:
    """Per scenario and follower position of a results table: runs, collisions and mean metrics.

    With ``aggregate``, rows per controller and vehicle kind over all its runs follow (scenario ``all (<controller>)``,
    follower ``all``): ``runs`` counts the runs with such a vehicle, ``collisions`` the vehicles of that kind that
    collided, the means are over every vehicle of that kind in every run (undefined values left out, as in the
    per-position rows) and ``min_gap`` is the minimum.
    """
    g = df.groupby(["scenario", "follower", "kind"], sort=True)
    out = g.agg(runs=("event_id", "count"), collisions=("collision", "sum"), mean_ttc=("mean_ttc", "mean"),
                mean_abs_jerk=("mean_abs_jerk", "mean"), mean_speed=("mean_speed", "mean"),
                min_gap=("min_gap", "min"), mean_abs_thw_error=("mean_abs_thw_error", "mean"),
                episode_reward=("episode_reward", "mean")).reset_index()
    if not aggregate or df.empty:
        return out
    return pd.concat([out.astype({"follower": object}), aggregate_rows(df)], ignore_index=True)


def aggregate_rows(df: pd.DataFrame) -> pd.DataFrame:
    """The aggregate rows of :func:`summary_table`: per controller and vehicle kind, over all its runs."""
    run_key = [c for c in ("scenario", "event_id", "seed") if c in df.columns]
    groups = (list(df.groupby("controller", sort=True)) if "controller" in df.columns else [("", df)])
    rows = []
    for ctl, gc in groups:
        for kind, gk in gc.groupby("kind", sort=True):
            rows.append({
                "scenario": f"{AGGREGATE} ({ctl})" if ctl != "" else AGGREGATE, "follower": AGGREGATE, "kind": kind,
                "runs": len(gk.drop_duplicates(run_key)), "collisions": int(gk["collision"].sum()),
                "mean_ttc": gk["mean_ttc"].mean(), "mean_abs_jerk": gk["mean_abs_jerk"].mean(),
                "mean_speed": gk["mean_speed"].mean(), "min_gap": gk["min_gap"].min(),
                "mean_abs_thw_error": gk["mean_abs_thw_error"].mean(), "episode_reward": gk["episode_reward"].mean(),
            })
    return pd.DataFrame(rows)


def experiment_summary_markdown(df: pd.DataFrame, record: dict[str, Any]) -> str:
    """The experiment's summary page: provenance (its ``run.json`` record) and the per-position table."""
    runs = df.drop_duplicates(["scenario", "event_id"])
    n_col = int(runs["run_collision"].sum()) if len(runs) else 0
    head = [
        f"# Experiment: {record['controller']['name']} on {', '.join(record['scenarios'])}",
        "",
        f"- runs: {len(runs)} ({record['n_events']} events, split `{record['split']}`, seed {record['seed']}); "
        f"runs with a collision: {n_col}",
        f"- data: `{record['data']}` (version {record['data_version']}); code {record['code_version']}; "
        f"config hash {record['config_hash']}",
        "",
        "Per scenario and follower position (mean over events; mean_ttc is the mean of per-vehicle means of "
        f"TTC in [0, 2.7] s, `{MISSING}` where no vehicle ever entered that range; min_gap is the minimum over "
        f"events); the last rows (scenario `{AGGREGATE} (<controller>)`) aggregate every run per vehicle kind:",
        "",
    ]
    return "\n".join(head) + "\n" + format_table(summary_table(df)) + "\n"


def sweep_summary_markdown(tables: dict[str, pd.DataFrame], manifest: dict[str, Any]) -> str:
    """The sweep's summary page: what ran, failures, collisions per controller (``sweep.json`` as ``manifest``)."""
    runs, failed = tables["runs"], tables["failed"]
    s = manifest.get("summary", {})
    lines = [f"# Evaluation sweep ({manifest['status']})", "",
             f"- controllers: {', '.join(manifest['controllers'])}; scenarios: {len(manifest['scenarios'])}; "
             f"events: {manifest['n_ngsim_events']} recorded + {manifest['n_stress_events']} stress; "
             f"seeds: {', '.join(str(x) for x in manifest['seeds'])}",
             f"- runs: {s.get('n_ok', 0)} of {s.get('n_tasks', 0)} finished, {s.get('n_failed', 0)} failed "
             f"({s.get('n_resumed', 0)} resumed from earlier records); backend {manifest['backend']}, "
             f"{manifest['workers']} workers",
             f"- code {manifest['code_version']}; data {manifest['data'].get('data_version', '-')}", ""]
    if len(runs):
        g = runs.groupby("controller", sort=True).agg(runs=("event_id", "count"), collisions=("collision", "sum"),
                                                      steps=("steps", "sum"))
        lines += [format_table(g.reset_index()), ""]
    if len(failed):
        lines += [f"## Failed runs ({len(failed)}); rerun the same command to retry them", "",
                  format_table(failed.drop(columns=["key"]).head(50)), ""]
    return "\n".join(lines)
