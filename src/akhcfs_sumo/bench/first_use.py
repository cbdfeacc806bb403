"""First use: an AK-HCFS experiment in a fresh environment (an empty numba cache), its wall time and peak memory.

:func:`bench_first_use` runs the same command twice in child processes, with an empty ``NUMBA_CACHE_DIR`` and then
with the cache the first run wrote, and records each one's wall time and peak memory. How the memory is measured:
docs/architecture.md, section "First use (`akhcfs_sumo.bench.first_use`)".
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from akhcfs_sumo.errors import UserError

FIRST_USE_TARGETS = {"wall_s": 60.0, "peak_rss_mb": 2048.0}
"""a fresh environment's first AK-HCFS decision: at most a minute and 2 GB on the benchmark machine"""
COMMANDS: dict[str, list[str]] = {
    "experiment": ["experiment", "--scenario", "HAAA", "--controller", "akhcfs", "--events", "1"],
    "sweep_2_workers": ["evaluate", "--controllers", "akhcfs", "--scenarios", "all", "--split", "all",
                        "--events", "1", "--workers", "2"],
}
"""the measured commands (``akhcfs ...``): one AK-HCFS experiment, and a sweep whose two workers start cold"""


LAUNCHER = """\
import resource, subprocess, sys
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)  # kB: the command and what it waited for
sys.exit(code)
"""
"""runs the measured command (``sys.argv[1:]``) and prints its peak resident memory: forked from this small
process, the command's peak holds none of the benchmark process's memory"""


def tree_rss_mb(root: int) -> float | None:
    """The summed resident memory [MB] of process ``root`` and its descendants now (None without ``/proc``)."""
    proc = Path("/proc")
    if not proc.is_dir():
        return None
    parent: dict[int, int] = {}
    rss: dict[int, int] = {}
    page = os.sysconf("SC_PAGE_SIZE")
    for d in proc.iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            fields = stat[stat.rindex(")") + 2:].split()
            parent[int(d.name)], rss[int(d.name)] = int(fields[1]), int(fields[21]) * page
        except (OSError, ValueError, IndexError):  # the process ended meanwhile
            continue
    tree, todo = set(), [root]
    while todo:
        pid = todo.pop()
        tree.add(pid)
        todo.extend(c for c, pp in parent.items() if pp == pid and c not in tree)
    return sum(rss.get(p, 0) for p in tree) / 2**20


def timed_child(argv: list[str], env: dict[str, str]) -> dict[str, Any]:
    """Run ``argv`` to its end: wall time [s], peak resident memory of its largest process and of its tree [MB]."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", LAUNCHER, *argv], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    peak: list[float] = [0.0]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.2):
            total = tree_rss_mb(proc.pid)
            if total is not None:
                peak[0] = max(peak[0], total)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    out, err_bytes = proc.communicate()
    wall = time.perf_counter() - t0
    done.set()
    sampler.join()
    err = err_bytes.decode(errors="replace")
    max_rss_kb = int(out.decode().strip() or 0)
    if proc.returncode != 0:
        tail = err.strip().splitlines()[-1] if err.strip() else "no message"
        raise UserError(f"first-use benchmark: `{' '.join(argv[2:])}` exited with {proc.returncode}: {tail}")
    return {"wall_s": round(wall, 2), "peak_rss_mb": round(max_rss_kb / 1024.0, 1),
            "peak_tree_rss_mb": round(peak[0], 1) if Path("/proc").is_dir() else None}


def bench_first_use(commands: tuple[str, ...] = ("experiment", "sweep_2_workers")) -> dict[str, Any]:
    """Each of :data:`COMMANDS` named in ``commands``, from an empty numba cache (cold) and again (warm)."""
    out: dict[str, Any] = {"targets": dict(FIRST_USE_TARGETS), "commands": {}}
    for name in commands:
        with tempfile.TemporaryDirectory(prefix="akhcfs-first-use-") as tmp:
            env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
            row: dict[str, Any] = {"command": "akhcfs " + " ".join(COMMANDS[name])}
            for phase in ("cold", "warm"):
                argv = [sys.executable, "-m", "akhcfs_sumo.cli", *COMMANDS[name], "--no-progress",
                        "--out", str(Path(tmp) / f"out_{phase}")]
                row[phase] = timed_child(argv, env)
            row["compile_s"] = round(row["cold"]["wall_s"] - row["warm"]["wall_s"], 2)
            out["commands"][name] = row
    return out
