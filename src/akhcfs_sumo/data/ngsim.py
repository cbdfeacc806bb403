"""Reader for the original NGSIM trajectory format, with its plausibility and wrong-unit checks.

:func:`read_ngsim_table` reads NGSIM ``.txt`` / ``.csv`` (optionally gzipped) or an N x 18 MATLAB ``.mat`` file in
feet (or metres) and returns an SI table; :func:`check_table_units` refuses wrong units and bad values with a
:class:`~akhcfs_sumo.errors.DataError`. The accepted inputs and the checks: docs/data_format.md, section "The reader
(`akhcfs_sumo.data.ngsim`)".
"""

from __future__ import annotations

import gzip
import re
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd
import scipy.io

from akhcfs_sumo.data.event import DT_NGSIM
from akhcfs_sumo.data.smoothing import gradient_per_run
from akhcfs_sumo.errors import DataError, one_line

FT = 0.3048
"""Metres per foot (exact)."""

NGSIM_COLUMNS: tuple[str, ...] = (
    "Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "Global_X", "Global_Y",
    "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID", "Preceding", "Following", "Space_Headway",
    "Time_Headway",
)
"""The 18 columns of the original NGSIM trajectory files, in file order."""

REQUIRED_COLUMNS: tuple[str, ...] = ("Vehicle_ID", "Frame_ID", "Local_Y", "v_Vel", "Lane_ID", "Preceding")
"""Columns without which no car-following event can be extracted."""

MIN_MEDIAN_LENGTH_M = 2.5
"""A median vehicle length below this after ft->m conversion means the file was metric (metres passed as feet)."""

MAX_MEDIAN_LENGTH_M = 8.0
"""A median vehicle length above this in a file read as metric means the file was in feet."""

MIN_P95_SPEED_MS = 5.0
"""A 95th-percentile speed below this after ft->m conversion suggests a metric file (metres passed as feet).

Even the congested I-80 4:00 pm data has a 95th percentile of 14-16 m/s; as feet that would be 4.3-4.7 m/s."""

MIN_WIDTH_M, MAX_WIDTH_M = 1.0, 3.5
"""Plausible range of the median vehicle width [m] (cars are ~1.8 m)."""

MIN_LANE_WIDTH_M, MAX_LANE_WIDTH_M = 2.0, 6.0
"""Plausible range of the lane width [m] estimated from ``Local_X`` per lane (US freeway lanes are 3.66 m)."""

MAX_P95_SPEED_MS = 45.0
"""A 95th-percentile speed above this (162 km/h) in a file read as metric suggests feet passed as metres."""

DXDT_RATIO_RANGE = (0.75, 1.33)
"""Accepted range of median(position change per frame / dt) / speed; outside it units or frame rate are mixed."""

TABLE_COLUMNS: tuple[str, ...] = ("vehicle", "frame", "y", "v", "a", "lane", "preceding", "length", "v_class")
"""Columns of the SI trajectory table returned by :func:`read_ngsim_table`."""

_ALIASES = {c.lower(): c for c in NGSIM_COLUMNS}


def _file_stem(path: Path) -> str:
    """File name without ``.gz`` and the data extension (``trajectories-0750am-0805am.txt.gz`` -> ``...-0805am``)."""
    name = path.name
    for ext in (".gz",):
        if name.lower().endswith(ext):
            name = name[: -len(ext)]
    stem = Path(name).stem
    return stem or path.name


def is_number(token: str) -> bool:
    """Whether ``token`` parses as a float (a header cell does not)."""
    try:
        float(token)
    except ValueError:
        return False
    return True


def _read_text_frame(path: Path) -> pd.DataFrame:
    """Read a CSV / whitespace text file (optionally gzip) with or without header into raw NGSIM-named columns.

    A UTF-8 byte-order mark at the start is fine.
    """
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    try:
        with opener(path, "rt", encoding="utf-8-sig", errors="replace") as f:
            first = f.readline()
            while first and not first.strip():
                first = f.readline()
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: cannot read ({one_line(exc)})") from None
    if not first.strip():
        raise DataError(f"{path}: file is empty")
    sep = "," if "," in first else r"\s+"
    tokens = [t for t in re.split(r"[,\s]+", first.strip()) if t]
    has_header = not all(is_number(t) for t in tokens)
    try:
        df = pd.read_csv(path, sep=sep, header=0 if has_header else None, compression="infer", low_memory=False,
                         encoding="utf-8-sig")
    except Exception as exc:  # pandas raises many exception types for malformed text
        raise DataError(f"{path}: cannot parse as an NGSIM trajectory file ({one_line(exc)})") from None
    if has_header:
        df.columns = [str(c).strip() for c in df.columns]
    else:
        if df.shape[1] != len(NGSIM_COLUMNS):
            raise DataError(f"{path}: {df.shape[1]} columns and no header; a header-less NGSIM file has the "
                            f"{len(NGSIM_COLUMNS)} columns {', '.join(NGSIM_COLUMNS)}")
        df.columns = list(NGSIM_COLUMNS)
    return df


def _read_mat_frame(path: Path) -> pd.DataFrame:
    """Read a ``.mat`` file with an N x 18 matrix in NGSIM column order (e.g. Coifman & Li 2017)."""
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:
        raise DataError(f"{path}: cannot read as a MATLAB .mat file ({one_line(exc)})") from None
    candidates = [k for k, v in mat.items() if not k.startswith("__") and isinstance(v, np.ndarray)
                  and v.ndim == 2 and v.shape[1] == len(NGSIM_COLUMNS) and v.dtype.kind in "fiu"]
    if not candidates:
        raise DataError(f"{path}: no N x {len(NGSIM_COLUMNS)} numeric matrix in NGSIM column order found "
                        f"(variables: {sorted(k for k in mat if not k.startswith('__'))})")
    key = "data" if "data" in candidates else sorted(candidates)[0]
    return pd.DataFrame(np.asarray(mat[key], dtype=np.float64), columns=list(NGSIM_COLUMNS))


def read_ngsim_raw(path: str | Path) -> pd.DataFrame:
    """Read an NGSIM-format file (``.csv``, ``.txt``, optionally ``.gz``, or ``.mat``) with canonical column names.

    Column names are matched case-insensitively to :data:`NGSIM_COLUMNS`; unknown columns are kept as they are.
    No unit conversion and no checks beyond readability happen here (see :func:`read_ngsim_table`).
    """
    path = Path(path)
    if not path.is_file():
        raise DataError(f"{path}: no such file")
    if path.suffix.lower() == ".mat":
        df = _read_mat_frame(path)
    else:
        df = _read_text_frame(path)
    rename = {c: _ALIASES[c.lower()] for c in df.columns if c.lower() in _ALIASES}
    canon = [rename.get(c, c) for c in df.columns]
    dupes = sorted({c for c in canon if canon.count(c) > 1})
    if dupes:
        raise DataError(f"{path}: column(s) {dupes} appear more than once (names compared case-insensitively)")
    return df.rename(columns=rename)


def _numeric(df: pd.DataFrame, col: str, path: Path) -> np.ndarray:
    """Column ``col`` as float64, DataError naming the column if anything is non-numeric, NaN or infinite."""
    s = df[col]
    arr = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64) if s.dtype.kind not in "fiu" \
        else s.to_numpy(dtype=np.float64)
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        where = ""
        if "Vehicle_ID" in df.columns and "Frame_ID" in df.columns:
            where = f", first at vehicle {df['Vehicle_ID'].iloc[i]} frame {df['Frame_ID'].iloc[i]}"
        raise DataError(f"{path}: column {col} has {int(bad.sum())} NaN, infinite or non-numeric value(s)"
                        f" (row {i + 1}{where})")
    return arr


def _as_int(arr: np.ndarray, col: str, path: Path) -> np.ndarray:
    """Integer-valued float array to int64, DataError if any value is fractional."""
    r: np.ndarray = np.rint(arr)
    if np.any(np.abs(arr - r) > 1e-6):
        i = int(np.argmax(np.abs(arr - r) > 1e-6))
        raise DataError(f"{path}: column {col} must hold integers, found {arr[i]} (row {i + 1})")
    return r.astype(np.int64)


def _check_frames(veh: np.ndarray, frame: np.ndarray, path: Path, sort_frames: bool) -> np.ndarray:
    """Row order that sorts by (vehicle, frame); DataError for duplicate or (unless sorting) decreasing frames."""
    if sort_frames:
        order = np.lexsort((frame, veh))
    else:
        order = np.argsort(veh, kind="stable")
    v_s, f_s = veh[order], frame[order]
    same = v_s[1:] == v_s[:-1]
    d = f_s[1:] - f_s[:-1]
    back = same & (d < 0)
    if back.any():
        k = int(np.argmax(back))
        raise DataError(f"{path}: non-monotone Frame_ID for vehicle {v_s[k + 1]} (frame {f_s[k + 1]} after "
                        f"{f_s[k]}; {int(back.sum())} such row(s)); sort the file by Vehicle_ID, Frame_ID or "
                        "pass sort_frames=True")
    dup = same & (d == 0)
    if dup.any():
        k = int(np.argmax(dup))
        raise DataError(f"{path}: duplicate Frame_ID {f_s[k]} for vehicle {v_s[k]} "
                        f"({int(dup.sum())} duplicated row(s))")
    return order


def check_table_units(table: pd.DataFrame, path: str | Path, units: str, *, length_filled: bool = True) -> None:
    """Raise :class:`DataError` if the SI ``table`` looks like it was read in the wrong units.

    Checks (after conversion to SI): the median vehicle length (one value per vehicle; skipped when the file has
    no lengths) must be at least 2.5 m when read as feet and at most 8 m when read as metres; likewise the median
    width (1.0 / 3.5 m) and the lane spacing in ``Local_X`` (2 / 6 m) where the file fills them; the
    95th-percentile speed must be at least 5 m/s when the file was read as feet (a metric file read as feet gives
    ~0.3x the speed) and at most 45 m/s when read as metres; and the
    position change per frame divided by 0.1 s must match the recorded speed within a factor 0.75-1.33 (else
    position and speed are in different units, or frames are not 0.1 s apart).
    """
    path = Path(path)
    if table.empty:
        return
    if length_filled:
        lengths = table.groupby("vehicle", sort=False)["length"].median().to_numpy()
        lengths = lengths[lengths > 0]
        if lengths.size:
            med = float(np.median(lengths))
            if units == "ft" and med < MIN_MEDIAN_LENGTH_M:
                raise DataError(f"{path}: median vehicle length is {med:.2f} m after the ft->m conversion (cars "
                                f"are ~4.5 m): the file looks metric (metres passed as feet); use units='m'")
            if units == "m" and med > MAX_MEDIAN_LENGTH_M:
                raise DataError(f"{path}: median vehicle length is {med:.1f} m (cars are ~4.5 m): the file looks "
                                f"like feet passed as metres; use units='ft'")
    hint = "use units='m'" if units == "ft" else "use units='ft'"
    wrong = "the file looks metric (metres passed as feet)" if units == "ft" else \
        "the file looks like feet passed as metres"
    if "width" in table.columns:
        widths = table.groupby("vehicle", sort=False)["width"].median().to_numpy()
        widths = widths[widths > 0]
        if widths.size:
            med = float(np.median(widths))
            if (units == "ft" and med < MIN_WIDTH_M) or (units == "m" and med > MAX_WIDTH_M):
                raise DataError(f"{path}: median vehicle width is {med:.2f} m (cars are ~1.8 m): {wrong}; {hint}")
    if "local_x" in table.columns:
        lx = table[(table["lane"] >= 1) & (table["lane"] <= 6)].groupby("lane")["local_x"].median()
        if lx.size >= 2:
            slope = float(np.polyfit(lx.index.to_numpy(dtype=float), lx.to_numpy(), 1)[0])
            if (units == "ft" and 0 < slope < MIN_LANE_WIDTH_M) or (units == "m" and slope > MAX_LANE_WIDTH_M):
                raise DataError(f"{path}: lanes are {slope:.2f} m apart in Local_X (US freeway lanes are 3.66 m): "
                                f"{wrong}; {hint}")
    v = table["v"].to_numpy()
    p95 = float(np.percentile(v, 95))
    if units == "ft" and p95 < MIN_P95_SPEED_MS:
        raise DataError(f"{path}: 95th-percentile speed is {p95:.2f} m/s after the ft->m conversion, implausibly "
                        f"low for a freeway: the file looks metric (metres passed as feet); use units='m' "
                        f"(or check_units=False for a genuinely jammed file)")
    if units == "m" and p95 > MAX_P95_SPEED_MS:
        raise DataError(f"{path}: 95th-percentile speed is {p95:.1f} m/s, implausibly high: the file looks like "
                        f"feet passed as metres; use units='ft'")
    veh = table["vehicle"].to_numpy()
    fr = table["frame"].to_numpy()
    y = table["y"].to_numpy()
    step = (veh[1:] == veh[:-1]) & (fr[1:] - fr[:-1] == 1)
    vm = 0.5 * (v[1:] + v[:-1])
    use = step & (vm > 2.0)
    if use.sum() >= 20:
        ratio = float(np.median((y[1:] - y[:-1])[use] / DT_NGSIM / vm[use]))
        lo, hi = DXDT_RATIO_RANGE
        if not lo <= ratio <= hi:
            raise DataError(f"{path}: position change per frame is {ratio:.2f} x the recorded speed (expected ~1): "
                            f"Local_Y and v_Vel are in different units, or frames are not 0.1 s apart")


def read_ngsim_table(path: str | Path, *, units: Literal["ft", "m"] = "ft", location: str | None = None,
                     sort_frames: bool = False, check_units: bool = True) -> pd.DataFrame:
    """Read an NGSIM trajectory file into an SI table sorted by (vehicle, frame), after plausibility checks.

    Args:
        path: ``.csv`` / ``.txt`` (optionally ``.gz``) in the NGSIM format, or a ``.mat`` N x 18 matrix.
        units: ``"ft"`` (NGSIM standard: ft, ft/s, ft/s^2) or ``"m"`` (already metric).
        location: for files with a ``Location`` column holding several sites (data.gov export): the one to keep.
        sort_frames: sort each vehicle's rows by frame instead of rejecting an unsorted file.
        check_units: run the wrong-unit checks of :func:`check_table_units` (disable only for a genuinely odd file).

    Returns:
        A DataFrame with columns :data:`TABLE_COLUMNS`: ``vehicle``, ``frame`` (int64), ``y`` front-bumper
        longitudinal position [m], ``v`` [m/s], ``a`` [m/s^2] (from ``v_Acc``, or speed differences if absent),
        ``lane``, ``preceding`` (int64, 0 = none), ``length`` [m] (0 = unknown), ``v_class`` (0 = unknown),
        and, where the file fills them, ``local_x`` [m], ``width`` [m] and ``global_time_ms`` (NGSIM
        ``Global_Time``, epoch ms).
        ``table.attrs`` holds ``path``, ``stem``, ``units`` and ``length_filled``.
    """
    path = Path(path)
    if units not in ("ft", "m"):
        raise DataError(f"{path}: units must be 'ft' or 'm', got {units!r}")
    df = read_ngsim_raw(path)
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise DataError(f"{path}: missing NGSIM column(s) {', '.join(missing)} (have: "
                        f"{', '.join(map(str, df.columns[:25]))})")
    loc_col = next((c for c in df.columns if str(c).lower() == "location"), None)
    if loc_col is not None:
        locs = sorted(df[loc_col].astype(str).str.strip().str.lower().unique())
        if location is not None:
            df = df[df[loc_col].astype(str).str.strip().str.lower() == location.strip().lower()]
            if df.empty:
                raise DataError(f"{path}: no rows with Location {location!r} (have: {', '.join(locs)})")
        elif len(locs) > 1:
            raise DataError(f"{path}: rows from several locations ({', '.join(locs)}); choose one with location=")
    if df.empty:
        raise DataError(f"{path}: no data rows")
    df = df.reset_index(drop=True)
    veh = _as_int(_numeric(df, "Vehicle_ID", path), "Vehicle_ID", path)
    frame = _as_int(_numeric(df, "Frame_ID", path), "Frame_ID", path)
    order = _check_frames(veh, frame, path, sort_frames)
    f = 1.0 if units == "m" else FT
    y = _numeric(df, "Local_Y", path) * f
    v = _numeric(df, "v_Vel", path) * f
    if np.any(v < -1e-6):
        i = int(np.argmax(v < -1e-6))
        raise DataError(f"{path}: negative speed v_Vel = {v[i] / f:g} at vehicle {veh[i]} frame {frame[i]}")
    lane = _as_int(_numeric(df, "Lane_ID", path), "Lane_ID", path)
    pre = _as_int(_numeric(df, "Preceding", path), "Preceding", path)
    has_acc = "v_Acc" in df.columns
    acc = _numeric(df, "v_Acc", path) * f if has_acc else np.full(len(df), np.nan)
    length = _numeric(df, "v_Length", path) * f if "v_Length" in df.columns else np.zeros(len(df))
    vcls = _as_int(_numeric(df, "v_Class", path), "v_Class", path) if "v_Class" in df.columns \
        else np.zeros(len(df), dtype=np.int64)
    table = pd.DataFrame({"vehicle": veh, "frame": frame, "y": y, "v": np.maximum(v, 0.0), "a": acc,
                          "lane": lane, "preceding": np.where(pre > 0, pre, 0), "length": length,
                          "v_class": vcls}).iloc[order].reset_index(drop=True)
    if "Local_X" in df.columns:
        lx = _numeric(df, "Local_X", path) * f
        if np.any(lx != 0):
            table["local_x"] = lx[order]
    if "v_Width" in df.columns:
        w = _numeric(df, "v_Width", path) * f
        if np.any(w != 0):
            table["width"] = w[order]
    if "Global_Time" in df.columns:
        gt = _numeric(df, "Global_Time", path)
        if np.any(gt != 0):
            table["global_time_ms"] = np.rint(gt[order]).astype(np.int64)
    length_filled = bool(np.any(table["length"].to_numpy() > 0))
    acc_filled = has_acc and bool(np.any(table["a"].to_numpy() != 0))
    if not acc_filled:
        table["a"] = gradient_per_run(table, table["v"].to_numpy())
    table.attrs.update({"path": str(path), "stem": _file_stem(path), "units": units,
                        "length_filled": length_filled})
    if check_units:
        check_table_units(table, path, units, length_filled=length_filled)
    return table
