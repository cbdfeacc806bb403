"""Car-following event extraction from an SI NGSIM trajectory table (the paper's Section 4.1).

:func:`extract_events` cuts follower-leader pairs into events (chosen lanes, no lane change, the same leader, no
frame gap, at least ``min_duration``); :func:`read_ngsim_events` reads an NGSIM file and extracts in one step,
optionally reconstructing first. The rules: docs/data_format.md, section "The extractor
(`akhcfs_sumo.data.extract`)".
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from akhcfs_sumo.data.event import DT_NGSIM, Event
from akhcfs_sumo.data.ngsim import read_ngsim_table
from akhcfs_sumo.data.reconstruction import METHODS, check_method, reconstruct_table
from akhcfs_sumo.data.smoothing import DEFAULT_CUTOFF_HZ
from akhcfs_sumo.data.validate import MIN_DURATION_S
from akhcfs_sumo.errors import DataError

DEFAULT_LANES: tuple[int, ...] = (1, 2, 3, 4)
"""The paper's lane selection (US-101 lanes 1-4: away from the on/off ramps and the auxiliary lane)."""

DEFAULT_MIN_DURATION_S = MIN_DURATION_S
"""The paper drops car-following events shorter than 20 s (:data:`akhcfs_sumo.data.validate.MIN_DURATION_S`, the one
value every input format is held to)."""

DEFAULT_VEHICLE_LENGTH_M = 4.5
"""Length assumed where a file has no vehicle lengths (Coifman & Li): a typical NGSIM passenger car (~14.8 ft)."""


def extract_events(table: pd.DataFrame, *, lanes: Iterable[int] | None = DEFAULT_LANES,
                   min_duration: float = DEFAULT_MIN_DURATION_S, smooth: bool = False,
                   cutoff_hz: float = DEFAULT_CUTOFF_HZ, default_length: float = DEFAULT_VEHICLE_LENGTH_M,
                   drop_lane_changers: bool = False, source: str = "ngsim", stem: str | None = None,
                   file_label: str | None = None, clock: str | None = None,
                   reconstruct: str | None = None) -> list[Event]:
    """Extract car-following events (leader trajectory + follower initial state) from an SI NGSIM table.

    An event is a maximal run of frames of one follower in which: the follower has a ``Preceding`` vehicle that
    is the same vehicle throughout; both are present at every frame (consecutive frames, no gaps); both are in the
    same lane, which is one of ``lanes`` and does not change. Runs shorter than ``min_duration`` are dropped.

    Args:
        table: output of :func:`~akhcfs_sumo.data.ngsim.read_ngsim_table`.
        lanes: allowed lanes (``None``: all).
        min_duration: minimum event duration [s], measured as ``(n_samples - 1) * dt``.
        smooth: the former switch for ``reconstruct="butterworth"`` (kept: ``True`` means exactly that).
        cutoff_hz: low-pass cut-off of the reconstruction [Hz].
        default_length: leader length [m] used for the bumper-to-bumper gap where the file has none.
        drop_lane_changers: also drop every follower or leader that ever changes lane anywhere in the file (a
            stricter reading of "deletes the data involving lane changes").
        source: the events' ``source`` and id prefix.
        stem: file stem in the id, ``<source>:<stem>:f<follower>_l<leader>_<k>``; default from ``table.attrs``.
        file_label: file name recorded in the meta (default: the file's name).
        clock: namespace of the file's vehicle ids and frame clock, recorded as ``meta["clock"]`` for the
            identity rule of :mod:`akhcfs_sumo.data.dedup` (default ``ngsim:<stem>``: ids of one file).
        reconstruct: reconstruct positions / speeds / accelerations of every vehicle first (for raw NGSIM) with
            this method of :func:`~akhcfs_sumo.data.reconstruction.reconstruct_table`: ``"emd-butterworth"``
            (the paper's, Dong et al. 2021) or ``"butterworth"``; ``None``: the table as it is (unless
            ``smooth``). The method's record goes into each event's ``meta["smoothed"]``.

    Returns:
        Validated events in file order of (follower, start frame); ``k`` numbers the runs of the same
        (follower, leader) pair, counting runs of any length, so ids do not depend on ``min_duration``.
    """
    if min_duration < 0 or not math.isfinite(min_duration):
        raise DataError(f"min_duration must be a non-negative number of seconds, got {min_duration}")
    method = resolve_reconstruct(reconstruct, smooth)
    stem = stem or str(table.attrs.get("stem", "file"))
    file_label = file_label or Path(str(table.attrs.get("path", stem))).name
    clock = clock or f"ngsim:{stem}"
    if table.empty:
        return []
    t = table.sort_values(["vehicle", "frame"], kind="stable").reset_index(drop=True)
    t.attrs = dict(table.attrs)
    if method is not None:
        t = reconstruct_table(t, method=method, cutoff_hz=cutoff_hz)
    length_filled = bool(table.attrs.get("length_filled", np.any(t["length"].to_numpy() > 0)))
    lead = t[["vehicle", "frame", "y", "v", "a", "lane", "length", "v_class"]].add_prefix("l_")
    m = t.merge(lead, how="left", left_on=["preceding", "frame"], right_on=["l_vehicle", "l_frame"], sort=False)
    found = m["l_vehicle"].notna().to_numpy()
    veh = m["vehicle"].to_numpy()
    fr = m["frame"].to_numpy()
    pre = m["preceding"].to_numpy()
    lane = m["lane"].to_numpy()
    l_lane = np.where(found, m["l_lane"].fillna(-1).to_numpy(), -1).astype(np.int64)
    valid = (pre > 0) & found & (l_lane == lane)
    if lanes is not None:
        valid &= np.isin(lane, np.asarray(list(lanes), dtype=np.int64))
    if drop_lane_changers:
        n_lanes = t.groupby("vehicle")["lane"].nunique()
        changers = n_lanes.index[n_lanes.to_numpy() > 1].to_numpy()
        valid &= ~np.isin(veh, changers) & ~np.isin(pre, changers)
    n = len(m)
    new = np.ones(n, dtype=bool)
    new[1:] = ((veh[1:] != veh[:-1]) | (fr[1:] - fr[:-1] != 1) | (pre[1:] != pre[:-1])
               | (lane[1:] != lane[:-1]) | (valid[1:] != valid[:-1]))
    starts = np.flatnonzero(new & valid)
    bounds = np.flatnonzero(new)
    ends = np.append(bounds[1:], n)[np.searchsorted(bounds, starts)]
    dt = DT_NGSIM
    min_n = max(2, math.ceil(min_duration / dt - 1e-9) + 1)
    y, v = m["y"].to_numpy(), m["v"].to_numpy()
    ly, lv, la = m["l_y"].to_numpy(), m["l_v"].to_numpy(), m["l_a"].to_numpy()
    llen, flen = m["l_length"].to_numpy(), m["length"].to_numpy()
    lcls, fcls = m["l_v_class"].to_numpy(), m["v_class"].to_numpy()
    gtime = m["global_time_ms"].to_numpy() if "global_time_ms" in m.columns else None
    counter: dict[tuple[int, int], int] = {}
    smoothed = t.attrs["smoothed"] if method is not None else None
    events: list[Event] = []
    for s, e in zip(starts, ends, strict=True):
        key = (int(veh[s]), int(pre[s]))
        k = counter.get(key, 0)
        counter[key] = k + 1
        if e - s < min_n:
            continue
        x_raw = ly[s:e] - ly[s]
        x = np.maximum.accumulate(x_raw)
        fix = float(np.max(x - x_raw))
        L_l = float(llen[s]) if length_filled and llen[s] > 0 else default_length
        L_f = float(flen[s]) if length_filled and flen[s] > 0 else default_length
        meta: dict[str, Any] = {
            "file": file_label, "clock": clock, "follower_id": key[0], "leader_id": key[1], "lane": int(lane[s]),
            "start_frame": int(fr[s]), "end_frame": int(fr[e - 1]), "t_start_s": round(float(fr[s]) * dt, 3),
            "leader_length_m": round(L_l, 4), "follower_length_m": round(L_f, 4),
            "length_imputed": not (length_filled and llen[s] > 0),
            "leader_class": int(lcls[s]), "follower_class": int(fcls[s]),
        }
        if fix > 0:
            meta["x_monotone_fix_m"] = round(fix, 4)
        if gtime is not None:
            meta["global_time_ms"] = int(gtime[s])
        if smoothed:
            meta["smoothed"] = copy.deepcopy(smoothed)
        ev = Event(f"{source}:{stem}:f{key[0]}_l{key[1]}_{k}", source, dt, x.astype(np.float64),
                   np.maximum(lv[s:e], 0.0).astype(np.float64), la[s:e].astype(np.float64),
                   follower_v0=float(v[s]), follower_gap0=float(ly[s] - y[s] - L_l), meta=meta,
                   follower_gap=(ly[s:e] - y[s:e] - L_l).astype(np.float64))
        ev.validate()
        events.append(ev)
    return events


def resolve_reconstruct(reconstruct: str | None, smooth: bool = False) -> str | None:
    """The reconstruction method ``extract_events`` applies: ``reconstruct``, or ``"butterworth"`` for ``smooth``.

    Raises:
        DataError: ``reconstruct`` is not one of the accepted methods, or ``smooth=True`` asks for another one.
    """
    if reconstruct is None:
        return "butterworth" if smooth else None
    if not isinstance(reconstruct, str):
        raise DataError(f"reconstruct must be None or one of {', '.join(METHODS)}; got {reconstruct!r}")
    method = check_method(reconstruct)
    if smooth and method != "butterworth":
        raise DataError(f"smooth=True means reconstruct='butterworth'; it contradicts reconstruct={reconstruct!r}")
    return method


def read_ngsim_events(path: str | Path, *, units: Literal["ft", "m"] = "ft",
                      lanes: Sequence[int] | None = DEFAULT_LANES,
                      min_duration: float = DEFAULT_MIN_DURATION_S, smooth: bool = False,
                      cutoff_hz: float = DEFAULT_CUTOFF_HZ, default_length: float = DEFAULT_VEHICLE_LENGTH_M,
                      drop_lane_changers: bool = False, location: str | None = None, sort_frames: bool = False,
                      check_units: bool = True, source: str = "ngsim", reconstruct: str | None = None) -> list[Event]:
    """Read an NGSIM trajectory file and extract its car-following events.

    See :func:`~akhcfs_sumo.data.ngsim.read_ngsim_table` (``units``, ``location``, ``sort_frames``,
    ``check_units``) and :func:`extract_events` (the others) for the arguments.
    """
    resolve_reconstruct(reconstruct, smooth)  # a wrong method fails before the file is read
    table = read_ngsim_table(path, units=units, location=location, sort_frames=sort_frames, check_units=check_units)
    return extract_events(table, lanes=lanes, min_duration=min_duration, smooth=smooth, cutoff_hz=cutoff_hz,
                          default_length=default_length, drop_lane_changers=drop_lane_changers, source=source,
                          reconstruct=reconstruct)
