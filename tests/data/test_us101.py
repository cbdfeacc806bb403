"""The US-101 catalogue: the split by leader, the shipped folder, and its rebuild from the raw slice."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.data.split import make_group_split, n_test_events
from akhcfs_sumo.paths import CATALOGUES, DEFAULT_SHARED, US101_CATALOGUE

RAW = DEFAULT_SHARED / "data" / "ngsim" / "us101_0750am_slice" / "trajectories-0750am-0805am_first2min.txt.gz"


def test_group_split_keeps_groups_together_and_the_paper_share() -> None:
    groups = {f"e{i}": f"g{i // 3}" for i in range(60)}  # 20 groups of 3 events
    sp = make_group_split(groups, seed=1)
    assert sum(v == "test" for v in sp.values()) == n_test_events(60) == 18
    for g in set(groups.values()):
        assert len({sp[e] for e, gg in groups.items() if gg == g}) == 1
    assert make_group_split(groups, seed=1) == sp
    assert make_group_split(groups, seed=2) != sp


def test_group_split_never_exceeds_the_test_share() -> None:
    groups = {f"e{i}": ("big" if i < 10 else f"g{i}") for i in range(20)}  # one group of 10, ten of 1
    for seed in range(20):
        sp = make_group_split(groups, seed)
        assert sum(v == "test" for v in sp.values()) <= n_test_events(20)
        assert len({sp[f"e{i}"] for i in range(10)}) == 1


def test_shipped_us101_catalogue() -> None:
    cat = load_catalogue(CATALOGUES["us101"])
    man = cat.manifest
    assert len(cat) == man["n_events"] >= 40
    assert all(e.source == "us101" and e.duration >= 20.0 - 1e-9 for e in cat)
    assert all(int(e.meta["lane"]) in (1, 2, 3, 4) for e in cat)
    assert man["build"]["reconstruction"]["method"] == "emd-butterworth"
    # no test event replays a leader whose trajectory is also in train
    by_leader: dict[int, set[str]] = {}
    for e in cat:
        by_leader.setdefault(int(e.meta["leader_id"]), set()).add(cat.split_of[e.event_id])
    assert all(len(s) == 1 for s in by_leader.values())
    n_test = sum(v == "test" for v in cat.split_of.values())
    assert 0 < n_test <= n_test_events(len(cat))
    # reconstructed: physically consistent speeds and accelerations (x integrates v)
    for e in cat:
        assert np.all(e.v >= 0)
        x_int = np.concatenate([[0.0], np.cumsum(0.5 * e.dt * (e.v[1:] + e.v[:-1]))])
        assert np.max(np.abs(e.x - x_int)) < 0.5
        assert np.max(np.abs(e.a)) < 6.0
    assert man["inputs"][0]["path"].endswith(RAW.name)


REBUILD_TOLERANCE = 1e-9
"""largest difference [m, m/s, m/s^2] a rebuild of the US-101 catalogue may show against the shipped one: the EMD
reconstruction's last bits depend on the machine and its numerical libraries (a rebuild here, numpy 2.4 on an AMD
EPYC, differs from the shipped files by up to 6e-12 in 4 of 56 events, with the same split), so the rebuild is
held to the same events, split and fields, and to the values within this bound"""


def _numbers_close(a: object, b: object, path: str = "") -> None:
    """Two JSON values equal, numbers within :data:`REBUILD_TOLERANCE` (relative above 1)."""
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _numbers_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _numbers_close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert abs(float(a) - float(b)) <= REBUILD_TOLERANCE * max(1.0, abs(float(b))), (path, a, b)  # type: ignore[arg-type]
    else:
        assert a == b, (path, a, b)


@pytest.mark.slow
@pytest.mark.skipif(not RAW.is_file(), reason="the raw US-101 slice (dev source in ../shared) is not present")
def test_make_data_rebuilds_the_shipped_us101_catalogue(tmp_path: Path) -> None:
    """The same events, split and fields, every value within :data:`REBUILD_TOLERANCE` (bytes where it can)."""
    from akhcfs_sumo.data.us101 import build_us101_catalogue

    build_us101_catalogue(DEFAULT_SHARED, tmp_path / "us101")
    new, shipped = tmp_path / "us101", US101_CATALOGUE
    assert (new / "split.csv").read_bytes() == (shipped / "split.csv").read_bytes()
    a, b = pd.read_csv(new / "events.csv"), pd.read_csv(shipped / "events.csv")
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    for col in a.columns:
        if pd.api.types.is_float_dtype(b[col]):
            assert np.allclose(a[col], b[col], rtol=REBUILD_TOLERANCE, atol=REBUILD_TOLERANCE, equal_nan=True), col
        else:
            assert a[col].tolist() == b[col].tolist(), col
    with np.load(new / "leader.npz") as la, np.load(shipped / "leader.npz") as lb:
        assert la.files == lb.files
        for k in la.files:
            assert la[k].shape == lb[k].shape and la[k].dtype == lb[k].dtype, k
            assert np.allclose(la[k], lb[k], rtol=0.0, atol=REBUILD_TOLERANCE), k
    ma, mb = (json.loads((d / "MANIFEST.json").read_text()) for d in (new, shipped))
    same_bytes = all((new / n).read_bytes() == (shipped / n).read_bytes() for n in ("events.csv", "leader.npz"))
    assert (ma["data_version"] == mb["data_version"]) == same_bytes  # the version is the digest of the values
    ma.pop("data_version"), mb.pop("data_version")
    _numbers_close(ma, mb)


def test_data_us101_by_name_and_reconstruct_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from akhcfs_sumo.cli import RECONSTRUCT_METHODS, DataPath, main
    from akhcfs_sumo.cli.common import data_label
    from akhcfs_sumo.data.build import load_data
    from akhcfs_sumo.data.reconstruction import METHODS
    from test_cli import ngsim_frame

    assert set(RECONSTRUCT_METHODS) == {*METHODS, "none"}
    assert load_data("us101").data_version == load_catalogue(US101_CATALOGUE).data_version
    assert data_label("us101") == "data/us101" and data_label(str(US101_CATALOGUE)) == "data/us101"
    assert data_label(None) == data_label("i80") == "data/catalogue"
    assert main(["data", "events", "--data", "us101", "--split", "test"]) == 0
    out = capsys.readouterr().out
    assert out.count("us101:0750am:") == sum(v == "test" for v in load_catalogue(US101_CATALOGUE).split_of.values())
    raw = tmp_path / "raw.txt"
    ngsim_frame(seconds=45.0).to_csv(raw, index=False)
    for method in RECONSTRUCT_METHODS:
        csv = tmp_path / f"{method}.csv"
        assert main(["data", "events", "--data", str(raw), "--reconstruct", method, "--csv", str(csv)]) == 0
        assert len(pd.read_csv(csv)) == 1
    for method in METHODS:  # what --reconstruct hands to load_data: the method is applied and recorded
        (ev,) = load_data(DataPath(str(raw), reconstruct=method))
        assert ev.meta["smoothed"]["method"].startswith(method)
        assert data_label(DataPath(str(raw), reconstruct=method)) == f"{raw} --reconstruct {method}"
    (ev,) = load_data(str(raw))
    assert "smoothed" not in ev.meta
