"""The worker side of the sweep: one task in, its record out.

:func:`execute_task` is what the pools map over (a failing run becomes a ``failed`` record), :func:`run_in_process`
runs a task in the calling process and lets its errors through, :func:`init_worker` is the pool initializer; torch
is loaded only where a controller reads a policy file. Seeding and torch's settings: docs/sweep.md, section "The
worker side (`akhcfs_sumo.sweep.worker`)".
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import random
import resource
import signal
import sys
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config, config_hash
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.errors import one_line
from akhcfs_sumo.jit import warm_up
from akhcfs_sumo.provenance import code_version
from akhcfs_sumo.sim.backend import Backend, make_backend
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS, Job, run_batch
from akhcfs_sumo.sim.cosim import libsumo_module, road_length
from akhcfs_sumo.sim.run import RunResult, has_head_jump, run_event
from akhcfs_sumo.sweep.records import base_record, run_record, trace_window
from akhcfs_sumo.sweep.tasks import Task, import_plugins


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker process is set up with (passed to the pool initializer and carried by the sweep)."""

    inflight_dir: str | None = None
    """folder where each worker notes the key it is running (``<pid>`` files), to attribute a worker's death"""
    plugins: tuple[str, ...] = ()
    """modules to import in every worker (e.g. ones that register extra controllers)"""
    watch_parent: bool = False
    """exit when the parent process dies (process backend: orphaned pool workers would otherwise linger)"""
    torch_threads: int = 1
    """torch threads in every worker (``OMP_NUM_THREADS`` and friends; ``torch.set_num_threads`` if it is loaded)"""
    ignore_sigint: bool = True
    """ignore Ctrl-C in the worker (the parent handles it and terminates the pool)"""
    batch_slots: int = DEFAULT_SLOTS
    """runs stepped together in one SUMO simulation (:mod:`akhcfs_sumo.sim.batch`); 1 runs each task alone"""
    run_timeout_s: float | None = 600.0
    """a worker none of whose runs finished for this long (times the runs it steps together) is hung: the parent
    kills it and records its run as failed (None: never)"""


_WORKER: dict[str, Any] = {"init": False, "tasks": 0, "backends": {}, "code_version": None, "warm": set()}
"""This process's worker state: set up or not, tasks run, the SUMO backend per config hash, the code version."""


def _watch_parent(ppid: int) -> None:
    """Exit this process (status 3) as soon as its parent is gone."""
    while True:
        time.sleep(1.0)
        if os.getppid() != ppid:
            os._exit(3)


def init_worker(settings: WorkerSettings) -> None:
    """Pool initializer: ignore Ctrl-C (the parent handles it), one torch thread, plugins, parent watchdog.

    It also does the process's one-time set-up that every run needs (importing libsumo, numba's compiler target:
    :func:`akhcfs_sumo.jit.warm_up`), so that no run's recorded wall time carries it: about 1 s per worker here.
    """
    if _WORKER["init"]:
        return
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(settings.torch_threads))
    if settings.ignore_sigint:
        with contextlib.suppress(ValueError):  # not the main thread (some Ray actors): nothing to do
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    import_plugins(settings.plugins)
    torch = sys.modules.get("torch")  # loaded already (e.g. by a plugin): set it up now
    if torch is not None:
        torch.set_num_threads(settings.torch_threads)
    if settings.watch_parent:
        threading.Thread(target=_watch_parent, args=(os.getppid(),), name="akhcfs-parent-watchdog",
                         daemon=True).start()
    with contextlib.suppress(Exception):  # a missing libsumo is reported by the run that needs it, clearly
        libsumo_module()
    warm_up()
    _WORKER["settings"] = settings
    _WORKER["init"] = True


@contextlib.contextmanager
def _inflight(settings: WorkerSettings | None, key: str) -> Iterator[None]:
    """Note the key(s) this worker runs while the block runs, then remove the note (best effort, where the folder is).

    An idle worker must have no note: the parent stops workers whose note has gone stale, and a worker stopped
    while it waits on the task queue (holding the queue's read lock) would leave the pool unable to hand out a task
    or to terminate.
    """
    d = Path(settings.inflight_dir) if settings is not None and settings.inflight_dir else None
    if d is not None and d.is_dir():
        p, tmp = d / str(os.getpid()), d / f".{os.getpid()}.tmp"
        with contextlib.suppress(OSError):
            tmp.write_text(key)
            os.replace(tmp, p)
    try:
        yield
    finally:
        if d is not None:
            with contextlib.suppress(OSError):
                (d / str(os.getpid())).unlink()


def _touch_inflight(settings: WorkerSettings | None) -> None:
    """Refresh this worker's in-flight note (a heartbeat: a run of its chunk just finished)."""
    if settings is None or not settings.inflight_dir:
        return
    with contextlib.suppress(OSError):
        os.utime(Path(settings.inflight_dir) / str(os.getpid()))


def _rss_mb() -> tuple[float, float]:
    """(current RSS, peak RSS) of this process [MiB]."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    cur = math.nan
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    cur = int(line.split()[1]) / 1024.0
                    break
    except OSError:
        pass
    return cur, peak


def task_rng_seed(task: Task) -> int:
    """A 32-bit seed of the run (controller, scenario, event, seed): global RNGs are seeded with it per task."""
    raw = f"{task.controller}|{task.scenario}|{task.event.event_id}|{task.seed}".encode()
    return int.from_bytes(hashlib.sha256(raw).digest()[:4], "little")


def seed_torch(seed: int) -> None:
    """Seed torch's global generator if torch is loaded in this process (no run needs torch otherwise)."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(seed)


def seed_globals(seed: int) -> None:
    """Seed Python's, numpy's and (if loaded) torch's global generators: a run never depends on what ran before."""
    random.seed(seed)
    np.random.seed(seed)
    seed_torch(seed)


def _backend_for(cfg: Config, energy: bool = True) -> Backend:
    """This process's SUMO backend for ``cfg``, reading fuel and CO2 with ``energy`` (one simulation, reloaded)."""
    h = (config_hash(cfg), energy)
    cache = _WORKER["backends"]
    if h not in cache:
        cache.clear()  # the simulation is reloaded with the new configuration at the next reset
        cache[h] = make_backend("sumo", cfg, emissions=energy)
    backend: Backend = cache[h]
    return backend


def close_backends() -> None:
    """Close this process's SUMO simulation (the next task starts it again)."""
    cache = _WORKER["backends"]
    for b in cache.values():
        b.close()
    cache.clear()


def _controller(task: Task) -> Any:
    """A fresh controller of the task, with the global generators seeded for the run first."""
    seed = task_rng_seed(task)
    seed_globals(seed)
    controller = make_controller(task.controller, task.cfg, **dict(task.controller_options))
    seed_torch(seed)  # the controller may have loaded torch just now (reading its policy file)
    return controller


def _warm_controller(task: Task) -> None:
    """Build the task's controller once per process and configuration before any of its runs is timed.

    The first build in a process pays one-time imports (torch, to read a policy file: about 1.5 s here) that no
    later build pays; done here, no run's recorded wall time carries them. A controller that cannot be built
    fails in its run, which records the error.
    """
    key = (task.controller, task.config_hash, task.controller_options)
    if key in _WORKER["warm"]:
        return
    _WORKER["warm"].add(key)
    with contextlib.suppress(Exception):
        _controller(task)


def _max_steps(task: Task) -> int | None:
    """The task's step limit (a window task stops at its window's end)."""
    max_steps = task.max_steps
    if task.mode == "window" and task.window is not None:
        max_steps = int(task.window["end"]) if max_steps is None else min(max_steps, int(task.window["end"]))
    return max_steps


def _compute(task: Task) -> tuple[dict[str, Any], float]:
    """The run itself and everything computed from its trace: (the record, the run's wall time [s])."""
    controller = _controller(task)
    backend = _backend_for(task.cfg, task.energy)
    res = run_event(task.event, task.scenario, controller, task.cfg, seed=task.seed, backend=backend,
                    road=road_length(), max_steps=_max_steps(task))
    return _record_of(task, res), res.wall_s


def _record_of(task: Task, res: RunResult) -> dict[str, Any]:
    """A finished run's record (FloatingPointError if its trace holds a non-finite value)."""
    tr, ev, cfg = res.trace, task.event, task.cfg
    for name in ("x", "v", "a"):
        arr = getattr(tr, name)
        bad = ~np.isfinite(arr)
        if bad.any():
            k, i = (int(j) for j in np.argwhere(bad)[0])
            raise FloatingPointError(f"non-finite {name} of vehicle {i} at step {k}")
    rec = base_record(task)
    if task.mode == "window":
        w = task.window or {}
        rec["window"] = trace_window(tr, int(w["start"]), int(w["end"]), list(w["vehicles"]), task.scenario)
        rec["window"]["of"] = w.get("of", "")
        rec["run"] = {"steps": res.steps, "collision": res.collision, "collision_step": res.collision_step}
        return rec
    rec.update(run_record(res, ev, cfg, stress=task.stress, keep_trace=task.keep_trace))
    if res.extras.get("decisions"):  # AK-HCFS decision trace (controller option trace_decisions)
        rec["decisions"] = list(res.extras["decisions"])
    return rec


def _failed(task: Task, exc: BaseException) -> dict[str, Any]:
    """The ``failed`` record of a task whose run raised ``exc``."""
    tb = traceback.format_exception(type(exc), exc, exc.__traceback__, limit=8)
    lines = "".join(tb).strip().splitlines()
    rec = base_record(task)
    rec.update({"status": "failed", "reason": one_line(f"{type(exc).__name__}: {exc}", 400), "traceback": lines[-12:]})
    return rec


def _run(task: Task, catch: bool) -> dict[str, Any]:
    """The task's record with its ``info`` (wall times, worker, memory, code version)."""
    _WORKER["tasks"] += 1
    _warm_controller(task)
    t0 = time.perf_counter()
    run_wall: float | None = None
    try:
        rec, run_wall = _compute(task)
        rec["status"] = "ok"
    except Exception as exc:  # a failing run is recorded, the sweep goes on
        if not catch:
            raise
        rec = _failed(task, exc)
    _add_info(rec, time.perf_counter() - t0, run_wall)
    return rec


def _add_info(rec: dict[str, Any], wall_s: float, run_wall: float | None) -> None:
    """The record's ``info``: wall times, worker process, its memory and task count, the code version."""
    rss, peak = _rss_mb()
    if _WORKER["code_version"] is None:
        _WORKER["code_version"] = code_version()
    rec["info"] = {"wall_s": round(wall_s, 6), "worker_pid": os.getpid(),
                   "host": os.uname().nodename, "rss_mb": round(rss, 2), "maxrss_mb": round(peak, 2),
                   "worker_tasks": _WORKER["tasks"], "code_version": _WORKER["code_version"],
                   "finished_unix": round(time.time(), 3)}
    if run_wall is not None:
        rec["info"]["run_wall_s"] = run_wall  # the run alone (``run_event``), without controller set-up


def batchable(task: Task) -> bool:
    """Whether a task can run in a batch (a run; companion windows and events whose head jumps run alone)."""
    return task.mode == "run" and not has_head_jump(task.event)


def _run_batch(tasks: list[Task], slots: int, catch: bool) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` (one controller configuration) run ``slots`` at a time in one SUMO simulation.

    Records are yielded as their runs end (an interrupted experiment keeps them). Each record's ``info.wall_s`` is
    the batch's wall time since the previous record, shared by the runs that ended then. A run that fails on its
    own (its set-up, a non-finite trace) gets its ``failed`` record and the batch goes on; if the batch itself
    fails (SUMO, a controller raising mid-step), the tasks it had not finished run again one by one, each recording
    its own outcome (with ``catch`` False the error propagates instead).
    """
    close_backends()  # the batch network replaces the single road in this process's simulation
    finished: set[str] = set()
    errors: list[tuple[Task, BaseException]] = []
    settings = _WORKER.get("settings")

    def on_error(job: Job, exc: BaseException) -> None:
        if not catch:
            raise exc
        errors.append((job.tag, exc))

    jobs = [Job(t.event, t.scenario, t.seed, t.max_steps, t) for t in tasks]
    _warm_controller(tasks[0])  # the chunk's one configuration
    t_last = time.perf_counter()
    try:
        for job, res in run_batch(jobs, lambda j: _controller(j.tag), tasks[0].cfg, slots=slots,
                                  emissions=tasks[0].energy,
                                  on_error=on_error):
            task = job.tag
            _WORKER["tasks"] += 1
            try:
                rec = _record_of(task, res)
                rec["status"] = "ok"
            except Exception as exc:
                if not catch:
                    raise
                rec = _failed(task, exc)
            now = time.perf_counter()
            _add_info(rec, now - t_last, res.wall_s)
            t_last = now
            rec["info"]["batch_slots"] = slots
            finished.add(task.key)
            _touch_inflight(settings)
            yield rec
        for task, err in errors:
            _WORKER["tasks"] += 1
            rec = _failed(task, err)
            _add_info(rec, 0.0, None)
            finished.add(task.key)
            yield rec
    except Exception:
        if not catch:
            raise
        for t in tasks:
            if t.key not in finished:
                yield _run(t, catch)
    finally:
        close_backends()


def execute_chunk(tasks: list[Task]) -> list[dict[str, Any]]:
    """Run a chunk of tasks in this process (batched where they can be) and return their records; never raises.

    What the pools map over: the tasks of a chunk share one controller configuration (the sweep groups them).
    """
    settings = _WORKER.get("settings")
    if not _WORKER["init"]:  # called in-process (not as a pool worker): leave Ctrl-C alone
        init_worker(settings or WorkerSettings(ignore_sigint=False))
        settings = _WORKER.get("settings")
    slots = settings.batch_slots if settings is not None else DEFAULT_SLOTS
    with _inflight(settings, "\n".join(t.key for t in tasks)):
        if slots > 1 and len(tasks) > 1 and all(batchable(t) for t in tasks):
            return list(_run_batch(tasks, slots, catch=True))
        out = []
        for t in tasks:
            out.append(_run(t, catch=True))
            _touch_inflight(settings)
        return out


def run_chunk_in_process(tasks: list[Task], slots: int = DEFAULT_SLOTS) -> Iterator[dict[str, Any]]:
    """Run a chunk in the calling process, yielding each record as its run ends; errors raise (``experiment``)."""
    if slots > 1 and len(tasks) > 1 and all(batchable(t) for t in tasks):
        yield from _run_batch(tasks, slots, catch=False)
    else:
        for t in tasks:
            yield _run(t, catch=False)


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task in this process and return its record (``status`` ``ok`` or ``failed``); never raises.

    This is the function the pools map over. Called outside a pool it sets this process up as a worker first
    (leaving Ctrl-C alone).
    """
    settings = _WORKER.get("settings")
    if not _WORKER["init"]:  # called in-process (not as a pool worker): leave Ctrl-C alone
        init_worker(settings or WorkerSettings(ignore_sigint=False))
        settings = _WORKER.get("settings")
    with _inflight(settings, task.key):
        return _run(task, catch=True)


def run_in_process(task: Task) -> dict[str, Any]:
    """Run one task in the calling process, unchanged (no worker set-up); a failing run raises its error."""
    return _run(task, catch=False)
