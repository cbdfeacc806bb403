"""``akhcfs report``: the paper's tables and figures from an evaluation sweep (:mod:`akhcfs_sumo.report`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from akhcfs_sumo.cli.common import plain_name
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.report import build_report


def run(args: argparse.Namespace) -> int:
    """``akhcfs report``: build the report and print where it is."""
    sdir = Path(args.results) if args.results else RESULTS_DIR / plain_name(args.name)
    rep = build_report(sdir, args.out)
    print(f"report: {rep['path']} ({len(rep['figures'])} figures in {Path(rep['path']).parent / 'figures'})")
    return 0
