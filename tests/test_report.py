"""The report: built from a small real sweep, its tables and figure data equal a direct computation."""

from __future__ import annotations

import argparse
import re

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import add_report_parser
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.report import (
    PAPER_STATS,
    build_report,
    choose_case1,
    differences,
    five_numbers,
)
from akhcfs_sumo.sweep import case2_event, run_sweep

CONTROLLERS = ["hcfs", "td3"]
SCENARIOS = ["AAAA", "HAAA", "AHHA"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory, catalogue):
    """hcfs with a weak brake (a_bound 1.2 m/s^2, so it collides on the first event) and td3, 4 test events and 2
    stress events (one avoidable, one not) in 3 scenarios."""
    from akhcfs_sumo.config import build_config
    from akhcfs_sumo.stress import braking_event

    test = list(catalogue.subset("test"))
    evs = [catalogue["emd:1350-1346:0"], *[e for e in test if e.event_id != "emd:1350-1346:0"][:3]]
    evs += [braking_event(3.0, 10.0), braking_event(9.0, 30.0)]
    out = tmp_path_factory.mktemp("report") / "sweep"
    weak = {"hcfs": ["av.a_bound=1.2"]}
    run_sweep(CONTROLLERS, SCENARIOS, evs, [0], out, workers=2, progress=False,
              cfg_for=lambda c: build_config(c, None, weak.get(c, [])),
              data_info={"data": "data/catalogue", "data_version": catalogue.data_version, "split": "test"})
    rep = build_report(out)
    res = pd.read_csv(out / "results.csv")
    runs = pd.read_csv(out / "runs.csv")
    ng_r = res[~res["event_id"].str.startswith("stress:")]
    ng_u = runs[~runs["event_id"].str.startswith("stress:")]
    return {"out": out, "rep": rep, "res": res, "runs": runs, "ng_res": ng_r, "ng_runs": ng_u,
            "events": [e for e in evs if not e.event_id.startswith("stress:")]}


def test_report_and_figures_exist(sweep):
    rep, out = sweep["rep"], sweep["out"]
    assert rep["path"] == out / "report.md"
    md = rep["path"].read_text()
    for head in ("## Table 3", "## Table 4", "## Table 5", "## Table 6", "## Case 1 (Fig. 12)",
                 "## Case 2 (Fig. 13)", "string stability", "energy", "stress events", "## Differences from the paper",
                 "## Provenance"):
        assert head in md
    for k in [f"fig{i}" for i in range(3, 14)] + ["string_stability"]:
        p = rep["figures"][k]
        assert p.is_file() and p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", k
        assert f"]({p.relative_to(out)})" in md
    assert "| collisions (paper) | 1 | 58 |" in md  # the paper's Table 3 beside ours


def test_table3_equals_direct_count(sweep):
    runs, col, md = sweep["ng_runs"], sweep["rep"]["collisions"], sweep["rep"]["markdown"]
    direct = {c: int(runs[runs["controller"] == c]["collision"].sum()) for c in CONTROLLERS}
    assert col["total"] == direct and direct["hcfs"] > 0
    assert f"| collisions (here) | {direct['hcfs']} | {direct['td3']} |" in md
    hits = runs[runs["collision"]]
    for c in CONTROLLERS:
        for p, n in col["by_position"][c].items():
            assert n == int(((hits["controller"] == c) & (hits["collision_follower"] == p)).sum())
        for s, n in col["by_scenario"][c].items():
            assert n == int(((hits["controller"] == c) & (hits["scenario"] == s)).sum())


@pytest.mark.parametrize("metric", ["mean_ttc", "mean_abs_jerk", "mean_speed"])
def test_tables_4_to_6_equal_direct_quantiles(sweep, metric):
    res, stats, md = sweep["ng_res"], sweep["rep"]["stats"], sweep["rep"]["markdown"]
    for c in CONTROLLERS:
        v = res[(res["controller"] == c) & (res["kind"] == "A")][metric].dropna().to_numpy()
        direct = [v.min(), np.percentile(v, 25), np.median(v), np.percentile(v, 75), v.max()]
        np.testing.assert_allclose(stats[metric]["av"][c], direct, rtol=1e-12)
        assert stats[metric]["n_av"][c] == len(v)
        allv = res[res["controller"] == c][metric].dropna().to_numpy()
        np.testing.assert_allclose(stats[metric]["all"][c], five_numbers(allv), rtol=1e-12)
    # the Markdown row: ours and the paper's, side by side, 4 decimals (columns hcfs here, HCFS paper, td3, TD3)
    row = next(line for line in md.split("## Table")[[None, "mean_ttc", "mean_abs_jerk", "mean_speed"]
                                                   .index(metric) + 1].splitlines() if line.startswith("| median |"))
    cells = [x.strip() for x in row.strip("|").split("|")]
    assert cells[1] == f"{stats[metric]['av']['hcfs'][2]:.4f}"
    assert cells[2] == f"{PAPER_STATS[metric]['hcfs'][2]:.4f}"
    assert cells[3] == f"{stats[metric]['av']['td3'][2]:.4f}"
    assert cells[4] == f"{PAPER_STATS[metric]['td3'][2]:.4f}"


def test_figure_data_equal_direct(sweep):
    res, rep = sweep["ng_res"], sweep["rep"]
    av = res[res["kind"] == "A"]
    for c in CONTROLLERS:
        g = av[av["controller"] == c]
        counts, _ = np.histogram(g["mean_ttc"].dropna(), bins=np.round(np.arange(10) * 0.3, 1))
        assert rep["ttc_hist"][c] == counts.tolist()  # Fig. 3
        assert rep["jerk"][c]["mean_above"] == int((g["mean_abs_jerk"] > 2.0).sum())
        assert rep["jerk_hist"][c][-1] == int((g["mean_abs_jerk"] >= 2.0).sum())  # Fig. 6's last bar
        bins = np.floor(g["leader_mean_speed"])
        for b, n in rep["ttc_by_leader_speed"][c].items():  # Fig. 5
            assert n == int(g[bins == b]["mean_ttc"].notna().sum())
        for b, m in rep["speed_by_leader_speed"][c].items():  # Fig. 11
            sel = g[bins == b]["mean_speed"]
            assert (np.isnan(m) and sel.empty) or m == pytest.approx(sel.mean(), rel=1e-12)


def test_energy_and_string_stability_equal_direct(sweep):
    res, rep = sweep["ng_res"], sweep["rep"]
    for c in CONTROLLERS:
        g = res[(res["controller"] == c) & (res["kind"] == "A")]
        fuel, co2, _km = rep["energy"]["overall"][c]["A"]
        assert fuel == pytest.approx(g["fuel_mg"].sum() / g["distance_m"].sum(), rel=1e-12)
        assert co2 == pytest.approx(g["co2_mg"].sum() / g["distance_m"].sum(), rel=1e-12)
        assert 20.0 < fuel < 200.0  # a petrol passenger car, g/km
        for p, d in rep["string_stability"]["by_position"][c].items():
            r = res[(res["controller"] == c) & (res["follower"] == p)]["ss_l2"].dropna()
            assert d["median_l2"] == pytest.approx(np.median(r), rel=1e-12)


def test_stress_collisions_split_by_avoidability(sweep):
    runs, st = sweep["runs"], sweep["rep"]["stress"]
    s = runs[runs["event_id"].str.startswith("stress:")]
    assert st["events"] == ["stress:brake_-3_v10", "stress:brake_-9_v30"]
    for c in CONTROLLERS:
        g = s[s["controller"] == c]
        av = g["first_follower_avoidable"].astype(bool)
        assert st["per_controller"][c]["runs_avoidable"] == int(av.sum())
        assert st["per_controller"][c]["collisions_unavoidable"] == int((g["collision"] & ~av).sum())
    # td3 (a_bound 3) can survive a 3 m/s^2 braking from 10 m/s; the weakened hcfs (1.2) cannot
    assert st["event_avoidable"]["td3"] == {"stress:brake_-3_v10": True, "stress:brake_-9_v30": False}
    assert st["event_avoidable"]["hcfs"]["stress:brake_-3_v10"] is False
    assert "| stress:brake_-9_v30 | no |" in sweep["rep"]["markdown"]


def test_case1_and_case2(sweep):
    rep = sweep["rep"]
    c1 = rep["case1"]
    assert c1["status"] == "ok" and c1["controller"] == "hcfs" and c1["partner"] == "td3"
    d = rep["case1_detail"]
    assert d["collision_step"] == int(c1["run"]["collision_step"]) and "HCFS" in d and "TD3" in d
    assert f"at timestep {d['collision_step']}" in rep["markdown"]
    c2 = case2_event(sweep["events"])
    assert rep["case2"]["event_id"] == c2["event_id"]
    assert re.search(rf"Representative event `{re.escape(c2['event_id'])}`", rep["markdown"])
    assert f"{len(SCENARIOS) * len(CONTROLLERS)} curves drawn" in rep["markdown"]


def test_choose_case1_without_collisions_and_differences_text():
    runs = pd.DataFrame({"controller": ["td3"], "scenario": ["AAAA"], "event_id": ["e"], "seed": [0],
                         "collision": [False], "key": ["k"]})
    assert choose_case1(runs, pd.DataFrame(), ["td3", "hcfs"])["status"] == "none"
    col = {"total": {"td3": 5, "hcfs": 1, "akhcfs": 0}, "by_position": {c: {4: 1} for c in ("td3", "hcfs", "akhcfs")},
           "by_scenario": {c: {"AAAA": 0} for c in ("td3", "hcfs", "akhcfs")}}
    nan5 = [float("nan")] * 5
    stats = {m: {"av": {c: nan5 for c in ("td3", "hcfs", "akhcfs")},
                 "n_av": {"td3": 9, "hcfs": 5, "akhcfs": 3}} for m in ("mean_ttc", "mean_abs_jerk", "mean_speed")}
    jerk = {c: {"mean_above": 0, "n": 10} for c in ("td3", "hcfs", "akhcfs")}
    text = " ".join(differences(["td3", "hcfs", "akhcfs"], col, stats, jerk, {}, 10))
    assert "is reproduced" in text and "here AK-HCFS has the fewest" in text
    col["total"]["akhcfs"] = 7
    assert "**not** reproduced" in " ".join(differences(["td3", "hcfs", "akhcfs"], col, stats, jerk, {}, 10))


def test_cli_report(sweep, tmp_path, capsys):
    p = argparse.ArgumentParser()
    add_report_parser(p.add_subparsers())
    args = p.parse_args(["report", "--results", str(sweep["out"]), "--out", str(tmp_path / "rep")])
    assert args.func(args) == 0
    assert (tmp_path / "rep" / "report.md").is_file() and "report:" in capsys.readouterr().out
    args = p.parse_args(["report", "--results", str(tmp_path / "missing")])
    with pytest.raises(UserError) as ei:
        args.func(args)
    assert ei.value.exit_code == 2 and "\n" not in str(ei.value) and "akhcfs evaluate" in str(ei.value)
