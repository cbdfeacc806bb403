"""The evaluation sweep (``akhcfs evaluate``) and the resumable runner under ``akhcfs experiment``.

Every (controller, scenario, event, seed) is one independent task, run in worker processes (``multiprocessing`` or
Ray) or in the calling process; each finished run's record is written atomically under its content key, failed
runs are recorded and retried, a second phase re-runs the other controllers on every collision, and the tables are
built from the records only. The runner, its outputs and the package's modules in the order the data flows:
docs/sweep.md, section "The sweep package (`akhcfs_sumo.sweep`)".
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
