"""``akhcfs realism``: the project's models in the place of the real followers of a catalogue (docs/openacc.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from akhcfs_sumo.cli.common import data_label
from akhcfs_sumo.data.build import catalogue_folder, load_data
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.data.openacc import load_reference
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.realism.page import write_realism


def run(args: argparse.Namespace) -> int:
    """Run the realism check and write its page; print where it is."""
    controllers = [c.strip().lower() for c in args.controllers.split(",") if c.strip()]
    if args.events is not None and args.events < 1:
        raise UserError(f"--events {args.events}: must be at least 1")
    folder = catalogue_folder(args.data) or Path(args.data)
    cat = load_data(args.data)
    ref = load_reference(folder, cat)
    if args.events is not None:
        keep = list(cat)[: args.events]
        cat = Catalogue(keep, {e.event_id: cat.split_of[e.event_id] for e in keep if e.event_id in cat.split_of},
                        cat.manifest)
    out = Path(args.out) if args.out else RESULTS_DIR / "realism"

    def progress(i: int, n: int) -> None:
        if i == n or i % 20 == 0:
            print(f"realism: {i} / {n} events", file=sys.stderr, flush=True)

    command = " ".join(["akhcfs realism", *(["--data", str(args.data)] if args.data != "openacc" else []),
                        *(["--controllers", ",".join(controllers)] if controllers != ["cacc"] else []),
                        *(["--events", str(args.events)] if args.events is not None else [])])
    page = write_realism(cat, ref, out, data_label(args.data), controllers, progress, command)
    print(f"realism: {page} ({len(cat)} events; figure {page.parent / 'realism.png'})")
    return 0
