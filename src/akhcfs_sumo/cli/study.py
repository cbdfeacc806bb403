"""``akhcfs study``: the spectrum of TD3 policies and whether the hybrids rescue them (``make study``).

Parses nothing itself: the parser is in :func:`akhcfs_sumo.cli.build_parser`; the study is
:func:`akhcfs_sumo.study.run_study` (docs/study.md).
"""

from __future__ import annotations

import argparse
import sys

from akhcfs_sumo.cli.evaluate import parse_seeds
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.study import StudySettings, run_study
from akhcfs_sumo.study.diagnosis import run_diagnosis
from akhcfs_sumo.study.extension import run_extension

DEFAULT_SEEDS = "0-4"
"""the training seeds of the study (at least 5, so that a claim rests on several seeds)"""
QUICK_SEEDS = "0-1"
"""the training seeds of ``--quick``"""


def run(args: argparse.Namespace) -> int:
    """Run or continue the study; 1 if any run of its sweeps failed (rerun to retry them)."""
    if args.diagnose:
        page = run_diagnosis(args.out or str(RESULTS_DIR / "study"), progress=not args.no_progress)
        print(f"study --diagnose: {page}")
        return 0
    if args.extension:
        page = run_extension(args.out or str(RESULTS_DIR / "study"), workers=args.workers, backend=args.backend,
                             batch=args.batch, progress=not args.no_progress,
                             policies=[x.strip() for x in args.policies.split(",")] if args.policies else None)
        print(f"study --extension: {page}")
        return 0
    if args.steps is not None and args.steps < 1:
        raise UserError(f"--steps must be >= 1, got {args.steps}")
    if args.no_peer and args.peer_hybrids:
        raise UserError("--peer-hybrids runs the hybrids with the peer's policies: it cannot go with --no-peer")
    seeds = args.seeds if args.seeds is not None else (QUICK_SEEDS if args.quick else DEFAULT_SEEDS)
    settings = StudySettings(seeds=tuple(parse_seeds(seeds)), quick=args.quick, steps=args.steps,
                             delay_seed=args.delay_seed, peer=not args.no_peer, peer_hybrids=args.peer_hybrids,
                             energy=not args.no_energy)
    out = args.out or str(RESULTS_DIR / ("study_quick" if args.quick else "study"))
    info = run_study(settings, out, workers=args.workers, backend=args.backend, batch=args.batch,
                     progress=not args.no_progress)
    if info["n_failed_runs"]:
        print(f"study: {info['n_failed_runs']} runs failed (each sweep's failed.csv under {out}/eval); rerun the "
              "same command to retry them", file=sys.stderr)
        return 1
    return 0
