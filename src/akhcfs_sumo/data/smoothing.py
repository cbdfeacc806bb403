"""Trajectory reconstruction: derivatives within contiguous runs and the Butterworth smoothing of positions.

:func:`smooth_trajectory` is a zero-phase Butterworth low-pass on the position with consistent speed and
acceleration (:func:`_kinematics`), an approximation of the paper's EMD + Butterworth method of
:mod:`akhcfs_sumo.data.reconstruction`; :func:`smooth_table` applies it to every contiguous run of an SI table. How
it relates to the paper's method: docs/data_format.md, section "Butterworth smoothing (`akhcfs_sumo.data.smoothing`)".
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.data.event import DT_NGSIM
from akhcfs_sumo.errors import DataError

DEFAULT_CUTOFF_HZ = 0.4
"""Default cut-off of the Butterworth low-pass of :func:`smooth_trajectory` [Hz] (see its docstring)."""

DEFAULT_FILTER_ORDER = 2
"""Default Butterworth order (applied forwards and backwards, so the effective order is twice this)."""

PAD_S = 3.0
"""Length of the odd padding at each end of a series before the zero-phase filter [s] (see :func:`_lowpass`)."""


def run_bounds(table: pd.DataFrame) -> np.ndarray:
    """Start indices (plus the final end) of contiguous runs: same vehicle, consecutive frames."""
    veh = table["vehicle"].to_numpy()
    fr = table["frame"].to_numpy()
    brk = np.flatnonzero((veh[1:] != veh[:-1]) | (fr[1:] - fr[:-1] != 1)) + 1
    return np.concatenate([[0], brk, [len(table)]]).astype(np.int64)


def gradient_per_run(table: pd.DataFrame, values: np.ndarray, dt: float = DT_NGSIM) -> np.ndarray:
    """Central-difference derivative of ``values`` within each contiguous run (0 for single-sample runs)."""
    out = np.zeros(len(values))
    b = run_bounds(table)
    for s, e in itertools.pairwise(b):
        if e - s >= 2:
            out[s:e] = np.gradient(values[s:e], dt)
    return out


def smooth_trajectory(y: np.ndarray, dt: float = DT_NGSIM, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                      order: int = DEFAULT_FILTER_ORDER) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Reconstruct position, speed and acceleration from a noisy position series (approximation of Dong et al.).

    Dong et al. (2021) decompose the trajectory by empirical mode decomposition (EMD) and low-pass the
    high-frequency intrinsic mode functions with a Butterworth filter (:mod:`akhcfs_sumo.data.reconstruction`).
    This function keeps only the second half of that idea: a zero-phase Butterworth low-pass
    (``scipy.signal.butter`` + ``filtfilt`` with :data:`PAD_S` seconds of odd padding, so no time lag, no bias on a
    trend and no ringing at the ends) on the position, then :func:`_kinematics`: the position made non-decreasing
    (no reversing on a freeway), the speed by central differences (``v >= 0``), the position re-integrated from
    that speed by the trapezoidal rule (so ``x`` is consistent with ``v``), and the acceleration by central
    differences of the speed.

    Args:
        y: positions [m] at a fixed step.
        dt: step [s].
        cutoff_hz: cut-off frequency of the low-pass [Hz]. Default 0.4 Hz: on EMD-reconstructed I-80 leader
            traces with white position noise of 0.1 / 0.3 m added, its speed error is at or next to the lowest of
            0.3-0.7 Hz (RMSE 0.08 / 0.15 m/s, acceleration 0.29 / 0.39 m/s^2); driver manoeuvres have little
            energy above it.
        order: Butterworth order (doubled by the forward-backward pass).

    Returns:
        ``(x, v, a)``: smoothed position [m], speed [m/s] and acceleration [m/s^2], each of the input's shape.
        A series too short for the filter (fewer than ``3 * (order + 1) + 1`` samples) is only differentiated.
    """
    y = np.asarray(y, dtype=np.float64)
    return _smooth(y, dt, _butter(dt, cutoff_hz, order))


def _butter(dt: float, cutoff_hz: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass coefficients, DataError for a cut-off outside (0, Nyquist)."""
    from scipy.signal import butter

    nyq = 0.5 / dt
    if not 0 < cutoff_hz < nyq:
        raise DataError(f"smoothing cut-off {cutoff_hz} Hz must be between 0 and the Nyquist frequency {nyq} Hz")
    if not (isinstance(order, int) and 1 <= order <= 8):
        raise DataError(f"Butterworth order must be an integer in 1..8, got {order!r}")
    b, a = butter(order, cutoff_hz, fs=1.0 / dt)
    return b, a


def _min_filter_samples(ba: tuple[np.ndarray, np.ndarray]) -> int:
    """Fewest samples :func:`_lowpass` filters (``filtfilt``'s odd padding needs ``3 * (order + 1)`` of them)."""
    b, a = ba
    return 3 * max(len(a), len(b)) + 1


def _lowpass(y: np.ndarray, dt: float, ba: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Zero-phase Butterworth low-pass of ``y`` (``filtfilt``, odd padding); ``y`` itself where too short.

    The least-squares line through ``y`` is taken out before and put back after the filter (a low-pass passes a
    line unchanged, but ``filtfilt``'s initial conditions assume a constant, so a trend made the ends ring), and the
    odd (point-reflected) padding extends the series by :data:`PAD_S` seconds at each end (at most ``len(y) - 1``
    samples), long enough for the filter's transient to die out before the data begin: with ``filtfilt``'s default
    9 samples, the 0.4 Hz filter rang at the run ends (on the US-101 slice, 741 of the 798 samples with
    ``|a| > 4`` m/s^2 lay within 1 s of a run's end; with 3 s of padding, 8 of 64).
    """
    from scipy.signal import filtfilt

    n = y.shape[0]
    if n < _min_filter_samples(ba):
        return y
    b, a = ba
    t = np.arange(n, dtype=np.float64)
    line = np.polyval(np.polyfit(t, y, 1), t)
    padlen = min(n - 1, max(3 * max(len(a), len(b)), round(PAD_S / dt)))
    return np.asarray(line + filtfilt(b, a, y - line, padtype="odd", padlen=padlen), dtype=np.float64)


def _nondecreasing(y: np.ndarray) -> np.ndarray:
    """The closest non-decreasing series to ``y`` in least squares (isotonic regression, pool adjacent violators).

    ``y`` itself where it never decreases; otherwise every run of samples that goes backwards is pooled with its
    neighbours into a flat block at their mean (a vehicle standing still), and the positions after the block are
    untouched (clipping the speed at 0 and integrating instead would advance the vehicle by the area clipped, an
    error that accumulates over every stop: ~0.2-0.9 m per 4 s stop under 0.4 m position noise).
    """
    if y.shape[0] < 2 or bool(np.all(y[1:] >= y[:-1])):
        return y
    sums: list[float] = []
    counts: list[int] = []
    for value in y.tolist():
        s, c = value, 1
        while sums and sums[-1] / counts[-1] > s / c:
            s += sums.pop()
            c += counts.pop()
        sums.append(s)
        counts.append(c)
    return np.repeat(np.asarray(sums) / np.asarray(counts), counts)


def _kinematics(ys: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Consistent ``(x, v, a)`` from a (smoothed) position series of at least 2 samples.

    The position is made non-decreasing (:func:`_nondecreasing`: no reversing on a freeway), the speed taken by
    central differences (so ``v >= 0``), the position re-integrated from that speed by the trapezoidal rule from
    its first sample (so ``x`` integrates ``v`` exactly; it stays within a quarter of the position's second
    difference of the filtered one, without accumulating), and the acceleration by central differences of the
    speed (whose trapezoidal integral telescopes back to ``v`` up to a quarter of ``v``'s second difference).
    """
    ym = _nondecreasing(ys)
    v = np.maximum(np.gradient(ym, dt), 0.0)
    x = ym[0] + np.concatenate([[0.0], np.cumsum(0.5 * dt * (v[1:] + v[:-1]))])
    acc = np.gradient(v, dt)
    return x, v, acc


def _smooth(y: np.ndarray, dt: float, ba: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
    """Body of :func:`smooth_trajectory` with precomputed filter coefficients."""
    n = y.shape[0]
    if n < 2:
        return y.copy(), np.zeros(n), np.zeros(n)
    return _kinematics(_lowpass(y, dt, ba), dt)


def _butterworth_record(cutoff_hz: float, order: int) -> dict[str, Any]:
    """What :func:`smooth_table` records in ``attrs["smoothed"]``."""
    return {"method": "butterworth-filtfilt", "cutoff_hz": cutoff_hz, "order": order, "pad_s": PAD_S}


def smooth_table(table: pd.DataFrame, *, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                 order: int = DEFAULT_FILTER_ORDER) -> pd.DataFrame:
    """Apply :func:`smooth_trajectory` to every contiguous run of every vehicle of an SI table (returns a copy)."""
    out = table.copy()
    y = table["y"].to_numpy(dtype=np.float64)
    ny, nv, na = y.copy(), table["v"].to_numpy(dtype=np.float64).copy(), table["a"].to_numpy().copy()
    ba = _butter(DT_NGSIM, cutoff_hz, order)
    b = run_bounds(table)
    for s, e in itertools.pairwise(b):
        if e - s >= 2:
            ny[s:e], nv[s:e], na[s:e] = _smooth(y[s:e], DT_NGSIM, ba)
    out["y"], out["v"], out["a"] = ny, nv, na
    out.attrs = dict(table.attrs)
    out.attrs["smoothed"] = _butterworth_record(cutoff_hz, order)
    return out
