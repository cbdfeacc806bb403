"""The paper's Case-2 rule (Fig. 13): which recorded event represents the test set.

Pure functions of the events' leader speeds; the sweep keeps the speed traces of the chosen event's runs, and the
report draws them.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import DataError


def _modal_bin(values: Sequence[float], width: float = 1.0) -> tuple[float, dict[float, int]]:
    """The most populated ``width`` bin (floor) of ``values`` (ties: the lower bin) and all bin counts."""
    counts = Counter(math.floor(v / width) * width for v in values)
    best = max(counts.items(), key=lambda kv: (kv[1], -kv[0]))[0]
    return best, dict(sorted(counts.items()))


def case2_event(events: Sequence[Event], width: float = 1.0) -> dict[str, Any]:
    """The paper's Case-2 rule for the representative event (Fig. 13), on the given (test) events.

    1. Bin the events by the leader's mean speed (``width`` = 1 m/s bins) and keep the most populated bin (the
       paper: 13 groups of its 456 test events, the largest 86 events at 12-13 m/s).
    2. Within it, bin by the leader's minimum speed and, separately, by its maximum speed; keep the most populated
       group of each (paper: 9 groups, largest 27 at 5-6 m/s; 11 groups, largest 20 at 22-23 m/s).
    3. Among the events in both modal groups take the one with the largest minimum speed, then the largest maximum
       speed (paper: "the leading vehicle with the largest minimum speed and maximum speed in the group").

    Ties between bins go to the lower bin; ties between events to the smaller event id. If no event lies in both
    modal groups, the candidates are the modal minimum-speed group (``fallback = True``).
    """
    evs = [e for e in events]
    if not evs:
        raise DataError("no events to choose the Case-2 event from")
    mean = {e.event_id: float(np.mean(e.v)) for e in evs}
    vmin = {e.event_id: float(np.min(e.v)) for e in evs}
    vmax = {e.event_id: float(np.max(e.v)) for e in evs}
    mbin, mcounts = _modal_bin(list(mean.values()), width)
    group = [e.event_id for e in evs if math.floor(mean[e.event_id] / width) * width == mbin]
    lo_bin, lo_counts = _modal_bin([vmin[i] for i in group], width)
    hi_bin, hi_counts = _modal_bin([vmax[i] for i in group], width)
    in_lo = {i for i in group if math.floor(vmin[i] / width) * width == lo_bin}
    in_hi = {i for i in group if math.floor(vmax[i] / width) * width == hi_bin}
    cand = sorted(in_lo & in_hi)
    fallback = not cand
    if fallback:
        cand = sorted(in_lo)
    best = sorted(cand, key=lambda i: (-vmin[i], -vmax[i], i))[0]
    return {"event_id": best, "rule": "case2", "bin_width": width, "n_events": len(evs),
            "mean_bin": [mbin, mbin + width], "n_mean_bins": len(mcounts), "n_in_mean_bin": len(group),
            "min_bin": [lo_bin, lo_bin + width], "n_min_bins": len(lo_counts), "n_in_min_bin": len(in_lo),
            "max_bin": [hi_bin, hi_bin + width], "n_max_bins": len(hi_counts), "n_in_max_bin": len(in_hi),
            "n_candidates": len(cand), "fallback": fallback, "mean_speed": mean[best], "min_speed": vmin[best],
            "max_speed": vmax[best]}
