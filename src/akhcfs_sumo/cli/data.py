"""``akhcfs data build`` (the shipped catalogue from ../shared) and ``akhcfs data info`` (describe events)."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from akhcfs_sumo.data.build import build_default_catalogue, load_data


def run(args: argparse.Namespace) -> int:
    """Build the shipped catalogue from ../shared, or describe a catalogue / data file."""
    if args.data_cmd == "build":
        cat = build_default_catalogue(Path(args.shared), Path(args.out), seed=args.seed)
        counts = {s: sum(1 for v in cat.split_of.values() if v == s) for s in sorted(set(cat.split_of.values()))}
        print(f"catalogue: {len(cat)} events {counts}, data version {cat.data_version}, written to {args.out}")
        return 0
    cat = load_data(args.data)
    durations = np.array([e.duration for e in cat])
    print(f"{len(cat)} events, data version {cat.data_version}")
    if cat.split_of:
        for s in sorted(set(cat.split_of.values())):
            print(f"  {s}: {sum(1 for v in cat.split_of.values() if v == s)}")
    sources: dict[str, int] = {}
    for e in cat:
        sources[e.source] = sources.get(e.source, 0) + 1
    print("  sources: " + ", ".join(f"{k} {v}" for k, v in sorted(sources.items())))
    print(f"  duration: {durations.min():.1f}-{durations.max():.1f} s (median {np.median(durations):.1f}); "
          f"longest travel {max(e.travel for e in cat):.0f} m")
    return 0
