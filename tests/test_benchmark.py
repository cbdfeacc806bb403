"""The versioned benchmark suite, ``akhcfs benchmark`` and the score card.

* the committed suite file is exactly what the generator writes from the shipped catalogues and the installation,
  and lists every run of its tracks by a stable id;
* a suite whose data version, configuration digest or SUMO release does not match the installation is refused in
  one line (exit status 2), or, with ``--off-suite``, run with the card marked;
* a smoke benchmark of CACC (2 events per site, 2 scenarios, tracks nominal and stress, TD3 as the reference): every
  number of its card equals what its sweep folders' runs.csv / results.csv give, every interval holds its value;
  a rerun reuses every run and writes the same numbers;
* a controller registered by a plugin module and TD3 with a policy file each get a card.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.paths import CONTROLLERS_DIR, REPO_ROOT
from akhcfs_sumo.report.tables import truthy
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.suite import Run, SuiteError, available_suites, build_suite, load_suite, suite_text, write_suite
from akhcfs_sumo.suite.definition import SITES

SMOKE = ["--events", "2", "--scenarios", "HAAA,AAAA", "--tracks", "nominal,stress", "--reference", "td3",
         "--workers", "2", "--no-progress"]


def test_committed_suite_is_the_generators_output() -> None:
    suite, path = load_suite("cf-v1")
    assert available_suites()["cf-v1"] == path
    assert path.read_text() == suite_text(build_suite("cf-v1")), \
        "cf-v1.json differs from what the generator writes: a change is a new version (akhcfs benchmark --make-suite)"
    scen = mixed_scenarios(4)
    assert suite["scenarios"] == scen and suite["seeds"] == [0]
    n_test = sum(len(suite["sites"][s]["events"]) for s in SITES)
    nominal, stress = suite["tracks"]["nominal"]["runs"], suite["tracks"]["stress"]["runs"]
    assert len(nominal) == len(set(nominal)) == n_test * len(scen)
    assert len(stress) == len(set(stress)) == len(suite["stress"]["events"]) * len(scen)
    assert suite["tracks"]["robust"]["runs"] == [] and suite["tracks"]["robust"]["note"]
    for rid in nominal[:50] + stress[:50]:
        track = "stress" if rid.startswith("stress/") else "nominal"
        assert Run.parse(track, rid).run_id == rid
    assert {Run.parse("stress", r).event_id for r in stress} == {e["id"] for e in suite["stress"]["events"]}


def test_make_suite_command_writes_the_committed_file(tmp_path: Path) -> None:
    assert main(["benchmark", "--make-suite", "cf-v1", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "cf-v1.json").read_bytes() == available_suites()["cf-v1"].read_bytes()


def test_write_suite_refuses_to_change_a_version(tmp_path: Path) -> None:
    path = write_suite("cf-test", tmp_path)
    assert write_suite("cf-test", tmp_path) == path  # the same content again is fine
    path.write_text(path.read_text().replace('"seeds": [0]', '"seeds": [1]'))
    with pytest.raises(SuiteError, match="new suite"):
        write_suite("cf-test", tmp_path)


def _edited_suite(tmp_path: Path, edit: Any) -> Path:
    suite, _ = load_suite("cf-v1")
    edit(suite)
    path = tmp_path / "edited.json"
    path.write_text(suite_text(suite))
    return path


@pytest.mark.parametrize("what,edit,needle", [
    ("data", lambda s: s["sites"]["us101"].update(data_version="0000000000000000"), "us101 data version"),
    ("config", lambda s: s.update(config_digest="0123456789abcdef"), "default configuration digest"),
    ("sumo", lambda s: s.update(sumo="1.27.1"), "the suite needs 1.27.x"),
])
def test_mismatched_suite_is_refused_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str,
                                                 edit: Any, needle: str) -> None:
    path = _edited_suite(tmp_path, edit)
    out = tmp_path / "out"
    rc = main(["benchmark", "--controller", "cacc", "--suite", str(path), "--out", str(out), *SMOKE])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and needle in err and "--off-suite" in err
    assert not out.exists()


def test_run_outside_the_suite_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["benchmark", "--controller", "cacc", "--scenarios", "HAA", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "'HAA' is not in suite cf-v1" in err and len(err.splitlines()) == 1
    rc = main(["benchmark", "--controller", "cacc", "--tracks", "robust", "--out", str(tmp_path)])
    assert rc == 2 and "no runs yet" in capsys.readouterr().err


def test_off_suite_runs_and_marks_the_card(tmp_path: Path) -> None:
    path = _edited_suite(tmp_path, lambda s: s.update(config_digest="0123456789abcdef"))
    rc = main(["benchmark", "--controller", "td3", "--suite", str(path), "--off-suite", "--events", "1",
               "--scenarios", "HAAA", "--tracks", "stress", "--reference", "none",
               "--out", str(tmp_path / "out"), "--no-progress"])
    assert rc == 0
    card = json.loads((tmp_path / "out" / "cf-v1" / "td3" / "card.json").read_text())
    assert card["off_suite"] and "default configuration digest" in card["mismatches"][0]
    assert card["entry"]["reference"] is None and "paired" not in card["tracks"]["stress"]["stress"]
    assert "OFF-SUITE" in (tmp_path / "out" / "cf-v1" / "td3" / "card.md").read_text()


@pytest.fixture(scope="module")
def smoke(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("bench")
    assert main(["benchmark", "--controller", "cacc", "--out", str(out), *SMOKE]) == 0
    entry = out / "cf-v1" / "cacc"
    first = json.loads((entry / "card.json").read_text())
    assert main(["benchmark", "--controller", "cacc", "--out", str(out), *SMOKE]) == 0
    return {"entry": entry, "first": first, "card": json.loads((entry / "card.json").read_text())}


def _close(a: float | None, b: float) -> bool:
    return (a is None and not math.isfinite(b)) or (a is not None and math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12))


def _in_interval(v: dict[str, Any]) -> bool:
    return v["value"] is None or v["lo"] - 1e-9 <= v["value"] <= v["hi"] + 1e-9


def _check_controller(numbers: dict[str, Any], runs: pd.DataFrame, res: pd.DataFrame, c: str, stress: bool) -> None:
    r = runs[runs["controller"] == c]
    col = r["collision"].astype(bool)
    assert numbers["runs"] == len(r) == 2 * 2
    assert numbers["collisions"]["value"] == col.sum()
    assert _close(numbers["collision_rate"]["value"], col.mean())
    if stress:
        av = r["first_follower_avoidable"].map(truthy).astype(bool)
        assert numbers["avoidable_runs"] == av.sum()
        assert numbers["avoidable_collisions"]["value"] == (col & av).sum()
    a = res[(res["controller"] == c) & (res["kind"] == "A")]
    assert numbers["n_avs"] == len(a) == 2 * (3 + 4)  # HAAA and AAAA on 2 events
    for m in ("mean_abs_jerk", "mean_speed", "mean_abs_thw_error", "ss_l2"):
        v = a[m].astype(float)
        assert _close(numbers[m]["value"], v[np.isfinite(v)].mean() if np.isfinite(v).any() else math.nan), m
    for key, mg in (("fuel_g_per_km", "fuel_mg"), ("co2_g_per_km", "co2_mg")):
        assert _close(numbers[key]["value"], a[mg].sum() / a["distance_m"].sum()), key
    for key, m in (("ttc_p5", "mean_ttc"), ("min_gap_p5", "min_gap")):
        v = a[m].astype(float).to_numpy()
        v = v[np.isfinite(v)]
        want = float(np.percentile(v, 5, method="inverted_cdf")) if v.size else math.nan
        assert _close(numbers[key]["value"], want), key
    for key, v in numbers.items():
        if isinstance(v, dict):
            assert _in_interval(v), (key, v)


def _check_paired(paired: dict[str, Any], runs: pd.DataFrame, res: pd.DataFrame) -> None:
    keys = ["event_id", "scenario", "seed"]
    p = runs[runs["controller"] == "td3"][[*keys, "collision"]].merge(
        runs[runs["controller"] == "cacc"][[*keys, "collision"]], on=keys, suffixes=("_ref", "_ent"))
    ref, ent = p["collision_ref"].astype(bool), p["collision_ent"].astype(bool)
    assert paired["pairs"] == len(p)
    assert paired["rescued"]["value"] == (ref & ~ent).sum() and paired["harmed"]["value"] == (~ref & ent).sum()
    assert paired["net"]["value"] == ent.sum() - ref.sum()
    avk = [*keys, "follower"]
    a = res[res["kind"] == "A"]
    q = a[a["controller"] == "td3"][[*avk, "mean_abs_jerk"]].merge(
        a[a["controller"] == "cacc"][[*avk, "mean_abs_jerk"]], on=avk, suffixes=("_ref", "_ent"))
    assert _close(paired["mean_abs_jerk"]["value"], (q["mean_abs_jerk_ent"] - q["mean_abs_jerk_ref"]).mean())
    for k in ("rescued", "harmed", "net", "mean_abs_jerk"):
        assert _in_interval(paired[k])


def test_card_numbers_are_those_of_its_sweep_folders(smoke: dict[str, Any]) -> None:
    card = smoke["card"]
    assert card["suite"] == "cf-v1" and card["partial"] and not card["off_suite"] and card["complete"]
    assert card["subset"] == {"events": "first 2 per site", "scenarios": "HAAA,AAAA"}
    assert card["suite_digest"] and card["code_version"] and card["versions"]["libsumo"].startswith("1.28")
    assert set(card["tracks"]) == {"nominal", "stress"} and list(card["tracks"]["nominal"]) == list(SITES)
    for track, sites in card["tracks"].items():
        for sec in sites.values():
            folder = smoke["entry"] / sec["folder"]
            runs, res = pd.read_csv(folder / "runs.csv"), pd.read_csv(folder / "results.csv")
            assert sec["events"] == 2 and sec["scenarios"] == ["HAAA", "AAAA"]
            _check_controller(sec["entry"], runs, res, "cacc", track == "stress")
            _check_controller(sec["reference"], runs, res, "td3", track == "stress")
            _check_paired(sec["paired"], runs, res)
    md = (smoke["entry"] / "card.md").read_text()
    assert "PARTIAL" in md and all(s in md for s in SITES) and "Paired with `td3`" in md


def test_rerun_reuses_every_run(smoke: dict[str, Any]) -> None:
    for sites in smoke["card"]["tracks"].values():
        for sec in sites.values():
            assert sec["sweep"]["n_resumed"] == sec["sweep"]["n_tasks"] == 2 * 2 * 2
    assert smoke["first"]["runs_reused"] == 0 and smoke["card"]["runs_reused"] == smoke["card"]["runs_total"] == 32
    first, again = smoke["first"]["tracks"], smoke["card"]["tracks"]
    for track in first:
        for site in first[track]:
            for part in ("entry", "reference", "paired"):
                assert first[track][site][part] == again[track][site][part]


PLUGIN = '''
from akhcfs_sumo.controllers import register
from akhcfs_sumo.controllers.cacc import CACCController


@register("gentle")
class Gentle(CACCController):
    name = "gentle"

    def act(self, state, ego):
        return 0.9 * super().act(state, ego)
'''


def test_plugin_and_policy_file_entries_get_cards(tmp_path: Path) -> None:
    (tmp_path / "gentle_controller.py").write_text(PLUGIN)
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT / "src"), str(tmp_path)]))
    small = ["--events", "1", "--scenarios", "AAAA", "--tracks", "stress", "--out", str(out), "--no-progress"]
    p = subprocess.run([sys.executable, "-m", "akhcfs_sumo.cli", "benchmark", "--controller", "gentle", "--plugin",
                        "gentle_controller", *small], capture_output=True, text=True, timeout=600, env=env)
    assert p.returncode == 0, p.stderr
    card = json.loads((out / "cf-v1" / "gentle" / "card.json").read_text())
    assert card["entry"]["plugins"] == ["gentle_controller"] and card["entry"]["reference"] == "cacc"
    assert card["tracks"]["stress"]["stress"]["paired"]["pairs"] == 1
    policy = str(CONTROLLERS_DIR / "td3_policy.pt")
    assert main(["benchmark", "--controller", "td3", "--policy", policy, "--name", "td3_file", *small]) == 0
    card = json.loads((out / "cf-v1" / "td3_file" / "card.json").read_text())
    assert card["entry"]["controller"] == "td3" and card["entry"]["policy"] == "controllers/td3_policy.pt"
    assert card["entry"]["policy_digest"] == hashlib.sha256(Path(policy).read_bytes()).hexdigest()[:16]
