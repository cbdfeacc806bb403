"""The summary pages (``summary.md``) of a sweep and of a single-controller experiment, and their Markdown tables.

Both are short provenance-and-counts pages written next to the tables; the full evaluation is ``akhcfs report``.
"""

from __future__ import annotations

import math
from typing import Any

import pandas as pd


def format_table(df: pd.DataFrame, floatfmt: str = ".3f") -> str:
    """A Markdown table of ``df`` (no extra dependency)."""
    cols = list(df.columns)

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "nan" if math.isnan(v) else format(v, floatfmt)
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and follower position of a results table: runs, collisions and mean metrics."""
    g = df.groupby(["scenario", "follower", "kind"], sort=True)
    out = g.agg(runs=("event_id", "count"), collisions=("collision", "sum"), mean_ttc=("mean_ttc", "mean"),
                mean_abs_jerk=("mean_abs_jerk", "mean"), mean_speed=("mean_speed", "mean"),
                min_gap=("min_gap", "min"), mean_abs_thw_error=("mean_abs_thw_error", "mean"),
                episode_reward=("episode_reward", "mean"))
    return out.reset_index()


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
        "TTC in [0, 2.7] s, NaN where a vehicle never entered that range; min_gap is the minimum over events):",
        "",
    ]
    return "\n".join(head) + format_table(summary_table(df)) + "\n"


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
