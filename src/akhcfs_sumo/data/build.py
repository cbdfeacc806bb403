"""Build the default catalogue from the dev sources, and :func:`load_events`, the single entry for ``--data PATH``.

:func:`build_default_catalogue` reads the dev sources, keeps, de-duplicates and splits their events and writes the
catalogue with its ``MANIFEST.json``, deterministically; :func:`load_events` accepts a catalogue folder, an original
NGSIM trajectory file or a per-event CSV in SI units. The build's steps: docs/data_format.md, section "The builder
and the loader (`akhcfs_sumo.data.build`)".
"""

from __future__ import annotations

import gzip
import hashlib
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from akhcfs_sumo.data import dedup, extract, ngsim, smoothing, sources, split, validate
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import EVENTS_CSV, Catalogue, load_catalogue, save_catalogue
from akhcfs_sumo.errors import DataError, one_line
from akhcfs_sumo.paths import CATALOGUES, DEFAULT_CATALOGUE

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


def provenance(folder: Path) -> dict[str, Any]:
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


def input_entry(path: Path, shared: Path, source: str, prov: dict[str, Any],
                upstream_path: str | None) -> dict[str, Any]:
    """The manifest entry of one input file: path relative to ``shared``, sha256, size, upstream origin."""
    per_file = prov.get("files", {}).get(path.name, {})
    entry = {
        "path": path.relative_to(shared).as_posix(), "sha256": _sha256(path), "bytes": path.stat().st_size,
        "source": source, "repository": per_file.get("repository", prov.get("repository")),
        "commit": per_file.get("commit", prov.get("commit")),
        "upstream_path": per_file.get("path", upstream_path),
    }
    return entry


def resolve_ngsim_root(shared: Path, source_dir: str = sources.EMD_DIR) -> Path:
    """The folder of the dev sources: ``<shared>/data/ngsim`` or ``shared`` itself, whichever has ``source_dir``."""
    for cand in (shared / "data" / "ngsim", shared):
        if (cand / source_dir).is_dir():
            return cand
    raise DataError(f"{shared}: no dev sources found (expected {shared / 'data' / 'ngsim' / source_dir})")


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
    root = resolve_ngsim_root(shared)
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
    prov = provenance(f.parent)
    inputs.append(input_entry(f, shared, "emd", prov, "data/tidy/df.parquet (df.csv.gz: lossless CSV export)"))
    take("emd", sources.read_emd(f, min_duration=0.0), 1, "split at frame_id jumps; lanes 1-3 in the source")
    # TeRyZh (feet, duplicate files)
    folder = root / sources.TERYZH_DIR
    prov = provenance(folder)
    files = sources.teryzh_files(folder)
    digests: dict[str, list[str]] = {}
    for fp in files:
        entry = input_entry(fp, shared, "teryzh", prov, f"cf_ngsim_I80/{fp.relative_to(folder).as_posix()}")
        digests.setdefault(entry["sha256"], []).append(entry["path"])
        inputs.append(entry)
    if (folder / "manifest.csv").is_file():
        inputs.append(input_entry(folder / "manifest.csv", shared, "teryzh", prov,
                                   "cf_ngsim_I80/manifest.csv (4:00 pm rows only)"))
    take("teryzh", sources.read_teryzh(folder, min_duration=0.0), len(files),
         f"{len(files)} files, {len(digests)} distinct contents (byte-identical copies dropped); lane from "
         "manifest.csv where listed")
    per_source["teryzh"]["distinct_files"] = len(digests)
    # Coifman & Li (NGSIM-format .mat, no lengths)
    f = root / sources.COIFMAN_FILE
    prov = provenance(f.parent)
    inputs.append(input_entry(f, shared, "coifman", prov, prov.get("path")))
    take("coifman", sources.read_coifman(f, lanes=None, min_duration=0.0), 1,
         f"NGSIM extractor, default vehicle length {extract.DEFAULT_VEHICLE_LENGTH_M} m, no smoothing")
    # Zhu et al. (spacing / speeds only)
    f = root / sources.ZHU_MAT_FILE
    prov = provenance(f.parent)
    inputs.append(input_entry(f, shared, "zhu", prov, None))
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
    return finish_catalogue(kept, sp, manifest, out)


def finish_catalogue(events: Sequence[Event], split_of: dict[str, str], manifest: dict[str, Any],
                     out: Path | None) -> Catalogue:
    """A built catalogue with its data version and size in the manifest, written to ``out`` if given."""
    cat = Catalogue(events, split_of, manifest)
    cat.manifest["data_version"] = cat.data_version
    cat.manifest["n_events"] = len(cat)
    if out is not None:
        save_catalogue(cat, out)
    return cat


UNUSED_EVENT_CSV_COLUMNS = ("follower_v0", "follower_gap0")
"""Columns a per-event CSV may not have: the simulation never uses a recorded follower state (paper_readings R27)."""


def read_event_csv(path: str | Path, *, on_implausible: str = "refuse",
                   min_duration: float = validate.MIN_DURATION_S,
                   bounds: validate.Bounds | None = None) -> list[Event]:
    """Read the simple per-event CSV: one row per sample, columns ``event_id, t [s], x [m], v [m/s]`` (+ ``a``).

    Optional columns ``a`` [m/s^2] and ``source``; a UTF-8 byte-order mark is fine. Within an event ``t`` must
    increase by a constant step of 0.01-1 s, ``x`` must not decrease (it is shifted to start at 0), ``x`` must be
    consistent with ``v`` (median of dx/dt / v within 0.75-1.33, which catches feet or km/h); ``a`` defaults to
    the central difference of ``v``. Then every event must last ``min_duration`` and be plausible at every step
    (:func:`akhcfs_sumo.data.validate.screen`; messages name the file row), or is split there with
    ``on_implausible="split"``.

    Columns ``follower_v0`` / ``follower_gap0`` are refused: every platoon starts at the leader's first speed with a
    gap of ``max(0.6 s x v0, 2 m)`` (the paper's initial condition), so a recorded follower state would be ignored.
    """
    return _read_event_csv(Path(path), on_implausible, min_duration, bounds)[0]


def _read_event_csv(path: Path, on_implausible: str, min_duration: float,
                    bounds: validate.Bounds | None) -> tuple[list[Event], validate.SplitReport]:
    """:func:`read_event_csv` with the split report."""
    try:
        df = pd.read_csv(path, dtype={"event_id": str, "source": str}, compression="infer", encoding="utf-8-sig")
    except Exception as exc:
        raise DataError(f"{path}: cannot parse as a per-event CSV ({one_line(exc)})") from None
    df.columns = [str(c).strip().lower() for c in df.columns]
    if missing := [c for c in EVENT_CSV_COLUMNS if c not in df.columns]:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)} of the per-event CSV "
                        f"(event_id, t [s], x [m], v [m/s], optional a [m/s^2])")
    if unused := [c for c in UNUSED_EVENT_CSV_COLUMNS if c in df.columns]:
        raise DataError(f"{path}: column(s) {', '.join(unused)} are not used: every platoon starts at the leader's "
                        "first speed with a bumper gap of max(0.6 s x v0, 2 m), the paper's initial condition "
                        "(Section 4.1; sim.initial_time_headway, sim.initial_min_gap); drop the column(s) to proceed")
    if df["event_id"].isna().any() or (df["event_id"].str.strip() == "").any():
        raise DataError(f"{path}: empty event_id in row {int(np.argmax(df['event_id'].isna().to_numpy())) + 2}")
    for c in [c for c in ("t", "x", "v", "a") if c in df.columns]:
        vals = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=np.float64)
        bad = ~np.isfinite(vals)
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(f"{path}: column {c} has {int(bad.sum())} NaN, infinite or non-numeric value(s) "
                            f"(first in row {i + 2}, event {df['event_id'].iloc[i]})")
        df[c] = vals
    events = []
    rows: dict[str, np.ndarray] = {}
    lo, hi = ngsim.DXDT_RATIO_RANGE
    for eid, g in df.groupby("event_id", sort=False):
        t, x, v = (g[c].to_numpy() for c in ("t", "x", "v"))
        where = f"{path}: event {eid} (rows {g.index[0] + 2}-{g.index[-1] + 2})"
        if len(t) < 2:
            raise DataError(f"{where}: fewer than 2 samples")
        d = np.diff(t)
        if np.any(d <= 0):
            raise DataError(f"{where}: t must increase (row order) but goes from {t[:-1][d <= 0][0]:g} to "
                            f"{t[1:][d <= 0][0]:g}")
        dt = float(np.median(d))
        if np.max(np.abs(d - dt)) > 1e-6 * max(1.0, dt) + 1e-9:
            raise DataError(f"{where}: t must have a constant step (found steps {d.min():g} to {d.max():g} s)")
        if problem := validate.dt_problem(dt):
            raise DataError(f"{where}: {problem}")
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
        src = str(g["source"].iloc[0]) if "source" in g.columns and isinstance(g["source"].iloc[0], str) \
            else "user"
        ev = Event(str(eid), src, dt, np.maximum.accumulate(x - x[0]), np.asarray(v, dtype=np.float64),
                   np.asarray(a, dtype=np.float64), meta={"file": path.name, "t_start_s": round(float(t[0]), 6)})
        try:
            ev.validate()
        except DataError as exc:
            raise DataError(f"{path}: {exc}") from None
        events.append(ev)
        rows[ev.event_id] = g.index.to_numpy() + 2
    if not events:
        raise DataError(f"{path}: no events")

    def locate(ev: Event, i: int) -> str:
        file_rows = rows.get(str(ev.meta.get("split_from", ev.event_id)))
        j = i + int(ev.meta.get("first_sample", 0))
        return f"row {file_rows[j]}" if file_rows is not None and j < len(file_rows) else f"sample {i}"

    return validate.screen(events, prefix=str(path), locate=locate, on_implausible=on_implausible,
                           min_duration=min_duration, bounds=bounds)


def _first_line(path: Path) -> str:
    """The first line of a text file (optionally gzip), without a UTF-8 byte-order mark."""
    opener = gzip.open if path.name.lower().endswith(".gz") else open
    try:
        with opener(path, "rt", encoding="utf-8-sig", errors="replace") as f:
            return str(f.readline())
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: cannot read ({one_line(exc)})") from None


def _csv_header(path: Path) -> list[str]:
    """The lower-cased header tokens of a CSV (comma or whitespace separated)."""
    return [t.strip().strip('"').lower() for t in re.split(r"[,\s]+", _first_line(path).strip()) if t.strip()]


def _csv_kind(path: Path) -> str:
    """``"event"`` (per-event CSV) or ``"ngsim"`` for a ``.csv``; a DataError saying what each format needs else.

    A header-less CSV (numbers only) and an empty file go to the NGSIM reader, which says what is wrong there.
    """
    header = _csv_header(path)
    if set(EVENT_CSV_COLUMNS) <= set(header):
        return "event"
    ngsim_need = [c for c in ngsim.REQUIRED_COLUMNS if c.lower() not in header]
    if not header or not ngsim_need or all(ngsim.is_number(t) for t in header):
        return "ngsim"
    first = _first_line(path)
    sep = "; its header is separated by ';', write it with ',' separators" if ";" in first else ""
    shown = one_line(first)[:80]
    raise DataError(f"{path}: neither a per-event CSV (needs columns {', '.join(EVENT_CSV_COLUMNS)}[, a] in SI; "
                    f"missing {', '.join(c for c in EVENT_CSV_COLUMNS if c not in header)}) nor an NGSIM trajectory "
                    f"file (needs columns {', '.join(ngsim.REQUIRED_COLUMNS)} in feet; missing NGSIM column(s) "
                    f"{', '.join(ngsim_need)}){sep}; header read: {shown!r}")


RESERVED_ID_PREFIX = "stress:"
"""event ids with this prefix are the built-in synthetic stress events (akhcfs_sumo.stress)"""


def _no_reserved_ids(cat: Catalogue, path: Path) -> Catalogue:
    """``cat``, or a DataError if one of its ids could be taken for a built-in stress event."""
    clash = [i for i in cat.ids if str(i).startswith(RESERVED_ID_PREFIX)]
    if clash:
        raise DataError(f"{path}: event id {clash[0]!r} starts with {RESERVED_ID_PREFIX!r}, which is reserved for "
                        f"the built-in stress events ({len(clash)} such ids); rename them")
    return cat


def catalogue_folder(path: str | Path | None) -> Path | None:
    """The folder of a shipped catalogue named by ``path`` (None: the default I-80; ``"us101"``, ``"i80"``).

    A name counts only where no file or folder of that name exists in the working directory (which wins).
    Returns None for any other path.
    """
    if path is None:
        return DEFAULT_CATALOGUE
    name = str(path)
    if name in CATALOGUES and not Path(name).exists():
        return CATALOGUES[name]
    return None


def load_data(path: str | Path | None, *, on_implausible: str | None = None,
              min_duration: float = validate.MIN_DURATION_S) -> Catalogue:
    """The event catalogue of every command: the shipped one by default, else a user's file or folder (``--data``).

    ``on_implausible`` (``"refuse"`` or ``"split"``, see :func:`load_events`) defaults to the ``on_implausible``
    attribute of ``path`` where it has one (``akhcfs ... --data PATH --split-implausible`` passes the path as an
    :class:`akhcfs_sumo.cli.DataPath`), else ``"refuse"``. What was split is said on stderr in one line.
    """
    policy = on_implausible or str(getattr(path, "on_implausible", "refuse"))
    method = getattr(path, "reconstruct", None)
    named = catalogue_folder(path)
    if named is not None:
        cat = load_catalogue(named, on_implausible=policy, min_duration=min_duration)
    else:
        assert path is not None
        cat = load_events(path, on_implausible=policy, min_duration=min_duration, reconstruct=method)
    if cat.split_report is not None:
        print(f"note: {path or DEFAULT_CATALOGUE}: {cat.split_report.summary()} ({len(cat)} events now)",
              file=sys.stderr)
    return cat


def load_events(path: str | Path, *, units: Literal["ft", "m"] = "ft",
                lanes: Sequence[int] | None = extract.DEFAULT_LANES,
                min_duration: float = validate.MIN_DURATION_S, smooth: bool = False,
                cutoff_hz: float = smoothing.DEFAULT_CUTOFF_HZ,
                default_length: float = extract.DEFAULT_VEHICLE_LENGTH_M, drop_lane_changers: bool = False,
                location: str | None = None, sort_frames: bool = False, check_units: bool = True,
                on_implausible: str = "refuse", bounds: validate.Bounds | None = None,
                reconstruct: str | None = None) -> Catalogue:
    """Load the events of a user's ``--data PATH``; :class:`DataError` naming the path for anything else.

    Accepted (see ``docs/data_format.md``):

    * a catalogue folder (``events.csv``, ``leader.npz``, optional ``split.csv`` / ``MANIFEST.json``): loaded
      as it is, split included;
    * an original NGSIM trajectory file, ``.csv`` / ``.txt`` (optionally ``.gz``) or an N x 18 ``.mat``: events
      extracted with :func:`akhcfs_sumo.data.extract.read_ngsim_events`; ``units``, ``lanes``, ``smooth``,
      ``reconstruct`` (``"emd-butterworth"``, the paper's; ``"butterworth"``; None: the rows as recorded),
      ``cutoff_hz``, ``default_length``, ``drop_lane_changers``, ``location``, ``sort_frames`` and ``check_units``
      apply to this case only;
    * a per-event CSV in SI (``.csv`` / ``.csv.gz`` whose header has ``event_id, t, x, v``): see
      :func:`read_event_csv`.

    A ``.csv`` that is neither of the last two is refused with what each needs. In every format each event must
    last at least ``min_duration`` seconds (default the paper's 20 s) and be physically plausible at every step
    (:func:`akhcfs_sumo.data.validate.screen`, with ``bounds``); ``on_implausible="split"`` splits an event at its
    implausible steps instead of refusing it (pieces ``<id>#p<k>``, ``x`` restarting at 0, pieces shorter than
    ``min_duration`` dropped; :attr:`Catalogue.split_report` and the manifest's ``implausible_split`` say what).

    The result of the last two has no split (use ``subset("all")``).
    """
    validate.check_policy(on_implausible)
    min_duration = validate.check_min_duration(min_duration)
    p = Path(path)
    if p.is_dir():
        if (p / EVENTS_CSV).is_file():
            return _no_reserved_ids(load_catalogue(p, on_implausible=on_implausible, min_duration=min_duration,
                                                   bounds=bounds), p)
        raise DataError(f"{p}: folder is not a catalogue (no {EVENTS_CSV}); accepted: {ACCEPTED_FORMATS}")
    if not p.exists():
        raise DataError(f"{p}: no such file or folder; accepted: {ACCEPTED_FORMATS}")
    name = p.name.lower()
    base = name[:-3] if name.endswith(".gz") else name
    ext = Path(base).suffix
    if ext not in (".csv", ".txt", ".mat") or (ext == ".mat" and name.endswith(".gz")):
        raise DataError(f"{p}: unsupported file type; accepted: {ACCEPTED_FORMATS}")
    if ext == ".csv" and _csv_kind(p) == "event":
        events, report = _read_event_csv(p, on_implausible, min_duration, bounds)
    else:
        extracted = extract.read_ngsim_events(p, units=units, lanes=lanes, min_duration=min_duration,
                                              smooth=smooth, reconstruct=reconstruct, cutoff_hz=cutoff_hz,
                                              default_length=default_length,
                                              drop_lane_changers=drop_lane_changers, location=location,
                                              sort_frames=sort_frames, check_units=check_units)
        if not extracted:
            raise DataError(f"{p}: no car-following event of at least {min_duration:g} s in lanes "
                            f"{list(lanes) if lanes is not None else 'all'}")
        events, report = validate.screen(extracted, prefix=str(p), locate=validate.ngsim_locator,
                                         on_implausible=on_implausible, min_duration=min_duration, bounds=bounds)
    if not events:
        raise DataError(f"{p}: no event of at least {min_duration:g} s is left after splitting at implausible "
                        f"steps ({report.summary()})")
    cat = Catalogue(events)
    if report.events_split:
        cat.manifest["implausible_split"] = report.as_dict()
        cat.split_report = report
    return _no_reserved_ids(cat, p)
