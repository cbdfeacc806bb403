"""``akhcfs report`` (the paper's tables and figures of a sweep) and ``akhcfs sites`` (two sweeps side by side)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from akhcfs_sumo.cli import SITE_SWEEPS
from akhcfs_sumo.cli.common import plain_name
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.report import build_report
from akhcfs_sumo.report.sites import compare_sites, site_labels


def run(args: argparse.Namespace) -> int:
    """``akhcfs report``: build the report and print where it is."""
    sdir = Path(args.results) if args.results else RESULTS_DIR / plain_name(args.name)
    rep = build_report(sdir, args.out)
    print(f"report: {rep['path']} ({len(rep['figures'])} figures in {Path(rep['path']).parent / 'figures'})")
    return 0


def sites(args: argparse.Namespace) -> int:
    """``akhcfs sites``: the evaluations named by ``--names`` side by side, written to ``--out``.

    Without ``--names``: the evaluations of the three shipped sites (:data:`akhcfs_sumo.cli.SITE_SWEEPS`), those
    not run yet left out with a note on stderr.
    """
    if args.names is None:
        names = [n for n in SITE_SWEEPS if (RESULTS_DIR / n / "sweep.json").is_file()]
        for n in SITE_SWEEPS:
            if n not in names:
                data = n.partition("_")[2]
                how = f"make evaluate DATA={data} STRESS=0" if data else "make evaluate"
                print(f"note: {RESULTS_DIR / n} has no sweep yet ({how}): left out", file=sys.stderr)
        if len(names) < 2:
            raise UserError(f"only {len(names)} of the site evaluations {', '.join(SITE_SWEEPS)} exist in "
                            f"{RESULTS_DIR}: run them first, or name two sweeps with --names")
    else:
        names = [n.strip() for n in args.names.split(",") if n.strip()]
    if len(names) < 2:
        raise UserError(f"--names {args.names!r}: give at least two sweep names, e.g. evaluation,evaluation_us101")
    labels = site_labels([plain_name(n, "--names") for n in names])
    out = Path(args.out) if args.out else RESULTS_DIR / "sites.md"
    compare_sites({labels[n]: RESULTS_DIR / n for n in names}, out)
    print(f"sites: {out} ({', '.join(f'{labels[n]} = {n}' for n in names)})")
    return 0
