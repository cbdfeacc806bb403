"""Running tasks: a process pool (or Ray's), crash handling, progress and interruption, or the calling process.

:func:`run_pool` runs tasks in rounds of a fresh ``multiprocessing.Pool`` (spawn context, ``imap_unordered``,
``maxtasksperchild``) or ``ray.util.multiprocessing.Pool`` (joining ``RAY_ADDRESS`` when set, else a local Ray):
the code path is the same. A worker that dies is noticed (its exit code, or its in-flight note naming a process
that is gone), the pool is replaced and the unfinished tasks continue. :func:`run_inline` runs them one after the
other in the calling process instead (``akhcfs experiment``). Every finished task's record goes to ``on_record``.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from akhcfs_sumo.errors import one_line
from akhcfs_sumo.sweep.records import base_record
from akhcfs_sumo.sweep.tasks import SweepError, Task
from akhcfs_sumo.sweep.worker import (
    WorkerSettings,
    batchable,
    close_backends,
    execute_chunk,
    init_worker,
    run_chunk_in_process,
)

BACKENDS = ("process", "ray")
"""Supported execution backends of a pool."""


def make_chunks(tasks: Sequence[Task], slots: int, workers: int, solo: set[str] | None = None) -> list[list[Task]]:
    """Split tasks into the units a worker runs at once: batches of one controller configuration, or single tasks.

    Runs of the same controller, options, configuration and energy setting go together in chunks of ``2 * slots``
    to ``4 * slots`` (long chunks keep the batch full; shorter ones when there are few tasks per worker, so the
    workers stay evenly loaded); companion windows, the tasks in ``solo`` (those whose worker died
    under them once) and everything when ``slots <= 1`` run one per chunk.

    With several workers the final ``2 * workers * slots`` runs handed out (the end of the last chunks, split
    where a chunk holds more) are cut into chunks of ``slots`` runs: the workers run out of work at nearly the same
    time instead of one of them finishing a long last chunk alone (the pool hands chunks out in list order).
    """
    solo = solo or set()
    groups: dict[tuple[Any, ...], list[Task]] = {}
    chunks: list[list[Task]] = []
    for t in tasks:
        if slots <= 1 or not batchable(t) or t.key in solo:
            chunks.append([t])
        else:
            groups.setdefault(batch_key(t), []).append(t)
    n_batch = sum(len(g) for g in groups.values())
    size = max(1, min(4 * slots, max(2 * slots, -(-n_batch // (2 * max(workers, 1))))))
    batched: list[list[Task]] = []
    for g in groups.values():
        batched += [g[i:i + size] for i in range(0, len(g), size)]
    if workers > 1:  # the last 2 * workers * slots runs, whatever chunks they were in, in chunks of slots
        tail: list[list[Task]] = []
        budget = 2 * workers * slots
        while batched and budget > 0:
            last = batched.pop()
            cut = max(0, len(last) - budget)  # the chunk's first runs stay a chunk when only its end is needed
            if cut:
                batched.append(last[:cut])
            seg = last[cut:]
            budget -= len(seg)
            if tail and batch_key(tail[0][0]) == batch_key(seg[0]):  # one configuration over two chunks: rejoined
                seg += tail.pop(0)
            tail.insert(0, seg)
        batched += [seg[i:i + slots] for seg in tail for i in range(0, len(seg), slots)]
    return chunks + batched


def batch_key(t: Task) -> tuple[Any, ...]:
    """What tasks sharing a batch have in common: controller, options, configuration and energy setting."""
    return t.controller, t.controller_options, t.config_hash, t.energy


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc; signal 0 elsewhere)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _dead_inflight(inflight: Path | None) -> dict[int, str]:
    """Workers noted in ``inflight`` whose process is gone: pid -> the key they were running (files removed)."""
    out: dict[int, str] = {}
    if inflight is None or not inflight.is_dir():
        return out
    for p in inflight.iterdir():
        if not p.name.isdigit():
            continue
        pid = int(p.name)
        if not _alive(pid):
            try:
                out[pid] = p.read_text().strip()
            except OSError:
                out[pid] = ""
            p.unlink(missing_ok=True)
    return out


def _kill_hung(inflight: Path | None, settings: WorkerSettings) -> dict[int, tuple[list[str], float]]:
    """Kill the workers whose in-flight note has not changed for longer than their limit: pid -> (keys, limit).

    A note is refreshed whenever a run of the worker's chunk finishes; the limit is ``run_timeout_s`` for a single
    run and ``run_timeout_s`` times the runs stepped together for a batch (each of them progresses at that rate).
    """
    out: dict[int, tuple[list[str], float]] = {}
    if inflight is None or settings.run_timeout_s is None or not inflight.is_dir():
        return out
    now = time.time()
    for p in inflight.iterdir():
        if not p.name.isdigit():
            continue
        try:
            keys = [k for k in p.read_text().splitlines() if k]
            age = now - p.stat().st_mtime
        except OSError:
            continue
        limit = settings.run_timeout_s * (min(settings.batch_slots, len(keys)) if len(keys) > 1 else 1)
        if keys and age > limit and _alive(int(p.name)):
            try:
                os.kill(int(p.name), signal.SIGKILL)
            except OSError:
                continue
            out[int(p.name)] = (keys, limit)
    return out


def _pool_crashes(pool: Any, seen: dict[int, Any]) -> list[tuple[int, int]]:
    """(pid, exit code) of multiprocessing pool workers that exited abnormally since the last call."""
    procs = getattr(pool, "_pool", None)
    if not isinstance(procs, list):
        return []
    for p in procs:
        if getattr(p, "pid", None) is not None:
            seen.setdefault(p.pid, p)
    out = []
    for pid, p in list(seen.items()):
        code = p.exitcode
        if code is not None:
            del seen[pid]
            if code != 0:
                out.append((pid, code))
    return out


class RayContext:
    """Ray lifecycle of one sweep: join ``RAY_ADDRESS`` when set, else start (and later stop) a local Ray."""

    def __init__(self, workers: int) -> None:
        """Join or start Ray with at least ``workers`` CPUs; SweepError if Ray is missing or too small."""
        try:
            import ray  # deferred: Ray is an optional extra, needed only for the ray backend
        except ImportError:
            raise SweepError("backend 'ray' needs Ray: pip install 'akhcfs-sumo[ray]' (or pip install 'ray>=2.9')"
                             ) from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            addr = os.environ.get("RAY_ADDRESS")
            try:
                if addr:
                    ray.init(address=addr, logging_level=logging.ERROR)
                else:
                    path = os.pathsep.join(p for p in sys.path if p and Path(p).is_dir())
                    ray.init(num_cpus=workers, include_dashboard=False, logging_level=logging.ERROR,
                             object_store_memory=200 * 1024 * 1024,
                             runtime_env={"env_vars": {"PYTHONPATH": path}})
                    self.started = True
            except Exception as exc:
                raise SweepError(f"could not {'join Ray at ' + addr if addr else 'start a local Ray'}: "
                                 f"{one_line(exc, 200)}") from None
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < workers:
            self.close()
            raise SweepError(f"--workers {workers}: the Ray cluster has only {cpus} CPUs")

    def pool(self, workers: int, settings: WorkerSettings, max_tasks_per_child: int | None) -> Any:
        """A ``ray.util.multiprocessing.Pool`` with the sweep's worker initializer."""
        from ray.util.multiprocessing import Pool  # deferred: Ray is an optional extra

        return Pool(processes=workers, initializer=init_worker, initargs=(settings,),
                    maxtasksperchild=max_tasks_per_child)

    def close(self) -> None:
        """Stop the local Ray this sweep started (a joined cluster is left running)."""
        if self.started:
            self.ray.shutdown()
            self.started = False


def _make_pool(backend: str, workers: int, settings: WorkerSettings, max_tasks_per_child: int | None,
               ray_ctx: RayContext | None) -> Any:
    """A pool of ``workers`` processes for ``backend``."""
    if backend == "ray":
        assert ray_ctx is not None
        return ray_ctx.pool(workers, settings, max_tasks_per_child)
    ctx = mp.get_context("spawn")
    return ctx.Pool(processes=workers, initializer=init_worker, initargs=(settings,),
                    maxtasksperchild=max_tasks_per_child)


@dataclass
class Progress:
    """Counters shown on the progress bar and returned in the summary."""

    done: int = 0
    failed: int = 0
    collisions: int = 0
    crashes: int = 0
    bar: Any = None

    def update(self, rec: dict[str, Any]) -> None:
        """Count a finished task's record and advance the bar."""
        if rec.get("status") == "ok":
            self.done += 1
            if rec.get("mode") == "run" and (rec.get("run") or {}).get("collision"):
                self.collisions += 1
        else:
            self.failed += 1
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed, collisions=self.collisions, refresh=False)


def interruptible() -> Callable[[], None]:
    """Turn SIGTERM into KeyboardInterrupt while the sweep runs; returns the restorer.

    Only where SIGTERM still has its default action and in the main thread: a caller that handles SIGTERM itself
    (the ``akhcfs`` command line turns it into a clean stop, exit 143) keeps its handler.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    if signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None):
        return lambda: None

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt("SIGTERM")

    old = signal.signal(signal.SIGTERM, on_term)

    def restore() -> None:
        signal.signal(signal.SIGTERM, old)

    return restore


def run_pool(tasks: Sequence[Task], *, backend: str, workers: int, settings: WorkerSettings,
             max_tasks_per_child: int | None, max_attempts: int, on_record: Callable[[dict[str, Any]], None],
             ray_ctx: RayContext | None, poll_s: float = 1.0) -> None:
    """Run ``tasks`` in rounds of a fresh pool until each has a record (ok or failed).

    A round ends when every task of it returned, or when a worker died (a pool worker exiting abnormally, a
    worker's in-flight note naming a process that is gone, a Ray actor error): the pool is then terminated and the
    unfinished tasks start again in a new round. A task whose worker died under it (known from that worker's
    in-flight note) counts an attempt; after ``max_attempts`` it is recorded as failed. Three rounds in a row that
    lose workers without finishing or attributing anything raise :class:`SweepError` (the tasks stay pending).
    """
    pending: dict[str, Task] = {t.key: t for t in tasks}
    attempts: Counter[str] = Counter()
    solo: set[str] = set()
    timed_out: dict[str, float] = {}  # key of a single run whose worker was killed as hung -> the limit [s]
    barren = 0
    inflight = Path(settings.inflight_dir) if settings.inflight_dir else None
    while pending:
        if inflight is not None:
            inflight.mkdir(parents=True, exist_ok=True)
            for p in inflight.iterdir():
                p.unlink(missing_ok=True)
        pool = _make_pool(backend, workers, settings, max_tasks_per_child, ray_ctx)
        crashed: list[str] = []
        lost: set[str] = set()
        progress = 0
        seen: dict[int, Any] = {}
        try:
            chunks = make_chunks(list(pending.values()), settings.batch_slots, workers, solo)
            it = pool.imap_unordered(execute_chunk, chunks, chunksize=1)
            got = 0
            last_check = last_progress = time.monotonic()
            while got < len(chunks):
                try:
                    recs = it.next(timeout=poll_s)
                except StopIteration:
                    break
                except (mp.TimeoutError, TimeoutError):
                    recs = None
                if recs is not None:
                    got += 1
                    last_progress = time.monotonic()
                    if isinstance(recs, BaseException) or not isinstance(recs, list):  # Ray: a lost task
                        crashed.append(f"worker error: {one_line(recs, 200)}")
                        time.sleep(0.2)  # let the dead process be reaped before looking at the notes
                        lost |= _keys(_dead_inflight(inflight))
                        break
                    for rec in recs:
                        if rec.get("key") in pending:
                            pending.pop(rec["key"])
                            progress += 1
                            on_record(rec)
                    if time.monotonic() - last_check < 5.0:
                        continue
                last_check = time.monotonic()
                hung = _kill_hung(inflight, settings)
                for keys, limit in hung.values():
                    if len(keys) == 1:
                        timed_out[keys[0]] = limit
                    else:  # a batch made no progress: its runs go alone, and the hung one is found then
                        solo.update(keys)
                if hung:
                    time.sleep(0.2)  # let the killed processes be reaped before looking at the notes
                if inflight is not None and any(p.name.isdigit() for p in inflight.iterdir()):
                    last_progress = time.monotonic()  # workers are running tasks (a hung one is stopped above)
                stall = max(120.0, settings.run_timeout_s or 0.0)
                if settings.run_timeout_s is not None and time.monotonic() - last_progress > stall:
                    crashed.append(f"no worker started or finished a task for {stall:.0f} s")
                    break
                dead_codes = _pool_crashes(pool, seen)
                dead_keys = _dead_inflight(inflight)
                if dead_codes or dead_keys:
                    crashed += [f"worker {pid} exited with code {code}" for pid, code in dead_codes]
                    crashed += [f"worker {pid} died" for pid in dead_keys if pid not in dict(dead_codes)]
                    lost |= _keys(dead_keys)
                    break
        finally:
            try:
                pool.terminate()
                if backend == "process":
                    pool.join()
            except Exception:  # the pool is being discarded either way
                pass
        if not crashed:
            if not pending:
                break
            barren += 1  # the iterator ended without every result and without a crash: try again
        lost &= set(pending)
        solo |= lost  # run alone from now on: a batch that dies does not take its neighbours down again
        for k in sorted(lost & set(timed_out)):
            t = pending.pop(k)
            rec = base_record(t)
            rec.update({"status": "failed", "reason": f"timed out: the run made no progress for {timed_out[k]:.0f} s "
                        "(the sweep's run timeout); its worker was stopped and the sweep went on"})
            on_record(rec)
        lost -= set(timed_out)
        for k in sorted(lost):
            attempts[k] += 1
            if attempts[k] >= max_attempts:
                t = pending.pop(k)
                rec = base_record(t)
                rec.update({"status": "failed", "attempts": attempts[k],
                            "reason": f"the worker process died while running this task ({attempts[k]} attempts; "
                                      f"last: {crashed[0] if crashed else 'no exit code'})"})
                on_record(rec)
        if crashed:
            barren = 0 if (progress or lost) else barren + 1
        if barren >= 3 and pending:
            raise SweepError(f"worker processes keep dying without finishing or naming any task ("
                             f"{'; '.join(crashed[:2]) or 'no exit code'}); {len(pending)} runs left pending, "
                             "nothing recorded as failed (a pool started from an unguarded __main__? out of memory?)")


def _keys(notes: dict[int, str]) -> set[str]:
    """The task keys of in-flight notes (a note lists its chunk's keys, one per line)."""
    return {k for text in notes.values() for k in text.splitlines() if k}


def run_inline(tasks: Sequence[Task], on_record: Callable[[dict[str, Any]], None], slots: int = 1) -> None:
    """Run ``tasks`` in this process (batched ``slots`` at a time); the first failing run raises.

    Nothing is recorded for a failing run. The process's SUMO simulation is closed at the end, as after a run of
    the pool.
    """
    try:
        for chunk in make_chunks(tasks, slots, 1):
            for rec in run_chunk_in_process(chunk, slots):
                on_record(rec)
    finally:
        close_backends()


@dataclass
class Executor:
    """How tasks run: ``inline`` (this process, errors raise), ``process`` or ``ray`` (a pool; failures recorded).

    A Ray context is started on the first tasks that need it and stopped by :meth:`close`.
    """

    backend: str
    workers: int = 1
    settings: WorkerSettings = field(default_factory=WorkerSettings)
    max_tasks_per_child: int | None = 1000
    max_attempts: int = 3
    poll_s: float = 1.0
    ray_ctx: RayContext | None = None

    def run(self, tasks: Sequence[Task], on_record: Callable[[dict[str, Any]], None]) -> None:
        """Run ``tasks``, passing every finished task's record to ``on_record``."""
        if self.backend == "inline":
            run_inline(tasks, on_record, self.settings.batch_slots)
            return
        if self.backend == "ray" and self.ray_ctx is None:
            self.ray_ctx = RayContext(self.workers)
        run_pool(tasks, backend=self.backend, workers=self.workers, settings=self.settings,
                 max_tasks_per_child=self.max_tasks_per_child, max_attempts=self.max_attempts, on_record=on_record,
                 ray_ctx=self.ray_ctx, poll_s=self.poll_s)

    def close(self) -> None:
        """Stop the local Ray this executor started (a joined cluster is left running)."""
        if self.ray_ctx is not None:
            self.ray_ctx.close()
