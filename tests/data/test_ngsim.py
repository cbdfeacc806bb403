"""The original-NGSIM reader, the event extractor and the smoothing, on small NGSIM-format test files."""

from __future__ import annotations

import gzip
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io

from akhcfs_sumo.data.extract import extract_events, read_ngsim_events
from akhcfs_sumo.data.ngsim import FT, NGSIM_COLUMNS, read_ngsim_table
from akhcfs_sumo.data.smoothing import smooth_trajectory
from akhcfs_sumo.errors import DataError

DT = 0.1


def vehicle(vid: int, frames: np.ndarray, y0_m: float, v_mps: np.ndarray | float, lane, preceding,
            length_m: float = 4.5, v_class: int = 2) -> pd.DataFrame:
    """Rows of one vehicle in NGSIM units (feet), positions integrated from the speed."""
    frames = np.asarray(frames, dtype=np.int64)
    n = frames.size
    v = np.broadcast_to(np.asarray(v_mps, dtype=float), (n,)).copy()
    y = y0_m + np.concatenate([[0.0], np.cumsum(0.5 * DT * (v[1:] + v[:-1]))])
    acc = np.gradient(v, DT)
    df = pd.DataFrame(0.0, index=range(n), columns=list(NGSIM_COLUMNS))
    df["Vehicle_ID"] = vid
    df["Frame_ID"] = frames
    df["Total_Frames"] = n
    df["Global_Time"] = 1113433135300 + frames * 100
    df["Local_X"] = 6.0 + 12.0 * (np.broadcast_to(lane, (n,)) - 1)
    df["Local_Y"] = y / FT
    df["v_Length"] = length_m / FT
    df["v_Width"] = 6.0
    df["v_Class"] = v_class
    df["v_Vel"] = v / FT
    df["v_Acc"] = acc / FT
    df["Lane_ID"] = np.broadcast_to(lane, (n,))
    df["Preceding"] = np.broadcast_to(preceding, (n,))
    return df


def speed(n: int, base: float = 12.0) -> np.ndarray:
    t = np.arange(n) * DT
    return base + 2.0 * np.sin(2 * np.pi * t / 25.0)


def pair(n: int = 300, lane: int = 2, f0: int = 100) -> pd.DataFrame:
    """Leader 1 and follower 2 in one lane for ``n`` frames; a third vehicle 3 far ahead in lane 3."""
    fr = np.arange(f0, f0 + n)
    lead = vehicle(1, fr, 60.0, speed(n), lane, 0)
    foll = vehicle(2, fr, 30.0, speed(n) - 0.3, lane, 1)
    other = vehicle(3, fr, 200.0, 14.0, 3, 0)
    return pd.concat([lead, foll, other], ignore_index=True)


def write(df: pd.DataFrame, path: Path, *, header: bool = True, sep: str = ",") -> Path:
    if path.suffix == ".gz":
        with gzip.open(path, "wt") as f:
            df.to_csv(f, index=False, header=header, sep=sep)
    else:
        df.to_csv(path, index=False, header=header, sep=sep)
    return path


def events_of(df: pd.DataFrame, tmp_path: Path, name: str = "traj.csv", **kw):
    return read_ngsim_events(write(df, tmp_path / name), **kw)


# ---------------------------------------------------------------- reading and units


def test_feet_to_metres_conversion_is_exact(tmp_path):
    df = pair()
    (ev,) = events_of(df, tmp_path)
    lead = df[df.Vehicle_ID == 1]
    foll = df[df.Vehicle_ID == 2]
    y_m = lead.Local_Y.to_numpy() * FT
    assert ev.event_id == "ngsim:traj:f2_l1_0"
    assert ev.source == "ngsim" and ev.dt == pytest.approx(0.1)
    assert np.array_equal(ev.x, y_m - y_m[0])
    assert np.array_equal(ev.v, lead.v_Vel.to_numpy() * FT)
    assert np.array_equal(ev.a, lead.v_Acc.to_numpy() * FT)
    assert ev.x[0] == 0.0 and np.all(np.diff(ev.x) >= 0)
    gap = (lead.Local_Y.iloc[0] - foll.Local_Y.iloc[0] - lead.v_Length.iloc[0]) * FT
    assert ev.follower_gap0 == pytest.approx(gap, abs=1e-9)
    assert ev.follower_gap0 == pytest.approx(30.0 - 4.5, abs=1e-9)
    assert ev.follower_gap.shape == ev.v.shape and ev.follower_gap[0] == ev.follower_gap0
    assert ev.follower_v0 == pytest.approx(foll.v_Vel.iloc[0] * FT)
    assert ev.meta["lane"] == 2 and ev.meta["leader_id"] == 1 and ev.meta["follower_id"] == 2
    assert ev.meta["start_frame"] == 100 and ev.meta["end_frame"] == 399
    assert ev.meta["leader_length_m"] == pytest.approx(4.5)
    assert ev.meta["global_time_ms"] == 1113433135300 + 100 * 100
    assert ev.duration == pytest.approx(29.9)


def test_header_less_whitespace_gz_and_lowercase_headers_agree(tmp_path):
    df = pair()
    ref = events_of(df, tmp_path)
    txt = read_ngsim_events(write(df, tmp_path / "t.txt", header=False, sep=" "))
    gz = read_ngsim_events(write(df, tmp_path / "t2.txt.gz", header=False, sep=" "))
    low = events_of(df.rename(columns={"v_Length": "v_length", "Local_Y": "local_y", "v_Vel": "V_VEL"}), tmp_path,
                    "low.csv")
    for other in (txt, gz, low):
        assert len(other) == 1
        assert np.array_equal(other[0].v, ref[0].v)
        assert np.allclose(other[0].x, ref[0].x, atol=1e-9)
    assert txt[0].event_id == "ngsim:t:f2_l1_0" and gz[0].event_id == "ngsim:t2:f2_l1_0"


def test_metric_file_with_units_m(tmp_path):
    df = pair()
    (ev_m,) = events_of(metric_copy(df), tmp_path, "m.csv", units="m")
    (ev_ft,) = events_of(df, tmp_path)
    assert np.allclose(ev_m.v, ev_ft.v) and np.allclose(ev_m.x, ev_ft.x)


def test_mat_in_ngsim_order_without_lengths_uses_default_length(tmp_path):
    df = pair()
    df["v_Length"] = 0.0
    df["Global_Time"] = 0.0
    path = tmp_path / "coif.mat"
    scipy.io.savemat(path, {"data": df.to_numpy(dtype=float), "note": "test"})
    (ev,) = read_ngsim_events(path, default_length=5.0)
    assert ev.meta["length_imputed"] is True and ev.meta["leader_length_m"] == 5.0
    assert ev.follower_gap0 == pytest.approx(30.0 - 5.0, abs=1e-9)
    assert "global_time_ms" not in ev.meta


def test_location_column_must_be_chosen(tmp_path):
    a, b = pair(), pair()
    a["Location"], b["Location"] = "us-101", "i-80"
    b["Vehicle_ID"] += 10
    b["Preceding"] = np.where(b.Preceding > 0, b.Preceding + 10, 0)
    path = write(pd.concat([a, b]), tmp_path / "mixed.csv")
    with pytest.raises(DataError, match="several locations"):
        read_ngsim_events(path)
    (ev,) = read_ngsim_events(path, location="US-101")
    assert ev.meta["leader_id"] == 1


# ---------------------------------------------------------------- extraction rules


def test_lane_change_of_follower_ends_the_event(tmp_path):
    n = 600
    fr = np.arange(n)
    lead = vehicle(1, fr, 60.0, speed(n), 2, 0)
    other = vehicle(3, fr, 90.0, speed(n), 3, 0)
    lanes = np.where(fr < 300, 2, 3)
    pre = np.where(fr < 300, 1, 3)
    foll = vehicle(2, fr, 30.0, speed(n), lanes, pre)
    df = pd.concat([lead, foll, other], ignore_index=True)
    evs = events_of(df, tmp_path)
    by_id = {e.event_id: e for e in evs}
    assert set(by_id) == {"ngsim:traj:f2_l1_0", "ngsim:traj:f2_l3_0"}
    assert by_id["ngsim:traj:f2_l1_0"].meta["end_frame"] == 299
    assert by_id["ngsim:traj:f2_l1_0"].meta["lane"] == 2
    assert by_id["ngsim:traj:f2_l3_0"].meta["start_frame"] == 300
    assert by_id["ngsim:traj:f2_l3_0"].meta["lane"] == 3
    # stricter reading: a vehicle that ever changes lane contributes nothing
    assert events_of(df, tmp_path, drop_lane_changers=True) == []


def test_rows_with_leader_in_another_lane_are_excluded(tmp_path):
    n = 600
    fr = np.arange(n)
    lead = vehicle(1, fr, 60.0, speed(n), np.where(fr < 350, 2, 3), 0)  # leader changes lane at frame 350
    foll = vehicle(2, fr, 30.0, speed(n), 2, 1)  # Preceding still says 1 (inconsistent file)
    (ev,) = events_of(pd.concat([lead, foll], ignore_index=True), tmp_path)
    assert ev.meta["start_frame"] == 0 and ev.meta["end_frame"] == 349


def test_leader_change_splits_and_short_parts_are_dropped(tmp_path):
    n = 600
    fr = np.arange(n)
    lead1 = vehicle(1, fr, 80.0, speed(n), 2, 0)
    cut_in = vehicle(3, fr[250:], 60.0, speed(n - 250), 2, 1)
    foll = vehicle(2, fr, 30.0, speed(n), 2, np.where(fr < 250, 1, 3))
    evs = events_of(pd.concat([lead1, cut_in, foll], ignore_index=True), tmp_path)
    ids = sorted(e.event_id for e in evs if e.meta["follower_id"] == 2)
    assert ids == ["ngsim:traj:f2_l1_0", "ngsim:traj:f2_l3_0"]
    for e in evs:
        assert len({e.meta["leader_id"]}) == 1
    # cut-in at 15 s: the first part (< 20 s) is dropped
    foll2 = vehicle(2, fr, 30.0, speed(n), 2, np.where(fr < 150, 1, 3))
    cut2 = vehicle(3, fr[150:], 60.0, speed(n - 150), 2, 1)
    evs2 = events_of(pd.concat([lead1, cut2, foll2], ignore_index=True), tmp_path, "b.csv")
    assert sorted(e.event_id for e in evs2 if e.meta["follower_id"] == 2) == ["ngsim:b:f2_l3_0"]


@pytest.mark.parametrize("who", [1, 2])
def test_frame_gap_of_either_vehicle_splits(tmp_path, who):
    df = pair(n=600, f0=0)
    df = df[~((df.Vehicle_ID == who) & df.Frame_ID.between(250, 252))]
    evs = [e for e in events_of(df, tmp_path) if e.meta["follower_id"] == 2]
    assert [(e.meta["start_frame"], e.meta["end_frame"]) for e in evs] == [(0, 249), (253, 599)]
    assert [e.event_id for e in evs] == ["ngsim:traj:f2_l1_0", "ngsim:traj:f2_l1_1"]


def test_minimum_duration(tmp_path):
    assert events_of(pair(n=200), tmp_path, "a.csv") == []  # 19.9 s
    (ev,) = events_of(pair(n=201), tmp_path, "b.csv")  # exactly 20 s
    assert ev.duration == pytest.approx(20.0)
    assert len(events_of(pair(n=150), tmp_path, "c.csv", min_duration=10.0)) == 1


def test_lane_selection(tmp_path):
    df = pair(lane=5)
    assert events_of(df, tmp_path) == []
    (ev,) = events_of(df, tmp_path, lanes=None)
    assert ev.meta["lane"] == 5


def test_unsorted_file_needs_sort_frames(tmp_path):
    df = pair().sample(frac=1.0, random_state=0)
    path = write(df, tmp_path / "shuffled.csv")
    with pytest.raises(DataError, match="non-monotone Frame_ID"):
        read_ngsim_table(path)
    (ev,) = read_ngsim_events(path, sort_frames=True)
    (ref,) = events_of(pair(), tmp_path)
    assert np.array_equal(ev.v, ref.v)


# ---------------------------------------------------------------- bad input


def test_missing_column(tmp_path):
    path = write(pair().drop(columns=["v_Vel", "Preceding"]), tmp_path / "x.csv")
    with pytest.raises(DataError, match=r"x\.csv: missing NGSIM column\(s\) v_Vel, Preceding"):
        read_ngsim_table(path)


def test_nan_speed(tmp_path):
    df = pair()
    df.loc[5, "v_Vel"] = np.nan
    with pytest.raises(DataError, match=r"v_Vel has 1 NaN.*vehicle 1 frame 105"):
        read_ngsim_table(write(df, tmp_path / "x.csv"))


def test_inf_and_non_numeric(tmp_path):
    df = pair().astype({"Local_Y": object})
    df.loc[7, "Local_Y"] = "abc"
    with pytest.raises(DataError, match="Local_Y has 1 NaN, infinite or non-numeric"):
        read_ngsim_table(write(df, tmp_path / "x.csv"))
    df = pair()
    df.loc[7, "v_Acc"] = np.inf
    with pytest.raises(DataError, match="v_Acc"):
        read_ngsim_table(write(df, tmp_path / "y.csv"))


def test_non_monotone_frames(tmp_path):
    df = pair()
    i, j = df.index[(df.Vehicle_ID == 1)][[10, 11]]
    df.loc[[i, j], "Frame_ID"] = df.loc[[j, i], "Frame_ID"].to_numpy()
    with pytest.raises(DataError, match="non-monotone Frame_ID for vehicle 1"):
        read_ngsim_table(write(df, tmp_path / "x.csv"))


def test_duplicate_frames(tmp_path):
    df = pair()
    df = pd.concat([df, df.iloc[[20]]]).sort_values(["Vehicle_ID", "Frame_ID"], kind="stable")
    with pytest.raises(DataError, match="duplicate Frame_ID 120 for vehicle 1"):
        read_ngsim_table(write(df, tmp_path / "x.csv"))


def metric_copy(df: pd.DataFrame, cols=("Local_Y", "v_Length", "v_Vel", "v_Acc", "Local_X", "v_Width")):
    out = df.copy()
    for c in cols:
        out[c] = out[c] * FT
    return out


@pytest.mark.parametrize("blank,msg", [
    ((), "median vehicle length is 1.37 m.*metres passed as feet"),
    (("v_Length",), "median vehicle width.*metres passed as feet"),
    (("v_Length", "v_Width"), "lanes are 1.11 m apart.*metres passed as feet"),
    (("v_Length", "v_Width", "Local_X"), "95th-percentile speed.*metres passed as feet"),
])
def test_metres_passed_as_feet(tmp_path, blank, msg):
    metric = metric_copy(pair())
    for c in blank:
        metric[c] = 0.0  # the column is not filled: the next check catches it
    path = write(metric, tmp_path / "x.csv")
    with pytest.raises(DataError, match=msg):
        read_ngsim_table(path)
    read_ngsim_table(path, units="m")  # read as what it is: fine
    read_ngsim_table(path, check_units=False)  # the checks can be switched off


@pytest.mark.parametrize("blank,msg", [
    ((), "median vehicle length is 14.8 m.*feet passed as metres"),
    (("v_Length",), "median vehicle width.*feet passed as metres"),
    (("v_Length", "v_Width"), "lanes are 12.00 m apart.*feet passed as metres"),
])
def test_feet_passed_as_metres(tmp_path, blank, msg):
    df = pair()
    for c in blank:
        df[c] = 0.0
    with pytest.raises(DataError, match=msg):
        read_ngsim_table(write(df, tmp_path / "x.csv"), units="m")


def test_feet_passed_as_metres_by_speed(tmp_path):
    df = pair()
    df[["v_Length", "v_Width", "Local_X"]] = 0.0
    df["v_Vel"] *= 2.0
    df["Local_Y"] *= 2.0
    with pytest.raises(DataError, match=r"95th-percentile speed.*feet passed as metres"):
        read_ngsim_table(write(df, tmp_path / "y.csv"), units="m")


def test_position_and_speed_in_different_units(tmp_path):
    df = pair()
    df["Local_Y"] = df["Local_Y"] * FT  # metres, speeds still ft/s
    with pytest.raises(DataError, match="different units"):
        read_ngsim_table(write(df, tmp_path / "x.csv"))


@pytest.mark.parametrize("content,msg", [
    ("", "empty"),
    ("1 2 3\n4 5 6\n", "3 columns and no header"),
    ("Vehicle_ID,Frame_ID\n1,2\n", "missing NGSIM column"),
    ('a,b\n"1,2\n', "cannot parse|missing"),
])
def test_garbage_files(tmp_path, content, msg):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(DataError, match=msg):
        read_ngsim_table(path)


def test_missing_file_and_bad_mat(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        read_ngsim_table(tmp_path / "nope.txt")
    bad = tmp_path / "bad.mat"
    bad.write_bytes(b"not a mat file at all")
    with pytest.raises(DataError, match=r"bad\.mat"):
        read_ngsim_table(bad)
    wrong = tmp_path / "wrong.mat"
    scipy.io.savemat(wrong, {"data": np.zeros((5, 4))})
    with pytest.raises(DataError, match="N x 18"):
        read_ngsim_table(wrong)


# ---------------------------------------------------------------- reconstruction


def test_smoothing_reduces_noise_without_bias():
    rng = np.random.default_rng(42)
    t = np.arange(0, 60, DT)
    v_true = 12.0 + 3.0 * np.sin(2 * np.pi * t / 20.0)
    y_true = 12.0 * t - 3.0 * 20.0 / (2 * np.pi) * (np.cos(2 * np.pi * t / 20.0) - 1.0)
    y_noisy = y_true + rng.normal(0.0, 0.3, t.size)
    x, v, a = smooth_trajectory(y_noisy)
    core = slice(20, -20)
    err_x = (x - y_true)[core]
    assert np.sqrt(np.mean(err_x ** 2)) < 0.5 * 0.3
    assert abs(np.mean(err_x)) < 0.05
    v_raw = np.gradient(y_noisy, DT)
    err_v = (v - v_true)[core]
    assert np.sqrt(np.mean(err_v ** 2)) < 0.1 * np.sqrt(np.mean((v_raw - v_true)[core] ** 2))
    assert np.sqrt(np.mean(err_v ** 2)) < 0.3
    assert abs(np.mean(err_v)) < 0.03
    a_true = 3.0 * 2 * np.pi / 20.0 * np.cos(2 * np.pi * t / 20.0)
    assert np.sqrt(np.mean((a - a_true)[core] ** 2)) < 0.5
    assert np.all(np.diff(x) >= 0) and np.all(v >= 0)
    # zero phase: no time lag between smoothed and true speed
    lags = range(-10, 11)
    best = min(lags, key=lambda k: np.mean((np.roll(v, k) - v_true)[core] ** 2))
    assert best == 0


def test_extract_with_smoothing_on_noisy_file(tmp_path):
    df = pair(n=400)
    rng = np.random.default_rng(1)
    df["Local_Y"] = df["Local_Y"] + rng.normal(0, 0.3 / FT, len(df))
    (raw,) = events_of(df, tmp_path, "raw.csv")
    (smooth,) = events_of(df, tmp_path, "smooth.csv", smooth=True)
    truth = speed(400)
    assert smooth.meta["smoothed"]["method"] == "butterworth-filtfilt"
    # smoothed speed comes from the positions and is close to the truth; accelerations are physical
    assert np.sqrt(np.mean((smooth.v - truth)[20:-20] ** 2)) < 0.3
    assert np.max(np.abs(smooth.a[20:-20])) < 2.0
    assert np.all(np.diff(smooth.x) >= 0) and smooth.x[0] == 0
    assert raw.meta.get("smoothed") is None


def test_smoothing_parameter_checks():
    with pytest.raises(DataError, match="cut-off"):
        smooth_trajectory(np.arange(100.0), cutoff_hz=6.0)
    _, v, _ = smooth_trajectory(np.array([0.0, 1.0, 2.0]))  # too short to filter: differentiated only
    assert np.allclose(v, 10.0)


def test_extract_events_from_table_directly(tmp_path):
    table = read_ngsim_table(write(pair(), tmp_path / "x.csv"))
    assert list(table.columns[:9]) == ["vehicle", "frame", "y", "v", "a", "lane", "preceding", "length", "v_class"]
    (ev,) = extract_events(table, source="mine", stem="s")
    assert ev.event_id == "mine:s:f2_l1_0" and ev.source == "mine"
    with pytest.raises(DataError, match="min_duration"):
        extract_events(table, min_duration=-1)
