"""Trajectory reconstruction of the paper (Section 4.1): EMD + Butterworth after Dong et al. (2021).

:func:`reconstruct_trajectory` cleans measurement errors, decomposes each contiguous run's speed by EMD, low-passes
the high-frequency IMFs and rebuilds consistent kinematics (method ``"emd-butterworth"``; ``"butterworth"`` is
:func:`akhcfs_sumo.data.smoothing.smooth_trajectory`); :func:`reconstruct_table` applies a method to an SI table,
:func:`trajectory_stats` / :func:`reconstruction_stats` measure the result. The readings, their thresholds and the
measured numbers: docs/data_format.md, section "Trajectory reconstruction (`akhcfs_sumo.data.reconstruction`)".
"""

from __future__ import annotations

import copy
import itertools
import math
from importlib.metadata import version
from typing import Any, Literal

import numpy as np
import pandas as pd

from akhcfs_sumo.data.event import DT_NGSIM
from akhcfs_sumo.data.smoothing import (
    DEFAULT_CUTOFF_HZ,
    DEFAULT_FILTER_ORDER,
    PAD_S,
    _butter,
    _butterworth_record,
    _kinematics,
    _lowpass,
    _min_filter_samples,
    _smooth,
    gradient_per_run,
    run_bounds,
)
from akhcfs_sumo.errors import DataError

METHODS: tuple[str, ...] = ("emd-butterworth", "butterworth")
"""Accepted reconstruction methods: the paper's (Dong et al. 2021) and the Butterworth-only approximation."""

DEFAULT_METHOD = "emd-butterworth"
"""The paper's reconstruction."""

Decomposed = Literal["speed", "position"]

OUTLIER_WINDOW_S = 2.0
"""Window of the running median of the speed that measurement errors are judged against [s] (21 samples)."""

OUTLIER_K = 6.0
"""A speed more than this many robust standard deviations from the running median marks a measurement error."""

OUTLIER_FLOOR_MS = 2.0
"""...and more than this far from it [m/s] (a 0.2 m jump within one 0.1 s frame), so smooth runs keep their data."""

OUTLIER_MAX_S = 0.5
"""Longest burst of flagged speeds that is replaced [s]; longer deviations are left to the filter."""

ACC_PLAUSIBLE_MS2 = 4.0
"""|a| above which :func:`trajectory_stats` counts a sample as implausibly hard [m/s^2]."""

JERK_PLAUSIBLE_MS3 = 15.0
"""|jerk| above which :func:`trajectory_stats` counts a sample as implausible [m/s^3] (the bound of the jerk
analysis of Punzo et al. 2011, used e.g. by Table 1-2 of J. Adv. Transp. 2023, doi:10.1155/2023/2661136)."""


def check_method(method: str) -> str:
    """``method`` if it is one of :data:`METHODS`, else a :class:`DataError` naming the accepted ones."""
    if method not in METHODS:
        raise DataError(f"unknown reconstruction method {method!r}; accepted: {', '.join(METHODS)}")
    return method


def pyemd_version() -> str:
    """Installed version of the ``EMD-signal`` distribution (PyEMD)."""
    return version("EMD-signal")


def imf_mean_frequency(imf: np.ndarray, dt: float) -> float:
    """Mean frequency of an oscillating component from its zero crossings [Hz]: crossings / (2 x duration)."""
    n = int(imf.shape[0])
    if n < 2:
        return 0.0
    neg = np.signbit(imf)
    crossings = int(np.count_nonzero(neg[1:] != neg[:-1]))
    return crossings / (2.0 * (n - 1) * dt)


def reject_measurement_errors(y: np.ndarray, dt: float = DT_NGSIM) -> tuple[np.ndarray, int]:
    """Replace short bursts of implausible position jumps (stage 0 of the module docstring).

    Returns:
        ``(y_clean, n_replaced)``: a copy of ``y`` with the flagged positions interpolated, and how many.
    """
    y = np.asarray(y, dtype=np.float64)
    n = y.shape[0]
    if n < 4:
        return y.copy(), 0
    from scipy.ndimage import median_filter

    d = np.diff(y) / dt
    w = min(2 * round(OUTLIER_WINDOW_S / dt / 2) + 1, d.shape[0] - (1 - d.shape[0] % 2))
    med = np.asarray(median_filter(d, size=w, mode="mirror"), dtype=np.float64)
    r = np.abs(d - med)
    bad_d = r > max(OUTLIER_K * 1.4826 * float(np.median(r)), OUTLIER_FLOOR_MS)
    edges = np.diff(np.concatenate([[0], bad_d.astype(np.int8), [0]]))
    max_len = max(1, round(OUTLIER_MAX_S / dt))
    for s, e in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if e - s > max_len:
            bad_d[s:e] = False
    bad = np.zeros(n, dtype=bool)
    bad[:-1] |= bad_d
    bad[1:] |= bad_d
    good = np.flatnonzero(~bad)
    if not bad.any() or good.size < 2:
        return y.copy(), 0
    idx = np.arange(n)
    out = np.interp(idx, good, y[good])
    lo, hi = int(good[0]), int(good[-1])
    out[:lo] = y[lo] - (lo - idx[:lo]) * dt * med[max(lo - 1, 0)]
    out[hi + 1:] = y[hi] + (idx[hi + 1:] - hi) * dt * med[min(hi, n - 2)]
    return out, int(bad.sum())


def _emd(signal: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """PyEMD's EMD of ``signal``: ``(imfs, residue)``, ``imfs`` of shape ``(k, n)`` (``k`` may be 0)."""
    from PyEMD.EMD import EMD  # type: ignore[import-untyped]

    emd = EMD(spline_kind="cubic", nbsym=2)
    emd.emd(signal, np.arange(signal.shape[0]) * dt)
    imfs, residue = emd.get_imfs_and_residue()
    return (np.asarray(imfs, dtype=np.float64).reshape(-1, signal.shape[0]),
            np.asarray(residue, dtype=np.float64).reshape(signal.shape[0]))


def _emd_butterworth(y: np.ndarray, dt: float, ba: tuple[np.ndarray, np.ndarray], imf_min_hz: float,
                     decompose: Decomposed) -> np.ndarray:
    """Stages 1-2 of the module docstring: the filtered position (before the kinematics)."""
    n = y.shape[0]
    pad = min(round(PAD_S / dt), n - 1)
    ext = np.concatenate([2.0 * y[0] - y[pad:0:-1], y, 2.0 * y[-1] - y[-2:-pad - 2:-1]])
    t = np.arange(ext.shape[0]) * dt
    if decompose == "speed":
        trend = np.zeros(ext.shape[0])
        signal = np.gradient(ext, dt)
    else:
        trend = np.polyval(np.polyfit(t, ext, 1), t)
        signal = ext - trend
    imfs, residue = _emd(signal, dt)
    core = slice(pad, pad + n)
    high = np.array([imf_mean_frequency(c[core], dt) > imf_min_hz for c in imfs], dtype=bool)
    out = trend + residue + imfs[~high].sum(axis=0)
    if high.any():
        out = out + _lowpass(imfs[high].sum(axis=0), dt, ba)
    out = out[core]
    if decompose == "position":
        return np.asarray(out, dtype=np.float64)
    x = np.concatenate([[0.0], np.cumsum(0.5 * dt * (out[1:] + out[:-1]))])
    return np.asarray(x + float(np.mean(y - x)), dtype=np.float64)


def reconstruct_trajectory(y: np.ndarray, dt: float = DT_NGSIM, *, method: str = DEFAULT_METHOD,
                           cutoff_hz: float = DEFAULT_CUTOFF_HZ, order: int = DEFAULT_FILTER_ORDER,
                           imf_min_hz: float | None = None, decompose: Decomposed = "speed",
                           reject_outliers: bool | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reconstruct position, speed and acceleration of one contiguous run from its measured positions.

    Args:
        y: positions [m] at a fixed step (one vehicle, consecutive frames).
        dt: step [s].
        method: ``"emd-butterworth"`` (the paper's, see the module docstring) or ``"butterworth"``
            (:func:`~akhcfs_sumo.data.smoothing.smooth_trajectory`).
        cutoff_hz: cut-off of the Butterworth low-pass [Hz].
        order: Butterworth order (doubled by the forward-backward pass).
        imf_min_hz: IMFs whose mean frequency is above this are low-passed (default: ``cutoff_hz``);
            ``"emd-butterworth"`` only.
        decompose: signal EMD decomposes, ``"speed"`` (default) or ``"position"``; ``"emd-butterworth"`` only.
        reject_outliers: replace short bursts of implausible jumps first (:func:`reject_measurement_errors`);
            default: yes for ``"emd-butterworth"``, no for ``"butterworth"``.

    Returns:
        ``(x, v, a)`` [m, m/s, m/s^2], each of the input's shape: ``v >= 0``, ``x`` non-decreasing and equal to
        ``x[0]`` plus the trapezoidal integral of ``v``, ``a`` the central differences of ``v``.
    """
    check_method(method)
    if decompose not in ("speed", "position"):
        raise DataError(f"decompose must be 'speed' or 'position', got {decompose!r}")
    ba = _butter(dt, cutoff_hz, order)
    sel = cutoff_hz if imf_min_hz is None else float(imf_min_hz)
    if not (math.isfinite(sel) and sel >= 0):
        raise DataError(f"imf_min_hz must be a non-negative frequency, got {imf_min_hz!r}")
    y = np.asarray(y, dtype=np.float64)
    if y.ndim != 1 or not np.all(np.isfinite(y)):
        raise DataError("positions must be a 1-d array of finite numbers")
    if reject_outliers is None:
        reject_outliers = method == "emd-butterworth"
    if reject_outliers:
        y, _ = reject_measurement_errors(y, dt)
    if method == "butterworth" or y.shape[0] < _min_filter_samples(ba):
        return _smooth(y, dt, ba)
    return _kinematics(_emd_butterworth(y, dt, ba, sel, decompose), dt)


def method_record(method: str = DEFAULT_METHOD, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                  order: int = DEFAULT_FILTER_ORDER, imf_min_hz: float | None = None,
                  decompose: Decomposed = "speed", reject_outliers: bool | None = None) -> dict[str, Any]:
    """What :func:`reconstruct_table` records in ``attrs["smoothed"]`` (and events in ``meta["smoothed"]``).

    ``"butterworth"`` without outlier rejection records what :func:`~akhcfs_sumo.data.smoothing.smooth_table`
    records (method ``"butterworth-filtfilt"``), so ``smooth=True`` and ``reconstruct="butterworth"`` agree.
    """
    check_method(method)
    rej = (method == "emd-butterworth") if reject_outliers is None else bool(reject_outliers)
    rec: dict[str, Any]
    if method == "butterworth":
        rec = _butterworth_record(cutoff_hz, order)
    else:
        rec = {"method": "emd-butterworth", "reference": "Dong et al. 2021, Physica A 583:126295",
               "decomposed": decompose, "cutoff_hz": float(cutoff_hz), "order": int(order),
               "imf_min_hz": float(cutoff_hz if imf_min_hz is None else imf_min_hz),
               "imf_frequency": "zero crossings / (2 duration)", "pad_s": PAD_S,
               "emd": {"package": "EMD-signal", "version": pyemd_version(), "spline_kind": "cubic", "nbsym": 2}}
    if rej:
        rec["outliers"] = {"window_s": OUTLIER_WINDOW_S, "k_mad": OUTLIER_K, "floor_ms": OUTLIER_FLOOR_MS,
                           "max_s": OUTLIER_MAX_S}
    return rec


def reconstruct_table(table: pd.DataFrame, *, method: str = DEFAULT_METHOD, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                      order: int = DEFAULT_FILTER_ORDER, imf_min_hz: float | None = None,
                      decompose: Decomposed = "speed", reject_outliers: bool | None = None,
                      dt: float = DT_NGSIM) -> pd.DataFrame:
    """Apply :func:`reconstruct_trajectory` to every contiguous run of an SI table (returns a copy).

    Runs are maximal blocks of rows of one vehicle with consecutive frames
    (:func:`~akhcfs_sumo.data.smoothing.run_bounds`; sort by vehicle and frame first). Columns ``y``, ``v`` and
    ``a`` are replaced, the rest kept; ``attrs["smoothed"]`` records :func:`method_record`.
    """
    rec = method_record(method, cutoff_hz=cutoff_hz, order=order, imf_min_hz=imf_min_hz, decompose=decompose,
                        reject_outliers=reject_outliers)
    out = table.copy()
    y = table["y"].to_numpy(dtype=np.float64)
    ny = y.copy()
    nv = table["v"].to_numpy(dtype=np.float64).copy()
    na = table["a"].to_numpy(dtype=np.float64).copy()
    for s, e in itertools.pairwise(run_bounds(table)):
        ny[s:e], nv[s:e], na[s:e] = reconstruct_trajectory(
            y[s:e], dt, method=method, cutoff_hz=cutoff_hz, order=order, imf_min_hz=imf_min_hz,
            decompose=decompose, reject_outliers=reject_outliers)
    out["y"], out["v"], out["a"] = ny, nv, na
    out.attrs = dict(table.attrs)
    out.attrs["smoothed"] = rec
    return out


def _cumtrapz(values: np.ndarray, dt: float) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(0.5 * dt * (values[1:] + values[:-1]))])


def _q(values: np.ndarray, qs: dict[str, float]) -> dict[str, float | None]:
    if values.size == 0:
        return {k: None for k in qs}
    return {k: float(np.percentile(values, q)) for k, q in qs.items()}


def trajectory_stats(table: pd.DataFrame, *, dt: float = DT_NGSIM, derive: bool = False) -> dict[str, Any]:
    """Physical-consistency and plausibility statistics of an SI trajectory table, as JSON-able numbers.

    Per contiguous run (:func:`~akhcfs_sumo.data.smoothing.run_bounds`): the integration residuals
    ``|y - (y0 + cumulative trapezoid of v)|`` and ``|v - (v0 + cumulative trapezoid of a)|``; jerk as forward
    differences of ``a``; jerk sign inversions (consecutive jerk samples of opposite sign), per second and as the
    share of 1-s windows (10 jerk samples, non-overlapping) with more than one inversion - the jerk analysis of
    the NGSIM-accuracy literature (Punzo et al. 2011; e.g. J. Adv. Transp. 2023, doi:10.1155/2023/2661136).

    Args:
        table: SI table with ``vehicle``, ``frame``, ``y``, ``v``, ``a``.
        dt: frame step [s].
        derive: ignore the ``v`` / ``a`` columns and use central differences of ``y`` within runs instead (the raw
            data's own kinematics, as opposed to the speeds and accelerations recorded in the file).

    Returns:
        Keys ``rows``, ``runs``, ``x_resid_m`` / ``v_resid_ms`` (``max``, ``p99``), ``v_min_ms``, ``a_ms2``
        (``min``, ``p1``, ``p50``, ``p99``, ``max``), ``jerk_abs_ms3`` (``p50``, ``p99``, ``max``),
        ``frac_abs_a_gt_4``, ``frac_abs_jerk_gt_15``, ``jerk_sign_changes_per_s``,
        ``frac_1s_windows_multi_jerk_sign_changes``; statistics of nothing are None.
    """
    y = table["y"].to_numpy(dtype=np.float64)
    if derive:
        v = gradient_per_run(table, y, dt)
        a = gradient_per_run(table, v, dt)
    else:
        v = table["v"].to_numpy(dtype=np.float64)
        a = table["a"].to_numpy(dtype=np.float64)
    b = run_bounds(table) if len(table) else np.zeros(1, dtype=np.int64)
    rx: list[np.ndarray] = []
    rv: list[np.ndarray] = []
    jerks: list[np.ndarray] = []
    flips = windows = multi = 0
    for s, e in itertools.pairwise(b):
        rx.append(np.abs(y[s] + _cumtrapz(v[s:e], dt) - y[s:e]))
        rv.append(np.abs(v[s] + _cumtrapz(a[s:e], dt) - v[s:e]))
        j = np.diff(a[s:e]) / dt
        jerks.append(j)
        sg = np.sign(j)
        inv = sg[1:] * sg[:-1] < 0
        flips += int(np.count_nonzero(inv))
        w = round(1.0 / dt)
        for k in range(0, j.shape[0] - w + 1, w):
            windows += 1
            multi += int(np.count_nonzero(inv[k:k + w - 1]) > 1)
    empty = np.zeros(0)
    rxa = np.concatenate(rx) if rx else empty
    rva = np.concatenate(rv) if rv else empty
    ja = np.abs(np.concatenate(jerks)) if jerks else empty

    def frac(mask: np.ndarray) -> float | None:
        return float(np.mean(mask)) if mask.size else None

    return {
        "rows": len(table), "runs": max(len(b) - 1, 0),
        "x_resid_m": {"max": float(rxa.max()) if rxa.size else None, **_q(rxa, {"p99": 99})},
        "v_resid_ms": {"max": float(rva.max()) if rva.size else None, **_q(rva, {"p99": 99})},
        "v_min_ms": float(v.min()) if v.size else None,
        "a_ms2": {"min": float(a.min()) if a.size else None, **_q(a, {"p1": 1, "p50": 50, "p99": 99}),
                  "max": float(a.max()) if a.size else None},
        "jerk_abs_ms3": {**_q(ja, {"p50": 50, "p99": 99}), "max": float(ja.max()) if ja.size else None},
        "frac_abs_a_gt_4": frac(np.abs(a) > ACC_PLAUSIBLE_MS2),
        "frac_abs_jerk_gt_15": frac(ja > JERK_PLAUSIBLE_MS3),
        "jerk_sign_changes_per_s": flips / (ja.size * dt) if ja.size else None,
        "frac_1s_windows_multi_jerk_sign_changes": multi / windows if windows else None,
    }


def reconstruction_stats(raw_table: pd.DataFrame, rec_table: pd.DataFrame, *,
                         dt: float = DT_NGSIM) -> dict[str, Any]:
    """Quality of a reconstruction: :func:`trajectory_stats` before and after, and how far positions moved.

    Args:
        raw_table: the table as read (its ``v`` / ``a`` columns are the file's).
        rec_table: :func:`reconstruct_table` of it (same rows in the same order).
        dt: frame step [s].

    Returns:
        ``{"method": attrs["smoothed"], "raw": stats of the file's columns, "raw_differentiated": stats of the raw
        positions' central differences, "reconstructed": stats of rec_table, "position_change_m": {"rms", "p99",
        "max"} of |y_rec - y_raw|}``, JSON-able.
    """
    if len(raw_table) != len(rec_table) or not (
            np.array_equal(raw_table["vehicle"].to_numpy(), rec_table["vehicle"].to_numpy())
            and np.array_equal(raw_table["frame"].to_numpy(), rec_table["frame"].to_numpy())):
        raise DataError("reconstruction_stats: the two tables must hold the same (vehicle, frame) rows in order")
    dy = np.abs(rec_table["y"].to_numpy(dtype=np.float64) - raw_table["y"].to_numpy(dtype=np.float64))
    return {
        "method": copy.deepcopy(rec_table.attrs.get("smoothed")),
        "raw": trajectory_stats(raw_table, dt=dt),
        "raw_differentiated": trajectory_stats(raw_table, dt=dt, derive=True),
        "reconstructed": trajectory_stats(rec_table, dt=dt),
        "position_change_m": {"rms": float(np.sqrt(np.mean(dy ** 2))) if dy.size else None,
                              **_q(dy, {"p99": 99}), "max": float(dy.max()) if dy.size else None},
    }
