"""What every result records about how it was made: code version, machine, time."""

from __future__ import annotations

import json
import os
import platform
import subprocess
from datetime import datetime, timezone
from importlib import metadata, resources
from pathlib import Path
from typing import Any

from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import IN_CHECKOUT, PACKAGE, REPO_ROOT

BUILD_INFO = "_build_info.json"
"""written into the wheel by the build hook (``setup.py``): ``version``, ``git_commit``, ``git_describe``"""


def build_info() -> dict[str, Any]:
    """The installed wheel's build record (empty in a checkout, or when the wheel was built without git)."""
    f = resources.files(PACKAGE).joinpath(BUILD_INFO)
    try:
        info = json.loads(f.read_text()) if f.is_file() else {}
    except (OSError, ValueError):
        return {}
    return info if isinstance(info, dict) else {}


RESULT_PATHS = ("experiments/results", "benchmarks/RESULTS.md", "benchmarks/results.json",
                "benchmarks/td3_pendulum.json", "benchmarks/compare_structure.md")
"""committed outputs: their changes do not make the code dirty (writing one result must not taint the next)"""


def _git(*args: str) -> subprocess.CompletedProcess[str] | None:
    try:
        return subprocess.run(["git", "--no-optional-locks", "-C", str(REPO_ROOT), *args], capture_output=True,
                              text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None


def _git_describe() -> str | None:
    """The commit (``git describe --always --abbrev=12``), ``-dirty`` if code or inputs differ from it.

    Tracked files outside the committed results (:data:`RESULT_PATHS`) count; None if git fails.
    """
    out = _git("describe", "--always", "--abbrev=12")
    if out is None or out.returncode != 0 or not out.stdout.strip():
        return None
    changed = _git("status", "--porcelain", "--untracked-files=no", "--", ".",
                   *(f":(exclude){p}" for p in RESULT_PATHS))
    dirty = changed is None or changed.returncode != 0 or bool(changed.stdout.strip())
    return out.stdout.strip() + ("-dirty" if dirty else "")


def code_version() -> str:
    """The version of the running code, as every result records it.

    In a checkout: the commit, ``-dirty`` when code or inputs differ from it (committed results do not
    count). Installed: the ``git describe``
    of the checkout the wheel was built from (``_build_info.json``). Otherwise ``v<package version>``, or
    ``unknown``.
    """
    described = _git_describe() if IN_CHECKOUT else build_info().get("git_describe")
    if described:
        return str(described)
    try:
        return "v" + metadata.version("akhcfs-sumo")
    except metadata.PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    """Versions of the packages that shape the results."""
    out = {"python": platform.python_version()}
    for pkg in ("eclipse-sumo", "libsumo", "numpy", "torch"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "absent"
    return out


def machine() -> dict[str, Any]:
    """A short description of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    mem_gb = None
    try:
        with open("/proc/meminfo") as f:
            mem_gb = round(int(f.readline().split()[1]) / 1024 / 1024, 1)
    except (OSError, ValueError, IndexError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem_gb, "os": platform.platform()}


def now_iso() -> str:
    """Current UTC time, ISO 8601."""
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def committed_files_under(folder: Path) -> int:
    """How many files git tracks under ``folder`` (0 outside a checkout, outside the repository or if git fails)."""
    if not IN_CHECKOUT:
        return 0
    try:
        rel = folder.resolve().relative_to(REPO_ROOT.resolve())
    except (ValueError, OSError):
        return 0
    out = _git("ls-files", "--", rel.as_posix() or ".")
    return len(out.stdout.split()) if out is not None and out.returncode == 0 else 0


def check_clean_for_committed(folder: Path, what: str = "results") -> None:
    """Refuse (a :class:`~akhcfs_sumo.errors.UserError`) to write committed results from a dirty code version.

    A folder with files tracked by git holds committed results, and a committed result must come from a committed,
    clean code version (:func:`code_version` without ``-dirty``), so that its recorded version reproduces it. Any
    other folder (a new one, anything outside the checkout, an installed package) is left alone.
    """
    version = code_version()
    if not version.endswith("-dirty"):
        return
    n = committed_files_under(folder)
    if n:
        raise UserError(f"{folder} holds committed {what} ({n} tracked files) and the code version is {version}: "
                        "commit (or stash) your changes first, so the recorded version reproduces them, or write "
                        "somewhere else (--name / --out)")


def shown_path(path: Path) -> str:
    """``path`` relative to the checkout where it lies inside it (as committed records name folders), else as given."""
    try:
        return str(Path(path).resolve().relative_to(REPO_ROOT.resolve()))
    except ValueError:
        return str(path)
