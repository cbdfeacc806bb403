"""Training throughput of this package's TD3 against Stable-Baselines3's, on the car-following env and Pendulum."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any


def bench_td3_vs_sb3(steps: int = 4000, repeats: int = 2) -> dict[str, Any]:
    """Training throughput of this TD3 vs Stable-Baselines3's on the car-following env and on Pendulum-v1.

    Runs ``python -m akhcfs_sumo.bench.pendulum --compare-sb3`` (``benchmarks/td3_pendulum.py``; one
    single-threaded subprocess per measurement, the same hyperparameters for both: the paper's network sizes);
    needs the ``sb3`` extra.
    """
    out: dict[str, Any] = {}
    for env in ("akhcfs/CarFollowing-v0", "Pendulum-v1"):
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
