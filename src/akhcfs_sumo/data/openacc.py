"""The OpenACC catalogue: real 5-car platoons on the AstaZero track, cut into events by the rule of docs/openacc.md.

:func:`build_openacc_catalogue` reads the runs (:func:`read_runs`), cuts the driven span into windows
(:func:`driven_span`, :func:`windows`), splits by run (:func:`make_run_split`) and writes the catalogue with the
recorded followers (:func:`load_reference` reads them); a pure function of the input files and the parameters. Its
steps: docs/openacc.md, section "The builder (`akhcfs_sumo.data.openacc`)".
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.data import split, validate
from akhcfs_sumo.data.build import finish_catalogue, input_entry
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import LEADER_NPZ, MANIFEST_JSON, Catalogue, _npz_bytes
from akhcfs_sumo.errors import DataError, one_line
from akhcfs_sumo.io import atomic_write_bytes

OPENACC_DIR = "openacc_astazero"
"""Folder of the dev source under ``<shared>/data``."""

BUILD_FORMAT = 1
"""Version of this build recipe, recorded in the manifest (bump when the recipe changes)."""

DT = 0.1
"""Sampling step of the data [s]."""

STANDSTILL_MS = 0.5
"""Leader speed below which the start and the end of a run count as standstill and are cut off [m/s]."""

WINDOW_STEPS = 600
"""Steps of one event (60 s; neighbouring windows share their boundary sample)."""

MIN_REMAINDER_S = validate.MIN_DURATION_S
"""The samples after the last full window make one more event if they last at least this [s] (the paper's 20 s)."""

HUMAN_RUN = "040719_platoon10"
"""The run whose followers were driven by people (always in the test split)."""

N_FOLLOWERS = 4
"""Followers per run (positions 2-5)."""

REFERENCE_NPZ = "reference.npz"
"""The followers' recorded speeds, accelerations and spacings of every event sample (shape (samples, 4))."""

FOLLOWERS_CSV = "followers.csv"
"""One row per run and follower: make, driver, ACC setting, split."""

FOLLOWER_COLUMNS = ("run", "position", "pair_id", "make", "maker", "predecessor_make", "driver", "acc_engaged",
                    "distance_setting", "split")
"""Columns of :data:`FOLLOWERS_CSV`."""

PAIR_COLUMNS = ("t", "x_follower", "v_follower", "a_follower", "x_leader", "v_leader", "a_leader", "spacing")
"""Columns of every pair file (SI)."""

MANIFEST_COLUMNS = ("run", "follower_position", "leader_position", "follower_make", "leader_make", "follower_maker",
                    "distance_setting", "acc_engaged", "date_raw", "path", "pair_id")
"""Columns of the source's ``manifest.csv`` the build reads."""


@dataclass(frozen=True)
class Run:
    """One platoon run: the leader (position 1) and its four followers on one clock (``n`` samples at 0.1 s).

    Attributes:
        name: the run (``040719_platoon4``).
        t: recording time [s], shape (n,).
        x, v, a: the leader's position [m], speed [m/s] and acceleration [m/s^2], shape (n,).
        follower_v, follower_a, spacing: per follower (columns: positions 2-5) the speed, acceleration and
            bumper-to-bumper spacing to its predecessor, shape (n, 4).
        rows: the run's rows of the source manifest, positions 2-5 in order.

    """

    name: str
    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    follower_v: np.ndarray
    follower_a: np.ndarray
    spacing: np.ndarray
    rows: pd.DataFrame

    @property
    def driver(self) -> str:
        """``human`` where people drove the followers, else ``acc``."""
        return "acc" if bool(self.rows["acc_engaged"].all()) else "human"


def source_root(shared: Path) -> Path:
    """The dev source folder: ``<shared>/data/openacc_astazero`` or ``shared`` itself, whichever has the manifest."""
    for cand in (shared / "data" / OPENACC_DIR, shared):
        if (cand / "manifest.csv").is_file():
            return cand
    raise DataError(f"{shared}: the OpenACC dev source is missing (expected "
                    f"{shared / 'data' / OPENACC_DIR / 'manifest.csv'})")


def source_provenance(root: Path) -> dict[str, Any]:
    """Upstream repository and commit of the pair files, as ``SOURCE.md`` names them (empty where it does not)."""
    md = root / "SOURCE.md"
    if not md.is_file():
        return {}
    text = md.read_text(errors="replace")
    out: dict[str, Any] = {"source_md_sha256": hashlib.sha256(md.read_bytes()).hexdigest()}
    m = re.search(r"repository\s+([\w.-]+/[\w.-]+)\s*\(commit\s+([0-9a-f]{7,40})", text)
    if m:
        out["repository"], out["commit"] = m.group(1), m.group(2)
    return out


def _flag(values: pd.Series) -> pd.Series:
    """A manifest column of ``True`` / ``False`` as booleans; a DataError for anything else."""
    s = values.astype(str).str.strip().str.lower()
    if not s.isin(("true", "false")).all():
        raise DataError(f"manifest column {values.name}: expected True/False, got {sorted(set(s))}")
    return s == "true"


def read_manifest(root: Path) -> pd.DataFrame:
    """The source's ``manifest.csv``: 4 followers per run at positions 2-5, each following position - 1."""
    path = root / "manifest.csv"
    try:
        df = pd.read_csv(path, dtype=str, keep_default_na=False)
    except Exception as exc:
        raise DataError(f"{path}: unreadable ({one_line(exc)})") from None
    if missing := [c for c in MANIFEST_COLUMNS if c not in df.columns]:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)}")
    df["follower_position"] = pd.to_numeric(df["follower_position"], errors="coerce")
    df["leader_position"] = pd.to_numeric(df["leader_position"], errors="coerce")
    df["acc_engaged"] = _flag(df["acc_engaged"])
    for run, g in df.groupby("run", sort=True):
        pos = sorted(g["follower_position"].tolist())
        if pos != list(range(2, 2 + N_FOLLOWERS)) or not (g["leader_position"] == g["follower_position"] - 1).all():
            raise DataError(f"{path}: run {run}: expected followers at positions 2-5, each behind position - 1 "
                            f"(got {pos})")
    return df.sort_values(["run", "follower_position"], kind="stable").reset_index(drop=True)


def _read_pair(path: Path) -> pd.DataFrame:
    """One pair file, every column numeric and finite; a DataError naming the file otherwise."""
    if not path.is_file():
        raise DataError(f"{path}: pair file missing")
    try:
        df = pd.read_csv(path)
    except Exception as exc:
        raise DataError(f"{path}: unreadable ({one_line(exc)})") from None
    if missing := [c for c in PAIR_COLUMNS if c not in df.columns]:
        raise DataError(f"{path}: missing column(s) {', '.join(missing)}")
    values: pd.DataFrame = df[list(PAIR_COLUMNS)].apply(pd.to_numeric, errors="coerce")
    if not np.isfinite(values.to_numpy(dtype=np.float64)).all():
        raise DataError(f"{path}: NaN, infinite or non-numeric values")
    return values


def read_runs(root: Path, manifest: pd.DataFrame) -> list[Run]:
    """Every run of the source (sorted by name), its pairs combined through speeds and spacings."""
    runs = []
    for name, rows in manifest.groupby("run", sort=True):
        rows = rows.reset_index(drop=True)
        pairs = [_read_pair(root / p) for p in rows["path"]]
        t = pairs[0]["t"].to_numpy(dtype=np.float64)
        for p, pair in zip(rows["path"], pairs, strict=True):
            if not np.array_equal(pair["t"].to_numpy(), t):
                raise DataError(f"{root / p}: its clock differs from the run's f2 pair")
        steps = np.diff(t)
        if len(t) < 2 or np.max(np.abs(steps - DT)) > 1e-6:
            raise DataError(f"{root / rows['path'][0]}: t must step by {DT} s")
        for k in range(1, N_FOLLOWERS):
            gap = np.max(np.abs(pairs[k]["v_leader"].to_numpy() - pairs[k - 1]["v_follower"].to_numpy()))
            if gap > 1e-6:
                raise DataError(f"{root / rows['path'][k]}: its leader's speed differs from the follower of the pair "
                                f"ahead by up to {gap:.3g} m/s (the speeds must chain along the platoon)")
        lead = pairs[0]
        runs.append(Run(str(name), t, lead["x_leader"].to_numpy(np.float64), lead["v_leader"].to_numpy(np.float64),
                        lead["a_leader"].to_numpy(np.float64),
                        np.column_stack([p["v_follower"].to_numpy(np.float64) for p in pairs]),
                        np.column_stack([p["a_follower"].to_numpy(np.float64) for p in pairs]),
                        np.column_stack([p["spacing"].to_numpy(np.float64) for p in pairs]), rows))
    return runs


def driven_span(v: np.ndarray, threshold: float = STANDSTILL_MS) -> tuple[int, int]:
    """``(first, last)`` sample (inclusive) at which the speed is at least ``threshold``; a DataError if none is."""
    moving = np.flatnonzero(np.asarray(v) >= threshold)
    if not moving.size:
        raise DataError(f"the leader never reaches {threshold:g} m/s")
    return int(moving[0]), int(moving[-1])


def windows(first: int, last: int, steps: int = WINDOW_STEPS,
            min_remainder_s: float = MIN_REMAINDER_S, dt: float = DT) -> tuple[list[tuple[int, int]], float]:
    """The windows of the samples ``first..last`` (inclusive): ``[(start, end), ...]`` inclusive, and the dropped tail.

    Consecutive windows of ``steps`` steps share their boundary sample; the steps after the last full window make
    one more window if they last at least ``min_remainder_s``. Returns the windows and the duration of the
    remainder dropped [s] (0 where it was kept or there was none).
    """
    out = [(s, s + steps) for s in range(first, last - steps + 1, steps)]
    tail_start = out[-1][1] if out else first
    tail_s = round((last - tail_start) * dt, 6)
    if tail_s >= min_remainder_s - 1e-9:
        out.append((tail_start, last))
        tail_s = 0.0
    return out, tail_s


def make_run_split(run_of: dict[str, str], seed: int = 0, human_run: str = HUMAN_RUN) -> dict[str, str]:
    """Train / test by run: ``human_run`` in test, the others drawn with ``seed`` within the paper's test share."""
    first = [human_run] if human_run in set(run_of.values()) else []
    return split.make_group_split(run_of, seed, test_first=first)


def iso_date(raw: str) -> str:
    """The source's day/month/year date (``4/7/2019``) as ``2019-07-04``; a DataError for anything else."""
    m = re.fullmatch(r"(\d{1,2})/(\d{1,2})/(\d{4})", raw.strip())
    if not m:
        raise DataError(f"manifest date_raw {raw!r}: expected day/month/year")
    return f"{m.group(3)}-{int(m.group(2)):02d}-{int(m.group(1)):02d}"


def _events(run: Run) -> tuple[list[Event], list[tuple[int, int]], dict[str, Any]]:
    """The events of one run, their sample ranges in the run and the run's counts for the manifest."""
    first, last = driven_span(run.v)
    wins, dropped = windows(first, last)
    makes = run.rows["follower_make"].tolist()
    setting = ",".join(sorted(set(run.rows["distance_setting"])))
    events = []
    for k, (s, e) in enumerate(wins):
        x = run.x[s:e + 1] - run.x[s]
        if np.any(np.diff(x) < 0):
            raise DataError(f"run {run.name}: the leader's position decreases in window {k}")
        meta = {"run": run.name, "window": k, "first_sample": s, "t_start_s": round(float(run.t[s]), 6),
                "driver": run.driver, "distance_setting": setting, "date": iso_date(str(run.rows["date_raw"].iloc[0])),
                "leader_make": str(run.rows["leader_make"].iloc[0]), "followers": makes}
        events.append(Event(f"openacc:{run.name}:w{k:02d}", "openacc", DT, x, run.v[s:e + 1].copy(),
                            run.a[s:e + 1].copy(), float(run.follower_v[s, 0]), float(run.spacing[s, 0]), meta))
    counts = {"samples": len(run.t), "standstill_start_s": round(first * DT, 6),
              "standstill_end_s": round((len(run.t) - 1 - last) * DT, 6),
              "driven_s": round((last - first) * DT, 6), "events": len(events),
              "full_windows": sum(e - s == WINDOW_STEPS for s, e in wins),
              "remainder_dropped_s": dropped, "driver": run.driver, "distance_setting": setting}
    return events, wins, counts


def build_openacc_catalogue(shared: Path, out: Path | None, seed: int = 0) -> Catalogue:
    """Build the OpenACC catalogue from the dev source in ``shared`` and write it to ``out`` (if given).

    Args:
        shared: the folder holding ``data/openacc_astazero/`` (``../shared``).
        out: catalogue folder to write (its catalogue files are replaced), or None to only build.
        seed: seed of the draw of the test runs (:func:`make_run_split`).

    Returns:
        The catalogue with its manifest (the same as the written ``MANIFEST.json``).
    """
    shared = Path(shared)
    root = source_root(shared)
    rows = read_manifest(root)
    runs = read_runs(root, rows)
    events: list[Event] = []
    ref_v, ref_a, ref_s = [], [], []
    per_run: dict[str, dict[str, Any]] = {}
    for run in runs:
        evs, wins, per_run[run.name] = _events(run)
        events += evs
        for s, e in wins:
            ref_v.append(run.follower_v[s:e + 1])
            ref_a.append(run.follower_a[s:e + 1])
            ref_s.append(run.spacing[s:e + 1])
    events = validate.screen(events, prefix=str(root), on_implausible="refuse")[0]
    run_of = {e.event_id: str(e.meta["run"]) for e in events}
    sp = make_run_split(run_of, seed)
    split_of_run = {r: sp[i] for i, r in run_of.items()}
    for name, c in per_run.items():
        c["split"] = split_of_run[name]
    n_test = sum(v == "test" for v in sp.values())
    offsets = np.concatenate([[0], np.cumsum([e.n_samples for e in events])]).astype(np.int64)
    ref_bytes = _npz_bytes({"v": np.concatenate(ref_v), "a": np.concatenate(ref_a), "spacing": np.concatenate(ref_s),
                            "offsets": offsets})
    followers = pd.DataFrame({
        "run": rows["run"], "position": rows["follower_position"].astype(int), "pair_id": rows["pair_id"],
        "make": rows["follower_make"], "maker": rows["follower_maker"], "predecessor_make": rows["leader_make"],
        "driver": np.where(rows["acc_engaged"], "acc", "human"), "acc_engaged": rows["acc_engaged"],
        "distance_setting": rows["distance_setting"], "split": rows["run"].map(split_of_run)},
        columns=list(FOLLOWER_COLUMNS))
    fol_bytes = followers.to_csv(index=False).encode()
    prov = source_provenance(root)
    inputs = [input_entry(root / "manifest.csv", shared, "openacc", prov, "oa_cf_pairs/manifest.csv")]
    inputs += [input_entry(root / p, shared, "openacc", prov, f"oa_cf_pairs/{Path(p).name.removesuffix('.gz')}")
               for p in rows["path"]]
    if (root / "SOURCE.md").is_file():
        inputs.append(input_entry(root / "SOURCE.md", shared, "openacc", {}, None))
    manifest: dict[str, Any] = {
        "name": "akhcfs OpenACC catalogue (JRC OpenACC, AstaZero 4-5 July 2019: 8 runs of 5-car platoons)",
        "build": {"function": "akhcfs_sumo.data.openacc.build_openacc_catalogue", "format": BUILD_FORMAT,
                  "seed": int(seed), "standstill_ms": STANDSTILL_MS, "window_s": round(WINDOW_STEPS * DT, 6),
                  "min_remainder_s": MIN_REMAINDER_S,
                  "rule": "the leader (position 1) of each run; standstill at start and end (leader below "
                          f"{STANDSTILL_MS} m/s) cut off; consecutive {WINDOW_STEPS * DT:g} s windows sharing their "
                          f"boundary sample; a remainder of at least {MIN_REMAINDER_S:g} s kept (docs/openacc.md)",
                  "split": f"by run: {HUMAN_RUN} (human-driven) in test, the other runs in a seeded random order "
                           "join test while it stays within round(n * 456 / 1520) events"},
        "inputs": inputs,
        "counts": {"runs": len(runs), "pairs": len(rows), "events": len(events), "per_run": per_run,
                   "train": len(events) - n_test, "test": n_test,
                   "test_runs": sorted(r for r, s in split_of_run.items() if s == "test")},
        "reference": {REFERENCE_NPZ: hashlib.sha256(ref_bytes).hexdigest(),
                      FOLLOWERS_CSV: hashlib.sha256(fol_bytes).hexdigest(),
                      "columns": "followers at positions 2-5 (column 0 follows the replayed leader)"},
        "units": "SI (m, m/s, m/s^2, s); dt 0.1 s; spacing bumper to bumper",
        "cite": "Makridis, Mattas, Anesiadou, Ciuffo (2021), OpenACC, Transportation Research Part C 125, 103047",
    }
    cat = finish_catalogue(events, sp, manifest, out)
    if out is not None:
        atomic_write_bytes(Path(out) / REFERENCE_NPZ, ref_bytes)
        atomic_write_bytes(Path(out) / FOLLOWERS_CSV, fol_bytes)
    return cat


@dataclass(frozen=True)
class Reference:
    """The recorded followers of a catalogue's events (:data:`REFERENCE_NPZ`, :data:`FOLLOWERS_CSV`).

    Attributes:
        v, a, spacing: shape (samples, 4), events concatenated in catalogue order (``offsets``).
        offsets: event i is ``offsets[i]:offsets[i + 1]``.
        followers: the followers table (one row per run and position).
        ids: the event ids in catalogue order.

    """

    v: np.ndarray
    a: np.ndarray
    spacing: np.ndarray
    offsets: np.ndarray
    followers: pd.DataFrame
    ids: tuple[str, ...]

    def of(self, event_id: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(v, a, spacing)`` of one event, each of shape (n_samples, 4); a DataError for an unknown id."""
        try:
            i = self.ids.index(event_id)
        except ValueError:
            raise DataError(f"no reference followers for event {event_id!r}") from None
        s, e = int(self.offsets[i]), int(self.offsets[i + 1])
        return self.v[s:e], self.a[s:e], self.spacing[s:e]

    def followers_of(self, run: str) -> pd.DataFrame:
        """The followers of one run, positions 2-5 in order."""
        return self.followers[self.followers["run"] == run].sort_values("position").reset_index(drop=True)


def load_reference(folder: Path, cat: Sequence[Event]) -> Reference:
    """The recorded followers of the catalogue ``cat`` in ``folder``, checked against it; DataError on any problem.

    Checks: both files present and readable, their sha256 the one ``MANIFEST.json`` records, the offsets those of
    ``leader.npz``, every array (samples, 4) and finite, and a followers row for every run of the events.
    """
    folder = Path(folder)
    for name in (REFERENCE_NPZ, FOLLOWERS_CSV, MANIFEST_JSON):
        if not (folder / name).is_file():
            raise DataError(f"catalogue {folder}: missing {name} (the recorded followers)")
    recorded = json.loads((folder / MANIFEST_JSON).read_text()).get("reference", {})
    for name in (REFERENCE_NPZ, FOLLOWERS_CSV):
        digest = hashlib.sha256((folder / name).read_bytes()).hexdigest()
        if recorded.get(name) != digest:
            raise DataError(f"catalogue {folder}: {name} does not match the digest in {MANIFEST_JSON} (modified?)")
    try:
        with np.load(folder / REFERENCE_NPZ, allow_pickle=False) as z:
            arrs = {k: np.asarray(z[k]) for k in ("v", "a", "spacing", "offsets")}
        with np.load(folder / LEADER_NPZ, allow_pickle=False) as z:
            lead_off = np.asarray(z["offsets"])
        followers = pd.read_csv(folder / FOLLOWERS_CSV, dtype={"run": str, "pair_id": str})
    except Exception as exc:
        raise DataError(f"catalogue {folder}: unreadable recorded followers ({one_line(exc)})") from None
    off = arrs["offsets"]
    n = int(off[-1]) if off.size else -1
    if (not np.array_equal(off, lead_off) or len(off) != len(cat) + 1
            or any(arrs[k].shape != (n, N_FOLLOWERS) or not np.isfinite(arrs[k]).all() for k in ("v", "a", "spacing"))):
        raise DataError(f"catalogue {folder}: {REFERENCE_NPZ} does not match {LEADER_NPZ} ({len(cat)} events)")
    runs = {str(e.meta.get("run")) for e in cat}
    if missing := sorted(runs - set(followers["run"])):
        raise DataError(f"catalogue {folder}: {FOLLOWERS_CSV} has no row for run {missing[0]}")
    return Reference(arrs["v"], arrs["a"], arrs["spacing"], off, followers, tuple(e.event_id for e in cat))
