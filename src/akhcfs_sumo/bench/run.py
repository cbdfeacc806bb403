"""``make bench`` / ``akhcfs bench``: every benchmark in one run, written to ``results.json`` and ``RESULTS.md``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from akhcfs_sumo.bench.cosim import bench_akhcfs_latency, bench_controllers, bench_cosim_vs_floor
from akhcfs_sumo.bench.render import render_markdown
from akhcfs_sumo.bench.sweep import run_all
from akhcfs_sumo.bench.td3 import bench_td3_vs_sb3
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.provenance import code_version, machine, now_iso, versions


def main(quick: bool = False, out_dir: Path | str = "benchmarks") -> int:
    """Run the benchmarks and write ``results.json`` and ``RESULTS.md`` under ``out_dir``."""
    out = Path(out_dir)
    res: dict[str, Any] = {"date": now_iso(), "machine": machine(), "code_version": code_version(),
                           "versions": versions(), "quick": quick}
    res["cosim_vs_floor"] = bench_cosim_vs_floor(n_events=8 if quick else 40, repeats=2 if quick else 5)
    res["controllers"] = bench_controllers(n_events=1 if quick else 6)
    res["akhcfs_latency"] = bench_akhcfs_latency(n_events=1 if quick else 4)
    res["td3_vs_sb3"] = bench_td3_vs_sb3(steps=1500 if quick else 4000, repeats=1 if quick else 2)
    res["sweep"] = run_all(quick=quick)
    atomic_write_text(out / "results.json", json.dumps(res, indent=2) + "\n")
    atomic_write_text(out / "RESULTS.md", render_markdown(res))
    print(render_markdown(res))
    return 0
