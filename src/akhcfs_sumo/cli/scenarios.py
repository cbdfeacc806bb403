"""``akhcfs scenarios``: the mixed scenarios (H/A strings)."""

from __future__ import annotations

import argparse

from akhcfs_sumo.scenarios import mixed_scenarios


def run(args: argparse.Namespace) -> int:
    """Print the mixed scenarios."""
    print(" ".join(mixed_scenarios(args.followers)))
    return 0
