"""The report's "differences from the paper": bullets generated from the numbers, and the likeliest reasons.

Nothing in the code is tuned to match the paper; :data:`REASONS` is text the lead refines.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

from akhcfs_sumo.report.paper import METRICS, PAPER_COLLISIONS, PAPER_STATS, name_of


def differences(ctl: Sequence[str], col: dict[str, Any], stats: dict[str, Any], jerk: dict[str, Any],
                ttc_hist: dict[str, list[int]], n_events: int) -> list[str]:
    """The "differences from the paper" bullets, generated from the numbers (nothing is tuned to the paper)."""
    out: list[str] = []
    paper_ctl = [c for c in ("td3", "hcfs", "akhcfs") if c in ctl]
    if paper_ctl:
        here = ", ".join(f"{name_of(c)} {col['total'][c]} (paper {PAPER_COLLISIONS[c]})" for c in paper_ctl)
        out.append(f"**Collisions** (Table 3): {here}, on {n_events} recorded test events x "
                   f"{len(col['by_scenario'][paper_ctl[0]])} scenarios here against 456 x 15 in the paper.")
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


REASONS = [
    "TD3 model selection: our TD3 is the policy of the best of 30 noise-free evaluations on held-back training "
    "events (R19); the paper does not say which policy it tested. The last policy of the same training collided in "
    "174 of 210 held-back runs (controllers/td3_learning_curve.png): the paper's reward has no collision term and "
    "ending an episode early raises the return (R25), so an unselected TD3 drifts towards collisions. This is the "
    "likeliest reason why our TD3 has far fewer collisions than the paper's 58, and why HCFS and AK-HCFS, which build "
    "on it, have none to remove.",
    "Data: NGSIM I-80 instead of US-101 (no US-101 data was obtainable offline; docs/paper_readings.md R12). I-80 "
    "4:00-4:15 pm is congested: the leaders are slower (mean AV speed here about 8 m/s against the paper's median "
    "10.6 m/s in Table 6) and there is stop-and-go, so the speeds, TTC and jerk distributions differ.",
    "Size: 143 test events instead of 456 (our catalogue has 475 events after the paper's filters and near-duplicate "
    "removal, split 70/30), so collision counts scale down and rare events may be missing altogether.",
    "Our readings of the paper's open points (docs/paper_readings.md), notably the CACC standstill distance (R7), "
    "the CACC output bounded before blending (R24), the comfort-term scale (R10), TD3's policy_delay (R16), the "
    "hybrids' constant-speed head prediction (R5), the MCTS reward and action set (R22, R23) and the vehicle length "
    "(R3).",
    "The paper's per-vehicle statistics may include colliding vehicles and human drivers differently from ours "
    "(here: AVs only in Tables 4-6, every follower in the 'all followers' tables; a colliding run ends at contact). "
    "The paper's TD3 row of Table 4 (minimum and Q1 of 0) suggests many vehicles at contact or nearly so.",
    "SUMO's IDM for the human drivers (R11) differs from Eqs. (23)-(24) at the free-road and braking limits.",
]
"""The likeliest reasons for differences, as text the lead refines (nothing in the code is tuned to the paper)."""
