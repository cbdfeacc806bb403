"""Shared fixtures (synthetic events, the default config, the shipped catalogue) and the checkout guard.

The suite never writes into the checkout: default results go to a session temporary folder
(``AKHCFS_RESULTS_DIR``, set here before the package is imported, inherited by every subprocess), and a guard
compares the checkout before and after the session (``git status`` of tracked and untracked files, plus every
file under ``experiments/results/`` and ``runs/``, where users keep their own results): any difference fails the
session, naming the files.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

_RESULTS_TMP = tempfile.mkdtemp(prefix="akhcfs-test-results-")
os.environ["AKHCFS_RESULTS_DIR"] = _RESULTS_TMP  # before akhcfs_sumo.paths is imported

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from akhcfs_sumo.config import Config  # noqa: E402
from akhcfs_sumo.data.event import Event  # noqa: E402
from akhcfs_sumo.paths import DEFAULT_CATALOGUE  # noqa: E402
from akhcfs_sumo.sim import fast_step  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WATCHED = ("experiments/results", "runs")
"""folders of the checkout whose every file (ignored by git or not) the guard watches"""
SKIP_PARTS = {"__pycache__", ".pytest_cache", ".ruff_cache", ".mypy_cache", ".venv"}


def checkout_snapshot(root: Path = ROOT) -> dict[str, tuple[str, int, int]]:
    """What the guard compares: path -> (git status code, mtime_ns, size) of changed/untracked and watched files."""
    snap: dict[str, tuple[str, int, int]] = {}
    if (root / ".git").exists():
        out = subprocess.run(["git", "--no-optional-locks", "-C", str(root), "status", "--porcelain=v1", "-z",
                              "--untracked-files=all"], capture_output=True, text=True, check=False).stdout
        for rec in out.split("\0"):
            if len(rec) > 3 and not SKIP_PARTS.intersection(Path(rec[3:]).parts):
                snap[rec[3:]] = (rec[:2], *_stat(root / rec[3:]))
    for top in WATCHED:
        for dirpath, dirnames, filenames in os.walk(root / top):
            dirnames[:] = [d for d in dirnames if d not in SKIP_PARTS]
            for f in filenames:
                rel = str((Path(dirpath) / f).relative_to(root))
                snap.setdefault(rel, ("", *_stat(root / rel)))
    return snap


def _stat(p: Path) -> tuple[int, int]:
    try:
        st = p.stat()
    except OSError:
        return (-1, -1)
    return (st.st_mtime_ns, st.st_size)


def pytest_report_header(config: pytest.Config) -> str:
    """Whether batches run through the C++ fast step; if not, why (said here once, not in whichever test's
    stderr first runs a batch: tests/test_fast_step.py checks the line itself)."""
    why = fast_step.load_extension()
    if isinstance(why, str):
        fast_step.said_elsewhere(why)
        return f"akhcfs: batch steps through the Python path: {why}"
    return "akhcfs: batch steps through the C++ fast step"


def pytest_sessionstart(session: pytest.Session) -> None:
    session.config._akhcfs_snapshot = checkout_snapshot()  # type: ignore[attr-defined]


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    shutil.rmtree(_RESULTS_TMP, ignore_errors=True)
    before = getattr(session.config, "_akhcfs_snapshot", None)
    if before is None or os.environ.get("PYTEST_XDIST_WORKER"):
        return
    after = checkout_snapshot()
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    if changed:
        tr = session.config.pluginmanager.get_plugin("terminalreporter")
        lines = [f"the test suite changed the checkout ({len(changed)} files), e.g.:"] + [
            f"  {k}: {before.get(k)} -> {after.get(k)}" for k in changed[:20]]
        if tr is not None:
            tr.write_line("\n".join(lines), red=True)
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def default_sigint() -> None:
    """``preexec_fn`` for a child that a test interrupts with SIGINT: Ctrl-C's default action, whatever this process
    inherited (a test run started in the background, e.g. under ``nohup``, ignores SIGINT, and so would its
    children: Python then installs no KeyboardInterrupt handler)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def make_event(v: np.ndarray, event_id: str = "syn:test", dt: float = 0.1) -> Event:
    """An event whose leader drives the speed profile ``v`` (positions by Euler integration)."""
    v = np.asarray(v, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])
    return Event(event_id, "synthetic", dt, x, v, np.gradient(v, dt))


@pytest.fixture
def cfg() -> Config:
    return Config()


@pytest.fixture
def sine_event() -> Event:
    t = np.arange(0.0, 40.0, 0.1)
    return make_event(12.0 + 3.0 * np.sin(t / 4.0), "syn:sine")


@pytest.fixture(scope="session")
def catalogue():
    from akhcfs_sumo.data.events import load_catalogue

    return load_catalogue(DEFAULT_CATALOGUE)
