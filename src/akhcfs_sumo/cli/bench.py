"""``akhcfs bench``: the benchmarks (``make bench``; :mod:`akhcfs_sumo.bench`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from akhcfs_sumo.bench import main as bench_main


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks and write benchmarks/results.json and benchmarks/RESULTS.md."""
    return bench_main(quick=args.quick, out_dir=Path(args.out))
