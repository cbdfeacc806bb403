"""``make bench`` / ``akhcfs bench``: every benchmark in one run, written to ``results.json`` and ``RESULTS.md``.

Before anything runs, the optional packages the run needs are checked (Stable-Baselines3 for the TD3 comparison,
unless it is skipped): a missing one stops the run with a one-line :class:`~akhcfs_sumo.errors.UserError`. A
measurement that fails while running is recorded in ``results.json`` (and ``RESULTS.md``) and makes the exit
status 1 once both files are written.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from akhcfs_sumo.bench.cosim import (
    bench_akhcfs_latency,
    bench_batch_vs_floor,
    bench_controllers,
    bench_cosim_vs_floor,
)
from akhcfs_sumo.bench.first_use import bench_first_use
from akhcfs_sumo.bench.render import render_markdown
from akhcfs_sumo.bench.sweep import run_all
from akhcfs_sumo.bench.td3 import ENVS, bench_td3_vs_sb3, require_sb3
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.provenance import check_clean_for_committed, code_version, machine, now_iso, versions

QUICK_TD3_ENVS: tuple[str, ...] = ("akhcfs/CarFollowing-v0",)
"""The envs of the TD3 vs SB3 comparison in the quick mode (the project's own env; Pendulum only in the full run)."""


def failures(res: dict[str, Any]) -> list[str]:
    """The measurements of a benchmark result that failed while running (``"section env: error"`` each)."""
    return [f"td3_vs_sb3 {env}: {r['error']}" for env, r in res.get("td3_vs_sb3", {}).items()
            if isinstance(r, dict) and "error" in r]


def main(quick: bool = False, out_dir: Path | str = "benchmarks", skip_sb3: bool = False,
         skip_hint: str | None = "skip_sb3=True") -> int:
    """Run the benchmarks and write ``results.json`` and ``RESULTS.md`` under ``out_dir``; the exit status.

    ``quick``: smaller task lists, a smoke run of every benchmark (about a minute on two cores; the figures are not
    comparable with a full run). ``skip_sb3``: leave out the TD3 vs Stable-Baselines3 comparison (recorded as
    skipped); otherwise a missing ``sb3`` extra is a :class:`~akhcfs_sumo.errors.UserError` before anything runs,
    whose message names ``skip_hint`` as the way to skip. Returns 0, or 1 if a measurement failed (recorded in
    both files, listed on stderr).
    """
    if not skip_sb3:
        require_sb3(skip_hint)
    out = Path(out_dir)
    check_clean_for_committed(out, "benchmark results")
    res: dict[str, Any] = {"date": now_iso(), "machine": machine(), "code_version": code_version(),
                           "versions": versions(), "quick": quick}
    res["first_use"] = bench_first_use(("experiment",) if quick else ("experiment", "sweep_2_workers"))
    res["cosim_vs_floor"] = bench_cosim_vs_floor(n_events=8 if quick else 40, repeats=2 if quick else 5)
    res["batch_vs_floor"] = bench_batch_vs_floor(n_events=2 if quick else 20, repeats=1 if quick else 3,
                                                 slot_counts=(1, 32) if quick else (1, 8, 16, 32, 64))
    res["controllers"] = bench_controllers(n_events=1 if quick else 6)
    res["akhcfs_latency"] = bench_akhcfs_latency(n_events=1 if quick else 4)
    if skip_sb3:
        res["skipped"] = {"td3_vs_sb3": "skipped on request (skip_sb3)"}
    else:
        res["td3_vs_sb3"] = bench_td3_vs_sb3(steps=1500 if quick else 4000, repeats=1 if quick else 2,
                                             envs=QUICK_TD3_ENVS if quick else ENVS)
    res["sweep"] = run_all(quick=quick)
    atomic_write_text(out / "results.json", json.dumps(res, indent=2) + "\n")  # first: kept if rendering fails
    text = render_markdown(res)
    atomic_write_text(out / "RESULTS.md", text)
    print(text)
    failed = failures(res)
    if failed:
        print(f"akhcfs bench: {len(failed)} measurement(s) failed, recorded in {out / 'results.json'}: "
              + "; ".join(failed), file=sys.stderr)
        return 1
    return 0
