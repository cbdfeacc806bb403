"""Readers for the development sources under ``../shared/data/ngsim`` (each in its own format and units).

Every reader (:func:`read_emd`, :func:`read_teryzh`, :func:`read_zhu_mat`, :func:`read_coifman`,
:func:`read_transfollower`) returns :class:`~akhcfs_sumo.data.event.Event` objects in SI units with their
provenance in ``meta``. The sources and their readers: docs/data_format.md, section "The dev sources' readers
(`akhcfs_sumo.data.sources`)".
"""

from __future__ import annotations

import hashlib
import itertools
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import scipy.io

from akhcfs_sumo.data import extract, ngsim
from akhcfs_sumo.data.event import DT_NGSIM, Event
from akhcfs_sumo.errors import DataError, one_line

FT = ngsim.FT

EMD_DIR = "emd_i80_0400pm_durraniu"
TERYZH_DIR = "teryzh_precise_i80_0400pm"
ZHU_DIR = "zhu_i80_events"
COIFMAN_DIR = "coifman_li_2017_i80_cam6"

EMD_FILE = f"{EMD_DIR}/df.csv.gz"
ZHU_MAT_FILE = f"{ZHU_DIR}/Velocity_control_testSet.mat"
TRANSFOLLOWER_FILES = (f"{ZHU_DIR}/TransFollower_val_NGSIM.npy", f"{ZHU_DIR}/TransFollower_test_NGSIM.npy")
COIFMAN_FILE = f"{COIFMAN_DIR}/CoifmanAndLi2017.mat"

I80_CLOCK = "ngsim-i80-0400pm"
"""Id / clock namespace shared by the EMD, TeRyZh and Coifman-Li sets: NGSIM I-80 4:00-4:15 pm vehicle ids and
``t = frame_id * 0.1 s`` (checked: the 12 event pairs with equal follower and leader ids align within 1 s)."""

_EMD_COLUMNS = ("pair_id", "vehicle_id", "frame_id", "local_y", "v_length", "v_class", "v_vel", "lane_id",
                "preceding", "preceding_local_y", "preceding_length", "preceding_class", "preceding_vel",
                "preceding_acc")
_TERYZH_COLUMNS = ("t", "x_follower", "v_follower", "x_leader", "v_leader", "a_leader", "leader_length",
                   "spacing")
_TERYZH_NAME = re.compile(r"_f(\d+)_l(\d+)_(\d+)\.csv$")


def _label(path: Path) -> str:
    """``<folder>/<file>`` of a source file (what the meta records; never an absolute path)."""
    return f"{path.parent.name}/{path.name}"


def _pieces(step_ok: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) index pairs of the runs separated where ``step_ok`` (length n-1) is false."""
    n = step_ok.shape[0] + 1
    cuts = np.flatnonzero(~step_ok) + 1
    b = np.concatenate([[0], cuts, [n]])
    return [(int(s), int(e)) for s, e in itertools.pairwise(b)]


def _min_samples(min_duration: float, dt: float = DT_NGSIM) -> int:
    if min_duration < 0 or not math.isfinite(min_duration):
        raise DataError(f"min_duration must be a non-negative number of seconds, got {min_duration}")
    return max(2, math.ceil(min_duration / dt - 1e-9) + 1)


def _leader_event(event_id: str, source: str, x: np.ndarray, v: np.ndarray, a: np.ndarray, v0: float,
                  gap: np.ndarray, meta: dict[str, Any], where: str) -> Event:
    """Build and validate an event; the leader position is shifted to 0 and made non-decreasing.

    ``gap`` is the recorded bumper-to-bumper gap series (its first value is ``follower_gap0``).
    """
    for name, arr in (("position", x), ("speed", v), ("acceleration", a)):
        if not np.all(np.isfinite(arr)):
            raise DataError(f"{where}: event {event_id}: leader {name} has NaN or infinite values")
    x = np.asarray(x, dtype=np.float64) - float(x[0])
    xm = np.maximum.accumulate(x)
    fix = float(np.max(xm - x))
    if fix > 0.5:
        raise DataError(f"{where}: event {event_id}: leader position goes back by {fix:.2f} m")
    if fix > 0:
        meta["x_monotone_fix_m"] = round(fix, 6)
    gap = np.asarray(gap, dtype=np.float64)
    ev = Event(event_id, source, DT_NGSIM, xm, np.maximum(np.asarray(v, dtype=np.float64), 0.0),
               np.asarray(a, dtype=np.float64), follower_v0=float(v0), follower_gap0=float(gap[0]), meta=meta,
               follower_gap=gap)
    try:
        ev.validate()
    except DataError as exc:
        raise DataError(f"{where}: {exc}") from None
    return ev


def _read_csv(path: Path, **kw: Any) -> pd.DataFrame:
    try:
        df: pd.DataFrame = pd.read_csv(path, **kw)
        return df
    except FileNotFoundError:
        raise DataError(f"{path}: no such file") from None
    except Exception as exc:
        raise DataError(f"{path}: cannot parse as CSV ({one_line(exc)})") from None


def read_emd(path: str | Path, *, min_duration: float = extract.DEFAULT_MIN_DURATION_S) -> list[Event]:
    """Read the EMD-reconstructed I-80 pairs (``df.csv.gz``, SI, one row per pair and frame).

    Each ``pair_id`` is sorted by ``frame_id`` and split where ``frame_id`` jumps (3 pairs have gaps; the
    ``time`` column runs straight across them, so it is not used). The leader is ``preceding_local_y`` /
    ``preceding_vel`` / ``preceding_acc`` (the reconstructed acceleration, not speed differences, which are
    quantised by the source's 2-decimal rounding); the gap is ``preceding_local_y - local_y - preceding_length``.
    Event ids are ``emd:<follower>-<leader>:<piece>``.
    """
    path = Path(path)
    df = _read_csv(path)
    missing = [c for c in _EMD_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)} of the EMD pair table")
    for c in _EMD_COLUMNS[1:]:
        if not np.all(np.isfinite(pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float))):
            raise DataError(f"{path}: column {c} has NaN, infinite or non-numeric values")
    df = df.sort_values(["pair_id", "frame_id"], kind="stable")
    n_min = _min_samples(min_duration)
    events: list[Event] = []
    for pid, g in df.groupby("pair_id", sort=True):
        fr = g["frame_id"].to_numpy(dtype=np.int64)
        d = np.diff(fr)
        if np.any(d == 0):
            raise DataError(f"{path}: pair {pid}: duplicate frame_id {fr[1:][d == 0][0]}")
        for k, (s, e) in enumerate(_pieces(d == 1)):
            if e - s < n_min:
                continue
            r = g.iloc[s:e]
            first = r.iloc[0]
            meta = {"file": _label(path), "clock": I80_CLOCK, "pair_id": str(pid),
                    "follower_id": int(first["vehicle_id"]), "leader_id": int(first["preceding"]),
                    "lane": int(first["lane_id"]),
                    "start_frame": int(fr[s]), "end_frame": int(fr[e - 1]),
                    "t_start_s": round(float(fr[s]) * DT_NGSIM, 3), "piece": k,
                    "leader_length_m": float(first["preceding_length"]),
                    "follower_length_m": float(first["v_length"]),
                    "leader_class": int(first["preceding_class"]), "follower_class": int(first["v_class"])}
            ly = r["preceding_local_y"].to_numpy(dtype=np.float64)
            gap = ly - r["local_y"].to_numpy(dtype=np.float64) - r["preceding_length"].to_numpy(dtype=np.float64)
            events.append(_leader_event(f"emd:{pid}:{k}", "emd", ly, r["preceding_vel"].to_numpy(dtype=float),
                                        r["preceding_acc"].to_numpy(dtype=float), float(first["v_vel"]), gap,
                                        meta, str(path)))
    return events


def teryzh_files(folder: str | Path) -> list[Path]:
    """The per-pair CSV files of the TeRyZh folder (``train/*.csv``, ``test/*.csv``), sorted by relative path."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: TeRyZh folder does not exist")
    files = sorted(list(folder.glob("train/*.csv")) + list(folder.glob("test/*.csv")),
                   key=lambda p: p.relative_to(folder).as_posix())
    if not files:
        raise DataError(f"{folder}: no train/*.csv or test/*.csv per-pair files")
    return files


def read_teryzh(folder: str | Path, *, min_duration: float = extract.DEFAULT_MIN_DURATION_S) -> list[Event]:
    """Read the TeRyZh "precise" I-80 pairs (one CSV per pair, **feet**) into SI events.

    Files are de-duplicated by content (sha256 of the bytes): earlier extraction runs left byte-identical copies
    with another index suffix. The first file in sorted relative-path order is kept; the others are listed in its
    ``meta["duplicate_files"]``. Each file is split where ``t`` does not advance by 0.1 s. The lane comes from
    ``manifest.csv`` where the file (or, failing that, its follower-leader pair) is listed there, else ``None``.
    Event ids are ``teryzh:f<follower>_l<leader>_<index>[:<piece>]`` (piece only when a file is split).
    """
    folder = Path(folder)
    files = teryzh_files(folder)
    lane_by_path: dict[str, int] = {}
    lane_by_pair: dict[tuple[int, int], int] = {}
    man = folder / "manifest.csv"
    if man.is_file():
        m = _read_csv(man)
        if {"path", "lane", "follower", "leader"} <= set(m.columns):
            row: Any  # a named tuple of the manifest's columns (pandas types its fields as any scalar)
            for row in m.itertuples(index=False):
                if isinstance(row.lane, (int, float)) and math.isfinite(row.lane):
                    lane_by_path[str(row.path)] = int(row.lane)
                    lane_by_pair.setdefault((int(row.follower), int(row.leader)), int(row.lane))
    seen: dict[str, list[Event]] = {}
    events: list[Event] = []
    n_min = _min_samples(min_duration)
    for f in files:
        rel = f.relative_to(folder).as_posix()
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        if digest in seen:
            for ev in seen[digest]:
                ev.meta.setdefault("duplicate_files", []).append(rel)
            continue
        mt = _TERYZH_NAME.search(f.name)
        if not mt:
            raise DataError(f"{f}: file name does not end in _f<follower>_l<leader>_<index>.csv")
        fid, lid, idx = (int(g) for g in mt.groups())
        df = _read_csv(f)
        missing = [c for c in _TERYZH_COLUMNS if c not in df.columns]
        if missing:
            raise DataError(f"{f}: missing column(s) {', '.join(missing)} of the TeRyZh pair format")
        cols = {c: pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64) for c in _TERYZH_COLUMNS}
        for c, arr in cols.items():
            if not np.all(np.isfinite(arr)):
                raise DataError(f"{f}: column {c} has NaN, infinite or non-numeric values")
        t = cols["t"]
        seen[digest] = mine = []
        lane = lane_by_path.get(rel, lane_by_pair.get((fid, lid)))
        pieces = _pieces(np.abs(np.diff(t) - DT_NGSIM) < 1e-6)
        for k, (s, e) in enumerate(pieces):
            if e - s < n_min:
                continue
            eid = f"teryzh:f{fid}_l{lid}_{idx:05d}" + (f":{k}" if len(pieces) > 1 else "")
            meta = {"file": f"{folder.name}/{rel}", "clock": I80_CLOCK, "sha256": digest, "follower_id": fid,
                    "leader_id": lid, "index": idx, "lane": lane, "t_start_s": round(float(t[s]), 3),
                    "t_end_s": round(float(t[e - 1]), 3),
                    "leader_length_m": round(float(cols["leader_length"][s]) * FT, 6)}
            mine.append(_leader_event(eid, "teryzh", cols["x_leader"][s:e] * FT, cols["v_leader"][s:e] * FT,
                                      cols["a_leader"][s:e] * FT, cols["v_follower"][s] * FT,
                                      cols["spacing"][s:e] * FT, meta, str(f)))
        events.extend(mine)
    return events


def _zhu_events(arrays: Sequence[Any], path: Path, prefix: str, source: str, min_duration: float,
                extra_meta: dict[str, Any]) -> list[Event]:
    """Events from N x 4 [spacing, v_f, v_l - v_f, v_l] arrays (Zhu et al. format)."""
    n_min = _min_samples(min_duration)
    events: list[Event] = []
    width = max(3, len(str(len(arrays) - 1)))
    for i, arr in enumerate(arrays):
        try:
            arr = np.asarray(arr, dtype=np.float64)
        except (TypeError, ValueError):
            raise DataError(f"{path}: event {i} is not a numeric matrix") from None
        if arr.ndim != 2 or arr.shape[1] != 4:
            raise DataError(f"{path}: event {i} has shape {arr.shape}, expected N x 4 "
                            "[spacing, v_follower, dv, v_leader]")
        if not np.all(np.isfinite(arr)):
            raise DataError(f"{path}: event {i} has NaN or infinite values")
        if arr.shape[0] < n_min:
            continue
        gap, vf, dv, vl = arr.T
        if np.max(np.abs(vl - vf - dv)) > 1e-3:
            raise DataError(f"{path}: event {i}: column 3 is not v_leader - v_follower (not the Zhu format?)")
        x = np.concatenate([[0.0], np.cumsum(0.5 * DT_NGSIM * (vl[1:] + vl[:-1]))])
        meta = {"file": _label(path), "index": i, "lane": None, "follower_id": None, "leader_id": None,
                "positions": "leader position = trapezoidal integral of the leader speed", **extra_meta}
        events.append(_leader_event(f"{prefix}:{i:0{width}d}", source, x, vl, np.gradient(vl, DT_NGSIM),
                                    float(vf[0]), gap, meta, str(path)))
    return events


def read_zhu_mat(path: str | Path, *, min_duration: float = extract.DEFAULT_MIN_DURATION_S) -> list[Event]:
    """Read Zhu et al.'s I-80 test events (``Velocity_control_testSet.mat``, variable ``validationData``).

    Each cell is N x 4 ``[spacing (m), v_follower, v_leader - v_follower, v_leader (m/s)]`` at 0.1 s. There are
    no positions, ids or times: the leader position is rebuilt by the trapezoidal rule
    ``x[k] = x[k-1] + dt * (v[k-1] + v[k]) / 2`` from ``x[0] = 0`` (so ``x`` is exactly consistent with ``v``), the
    acceleration by central differences of the speed, and the spacing is taken as the bumper-to-bumper gap.
    Event ids are ``zhu:vc_test:<index>`` (index into the cell array).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:
        raise DataError(f"{path}: cannot read as a MATLAB .mat file ({one_line(exc)})") from None
    if "validationData" not in mat:
        raise DataError(f"{path}: no variable validationData (have: "
                        f"{sorted(k for k in mat if not k.startswith('__'))})")
    cells = np.asarray(mat["validationData"], dtype=object).ravel()
    return _zhu_events(list(cells), path, "zhu:vc_test", "zhu", min_duration,
                       {"repository_file": "MeixinZhu/Velocity_control testSet.mat"})


def read_transfollower(path: str | Path, *, allow_gpl_pickle: bool = False,
                       min_duration: float = extract.DEFAULT_MIN_DURATION_S) -> list[Event]:
    """Read a TransFollower ``.npy`` event file (same N x 4 format as :func:`read_zhu_mat`) -- opt-in only.

    These files come from a GPL-3.0 repository and are pickled numpy object arrays (loading a pickle can run
    code), so they are read only with ``allow_gpl_pickle=True`` and are never part of the shipped catalogue.
    Event ids are ``zhu_tf:<file stem>:<index>``, source ``zhu_tf``.
    """
    path = Path(path)
    if not allow_gpl_pickle:
        raise DataError(f"{path}: TransFollower files are GPL-3.0 and stored as pickled object arrays; pass "
                        "allow_gpl_pickle=True to read them (they are never part of the shipped catalogue)")
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    try:
        arr = np.load(path, allow_pickle=True)
    except Exception as exc:
        raise DataError(f"{path}: cannot read as a numpy .npy file ({one_line(exc)})") from None
    stem = path.stem.replace("TransFollower_", "")
    return _zhu_events(list(np.asarray(arr, dtype=object).ravel()), path, f"zhu_tf:{stem}", "zhu_tf",
                       min_duration, {"licence": "GPL-3.0 (repository licence)"})


def read_coifman(path: str | Path, *, lanes: Sequence[int] | None = extract.DEFAULT_LANES,
                 min_duration: float = extract.DEFAULT_MIN_DURATION_S, smooth: bool = False,
                 default_length: float = extract.DEFAULT_VEHICLE_LENGTH_M) -> list[Event]:
    """Read the Coifman & Li (2017) manual re-extraction (``.mat``, NGSIM column order, feet) via the extractor.

    The file has no vehicle lengths, so the gap uses ``default_length`` (meta ``length_imputed``). It is a careful
    manual extraction, so no smoothing by default. Event ids are ``coifman:CoifmanAndLi2017:f<f>_l<l>_<k>``.
    """
    path = Path(path)
    table = ngsim.read_ngsim_table(path, units="ft")
    events = extract.extract_events(table, lanes=lanes, min_duration=min_duration, smooth=smooth,
                                    default_length=default_length, source="coifman", file_label=_label(path),
                                    clock=I80_CLOCK)
    return events
