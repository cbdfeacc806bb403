"""The study's verdict on the paper's claims (issue 10 item 5): the rules on hand-built sweeps whose verdicts are known.

Every sweep here has 10 events x 2 scenarios (AAAA, HAAA) of TD3, HCFS and AK-HCFS; a run's collision and its AVs'
|jerk| and speed are set per controller and event, so each claim's d, interval and verdict follow by hand.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.stats import EventBootstrap, paired_metric_row, rescue_row
from akhcfs_sumo.study.render import study_markdown, verdict_cell, verdict_lines
from akhcfs_sumo.study.verdict import (
    CLAIMS,
    COLUMNS,
    INCONCLUSIVE,
    MARGIN,
    NOT_REPRODUCED,
    OVERALL,
    REPRODUCED,
    RULES,
    check_verdict,
    collision_verdict,
    metric_verdict,
    overall_verdict,
    policy_evidence,
    verdict_table,
)

EVENTS = [f"e{i}" for i in range(10)]
SCENARIOS = ("AAAA", "HAAA")
Per = dict[str, Callable[[int], float]]


def _sweep(collides: Per | None = None, jerk: Per | None = None, speed: Per | None = None
           ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """runs.csv and results.csv of one policy's sweep; each argument maps a controller to f(event index)."""
    collides, jerk, speed = collides or {}, jerk or {}, speed or {}
    runs, results = [], []
    for c in ("td3", "hcfs", "akhcfs"):
        for i, e in enumerate(EVENTS):
            for s in SCENARIOS:
                runs.append({"controller": c, "event_id": e, "scenario": s, "seed": 0,
                             "collision": bool(collides.get(c, lambda i: 0)(i))})
                for f, kind in enumerate(s, start=1):
                    av = kind == "A"  # a human's values are absurd: they must never count
                    results.append({"controller": c, "event_id": e, "scenario": s, "seed": 0, "follower": f,
                                    "kind": kind, "mean_abs_jerk": jerk.get(c, lambda i: 1.0)(i) if av else 99.0,
                                    "mean_speed": speed.get(c, lambda i: 10.0)(i) if av else 0.0})
    return pd.DataFrame(runs), pd.DataFrame(results)


@pytest.fixture(scope="module")
def boot() -> EventBootstrap:
    return EventBootstrap(EVENTS)


def _verdicts(boot: EventBootstrap, runs: pd.DataFrame, results: pd.DataFrame) -> dict[str, dict]:
    return {r["claim"]: r for r in policy_evidence(boot, runs, results)}


def test_collision_rule_boundaries():
    assert collision_verdict(-3, -1, 4, 20, "td3") == REPRODUCED
    assert collision_verdict(-3, 0, 4, 20, "td3") == INCONCLUSIVE  # hi must be < 0
    assert collision_verdict(0, 0, 4, 20, "td3") == NOT_REPRODUCED  # collisions to avoid, none avoided
    assert collision_verdict(0, 2, 4, 20, "td3") == NOT_REPRODUCED
    assert collision_verdict(1, 3, 0, 20, "td3") == NOT_REPRODUCED  # significantly more, even with nothing to avoid
    assert collision_verdict(0, 0, 0, 20, "td3") == "untestable (no TD3 collision)"
    assert collision_verdict(0, 2, 0, 20, "hcfs") == "untestable (no HCFS collision)"
    assert collision_verdict(0, 0, 0, 0, "td3") == "untestable (no paired runs)"


def test_metric_rule_boundaries():
    assert metric_verdict("lower", -0.2, 0.05, 0.05) == REPRODUCED  # hi <= m
    assert metric_verdict("lower", 0.01, 0.06, 0.05) == INCONCLUSIVE
    assert metric_verdict("lower", 0.05, 0.2, 0.05) == INCONCLUSIVE  # lo must be > m
    assert metric_verdict("lower", 0.06, 0.2, 0.05) == NOT_REPRODUCED
    assert metric_verdict("higher", -0.5, 3.0, 0.5) == REPRODUCED  # lo >= -m
    assert metric_verdict("higher", -0.6, -0.4, 0.5) == INCONCLUSIVE
    assert metric_verdict("higher", -0.9, -0.6, 0.5) == NOT_REPRODUCED
    assert metric_verdict("lower", math.nan, math.nan, math.nan).startswith("untestable")
    with pytest.raises(ValueError):
        metric_verdict("sideways", 0, 0, 0)


def test_overall_rule():
    un = "untestable (no TD3 collision)"
    assert overall_verdict([REPRODUCED, REPRODUCED, un])["verdict"] == REPRODUCED
    o = overall_verdict([REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE, un])
    assert o["verdict"] == NOT_REPRODUCED
    assert (o["n_policies"], o["n_testable"], o["n_reproduced"], o["n_not_reproduced"], o["n_inconclusive"],
            o["n_untestable"]) == (4, 3, 1, 1, 1, 1)
    assert overall_verdict([REPRODUCED, INCONCLUSIVE])["verdict"] == INCONCLUSIVE
    assert overall_verdict([un, un]) | {} == {"verdict": "untestable", "testable": False, "n_policies": 2,
                                               "n_testable": 0, "n_reproduced": 0, "n_not_reproduced": 0,
                                               "n_inconclusive": 0, "n_untestable": 2}
    assert overall_verdict([])["verdict"] == "untestable"


def test_hybrids_that_rescue_every_td3_collision_reproduce_safety(boot):
    runs, results = _sweep(collides={"td3": lambda i: 1})
    v = _verdicts(boot, runs, results)
    for key in ("collisions_hcfs_td3", "collisions_akhcfs_td3"):
        r = v[key]
        assert (r["estimate"], r["lo"], r["hi"], r["comparator_value"], r["pairs"]) == (-20, -20, -20, 20, 20)
        assert r["verdict"] == REPRODUCED and r["testable"]
    assert v["collisions_akhcfs_hcfs"]["verdict"] == "untestable (no HCFS collision)"
    assert not v["collisions_akhcfs_hcfs"]["testable"]
    # "than TD3" is the rescue table's net, same draws
    net = rescue_row(boot, runs, "akhcfs")
    assert (net["net"], net["net_lo"], net["net_hi"]) == (v["collisions_akhcfs_td3"]["estimate"],
                                                         v["collisions_akhcfs_td3"]["lo"],
                                                         v["collisions_akhcfs_td3"]["hi"])


def test_hybrid_that_harms_or_rescues_nothing_is_not_reproduced(boot):
    v = _verdicts(boot, *_sweep(collides={"hcfs": lambda i: 1, "akhcfs": lambda i: i < 5}))
    assert v["collisions_hcfs_td3"]["verdict"] == NOT_REPRODUCED  # lo > 0 with no TD3 collision
    assert v["collisions_akhcfs_td3"]["lo"] > 0 and v["collisions_akhcfs_td3"]["verdict"] == NOT_REPRODUCED
    assert v["collisions_akhcfs_hcfs"]["verdict"] == REPRODUCED  # 20 -> 10, every one avoided where avoided
    v = _verdicts(boot, *_sweep(collides={c: lambda i: 1 for c in ("td3", "hcfs", "akhcfs")}))
    for key in ("collisions_hcfs_td3", "collisions_akhcfs_td3", "collisions_akhcfs_hcfs"):
        assert (v[key]["estimate"], v[key]["lo"], v[key]["hi"]) == (0, 0, 0) and v[key]["verdict"] == NOT_REPRODUCED


def test_no_collisions_anywhere_is_untestable(boot):
    v = _verdicts(boot, *_sweep())
    assert v["collisions_hcfs_td3"]["verdict"] == "untestable (no TD3 collision)"
    assert v["collisions_akhcfs_td3"]["verdict"] == "untestable (no TD3 collision)"
    assert v["collisions_akhcfs_hcfs"]["verdict"] == "untestable (no HCFS collision)"
    # one harmed run with nothing to avoid: not significant, still untestable
    v = _verdicts(boot, *_sweep(collides={"hcfs": lambda i: i == 0}))
    assert v["collisions_hcfs_td3"]["lo"] == 0 and v["collisions_hcfs_td3"]["verdict"].startswith("untestable")


def test_a_single_rescue_is_inconclusive(boot):
    v = _verdicts(boot, *_sweep(collides={"td3": lambda i: i == 0}))
    r = v["collisions_akhcfs_td3"]
    assert r["estimate"] == -2 and r["lo"] < 0 and r["hi"] == 0 and r["verdict"] == INCONCLUSIVE


def test_comfort_and_efficiency(boot):
    # within the margin: +2 % jerk, -2 % speed against both
    v = _verdicts(boot, *_sweep(jerk={"akhcfs": lambda i: 1.02}, speed={"akhcfs": lambda i: 9.8}))
    for key in ("jerk_akhcfs_td3", "jerk_akhcfs_hcfs"):
        assert v[key]["estimate"] == pytest.approx(0.02) and v[key]["margin"] == pytest.approx(MARGIN)
        assert v[key]["pairs"] == 70 and v[key]["verdict"] == REPRODUCED  # 10 events x (4 + 3) AVs
    for key in ("speed_akhcfs_td3", "speed_akhcfs_hcfs"):
        assert v[key]["estimate"] == pytest.approx(-0.2) and v[key]["margin"] == pytest.approx(10 * MARGIN)
        assert v[key]["verdict"] == REPRODUCED
    # clearly worse: +20 % jerk, -10 % speed (against TD3 only; HCFS is as bad)
    v = _verdicts(boot, *_sweep(jerk={"akhcfs": lambda i: 1.2, "hcfs": lambda i: 1.2},
                                speed={"akhcfs": lambda i: 9.0, "hcfs": lambda i: 9.0}))
    assert v["jerk_akhcfs_td3"]["verdict"] == NOT_REPRODUCED and v["speed_akhcfs_td3"]["verdict"] == NOT_REPRODUCED
    assert v["jerk_akhcfs_hcfs"]["verdict"] == REPRODUCED and v["speed_akhcfs_hcfs"]["verdict"] == REPRODUCED
    # better is reproduced; one event much worse: the interval straddles the margin
    v = _verdicts(boot, *_sweep(jerk={"akhcfs": lambda i: 0.5 if i else 1.4},
                                speed={"akhcfs": lambda i: 12.0 if i else 5.0}))
    assert v["jerk_akhcfs_td3"]["estimate"] == pytest.approx(-0.41) and v["jerk_akhcfs_td3"]["verdict"] == REPRODUCED
    assert v["speed_akhcfs_td3"]["verdict"] == REPRODUCED
    v = _verdicts(boot, *_sweep(jerk={"akhcfs": lambda i: 1.4 if i == 0 else 1.0}))
    r = v["jerk_akhcfs_td3"]
    assert r["estimate"] == pytest.approx(0.04) and r["lo"] <= r["margin"] < r["hi"] and r["verdict"] == INCONCLUSIVE


def test_metrics_are_paired_per_av_of_runs_both_finished(boot):
    runs, results = _sweep(jerk={"akhcfs": lambda i: 2.0 if i == 0 else 1.0})
    # AK-HCFS did not finish e0's runs: those AVs leave the comparison on both sides
    results = results[~((results["controller"] == "akhcfs") & (results["event_id"] == "e0"))]
    m = paired_metric_row(boot, results, "mean_abs_jerk", "akhcfs", "td3")
    assert m["pairs"] == 63 and (m["diff"], m["diff_lo"], m["diff_hi"]) == (0.0, 0.0, 0.0)
    assert m["base_mean"] == m["mean"] == 1.0
    # a NaN on one side leaves that AV out on both
    results = results.copy()
    results.loc[(results["controller"] == "td3") & (results["event_id"] == "e1") & (results["kind"] == "A"),
                "mean_abs_jerk"] = math.nan
    assert paired_metric_row(boot, results, "mean_abs_jerk", "akhcfs", "td3")["pairs"] == 56
    empty = paired_metric_row(boot, results[results["controller"] != "td3"], "mean_abs_jerk", "akhcfs", "td3")
    assert empty["pairs"] == 0 and math.isnan(empty["diff"])
    v = _verdicts(boot, runs, results[results["controller"] != "td3"])
    assert v["jerk_akhcfs_td3"]["verdict"] == "untestable (no paired AV)"


def test_mean_difference_uses_the_same_draws(boot):
    a, b, n = np.arange(10.0), np.arange(10.0) + 1.0, np.ones(10)
    d = boot.mean_difference(a, n, b, n)
    assert (d.value, d.lo, d.hi) == pytest.approx((-1.0, -1.0, -1.0))  # paired: each resample moves both alike
    unpaired = boot.mean(a, n)
    assert unpaired.hi - unpaired.lo > 1.0


def _table(boot: EventBootstrap) -> tuple[pd.DataFrame, pd.DataFrame]:
    """verdict.csv and rescue.csv of three policies: one TD3 that collides everywhere, one that never does, and one
    whose every collision HCFS repeats and AK-HCFS avoids, with a jerkier AK-HCFS."""
    sweeps = {"p_good": _sweep(collides={"td3": lambda i: 1}),
              "p_safe": _sweep(),
              "p_bad": _sweep(collides={"td3": lambda i: 1, "hcfs": lambda i: 1}, jerk={"akhcfs": lambda i: 1.3})}
    ev = [{"policy": p, **r} for p, (runs, res) in sweeps.items() for r in policy_evidence(boot, runs, res)]
    rescue = [{"policy": p, **rescue_row(boot, runs, h)} for p, (runs, _) in sweeps.items() for h in ("hcfs", "akhcfs")]
    return verdict_table(pd.DataFrame(ev)), pd.DataFrame(rescue)


def test_verdict_table_overall_and_check(boot, tmp_path):
    table, rescue = _table(boot)
    assert list(table.columns) == COLUMNS
    assert list(dict.fromkeys(table["claim"])) == [c.key for c in CLAIMS] and len(table) == len(CLAIMS) * 4
    over = table[table["policy"] == OVERALL].set_index("claim")
    # HCFS: rescued all of p_good's, none of p_bad's -> not reproduced, 1 of 2 testable
    assert over.loc["collisions_hcfs_td3", "verdict"] == NOT_REPRODUCED
    assert (over.loc["collisions_hcfs_td3", "n_reproduced"], over.loc["collisions_hcfs_td3", "n_testable"]) == (1, 2)
    assert over.loc["collisions_akhcfs_td3", "verdict"] == REPRODUCED  # 2 of 2, p_safe untestable
    assert over.loc["collisions_akhcfs_td3", "n_untestable"] == 1
    assert over.loc["collisions_akhcfs_hcfs", "verdict"] == REPRODUCED  # only p_bad testable
    assert over.loc["jerk_akhcfs_td3", "verdict"] == NOT_REPRODUCED
    assert over.loc["speed_akhcfs_td3", "verdict"] == REPRODUCED
    assert check_verdict(table, rescue) == []
    # the study refuses a table whose verdict does not follow from its numbers, or that leaves the rescue table
    bad = table.copy()
    bad.loc[(bad["policy"] == "p_good") & (bad["claim"] == "jerk_akhcfs_td3"), "verdict"] = NOT_REPRODUCED
    assert any("its rule gives" in b for b in check_verdict(bad, rescue))
    assert any("its policies give" in b for b in check_verdict(bad, rescue))
    bad = table.copy()
    bad.loc[(bad["policy"] == "p_good") & (bad["claim"] == "collisions_hcfs_td3"), ["estimate", "lo"]] = -19
    assert any("rescue table" in b for b in check_verdict(bad, rescue))
    # verdict.csv reads back as written
    path = tmp_path / "verdict.csv"
    table.to_csv(path, index=False, float_format="%.6g")
    back = pd.read_csv(path)
    assert list(back["verdict"]) == list(table["verdict"]) and list(back["policy"]) == list(table["policy"])
    assert verdict_table(pd.DataFrame()).columns.tolist() == COLUMNS


def test_page_section_prints_the_rules_and_the_table(boot):
    table, _ = _table(boot)
    lines = verdict_lines(table)
    text = "\n".join(lines)
    for rule in RULES:
        assert f"- {rule}" in lines
    assert text.index(RULES[-1]) < text.index("| claim | overall | p_good | p_safe | p_bad |")
    for c in CLAIMS:
        g = table[table["claim"] == c.key]
        row = next(x for x in text.splitlines() if x.startswith("| " + c.statement.replace("|", "\\|") + " |"))
        for _, r in g[g["policy"] != OVERALL].iterrows():
            assert verdict_cell(r) in row
        o = g[g["policy"] == OVERALL].iloc[0]
        assert f"**{o['verdict']}** ({int(o['n_reproduced'])} of {int(o['n_testable'])} testable" in row
    assert "reproduced: -20 [-20, -20], C 20" in text
    assert verdict_lines(table.iloc[0:0]) == [*(f"- {r}" for r in RULES), ""]
    info = {"settings": {"quick": True, "scenarios": list(SCENARIOS)}, "code_version": "x", "data_version": "y",
            "trainings": [{"name": "s0", "total_steps": 1, "train_wall_s": 1.0}], "n_events": 10,
            "walls": {"total": 1.0}, "sweeps": {}}
    empty = pd.DataFrame(columns=["policy", "controller", "hybrid", "same_as"])
    md = study_markdown(empty, empty, info, table)
    assert "## Verdict: the paper's claims" in md and md.index("## Verdict") < md.index("## Collisions")
    assert "`verdict.csv`" in md and "## Verdict" not in study_markdown(empty, empty, info)
