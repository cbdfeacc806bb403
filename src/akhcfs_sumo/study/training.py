"""The study's trainings: each one :class:`akhcfs_sumo.train.Trainer` in ``<out>/train/<name>/``, resumable.

A training is done when its folder has a ``train.json`` for the same hyperparameters (compared by
:func:`akhcfs_sumo.train.hparams_hash`: a record made before ``train.agent`` existed is a ``td3`` training) and
at least ``total_steps`` transitions; an interrupted one (``trainer_state.json`` without a finished ``train.json``) is
resumed exactly (``Trainer.resume``); a folder holding a training with other hyperparameters is refused. With
``workers > 1`` the trainings run side by side in worker processes (spawn; one torch thread each, as
``akhcfs train`` asks with :func:`~akhcfs_sumo.agents.td3.configure_torch`); the sweep's ``--backend`` does not
apply to them.
"""

from __future__ import annotations

import contextlib
import json
import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any

from akhcfs_sumo.agents.td3 import configure_torch
from akhcfs_sumo.config import build_config
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import Terminated, UserError
from akhcfs_sumo.study.plan import StudySettings, TrainingSpec, train_config
from akhcfs_sumo.train import Trainer, hparams_hash


def finished(out: Path, trainer: Trainer) -> bool:
    """Whether ``out`` holds this training, finished; UserError if it holds another one."""
    rec_p = out / "train.json"
    if not rec_p.is_file():
        return False
    rec = json.loads(rec_p.read_text())
    if hparams_hash(rec.get("hyperparameters") or {}) != hparams_hash(json.loads(json.dumps(trainer.hparams,
                                                                                           default=str))):
        raise UserError(f"{out} holds a training with other hyperparameters; use another --out (or delete it)")
    return int(rec.get("env_steps", 0)) >= trainer.tcfg.total_steps


def _trainer(settings: StudySettings, spec: TrainingSpec, out: Path, data: str | None, progress: bool) -> Trainer:
    """The trainer of one training (nothing trained yet)."""
    return Trainer(train_config(settings, spec), build_config(None, None, []), load_data(data), out,
                   progress=progress)


def summary(spec: TrainingSpec, out: Path, trainer: Trainer, skipped: bool, wall_s: float) -> dict[str, Any]:
    """What the study records of a finished training (from its ``train.json``)."""
    rec = json.loads((out / "train.json").read_text())
    tcfg = trainer.tcfg
    return {"name": spec.name, "seed": spec.seed, "agent": spec.agent, "skipped": skipped,
            "env_steps": rec.get("env_steps"),
            "total_steps": tcfg.total_steps, "policy_delay": tcfg.td3.policy_delay,
            "train_wall_s": rec.get("wall_s"), "wall_s": round(wall_s, 2),
            "best_eval": rec.get("best_eval"), "last_eval": {k: (rec.get("last_eval") or {}).get(k) for k in (
                "env_steps", "eval_collisions", "eval_runs", "eval_mean_return")}}


def train_one(settings: StudySettings, spec: TrainingSpec, out_dir: str, data: str | None = None,
              progress: bool = False, stop_file: str | None = None) -> dict[str, Any]:
    """Run (or resume, or skip) one training; its :func:`summary` (``skipped`` True if it was already done).

    ``stop_file``: if it exists when the training would start, the study is being stopped: raise
    :class:`~akhcfs_sumo.errors.Terminated` at once (a worker that picks a queued training up after the stop).
    """
    if stop_file is not None and Path(stop_file).exists():
        raise Terminated()
    configure_torch(threads=1, flush_denormal=True)  # tiny networks: one thread is fastest (docs/td3.md)
    out = Path(out_dir)
    trainer = _trainer(settings, spec, out, data, progress)
    skipped = finished(out, trainer)
    t0 = time.perf_counter()
    if not skipped:
        if (out / "trainer_state.json").is_file():
            trainer.resume()
        trainer.train()
    return summary(spec, out, trainer, skipped, time.perf_counter() - t0)


def describe(s: dict[str, Any]) -> str:
    """One progress line for a finished training."""
    b = s.get("best_eval") or {}
    what = "already trained" if s["skipped"] else f"trained in {s['wall_s']:.0f} s"
    agent = "" if s.get("agent", "td3") == "td3" else f"{s['agent']}, "
    return (f"study: train {s['name']} ({agent}seed {s['seed']}, policy_delay {s['policy_delay']}): {what}, "
            f"{s['env_steps']} transitions; best held-back evaluation at {b.get('env_steps')} "
            f"({b.get('eval_collisions', math.nan):.0f} collisions, return {b.get('eval_mean_return', math.nan):.1f})")


STOP_FILE = ".stop"
"""written into the trainings' folder while a study stops (:func:`train_one` then starts nothing)"""


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Send SIGTERM to the pool's worker processes (each running training then saves a checkpoint and stops)."""
    procs = getattr(pool, "_processes", None) or {}  # the executor's own pid -> process map (no public accessor)
    for proc in list(procs.values()):
        with contextlib.suppress(OSError, AttributeError, TypeError):
            os.kill(proc.pid, signal.SIGTERM)


def run_trainings(settings: StudySettings, specs: Sequence[TrainingSpec], train_root: Path, workers: int,
                  data: str | None = None, progress: bool = True,
                  log: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Every training of ``specs`` under ``train_root/<name>``, ``workers`` at a time; their summaries in order."""
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for spec in specs:  # the finished ones here, without starting a worker
        out = train_root / spec.name
        trainer = _trainer(settings, spec, out, data, False)
        if finished(out, trainer):
            results[spec.name] = summary(spec, out, trainer, True, 0.0)
            log(describe(results[spec.name]))
        else:
            todo.append(spec)
    if workers <= 1 or len(todo) <= 1:
        for spec in todo:
            log(f"study: train {spec.name} ...")
            results[spec.name] = train_one(settings, spec, str(train_root / spec.name), data, progress)
            log(describe(results[spec.name]))
        return [results[s.name] for s in specs]
    ctx = multiprocessing.get_context("spawn")
    n = min(workers, len(todo))
    stop = train_root / STOP_FILE
    stop.unlink(missing_ok=True)
    pool = ProcessPoolExecutor(max_workers=n, mp_context=ctx)
    try:
        futures: dict[Future[dict[str, Any]], str] = {
            pool.submit(train_one, settings, spec, str(train_root / spec.name), data, False, str(stop)): spec.name
            for spec in todo}
        log(f"study: training {', '.join(s.name for s in todo)} ({n} at a time, in worker processes)")
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                s = f.result()
                results[s["name"]] = s
                log(describe(s))
    except BaseException:
        # Ctrl-C reaches the workers by the terminal; SIGTERM (or an error here) only this process: pass it on, so
        # that every running training saves its checkpoint and stops now, instead of the pool waiting for them to end;
        # the stop file keeps a worker from starting a training already handed to the pool's queue
        stop.write_text("stopping\n")
        _stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        stop.unlink(missing_ok=True)
    return [results[s.name] for s in specs]
