"""What a run of a scope does with a results folder: resume, reuse a part, take over, or refuse.

:func:`check_folder` compares a run's scope (:mod:`akhcfs_sumo.sweep.scope`) with the folder's and
:func:`claim_folder` claims the folder under its writer lock (:mod:`akhcfs_sumo.sweep.lock`); a scope inside the
folder's writes its own tables to a view under :data:`VIEWS_DIR`. The rules: docs/sweep.md, section "What a run
does with a folder (`akhcfs_sumo.sweep.folder`)".
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from akhcfs_sumo.io import atomic_write_json
from akhcfs_sumo.provenance import check_clean_for_committed
from akhcfs_sumo.sweep.lock import busy_message, holder
from akhcfs_sumo.sweep.results import RecordStore
from akhcfs_sumo.sweep.scope import (
    SCOPE_FILE,
    Scope,
    ScopeError,
    changed_inputs,
    covers,
    differences,
    read_scope,
    same_runs,
)
from akhcfs_sumo.sweep.tasks import Task

VIEWS_DIR = "views"
"""The folder under a results folder where runs of a scope inside its own write their tables."""

RECORD_DIRS = ("runs", "cases", "failed", "traces", ".inflight", VIEWS_DIR)
"""What ``--force`` removes from a folder: the record folders and the views ..."""

OUTPUT_FILES = ("results.csv", "runs.csv", "failed.csv", "timings.csv", "cases.csv", "run.json", "sweep.json",
                "summary.md", SCOPE_FILE)
"""... and the tables and manifests written from them (a report or other files in the folder are left alone)."""


def count_records(out_dir: str | Path) -> int:
    """How many run records a folder holds (``runs/*.json``)."""
    runs = Path(out_dir) / "runs"
    return sum(1 for _ in runs.glob("*.json")) if runs.is_dir() else 0


def count_done(out_dir: str | Path, tasks: Sequence[Task], retry_failed: bool = True) -> int:
    """How many of ``tasks`` have a record in the folder already (what a run would reuse)."""
    store = RecordStore(out_dir)
    return sum(1 for t in tasks if store.is_done(t, retry_failed))


def _count(n: int, word: str) -> str:
    """``1 run``, ``2 runs``."""
    return f"{n} {word}{'s' * (n != 1)}"


@dataclass(frozen=True)
class FolderCheck:
    """What a run of a scope would do with a results folder (:func:`check_folder`)."""

    out: Path
    """the folder"""
    state: str
    """``new`` (no run and no scope there), ``same`` (the same scope: resume), ``unknown`` (runs but no recorded
    scope: resume), ``inside`` (a part of the folder's scope: reuse it, tables to :attr:`view`), ``other`` (another
    scope with runs: refused without ``--force``), ``empty`` (another scope but no run: taken over)"""
    n_records: int
    """run records in the folder"""
    old: Scope | None
    """the folder's scope"""
    differences: tuple[str, ...] = ()
    """for ``other`` / ``empty`` / ``inside``: what differs (:func:`~akhcfs_sumo.sweep.scope.differences`)"""
    view: Path | None = None
    """for ``inside``: where the run writes its tables"""
    changed: tuple[str, ...] = ()
    """controllers whose files changed since the folder's runs (their runs run again)"""
    busy: dict[str, Any] | None = None
    """the other process writing the folder now, if any (:func:`~akhcfs_sumo.sweep.lock.holder`)"""

    @property
    def tables_dir(self) -> Path:
        """Where a run writes its tables: the view of a scope inside the folder's, else the folder."""
        return self.view if self.view is not None else self.out

    def refusal(self, new_folder: str = "--name NAME") -> str:
        """The one-line refusal of a run of another scope (``new_folder``: how to name a new folder)."""
        assert self.old is not None
        return (f"{self.out} holds {_count(self.n_records, 'run')} of {self.old.describe()}; this run differs in "
                f"{'; '.join(self.differences)}: use --force to replace them, or {new_folder} for a new folder")


def check_folder(out_dir: str | Path, scope: Scope, view_name: str = "view") -> FolderCheck:
    """Compare ``scope`` with what the folder holds; reads only. ``view_name``: the view's name if inside."""
    out = Path(out_dir)
    n = count_records(out)
    old = read_scope(out)
    busy = holder(out)
    if old is None:
        return FolderCheck(out, "unknown" if n else "new", n, None, busy=busy)
    diffs = tuple(differences(old, scope))
    changed = tuple(changed_inputs(old, scope))
    if not diffs:
        return FolderCheck(out, "same", n, old, changed=changed, busy=busy)
    if covers(old, scope):
        if same_runs(old, scope):  # the same runs in another order
            return FolderCheck(out, "same", n, old, changed=changed, busy=busy)
        return FolderCheck(out, "inside", n, old, diffs, out / VIEWS_DIR / view_name, changed, busy)
    return FolderCheck(out, "other" if n else "empty", n, old, diffs, busy=busy)


def clear_results(out_dir: str | Path) -> None:
    """Remove a folder's records, views, tables and manifests (:data:`RECORD_DIRS`, :data:`OUTPUT_FILES`)."""
    out = Path(out_dir)
    for d in RECORD_DIRS:
        if (out / d).is_dir():
            shutil.rmtree(out / d)
    for f in OUTPUT_FILES:
        (out / f).unlink(missing_ok=True)


def claim_folder(out_dir: str | Path, scope: Scope, force: bool = False, new_folder: str = "--name NAME",
                 view_name: str = "view") -> FolderCheck:
    """Make the folder this scope's before anything runs: refuse another scope, or replace it with ``force``.

    Raises :class:`~akhcfs_sumo.sweep.scope.ScopeError` (the :meth:`FolderCheck.refusal` line) when the folder
    holds runs of another scope and ``force`` is not set; with ``force`` the folder's runs, views, tables and
    manifests are removed first (the run starts over). Then ``scope.json`` is written, except for a scope inside
    the folder's (``inside``: the folder keeps its scope; the run's tables go to the returned check's
    :attr:`~FolderCheck.view`, named ``view_name``). Returns the check made before any change (without a view
    when ``force`` replaced the folder). A folder of committed results is refused to a dirty code version
    (:func:`~akhcfs_sumo.provenance.check_clean_for_committed`). Call it holding the folder's writer lock.
    """
    check_clean_for_committed(Path(out_dir))
    check = check_folder(out_dir, scope, view_name)
    if check.state == "other" and not force:
        raise ScopeError(check.refusal(new_folder))
    if force and (check.n_records or check.old is not None):
        clear_results(out_dir)
        check = replace(check, view=None)
    elif check.state == "inside":
        return check
    atomic_write_json(Path(out_dir) / SCOPE_FILE, scope.to_dict())
    return check


def write_view_scope(check: FolderCheck, scope: Scope) -> None:
    """Write the scope of a run inside the folder's to its view (so that the view says what it holds)."""
    if check.view is not None:
        check.view.mkdir(parents=True, exist_ok=True)
        atomic_write_json(check.view / SCOPE_FILE, {**scope.to_dict(), "view_of": str(check.out)})


def folder_verdict(check: FolderCheck, force: bool = False) -> str:
    """What a run would do with the folder, in words (for ``--dry-run``)."""
    n = _count(check.n_records, "run")
    if force and (check.n_records or check.old is not None):
        return f"holds {n}: --force removes them and every run runs again"
    changed = (f"; the files of {', '.join(check.changed)} changed since (a retrained policy, an edited plugin): "
               "their runs run again" if check.changed else "")
    return {
        "new": "new folder",
        "same": f"holds {n} of this scope: the run resumes{changed}",
        "unknown": f"holds {n} of no recorded scope: the run reuses those of the same key",
        "inside": f"holds {n} of a larger scope that covers this one: the run reuses what it covers{changed}, "
                  f"writes its tables to {check.view} and leaves the folder's own as they are",
        "empty": "holds another scope but no run: the run takes it over",
        "other": f"holds {n} of another scope: the run is refused without --force",
    }[check.state]


def dry_run_lines(command: str, n_runs: int, breakdown: str, n_done: int, check: FolderCheck, scope: Scope,
                  force: bool = False, new_folder: str = "--name NAME") -> list[str]:
    """``--dry-run``'s plan: the runs (already done, to run), the folder and what a run would do with it, the scope.

    Where the run would be refused (another scope, or another process writing the folder now), a last line gives
    the refusal (:meth:`FolderCheck.refusal`, :func:`~akhcfs_sumo.sweep.lock.busy_message`).
    """
    replace_all = force and (check.n_records > 0 or check.old is not None)
    refused = (check.state == "other" and not force) or check.busy is not None
    to_run = "none (refused)" if refused else str(n_runs if replace_all else n_runs - n_done)
    lines = [f"akhcfs {command} --dry-run: nothing is run or written",
             f"  runs:   {n_runs} ({breakdown}); {n_done} already done in the folder, to run: {to_run}",
             f"  folder: {check.out} ({folder_verdict(check, force)})",
             f"  scope:  {scope.describe()}"]
    if check.busy is not None:
        lines.append(f"  refused: {busy_message(check.out, check.busy)}")
    elif refused:
        lines.append(f"  refused: {check.refusal(new_folder)}")
    return lines
