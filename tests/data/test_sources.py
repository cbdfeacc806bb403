"""The dev-source readers: on small synthetic files in each format, and on the real files where ../shared exists."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io

from akhcfs_sumo.data import sources
from akhcfs_sumo.data.ngsim import FT
from akhcfs_sumo.errors import DataError
from akhcfs_sumo.paths import DEFAULT_SHARED

NGSIM_ROOT = DEFAULT_SHARED / "data" / "ngsim"
needs_shared = pytest.mark.skipif(not (NGSIM_ROOT / sources.EMD_DIR).is_dir(), reason="dev sources (../shared) absent")

DT = 0.1


def emd_table(frames: np.ndarray, follower: int = 20, leader: int = 10) -> pd.DataFrame:
    n = frames.size
    v_l = 10.0 + np.sin(np.arange(n) * DT / 3.0)
    y_l = 50.0 + np.concatenate([[0.0], np.cumsum(v_l[:-1] * DT)])
    return pd.DataFrame({
        "pair_id": f"{follower}-{leader}", "time": np.arange(n) * DT, "duration": n * DT, "vehicle_id": follower,
        "frame_id": frames.astype(float), "local_x": 5.0, "local_y": y_l - 25.0, "v_length": 4.4, "v_width": 1.9,
        "v_class": 2, "v_vel": v_l - 0.2, "v_acc": 0.1, "lane_id": 2, "preceding": leader, "space_headway": 25.0,
        "time_headway": 2.5, "preceding_local_y": y_l, "preceding_length": 4.8, "preceding_width": 1.9,
        "preceding_class": 2, "preceding_vel": v_l, "preceding_acc": np.gradient(v_l, DT),
    })


def test_emd_splits_at_frame_jumps(tmp_path):
    frames = np.concatenate([np.arange(1000, 1300), np.arange(1361, 1600), np.arange(1602, 1700)])
    df = emd_table(frames)
    path = tmp_path / "df.csv.gz"
    df.sample(frac=1.0, random_state=3).to_csv(path, index=False)  # row order must not matter
    evs = sources.read_emd(path)
    assert [e.event_id for e in evs] == ["emd:20-10:0", "emd:20-10:1"]  # the 9.7 s last piece is dropped
    a, b = evs
    assert (a.meta["start_frame"], a.meta["end_frame"]) == (1000, 1299)
    assert (b.meta["start_frame"], b.meta["end_frame"]) == (1361, 1599)
    assert a.follower_gap0 == pytest.approx(25.0 - 4.8)
    assert np.allclose(a.follower_gap, 25.0 - 4.8) and a.follower_gap.shape == a.v.shape
    assert a.follower_v0 == pytest.approx(df.v_vel.iloc[0])
    assert np.array_equal(a.v, df.preceding_vel.to_numpy()[:300])
    assert a.x[0] == 0 and a.meta["clock"] == sources.I80_CLOCK and a.meta["t_start_s"] == pytest.approx(100.0)
    assert len(sources.read_emd(path, min_duration=5.0)) == 3


def test_emd_bad_input(tmp_path):
    path = tmp_path / "df.csv"
    emd_table(np.arange(300)).drop(columns=["preceding_vel"]).to_csv(path, index=False)
    with pytest.raises(DataError, match=r"missing column.*preceding_vel"):
        sources.read_emd(path)
    df = emd_table(np.arange(300))
    df.loc[3, "preceding_vel"] = np.nan
    df.to_csv(path, index=False)
    with pytest.raises(DataError, match="preceding_vel has NaN"):
        sources.read_emd(path)
    with pytest.raises(DataError, match="no such file"):
        sources.read_emd(tmp_path / "nope.csv")


def teryzh_csv(n: int, t0: float = 100.0, base: float = 30.0) -> pd.DataFrame:
    t = t0 + np.arange(n) * DT
    v_l = base + 3.0 * np.sin(np.arange(n) * DT / 4.0)
    x_l = 500.0 + np.concatenate([[0.0], np.cumsum(v_l[:-1] * DT)])
    x_f = x_l - 80.0
    return pd.DataFrame({"t": t, "x_follower": x_f, "v_follower": v_l - 1.0, "a_follower": 0.0,
                         "x_leader": x_l, "v_leader": v_l, "a_leader": np.gradient(v_l, DT),
                         "leader_length": 15.0, "spacing": x_l - x_f - 15.0, "dv": -1.0})


def test_teryzh_feet_and_byte_identical_files(tmp_path):
    folder = tmp_path / "teryzh"
    (folder / "train").mkdir(parents=True)
    (folder / "test").mkdir()
    name = "ngsim_final_I80_trajectories-0400pm-0415pm_run_f{}_l{}_{:05d}.csv"
    a = teryzh_csv(400)
    a.to_csv(folder / "train" / name.format(5, 4, 1), index=False)
    a.to_csv(folder / "train" / name.format(5, 4, 7), index=False)  # byte-identical copy, other index
    teryzh_csv(350, base=20.0).to_csv(folder / "test" / name.format(9, 8, 2), index=False)
    pd.DataFrame({"run": ["r"], "follower": [9], "leader": [8], "lane": [3.0], "path": ["x"]}).to_csv(
        folder / "manifest.csv", index=False)
    evs = sources.read_teryzh(folder)
    assert [e.event_id for e in evs] == ["teryzh:f9_l8_00002", "teryzh:f5_l4_00001"]
    e9, e5 = evs
    assert e5.meta["duplicate_files"] == ["train/" + name.format(5, 4, 7)]
    assert np.array_equal(e5.v, a.v_leader.to_numpy() * FT)
    assert e5.x[-1] == pytest.approx((a.x_leader.iloc[-1] - a.x_leader.iloc[0]) * FT)
    assert e5.follower_gap0 == pytest.approx(65.0 * FT)
    assert np.allclose(e5.follower_gap, a.spacing.to_numpy() * FT)
    assert e5.follower_v0 == pytest.approx(a.v_follower.iloc[0] * FT)
    assert e9.meta["lane"] == 3 and e5.meta["lane"] is None  # lane from the manifest where listed
    assert e5.meta["t_start_s"] == pytest.approx(100.0)


def test_teryzh_bad_input(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        sources.read_teryzh(tmp_path / "missing")
    (tmp_path / "train").mkdir()
    with pytest.raises(DataError, match="no train"):
        sources.read_teryzh(tmp_path)
    teryzh_csv(300).drop(columns=["v_leader"]).to_csv(tmp_path / "train" / "x_f1_l2_00001.csv", index=False)
    with pytest.raises(DataError, match=r"missing column.*v_leader"):
        sources.read_teryzh(tmp_path)


def zhu_cell(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    v_l = 10.0 + np.cumsum(rng.normal(0, 0.02, n))
    v_f = v_l - 0.5
    return np.column_stack([np.full(n, 15.0), v_f, v_l - v_f, v_l])


def test_zhu_mat_integrates_leader_speed(tmp_path):
    cells = np.empty((3, 1), dtype=object)
    cells[0, 0], cells[1, 0], cells[2, 0] = zhu_cell(250, 0), zhu_cell(150, 1), zhu_cell(300, 2)
    path = tmp_path / "Velocity_control_testSet.mat"
    scipy.io.savemat(path, {"validationData": cells})
    evs = sources.read_zhu_mat(path)
    assert [e.event_id for e in evs] == ["zhu:vc_test:000", "zhu:vc_test:002"]
    e = evs[0]
    v = cells[0, 0][:, 3]
    assert np.array_equal(e.v, v)
    assert np.allclose(np.diff(e.x), 0.5 * DT * (v[1:] + v[:-1]), rtol=0, atol=1e-12)  # trapezoidal rule
    assert e.follower_gap0 == 15.0 and e.follower_v0 == pytest.approx(v[0] - 0.5)
    assert np.array_equal(e.follower_gap, cells[0, 0][:, 0])
    assert e.meta["lane"] is None and e.meta["index"] == 0


def test_zhu_bad_input(tmp_path):
    cells = np.empty((1, 1), dtype=object)
    bad = zhu_cell(250, 0)
    bad[:, 2] = 0.0  # not v_l - v_f
    cells[0, 0] = bad
    path = tmp_path / "z.mat"
    scipy.io.savemat(path, {"validationData": cells})
    with pytest.raises(DataError, match="not v_leader - v_follower"):
        sources.read_zhu_mat(path)
    scipy.io.savemat(path, {"other": np.zeros(3)})
    with pytest.raises(DataError, match="no variable validationData"):
        sources.read_zhu_mat(path)


def test_transfollower_needs_opt_in(tmp_path):
    arr = np.empty(2, dtype=object)
    arr[0], arr[1] = zhu_cell(250, 0), zhu_cell(260, 1)
    path = tmp_path / "TransFollower_val_NGSIM.npy"
    np.save(path, arr, allow_pickle=True)
    with pytest.raises(DataError, match=r"GPL-3.0.*allow_gpl_pickle=True"):
        sources.read_transfollower(path)
    evs = sources.read_transfollower(path, allow_gpl_pickle=True)
    assert [e.event_id for e in evs] == ["zhu_tf:val_NGSIM:000", "zhu_tf:val_NGSIM:001"]
    assert all(e.source == "zhu_tf" for e in evs)


# ---------------------------------------------------------------- the real dev sources


@needs_shared
def test_real_emd():
    evs = sources.read_emd(NGSIM_ROOT / sources.EMD_FILE)
    assert len(evs) == 143  # 142 pairs, one split by a 61-frame gap into two pieces >= 20 s
    assert len({e.meta["pair_id"] for e in evs}) == 142
    assert len(sources.read_emd(NGSIM_ROOT / sources.EMD_FILE, min_duration=0)) == 145
    assert all(e.duration >= 20 for e in evs)
    vmax = max(float(e.v.max()) for e in evs)
    assert 18.0 < vmax < 22.0  # SI (leader up to 21.06 m/s per SOURCE.md)
    assert {e.meta["lane"] for e in evs} <= {1, 2, 3}
    assert all(np.isfinite(e.follower_gap0) and np.isfinite(e.follower_v0) for e in evs)


@needs_shared
def test_real_teryzh():
    evs = sources.read_teryzh(NGSIM_ROOT / sources.TERYZH_DIR)
    assert len(evs) == 113  # 123 files, 113 distinct contents
    assert sum(len(e.meta.get("duplicate_files", [])) for e in evs) == 10
    assert len({e.event_id for e in evs}) == 113
    assert max(float(e.v.max()) for e in evs) < 17.0  # m/s, not ft/s
    assert all(e.duration >= 30 for e in evs)


@needs_shared
def test_real_zhu_and_transfollower_opt_in():
    evs = sources.read_zhu_mat(NGSIM_ROOT / sources.ZHU_MAT_FILE)
    assert len(evs) == 259
    assert min(float(e.v.min()) for e in evs) > 2.0
    with pytest.raises(DataError, match="allow_gpl_pickle"):
        sources.read_transfollower(NGSIM_ROOT / sources.TRANSFOLLOWER_FILES[0])


@needs_shared
def test_real_coifman():
    path = NGSIM_ROOT / sources.COIFMAN_FILE
    assert len(sources.read_coifman(path, lanes=None)) == 36  # SOURCE.md: 36 pairs >= 20 s, max 30.1 s
    evs = sources.read_coifman(path)
    assert len(evs) == 21 and {e.meta["lane"] for e in evs} <= {1, 2, 3, 4}
    assert all(e.meta["length_imputed"] for e in evs)
    assert max(e.duration for e in evs) == pytest.approx(30.1)
    assert max(float(e.v.max()) for e in evs) < 12.0


def test_paths_are_labels_not_absolute(tmp_path):
    frames = np.arange(300)
    path = tmp_path / "sub" / "df.csv"
    path.parent.mkdir()
    emd_table(frames).to_csv(path, index=False)
    (e,) = sources.read_emd(path)
    assert e.meta["file"] == "sub/df.csv"
    assert not Path(e.meta["file"]).is_absolute()
