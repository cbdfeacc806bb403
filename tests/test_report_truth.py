"""The report's prose is computed from its sweep's records, and its text is checked against them.

The facts come from the committed sweeps (their ``sweep.json`` and ``runs.csv``), the shipped catalogues' manifests
and the shipped policy's training record; no sweep runs here except one tiny stress-only sweep (CACC, one event).
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from datetime import date
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from akhcfs_sumo.report import HAND_NOTES, ReportData, build_report, check_claims, gather_facts, reasons, render
from akhcfs_sumo.report.facts import ReportFacts, training_record
from akhcfs_sumo.report.reasons import READING_SWITCHES, TRAINING_SWITCHES
from akhcfs_sumo.report.tables import collision_tables, split_sets, stress_tables

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
SWEEPS = ("evaluation", "evaluation_us101", "stress", "akhcfs_sf_40ev")
"""the committed sweep folders with a report"""


def committed(name: str) -> tuple[dict[str, Any], pd.DataFrame]:
    """A committed sweep's manifest and its runs."""
    return json.loads((RESULTS / name / "sweep.json").read_text()), pd.read_csv(RESULTS / name / "runs.csv")


def facts_of(name: str) -> ReportFacts:
    """The facts of a committed sweep (its recorded runs only)."""
    man, runs = committed(name)
    return gather_facts(man, runs[~runs["event_id"].astype(str).str.startswith("stress:")])


def differences_text(f: ReportFacts, td3_collisions: int = 0) -> str:
    """A Differences section of only the computed reasons (the tables' numbers made up: 4 AVs per controller)."""
    runs = {c: 10 for c in f.controllers}
    collisions = {"total": {c: td3_collisions if c == "td3" else 0 for c in f.controllers}, "runs": runs}
    stats = {"mean_abs_jerk": {"n_av_total": {c: 4 for c in f.controllers}},
             "mean_ttc": {"av": {c: [1.5, 1.8, 2.0, 2.3, 2.6] for c in f.controllers}}}
    return "## Differences from the paper\n\n" + "\n".join(f"- {x}" for x in reasons(f, collisions, stats)) + "\n"


def test_us101_reasons_come_from_its_own_records():
    f = facts_of("evaluation_us101")
    assert f.site == "US-101" and f.catalogue is not None and f.catalogue.path == "data/us101"
    text = differences_text(f)
    log = pd.read_csv(ROOT / "controllers" / "td3_train_log.csv")
    meta = json.loads((ROOT / "controllers" / "td3_train.json").read_text())
    last = log.iloc[-1]
    assert f"{int(last.eval_collisions)} of {int(last.eval_runs)} held-back runs" in text  # the shipped training's
    assert f"{int(meta['best_eval']['eval_collisions'])} collisions in {int(last.eval_runs)} held-back runs" in text
    assert f"the actor after {meta['best_eval']['env_steps']:,} of its training's {meta['env_steps']:,}" in text
    assert "NGSIM US-101, the paper's site" in text and f"the {f.n_events} recorded events of `data/us101`" in text
    assert "174 of 210" not in text and "I-80 instead of" not in text
    for s in re.split(r"(?<=[.!?])\s+", text):  # I-80 only where the policy's training is the subject
        assert "I-80" not in s or "trained on" in s, s
    assert check_claims(text, f) == []


@pytest.mark.parametrize("planted, why", [
    ("Data: NGSIM I-80 instead of US-101 (no US-101 data was obtainable offline).", "names I-80"),
    ("The last policy of the same training collided in 174 of 210 held-back runs.", "174 of 210 held-back"),
    ("Size: 143 test events instead of 456.", "counts 143 events"),
    ("Our TD3 was trained on US-101 events.", "names US-101 as training data"),
    ("The events of `data/catalogue_old` ran here.", "`data/catalogue_old`"),
    ("*Hand-written (2026-12-22):* The leaders are slower.", "not a registered note"),
    ("Every run covered 14 scenarios.", "counts 14 scenarios"),
])
def test_a_planted_false_sentence_fails_the_check(planted, why):
    f = facts_of("evaluation_us101")
    text = differences_text(f)
    assert check_claims(text, f) == []
    problems = check_claims(text + f"- {planted}\n", f)
    assert problems and any(why in p for p in problems), problems


def test_the_i80_report_may_name_the_papers_site_and_the_check_knows_the_difference():
    f = facts_of("evaluation")
    text = differences_text(f)
    assert f.site == "I-80" and "NGSIM I-80, not the paper's US-101." in text
    assert check_claims(text, f) == []
    assert check_claims(text + "- Data: NGSIM US-101, 143 test events.\n", f)  # US-101 not as the paper's
    us101 = facts_of("evaluation_us101")
    assert any("names I-80" in p for p in check_claims(text, us101))  # the I-80 text under US-101's records


@pytest.mark.parametrize("name", SWEEPS)
def test_committed_reports_agree_with_their_records(name):
    md = (RESULTS / name / "report.md").read_text()
    assert check_claims(md, facts_of(name)) == []
    assert "to be refined" not in md  # the reasons are computed, not a list kept by hand


def test_a_policy_file_that_is_not_the_sweeps_is_not_quoted():
    man, _ = committed("evaluation_us101")
    rec, note = training_record(man)
    assert rec is not None and note == "" and rec.record == "controllers/td3_train.json"
    man["describe"]["td3"]["trained_steps"] = 12345
    man["describe"]["hcfs"]["rl"]["trained_steps"] = 12345
    rec, note = training_record(man)
    assert rec is None and "is not the one the sweep ran" in note and "12345" in note
    f = replace(facts_of("evaluation_us101"), training=None, training_note=note)
    text = differences_text(f)
    assert "no training record is quoted" in text and "held-back" not in text.split("**Data**")[0]
    assert check_claims(text + "- 0 collisions in 210 held-back runs.\n", f)  # no record to hold it


def test_akhcfs_only_sweep_says_its_policy_training_is_not_recorded():
    f = facts_of("akhcfs_sf_40ev")
    assert f.training is None and "does not record the training" in f.training_note
    assert "no training record is quoted" in differences_text(f)


def test_hand_notes_are_dated_labelled_and_hold_no_figures():
    f = facts_of("evaluation_us101")
    text = differences_text(f)
    for n in HAND_NOTES:
        date.fromisoformat(n.written)
        bare = re.sub(r"\bR\d+\b|Eqs?\. \(\d+\)(?:-\(\d+\))?|Table \d+", "", n.text)
        assert not re.search(r"\d", bare), n.text  # every number of a report is computed
        if n.applies(f):
            assert f"*Hand-written ({n.written}):* {n.text}" in text


def test_reading_switches_are_the_readings_docs_switches():
    rows = {m.group(1): line for line in (ROOT / "docs" / "paper_readings.md").read_text().splitlines()
            if (m := re.match(r"\| (R\d+) \|", line))}
    for rid, keys, *_ in (*READING_SWITCHES, *TRAINING_SWITCHES):
        switch = rows[rid].rstrip(" |").rsplit("|", 1)[-1]
        for k in keys:
            assert f"`{k}`" in switch, (rid, k)


def test_stress_only_report_leads_with_the_stress_section():
    man, runs = committed("stress")
    data = {"runs": runs, "failed": pd.DataFrame(), "timings": pd.DataFrame(), "results": pd.DataFrame()}
    ctl, scs = list(man["controllers"]), list(man["scenarios"])
    res_s = pd.DataFrame(columns=["controller", "scenario", "event_id", "seed", "follower", "avoidable_full_brake"])
    stress = stress_tables(res_s, runs, ctl)
    none = runs.iloc[0:0]
    rd = ReportData(manifest=man, tables=data, controllers=ctl, scenarios=scs, n_events=0,
                    collisions=collision_tables(none, ctl, scs), stats={}, jerk={}, ttc_hist={},
                    case1={"status": "none"}, case1_detail=None, case2=None, n_fig13=0, string_stability={},
                    energy={}, stress=stress, figures={}, out=RESULTS / "stress", facts=gather_facts(man, none),
                    rendered_by="0123456789ab")
    md = render(rd)
    for absent in ("## Table", "## Figures", "## Case", "string stability", "## Differences", "nothing to rank",
                   "!["):
        assert absent not in md, absent
    assert md.index("## Summary") < md.index("## What ran") < md.index("## Beyond the paper: stress events") \
        < md.index("## Provenance")
    per = stress["per_controller"]
    best = min(per, key=lambda c: per[c]["collisions_avoidable"])
    line = next(x for x in md.splitlines() if x.startswith("- **Collisions on avoidable stress events**"))
    assert f"{'AK-HCFS+SF' if best == 'akhcfs_sf' else best} {per[best]['collisions_avoidable']}" in line
    assert "- report: rendered by `0123456789ab`" in md
    assert check_claims(md, rd.facts) == []  # type: ignore[arg-type]


def test_stress_only_build_draws_no_figures_and_removes_stale_ones(tmp_path):
    from akhcfs_sumo.stress import braking_event
    from akhcfs_sumo.sweep import run_sweep

    out = tmp_path / "sweep"
    run_sweep(["cacc"], ["AAAA"], [braking_event(3.0, 10.0)], [0], out, workers=1, progress=False)
    stale = out / "figures" / "fig3_ttc_hist.png"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"\x89PNG\r\n\x1a\nstale")
    mine = out / "figures" / "my_notes.png"
    mine.write_bytes(b"not the report's")
    rep = build_report(out)
    assert rep["figures"] == {} and not stale.exists() and mine.exists()
    md = rep["markdown"]
    assert "## Table 3" not in md and "![" not in md and "## Beyond the paper: stress events" in md
    assert split_sets(pd.read_csv(out / "results.csv"), pd.read_csv(out / "runs.csv"))["runs"].empty
    # the braking starts at step 0: the report says that its first seconds hold the manoeuvre too
    assert "## Beyond the paper: the start-up transient" in md
    assert "1 of these 1 stress events start their manoeuvre inside the window" in md
