"""The records on disk and the tables built from them.

:class:`RecordStore` owns an output folder's record folders (``runs/``, ``cases/``, ``failed/``, ``traces/``):
what is done already, where a record goes. :func:`collect` builds the sweep's tables from the records of exactly
a task list, sorted, so they do not depend on the order runs finished in, on the number of workers or on
interruptions; :func:`experiment_table` is the single-controller view of the same records;
:func:`load_tables` reads a finished sweep folder back.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.errors import one_line
from akhcfs_sumo.io import atomic_write_text, json_text
from akhcfs_sumo.sweep.legacy import LegacyCheck
from akhcfs_sumo.sweep.records import (
    DECISION_COLUMNS,
    EXPERIMENT_COLUMNS,
    RESULTS_COLUMNS,
    RUNS_COLUMNS,
    SCHEMA,
    SORT_KEYS,
)
from akhcfs_sumo.sweep.tasks import SweepError, Task

INFO_COLUMNS = ["wall_s", "worker_pid", "host", "rss_mb", "maxrss_mb", "worker_tasks", "code_version",
                "finished_unix"]
"""What ``timings.csv`` takes from each record's ``info``."""

TIMING_COLUMNS = [*SORT_KEYS, "mode", "key", "steps", *INFO_COLUMNS]
"""Columns of ``timings.csv`` (kept out of the compared tables)."""

CASES_COLUMNS = [*SORT_KEYS, "key", "of", "start", "end", "collision", "collision_step"]
"""Columns of ``cases.csv`` (the companion windows of collisions)."""


def write_record(path: Path, rec: dict[str, Any]) -> None:
    """Write a record atomically (compact JSON)."""
    atomic_write_text(path, json_text(rec, pretty=False))


def read_record(path: Path, key: str | None = None) -> dict[str, Any] | None:
    """A valid record at ``path`` (right schema, status ok, matching key), else None (absent or damaged)."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get("schema") != SCHEMA or rec.get("status") != "ok":
        return None
    if key is not None and rec.get("key") != key:
        return None
    return rec


class RecordStore:
    """The record folders of one output folder: ``runs/`` (runs), ``cases/`` (windows), ``failed/``, ``traces/``.

    A task whose record is there under its :attr:`~akhcfs_sumo.sweep.tasks.Task.legacy_key` (the key of the
    versions before content keys) counts as done when :class:`~akhcfs_sumo.sweep.legacy.LegacyCheck` verifies it
    ran the files read now; :meth:`adopt` moves such a record to the task's key.
    """

    def __init__(self, out_dir: str | Path, legacy: LegacyCheck | None = None) -> None:
        """Records under ``out_dir`` (nothing is created before :meth:`prepare`)."""
        self.out = Path(out_dir)
        self.runs_dir, self.cases_dir, self.failed_dir = self.out / "runs", self.out / "cases", self.out / "failed"
        self.legacy = legacy or LegacyCheck()
        self.n_adopted = 0  # records of the old key form moved to their tasks' keys (run_tasks counts them)

    def prepare(self, folders: Sequence[str] = ("runs", "failed", "cases")) -> None:
        """Create the record folders and remove temp files a killed writer left there."""
        for name in folders:
            d = self.out / name
            d.mkdir(parents=True, exist_ok=True)
            for p in d.glob(".*.tmp"):
                p.unlink(missing_ok=True)

    def path(self, task: Task) -> Path:
        """Where the task's record is (or will be)."""
        return (self.cases_dir if task.mode == "window" else self.runs_dir) / f"{task.key}.json"

    def read(self, task: Task) -> dict[str, Any] | None:
        """The task's valid record, or None."""
        return read_record(self.path(task), task.key)

    def legacy_record(self, task: Task) -> dict[str, Any] | None:
        """The task's valid record under its legacy key, if it verifiably ran the files read now; else None."""
        if not task.legacy_key or task.legacy_key == task.key:
            return None
        rec = read_record(self.path(task).with_name(f"{task.legacy_key}.json"), task.legacy_key)
        if rec is None or not self.legacy.verified(rec, task.inputs):
            return None
        return rec

    def is_done(self, task: Task, retry_failed: bool = True) -> bool:
        """Whether the task has a valid record, an adoptable legacy one, or (without ``retry_failed``) a failure."""
        if self.read(task) is not None or self.legacy_record(task) is not None:
            return True
        return not retry_failed and (self.failed_dir / f"{task.key}.json").is_file()

    def adopt(self, task: Task) -> bool:
        """Move the task's verified legacy record (and its decision trace) to the task's key; whether there was one.

        The record keeps everything it holds; its ``key`` and ``config_hash`` become the task's, ``adopted_from``
        names the old key, and a companion window's ``of`` names the new key of its run.
        """
        if self.read(task) is not None:
            return False
        rec = self.legacy_record(task)
        if rec is None or task.legacy_key is None:
            return False
        old = task.legacy_key
        rec = {**rec, "key": task.key, "config_hash": task.config_hash, "adopted_from": old}
        if task.mode == "window" and task.window is not None and isinstance(rec.get("window"), dict):
            rec["window"] = {**rec["window"], "of": task.window.get("of", "")}
        write_record(self.path(task), rec)
        trace = self.out / "traces" / f"{old}.decisions.csv"
        if trace.is_file():
            trace.replace(trace.with_name(f"{task.key}.decisions.csv"))
        self.path(task).with_name(f"{old}.json").unlink(missing_ok=True)
        return True

    def save(self, rec: dict[str, Any]) -> None:
        """Write a finished task's record: an ok one (and its decision trace) where it belongs, else to failed/."""
        key = rec["key"]
        if rec.get("status") == "ok":
            decisions = rec.pop("decisions", None)
            if decisions:
                atomic_write_text(self.out / "traces" / f"{key}.decisions.csv",
                                  pd.DataFrame(decisions, columns=DECISION_COLUMNS).to_csv(index=False))
            folder = self.cases_dir if rec.get("mode") == "window" else self.runs_dir
            write_record(folder / f"{key}.json", rec)
            (self.failed_dir / f"{key}.json").unlink(missing_ok=True)
        else:
            write_record(self.failed_dir / f"{key}.json", rec)


def _with_columns(df: pd.DataFrame, cols: Sequence[str]) -> pd.DataFrame:
    """``df`` with every column of ``cols`` (empty float columns where missing)."""
    for c in cols:
        if c not in df.columns:
            df[c] = pd.Series(dtype=float)
    return df


def collect(out_dir: str | Path, tasks: Sequence[Task], case_tasks: Sequence[Task] = ()) -> dict[str, pd.DataFrame]:
    """The sweep's tables from the records of exactly these tasks: results, runs, failed, timings, cases.

    Sorted by controller, scenario, event id, seed (and follower), so the tables do not depend on the order runs
    finished in, on the number of workers, or on interruptions.
    """
    out = Path(out_dir)
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    failed: list[dict[str, Any]] = []
    timings: list[dict[str, Any]] = []
    cases: list[dict[str, Any]] = []
    for t, folder in [(t, "runs") for t in tasks] + [(t, "cases") for t in case_tasks]:
        rec = read_record(out / folder / f"{t.key}.json", t.key)
        ident = {"controller": t.controller, "scenario": t.scenario, "event_id": t.event.event_id, "seed": t.seed}
        if rec is None:
            fr = None
            with contextlib.suppress(OSError, ValueError):
                fr = json.loads((out / "failed" / f"{t.key}.json").read_text())
            failed.append({**ident, "mode": t.mode, "key": t.key,
                           "reason": (fr or {}).get("reason", "not run (interrupted?)")})
            continue
        info = rec.get("info") or {}
        timings.append({**ident, "mode": t.mode, "key": t.key, "steps": (rec.get("run") or {}).get("steps"),
                        **{k: info.get(k) for k in INFO_COLUMNS}})
        if t.mode == "window":
            cases.append({**ident, "key": t.key, "of": rec["window"].get("of", ""),
                          "start": rec["window"]["start"], "end": rec["window"]["end"],
                          "collision": rec["run"]["collision"], "collision_step": rec["run"]["collision_step"]})
            continue
        rows.extend(rec["rows"])
        runs.append({**ident, "event_source": rec.get("event_source", ""), **rec["run"], "key": t.key})
    df = _with_columns(pd.DataFrame(rows), RESULTS_COLUMNS)
    df = df[RESULTS_COLUMNS + [c for c in df.columns if c not in RESULTS_COLUMNS]]
    if len(df):
        df = df.sort_values([*SORT_KEYS, "follower"], kind="stable").reset_index(drop=True)
    rdf = _with_columns(pd.DataFrame(runs), RUNS_COLUMNS)[RUNS_COLUMNS]
    if len(rdf):
        rdf = rdf.sort_values(SORT_KEYS, kind="stable").reset_index(drop=True)
    fdf = pd.DataFrame(failed, columns=[*SORT_KEYS, "mode", "key", "reason"])
    fdf = fdf.sort_values([*SORT_KEYS, "mode"], kind="stable").reset_index(drop=True)
    tdf = pd.DataFrame(timings, columns=TIMING_COLUMNS)
    tdf = tdf.sort_values([*SORT_KEYS, "mode", "key"], kind="stable").reset_index(drop=True)
    cdf = pd.DataFrame(cases, columns=CASES_COLUMNS)
    cdf = cdf.sort_values([*SORT_KEYS, "of"], kind="stable").reset_index(drop=True)
    return {"results": df, "runs": rdf, "failed": fdf, "timings": tdf, "cases": cdf}


def experiment_table(store: RecordStore, tasks: Sequence[Task]) -> pd.DataFrame:
    """``akhcfs experiment``'s results table from the records of ``tasks``: one row per follower.

    The columns are :data:`~akhcfs_sumo.sweep.records.EXPERIMENT_COLUMNS` (with the run's wall time); sorted by
    scenario, event id and follower.
    """
    rows: list[dict[str, Any]] = []
    for t in tasks:
        rec = store.read(t)
        if rec is None:
            raise SweepError(f"run {t.key} has no record in {store.runs_dir}")
        wall = (rec.get("info") or {}).get("run_wall_s", float("nan"))
        rows.extend({**r, "wall_s": round(wall, 4)} for r in rec["rows"])
    df = pd.DataFrame(rows, columns=EXPERIMENT_COLUMNS)
    return df.sort_values(["scenario", "event_id", "follower"], kind="stable").reset_index(drop=True)


def load_tables(out_dir: str | Path) -> dict[str, Any]:
    """The written tables and manifest of a sweep folder: results, runs, failed, cases, timings, manifest, dir."""
    out = Path(out_dir)
    need = ["results.csv", "runs.csv", "sweep.json"]
    for n in need:
        if not (out / n).is_file():
            raise SweepError(f"{out / n} does not exist: run `akhcfs evaluate` for this folder first")
    try:
        manifest = json.loads((out / "sweep.json").read_text())
        res = pd.read_csv(out / "results.csv", keep_default_na=True, low_memory=False)  # one dtype per column
        runs = pd.read_csv(out / "runs.csv", keep_default_na=True, low_memory=False)
        failed = pd.read_csv(out / "failed.csv") if (out / "failed.csv").is_file() else pd.DataFrame()
        cases = pd.read_csv(out / "cases.csv") if (out / "cases.csv").is_file() else pd.DataFrame()
        timings = pd.read_csv(out / "timings.csv") if (out / "timings.csv").is_file() else pd.DataFrame()
    except (ValueError, OSError) as exc:
        raise SweepError(f"{out}: unreadable sweep output ({one_line(exc, 200)})") from None
    for d in (res, runs):
        if "collision_pair" in d.columns:
            d["collision_pair"] = d["collision_pair"].astype(object).fillna("")  # all-NaN reads as float
    return {"results": res, "runs": runs, "failed": failed, "cases": cases, "timings": timings,
            "manifest": manifest, "dir": out}
