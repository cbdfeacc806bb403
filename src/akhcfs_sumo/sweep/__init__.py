"""The evaluation sweep (``akhcfs evaluate``) and the resumable runner under ``akhcfs experiment``.

Every (controller, scenario, event, seed) is one independent task. Tasks run in worker processes -- one libsumo
simulation per process, one torch thread in every worker (which loads torch only to read a policy file) -- through
the standard library's ``multiprocessing.Pool`` (spawn context, ``imap_unordered``, ``maxtasksperchild``) or, with
backend ``ray``, ``ray.util.multiprocessing.Pool`` (joining ``RAY_ADDRESS`` when set, else a local Ray); the code
path is the same.
The single-controller experiment runs the same tasks in the calling process.

Each finished run's record is written atomically by the parent to ``<out>/runs/<key>.json`` (key: controller,
scenario, event id, seed, the event's content hash and the controller's content hash: its configuration, options
and the digests of every file it reads, :mod:`~akhcfs_sumo.sweep.keys`): the per-follower rows (the metrics of
:mod:`akhcfs_sumo.metrics` plus string stability, energy, leader speeds, avoidability on stress events), the run
info, SUMO's fuel/CO2 per vehicle, and what the report needs beyond the table (for a collision the last 50 steps
of the colliding vehicle, its predecessor and the one ahead of that; for the Case-2 event the last follower's speed
trace). A rerun skips finished runs; an interrupted sweep (Ctrl-C, SIGTERM, a killed parent or worker) resumes,
and its final tables equal an uninterrupted sweep's: they are built from the records of the task list only,
sorted, with no wall-time columns (those are in ``timings.csv``). A run that fails (SUMO error, non-finite state,
exception, a worker process that died under it ``max_attempts`` times) is written to ``<out>/failed/<key>.json``
with its reason; the sweep goes on, the summary says so, and the next run of the same sweep retries it.

After the runs, a second phase re-runs, for every collision (up to ``max_cases_per_controller`` per controller),
each *other* controller on the same event, scenario and seed and keeps the same vehicles over the same steps
(``<out>/cases/``), so the report can put the collision beside the other controllers "at the same step" (Fig. 12).

Outputs (``<out>/``): ``results.csv`` (one row per follower of every run), ``runs.csv`` (one row per run),
``failed.csv``, ``timings.csv`` (wall times, worker memory), ``cases.csv`` (the companion windows), ``sweep.json``
(provenance: configs and their hashes, seeds, code and data versions, machine) and ``summary.md``.
``akhcfs report`` turns them into the paper's tables and figures.

Modules, in the order the data flows: :mod:`~akhcfs_sumo.sweep.keys` (what a key is made of: the files a
controller reads, their digests), :mod:`~akhcfs_sumo.sweep.tasks` (the plan: tasks, keys, validation),
:mod:`~akhcfs_sumo.sweep.case2` (the Case-2 event rule), :mod:`~akhcfs_sumo.sweep.worker` (one task in a worker),
:mod:`~akhcfs_sumo.sweep.records` (what a record holds, the column lists), :mod:`~akhcfs_sumo.sweep.pool`
(process pool / Ray, crashes, interruption, in-process), :mod:`~akhcfs_sumo.sweep.results` (records on disk and
the tables; :mod:`~akhcfs_sumo.sweep.legacy`: records of the old key form), :mod:`~akhcfs_sumo.sweep.scope` and
:mod:`~akhcfs_sumo.sweep.folder` (a folder's scope, what a run does with the folder, sub-scope views),
:mod:`~akhcfs_sumo.sweep.lock` (one writer per folder), :mod:`~akhcfs_sumo.sweep.summary` (the summary pages)
and :mod:`~akhcfs_sumo.sweep.runner` (the resumable runner and :func:`run_sweep`).
"""

from akhcfs_sumo.sweep.case2 import case2_event
from akhcfs_sumo.sweep.pool import BACKENDS
from akhcfs_sumo.sweep.records import (
    EXPERIMENT_COLUMNS,
    RESULTS_COLUMNS,
    RUNS_COLUMNS,
    collision_follower,
    collision_window,
    energy_rows,
    run_record,
    string_stability,
    trace_window,
)
from akhcfs_sumo.sweep.results import collect, load_tables, read_record
from akhcfs_sumo.sweep.runner import check_writable, run_sweep
from akhcfs_sumo.sweep.tasks import Plan, SweepError, Task, event_digest, plan_sweep, select_events, task_key
from akhcfs_sumo.sweep.worker import WorkerSettings, execute_task

__all__ = [
    "BACKENDS", "EXPERIMENT_COLUMNS", "RESULTS_COLUMNS", "RUNS_COLUMNS", "Plan", "SweepError", "Task",
    "WorkerSettings", "case2_event", "check_writable", "collect", "collision_follower", "collision_window",
    "energy_rows", "event_digest", "execute_task", "load_tables", "plan_sweep", "read_record", "run_record",
    "run_sweep", "select_events", "string_stability", "task_key", "trace_window",
]
