"""Trajectory reconstruction: derivatives within contiguous runs and the Butterworth smoothing of positions.

The paper reconstructs the NGSIM data with Dong et al. (2021, Physica A 583:126295), an EMD + Butterworth
low-pass method. :func:`smooth_trajectory` is only an **approximation** of it: a zero-phase Butterworth low-pass
(``scipy.signal.filtfilt``) on the position, then speed and acceleration by central differences. It does not
decompose the signal into intrinsic mode functions first, so it treats all frequencies above the cut-off alike.
:func:`smooth_table` applies it to every contiguous run (one vehicle, consecutive frames) of an SI trajectory
table (:func:`akhcfs_sumo.data.ngsim.read_ngsim_table`).
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from akhcfs_sumo.data.events import DT_NGSIM
from akhcfs_sumo.errors import DataError

DEFAULT_CUTOFF_HZ = 0.4
"""Default cut-off of the Butterworth low-pass of :func:`smooth_trajectory` [Hz] (see its docstring)."""

DEFAULT_FILTER_ORDER = 2
"""Default Butterworth order (applied forwards and backwards, so the effective order is twice this)."""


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
    high-frequency intrinsic mode functions with a Butterworth filter. This function keeps only the second half of
    that idea: a zero-phase Butterworth low-pass (``scipy.signal.butter`` + ``filtfilt`` with odd padding, so no
    time lag and no bias on a trend) on the position, then the speed by central differences, clipped at 0 (no
    reversing on a freeway), the position re-integrated from that speed by the trapezoidal rule (so ``x`` never
    decreases and is consistent with ``v``), and the acceleration by central differences of the speed.

    Args:
        y: positions [m] at a fixed step.
        dt: step [s].
        cutoff_hz: cut-off frequency of the low-pass [Hz]. Default 0.4 Hz: on EMD-reconstructed I-80 leader
            traces with white position noise of 0.1 / 0.3 m added, it gave the lowest speed error of 0.25-1 Hz
            (RMSE 0.09 / 0.15 m/s, acceleration 0.29 / 0.40 m/s^2); driver manoeuvres have little energy above it.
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


def _smooth(y: np.ndarray, dt: float, ba: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
    """Body of :func:`smooth_trajectory` with precomputed filter coefficients."""
    from scipy.signal import filtfilt

    n = y.shape[0]
    if n < 2:
        return y.copy(), np.zeros(n), np.zeros(n)
    b, a = ba
    padlen = 3 * max(len(a), len(b))
    ys = filtfilt(b, a, y, padtype="odd", padlen=padlen) if n > padlen else y
    v = np.maximum(np.gradient(ys, dt), 0.0)
    x = ys[0] + np.concatenate([[0.0], np.cumsum(0.5 * dt * (v[1:] + v[:-1]))])
    acc = np.gradient(v, dt)
    return x, v, acc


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
    out.attrs["smoothed"] = {"method": "butterworth-filtfilt", "cutoff_hz": cutoff_hz, "order": order}
    return out
