"""``make bench``: throughput of the co-simulation against SUMO's own floor, measured in the same run.

Results go to ``benchmarks/results.json`` (machine-readable, with the machine described) and
``benchmarks/RESULTS.md`` (a readable table). Timings live here, never in tests. The modules: docs/architecture.md,
section "The benchmarks package (`akhcfs_sumo.bench`)".
"""

from akhcfs_sumo.bench.render import render_markdown
from akhcfs_sumo.bench.run import main

__all__ = ["main", "render_markdown"]
