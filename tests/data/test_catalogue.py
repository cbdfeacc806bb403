"""Catalogue save/load, corruption, the shipped catalogue, split, de-duplication, load_events and the rebuild."""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.data import dedup
from akhcfs_sumo.data.build import build_default_catalogue, load_events, read_event_csv
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue, load_catalogue, save_catalogue
from akhcfs_sumo.data.split import PAPER_TEST, PAPER_TOTAL, make_split, n_test_events, read_split_csv, write_split_csv
from akhcfs_sumo.errors import DataError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE, DEFAULT_SHARED

needs_shared = pytest.mark.skipif(not (DEFAULT_SHARED / "data" / "ngsim").is_dir(),
                                  reason="dev sources (../shared) absent")
DT = 0.1


def ev(v: np.ndarray, eid: str, source: str = "syn", **meta) -> Event:
    v = np.asarray(v, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(0.5 * DT * (v[1:] + v[:-1]))])
    return Event(eid, source, DT, x, v, np.gradient(v, DT), follower_v0=float(v[0]) - 0.5, follower_gap0=12.5,
                 meta=dict(meta))


def profile(n: int, seed: int, base: float = 10.0) -> np.ndarray:
    """A random speed profile: smoothed random acceleration (std ~0.4 m/s^2) integrated around ``base``."""
    rng = np.random.default_rng(seed)
    acc = np.convolve(rng.normal(0, 1.0, n + 40), np.ones(20) / 20, mode="same")[20:-20] * 1.8
    v = base + np.cumsum(acc) * DT
    return np.clip(v, 1.0, 30.0)


@pytest.fixture
def small_cat() -> Catalogue:
    evs = [ev(profile(300 + 10 * i, i), f"syn:{i}", lane=i % 3, note="é ünïcode") for i in range(6)]
    evs.append(Event("syn:nan", "syn", DT, np.arange(250) * 0.5, np.full(250, 5.0), np.zeros(250)))
    return Catalogue(evs, make_split([e.event_id for e in evs], seed=1), {"hello": "world"})


def assert_same(a: Catalogue, b: Catalogue) -> None:
    assert a.ids == b.ids and a.split_of == b.split_of and a.data_version == b.data_version
    for e, f in zip(a, b, strict=True):
        assert (e.event_id, e.source, e.dt, e.meta) == (f.event_id, f.source, f.dt, f.meta)
        for k in ("x", "v", "a"):
            assert np.array_equal(getattr(e, k), getattr(f, k))
        for k in ("follower_v0", "follower_gap0"):
            x, y = getattr(e, k), getattr(f, k)
            assert (math.isnan(x) and math.isnan(y)) or x == y


# ---------------------------------------------------------------- catalogue format


def test_round_trip_is_exact_and_deterministic(tmp_path, small_cat):
    save_catalogue(small_cat, tmp_path / "a")
    back = load_catalogue(tmp_path / "a")
    assert_same(small_cat, back)
    assert all(e.follower_gap is None for e in back)  # build-time only, not stored
    assert back.manifest["hello"] == "world" and back.manifest["data_version"] == small_cat.data_version
    save_catalogue(back, tmp_path / "b")
    for name in ("events.csv", "leader.npz", "split.csv", "MANIFEST.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def corrupt_cases():
    def truncate_npz(d: Path):
        p = d / "leader.npz"
        p.write_bytes(p.read_bytes()[:1000])

    def drop_events_csv(d: Path):
        (d / "events.csv").unlink()

    def wrong_n_samples(d: Path):
        df = pd.read_csv(d / "events.csv", dtype=str, keep_default_na=False)
        df.loc[0, "n_samples"] = str(int(df.loc[0, "n_samples"]) + 1)
        df.to_csv(d / "events.csv", index=False)

    def bad_meta(d: Path):
        df = pd.read_csv(d / "events.csv", dtype=str, keep_default_na=False)
        df.loc[1, "meta"] = "{not json"
        df.to_csv(d / "events.csv", index=False)

    def unknown_split_id(d: Path):
        (d / "split.csv").write_text("event_id,split\nsyn:999,test\n")

    def modified_data(d: Path):
        with np.load(d / "leader.npz") as z:
            arrs = {k: z[k] for k in z.files}
        arrs["v"][5] += 0.01
        np.savez(d / "leader.npz", **arrs)

    def garbage_npz(d: Path):
        (d / "leader.npz").write_bytes(b"garbage")

    def missing_offsets(d: Path):
        with np.load(d / "leader.npz") as z:
            arrs = {k: z[k] for k in z.files if k != "offsets"}
        np.savez(d / "leader.npz", **arrs)

    def negative_speed(d: Path):
        with np.load(d / "leader.npz") as z:
            arrs = {k: z[k] for k in z.files}
        arrs["v"][3] = -5.0
        np.savez(d / "leader.npz", **arrs)

    def bad_manifest(d: Path):
        (d / "MANIFEST.json").write_text("{")

    def events_csv_garbage(d: Path):
        (d / "events.csv").write_bytes(b"\x00\x01,\n\x02")

    return [
        (truncate_npz, "leader.npz: unreadable"), (drop_events_csv, "missing events.csv"),
        (wrong_n_samples, "samples, index says"), (bad_meta, "bad index row"),
        (unknown_split_id, "unknown event id"), (modified_data, "does not match the data_version"),
        (garbage_npz, "leader.npz: unreadable"), (missing_offsets, "unreadable or incomplete"),
        (negative_speed, "negative leader speed"), (bad_manifest, "not valid JSON"),
        (events_csv_garbage, "events.csv"),
    ]


@pytest.mark.parametrize("damage,msg", corrupt_cases(), ids=lambda c: getattr(c, "__name__", ""))
def test_corrupt_catalogue_raises_data_error(tmp_path, small_cat, damage, msg):
    save_catalogue(small_cat, tmp_path)
    damage(tmp_path)
    with pytest.raises(DataError, match=msg) as info:
        load_catalogue(tmp_path)
    assert "\n" not in str(info.value)


def test_missing_folder():
    with pytest.raises(DataError, match="does not exist"):
        load_catalogue("/nonexistent/catalogue")


# ---------------------------------------------------------------- split


def test_split_proportion_and_determinism():
    ids = [f"e{i}" for i in range(493)]
    sp = make_split(ids, seed=0)
    assert sum(v == "test" for v in sp.values()) == n_test_events(493) == 148
    assert make_split(list(reversed(ids)), seed=0) == sp
    assert make_split(ids, seed=1) != sp
    assert n_test_events(PAPER_TOTAL) == PAPER_TEST
    assert n_test_events(5) == 2 and n_test_events(0) == 0  # 1.5 rounds up


def test_split_csv_round_trip(tmp_path):
    sp = make_split(["a", "b", "c", "d"], seed=3)
    write_split_csv(sp, tmp_path / "split.csv")
    assert read_split_csv(tmp_path / "split.csv") == sp
    (tmp_path / "bad.csv").write_text("id,which\na,test\n")
    with pytest.raises(DataError, match="needs the columns"):
        read_split_csv(tmp_path / "bad.csv")


# ---------------------------------------------------------------- de-duplication


def test_dedup_trace_rule_finds_shifted_noisy_copies():
    base = profile(600, 7)
    rng = np.random.default_rng(0)
    copy = base[137:537] + rng.normal(0, 0.1, 400)  # 40 s window of the same trace, another reconstruction
    other = profile(500, 8)
    flat_a, flat_b = np.full(400, 10.0) + rng.normal(0, 0.05, 400), np.full(400, 10.05)
    events = [ev(base, "zhu:0", "zhu"), ev(other, "emd:1", "emd"), ev(copy, "emd:2", "emd"),
              ev(flat_a, "zhu:3", "zhu"), ev(flat_b, "zhu:4", "zhu")]
    ms = dedup.find_near_duplicates(events)
    assert [(m.i, m.j) for m in ms] == [(0, 2)]
    m = ms[0]
    assert m.rmse < 0.15 and m.lag_s == pytest.approx(13.7) and m.overlap_s == pytest.approx(40.0)
    full = dedup.leader_distance(events[0], events[2])
    assert full.rmse == pytest.approx(m.rmse) and full.lag_s == pytest.approx(m.lag_s)
    # constant speeds match closely but prove nothing (speed std rule)
    assert dedup.leader_distance(events[3], events[4]).rmse < 0.1
    kept, report = dedup.deduplicate(events)
    assert [e.event_id for e in kept] == ["emd:1", "emd:2", "zhu:3", "zhu:4"]  # emd preferred over zhu
    assert report["removed"] == {"zhu:0": "emd:2"} and report["n_groups"] == 1
    json.dumps(report)


def test_dedup_identity_rule_and_union_find():
    base = profile(700, 3)
    rng = np.random.default_rng(1)
    noisy = base[100:600] + rng.normal(0, 0.6, 500)  # same vehicle, poor reconstruction: RMSE ~0.6
    a = ev(base, "teryzh:a", "teryzh", clock="c", leader_id=5, t_start_s=100.0)
    b = ev(noisy, "emd:b", "emd", clock="c", leader_id=5, t_start_s=110.0)
    c = ev(base[300:700] + rng.normal(0, 0.05, 400), "zhu:c", "zhu")
    other_clock = ev(base[100:600] + rng.normal(0, 0.6, 500), "ngsim:d", "ngsim", clock="other", leader_id=5,
                     t_start_s=110.0)
    ms = dedup.find_near_duplicates([a, b, c, other_clock])
    rules = {(m.i, m.j): m.rule for m in ms}
    assert rules[(0, 1)] == "id" and rules[(0, 2)] == "trace"
    assert (1, 3) not in rules and (0, 3) not in rules
    kept, report = dedup.deduplicate([a, b, c, other_clock])
    assert [e.event_id for e in kept] == ["emd:b", "ngsim:d"]
    assert report["groups"][0]["kept"] == "emd:b" and sorted(report["groups"][0]["removed"]) == ["teryzh:a", "zhu:c"]


def test_dedup_pair_rule_uses_the_follower_gap():
    base = profile(600, 21)
    gap = 15.0 + np.cumsum(np.random.default_rng(2).normal(0, 0.05, 600))
    rng = np.random.default_rng(3)
    noisy = base + rng.normal(0, 0.45, 600)  # too noisy for the trace rule
    a = ev(base, "emd:a", "emd")
    b = ev(noisy, "zhu:b", "zhu")
    a_g = Event(a.event_id, a.source, DT, a.x, a.v, a.a, meta={}, follower_gap=gap)
    same = Event(b.event_id, b.source, DT, b.x, b.v, b.a, meta={}, follower_gap=gap + rng.normal(0, 0.2, 600))
    other = Event("zhu:c", "zhu", DT, b.x, b.v, b.a, meta={}, follower_gap=gap + 3.0)
    assert dedup.find_near_duplicates([a, b]) == []  # no gap series: only the trace rule, which misses it
    (m,) = dedup.find_near_duplicates([a_g, same])
    assert m.rule == "pair" and 0.3 < m.rmse < 0.6 and m.gap_rmse < 0.3 and abs(m.lag_s) <= 0.2
    assert dedup.find_near_duplicates([a_g, other]) == []
    with pytest.raises(DataError, match="follower_gap"):
        Event("x", "s", DT, a.x, a.v, a.a, follower_gap=gap[:10]).validate()


def test_dedup_requires_min_overlap():
    base = profile(400, 11)
    short = ev(base[:140], "emd:s", "emd")  # 13.9 s < 15 s
    assert dedup.find_near_duplicates([ev(base, "zhu:l", "zhu"), short]) == []


# ---------------------------------------------------------------- load_events


def test_load_events_accepts_the_three_formats(tmp_path, small_cat):
    save_catalogue(small_cat, tmp_path / "cat")
    assert_same(load_events(tmp_path / "cat"), small_cat)
    # per-event CSV in SI
    rows = []
    for e in small_cat[:2]:
        t = 5.0 + np.arange(e.n_samples) * DT
        rows.append(pd.DataFrame({"event_id": e.event_id, "t": t, "x": e.x + 100.0, "v": e.v}))
    pd.concat(rows).to_csv(tmp_path / "events.csv", index=False)
    cat = load_events(tmp_path / "events.csv")
    assert cat.ids == small_cat.ids[:2] and not cat.split_of
    assert np.allclose(cat[0].x, small_cat[0].x) and np.array_equal(cat[0].v, small_cat[0].v)
    assert cat[0].source == "user" and cat[0].dt == pytest.approx(0.1)
    assert np.allclose(cat[0].a, np.gradient(small_cat[0].v, DT))
    # an original NGSIM file (header-less, whitespace, gzip), feet
    path = tmp_path / "trajectories-0400pm.txt.gz"
    ngsim_pair().to_csv(path, sep=" ", header=False, index=False, compression="gzip")
    cat = load_events(path)
    assert cat.ids == ["ngsim:trajectories-0400pm:f2_l1_0"]
    assert load_events(path, min_duration=10.0, lanes=None).ids == cat.ids
    with pytest.raises(DataError, match="no car-following event of at least 40 s"):
        load_events(path, min_duration=40.0)


def ngsim_pair(n: int = 300) -> pd.DataFrame:
    """Leader 1 and follower 2 (30 m behind) in lane 2, in the 18 NGSIM columns and feet."""
    from akhcfs_sumo.data.ngsim import FT, NGSIM_COLUMNS

    v = profile(n, 2, base=14.0)
    y = 60.0 + np.concatenate([[0.0], np.cumsum(0.5 * DT * (v[1:] + v[:-1]))])
    rows = []
    for vid, off, pre in ((1, 0.0, 0), (2, -30.0, 1)):
        d = pd.DataFrame(0.0, index=range(n), columns=list(NGSIM_COLUMNS))
        d["Vehicle_ID"], d["Frame_ID"], d["Lane_ID"], d["Preceding"] = vid, np.arange(n) + 1, 2, pre
        d["Local_Y"], d["v_Vel"], d["v_Acc"] = (y + off) / FT, v / FT, np.gradient(v, DT) / FT
        d["v_Length"], d["v_Width"], d["Local_X"] = 15.0, 6.0, 18.0
        rows.append(d)
    return pd.concat(rows, ignore_index=True)


def test_load_events_rejects_other_paths(tmp_path):
    with pytest.raises(DataError, match=r"no such file or folder.*catalogue folder"):
        load_events(tmp_path / "nope.csv")
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(DataError, match=r"x\.json: unsupported file type; accepted: a catalogue folder"):
        load_events(tmp_path / "x.json")
    (tmp_path / "folder").mkdir()
    with pytest.raises(DataError, match="not a catalogue"):
        load_events(tmp_path / "folder")
    (tmp_path / "tiny.csv").write_text("a,b\n1,2\n")
    with pytest.raises(DataError, match=r"neither a per-event CSV .*missing event_id, t, x, v.* nor an NGSIM "
                                        r"trajectory file \(needs columns Vehicle_ID, .*; missing NGSIM "
                                        r"column\(s\) Vehicle_ID"):
        load_events(tmp_path / "tiny.csv")


def per_event_csv(tmp_path: Path, **cols) -> Path:
    n = 300
    v = profile(n, 5)
    x = np.concatenate([[0.0], np.cumsum(0.5 * DT * (v[1:] + v[:-1]))])
    df = pd.DataFrame({"event_id": "u:1", "t": np.arange(n) * DT, "x": x, "v": v})
    for k, val in cols.items():
        if val is None:
            df = df.drop(columns=[k])
        else:
            df[k] = val(df) if callable(val) else val
    path = tmp_path / "ev.csv"
    df.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("cols,msg", [
    ({"v": None}, "missing column.*v"),
    ({"x": lambda d: d.x / 0.3048}, "dx/dt is 3.28 x v"),
    ({"t": lambda d: d.t * np.linspace(1, 1.1, len(d))}, "constant step"),
    ({"t": lambda d: d.t[::-1].to_numpy()}, "t must increase"),
    ({"x": lambda d: d.x[::-1].to_numpy()}, "t must increase|x decreases"),
    ({"v": lambda d: np.where(d.index == 7, np.nan, d.v)}, "column v has 1 NaN"),
    ({"v": lambda d: d.v * 8, "x": lambda d: d.x * 8}, "feet passed as metres"),
])
def test_per_event_csv_bad_input(tmp_path, cols, msg):
    path = per_event_csv(tmp_path, **cols)
    with pytest.raises(DataError, match=msg):
        read_event_csv(path)


def test_per_event_csv_optional_columns(tmp_path):
    path = per_event_csv(tmp_path, a=0.25, source="mine")
    (e,) = read_event_csv(path)
    assert np.all(e.a == 0.25) and e.source == "mine"
    assert math.isnan(e.follower_v0) and math.isnan(e.follower_gap0)  # the simulation sets the initial state
    # a recorded follower state would be ignored (the paper's initial condition): refused, saying so
    for cols in ({"follower_v0": 7.5}, {"follower_gap0": 11.0}, {"follower_v0": 7.5, "follower_gap0": 11.0}):
        path = per_event_csv(tmp_path, **cols)
        with pytest.raises(DataError, match=r"not used.*max\(0\.6 s x v0, 2 m\).*drop the column"):
            read_event_csv(path)


# ---------------------------------------------------------------- the shipped catalogue


@pytest.fixture(scope="module")
def shipped() -> Catalogue:
    if not (DEFAULT_CATALOGUE / "events.csv").is_file():
        pytest.skip("no shipped catalogue")
    return load_catalogue(DEFAULT_CATALOGUE)


def test_shipped_catalogue_loads_and_has_a_30_percent_split(shipped):
    n = len(shipped)
    assert n >= 400
    n_test = len(shipped.subset("test"))
    assert n_test == n_test_events(n) and len(shipped.subset("train")) == n - n_test
    assert set(shipped.split_of) == set(shipped.ids)
    assert shipped.manifest["data_version"] == shipped.data_version
    assert {e.source for e in shipped} <= {"emd", "teryzh", "coifman", "zhu"}  # never the GPL files
    for e in shipped:
        assert e.x[0] == 0 and np.all(np.diff(e.x) >= 0) and e.duration >= 20.0 - 1e-9
        assert e.dt == pytest.approx(0.1)
    m = shipped.manifest
    assert all(len(i["sha256"]) == 64 and i["commit"] and i["repository"] for i in m["inputs"])
    assert m["counts"]["after_dedup"] == n and m["counts"]["test"] == n_test
    assert m["build"]["seed"] == 0 and "dedup" in m and m["dedup"]["params"]["rmse_threshold"] > 0
    size = sum(p.stat().st_size for p in DEFAULT_CATALOGUE.iterdir())
    assert size < 8e6


def test_no_test_event_is_a_near_duplicate_of_a_train_event(shipped):
    events = list(shipped)
    cross = [m for m in dedup.find_near_duplicates(events)
             if shipped.split_of[events[m.i].event_id] != shipped.split_of[events[m.j].event_id]]
    assert cross == []


@needs_shared
def test_rebuilt_catalogue_equals_the_shipped_one(tmp_path, shipped):
    built = build_default_catalogue(DEFAULT_SHARED, tmp_path / "cat", seed=0)
    # in memory the events still carry the follower gap series: no pair of any rule is left
    assert all(e.follower_gap is not None for e in built)
    assert dedup.find_near_duplicates(list(built)) == []
    names = sorted(p.name for p in DEFAULT_CATALOGUE.iterdir())
    assert names == sorted(p.name for p in (tmp_path / "cat").iterdir())
    for name in names:
        a, b = (DEFAULT_CATALOGUE / name).read_bytes(), (tmp_path / "cat" / name).read_bytes()
        if name.endswith(".npz") and a != b:  # say which array differs
            with zipfile.ZipFile(DEFAULT_CATALOGUE / name) as za, zipfile.ZipFile(tmp_path / "cat" / name) as zb:
                diff = [n for n in za.namelist() if za.read(n) != zb.read(n)]
            pytest.fail(f"{name} differs (arrays {diff or 'equal: only the zip/deflate bytes differ'})")
        assert a == b, name
