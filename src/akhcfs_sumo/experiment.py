"""``akhcfs experiment``: every event of a split in one or more scenarios with one controller.

The experiment is the sweep (:mod:`akhcfs_sumo.sweep`) with one controller and one seed, run in the calling
process: the same plan (everything is validated before anything is written: scenario, controller, config, data,
road fit), the same records (``<out>/runs/<key>.json``, written atomically as each run finishes, so an interrupted
experiment resumes where it stopped) and the same column lists. Unlike the sweep, the first failing run stops the
experiment with its error. At the end it writes its own view of the records: the results table ``results.csv``
(one row per follower, with the run's wall time), ``run.json`` (config, seed, code and data versions) and
``summary.md``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import pandas as pd

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.events import Event
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS
from akhcfs_sumo.sweep.pool import Executor, Progress
from akhcfs_sumo.sweep.results import RecordStore, experiment_table
from akhcfs_sumo.sweep.runner import run_tasks
from akhcfs_sumo.sweep.summary import experiment_summary_markdown
from akhcfs_sumo.sweep.tasks import plan_sweep
from akhcfs_sumo.sweep.worker import WorkerSettings


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run: controller, scenarios, events, seed, and where to write."""

    controller: str
    scenarios: tuple[str, ...]
    events: tuple[Event, ...]
    seed: int
    out_dir: Path
    data_version: str
    data_path: str
    split: str


def run_experiment(spec: ExperimentSpec, cfg: Config, controller_options: dict[str, Any] | None = None,
                   progress: bool = True, batch_slots: int = DEFAULT_SLOTS) -> pd.DataFrame:
    """Run every (scenario, event) of ``spec``; resume from finished runs; write the results. Returns the table.

    ``batch_slots`` runs are stepped together in one SUMO simulation (1: each alone; the results are the same).
    """
    name = spec.controller.strip().lower()
    plan = plan_sweep([name], spec.scenarios, spec.events, [spec.seed], cfg_for=lambda _c: cfg,
                      controller_options={name: dict(controller_options or {})}, trace_events=())
    store = RecordStore(spec.out_dir)
    store.prepare(("runs",))
    executor = Executor("inline", settings=WorkerSettings(batch_slots=batch_slots))
    n_resumed = run_tasks(plan.tasks, store, executor, Progress(), desc=f"{spec.controller} {','.join(spec.scenarios)}",
                          progress=progress)
    df = experiment_table(store, plan.tasks)
    atomic_write_text(spec.out_dir / "results.csv", df.to_csv(index=False, float_format="%.6g"))
    record = {
        "command": "experiment", "controller": plan.describe[name], "scenarios": list(spec.scenarios),
        "n_events": len(spec.events), "split": spec.split, "seed": spec.seed, "data": spec.data_path,
        "data_version": spec.data_version, "code_version": code_version(), "config_hash": plan.config_hash[name],
        "config": cfg.to_dict(), "versions": versions(), "finished": now_iso(), "n_runs": len(plan.tasks),
        "n_resumed": n_resumed,
    }
    atomic_write_json(spec.out_dir / "run.json", record)
    atomic_write_text(spec.out_dir / "summary.md", experiment_summary_markdown(df, record))
    return df


def compare_controllers(result_dirs: Sequence[Path]) -> pd.DataFrame:
    """One row per (controller, followers): runs, collisions and AV means, from experiment result folders."""
    rows = []
    for d in result_dirs:
        p = Path(d) / "results.csv"
        if not p.is_file():
            raise UserError(f"{p} does not exist (run the experiment first)")
        df = pd.read_csv(p)
        df["followers"] = df["scenario"].str.len()
        for key, g in df.groupby(["controller", "followers"]):
            ctl, nf = cast(tuple[str, int], key)
            runs = g.drop_duplicates(["scenario", "event_id"])
            av = g[g["kind"] == "A"]
            rows.append({
                "controller": ctl, "followers": int(nf), "scenarios": g["scenario"].nunique(),
                "runs": len(runs), "runs_with_collision": int(runs["run_collision"].sum()),
                "av_collisions": int(av["collision"].sum()),
                "mean_reward_av": av["episode_reward"].mean(), "mean_abs_jerk_av": av["mean_abs_jerk"].mean(),
                "mean_speed_av": av["mean_speed"].mean(), "mean_abs_thw_error_av": av["mean_abs_thw_error"].mean(),
                "mean_ttc_av": av["mean_ttc"].mean(), "av_vehicles_ttc_in_range": int(av["mean_ttc"].notna().sum()),
                "min_gap_av": av["min_gap"].min(),
            })
    out = pd.DataFrame(rows)
    return out.sort_values(["followers", "controller"]).reset_index(drop=True) if len(out) else out
