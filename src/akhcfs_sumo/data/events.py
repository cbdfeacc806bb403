"""The canonical car-following event and the event catalogue (SI units, 0.1 s sampling).

An :class:`Event` is what a co-simulation run needs from the data: the platoon head's recorded trajectory
(front-bumper position, speed and acceleration at a fixed time step) plus the recorded follower's initial state
for reference. Everything that leaves :mod:`akhcfs_sumo.data` is an ``Event`` in SI units.

On disk a catalogue is a folder (see ``docs/data_format.md``)::

    events.csv      one row per event: event_id, source, n_samples, dt, duration_s, travel_m, v0, ...
    leader.npz      concatenated float64 arrays x, v, a and int64 offsets (no pickles)
    MANIFEST.json   provenance: inputs with sha256, build parameters, de-duplication report, data version
    split.csv       event_id, split (train / test) -- optional
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.errors import DataError

DT_NGSIM = 0.1
"""NGSIM frame interval [s]."""

EVENTS_CSV = "events.csv"
LEADER_NPZ = "leader.npz"
MANIFEST_JSON = "MANIFEST.json"
SPLIT_CSV = "split.csv"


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


class Catalogue(Sequence[Event]):
    """An ordered, id-indexed collection of events with optional train/test split and provenance."""

    def __init__(self, events: Sequence[Event], split: dict[str, str] | None = None,
                 manifest: dict[str, Any] | None = None) -> None:
        self._events = list(events)
        self._by_id = {e.event_id: e for e in self._events}
        if len(self._by_id) != len(self._events):
            raise DataError("catalogue has duplicate event ids")
        self.split_of: dict[str, str] = dict(split or {})
        self.manifest: dict[str, Any] = dict(manifest or {})

    def __len__(self) -> int:
        return len(self._events)

    def __getitem__(self, i):  # type: ignore[override]
        """Event by position (int) or by id (str)."""
        if isinstance(i, str):
            try:
                return self._by_id[i]
            except KeyError:
                raise DataError(f"unknown event id {i!r} (catalogue has {len(self)} events)") from None
        return self._events[i]

    def __iter__(self) -> Iterator[Event]:
        return iter(self._events)

    @property
    def ids(self) -> list[str]:
        """Event ids in catalogue order."""
        return [e.event_id for e in self._events]

    def subset(self, split: str) -> Catalogue:
        """Events of one split (``train``, ``test``) or ``all``; a clear error if no split is defined."""
        if split == "all":
            return self
        if not self.split_of:
            raise DataError("this catalogue has no train/test split; use split 'all'")
        allowed = sorted(set(self.split_of.values()))
        if split not in allowed:
            raise DataError(f"unknown split {split!r}; this catalogue has {allowed} or 'all'")
        return Catalogue([e for e in self._events if self.split_of.get(e.event_id) == split],
                         {k: v for k, v in self.split_of.items() if v == split}, self.manifest)

    @property
    def data_version(self) -> str:
        """Content hash of the events and split (first 16 hex digits of sha256)."""
        h = hashlib.sha256()
        for e in self._events:
            h.update(e.event_id.encode())
            h.update(np.float64(e.dt).tobytes())
            for arr in (e.x, e.v, e.a):
                h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        for k in sorted(self.split_of):
            h.update(f"{k}={self.split_of[k]}".encode())
        return h.hexdigest()[:16]


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, then rename)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_catalogue(cat: Catalogue, folder: str | Path) -> None:
    """Write ``cat`` to ``folder`` (created if needed) in the catalogue format; every file atomically."""
    import io

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rows = []
    for e in cat:
        rows.append({
            "event_id": e.event_id, "source": e.source, "n_samples": e.n_samples, "dt": e.dt,
            "duration_s": round(e.duration, 6), "travel_m": round(e.travel, 6),
            "v0": float(e.v[0]), "mean_speed": round(e.mean_speed, 6),
            "follower_v0": e.follower_v0, "follower_gap0": e.follower_gap0,
            "meta": json.dumps(e.meta, sort_keys=True),
        })
    df = pd.DataFrame(rows, columns=["event_id", "source", "n_samples", "dt", "duration_s", "travel_m", "v0",
                                     "mean_speed", "follower_v0", "follower_gap0", "meta"])
    lengths = np.array([e.n_samples for e in cat], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    cat_x = np.concatenate([e.x for e in cat]) if len(cat) else np.zeros(0)
    cat_v = np.concatenate([e.v for e in cat]) if len(cat) else np.zeros(0)
    cat_a = np.concatenate([e.a for e in cat]) if len(cat) else np.zeros(0)
    buf = io.BytesIO()
    np.savez_compressed(buf, x=cat_x.astype(np.float64), v=cat_v.astype(np.float64),
                        a=cat_a.astype(np.float64), offsets=offsets)
    _atomic_write_bytes(folder / LEADER_NPZ, buf.getvalue())
    _atomic_write_bytes(folder / EVENTS_CSV, df.to_csv(index=False, float_format="%.17g").encode())
    if cat.split_of:
        sp = pd.DataFrame({"event_id": cat.ids, "split": [cat.split_of.get(i, "") for i in cat.ids]})
        _atomic_write_bytes(folder / SPLIT_CSV, sp.to_csv(index=False).encode())
    manifest = dict(cat.manifest)
    manifest["n_events"] = len(cat)
    manifest["data_version"] = cat.data_version
    _atomic_write_bytes(folder / MANIFEST_JSON, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())


def load_catalogue(folder: str | Path) -> Catalogue:
    """Read a catalogue folder written by :func:`save_catalogue`; :class:`DataError` on any problem."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"catalogue folder {folder} does not exist")
    for name in (EVENTS_CSV, LEADER_NPZ):
        if not (folder / name).is_file():
            raise DataError(f"catalogue {folder}: missing {name}")
    try:
        df = pd.read_csv(folder / EVENTS_CSV, dtype={"event_id": str, "source": str, "meta": str})
    except Exception as exc:  # pandas raises many types
        raise DataError(f"catalogue {folder / EVENTS_CSV}: unreadable ({exc})") from None
    need = {"event_id", "source", "n_samples", "dt"}
    if missing := need - set(df.columns):
        raise DataError(f"catalogue {folder / EVENTS_CSV}: missing column(s) {sorted(missing)}")
    try:
        with np.load(folder / LEADER_NPZ, allow_pickle=False) as z:
            arrs = {k: z[k] for k in ("x", "v", "a", "offsets")}
    except Exception as exc:
        raise DataError(f"catalogue {folder / LEADER_NPZ}: unreadable or incomplete ({exc})") from None
    off = arrs["offsets"]
    if off.shape != (len(df) + 1,) or off[-1] != arrs["x"].shape[0]:
        raise DataError(f"catalogue {folder}: {LEADER_NPZ} does not match {EVENTS_CSV} ({len(df)} events)")
    events = []
    for i, row in enumerate(df.itertuples(index=False)):
        s, t = int(off[i]), int(off[i + 1])
        if t - s != int(row.n_samples):
            raise DataError(f"catalogue {folder}: event {row.event_id} has {t - s} samples, index says "
                            f"{row.n_samples}")
        meta = json.loads(row.meta) if isinstance(getattr(row, "meta", None), str) and row.meta else {}
        ev = Event(str(row.event_id), str(row.source), float(row.dt), arrs["x"][s:t].copy(),
                   arrs["v"][s:t].copy(), arrs["a"][s:t].copy(),
                   float(getattr(row, "follower_v0", math.nan)), float(getattr(row, "follower_gap0", math.nan)),
                   meta)
        ev.validate()
        events.append(ev)
    split: dict[str, str] = {}
    if (folder / SPLIT_CSV).is_file():
        sp = pd.read_csv(folder / SPLIT_CSV, dtype=str)
        if not {"event_id", "split"} <= set(sp.columns):
            raise DataError(f"{folder / SPLIT_CSV}: needs columns event_id, split")
        split = dict(zip(sp["event_id"], sp["split"], strict=True))
    manifest: dict[str, Any] = {}
    if (folder / MANIFEST_JSON).is_file():
        try:
            manifest = json.loads((folder / MANIFEST_JSON).read_text())
        except json.JSONDecodeError as exc:
            raise DataError(f"{folder / MANIFEST_JSON}: not valid JSON ({exc})") from None
    return Catalogue(events, split, manifest)
