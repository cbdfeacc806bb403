"""Build the default catalogue from the dev sources, and :func:`load_events`, the single entry for ``--data PATH``.

:func:`build_default_catalogue` reads every dev source under ``<shared>/data/ngsim`` (except the GPL TransFollower
files), keeps events of at least 20 s in lanes 1-4 (where the lane is known), removes near-duplicate leader traces
(:mod:`akhcfs_sumo.data.dedup`), splits 70/30 at random with a seed (:mod:`akhcfs_sumo.data.split`) and writes the
catalogue with a ``MANIFEST.json`` (inputs with sha256 and upstream repository/commit, counts, de-duplication
report, seed, data version). The build is deterministic: rebuilding gives the same bytes.

:func:`load_events` accepts a catalogue folder, an original NGSIM trajectory file, or a simple per-event CSV in SI
units (see ``docs/data_format.md``).
"""

from __future__ import annotations

import gzip
import hashlib
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from akhcfs_sumo.data import dedup, extract, ngsim, smoothing, sources, split
from akhcfs_sumo.data.events import EVENTS_CSV, Catalogue, Event, load_catalogue, save_catalogue
from akhcfs_sumo.errors import DataError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE

BUILD_FORMAT = 1
"""Version of the build recipe recorded in the manifest (bump when the recipe changes)."""

ACCEPTED_FORMATS = (
    "a catalogue folder (with events.csv and leader.npz), "
    "an original NGSIM trajectory file (.csv/.txt, optionally .gz, or an N x 18 .mat), "
    "or a per-event CSV in SI units with columns event_id, t, x, v[, a]"
)

EVENT_CSV_COLUMNS = ("event_id", "t", "x", "v")
"""Required columns of the simple per-event CSV (SI: s, m, m/s; optional ``a`` m/s^2)."""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _provenance(folder: Path) -> dict[str, Any]:
    """Repository, commit and per-file upstream paths parsed from a source folder's ``SOURCE.md``."""
    md = folder / "SOURCE.md"
    if not md.is_file():
        return {}
    text = md.read_text(errors="replace")
    out: dict[str, Any] = {"source_md_sha256": _sha256(md)}
    m = re.search(r"Repository:\s*`([^`]+)`,\s*commit\s*`([0-9a-f]{40})`", text)
    if m:
        out["repository"], out["commit"] = m.group(1), m.group(2)
    m = re.search(r"Repository:[^\n]*path\s*`([^`]+)`", text)
    if m:
        out["path"] = m.group(1)
    files: dict[str, dict[str, str]] = {}
    last_commit = None
    for row in re.finditer(r"^\|\s*`([^`]+)`\s*\|\s*`([^`]+)`\s*\|\s*`?([0-9a-f]{40}|same)`?\s*\|\s*`([^`]+)`",
                           text, flags=re.M):
        commit = row.group(3) if row.group(3) != "same" else last_commit
        last_commit = commit
        files[row.group(1)] = {"repository": row.group(2), "commit": commit or "", "path": row.group(4)}
    if files:
        out["files"] = files
    return out


def _input_entry(path: Path, shared: Path, source: str, prov: dict[str, Any],
                 upstream_path: str | None) -> dict[str, Any]:
    per_file = prov.get("files", {}).get(path.name, {})
    entry = {
        "path": path.relative_to(shared).as_posix(), "sha256": _sha256(path), "bytes": path.stat().st_size,
        "source": source, "repository": per_file.get("repository", prov.get("repository")),
        "commit": per_file.get("commit", prov.get("commit")),
        "upstream_path": per_file.get("path", upstream_path),
    }
    return entry


def _resolve_ngsim_root(shared: Path) -> Path:
    for cand in (shared / "data" / "ngsim", shared):
        if (cand / sources.EMD_DIR).is_dir():
            return cand
    raise DataError(f"{shared}: no dev sources found (expected {shared / 'data' / 'ngsim' / sources.EMD_DIR})")


def _lane_ok(e: Event, lanes: Sequence[int]) -> bool:
    lane = e.meta.get("lane")
    return lane is None or int(lane) in lanes


def build_default_catalogue(shared: Path, out: Path | None, seed: int = 0, *,
                            lanes: Sequence[int] = extract.DEFAULT_LANES,
                            min_duration: float = extract.DEFAULT_MIN_DURATION_S,
                            params: dedup.DedupParams | None = None) -> Catalogue:
    """Build the default catalogue from the dev sources in ``shared`` (``../shared``) and write it to ``out``.

    Steps: read EMD, TeRyZh, Coifman-Li and Zhu (``Velocity_control_testSet.mat``; the GPL TransFollower files
    are excluded); keep events >= ``min_duration`` whose lane, where known, is in ``lanes``; order by source
    preference then id; de-duplicate; split 70/30 with ``seed``; write with :func:`save_catalogue` if ``out`` is
    given (existing catalogue files there are replaced).

    Returns:
        The catalogue, with its manifest (the same as the written ``MANIFEST.json``).
    """
    shared = Path(shared)
    root = _resolve_ngsim_root(shared)
    for rel in (sources.EMD_FILE, sources.COIFMAN_FILE, sources.ZHU_MAT_FILE, sources.TERYZH_DIR):
        if not (root / rel).exists():
            raise DataError(f"{root / rel}: dev source missing (the default catalogue needs all four sources)")
    p = params or dedup.DedupParams()
    lanes = tuple(int(x) for x in lanes)
    inputs: list[dict[str, Any]] = []
    per_source: dict[str, dict[str, Any]] = {}
    all_events: list[Event] = []

    def take(source: str, events: list[Event], files: int, note: str) -> None:
        long = [e for e in events if e.duration >= min_duration - 1e-9]
        lane_kept = [e for e in long if _lane_ok(e, lanes)]
        per_source[source] = {
            "files": files, "events_any_duration": len(events), "events_ge_min_duration": len(long),
            "after_lane_filter": len(lane_kept), "lane_unknown": sum(e.meta.get("lane") is None for e in lane_kept),
            "note": note,
        }
        all_events.extend(lane_kept)

    # EMD (the paper's reconstruction method)
    f = root / sources.EMD_FILE
    prov = _provenance(f.parent)
    inputs.append(_input_entry(f, shared, "emd", prov, "data/tidy/df.parquet (df.csv.gz: lossless CSV export)"))
    take("emd", sources.read_emd(f, min_duration=0.0), 1, "split at frame_id jumps; lanes 1-3 in the source")
    # TeRyZh (feet, duplicate files)
    folder = root / sources.TERYZH_DIR
    prov = _provenance(folder)
    files = sources.teryzh_files(folder)
    digests: dict[str, list[str]] = {}
    for fp in files:
        entry = _input_entry(fp, shared, "teryzh", prov, f"cf_ngsim_I80/{fp.relative_to(folder).as_posix()}")
        digests.setdefault(entry["sha256"], []).append(entry["path"])
        inputs.append(entry)
    if (folder / "manifest.csv").is_file():
        inputs.append(_input_entry(folder / "manifest.csv", shared, "teryzh", prov,
                                   "cf_ngsim_I80/manifest.csv (4:00 pm rows only)"))
    take("teryzh", sources.read_teryzh(folder, min_duration=0.0), len(files),
         f"{len(files)} files, {len(digests)} distinct contents (byte-identical copies dropped); lane from "
         "manifest.csv where listed")
    per_source["teryzh"]["distinct_files"] = len(digests)
    # Coifman & Li (NGSIM-format .mat, no lengths)
    f = root / sources.COIFMAN_FILE
    prov = _provenance(f.parent)
    inputs.append(_input_entry(f, shared, "coifman", prov, prov.get("path")))
    take("coifman", sources.read_coifman(f, lanes=None, min_duration=0.0), 1,
         f"NGSIM extractor, default vehicle length {extract.DEFAULT_VEHICLE_LENGTH_M} m, no smoothing")
    # Zhu et al. (spacing / speeds only)
    f = root / sources.ZHU_MAT_FILE
    prov = _provenance(f.parent)
    inputs.append(_input_entry(f, shared, "zhu", prov, None))
    take("zhu", sources.read_zhu_mat(f, min_duration=0.0), 1,
         "leader position integrated from speed (trapezoidal); lane unknown")
    excluded = [{"path": (root / t).relative_to(shared).as_posix(),
                 "reason": "GPL-3.0 repository and pickled object arrays: opt-in reader only, never shipped"}
                for t in sources.TRANSFOLLOWER_FILES if (root / t).is_file()]

    rank = {s: i for i, s in enumerate(dedup.SOURCE_PREFERENCE)}
    all_events.sort(key=lambda e: (rank.get(e.source, len(rank)), e.event_id))
    kept, report = dedup.deduplicate(all_events, p)
    sp = split.make_split([e.event_id for e in kept], seed)
    for s_name, c in per_source.items():
        mine = [e for e in kept if e.source == s_name]
        c["after_dedup"] = len(mine)
        c["train"] = sum(sp[e.event_id] == "train" for e in mine)
        c["test"] = sum(sp[e.event_id] == "test" for e in mine)
    n_test = sum(v == "test" for v in sp.values())
    manifest: dict[str, Any] = {
        "name": "akhcfs default catalogue (NGSIM I-80 4:00-4:15 pm dev sources)",
        "build": {"function": "akhcfs_sumo.data.build.build_default_catalogue", "format": BUILD_FORMAT,
                  "seed": int(seed), "lanes": list(lanes), "min_duration_s": float(min_duration),
                  "split": f"seeded random, test = round(n * {split.PAPER_TEST} / {split.PAPER_TOTAL})"},
        "inputs": inputs, "excluded_inputs": excluded, "counts": {
            "per_source": per_source, "before_dedup": len(all_events), "after_dedup": len(kept),
            "train": len(kept) - n_test, "test": n_test},
        "dedup": report, "units": "SI (m, m/s, m/s^2, s); dt 0.1 s",
        "caveat": "I-80 stand-in for the paper's US-101 data (no US-101 source was obtainable offline)",
    }
    cat = Catalogue(kept, sp, manifest)
    cat.manifest["data_version"] = cat.data_version
    cat.manifest["n_events"] = len(cat)
    if out is not None:
        save_catalogue(cat, out)
    return cat


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def read_event_csv(path: str | Path) -> list[Event]:
    """Read the simple per-event CSV: one row per sample, columns ``event_id, t [s], x [m], v [m/s]`` (+ ``a``).

    Optional columns ``follower_v0`` [m/s] and ``follower_gap0`` [m] (first row of each event counts) and
    ``source``. Within an event ``t`` must increase by a constant step, ``x`` must not decrease (it is shifted to
    start at 0), and ``x`` must be consistent with ``v`` (median of dx/dt / v within 0.75-1.33, which catches feet
    or km/h); ``a`` defaults to the central difference of ``v``.
    """
    path = Path(path)
    try:
        df = pd.read_csv(path, dtype={"event_id": str, "source": str}, compression="infer")
    except Exception as exc:
        raise DataError(f"{path}: cannot parse as a per-event CSV ({_one_line(exc)})") from None
    df.columns = [str(c).strip().lower() for c in df.columns]
    if missing := [c for c in EVENT_CSV_COLUMNS if c not in df.columns]:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)} of the per-event CSV "
                        f"(event_id, t [s], x [m], v [m/s], optional a [m/s^2])")
    if df["event_id"].isna().any() or (df["event_id"].str.strip() == "").any():
        raise DataError(f"{path}: empty event_id in row {int(np.argmax(df['event_id'].isna().to_numpy())) + 2}")
    num_cols = [c for c in ("t", "x", "v", "a", "follower_v0", "follower_gap0") if c in df.columns]
    for c in num_cols:
        vals = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(vals)
        if c in ("follower_v0", "follower_gap0"):
            bad &= df[c].notna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(f"{path}: column {c} has {int(bad.sum())} NaN, infinite or non-numeric value(s) "
                            f"(first in row {i + 2}, event {df['event_id'].iloc[i]})")
        df[c] = vals
    events = []
    lo, hi = ngsim.DXDT_RATIO_RANGE
    for eid, g in df.groupby("event_id", sort=False):
        t, x, v = (g[c].to_numpy() for c in ("t", "x", "v"))
        where = f"{path}: event {eid}"
        if len(t) < 2:
            raise DataError(f"{where}: fewer than 2 samples")
        d = np.diff(t)
        if np.any(d <= 0):
            raise DataError(f"{where}: t must increase (row order) but goes from {t[:-1][d <= 0][0]:g} to "
                            f"{t[1:][d <= 0][0]:g}")
        dt = float(np.median(d))
        if np.max(np.abs(d - dt)) > 1e-6 * max(1.0, dt) + 1e-9:
            raise DataError(f"{where}: t must have a constant step (found steps {d.min():g} to {d.max():g} s)")
        dt = round(dt, 9)
        if np.any(np.diff(x) < -1e-6):
            raise DataError(f"{where}: x decreases (positions must be the leader's front bumper along the road)")
        vm = 0.5 * (v[1:] + v[:-1])
        use = vm > 1.0
        if use.sum() >= 10:
            ratio = float(np.median(np.diff(x)[use] / dt / vm[use]))
            if not lo <= ratio <= hi:
                raise DataError(f"{where}: dx/dt is {ratio:.2f} x v (expected ~1): x and v are not in m and m/s "
                                f"(feet? km/h?) or t is not in seconds")
        a = g["a"].to_numpy() if "a" in g.columns else np.gradient(v, dt)
        v0 = float(g["follower_v0"].iloc[0]) if "follower_v0" in g.columns else math.nan
        gap0 = float(g["follower_gap0"].iloc[0]) if "follower_gap0" in g.columns else math.nan
        src = str(g["source"].iloc[0]) if "source" in g.columns and isinstance(g["source"].iloc[0], str) \
            else "user"
        ev = Event(str(eid), src, dt, np.maximum.accumulate(x - x[0]), np.asarray(v, dtype=np.float64),
                   np.asarray(a, dtype=np.float64), v0, gap0,
                   {"file": path.name, "t_start_s": round(float(t[0]), 6)})
        try:
            ev.validate()
        except DataError as exc:
            raise DataError(f"{path}: {exc}") from None
        events.append(ev)
    if not events:
        raise DataError(f"{path}: no events")
    return events


def _csv_header(path: Path) -> list[str]:
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    try:
        with opener(path, "rt", errors="replace") as f:
            first = f.readline()
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: cannot read ({_one_line(exc)})") from None
    return [t.strip().strip('"').lower() for t in re.split(r"[,\s]+", first.strip()) if t.strip()]


RESERVED_ID_PREFIX = "stress:"
"""event ids with this prefix are the built-in synthetic stress events (akhcfs_sumo.stress)"""


def _no_reserved_ids(cat: Catalogue, path: Path) -> Catalogue:
    """``cat``, or a DataError if one of its ids could be taken for a built-in stress event."""
    clash = [i for i in cat.ids if str(i).startswith(RESERVED_ID_PREFIX)]
    if clash:
        raise DataError(f"{path}: event id {clash[0]!r} starts with {RESERVED_ID_PREFIX!r}, which is reserved for "
                        f"the built-in stress events ({len(clash)} such ids); rename them")
    return cat


def load_data(path: str | Path | None) -> Catalogue:
    """The event catalogue of every command: the shipped one by default, else a user's file or folder (``--data``)."""
    if path is None:
        return load_catalogue(DEFAULT_CATALOGUE)
    return load_events(path)


def load_events(path: str | Path, *, units: Literal["ft", "m"] = "ft",
                lanes: Sequence[int] | None = extract.DEFAULT_LANES,
                min_duration: float = extract.DEFAULT_MIN_DURATION_S, smooth: bool = False,
                cutoff_hz: float = smoothing.DEFAULT_CUTOFF_HZ,
                default_length: float = extract.DEFAULT_VEHICLE_LENGTH_M, drop_lane_changers: bool = False,
                location: str | None = None, sort_frames: bool = False, check_units: bool = True) -> Catalogue:
    """Load the events of a user's ``--data PATH``; :class:`DataError` naming the path for anything else.

    Accepted (see ``docs/data_format.md``):

    * a catalogue folder (``events.csv``, ``leader.npz``, optional ``split.csv`` / ``MANIFEST.json``): loaded
      as it is, split included;
    * an original NGSIM trajectory file, ``.csv`` / ``.txt`` (optionally ``.gz``) or an N x 18 ``.mat``: events
      extracted with :func:`akhcfs_sumo.data.extract.read_ngsim_events`; the keyword arguments apply to this case
      only (units of the file, lanes, minimum duration, optional smoothing, ...);
    * a per-event CSV in SI (``.csv`` / ``.csv.gz`` whose header has ``event_id, t, x, v``): see
      :func:`read_event_csv`.

    The result of the last two has no split (use ``subset("all")``).
    """
    p = Path(path)
    if p.is_dir():
        if (p / EVENTS_CSV).is_file():
            return _no_reserved_ids(load_catalogue(p), p)
        raise DataError(f"{p}: folder is not a catalogue (no {EVENTS_CSV}); accepted: {ACCEPTED_FORMATS}")
    if not p.exists():
        raise DataError(f"{p}: no such file or folder; accepted: {ACCEPTED_FORMATS}")
    name = p.name.lower()
    base = name[:-3] if name.endswith(".gz") else name
    ext = Path(base).suffix
    if ext not in (".csv", ".txt", ".mat") or (ext == ".mat" and name.endswith(".gz")):
        raise DataError(f"{p}: unsupported file type; accepted: {ACCEPTED_FORMATS}")
    if ext == ".csv":
        header = _csv_header(p)
        if set(EVENT_CSV_COLUMNS) <= set(header):
            return _no_reserved_ids(Catalogue(read_event_csv(p)), p)
    events = extract.read_ngsim_events(p, units=units, lanes=lanes, min_duration=min_duration, smooth=smooth,
                                       cutoff_hz=cutoff_hz, default_length=default_length,
                                       drop_lane_changers=drop_lane_changers, location=location,
                                       sort_frames=sort_frames, check_units=check_units)
    if not events:
        raise DataError(f"{p}: no car-following event of at least {min_duration:g} s in lanes "
                        f"{list(lanes) if lanes is not None else 'all'}")
    return _no_reserved_ids(Catalogue(events), p)
