"""The C++ fast step of the batch driver: finding, checking and opening ``akhcfs_sumo.sim._fast_step``.

The extension built from ``csrc/fast_step.cpp`` makes a batch step's libsumo C++ calls in one call, in the same
order as the pure-Python path (the same bits); :func:`open_stepper` returns its stepper where it imports and sees
libsumo's own simulation, else ``None`` with one line saying why; ``AKHCFS_FAST_STEP=0`` forces the Python path.
The checks: docs/sweep.md, section "The C++ fast step (`akhcfs_sumo.sim.fast_step`)".
"""

from __future__ import annotations

import importlib
import importlib.metadata
import os
import sys
from types import ModuleType
from typing import Any

import numpy as np

from akhcfs_sumo.errors import SumoError

MODULE = "akhcfs_sumo.sim._fast_step"
"""the compiled extension (built from ``csrc/fast_step.cpp`` by ``setup.py``)"""
ENV = "AKHCFS_FAST_STEP"
"""``0``: batch steps through the pure-Python path even when the extension is there"""
ABI_VERSION = 1
"""the interface this module expects of the extension (``_fast_step.ABI_VERSION``)"""
PROBE_LANES = ("road0_0", "road63_0")
"""lanes of the batch network whose lengths the extension must read as the Python side does"""

_noted: set[str] = set()


def said_elsewhere(reason: str) -> None:
    """Count ``reason`` as said: a caller that reports it its own way (the test session's header) wants no line."""
    _noted.add(reason)


def fallbacks() -> list[str]:
    """The reasons this process fell back to the Python path so far (each said once on stderr)."""
    return sorted(_noted)


def forced_off() -> bool:
    """True when the environment forces the pure-Python path (``AKHCFS_FAST_STEP=0``)."""
    return os.environ.get(ENV, "").strip() == "0"


def note_fallback(reason: str) -> None:
    """One line on stderr: batch steps go through the Python path, and why (once per process and reason)."""
    if reason in _noted:
        return
    _noted.add(reason)
    sys.stderr.write(f"akhcfs: batch steps through the Python path: {reason}\n")
    sys.stderr.flush()


def installed_libsumo_version() -> str | None:
    """The installed libsumo wheel's version, or None if its metadata is missing."""
    try:
        return importlib.metadata.version("libsumo")
    except importlib.metadata.PackageNotFoundError:
        return None


def load_extension() -> ModuleType | str:
    """The extension module, or why it cannot be used (not built, does not load, built for another libsumo)."""
    try:
        mod = importlib.import_module(MODULE)
    except ModuleNotFoundError:
        return "the C++ fast step is not built (run `make setup`)"
    except ImportError as exc:
        return f"the C++ fast step does not load (ABI mismatch with the installed libsumo? {exc}); rerun `make setup`"
    if getattr(mod, "ABI_VERSION", None) != ABI_VERSION:
        return (f"the C++ fast step has interface {getattr(mod, 'ABI_VERSION', None)}, this code expects "
                f"{ABI_VERSION}; rerun `make setup`")
    built, installed = getattr(mod, "LIBSUMO_VERSION", None), installed_libsumo_version()
    if built != installed:
        return (f"the C++ fast step was built against libsumo {built}, the installed one is {installed}; "
                "rerun `make setup`")
    return mod


def open_stepper(ls: Any) -> Any | None:
    """The extension's ``Stepper`` for the running simulation of libsumo's Python module ``ls``, or None.

    None when :func:`forced_off` (silently) or when the extension is unavailable or fails its check (one line on
    stderr). The check: the extension's libsumo is loaded, of the same version, at the same time, and reads the
    same lane lengths as ``ls``; and ``ls`` has no step listener or trace file (``libsumo.simulationStep`` runs
    those in Python, the C++ step would skip them).
    """
    if forced_off():
        return None
    manager = getattr(ls, "_stepManager", None)  # libsumo's Python-side step listeners and tracing
    if getattr(manager, "_stepListeners", None) or getattr(manager, "_traceFile", None):
        note_fallback("libsumo has step listeners or tracing, which only its Python simulationStep runs")
        return None
    mod = load_extension()
    if isinstance(mod, str):
        note_fallback(mod)
        return None
    try:
        stepper = mod.Stepper(SumoError)
        got = stepper.probe(list(PROBE_LANES))
        want = (True, tuple(ls.getVersion()), float(ls.simulation.getTime()),
                [float(ls.lane.getLength(lane)) for lane in PROBE_LANES])
    except Exception as exc:
        note_fallback(f"the C++ fast step failed its check ({exc})")
        return None
    got = (got[0], tuple(got[1]), got[2], list(got[3]))
    if got != want:
        note_fallback(f"the C++ fast step sees another simulation than libsumo's Python module (loaded, version, "
                      f"time, lane lengths: {got} vs {want}): two libsumo libraries in one process")
        return None
    return stepper


def same_reads(stepper: Any, ids: list[str], swig: list[list[float]]) -> bool:
    """True if the extension reads ``ids`` (position, speed, fuel, CO2) to the same bits as the SWIG getters."""
    got = np.asarray(stepper.read(ids), dtype=np.float64)
    want = np.asarray(swig, dtype=np.float64)
    return got.shape == want.shape and bool(np.array_equal(got.view(np.int64), want.view(np.int64)))
