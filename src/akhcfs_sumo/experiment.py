"""``akhcfs experiment``: every event of a split in one or more scenarios with one controller.

The experiment is the sweep (:mod:`akhcfs_sumo.sweep`) with one controller and one seed, run in the calling
process with the same plan, records and scope checks; the first failing run stops it, and it writes its own
``results.csv``, ``run.json`` and ``summary.md``. What it shares with the sweep and what differs: docs/sweep.md,
section "The experiment (`akhcfs_sumo.experiment`)".
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import pandas as pd

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS
from akhcfs_sumo.sweep.folder import FolderCheck, check_folder, claim_folder, count_done, write_view_scope
from akhcfs_sumo.sweep.keys import KEY_VERSION, recorded_inputs
from akhcfs_sumo.sweep.lock import folder_lock
from akhcfs_sumo.sweep.pool import Executor, Progress
from akhcfs_sumo.sweep.results import RecordStore, experiment_table
from akhcfs_sumo.sweep.runner import check_writable, run_tasks
from akhcfs_sumo.sweep.scope import (
    Scope,
    assignments,
    plan_scope,
    read_scope,
    scenario_label,
    scenario_text,
    scoped_name,
    short_hash,
)
from akhcfs_sumo.sweep.summary import experiment_summary_markdown
from akhcfs_sumo.sweep.tasks import Plan, plan_sweep
from akhcfs_sumo.sweep.worker import WorkerSettings


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run: controller, scenarios, events, seed, and where to write (with what the scope says of the data)."""

    controller: str
    scenarios: tuple[str, ...]
    events: tuple[Event, ...]
    seed: int
    out_dir: Path
    data_version: str
    data_path: str
    split: str
    split_events: int | None = None
    """how many events the split has (None: unknown), so that a subset of it is told from the whole"""
    selection: str = ""
    """how the events were chosen, as typed (``--events 3``); empty: the whole split"""
    has_split: bool = True
    """whether the data has a train/test split"""


@dataclass(frozen=True)
class ExperimentPreview:
    """What :func:`run_experiment` would do (``--dry-run``): the plan, its scope, the folder, the runs done there."""

    plan: Plan
    scope: Scope
    folder: FolderCheck
    n_done: int
    """runs of the plan that have a record in the folder already"""


def plan_experiment(spec: ExperimentSpec, cfg: Config, controller_options: dict[str, Any] | None = None) -> Plan:
    """The validated plan of an experiment (everything checked, nothing written)."""
    name = spec.controller.strip().lower()
    return plan_sweep([name], spec.scenarios, spec.events, [spec.seed], cfg_for=lambda _c: cfg,
                      controller_options={name: dict(controller_options or {})}, trace_events=())


def experiment_scope(spec: ExperimentSpec, plan: Plan) -> Scope:
    """The scope of an experiment (what ``scope.json`` records and the folder name says)."""
    return plan_scope(plan, "experiment", data=spec.data_path, data_version=spec.data_version, split=spec.split,
                      has_split=spec.has_split, split_events=spec.split_events, selection=spec.selection)


def preview_experiment(spec: ExperimentSpec, cfg: Config,
                       controller_options: dict[str, Any] | None = None) -> ExperimentPreview:
    """Plan an experiment and look at its folder without running or writing anything (``--dry-run``)."""
    plan = plan_experiment(spec, cfg, controller_options)
    scope = experiment_scope(spec, plan)
    return ExperimentPreview(plan, scope, check_folder(spec.out_dir, scope, experiment_name(spec, scope)),
                             count_done(spec.out_dir, plan.tasks))


def run_experiment(spec: ExperimentSpec, cfg: Config, controller_options: dict[str, Any] | None = None,
                   progress: bool = True, batch_slots: int = DEFAULT_SLOTS, force: bool = False,
                   new_folder: str = "--name NAME", plan: Plan | None = None,
                   view_name: str | None = None) -> pd.DataFrame:
    """Run every (scenario, event) of ``spec``; resume from finished runs; write the results. Returns the table.

    ``batch_slots`` runs are stepped together in one SUMO simulation (1: each alone; the results are the same).
    The folder's scope is checked first (:func:`~akhcfs_sumo.sweep.folder.claim_folder`), holding the folder's
    writer lock (:func:`~akhcfs_sumo.sweep.lock.folder_lock`; another process writing it raises
    :class:`~akhcfs_sumo.sweep.lock.FolderBusyError`): a folder holding runs of another scope raises
    :class:`~akhcfs_sumo.sweep.scope.ScopeError` (its message names ``new_folder`` as the way to a new folder),
    unless ``force``, which removes them first; a scope inside the folder's reuses its runs and writes
    ``results.csv``, ``run.json``, ``summary.md`` and ``scope.json`` to the folder's view
    ``views/<view_name>/`` (default: the experiment's default name), in ``df.attrs["tables_dir"]``. ``plan``:
    the experiment's plan if made already (:func:`plan_experiment` of the same arguments).
    """
    name = spec.controller.strip().lower()
    plan = plan or plan_experiment(spec, cfg, controller_options)
    scope = experiment_scope(spec, plan)
    out = spec.out_dir
    check_writable(out)
    with folder_lock(out, "experiment"):
        check = claim_folder(out, scope, force=force, new_folder=new_folder,
                             view_name=view_name or experiment_name(spec, scope))
        tables = check.tables_dir
        write_view_scope(check, scope)
        store = RecordStore(out)
        store.prepare(("runs",))
        executor = Executor("inline", settings=WorkerSettings(batch_slots=batch_slots))
        n_resumed = run_tasks(plan.tasks, store, executor, Progress(),
                              desc=f"{spec.controller} {','.join(spec.scenarios)}", progress=progress)
        df = experiment_table(store, plan.tasks)
        tables.mkdir(parents=True, exist_ok=True)
        atomic_write_text(tables / "results.csv", df.to_csv(index=False, float_format="%.6g"))
        record = {
            "command": "experiment", "controller": plan.describe[name], "scenarios": list(spec.scenarios),
            "n_events": len(spec.events), "split": spec.split, "seed": spec.seed, "data": spec.data_path,
            "data_version": spec.data_version, "code_version": code_version(), "key_version": KEY_VERSION,
            "config_hash": plan.config_hash[name], "setup_hash": (plan.setup_hash or {}).get(name),
            "inputs": recorded_inputs((plan.inputs or {}).get(name, ())), "config": cfg.to_dict(),
            "controller_options": plan.options[name], "scope": scope.describe(), "versions": versions(),
            "finished": now_iso(), "n_runs": len(plan.tasks), "n_resumed": n_resumed,
            "n_adopted": store.n_adopted, **({"view_of": str(out)} if tables != out else {}),
        }
        atomic_write_json(tables / "run.json", record)
        atomic_write_text(tables / "summary.md", experiment_summary_markdown(df, record))
    df.attrs["tables_dir"] = tables
    return df


def experiment_name(spec: ExperimentSpec, scope: Scope) -> str:
    """The default folder name of an experiment (:func:`~akhcfs_sumo.sweep.scope.scoped_name`)."""
    return scoped_name(f"{spec.controller.strip().lower()}_{scenario_label(spec.scenarios)}", scope)


def compare_controllers(result_dirs: Sequence[Path]) -> pd.DataFrame:
    """One row per (controller, followers): runs, collisions and AV means, from experiment result folders.

    Where the folders' scopes differ (events, data, split, seeds, configuration, options, scenarios), the lines of
    :func:`scope_warnings` are in ``df.attrs["scope_warnings"]`` (the table is built all the same).
    """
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
    out = out.sort_values(["followers", "controller"]).reset_index(drop=True) if len(out) else out
    out.attrs["scope_warnings"] = scope_warnings(result_dirs)
    return out


COMPARE_ELEMENTS = ("data", "split", "events", "seeds", "config", "controller options", "step limit", "scenarios")
"""The scope elements ``akhcfs compare`` checks across folders (the controllers, and with them their
configuration hashes, are what a comparison varies)."""


def _element_values(s: Scope, ids_known: bool) -> dict[str, tuple[str, str]]:
    """Each element of :data:`COMPARE_ELEMENTS` of a scope: (what is compared, how it is shown).

    Missing where the scope does not record it. ``ids_known``: every folder records its event ids (then they are
    compared too).
    """
    v: dict[str, tuple[str, str]] = {"seeds": (",".join(map(str, s.seeds)),) * 2,
                                     "scenarios": (",".join(s.scenarios), scenario_text(s.scenarios))}
    if s.data_version:
        v["data"] = (s.data_version, s.data_text())
    if s.n_recorded and s.split:
        v["split"] = (s.split, s.split)
    ids = f", ids {short_hash(s.event_ids)}" if ids_known and s.event_ids is not None else ""
    v["events"] = (f"{s.n_recorded} recorded + {s.n_stress} stress{ids}", s.events_text())
    if s.config_changes is not None:
        v["config"] = (json.dumps(s.merged_changes(), sort_keys=True, default=str), s.config_text())
    if s.legacy is None or s.command == "evaluate":
        v["step limit"] = (str(s.max_steps or "none"),) * 2
    return v


def scope_warnings(result_dirs: Sequence[str | Path]) -> list[str]:
    """One line per scope element that differs between result folders (``akhcfs compare``); empty if none.

    Controller options are compared between folders of the same controller only. A folder without any recorded
    scope gets a line saying its scope is not checked.
    """
    scopes: list[tuple[str, Scope]] = []
    lines: list[str] = []
    for d in result_dirs:
        s = read_scope(d)
        if s is None:
            lines.append(f"warning: {d} records no scope (no scope.json, run.json or sweep.json); it is not checked")
        else:
            scopes.append((str(d), s))
    ids_known = all(s.event_ids is not None for _, s in scopes)
    for element in COMPARE_ELEMENTS:
        if element == "controller options":
            by_ctl: dict[str, dict[str, list[str]]] = {}
            for d, s in scopes:
                if s.controller_options is None:
                    continue
                for c in s.controllers:
                    o = (s.controller_options or {}).get(c) or {}
                    by_ctl.setdefault(c, {}).setdefault(assignments(o) if o else "none", []).append(d)
            for c, groups in by_ctl.items():
                if len(groups) > 1:
                    lines.append(f"warning: the folders differ in {c}'s controller options: "
                                 + "; ".join(f"{v} in {', '.join(ds)}" for v, ds in groups.items()))
            continue
        values: dict[str, tuple[str, list[str]]] = {}
        for d, s in scopes:
            kt = _element_values(s, ids_known).get(element)
            if kt is not None:
                values.setdefault(kt[0], (kt[1], []))[1].append(d)
        if len(values) > 1:
            shown = [t for t, _ in values.values()]
            if len(set(shown)) < len(shown):  # the same words for different values: show what differs
                shown = [f"{t} ({k})" for k, (t, _) in values.items()]
            lines.append(f"warning: the folders differ in {element}: "
                         + "; ".join(f"{t} in {', '.join(ds)}" for t, (_, ds) in zip(shown, values.values(),
                                                                                     strict=True)))
    return lines
