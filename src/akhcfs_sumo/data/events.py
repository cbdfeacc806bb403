"""The event catalogue: events (:class:`~akhcfs_sumo.data.event.Event`) with their split and provenance, on disk.

On disk a catalogue is a folder (see ``docs/data_format.md``)::

    events.csv      one row per event: event_id, source, n_samples, dt, duration_s, travel_m, v0, ...
    leader.npz      concatenated float64 arrays x, v, a and int64 offsets (no pickles)
    MANIFEST.json   provenance: inputs with sha256, build parameters, de-duplication report, data version
    split.csv       event_id, split (train / test) -- optional
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any, overload

import numpy as np
import pandas as pd

from akhcfs_sumo.data import validate
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import DataError, one_line
from akhcfs_sumo.io import atomic_write_bytes

EVENTS_CSV = "events.csv"
LEADER_NPZ = "leader.npz"
MANIFEST_JSON = "MANIFEST.json"
SPLIT_CSV = "split.csv"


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
        self.split_report: validate.SplitReport | None = None
        """What loading split at implausible steps (``on_implausible="split"``), ``None`` if nothing was split."""

    def __len__(self) -> int:
        return len(self._events)

    @overload
    def __getitem__(self, i: int) -> Event: ...

    @overload
    def __getitem__(self, i: str) -> Event: ...

    @overload
    def __getitem__(self, i: slice) -> list[Event]: ...

    def __getitem__(self, i: int | str | slice) -> Event | list[Event]:
        """Event by position (int) or by id (str); a list of events for a slice."""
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


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An ``.npz`` (deflate-compressed zip of ``.npy``) with fixed entry timestamps, so equal arrays give equal bytes.

    ``np.savez_compressed`` stamps every zip entry with the current time, which would make two builds of the same
    catalogue differ. The result reads with ``np.load(..., allow_pickle=False)`` like any ``.npz``.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, mode="w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, arr in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            with zf.open(info, mode="w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def save_catalogue(cat: Catalogue, folder: str | Path) -> None:
    """Write ``cat`` to ``folder`` (created if needed) in the catalogue format; every file atomically.

    The output is a pure function of the catalogue's content: saving the same catalogue twice gives the same bytes.
    """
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
    npz = _npz_bytes({"x": cat_x.astype(np.float64), "v": cat_v.astype(np.float64),
                      "a": cat_a.astype(np.float64), "offsets": offsets})
    atomic_write_bytes(folder / LEADER_NPZ, npz)
    atomic_write_bytes(folder / EVENTS_CSV, df.to_csv(index=False).encode())
    if cat.split_of:
        sp = pd.DataFrame({"event_id": cat.ids, "split": [cat.split_of.get(i, "") for i in cat.ids]})
        atomic_write_bytes(folder / SPLIT_CSV, sp.to_csv(index=False).encode())
    manifest = dict(cat.manifest)
    manifest["n_events"] = len(cat)
    manifest["data_version"] = cat.data_version
    atomic_write_bytes(folder / MANIFEST_JSON, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())


def load_catalogue(folder: str | Path, *, on_implausible: str = "refuse",
                   min_duration: float = validate.MIN_DURATION_S,
                   bounds: validate.Bounds | None = None) -> Catalogue:
    """Read a catalogue folder written by :func:`save_catalogue`; :class:`DataError` on any problem.

    Checks: both data files present and readable, index and arrays consistent, every event valid
    (:meth:`Event.validate`), ``meta`` valid JSON, the recorded ``follower_v0`` / ``follower_gap0`` NaN or
    plausible (reference values, :func:`~akhcfs_sumo.data.validate.check_follower_reference`), ``split.csv``
    naming only known events, when ``MANIFEST.json`` records a ``data_version`` the content hash matching it (a
    modified or corrupt catalogue), and every event at least ``min_duration`` long and physically plausible at
    every step (:func:`akhcfs_sumo.data.validate.screen`; messages name the sample index and t).

    With ``on_implausible="split"`` events are split at implausible steps instead (pieces ``<id>#p<k>`` in their
    event's split; :attr:`Catalogue.split_report` says what was split, also recorded in the manifest).
    """
    validate.check_policy(on_implausible)
    validate.check_min_duration(min_duration)
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"catalogue folder {folder} does not exist")
    for name in (EVENTS_CSV, LEADER_NPZ):
        if not (folder / name).is_file():
            raise DataError(f"catalogue {folder}: missing {name}")
    try:
        df = pd.read_csv(folder / EVENTS_CSV, dtype={"event_id": str, "source": str, "meta": str},
                         keep_default_na=False, na_values={"follower_v0": ["", "nan", "NaN"],
                                                           "follower_gap0": ["", "nan", "NaN"]})
    except Exception as exc:  # pandas raises many types
        raise DataError(f"catalogue {folder / EVENTS_CSV}: unreadable ({one_line(exc)})") from None
    need = {"event_id", "source", "n_samples", "dt"}
    if missing := need - set(df.columns):
        raise DataError(f"catalogue {folder / EVENTS_CSV}: missing column(s) {sorted(missing)}")
    try:
        with np.load(folder / LEADER_NPZ, allow_pickle=False) as z:
            arrs = {k: np.asarray(z[k]) for k in ("x", "v", "a", "offsets")}
    except Exception as exc:
        raise DataError(f"catalogue {folder / LEADER_NPZ}: unreadable or incomplete ({one_line(exc)})") from None
    off = arrs["offsets"]
    n_tot = arrs["x"].shape[0]
    if (off.ndim != 1 or off.shape != (len(df) + 1,) or off.dtype.kind not in "iu" or off[0] != 0
            or off[-1] != n_tot or np.any(np.diff(off) < 0)
            or any(arrs[k].shape != (n_tot,) or arrs[k].dtype.kind != "f" for k in ("x", "v", "a"))):
        raise DataError(f"catalogue {folder}: {LEADER_NPZ} does not match {EVENTS_CSV} ({len(df)} events)")
    events = []
    row: Any  # a named tuple of the index columns (pandas types its fields as any scalar)
    for i, row in enumerate(df.itertuples(index=False)):
        s, t = int(off[i]), int(off[i + 1])
        try:
            n_idx = int(row.n_samples)
            dt = float(row.dt)
            meta = json.loads(row.meta) if isinstance(getattr(row, "meta", None), str) and row.meta else {}
            v0 = float(getattr(row, "follower_v0", math.nan))
            gap0 = float(getattr(row, "follower_gap0", math.nan))
        except (TypeError, ValueError) as exc:
            raise DataError(f"catalogue {folder / EVENTS_CSV}: event {row.event_id}: bad index row "
                            f"({one_line(exc)})") from None
        if not isinstance(meta, dict):
            raise DataError(f"catalogue {folder / EVENTS_CSV}: event {row.event_id}: meta is not a JSON object")
        if t - s != n_idx:
            raise DataError(f"catalogue {folder}: event {row.event_id} has {t - s} samples, index says "
                            f"{row.n_samples}")
        ev = Event(str(row.event_id), str(row.source), dt, arrs["x"][s:t].astype(np.float64),
                   arrs["v"][s:t].astype(np.float64), arrs["a"][s:t].astype(np.float64), v0, gap0, meta)
        try:
            ev.validate()
        except DataError as exc:
            raise DataError(f"catalogue {folder}: {exc}") from None
        validate.check_follower_reference(ev, f"catalogue {folder / EVENTS_CSV}")
        events.append(ev)
    split: dict[str, str] = {}
    if (folder / SPLIT_CSV).is_file():
        try:
            sp = pd.read_csv(folder / SPLIT_CSV, dtype=str, keep_default_na=False)
        except Exception as exc:
            raise DataError(f"{folder / SPLIT_CSV}: unreadable ({one_line(exc)})") from None
        if not {"event_id", "split"} <= set(sp.columns):
            raise DataError(f"{folder / SPLIT_CSV}: needs columns event_id, split")
        split = dict(zip(sp["event_id"], sp["split"], strict=True))
        known = {e.event_id for e in events}
        if unknown := sorted(set(split) - known):
            raise DataError(f"{folder / SPLIT_CSV}: {len(unknown)} unknown event id(s), e.g. {unknown[0]!r}")
        if empty := sorted(k for k, v in split.items() if not v):
            raise DataError(f"{folder / SPLIT_CSV}: event {empty[0]!r} has an empty split")
    manifest: dict[str, Any] = {}
    if (folder / MANIFEST_JSON).is_file():
        try:
            manifest = json.loads((folder / MANIFEST_JSON).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"{folder / MANIFEST_JSON}: not valid JSON ({one_line(exc)})") from None
        if not isinstance(manifest, dict):
            raise DataError(f"{folder / MANIFEST_JSON}: not a JSON object")
    try:
        cat = Catalogue(events, split, manifest)
    except DataError as exc:
        raise DataError(f"catalogue {folder}: {exc}") from None
    recorded = manifest.get("data_version")
    if recorded is not None and recorded != cat.data_version:
        raise DataError(f"catalogue {folder}: content hash {cat.data_version} does not match the data_version "
                        f"{recorded} in {MANIFEST_JSON} (modified or corrupt catalogue)")
    kept, report = validate.screen(events, prefix=f"catalogue {folder}", locate=validate.sample_locator,
                                   on_implausible=on_implausible, min_duration=min_duration, bounds=bounds)
    if not report.events_split:
        return cat
    if not kept:
        raise DataError(f"catalogue {folder}: no event of at least {min_duration:g} s is left after splitting at "
                        f"implausible steps ({report.summary()})")
    parent = {p: e for e, ps in report.pieces.items() for p in ps}
    split = {e.event_id: split[parent.get(e.event_id, e.event_id)] for e in kept
             if parent.get(e.event_id, e.event_id) in split}
    cat = Catalogue(kept, split, {**manifest, "implausible_split": report.as_dict()})
    cat.manifest["data_version"] = cat.data_version
    cat.split_report = report
    return cat
