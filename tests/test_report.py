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
                 "## Beyond the paper: the start-up transient",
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


def _synthetic_tables():
    """A small results table (2 AVs and 1 human per controller) and its runs, with known medians per controller."""
    from akhcfs_sumo.report.tables import collision_tables, headway_tables, stats_tables

    per = {  # controller -> (mean_ttc, mean_abs_jerk, mean_speed, mean_abs_thw_error) of its two AVs
        "td3": [(1.0, 0.9, 10.0, 0.30), (1.2, 1.1, 10.2, 0.34)],   # medians 1.1, 1.0, 10.1, 0.32
        "hcfs": [(2.0, 0.5, 10.4, 0.20), (2.2, 0.7, 10.6, 0.22)],  # 2.1, 0.6, 10.5, 0.21
        "akhcfs": [(1.9, 0.3, 10.4, 0.10), (2.1, 0.5, 10.6, 0.12)],  # 2.0, 0.4, 10.5, 0.11
        "cacc": [(1.5, 0.2, 9.0, 0.05), (1.7, 0.4, 9.2, 0.07)],    # 1.6, 0.3, 9.1, 0.06
    }
    rows = []
    for c, avs in per.items():
        for i, (ttc, jk, v, thw) in enumerate(avs):
            rows.append({"controller": c, "kind": "A", "follower": i + 1, "mean_ttc": ttc, "mean_abs_jerk": jk,
                         "mean_speed": v, "mean_abs_thw_error": thw})
        rows.append({"controller": c, "kind": "H", "follower": 3, "mean_ttc": 0.1, "mean_abs_jerk": 9.0,
                     "mean_speed": 1.0, "mean_abs_thw_error": 9.0})  # a human: not in the AV medians
    res = pd.DataFrame(rows)
    hits = {"td3": 2, "hcfs": 1, "akhcfs": 0, "cacc": 0}
    runs = pd.DataFrame([{"controller": c, "scenario": "AAAH", "event_id": f"e{j}", "seed": 0,
                          "collision": j < hits[c], "collision_follower": 2 if j < hits[c] else float("nan")}
                         for c in per for j in range(3)])
    ctl = list(per)
    return ctl, collision_tables(runs, ctl, ["AAAH"]), stats_tables(res, ctl), headway_tables(res, ctl)


def test_summary_names_the_best_controller_per_metric():
    from akhcfs_sumo.report import summary_lines

    ctl, col, stats, hw = _synthetic_tables()
    lines = summary_lines(ctl, col, stats, hw, n_events=3, n_scenarios=1)
    text = "\n".join(lines)
    assert lines[0] == "## Summary" and "over the AVs of 3 recorded events in 1 scenarios" in text

    def bullet(title: str) -> str:
        return next(x for x in lines if x.startswith(f"- **{title}** ("))

    # collisions: AK-HCFS and CACC tie at 0 (then HCFS 1, TD3 2), 3 runs each
    assert "AK-HCFS and CACC 0 each; then HCFS 1, TD3 2." in bullet("Collisions")
    assert "Runs: 3 per controller." in bullet("Collisions")
    # the AVs' medians (the humans' rows would change every one of them)
    assert "HCFS 2.1000 s; then AK-HCFS 2.0000, CACC 1.6000, TD3 1.1000." in bullet("Mean TTC within 0-2.7 s")
    assert "(fewer is safer, Fig. 3): TD3 2 of 2, HCFS 2 of 2, AK-HCFS 2 of 2, CACC 2 of 2." in \
        bullet("Mean TTC within 0-2.7 s")
    assert "CACC 0.3000 m/s^3; then AK-HCFS 0.4000, HCFS 0.6000, TD3 1.0000." in bullet("Mean |jerk|")
    assert "HCFS and AK-HCFS 10.5000 m/s each; then TD3 10.1000, CACC 9.1000." in bullet("Mean speed")
    assert "CACC 0.0600 s; then AK-HCFS 0.1100, HCFS 0.2100, TD3 0.3200." in bullet("Time-headway error")
    # against the paper, among TD3, HCFS and AK-HCFS (paper: collisions AK-HCFS 0, TTC HCFS 2.2639, jerk TD3 and
    # HCFS 0.3947, speed AK-HCFS 10.6676)
    assert "- **Collisions**: as in the paper, AK-HCFS has the fewest collisions (here TD3 2, HCFS 1, AK-HCFS 0; " \
           "the paper TD3 58, HCFS 1, AK-HCFS 0)." in lines
    assert any(x.startswith("- **Mean TTC within 0-2.7 s**: as in the paper, HCFS has the highest median")
               for x in lines)
    assert any(x.startswith("- **Mean |jerk|**: the paper differs: here AK-HCFS has the lowest median mean |jerk|, "
                            "in the paper TD3 and HCFS share it (here TD3 1.0000, HCFS 0.6000, AK-HCFS 0.4000; "
                            "the paper TD3 0.3947, HCFS 0.3947, AK-HCFS 0.4134)") for x in lines)
    assert any(x.startswith("- **Mean speed**: the paper differs: here HCFS and AK-HCFS share the highest median "
                            "mean speed, in the paper AK-HCFS has it") for x in lines)
    assert "- The paper reports no time-headway error." in lines


def test_summary_edge_cases():
    from akhcfs_sumo.report import ranked, summary_lines

    assert ranked({"a": 1.00004, "b": 1.0, "c": float("nan"), "d": 0.5}, True, 4) == [["d"], ["a", "b"]]
    assert ranked({"a": 1.0, "b": 2.0}, False, 4) == [["b"], ["a"]]
    ctl, col, stats, hw = _synthetic_tables()
    col["total"] = dict.fromkeys(ctl, 0)
    stats["mean_ttc"]["av"]["td3"] = [float("nan")] * 5
    lines = summary_lines(ctl, col, stats, hw, n_events=3, n_scenarios=1, max_steps=50)
    text = "\n".join(lines)
    assert "no difference, every controller has 0." in text and "cut at 50 steps" in text
    assert "No value for TD3." in next(x for x in lines if x.startswith("- **Mean TTC"))
    only = summary_lines(["cacc", "td3"], {"total": {"cacc": 0, "td3": 1}, "runs": {"cacc": 3, "td3": 3}},
                         {m: {"av": {c: stats[m]["av"][c] for c in ("cacc", "td3")}} for m in stats}, None, 3, 1)
    assert "- nothing to rank against the paper: only TD3 of them ran here." in only
    assert not any("headway" in x for x in only)
    assert summary_lines(ctl, col, stats, hw, n_events=0, n_scenarios=1)[2].startswith("No recorded events ran")


def test_report_opens_with_the_summary_and_uses_the_papers_names(sweep):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from akhcfs_sumo.report.figures import CASE2_XLABEL, case2_figure

    rep, md = sweep["rep"], sweep["rep"]["markdown"]
    assert md.index("## Summary") < md.index("## What ran") < md.index("## Table 3")
    assert rep["summary"] and all(x in md for x in rep["summary"])
    col = rep["collisions"]["total"]  # the weakened hcfs collides, td3 not: the summary names td3 fewest
    assert col["hcfs"] > col["td3"]
    assert f"TD3 {col['td3']}; then HCFS {col['hcfs']}." in next(x for x in rep["summary"]
                                                                if x.startswith("- **Collisions** ("))
    assert "K-HCFS" not in md.replace("AK-HCFS", "")  # the paper's name (its tables' headers misspell it)
    fig, n = case2_figure(sweep["out"], sweep["ng_runs"], rep["case2"]["event_id"], CONTROLLERS, SCENARIOS)
    drawn = [ax for ax in fig.axes if ax.axison]
    assert n == len(SCENARIOS) * len(CONTROLLERS) and len(drawn) == len(SCENARIOS) + 1
    bottom = [ax for ax in drawn if ax.get_xlabel()]
    assert [ax.get_xlabel() for ax in bottom] == [CASE2_XLABEL] * 4  # the lowest panel of each of the 4 columns
    FigureCanvasAgg(fig).draw()  # tick labels get their text when drawn
    assert all(any(t.get_visible() and t.get_text() for t in ax.get_xticklabels()) for ax in bottom)
