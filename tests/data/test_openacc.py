"""The OpenACC catalogue: the cutting rule, the split by run, the recorded followers, its rebuild and its use."""

from __future__ import annotations

import itertools
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.data import openacc, validate
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.data.split import make_group_split, n_test_events
from akhcfs_sumo.errors import DataError
from akhcfs_sumo.paths import CATALOGUES, DEFAULT_SHARED, OPENACC_CATALOGUE

SOURCE = DEFAULT_SHARED / "data" / openacc.OPENACC_DIR
needs_source = pytest.mark.skipif(not (SOURCE / "manifest.csv").is_file(),
                                  reason="the OpenACC dev source (../shared/data/openacc_astazero) is absent")
FILES = ("events.csv", "leader.npz", "split.csv", "MANIFEST.json", "reference.npz", "followers.csv")


@pytest.fixture(scope="module")
def cat():
    return load_catalogue(OPENACC_CATALOGUE)


def test_windows_and_standstill_rule() -> None:
    v = np.r_[np.zeros(30), np.full(2000, 10.0), np.full(15, 0.2)]
    assert openacc.driven_span(v) == (30, 2029)
    wins, dropped = openacc.windows(30, 2029)  # 1999 steps: 3 windows of 600, a remainder of 199 steps (19.9 s)
    assert wins == [(30, 630), (630, 1230), (1230, 1830)] and dropped == 19.9
    wins, dropped = openacc.windows(0, 1400)  # remainder of 200 steps = 20 s: kept
    assert wins == [(0, 600), (600, 1200), (1200, 1400)] and dropped == 0.0
    assert openacc.windows(0, 150) == ([], 15.0)
    with pytest.raises(DataError, match=r"never reaches 0\.5 m/s"):
        openacc.driven_span(np.zeros(10))


def test_group_split_with_a_group_first() -> None:
    groups = {f"e{i}": f"g{i // 5}" for i in range(50)}  # 10 groups of 5, test share 15
    sp = make_group_split(groups, seed=3, test_first=["g7"])
    assert all(sp[f"e{i}"] == "test" for i in range(35, 40))
    assert sum(v == "test" for v in sp.values()) == n_test_events(50) == 15
    assert make_group_split(groups, seed=3) == make_group_split(groups, seed=3, test_first=())
    with pytest.raises(DataError, match="has no events"):
        make_group_split(groups, test_first=["nope"])
    with pytest.raises(DataError, match="more than the test share"):
        make_group_split({f"e{i}": ("big" if i < 8 else f"g{i}") for i in range(10)}, test_first=["big"])


def test_shipped_catalogue_passes_the_validator(cat) -> None:
    man = cat.manifest
    assert len(cat) == man["n_events"] == man["counts"]["events"] and CATALOGUES["openacc"] == OPENACC_CATALOGUE
    kept, report = validate.screen(list(cat), prefix="openacc", on_implausible="refuse")
    assert len(kept) == len(cat) and report.events_split == 0
    for e in cat:
        assert e.source == "openacc" and e.dt == 0.1 and e.x[0] == 0.0
        assert np.max(np.abs(np.diff(e.x) / e.dt - 0.5 * (e.v[1:] + e.v[:-1]))) < 0.05  # x agrees with v
        assert e.meta["driver"] in ("acc", "human") and len(e.meta["followers"]) == 4
    assert {i["path"].split("/")[0] for i in man["inputs"]} == {"data"} and len(man["inputs"]) == 34
    assert all(len(i["sha256"]) == 64 and i["bytes"] > 0 for i in man["inputs"])
    assert all(i["repository"] == "TeRyZh/Segment-based-Calibration-of-Car-Following-Dynamics"
               for i in man["inputs"] if i["path"].endswith(".csv.gz"))


def test_split_is_by_run(cat) -> None:
    runs: dict[str, set[str]] = {}
    for e in cat:
        runs.setdefault(e.meta["run"], set()).add(cat.split_of[e.event_id])
    assert len(runs) == 8 and all(len(s) == 1 for s in runs.values())  # no run in both splits
    test_runs = sorted(r for r, s in runs.items() if s == {"test"})
    assert test_runs == cat.manifest["counts"]["test_runs"] == ["040719_platoon10", "040719_platoon6"]
    assert openacc.HUMAN_RUN in test_runs
    assert 0 < sum(v == "test" for v in cat.split_of.values()) <= n_test_events(len(cat))
    assert openacc.make_run_split({e.event_id: e.meta["run"] for e in cat}) == cat.split_of
    followers = pd.read_csv(OPENACC_CATALOGUE / openacc.FOLLOWERS_CSV)
    assert len(followers) == 32
    assert all(followers[followers["run"] == r]["split"].eq(s.pop()).all() for r, s in runs.items())
    assert set(followers[followers["driver"] == "human"]["run"]) == {openacc.HUMAN_RUN}


def test_events_durations_and_count_follow_the_rule(cat) -> None:
    per_run = cat.manifest["counts"]["per_run"]
    for run, c in per_run.items():
        evs = [e for e in cat if e.meta["run"] == run]
        full, rest = divmod(round(c["driven_s"] * 10), openacc.WINDOW_STEPS)
        assert len(evs) == c["events"] == full + (rest * 0.1 >= openacc.MIN_REMAINDER_S - 1e-9)
        assert c["remainder_dropped_s"] == (0.0 if rest * 0.1 >= 20 - 1e-9 else round(rest * 0.1, 6))
        assert [e.meta["window"] for e in evs] == list(range(len(evs)))
        assert evs[0].meta["first_sample"] == round(c["standstill_start_s"] * 10)
        for a, b in itertools.pairwise(evs):  # consecutive, sharing the boundary sample
            assert b.meta["first_sample"] == a.meta["first_sample"] + openacc.WINDOW_STEPS
        assert all(e.duration == pytest.approx(60.0) for e in evs[:full])
        assert all(20.0 - 1e-9 <= e.duration < 60.0 for e in evs[full:])
        assert min(float(np.min(e.v)) for e in evs) >= openacc.STANDSTILL_MS  # no standstill left inside
    durations = np.array([e.duration for e in cat])
    assert len(cat) == 159 and int(np.sum(np.isclose(durations, 60.0))) == 156


def test_reference_followers(cat, tmp_path: Path) -> None:
    ref = openacc.load_reference(OPENACC_CATALOGUE, cat)
    for e in cat:
        v, a, gap = ref.of(e.event_id)
        assert v.shape == a.shape == gap.shape == (e.n_samples, 4)
        assert v[0, 0] == e.follower_v0 and gap[0, 0] == e.follower_gap0
        assert np.all(gap > 0) and np.all(v >= 0)
    assert list(ref.followers_of("040719_platoon4")["make"]) == ["Tesla Model3", "BMW X5", "Audi A6", "Mercedes AClass"]
    with pytest.raises(DataError, match="no reference followers"):
        ref.of("openacc:nope:w00")
    bad = tmp_path / "openacc"
    shutil.copytree(OPENACC_CATALOGUE, bad)
    (bad / openacc.FOLLOWERS_CSV).write_text("run,position\n")
    with pytest.raises(DataError, match="does not match the digest"):
        openacc.load_reference(bad, cat)
    (bad / openacc.REFERENCE_NPZ).unlink()
    with pytest.raises(DataError, match=r"missing reference\.npz"):
        openacc.load_reference(bad, cat)


@pytest.mark.slow
def test_the_initial_condition_is_feasible_on_every_event(cat) -> None:
    from akhcfs_sumo.config import build_config
    from akhcfs_sumo.controllers.registry import make_controller
    from akhcfs_sumo.sim.backend import make_backend
    from akhcfs_sumo.sim.cosim import road_length
    from akhcfs_sumo.sim.run import check_fits, run_event

    cfg = build_config("cacc")
    road = road_length()
    for e in cat:
        check_fits(e, 5, cfg, road)  # fits the 3000 m road even with five followers
        for scenario in ("HHHH", "AAAA"):
            r = run_event(e, scenario, make_controller("cacc", cfg), cfg, backend=make_backend("model", cfg))
            assert not r.collision and r.trace.gaps.min() > 1.9, (e.event_id, scenario)


def test_missing_or_bad_source_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(DataError, match="OpenACC dev source is missing") as exc:
        openacc.build_openacc_catalogue(tmp_path, None)
    assert "\n" not in str(exc.value)
    src = tmp_path / "data" / openacc.OPENACC_DIR
    src.mkdir(parents=True)
    pd.DataFrame({c: ["x"] for c in openacc.MANIFEST_COLUMNS if c != "path"}).to_csv(src / "manifest.csv", index=False)
    with pytest.raises(DataError, match="missing column"):
        openacc.build_openacc_catalogue(tmp_path, None)
    assert openacc.iso_date("4/7/2019") == "2019-07-04"
    with pytest.raises(DataError, match="day/month/year"):
        openacc.iso_date("2019-07-04")


@needs_source
def test_make_data_rebuilds_the_openacc_catalogue_byte_for_byte(tmp_path: Path, capsys) -> None:
    from akhcfs_sumo.cli import main

    assert main(["data", "build", "--catalogue", "openacc", "--out", str(tmp_path / "a")]) == 0  # what make data runs
    assert "openacc catalogue: 159 events" in capsys.readouterr().out
    openacc.build_openacc_catalogue(DEFAULT_SHARED, tmp_path / "b")
    for name in FILES:
        data = (tmp_path / "a" / name).read_bytes()
        assert data == (tmp_path / "b" / name).read_bytes() == (OPENACC_CATALOGUE / name).read_bytes(), name
    man = json.loads((tmp_path / "a" / "MANIFEST.json").read_text())
    assert {i["path"] for i in man["inputs"]} >= {"data/openacc_astazero/manifest.csv",
                                                  "data/openacc_astazero/SOURCE.md"}


def test_data_openacc_by_name(tmp_path: Path, capsys) -> None:
    from akhcfs_sumo.cli import CATALOGUE_NAMES, main
    from akhcfs_sumo.cli.common import data_label
    from akhcfs_sumo.data.build import load_data

    assert set(CATALOGUE_NAMES) == set(CATALOGUES)
    assert data_label("openacc") == data_label(str(OPENACC_CATALOGUE)) == "data/openacc"
    assert main(["data", "events", "--data", "openacc", "--split", "test"]) == 0
    assert capsys.readouterr().out.count("openacc:") == 39
    assert len(load_data("openacc").subset("train")) == 120
    out = tmp_path / "exp"
    assert main(["experiment", "--data", "openacc", "--events", "1", "--controller", "cacc", "--scenario", "HAAA",
                 "--out", str(out), "--no-progress"]) == 0
    res = pd.read_csv(out / "results.csv")
    assert len(res) == 4 and set(res["event_id"]) == {"openacc:040719_platoon10:w00"}
    scope = json.loads((out / "scope.json").read_text())
    assert "data/openacc" in json.dumps(scope)
