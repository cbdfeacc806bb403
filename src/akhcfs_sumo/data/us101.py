"""The US-101 catalogue: the paper's own site, from a raw NGSIM file through the paper's data processing.

:func:`build_us101_catalogue` reads the raw US-101 slice, reconstructs every trajectory, extracts and checks
car-following events, splits train / test by leader vehicle and writes the catalogue with its manifest; a pure
function of the input file and the parameters. Its steps: docs/us101.md, section "The builder
(`akhcfs_sumo.data.us101`)".
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from akhcfs_sumo.data import extract, ngsim, reconstruction, split, validate
from akhcfs_sumo.data.build import finish_catalogue, input_entry, provenance, resolve_ngsim_root
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import DataError

US101_DIR = "us101_0750am_slice"
"""Folder of the raw US-101 slice under ``<shared>/data/ngsim``."""

US101_FILE = f"{US101_DIR}/trajectories-0750am-0805am_first2min.txt.gz"
"""The raw US-101 rows (NGSIM text format, feet), relative to ``<shared>/data/ngsim``."""

BUILD_FORMAT = 1
"""Version of this build recipe, recorded in the manifest (bump when the recipe changes)."""

DEFAULT_METHOD = "emd-butterworth"
"""The paper's reconstruction (Dong et al. 2021)."""


def build_us101_catalogue(shared: Path, out: Path | None, seed: int = 0, *,
                          lanes: Sequence[int] = extract.DEFAULT_LANES,
                          min_duration: float = extract.DEFAULT_MIN_DURATION_S,
                          method: str = DEFAULT_METHOD, drop_lane_changers: bool = True) -> Catalogue:
    """Build the US-101 catalogue from the raw slice in ``shared`` and write it to ``out`` (if given).

    Args:
        shared: the folder holding ``data/ngsim/`` (``../shared``).
        out: catalogue folder to write (its catalogue files are replaced), or None to only build.
        seed: seed of the train / test split (by leader vehicle).
        lanes: lanes kept (the paper's 1-4).
        min_duration: shortest event kept [s] (the paper's 20 s).
        method: reconstruction method of :mod:`akhcfs_sumo.data.reconstruction`.
        drop_lane_changers: leave out every vehicle that changes lane anywhere in the file (R29; 57 events
            before the plausibility check), else only cut events where a vehicle changes lane (99 events).

    Returns:
        The catalogue with its manifest (the same as the written ``MANIFEST.json``).
    """
    root = resolve_ngsim_root(Path(shared), US101_DIR)
    path = root / US101_FILE
    if not path.is_file():
        raise DataError(f"{path}: the raw US-101 slice is missing (see {root / US101_DIR / 'SOURCE.md'})")
    lanes = tuple(int(x) for x in lanes)
    raw = ngsim.read_ngsim_table(path, units="ft")
    rec = reconstruction.reconstruct_table(raw, method=method)
    events = extract.extract_events(rec, lanes=lanes, min_duration=min_duration, drop_lane_changers=drop_lane_changers,
                                    source="us101", stem="0750am", file_label=path.name,
                                    clock="ngsim-us101-0750am")
    kept, dropped = [], {}
    for e in events:  # an event with an implausible step after reconstruction is a tracking glitch: left out
        try:
            kept += validate.screen([e], prefix=str(path), locate=validate.ngsim_locator, on_implausible="refuse",
                                    min_duration=min_duration)[0]
        except DataError as exc:
            dropped[e.event_id] = str(exc).split(": ", 2)[-1]
    groups = {e.event_id: str(e.meta["leader_id"]) for e in kept}
    sp = split.make_group_split(groups, seed)
    n_test = sum(v == "test" for v in sp.values())
    in_lanes = rec[rec["lane"].isin(lanes)]
    prov = provenance(path.parent)
    manifest: dict[str, Any] = {
        "name": "akhcfs US-101 catalogue (NGSIM US-101 7:50-8:05 am, first ~2 minutes, the paper's site)",
        "build": {"function": "akhcfs_sumo.data.us101.build_us101_catalogue", "format": BUILD_FORMAT,
                  "seed": int(seed), "lanes": list(lanes), "min_duration_s": float(min_duration),
                  "lane_changers": "dropped (every follower or leader that changes lane anywhere in the file)"
                  if drop_lane_changers else "events cut where the follower or the leader changes lane",
                  "reconstruction": dict(rec.attrs["smoothed"]),
                  "split": "by leader vehicle, seeded random, test <= round(n * 456 / 1520) events"},
        "inputs": [input_entry(path, Path(shared), "us101", prov, None)],
        "counts": {"vehicles": int(raw["vehicle"].nunique()), "rows": len(raw),
                   "events_extracted": len(events), "events": len(kept), "leaders": len(set(groups.values())),
                   "dropped_implausible": dropped,
                   "train": len(kept) - n_test, "test": n_test},
        "reconstruction_stats": {"rows": f"the {len(in_lanes)} rows in lanes {list(lanes)}",
                                 **reconstruction.reconstruction_stats(raw[raw["lane"].isin(lanes)], in_lanes)},
        "units": "SI (m, m/s, m/s^2, s); dt 0.1 s",
    }
    return finish_catalogue(kept, sp, manifest, out)
