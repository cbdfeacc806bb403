"""A picture of a run (``akhcfs plot``), the event list (``akhcfs data events``) and the summaries' aggregate rows.

Every file goes to ``tmp_path``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import io
import math
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from akhcfs_sumo.cli import main
from akhcfs_sumo.config import build_config
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.plot import (
    H_PANEL,
    PANELS,
    TIME_LABEL,
    TRAJECTORY_COLUMNS,
    blend_weights,
    plot_name,
    plot_run,
    read_trajectory,
    run_for_plot,
    trajectory_frame,
)
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sweep.summary import format_table, summary_table

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
FOUR_PANELS = [label for _, label in PANELS]
HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) of a PNG after checking its signature and decoding it completely."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE and data[12:16] == b"IHDR", f"{path} is not a PNG"
    width, height = struct.unpack(">II", data[16:24])
    pixels = imread(path)
    assert pixels.shape[:2] == (height, width)
    return width, height


def first_test_event():
    cat = load_data(None)
    return cat.subset("test")[0]


def short_run(controller: str, scenario: str = "HAAH", steps: int = 30, backend: str = "sumo"):
    cfg = build_config(controller, None, [])
    be = make_backend(backend, cfg)
    try:
        return run_for_plot(first_test_event(), scenario, controller, cfg, backend=be, max_steps=steps)
    finally:
        be.close()


# ---------------------------------------------------------------------------------------------------------------
# akhcfs plot


def test_plot_command_draws_a_short_run_and_the_csv_round_trips(tmp_path, capsys):
    png, csv, again = tmp_path / "run.png", tmp_path / "run.csv", tmp_path / "again.png"
    assert main(["plot", "--scenario", "HAAA", "--controller", "cacc", "--steps", "50", "--out", str(png),
                 "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "50 of" in out and str(png) in out and str(csv) in out
    width, height = png_size(png)
    assert width >= 600 and height >= 600 and png.stat().st_size < 400_000
    df = pd.read_csv(csv)
    assert list(df.columns) == list(TRAJECTORY_COLUMNS)
    assert len(df) == 51 * 5 and df["k"].max() == 50
    assert list(df["vehicle"].drop_duplicates()) == ["head", "f1_H", "f2_A", "f3_A", "f4_A"]
    assert df.loc[df["vehicle"] == "head", "gap"].isna().all()  # the head has no predecessor
    assert df.loc[df["vehicle"] == "f1_H", "u"].isna().all()  # a human takes no command
    assert df.loc[(df["vehicle"] == "f2_A") & (df["k"] < 50), "u"].notna().all()
    assert df["H"].isna().all()  # CACC has no blend weight
    assert np.allclose(df["t"], df["k"] * 0.1)

    assert main(["plot", "--from-csv", str(csv), "--out", str(again)]) == 0
    assert png_size(again) == (width, height)
    back = read_trajectory(csv)
    res = short_run("cacc", "HAAA", steps=50)
    live = trajectory_frame(res)
    for col in ("x", "v", "a", "gap", "jerk", "u"):
        assert np.allclose(back[col], live[col], rtol=1e-5, atol=1e-4, equal_nan=True), col
    assert set(tmp_path.iterdir()) == {png, csv, again}


def test_plot_run_panels_legend_and_the_hybrids_blend_weight(tmp_path):
    cacc = plot_run(short_run("cacc"), tmp_path / "cacc.png")
    assert cacc.panels == FOUR_PANELS and cacc.xlabel == TIME_LABEL
    assert cacc.vehicles == ["head (recorded)", "f1_H", "f2_A", "f3_A", "f4_H"]
    assert all("[" in label for label in cacc.panels)  # every axis says its unit

    hcfs = short_run("hcfs")
    h = blend_weights(hcfs)
    assert h is not None and h.shape == hcfs.trace.x.shape
    assert np.isnan(h[:, [0, 1, 4]]).all()  # head and humans
    av = h[:-1, 2:4]
    assert np.isfinite(av).all() and set(np.unique(av)) <= {0.0, 0.5}  # TD3 alone or the 0.5 blend
    drawn = plot_run(hcfs, tmp_path / "hcfs.png")
    assert drawn.panels == [*FOUR_PANELS, H_PANEL[1]]

    ak = short_run("akhcfs", steps=15)
    h = blend_weights(ak)
    assert h is not None and np.isfinite(h[:-1, 2:4]).all() and ((h[:-1, 2:4] >= 0) & (h[:-1, 2:4] <= 1)).all()
    assert len(ak.extras["decisions"]) == 15 * 2
    assert plot_run(ak, tmp_path / "akhcfs.png").panels[-1] == H_PANEL[1]
    for name in ("cacc", "hcfs", "akhcfs"):
        png_size(tmp_path / f"{name}.png")


def test_a_collision_is_marked_in_the_table_and_the_title(tmp_path):
    res = short_run("cacc", "HAAA", steps=10, backend="model")
    hit = dataclasses.replace(res, collision=True, collision_step=10, collision_follower=3,
                              collision_pair=("f3_A", "f2_A"))
    df = trajectory_frame(hit)
    flagged = df[df["collision"]]
    assert list(zip(flagged["k"], flagged["vehicle"], strict=True)) == [(10, "f3_A")]
    path = tmp_path / "hit.csv"
    df.to_csv(path, index=False)
    assert main(["plot", "--from-csv", str(path), "--out", str(tmp_path / "hit.png")]) == 0
    png_size(tmp_path / "hit.png")


def test_parquet_export_needs_pyarrow(tmp_path, capsys):
    pq = tmp_path / "run.parquet"
    code = main(["plot", "--steps", "5", "--backend", "model", "--out", str(tmp_path / "p.png"), "--csv", str(pq)])
    if HAS_PYARROW:
        assert code == 0 and read_trajectory(pq)["k"].max() == 5
    else:
        err = capsys.readouterr().err
        assert code == 2 and "pyarrow" in err and ".csv" in err and len(err.strip().splitlines()) == 1
        assert not any(tmp_path.iterdir())


def test_plot_bad_inputs_one_line_exit_2_nothing_written(tmp_path, capsys):
    good_csv = tmp_path / "good.csv"
    assert main(["plot", "--steps", "3", "--backend", "model", "--out", str(tmp_path / "g.png"), "--csv",
                 str(good_csv)]) == 0
    (tmp_path / "g.png").unlink()
    capsys.readouterr()
    (tmp_path / "notes.csv").write_text("a,b\n1,2\n")
    (tmp_path / "binary.csv").write_bytes(b"\x00\xff\xfe\x00")
    (tmp_path / "empty.csv").write_text(",".join(TRAJECTORY_COLUMNS) + "\n")
    png = str(tmp_path / "out.png")
    cases = [
        (["--event", "no:such:event", "--out", png], "unknown event id 'no:such:event'.*data events"),
        (["--out", str(tmp_path / "out.jpg")], r"--out .*out\.jpg.*\.png"),
        (["--out", str(tmp_path / "out")], r"\.png"),
        (["--out", png, "--csv", str(tmp_path / "t.txt")], r"\.csv or \.parquet"),
        (["--out", png, "--controller", "nope"], "unknown controller 'nope'"),
        (["--out", png, "--scenario", "HXA"], "invalid scenario 'HXA'"),
        (["--out", png, "--steps", "0"], "--steps 0: must be a positive"),
        (["--out", png, "--backend", "warp"], "unknown backend 'warp'"),
        (["--out", png, "--dpi", "0"], "--dpi 0"),
        (["--out", png, "--data", str(tmp_path / "missing.csv")], "no such file"),
        (["--from-csv", str(tmp_path / "missing.csv"), "--out", png], "missing.csv: no such file"),
        (["--from-csv", str(tmp_path / "notes.csv"), "--out", png], "not a trajectory written by"),
        (["--from-csv", str(tmp_path / "binary.csv"), "--out", png], "unreadable|not a trajectory"),
        (["--from-csv", str(tmp_path / "empty.csv"), "--out", png], "no rows"),
        (["--from-csv", str(tmp_path / "good.txt"), "--out", png], r"\.csv or \.parquet"),
        (["--from-csv", str(good_csv), "--out", png, "--steps", "3", "--event", "x"],
         "--event, --steps do not apply"),
    ]
    before = set(tmp_path.iterdir())
    for argv, pattern in cases:
        code = main(["plot", *argv])
        err = capsys.readouterr().err
        assert code == 2, (argv, err)
        assert len(err.strip().splitlines()) == 1 and err.startswith("akhcfs: error: "), (argv, err)
        assert pd.Series([err]).str.contains(pattern).all(), (argv, pattern, err)
    assert set(tmp_path.iterdir()) == before  # nothing written


# ---------------------------------------------------------------------------------------------------------------
# akhcfs data events


def user_events(path: Path) -> Path:
    """A per-event CSV in SI with two events (20 s and 40 s, no split)."""
    rows = []
    for eid, seconds, speed in (("mine:a", 20.0, 8.0), ("mine:b", 40.0, 12.0)):
        t = np.arange(round(seconds * 10) + 1) * 0.1
        v = speed + np.sin(t / 4.0)
        x = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * 0.1)])
        rows.append(pd.DataFrame({"event_id": eid, "t": t, "x": x, "v": v}))
    pd.concat(rows).to_csv(path, index=False)
    return path


def test_data_events_lists_filters_and_writes_csv(tmp_path, capsys):
    assert main(["data", "events"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["event_id", "source", "split", "duration_s", "n_samples", "travel_m", "v_mean",
                              "v_min", "v_max"]
    assert len(out) == 1 + 475 + 1 and out[-1].startswith("475 of 475 events")

    csv = tmp_path / "test60.csv"
    assert main(["data", "events", "--split", "test", "--min-duration", "60", "--csv", str(csv)]) == 0
    assert str(csv) in capsys.readouterr().out
    df = pd.read_csv(csv)
    assert len(df) > 0 and (df["split"] == "test").all() and (df["duration_s"] >= 60).all()
    assert (df["v_min"] <= df["v_mean"]).all() and (df["v_mean"] <= df["v_max"]).all()
    assert (df["n_samples"] == np.round(df["duration_s"] * 10).astype(int) + 1).all()

    assert main(["data", "events", "--split", "test", "--format", "csv"]) == 0
    test = pd.read_csv(io.StringIO(capsys.readouterr().out))
    assert len(test) == 143 and set(df["event_id"]) <= set(test["event_id"])

    assert main(["data", "events", "--source", "zhu,coifman", "--format", "csv"]) == 0
    by_source = pd.read_csv(io.StringIO(capsys.readouterr().out))
    assert set(by_source["source"]) == {"zhu", "coifman"} and len(by_source) == 226 + 14

    mine = user_events(tmp_path / "mine.csv")
    assert main(["data", "events", "--data", str(mine), "--min-duration", "30"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[1].split()[:3] == ["mine:b", "user", "-"] and out[-1].startswith("1 of 2 events of")


def test_data_events_bad_inputs(tmp_path, capsys):
    mine = user_events(tmp_path / "mine.csv")
    cases = [
        (["--source", "nowhere"], "--source nowhere: no such source; this data has coifman, emd, teryzh, zhu"),
        (["--split", "validation"], "--split validation: unknown split"),
        (["--csv", str(tmp_path / "list.txt")], "--csv .*list.txt: .*extension .csv"),
        (["--min-duration", "nan"], "--min-duration nan"),
        (["--data", str(mine), "--split", "test"], "--split test: .*no train/test split"),
    ]
    for argv, pattern in cases:
        code = main(["data", "events", *argv])
        err = capsys.readouterr().err
        assert code == 2 and len(err.strip().splitlines()) == 1, (argv, err)
        assert pd.Series([err]).str.contains(pattern).all(), (argv, err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine.csv"]


# ---------------------------------------------------------------------------------------------------------------
# summary tables


def results_frame() -> pd.DataFrame:
    """A results table of two scenarios x two events: follower 2 of HA never enters the TTC range."""
    rows = []
    for scenario in ("HA", "AA"):
        for event in ("e1", "e2"):
            for follower, kind in enumerate(scenario, start=1):
                ttc = math.nan if (scenario, follower) == ("HA", 1) else 1.0 + follower
                rows.append({"controller": "cacc", "scenario": scenario, "event_id": event, "seed": 0,
                             "follower": follower, "kind": kind, "collision": event == "e2" and follower == 2,
                             "mean_ttc": ttc, "mean_abs_jerk": 0.5, "mean_speed": 10.0 + follower,
                             "min_gap": 2.0 + follower, "mean_abs_thw_error": 0.2, "episode_reward": -10.0})
    return pd.DataFrame(rows)


def test_summary_has_an_aggregate_row_per_controller_and_dashes_with_a_reason():
    tab = summary_table(results_frame())
    agg = tab[tab["scenario"] == "all (cacc)"]
    assert list(tab["scenario"].iloc[-2:]) == ["all (cacc)"] * 2  # at the end
    a = agg[agg["kind"] == "A"].iloc[0]
    h = agg[agg["kind"] == "H"].iloc[0]
    assert a["runs"] == 4 and a["collisions"] == 2 and a["follower"] == "all"  # HA and AA both have an AV
    assert h["runs"] == 2 and h["collisions"] == 0 and math.isnan(h["mean_ttc"])
    assert a["mean_ttc"] == pytest.approx((3.0 * 2 + 2.0 * 2 + 3.0 * 2) / 6) and a["min_gap"] == 3.0
    text = format_table(tab)
    assert "nan" not in text
    lines = text.splitlines()
    assert any(ln.startswith("| HA | 1 | H | 2 | 0 | - |") for ln in lines)
    assert lines[-2] == "" and lines[-1].startswith("`-` = undefined: mean_ttc: no step with 0 <= TTC <= 2.7 s")
    assert "undefined" not in format_table(tab.dropna())
    assert "undefined" not in format_table(tab, note=False)
    cmp = pd.DataFrame({"controller": ["td3"], "mean_ttc_av": [math.nan], "mean_abs_thw_error_av": [math.nan]})
    note = format_table(cmp).splitlines()[-1]
    assert "mean_ttc_av: no step" in note and "mean_abs_thw_error_av: the vehicles never drove faster" in note


def test_experiment_terminal_summary_ends_with_the_aggregate(tmp_path, capsys):
    assert main(["experiment", "--scenario", "HAAA,AHAA", "--events", "1", "--out", str(tmp_path / "x"),
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "nan" not in out
    rows = [ln for ln in out.splitlines() if ln.startswith("| ")]
    assert [r.split(" | ")[:3] for r in rows[-2:]] == [["| all (cacc)", "all", "A"], ["| all (cacc)", "all", "H"]]
    assert "| all (cacc) | all | A | 2 |" in (tmp_path / "x" / "summary.md").read_text()


# ---------------------------------------------------------------------------------------------------------------
# experiment --plots, plot --fcd


def test_experiment_plots_draw_every_run_and_repeat_the_recorded_run(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "--scenario", "HAAA,AHAA", "--events", "2", "--out", str(out), "--no-progress",
                 "--plots"]) == 0
    std = capsys.readouterr()
    res = pd.read_csv(out / "results.csv")
    runs = res.drop_duplicates(["scenario", "event_id"])
    expected = {plot_name(r.scenario, r.event_id) for r in runs.itertuples()}
    assert len(expected) == 4 and {p.name for p in (out / "plots").iterdir()} == expected
    assert all(":" not in name for name in expected)  # event ids such as emd:101-92:0 become emd_101-92_0
    for name in expected:
        width, height = png_size(out / "plots" / name)
        assert width >= 600 and height >= 600
    assert f"plots: 4 PNGs in {out / 'plots'}/" in std.out and "differs" not in std.err

    # --plots N: the first N runs of the plan
    again = tmp_path / "again"
    assert main(["experiment", "--scenario", "HAAA", "--events", "2", "--out", str(again), "--no-progress",
                 "--plots", "1"]) == 0
    assert "plots: 1 PNGs (the first 1 of 2 runs)" in capsys.readouterr().out
    assert len(list((again / "plots").iterdir())) == 1


def test_plot_tasks_repeat_the_recorded_runs_with_their_options(tmp_path):
    """The runs drawn are the recorded ones (configuration override and seed included): their steps, collision
    and every follower's minimum gap equal results.csv."""
    from akhcfs_sumo.cli.common import event_selection
    from akhcfs_sumo.experiment import ExperimentSpec, plan_experiment, run_experiment
    from akhcfs_sumo.plot import plot_tasks

    cat = load_data(None)
    events = tuple(cat.subset("test")[:2])
    cfg = build_config("cacc", None, ["cacc.kp=0.3"])
    spec = ExperimentSpec("cacc", ("HAAH",), events, 3, tmp_path / "exp", cat.data_version, "data/catalogue",
                          "test", selection=event_selection(2, None))
    plan = plan_experiment(spec, cfg)
    table = run_experiment(spec, cfg, progress=False, plan=plan)
    drawn = plot_tasks(plan.tasks, tmp_path / "exp" / "plots", table=table, progress=False)
    assert [p.matches for p in drawn] == [True, True]
    for p in drawn:
        rows = table[table["event_id"] == p.result.event_id].sort_values("follower")
        gaps = np.nanmin(p.result.trace.gaps, axis=0)
        np.testing.assert_allclose(gaps, rows["min_gap"].to_numpy(dtype=float), rtol=1e-6, atol=1e-6)
        assert p.result.seed == 3 and p.path.is_file()


def test_experiment_plots_bad_count_and_dry_run(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "--events", "1", "--out", str(out), "--plots", "0"]) == 2
    err = capsys.readouterr().err
    assert "--plots 0" in err and len(err.strip().splitlines()) == 1 and not out.exists()
    assert main(["experiment", "--events", "2", "--out", str(out), "--plots", "--dry-run"]) == 0
    assert f"plots: 2 PNGs into {out / 'plots'}" in capsys.readouterr().out and not (out / "plots").exists()


def test_plot_fcd_writes_sumos_fcd_output(tmp_path, capsys):
    import xml.etree.ElementTree as ET

    png, csv, fcd = tmp_path / "run.png", tmp_path / "run.csv", tmp_path / "sub" / "fcd.xml"
    assert main(["plot", "--scenario", "HAAA", "--steps", "20", "--out", str(png), "--csv", str(csv),
                 "--fcd", str(fcd)]) == 0
    assert f"FCD {fcd}" in capsys.readouterr().out
    root = ET.parse(fcd).getroot()  # a complete XML file: SUMO was closed
    assert root.tag == "fcd-export"
    steps = root.findall("timestep")
    assert len(steps) == 20
    assert [v.get("id") for v in steps[-1]] == ["f1_H", "f2_A", "f3_A", "f4_A", "head"]
    # SUMO stamps a step with its start time: the timestep at time T holds the state of step k = T / dt + 1
    df = pd.read_csv(csv)
    last = df[df["k"] == 20].set_index("vehicle")
    assert float(steps[-1].get("time")) == pytest.approx(1.9)
    for v in steps[-1]:
        assert float(v.get("pos")) == pytest.approx(last.loc[v.get("id"), "x"], abs=0.01)
        assert float(v.get("speed")) == pytest.approx(last.loc[v.get("id"), "v"], abs=0.01)
        assert v.get("acceleration") is not None


@pytest.mark.parametrize(("args", "words"), [
    (["--fcd", "{tmp}/fcd.csv"], "SUMO's FCD output is XML"),
    (["--fcd", "{tmp}/fcd.xml", "--backend", "model"], "--backend model runs no SUMO"),
    (["--fcd", "{tmp}/fcd.xml", "--from-csv", "{tmp}/x.csv"], "--fcd does not apply"),
])
def test_plot_fcd_bad_inputs(tmp_path, capsys, args, words):
    argv = ["plot", "--out", str(tmp_path / "x.png"), *[a.format(tmp=tmp_path) for a in args]]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "fcd.xml").exists()
