"""The canonical car-following event (SI units, 0.1 s sampling): what every reader of :mod:`akhcfs_sumo.data` returns.

An :class:`Event` is what a co-simulation run needs from the data: the platoon head's recorded trajectory
(front-bumper position, speed and acceleration at a fixed time step) plus the recorded follower's initial state
for reference. Everything that leaves :mod:`akhcfs_sumo.data` is an ``Event`` in SI units; a catalogue of them is
:mod:`akhcfs_sumo.data.events`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from akhcfs_sumo.errors import DataError

DT_NGSIM = 0.1
"""NGSIM frame interval [s]."""


@dataclass(frozen=True, eq=False)
class Event:
    """One car-following event: the recorded leader that the platoon head replays.

    Attributes:
        event_id: unique id, ``<source>:<detail>`` (e.g. ``emd:1234-1230:0``).
        source: short name of the source data set.
        dt: sampling interval [s] (0.1 for NGSIM).
        x: leader front-bumper position [m], shape (n,), starts at 0 and never decreases.
        v: leader speed [m/s], shape (n,).
        a: leader acceleration [m/s^2], shape (n,).
        follower_v0: recorded follower speed at the first sample [m/s] (nan where unknown).
        follower_gap0: recorded bumper-to-bumper gap at the first sample [m] (nan where unknown).
        meta: free-form provenance (lane, NGSIM ids, start time, file), JSON-serialisable.
        follower_gap: the recorded bumper-to-bumper gap series [m], shape (n,), where the source has it; used
            by the de-duplication when a catalogue is built, and **not stored** in catalogues (``None`` after
            :func:`load_catalogue`).

    """

    event_id: str
    source: str
    dt: float
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    follower_v0: float = math.nan
    follower_gap0: float = math.nan
    meta: dict[str, Any] = field(default_factory=dict)
    follower_gap: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_samples(self) -> int:
        """Number of samples of the leader trajectory."""
        return int(self.x.shape[0])

    @property
    def duration(self) -> float:
        """Event duration [s] = (n_samples - 1) * dt."""
        return (self.n_samples - 1) * self.dt

    @property
    def travel(self) -> float:
        """Distance the leader travels over the event [m]."""
        return float(self.x[-1] - self.x[0])

    @property
    def mean_speed(self) -> float:
        """Mean leader speed over the event [m/s]."""
        return float(np.mean(self.v))

    def validate(self) -> None:
        """Raise :class:`DataError` naming the event and the problem if the trajectory is not usable."""
        n = self.n_samples
        if n < 2:
            raise DataError(f"event {self.event_id}: fewer than 2 samples")
        for name in ("x", "v", "a"):
            arr = getattr(self, name)
            if arr.shape != (n,):
                raise DataError(f"event {self.event_id}: {name} has shape {arr.shape}, expected ({n},)")
            if not np.all(np.isfinite(arr)):
                raise DataError(f"event {self.event_id}: {name} contains NaN or infinite values")
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise DataError(f"event {self.event_id}: dt must be positive, got {self.dt}")
        if np.any(np.diff(self.x) < -1e-9):
            raise DataError(f"event {self.event_id}: leader position decreases (vehicle drives backwards)")
        if np.any(self.v < -1e-9):
            raise DataError(f"event {self.event_id}: negative leader speed")
        if np.max(self.v) > 60.0:
            raise DataError(
                f"event {self.event_id}: leader speed {np.max(self.v):.1f} m/s exceeds 60 m/s "
                "(feet passed as metres?)"
            )
        if self.follower_gap is not None and (self.follower_gap.shape != (n,)
                                              or not np.all(np.isfinite(self.follower_gap))):
            raise DataError(f"event {self.event_id}: follower_gap must be {n} finite values")
