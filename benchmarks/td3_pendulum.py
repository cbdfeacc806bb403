"""TD3 calibration on gymnasium Pendulum-v1 and throughput against Stable-Baselines3's TD3.

    python benchmarks/td3_pendulum.py                      # learning runs, seeds 0,1,2, 15000 steps
    python benchmarks/td3_pendulum.py --preset paper       # the paper's network sizes and Table 2 values
    python benchmarks/td3_pendulum.py --compare-sb3        # throughput, same env and hyperparameters
    python benchmarks/td3_pendulum.py --smoke --out /tmp/x.json   # ~1500 steps, a few seconds

The code is :mod:`akhcfs_sumo.bench.pendulum` (``python -m akhcfs_sumo.bench.pendulum`` is the same command);
this script keeps the results beside itself (``benchmarks/td3_pendulum.json``) unless ``--out`` says otherwise.
"""

from __future__ import annotations

from pathlib import Path

from akhcfs_sumo.bench.pendulum import main

if __name__ == "__main__":
    raise SystemExit(main(default_out=Path(__file__).resolve().parent / "td3_pendulum.json"))
