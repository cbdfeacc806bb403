"""The resumable runner: a plan's tasks that have no record yet are run, and the tables are written.

:func:`run_tasks` is the one loop of every runner: skip what has a record, run the rest (through an
:class:`~akhcfs_sumo.sweep.pool.Executor`), write each record as it arrives. :func:`run_sweep` is ``akhcfs evaluate``:
validate and plan (:func:`~akhcfs_sumo.sweep.tasks.plan_sweep`), run the runs, then the companion windows of the
collisions, then write ``results.csv``, ``runs.csv``, ``failed.csv``, ``timings.csv``, ``cases.csv``,
``sweep.json`` and ``summary.md``. The single-controller experiment (:mod:`akhcfs_sumo.experiment`) is the same
plan and loop, run in the calling process.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
from tqdm import tqdm

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.paths import repo_relative
from akhcfs_sumo.provenance import code_version, machine, now_iso, versions
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS, MAX_SLOTS
from akhcfs_sumo.sweep.keys import KEY_VERSION, recorded_inputs
from akhcfs_sumo.sweep.lock import folder_lock
from akhcfs_sumo.sweep.pool import BACKENDS, Executor, Progress, interruptible
from akhcfs_sumo.sweep.results import RecordStore, collect
from akhcfs_sumo.sweep.summary import sweep_summary_markdown
from akhcfs_sumo.sweep.tasks import Plan, SweepError, Task, companion_tasks, plan_sweep
from akhcfs_sumo.sweep.worker import WorkerSettings


def check_writable(out_dir: Path) -> None:
    """Create ``out_dir`` and check a file can be written there; SweepError with the reason otherwise."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".write_probe.{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise SweepError(f"output folder {out_dir} is not writable ({exc.strerror or exc})") from None


def run_tasks(tasks: Sequence[Task], store: RecordStore, executor: Executor, prog: Progress, *,
              retry_failed: bool = True, desc: str = "evaluate", progress: bool = True,
              smoothing: float = 0.3) -> int:
    """Run every task of ``tasks`` that has no record in ``store``; returns how many had one already.

    First the verified records of the old key form are moved to their tasks' keys (:meth:`RecordStore.adopt`,
    counted in ``store.n_adopted``). Each finished task's record is written by :meth:`RecordStore.save` as it
    arrives (so an interruption loses only the runs in flight) and counted in ``prog``, whose tqdm bar shows runs
    done, failures and collisions.
    """
    store.n_adopted += sum(store.adopt(t) for t in tasks if t.legacy_key)
    todo = [t for t in tasks if not store.is_done(t, retry_failed)]
    n_done = len(tasks) - len(todo)
    if not todo:
        return n_done

    def on_record(rec: dict[str, Any]) -> None:
        store.save(rec)
        prog.update(rec)

    prog.bar = tqdm(total=len(tasks), initial=n_done, desc=desc, unit="run", disable=not progress,
                    dynamic_ncols=True, mininterval=0.5, smoothing=smoothing)
    try:
        executor.run(todo, on_record)
    finally:
        prog.bar.close()
        prog.bar = None
    return n_done


def recorded_config(cfg: dict[str, Any]) -> dict[str, Any]:
    """A configuration as ``sweep.json`` records it: a policy file inside the repository relative to its root."""
    path = (cfg.get("policy") or {}).get("path")
    if path:
        cfg = {**cfg, "policy": {**cfg["policy"], "path": repo_relative(str(path))}}
    return cfg


def run_sweep(controllers: Sequence[str], scenarios: Sequence[str], events: Sequence[Event], seeds: Sequence[int],
              out_dir: str | Path, workers: int = 2, backend: str = "process",
              cfg_for: Callable[[str], Config] | None = None, progress: bool = True, *,
              controller_options: dict[str, dict[str, Any]] | None = None, plugins: Sequence[str] = (),
              max_steps: int | None = None, retry_failed: bool = True, max_tasks_per_child: int | None = 1000,
              max_attempts: int = 3, companions: bool = True, max_cases_per_controller: int = 20,
              trace_events: Sequence[str] | None = None, data_info: dict[str, Any] | None = None,
              poll_s: float = 1.0, batch_slots: int = DEFAULT_SLOTS, run_timeout_s: float | None = 600.0,
              energy: bool = True, tables_dir: str | Path | None = None) -> pd.DataFrame:
    """Run every (controller, scenario, event, seed) not yet done; write the records and the tables.

    Args:
        controllers: registered controller names (validated by instantiating each once here).
        scenarios: H/A strings (validated).
        events: leader events (validated, and checked to fit the SUMO road for the longest scenario).
        seeds: run seeds.
        out_dir: results folder (created; must be writable).
        workers: worker processes (>= 1).
        backend: ``process`` (multiprocessing, spawn) or ``ray``.
        cfg_for: the configuration of a controller (default :func:`~akhcfs_sumo.sweep.tasks.default_cfg_for`).
        progress: show a tqdm bar (runs done, failures, collisions, ETA).
        controller_options: per controller, keyword options of ``make_controller``.
        plugins: modules imported here and in every worker (e.g. registering extra controllers).
        max_steps: stop every run after this many steps (benchmarks, smoke tests; part of the key).
        retry_failed: run again the tasks recorded as failed by an earlier sweep.
        max_tasks_per_child: recycle a worker after this many tasks (memory hygiene; None: never).
        max_attempts: attempts of a task whose worker process died under it.
        companions: run the Fig. 12 companion windows of the collisions (second phase).
        max_cases_per_controller: collisions per controller that get companion windows.
        trace_events: events whose runs keep the head's and last follower's speed traces (default: the Case-2
            event of the non-stress events).
        data_info: provenance of the events (``data``, ``data_version``, ``split``) recorded in ``sweep.json``.
        poll_s: how often the parent checks on its workers while waiting [s].
        batch_slots: runs each worker steps together in one SUMO simulation (:mod:`akhcfs_sumo.sim.batch`; 1:
            every run alone). Results are the same either way.
        run_timeout_s: a worker none of whose runs finishes for this long (times the runs it steps together) is
            stopped, its run recorded as failed ("timed out"), and the sweep goes on (None: wait for ever).
        energy: read SUMO's fuel and CO2 of every vehicle every step (the energy metrics). Off, those metrics are
            NaN and everything else is the same, bit for bit; the reads are most of a batched CACC or TD3 step's
            libsumo calls (benchmarks/RESULTS.md). Part of every run's key.
        tables_dir: where the tables, ``sweep.json`` and ``summary.md`` go (default ``out_dir``; the records are
            always in ``out_dir``): the view of a scope inside the folder's (:mod:`akhcfs_sumo.sweep.folder`).

    The folder's writer lock (:func:`~akhcfs_sumo.sweep.lock.folder_lock`) is held from before the first record
    is looked at until the tables are written: a second process writing the same folder is refused
    (:class:`~akhcfs_sumo.sweep.lock.FolderBusyError`).

    Returns:
        the per-follower results table (the content of ``results.csv``), with the sweep's summary in
        ``df.attrs["summary"]``.
    """
    started = now_iso()
    t_start = time.perf_counter()
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    if not isinstance(batch_slots, int) or not 1 <= batch_slots <= MAX_SLOTS:
        raise SweepError(f"batch slots must be an integer 1..{MAX_SLOTS}, got {batch_slots!r}")
    plan = plan_sweep(controllers, scenarios, events, seeds, cfg_for=cfg_for, controller_options=controller_options,
                      plugins=plugins, max_steps=max_steps, trace_events=trace_events, energy=energy)
    out = Path(out_dir)
    check_writable(out)
    with folder_lock(out, "evaluate"):
        return _run_sweep(plan, out, Path(tables_dir) if tables_dir is not None else out, started, t_start,
                          workers=workers, backend=backend, plugins=plugins, max_steps=max_steps,
                          retry_failed=retry_failed, max_tasks_per_child=max_tasks_per_child,
                          max_attempts=max_attempts, companions=companions,
                          max_cases_per_controller=max_cases_per_controller, data_info=data_info, poll_s=poll_s,
                          batch_slots=batch_slots, run_timeout_s=run_timeout_s, energy=energy, progress=progress)


def _run_sweep(plan: Plan, out: Path, tables_dir: Path, started: str, t_start: float, *, workers: int, backend: str,
               plugins: Sequence[str], max_steps: int | None, retry_failed: bool, max_tasks_per_child: int | None,
               max_attempts: int, companions: bool, max_cases_per_controller: int,
               data_info: dict[str, Any] | None, poll_s: float, batch_slots: int, run_timeout_s: float | None,
               energy: bool, progress: bool) -> pd.DataFrame:
    """:func:`run_sweep` once the plan is made and the folder locked: the runs, the windows, the tables."""
    store = RecordStore(out)
    store.prepare()
    settings = WorkerSettings(inflight_dir=str(out / ".inflight"), plugins=tuple(plugins),
                              watch_parent=backend == "process", batch_slots=batch_slots,
                              run_timeout_s=run_timeout_s)
    ctl = plan.controllers
    manifest: dict[str, Any] = {
        "command": "evaluate", "status": "running", "started": started, "controllers": ctl,
        "key_version": KEY_VERSION, "config_hash": plan.config_hash, "setup_hash": plan.setup_hash,
        "inputs": {c: recorded_inputs((plan.inputs or {}).get(c, ())) for c in ctl},
        "describe": plan.describe,
        "configs": {c: recorded_config(plan.cfgs[c].to_dict()) for c in ctl}, "controller_options": plan.options,
        "scenarios": plan.scenarios, "seeds": plan.seeds, "n_events": len(plan.events),
        "n_ngsim_events": plan.n_ngsim_events, "n_stress_events": len(plan.events) - plan.n_ngsim_events,
        "event_ids": [e.event_id for e in plan.events], "data": dict(data_info or {}), "max_steps": max_steps,
        "case2": plan.case2, "trace_events": plan.trace_events, "backend": backend, "workers": workers,
        "batch_slots": batch_slots, "run_timeout_s": run_timeout_s, "energy": energy,
        "max_tasks_per_child": max_tasks_per_child,
        "ray_address": os.environ.get("RAY_ADDRESS") if backend == "ray" else None, "plugins": list(plugins),
        "code_version": code_version(), "versions": versions(), "machine": machine(), "n_tasks": len(plan.tasks),
    }
    if tables_dir != out:
        manifest["view_of"] = str(out)
    tables_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(tables_dir / "sweep.json", manifest)

    prog = Progress()
    executor = Executor(backend, workers, settings, max_tasks_per_child, max_attempts, poll_s)
    restore = interruptible()
    case_tasks: list[Task] = []
    try:
        n_resumed = run_tasks(plan.tasks, store, executor, prog, retry_failed=retry_failed, desc="evaluate",
                              progress=progress, smoothing=0.05)
        if companions and len(ctl) > 1:
            case_tasks = companion_tasks(plan, store.read, max_cases_per_controller)
            run_tasks(case_tasks, store, executor, prog, retry_failed=retry_failed, desc="collision cases",
                      progress=progress)
    finally:
        restore()
        executor.close()
        if (out / ".inflight").is_dir():
            for p in (out / ".inflight").iterdir():
                p.unlink(missing_ok=True)

    tables = collect(out, plan.tasks, case_tasks)
    df = tables["results"]
    n_failed = len(tables["failed"])
    summary = {"n_tasks": len(plan.tasks), "n_ok": len(tables["runs"]), "n_failed": n_failed,
               "n_resumed": n_resumed, "n_adopted": store.n_adopted, "n_run_now": prog.done + prog.failed,
               "n_case_tasks": len(case_tasks),
               "n_collision_runs": int(tables["runs"]["collision"].sum()) if len(tables["runs"]) else 0,
               "wall_s": round(time.perf_counter() - t_start, 2)}
    manifest.update({"status": "complete" if n_failed == 0 else "complete_with_failures", "finished": now_iso(),
                     "summary": summary})
    atomic_write_text(tables_dir / "results.csv", df.to_csv(index=False, float_format="%.10g"))
    atomic_write_text(tables_dir / "runs.csv", tables["runs"].to_csv(index=False, float_format="%.10g"))
    atomic_write_text(tables_dir / "failed.csv", tables["failed"].to_csv(index=False))
    atomic_write_text(tables_dir / "timings.csv", tables["timings"].to_csv(index=False, float_format="%.13g"))
    atomic_write_text(tables_dir / "cases.csv", tables["cases"].to_csv(index=False))
    atomic_write_json(tables_dir / "sweep.json", manifest)
    atomic_write_text(tables_dir / "summary.md", sweep_summary_markdown(tables, manifest))
    df.attrs["summary"] = summary
    return df
