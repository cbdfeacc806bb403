"""``akhcfs study`` (issue 10): the statistics on known tables, and the whole ``--quick`` study end to end.

The end-to-end tests run the quick study once (one seed + the policy_delay 500 training, 3000 transitions each,
3 test events x 3 scenarios; about a minute) and check the tables against the sweeps' own runs.csv, the policy
selection against the trainings' logs, the provenance, the resume (a rerun trains and simulates nothing and writes
the same tables) and the scope refusal.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.stats import EventBootstrap, controller_row, rescue_row
from akhcfs_sumo.study.plan import PEER_RULE, StudySettings, at_least_as_good, snapshots, train_config, training_specs
from akhcfs_sumo.study.render import overall_text
from akhcfs_sumo.study.stats import check_tables, peer_tests
from akhcfs_sumo.study.verdict import CLAIMS, OVERALL, check_verdict


def _runs(controller: str, collisions: dict[tuple[str, str], bool]) -> pd.DataFrame:
    return pd.DataFrame([{"controller": controller, "event_id": e, "scenario": s, "seed": 0, "collision": c}
                         for (e, s), c in collisions.items()])


def test_bootstrap_counts_and_intervals():
    boot = EventBootstrap(["a", "b", "c", "d"], n_boot=500, seed=1)
    assert boot.weights.shape == (500, 4) and np.all(boot.weights.sum(axis=1) == 4)
    est = boot.count(np.array([0.0, 0.0, 0.0, 0.0]))
    assert (est.value, est.lo, est.hi) == (0.0, 0.0, 0.0)
    est = boot.count(np.array([1.0, 1.0, 1.0, 1.0]))  # every event alike: no uncertainty
    assert (est.value, est.lo, est.hi) == (4.0, 4.0, 4.0)
    est = boot.count(np.array([3.0, 0.0, 0.0, 0.0]))
    assert est.value == 3.0 and est.lo == 0.0 and est.hi >= 6.0
    again = EventBootstrap(["a", "b", "c", "d"], n_boot=500, seed=1)  # a fixed seed: the same draws
    assert np.array_equal(again.weights, boot.weights)
    m = boot.mean(np.array([2.0, 4.0, 0.0, 0.0]), np.array([1.0, 1.0, 0.0, 0.0]))
    assert m.value == pytest.approx(3.0) and 2.0 <= m.lo <= 3.0 <= m.hi <= 4.0


def test_rescue_counts_are_paired_per_run():
    scen = ["HAAA", "AAAA"]
    td3 = {("a", "HAAA"): True, ("a", "AAAA"): True, ("b", "HAAA"): False, ("b", "AAAA"): True,
           ("c", "HAAA"): False, ("c", "AAAA"): False}
    hyb = {("a", "HAAA"): False, ("a", "AAAA"): True, ("b", "HAAA"): True, ("b", "AAAA"): False,
           ("c", "HAAA"): False, ("c", "AAAA"): False}
    runs = pd.concat([_runs("td3", td3), _runs("akhcfs", hyb)])
    boot = EventBootstrap(["a", "b", "c"], n_boot=300)
    r = rescue_row(boot, runs, "akhcfs")
    assert (r["pairs"], r["td3_collisions"], r["hybrid_collisions"], r["both"]) == (6, 3, 2, 1)
    assert (r["rescued"], r["harmed"], r["net"]) == (2, 1, -1)
    assert r["rescued_lo"] <= 2 <= r["rescued_hi"] and r["rescued_share"] == pytest.approx(2 / 3)
    # a run only one of the two finished is not paired
    runs2 = runs[~((runs["controller"] == "akhcfs") & (runs["event_id"] == "a") & (runs["scenario"] == scen[0]))]
    r2 = rescue_row(boot, runs2, "akhcfs")
    assert (r2["pairs"], r2["td3_collisions"], r2["rescued"]) == (5, 2, 1)
    res = pd.DataFrame([{"controller": "akhcfs", "event_id": e, "kind": k, "mean_ttc": t, "mean_abs_jerk": 1.0,
                         "mean_speed": 10.0} for e, k, t in (("a", "A", 1.0), ("a", "H", 9.0), ("b", "A", math.nan),
                                                             ("c", "A", 2.0))])
    row = controller_row(boot, runs, res, "akhcfs")
    assert row["runs"] == 6 and row["collisions"] == 2
    assert row["mean_ttc"] == pytest.approx(1.5) and row["n_mean_ttc"] == 2  # AVs only, NaN left out
    assert row["mean_speed"] == row["mean_speed_lo"] == row["mean_speed_hi"] == 10.0


def test_check_tables_finds_inconsistencies():
    spec = pd.DataFrame([{"policy": "p", "controller": "td3", "runs": 5, "collisions": 7, "collisions_lo": 0,
                          "collisions_hi": 9, **{f"{m}{s}": 1.0 for m in ("mean_ttc", "mean_abs_jerk", "mean_speed")
                                                 for s in ("", "_lo", "_hi")}}])
    rescue = pd.DataFrame([{"policy": "p", "hybrid": "hcfs", "td3_collisions": 2, "hybrid_collisions": 1, "both": 1,
                            "rescued": 3, "harmed": 0, "net": -3, **{f"{m}{s}": v for m, v in (
                                ("rescued", 3), ("harmed", 0), ("net", -3)) for s in ("_lo", "_hi")}}])
    bad = check_tables(spec, rescue)
    assert any("7 collisions in 5 runs" in b for b in bad) and any("exceed" in b for b in bad)


def test_training_specs():
    specs = training_specs(StudySettings(seeds=(3, 1)))
    assert [(s.name, s.seed, s.agent) for s in specs] == [("s3", 3, "td3"), ("s1", 1, "td3"), ("d500", 3, "td3"),
                                                          ("sb3_s3", 3, "sb3"), ("sb3_s1", 1, "sb3")]
    assert specs[2].overrides == ("td3.policy_delay=500",) and specs[3].overrides == ()
    assert [s.name for s in training_specs(StudySettings(seeds=(3, 1), peer=False))] == ["s3", "s1", "d500"]
    assert StudySettings(quick=True).scope()["scenarios"] == ["HHHA", "AHHH", "AAAA"]
    # the peer is not part of the scope: a folder may gain it, as it may gain seeds
    assert StudySettings(peer=False).scope() == StudySettings(peer_hybrids=True).scope()
    # energy is: off is another scope, on is the scope of the folders written before the option
    assert "energy" not in StudySettings().scope() and StudySettings(energy=False).scope()["energy"] is False
    assert train_config(StudySettings(), specs[3]).agent == "sb3" and train_config(StudySettings(), specs[0]).agent \
        == "td3"
    assert at_least_as_good((1, -50.0), (2, -10.0)) and at_least_as_good((1, -10.0), (1, -10.0))
    assert not at_least_as_good((1, -11.0), (1, -10.0)) and not at_least_as_good((3, 0.0), (2, -99.0))
    assert at_least_as_good((math.nan, 0.0), (1, 0.0)) is None


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "q"
    # without the peer: test_quick_study_gains_the_peer (the last test of this module) adds it to this folder
    code = main(["study", "--quick", "--seeds", "0", "--out", str(out), "--workers", "2", "--no-progress",
                 "--no-peer"])
    assert code == 0
    return out


@pytest.mark.slow
def test_quick_study_tables_are_consistent(quick_study):
    out = quick_study
    spec = pd.read_csv(out / "spectrum.csv", keep_default_na=False, na_values=[""])
    rescue = pd.read_csv(out / "rescue.csv", keep_default_na=False, na_values=[""])
    names = [f"{t}_{k}" for t in ("s0", "d500") for k in ("best", "mid", "last")]
    assert list(dict.fromkeys(spec["policy"])) == [*names, "cacc", "cacc_literal"]
    assert all((out / "policies" / f"{n}.pt").is_file() for n in names)
    assert set(spec["runs"]) == {9}  # 3 events x 3 scenarios for every controller
    spec["same_as"] = spec["same_as"].fillna("")
    rescue["same_as"] = rescue["same_as"].fillna("")
    assert check_tables(spec, rescue) == []
    for _, r in spec.iterrows():
        assert 0 <= r["collisions"] <= r["runs"]
        assert r["collisions_lo"] <= r["collisions"] <= r["collisions_hi"]
    for _, r in rescue.iterrows():
        assert r["rescued"] <= r["td3_collisions"] and r["harmed"] <= r["hybrid_collisions"]
        assert r["td3_collisions"] - r["rescued"] + r["harmed"] == r["hybrid_collisions"]
        assert r["rescued_lo"] <= r["rescued"] <= r["rescued_hi"] and r["harmed_lo"] <= r["harmed"] <= r["harmed_hi"]
    # against the sweeps' own runs.csv: the counts and the pairing
    for name in names:
        row = spec[spec["policy"] == name].iloc[0]
        runs = pd.read_csv(out / "eval" / (row["same_as"] or name) / "runs.csv")
        by = runs.pivot_table(index=["event_id", "scenario"], columns="controller", values="collision",
                              aggfunc="first").astype(bool)
        for c in ("td3", "hcfs", "akhcfs"):
            got = spec[(spec["policy"] == name) & (spec["controller"] == c)]["collisions"].item()
            assert got == int(by[c].sum())
        for h in ("hcfs", "akhcfs"):
            r = rescue[(rescue["policy"] == name) & (rescue["hybrid"] == h)].iloc[0]
            assert r["rescued"] == int((by["td3"] & ~by[h]).sum()) and r["harmed"] == int((~by["td3"] & by[h]).sum())
    cacc = spec[spec["controller"] == "cacc"]
    assert list(cacc["policy"]) == ["cacc", "cacc_literal"]
    lit = json.loads((out / "eval" / "cacc_literal" / "sweep.json").read_text())
    assert lit["configs"]["cacc"]["cacc"]["standstill_gap"] == 0.0
    md = (out / "study.md").read_text()
    assert "Selection rules" in md and "s0_best" in md and (out / "hybrid_vs_td3.png").stat().st_size > 10_000
    # the verdict: every claim on every distinct policy, consistent with its rules and rescue.csv, as on the page
    verdict = pd.read_csv(out / "verdict.csv")
    assert check_verdict(verdict, rescue) == []
    distinct = [n for n in names if not spec[spec["policy"] == n]["same_as"].iloc[0]]
    assert list(dict.fromkeys(verdict["policy"])) == [OVERALL, *distinct]
    assert list(dict.fromkeys(verdict["claim"])) == [c.key for c in CLAIMS]
    section = md[md.index("## Verdict: the paper's claims"):md.index("## Collisions")]
    for c in CLAIMS:
        g = verdict[verdict["claim"] == c.key]
        row = next(x for x in section.splitlines() if x.startswith("| " + c.statement.replace("|", "\\|") + " |"))
        cells = [x.strip() for x in re.split(r"(?<!\\)\|", row)[1:-1]]
        assert cells[1] == overall_text(g.iloc[0]) and len(cells) == 2 + len(distinct)
        assert [x.split(":")[0] for x in cells[2:]] == list(g["verdict"].iloc[1:])


@pytest.mark.slow
def test_quick_study_policy_selection_and_provenance(quick_study):
    out = quick_study
    spec = pd.read_csv(out / "spectrum.csv")
    for t in ("s0", "d500"):
        log = pd.read_csv(out / "train" / t / "train_log.csv")
        best = log.sort_values(["eval_collisions", "eval_mean_return"], ascending=[True, False], kind="stable").iloc[0]
        rows = spec[(spec["training"] == t) & (spec["controller"] == "td3")].set_index("kind")
        assert rows.loc["best", "env_steps"] == best["env_steps"]
        assert rows.loc["best", "heldback_collisions"] == log["eval_collisions"].min()
        steps = sorted(snapshots(out / "train" / t))
        assert rows.loc["last", "env_steps"] == steps[-1]
        assert rows.loc["mid", "env_steps"] == min(steps, key=lambda s: (abs(s - 1500), s))
    rec = json.loads((out / "study.json").read_text())
    assert rec["status"] == "complete" and rec["code_version"] and rec["data_version"]
    assert rec["settings"]["seeds"] == [0] and rec["scope"]["quick"] is True
    assert set(rec["walls"]) == {"train", "policies", "evaluate", "analyse", "total"}
    assert [t["policy_delay"] for t in rec["trainings"]] == [2, 500]
    td3 = json.loads((out / "eval" / "s0_best" / "sweep.json").read_text())
    assert td3["configs"]["akhcfs"]["policy"]["path"] == str((out / "policies" / "s0_best.pt").resolve())
    assert td3["n_events"] == 3 and len(td3["scenarios"]) == 3


@pytest.mark.slow
def test_quick_study_resumes_and_refuses_another_scope(quick_study, capsys):
    out = quick_study
    before = (out / "spectrum.csv").read_text()
    assert main(["study", "--quick", "--seeds", "0", "--out", str(out), "--workers", "2", "--no-progress",
                 "--no-peer"]) == 0
    rec = json.loads((out / "study.json").read_text())
    assert all(t["skipped"] for t in rec["trainings"])
    assert all(s["n_run_now"] == 0 for s in rec["sweeps"].values())
    assert (out / "spectrum.csv").read_text() == before and len(rec["history"]) == 2
    md = (out / "study.md").read_text()
    line = next(x for x in md.splitlines() if x.startswith("Completed invocations"))
    assert [h["started"] in line for h in rec["history"]] == [True, True]  # the first invocation's time stays
    capsys.readouterr()
    assert main(["study", "--quick", "--steps", "2000", "--seeds", "0", "--out", str(out)]) == 2
    assert "another scope" in capsys.readouterr().err


@pytest.mark.slow
def test_quick_study_extension_and_diagnosis(quick_study):
    """AK-HCFS+SF across the quick study's policies: its counts from its own and the study's runs; then resumed."""
    import pandas as pd

    out = quick_study
    assert main(["study", "--extension", "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    info = json.loads((out / "study.json").read_text())
    distinct = [p["name"] for p in info["policies"] if not p["same_as"] and p["agent"] == "td3"]
    table = pd.read_csv(out / "extension" / "extension.csv")
    assert list(table["policy"]) == distinct
    for r in table.itertuples():
        base = pd.read_csv(out / "eval" / r.policy / "runs.csv")
        sf = pd.read_csv(out / "extension" / r.policy / "runs.csv")
        assert set(sf["controller"]) == {"akhcfs_sf"} and len(sf) == r.pairs
        td3 = base[base["controller"] == "td3"].set_index(["scenario", "event_id"])["collision"].astype(bool)
        hyb = sf.set_index(["scenario", "event_id"])["collision"].astype(bool)
        assert r.td3_collisions == td3.sum() and r.sf_collisions == hyb.sum()
        assert r.sf_rescued == (td3 & ~hyb.reindex(td3.index)).sum()
        assert r.sf_harmed == (~td3 & hyb.reindex(td3.index)).sum()
        assert r.sf_vs_td3.split(" ")[0] in {"reproduced", "not", "untestable", "inconclusive"}
    md = (out / "extension" / "extension.md").read_text()
    assert "not the paper's algorithm" in md and f"over the {len(table)} policies" in md
    assert main(["study", "--extension", "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    assert json.loads((out / "extension" / "extension.json").read_text())["n_runs_now"] == 0  # all reused
    assert main(["study", "--extension", "--policies", "no_such_policy", "--out", str(out), "--no-progress"]) == 2
    assert main(["study", "--extension", "--policies", distinct[0], "--out", str(out), "--no-progress"]) == 0
    assert f"Only 1 of the study's {len(distinct)} distinct" in (out / "extension" / "extension.md").read_text()
    assert main(["study", "--diagnose", "--out", str(out), "--no-progress"]) == 0
    assert (out / "diagnosis" / "diagnosis.md").read_text().startswith("# Why AK-HCFS fails")


def _files(root):
    """path -> (mtime_ns, size) of every file under ``root``."""
    return {str(p.relative_to(root)): (p.stat().st_mtime_ns, p.stat().st_size) for p in root.rglob("*") if p.is_file()}


@pytest.mark.slow
def test_quick_study_gains_the_peer(quick_study):
    """A folder made without the peer, rerun without --no-peer: nothing done is redone, the peer is added.

    Runs last in this module: it adds the peer (and then the peer's hybrids) to the module's study folder.
    """
    out = quick_study
    old_runs = {n: _files(out / "eval" / n / "runs") for n in ("s0_best", "d500_best", "cacc", "cacc_literal")
                if (out / "eval" / n).is_dir()}
    old_train = {t: ((out / "train" / t / "train.json").read_bytes(), _files(out / "train" / t))
                 for t in ("s0", "d500")}
    old_verdict = (out / "verdict.csv").read_text()
    old_spec = pd.read_csv(out / "spectrum.csv", keep_default_na=False, na_values=[""])
    old_sweeps = json.loads((out / "study.json").read_text())["sweeps"]
    assert main(["study", "--quick", "--seeds", "0", "--out", str(out), "--workers", "2", "--no-progress"]) == 0
    rec = json.loads((out / "study.json").read_text())
    # (a) the folder is accepted, (b) nothing done is redone: trainings skipped and untouched, sweeps run nothing
    tr = {t["name"]: t for t in rec["trainings"]}
    assert list(tr) == ["s0", "d500", "sb3_s0"] and tr["s0"]["skipped"] and tr["d500"]["skipped"]
    assert not tr["sb3_s0"]["skipped"] and tr["sb3_s0"]["agent"] == "sb3"
    for t, (text, files) in old_train.items():
        assert (out / "train" / t / "train.json").read_bytes() == text and _files(out / "train" / t) == files
    for name in old_sweeps:
        assert rec["sweeps"][name]["n_run_now"] == 0, name
    for n, files in old_runs.items():
        assert _files(out / "eval" / n / "runs") == files, n  # no new (or rewritten) run record
    # (c) the peer is trained like s0 (same settings and seed, agent sb3), selected, swept with TD3 alone, analysed
    hp = {t: json.loads((out / "train" / t / "train.json").read_text())["hyperparameters"] for t in ("s0", "sb3_s0")}
    assert hp["sb3_s0"]["train"].pop("agent") == "sb3" and hp["s0"]["train"].pop("agent", "td3") == "td3"
    assert hp["sb3_s0"] == hp["s0"]
    peer_sweeps = [n for n in rec["sweeps"] if n.startswith("sb3_")]
    assert peer_sweeps and all(rec["sweeps"][n]["n_run_now"] == 9 for n in peer_sweeps)
    for n in peer_sweeps:
        assert json.loads((out / "eval" / n / "sweep.json").read_text())["controllers"] == ["td3"]
    spec = pd.read_csv(out / "spectrum.csv", keep_default_na=False, na_values=[""])
    peer_rows = spec[spec["agent"] == "sb3"]
    assert list(dict.fromkeys(peer_rows["policy"])) == ["sb3_s0_best", "sb3_s0_mid", "sb3_s0_last"]
    assert set(peer_rows["controller"]) == {"td3"}
    mine = spec[spec["agent"] != "sb3"].reset_index(drop=True)
    pd.testing.assert_frame_equal(mine, old_spec, check_dtype=False)  # the project's rows as before
    assert (out / "verdict.csv").read_text() == old_verdict  # the verdict is the project's policies'
    peer = pd.read_csv(out / "peer.csv", keep_default_na=False, na_values=[""])
    assert list(peer["kind"]) == ["best", "last"] and list(peer["seed"]) == [0, 0]
    td3 = spec[spec["controller"] == "td3"].set_index("policy")
    for _, r in peer.iterrows():
        for side in ("project", "sb3"):
            name = r[f"{side}_policy"]
            assert name == ("" if side == "project" else "sb3_") + f"s0_{r['kind']}"
            for k in ("heldback_collisions", "heldback_runs", "heldback_return"):
                assert r[f"{side}_{k}"] == pytest.approx(td3.loc[name, k])
            assert r[f"{side}_test_collisions"] == td3.loc[name, "collisions"]
            assert r[f"{side}_test_runs"] == 9
        want = at_least_as_good((r["project_heldback_collisions"], r["project_heldback_return"]),
                                (r["sb3_heldback_collisions"], r["sb3_heldback_return"]))
        assert bool(r["project_at_least_as_good"]) == want
    md = (out / "study.md").read_text()
    section = md[md.index("## The project's TD3 against Stable-Baselines3's"):md.index("## Rescued")]
    assert PEER_RULE in section and "sb3_s0_best" in section
    for kind in ("best", "last"):
        n_yes = int(peer[peer["kind"] == kind]["project_at_least_as_good"].astype(bool).sum())
        assert f"- {kind}: the project's agent is at least as good as Stable-Baselines3's on {n_yes} of 1 seeds" \
            in section
    # the two learners across seeds: peer_tests.csv from peer.csv, and its lines on the page
    tests = pd.read_csv(out / "peer_tests.csv")
    pd.testing.assert_frame_equal(tests, peer_tests(peer), check_dtype=False)
    assert "Across the seeds (added after the study had run" in section
    assert all(f"- {kind}: " in section.split("Across the seeds")[1] for kind in ("best", "last"))
    # --peer-hybrids later: the hybrids join the peer's sweeps, whose TD3 runs are kept
    assert main(["study", "--quick", "--seeds", "0", "--out", str(out), "--workers", "2", "--no-progress",
                 "--peer-hybrids"]) == 0
    rec = json.loads((out / "study.json").read_text())
    assert all(t["skipped"] for t in rec["trainings"])
    for n in peer_sweeps:
        assert rec["sweeps"][n]["n_run_now"] == 18 and rec["sweeps"][n]["n_resumed"] == 9
    rescue = pd.read_csv(out / "rescue.csv", keep_default_na=False, na_values=[""])
    assert set(rescue[rescue["agent"] == "sb3"]["policy"]) == set(peer_rows["policy"])
    assert (out / "verdict.csv").read_text() == old_verdict


@pytest.mark.slow
def test_sigterm_during_parallel_trainings_stops_them_with_checkpoints(tmp_path):
    """SIGTERM reaches only the study's own process: the trainings in its worker processes must save and stop too
    (they went on to their end before), and the same command resumes them."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "study"
    cmd = [sys.executable, "-m", "akhcfs_sumo.cli", "study", "--quick", "--steps", "200000", "--workers", "2",
           "--no-peer", "--no-progress", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert p.stdout is not None
    lines = []
    try:
        for line in p.stdout:
            lines.append(line)
            if "in worker processes" in line:
                break
        deadline = time.time() + 240
        while len(list(out.glob("train/*/tb"))) < 2:  # both trainings in their loop (the log folder is made first)
            assert time.time() < deadline and p.poll() is None, "".join(lines)
            time.sleep(0.5)
        time.sleep(5.0)
    except BaseException:
        p.kill()
        raise
    t0 = time.time()
    try:
        p.send_signal(signal.SIGTERM)
        rest, _ = p.communicate(timeout=120)
    finally:
        p.kill()  # whatever happened above, nothing of it outlives the test
    assert p.returncode == 143, "".join(lines) + rest
    assert time.time() - t0 < 60  # a checkpoint each, not the 200000 transitions
    states = {f.parent.name: json.loads(f.read_text()) for f in sorted(out.glob("train/*/trainer_state.json"))}
    assert sorted(states) == ["s0", "s1"] and all(0 < s["env_steps"] < 200000 for s in states.values()), states
    assert not (out / "train" / "d500").exists()  # queued, never started
    assert not (out / "train" / ".stop").exists()
