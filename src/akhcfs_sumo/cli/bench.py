"""``akhcfs bench``: the benchmarks (``make bench``; :mod:`akhcfs_sumo.bench`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from akhcfs_sumo.bench import main as bench_main
from akhcfs_sumo.errors import UserError

SKIP_SB3_OPTION = "--skip-sb3"
"""The option of ``akhcfs bench`` that leaves out the TD3 vs Stable-Baselines3 comparison (where the parser has it)."""


def run(args: argparse.Namespace) -> int:
    """Run the benchmarks and write ``results.json`` and ``RESULTS.md`` under ``--out``; the exit status.

    A missing optional extra (Stable-Baselines3) is a one-line error before anything runs; ``--skip-sb3`` (read
    only where the parser defines it) leaves that comparison out, and the error names it only then.
    """
    skip = getattr(args, "skip_sb3", None)
    if args.out is None and args.quick:
        raise UserError("bench --quick needs --out DIR: its figures would replace the committed full results in "
                        "benchmarks/")
    out = Path(args.out or "benchmarks")
    return bench_main(quick=args.quick, out_dir=out, skip_sb3=bool(skip),
                      skip_hint=SKIP_SB3_OPTION if skip is not None else None)
