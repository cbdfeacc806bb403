"""The report's "differences from the paper": bullets generated from the numbers.

Nothing in the code is tuned to match the paper. Where the differences may come from is written from the sweep's
own records by :mod:`~akhcfs_sumo.report.reasons`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

from akhcfs_sumo.report.paper import (
    METRICS,
    PAPER_COLLISIONS,
    PAPER_SCENARIOS,
    PAPER_STATS,
    PAPER_TEST_EVENTS,
    name_of,
)


def differences(ctl: Sequence[str], col: dict[str, Any], stats: dict[str, Any], jerk: dict[str, Any],
                ttc_hist: dict[str, list[int]], n_events: int) -> list[str]:
    """The "differences from the paper" bullets, generated from the numbers (nothing is tuned to the paper)."""
    out: list[str] = []
    paper_ctl = [c for c in ("td3", "hcfs", "akhcfs") if c in ctl]
    if paper_ctl:
        here = ", ".join(f"{name_of(c)} {col['total'][c]} (paper {PAPER_COLLISIONS[c]})" for c in paper_ctl)
        out.append(f"**Collisions** (Table 3): {here}, on {n_events} recorded test events x "
                   f"{len(col['by_scenario'][paper_ctl[0]])} scenarios here against {PAPER_TEST_EVENTS} x "
                   f"{PAPER_SCENARIOS} in the paper.")
        order_paper = sorted(paper_ctl, key=lambda c: -PAPER_COLLISIONS[c])
        vals = [col["total"][c] for c in order_paper]
        if len(paper_ctl) > 1:
            if len(set(vals)) == 1:
                out.append(f"The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) cannot be seen here: all have "
                           f"{vals[0]}.")
            elif all(a > b for a, b in itertools.pairwise(vals)):
                out.append("The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) is reproduced.")
            elif all(a >= b for a, b in itertools.pairwise(vals)):
                out.append("The paper's ordering of collisions holds only weakly here (ties: "
                           + ", ".join(f"{name_of(c)} {col['total'][c]}" for c in order_paper) + ").")
            else:
                out.append("The paper's ordering of collisions (TD3 > HCFS > AK-HCFS) is **not** reproduced ("
                           + ", ".join(f"{name_of(c)} {col['total'][c]}" for c in order_paper) + ").")
        positions = sorted({p for c in paper_ctl for p, n in col["by_position"][c].items() if n})
        if positions:
            out.append(f"Collisions happen at follower position(s) {', '.join(str(p) for p in positions)} "
                       "(the paper: all at the fourth vehicle).")
    for m, (title, unit, tab) in METRICS.items():
        parts = []
        for c in paper_ctl:
            ours, paper = stats[m]["av"][c][2], PAPER_STATS[m][c][2]
            if math.isfinite(ours):
                parts.append(f"{name_of(c)} {ours:.4f} vs {paper:.4f} ({ours - paper:+.4f})")
        if parts:
            out.append(f"**Median {title}** (Table {tab}) [{unit}], AVs here vs the paper: " + "; ".join(parts) + ".")
    if {"td3", "akhcfs"} <= set(ctl):
        n_in = {c: stats["mean_ttc"]["n_av"][c] for c in paper_ctl}
        fewest = min(n_in, key=lambda c: n_in[c])
        out.append("**AVs with a mean TTC in 0-2.7 s** (Fig. 3): " + ", ".join(f"{name_of(c)} {n_in[c]}"
                                                                            for c in paper_ctl)
                   + f"; the paper has AK-HCFS fewest and TD3 most; here {name_of(fewest)} has the fewest.")
        lo = {c: (ttc_hist[c][0] if ttc_hist.get(c) else 0) for c in paper_ctl}
        out.append("AVs with a mean TTC in 0-0.3 s (where the paper's TD3 vehicles concentrate): "
                   + ", ".join(f"{name_of(c)} {lo[c]}" for c in paper_ctl) + ".")
    if paper_ctl:
        out.append("**AVs with mean |jerk| > 2 m/s^3** (Fig. 6): " + ", ".join(
            f"{name_of(c)} {jerk[c]['mean_above']} of {jerk[c]['n']}" for c in paper_ctl)
            + " (the paper: many for TD3, a few for HCFS, none for AK-HCFS).")
        med = [stats["mean_speed"]["av"][c][2] for c in paper_ctl]
        med = [x for x in med if math.isfinite(x)]
        if len(med) > 1:
            out.append(f"**Mean speed** medians differ by {max(med) - min(med):.4f} m/s between the controllers here "
                       "(the paper: within 0.03 m/s, 'very close').")
    if "akhcfs" not in ctl:
        out.append("AK-HCFS is not part of this sweep; its columns are missing.")
    return out
