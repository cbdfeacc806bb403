"""``make bench``: throughput of the co-simulation against SUMO's own floor, measured in the same run.

Results go to ``benchmarks/results.json`` (machine-readable, with the machine described) and
``benchmarks/RESULTS.md`` (a readable table). Timings live here, never in tests.

Modules: :mod:`~akhcfs_sumo.bench.cosim` (Python-controlled runs against the SUMO-only floor, every controller,
AK-HCFS decision latency), :mod:`~akhcfs_sumo.bench.sweep` (sweep throughput, parallel efficiency, worker memory),
:mod:`~akhcfs_sumo.bench.td3` (TD3 training throughput against Stable-Baselines3, through
:mod:`~akhcfs_sumo.bench.pendulum`, the calibration and comparison of ``benchmarks/td3_pendulum.py``, and its
workers :mod:`~akhcfs_sumo.bench.pendulum_worker` and :mod:`~akhcfs_sumo.bench.sb3_worker`),
:mod:`~akhcfs_sumo.bench.render` (``RESULTS.md``) and :mod:`~akhcfs_sumo.bench.run` (:func:`main`).
"""

from akhcfs_sumo.bench.render import render_markdown
from akhcfs_sumo.bench.run import main

__all__ = ["main", "render_markdown"]
