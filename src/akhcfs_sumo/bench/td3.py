"""Training throughput of this package's TD3 against Stable-Baselines3's, on the car-following env and Pendulum.

The comparison needs the optional ``sb3`` extra (Stable-Baselines3, imported only by the worker subprocesses of
:mod:`akhcfs_sumo.bench.sb3_worker`); :func:`require_sb3` checks that it imports before a benchmark starts, so a
missing extra stops ``akhcfs bench`` at once with a :class:`~akhcfs_sumo.errors.UserError` naming the fix instead of
being recorded as an error after the other benchmarks ran.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from akhcfs_sumo.errors import UserError

SB3_MODULE = "stable_baselines3"
"""The module the comparison's SB3 worker imports."""

SB3_FIX = "`make bench` installs it (its .extras target), or `pip install -e '.[sb3]'`"
"""How to install the ``sb3`` extra, as the missing-extra message says it."""

ENVS: tuple[str, ...] = ("akhcfs/CarFollowing-v0", "Pendulum-v1")
"""The gymnasium envs the comparison runs on by default (``make bench``)."""


def require_sb3(skip_hint: str | None = None) -> None:
    """Raise a one-line :class:`~akhcfs_sumo.errors.UserError` if Stable-Baselines3 does not import here.

    The worker subprocesses run this same interpreter, so what imports here imports there. ``skip_hint``: how the
    caller can leave the comparison out (e.g. ``--skip-sb3``), added to the message when given.
    """
    try:
        importlib.import_module(SB3_MODULE)
    except Exception as exc:  # ImportError, or a broken install failing on import in any other way
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        skip = f"; or pass {skip_hint} to run the other benchmarks without it" if skip_hint else ""
        raise UserError(f"the TD3 vs Stable-Baselines3 benchmark needs the optional package stable-baselines3 (the "
                        f"sb3 extra), which is not importable ({why}); nothing was run: {SB3_FIX}{skip}") from None


def bench_td3_vs_sb3(steps: int = 4000, repeats: int = 2, envs: Sequence[str] = ENVS) -> dict[str, Any]:
    """Training throughput of this TD3 vs Stable-Baselines3's on each env of ``envs``.

    Runs ``python -m akhcfs_sumo.bench.pendulum --compare-sb3`` (``benchmarks/td3_pendulum.py``; one
    single-threaded subprocess per measurement, the same hyperparameters for both: the paper's network sizes);
    needs the ``sb3`` extra (check first with :func:`require_sb3`). An env whose measurement fails is recorded as
    ``{"error": <last line of its stderr>}``.
    """
    out: dict[str, Any] = {}
    for env in envs:
        with tempfile.TemporaryDirectory(prefix="akhcfs-sb3-") as tmpdir:
            tmp = Path(tmpdir) / f"sb3_{env.replace('/', '_')}.json"
            proc = subprocess.run([sys.executable, "-m", "akhcfs_sumo.bench.pendulum", "--compare-sb3", "--env", env,
                                   "--compare-steps", str(steps), "--compare-repeats", str(repeats),
                                   "--compare-configs", "paper_sizes_update_every_50", "--out", str(tmp)],
                                  capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                out[env] = {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
                continue
            data = json.loads(tmp.read_text())
        sec = next(v for k, v in data.items() if k.startswith("sb3_comparison"))
        r = sec["paper_sizes_update_every_50"]
        out[env] = {"ours_steps_per_s": round(r["ours_median"]), "sb3_steps_per_s": round(r["sb3_median"]),
                    "ratio": round(r["ratio_vs_sb3"], 2), "steps": steps, "repeats": repeats, "target_ratio": 1.5}
    return out
