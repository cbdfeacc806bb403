"""Results that never mix (issue 12 items 2 and 4): the scope of a results folder, its refusal, --force, --dry-run.

A folder records its scope (``scope.json``); the same command resumes and says how many runs it reused, another
scope is refused with one line naming each difference (exit 2, nothing changed), ``--force`` replaces the folder's
runs, default names say the scope, ``compare`` warns when scopes differ, and ``--dry-run`` prints the plan
(runs, already done, folder, scope) and writes nothing.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.paths import RESULTS_DIR

EXP = ["experiment", "--no-progress"]


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code, _, err = run(capsys, argv)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("akhcfs: error:"), (code, err)
    return lines[0]


def files(folder: Path) -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` with its mtime and size (what 'nothing changed' compares)."""
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in sorted(folder.rglob("*")) if p.is_file()}


def dry_run_folder(capsys: pytest.CaptureFixture[str], argv: list[str]) -> Path:
    """The folder ``argv --dry-run`` names (the default name of that scope); checks it was not created."""
    code, out, _ = run(capsys, [*argv, "--dry-run"])
    assert code == 0, out
    m = re.search(r"^  folder: (.+?) \(", out, re.M)
    assert m, out
    folder = Path(m.group(1))
    assert not folder.exists(), folder
    return folder


def one_event_csv(path: Path, event_id: str = "mine:1") -> Path:
    rows = ["event_id,t,x,v"] + [f"{event_id},{k * 0.1:.1f},{k * 1.0:.1f},10" for k in range(300)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_default_names_say_the_scope(tmp_path: Path, capsys):
    def name(*args: str, command: str = "experiment") -> str:
        folder = dry_run_folder(capsys, [command, *args])
        assert folder.parent == RESULTS_DIR
        return folder.name

    assert name() == "cacc_HAAA"  # every test event of the shipped catalogue, defaults, seed 0
    assert name("--events", "1000") == "cacc_HAAA"  # more than the split has: the whole split, the same scope
    assert name("--events", "3") == "cacc_HAAA_3ev"
    assert name("--data", str(one_event_csv(tmp_path / "mine.csv")), "--split", "all") == "cacc_HAAA_mine"
    assert name("--split", "train", "--events", "2") == "cacc_HAAA_train_2ev"
    assert name("--split", "all") == "cacc_HAAA_allevents"
    assert name("--seed", "2", "--events", "1") == "cacc_HAAA_1ev_s2"
    assert re.fullmatch(r"cacc_HAAA_1ev-[0-9a-f]{6}", name("--event-id", "emd:101-92:0"))
    cfg = name("--events", "1", "--set", "reward.x_max=80")
    assert re.fullmatch(r"cacc_HAAA_1ev_cfg[0-9a-f]{6}", cfg)
    assert name("--controller", "td3", "--events", "1", "--set", "reward.x_max=80") == "td3" + cfg[4:]
    assert name("--events", "1", "--set", "reward.x_max=100") == "cacc_HAAA_1ev"  # the default value: no change
    assert re.fullmatch(r"akhcfs_HAAA_1ev_opt[0-9a-f]{6}",
                        name("--controller", "akhcfs", "--events", "1", "--controller-set", "horizon=10"))
    assert name("--scenario", "all", "--events", "1") == "cacc_all_1ev"
    assert name("--scenario", "all", "--followers", "3", "--events", "1") == "cacc_all3_1ev"
    assert name("--scenario", "HAAA,AHAA", "--events", "1") == "cacc_HAAA-AHAA_1ev"
    assert name("--events", "3", command="evaluate") == "evaluation_3ev"
    assert name("--controllers", "cacc", "--scenarios", "HAAA", "--events", "2", "--stress", "--max-steps", "5",
                "--seeds", "0-2", command="evaluate") == "evaluation_cacc_HAAA_2ev_stress_m5_s0-2"
    assert name("--controllers", "cacc", "--scenarios", "HAAA", "--stress-only",
                command="evaluate") == "evaluation_cacc_HAAA_stressonly"
    assert name("--events", "3", "--max-steps", "5", "--no-energy", command="evaluate") == "evaluation_3ev_m5_noenergy"


def test_rerun_of_the_same_scope_resumes_and_says_what_it_reused(tmp_path: Path, capsys):
    out = tmp_path / "o"
    argv = [*EXP, "--events", "2", "--out", str(out)]
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and "cacc: 2 runs in HAAA" in stdout
    scope = json.loads((out / "scope.json").read_text())
    assert scope["event_ids"] and len(scope["event_ids"]) == 2 and scope["split"] == "test" and scope["seeds"] == [0]
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and f"cacc: 2 runs (2 reused from {out}, 0 run now) in HAAA" in stdout
    assert json.loads((out / "run.json").read_text())["n_resumed"] == 2


def test_another_scope_is_refused_with_the_difference_then_force_replaces(tmp_path: Path, capsys):
    out = tmp_path / "o"
    assert run(capsys, [*EXP, "--events", "2", "--out", str(out)])[0] == 0
    before = files(out)
    line = error_line(capsys, [*EXP, "--events", "3", "--out", str(out)])
    assert line == (
        f"akhcfs: error: {out} holds 2 runs of cacc on HAAA: 2 of the 143 events of split test (--events 2), data "
        "data/catalogue (3edec4061a19), seed 0, default config; this run differs in events: 3 of the 143 events of "
        "split test (--events 3) instead of 2 (--events 2): use --force to replace them, or another --out for a "
        "new folder")
    line = error_line(capsys, [*EXP, "--events", "2", "--out", str(out), "--seed", "1", "--set", "reward.x_max=80"])
    assert "differs in seeds: 1 instead of 0; config: reward.x_max=80.0 instead of the defaults:" in line
    line = error_line(capsys, [*EXP, "--events", "2", "--out", str(out), "--controller", "td3"])
    assert "controllers: td3 instead of cacc" in line
    line = error_line(capsys, [*EXP, "--out", str(out), "--data", str(one_event_csv(tmp_path / "mine.csv")),
                               "--split", "all"])
    assert re.search(rf"data: {re.escape(str(tmp_path))}/mine.csv \([0-9a-f]{{12}}\) instead of data/catalogue "
                     r"\(3edec4061a19\)", line), line
    assert files(out) == before  # nothing changed by a refused run

    code, stdout, _ = run(capsys, [*EXP, "--events", "3", "--out", str(out), "--force"])
    assert code == 0 and "cacc: 3 runs in HAAA" in stdout and "reused" not in stdout  # every run ran again
    assert len(list((out / "runs").glob("*.json"))) == 3
    assert len(json.loads((out / "scope.json").read_text())["event_ids"]) == 3
    assert json.loads((out / "run.json").read_text())["n_resumed"] == 0


def test_refusal_under_a_given_name_suggests_the_scoped_default_name(capsys):
    name = "scope_test_named"
    assert run(capsys, [*EXP, "--events", "1", "--name", name])[0] == 0
    line = error_line(capsys, [*EXP, "--events", "2", "--name", name])
    assert f"{RESULTS_DIR / name} holds 1 run" in line
    assert line.endswith("use --force to replace them, or --name cacc_HAAA_2ev for a new folder")


def test_a_folder_without_scope_json_is_recognised_from_run_json(tmp_path: Path, capsys):
    out = tmp_path / "old"
    assert run(capsys, [*EXP, "--events", "1", "--out", str(out)])[0] == 0
    (out / "scope.json").unlink()  # as written before scope.json existed (run.json has the same keys as then)
    line = error_line(capsys, [*EXP, "--events", "2", "--out", str(out)])
    assert "holds 1 run of cacc on HAAA: 1 of the 143 events" not in line  # the old run.json knows no split size
    assert f"{out} holds 1 run of cacc on HAAA: 1 event of split test" in line and "events: 2 of the 143" in line
    code, stdout, _ = run(capsys, [*EXP, "--events", "1", "--out", str(out)])
    assert code == 0 and "(1 reused from" in stdout and (out / "scope.json").is_file()  # adopted


def test_a_folder_of_no_recorded_scope_or_without_runs_is_taken(tmp_path: Path, capsys):
    out = tmp_path / "o"
    assert run(capsys, [*EXP, "--events", "1", "--out", str(out)])[0] == 0
    for f in ("scope.json", "run.json"):
        (out / f).unlink()
    code, stdout, _ = run(capsys, [*EXP, "--events", "1", "--out", str(out)])
    assert code == 0 and "(1 reused from" in stdout  # the records' keys still say which run they are
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "scope.json").write_text((out / "scope.json").read_text())
    code, stdout, _ = run(capsys, [*EXP, "--events", "1", "--seed", "3", "--out", str(empty), "--dry-run"])
    assert code == 0 and "holds another scope but no run: the run takes it over" in stdout
    assert run(capsys, [*EXP, "--events", "1", "--seed", "3", "--out", str(empty)])[0] == 0
    assert json.loads((empty / "scope.json").read_text())["seeds"] == [3]


def test_dry_run_prints_the_plan_and_writes_nothing(tmp_path: Path, capsys):
    out = tmp_path / "o"
    code, stdout, _ = run(capsys, [*EXP, "--scenario", "HAAA,AHAA", "--events", "1", "--out", str(out), "--dry-run"])
    assert code == 0 and not out.exists()
    assert stdout.splitlines() == [
        "akhcfs experiment --dry-run: nothing is run or written",
        "  runs:   2 (2 scenarios x 1 event); 0 already done in the folder, to run: 2",
        f"  folder: {out} (new folder)",
        "  scope:  cacc on HAAA,AHAA: 1 of the 143 events of split test (--events 1), data data/catalogue "
        "(3edec4061a19), seed 0, default config"]
    assert run(capsys, [*EXP, "--scenario", "HAAA", "--events", "1", "--out", str(out)])[0] == 0
    before = files(out)
    code, stdout, _ = run(capsys, [*EXP, "--scenario", "HAAA,AHAA", "--events", "1", "--out", str(out),
                                   "--dry-run"])
    assert code == 0 and "2 (2 scenarios x 1 event); 1 already done in the folder, to run: none (refused)" in stdout
    assert "holds 1 run of another scope: the run is refused without --force" in stdout
    assert re.search(r"^  refused: .* holds 1 run of cacc on HAAA: .*differs in scenarios: HAAA,AHAA instead "
                     r"of HAAA: use --force", stdout, re.M), stdout
    code, stdout, _ = run(capsys, [*EXP, "--scenario", "HAAA,AHAA", "--events", "1", "--out", str(out),
                                   "--dry-run", "--force"])
    assert code == 0 and "to run: 2" in stdout and "--force removes them and every run runs again" in stdout
    code, stdout, _ = run(capsys, [*EXP, "--scenario", "HAAA", "--events", "1", "--out", str(out), "--dry-run"])
    assert code == 0 and "1 already done in the folder, to run: 0" in stdout and "the run resumes" in stdout
    assert files(out) == before


def test_evaluate_scope_dry_run_refusal_force_and_reused(tmp_path: Path, capsys):
    out = tmp_path / "ev"
    base = ["evaluate", "--controllers", "cacc", "--scenarios", "HAAA", "--max-steps", "20", "--workers", "1",
            "--no-progress", "--out", str(out)]
    code, stdout, _ = run(capsys, [*base, "--events", "2", "--dry-run"])
    assert code == 0 and not out.exists()
    assert "  runs:   2 (1 controller x 1 scenario x 2 events x 1 seed" in stdout and "to run: 2" in stdout
    assert "at most 20 steps a run" in stdout
    assert run(capsys, [*base, "--events", "2"])[0] == 0
    code, stdout, _ = run(capsys, [*base, "--events", "2"])
    assert code == 0 and f"evaluate: 2 of 2 runs finished (2 reused from {out}, 0 run now)" in stdout
    before = files(out)
    line = error_line(capsys, [*base, "--events", "3"])
    assert "differs in events: 3 of the 143 events of split test (--events 3) instead of 2 (--events 2)" in line
    line = error_line(capsys, [*EXP, "--events", "2", "--scenario", "HAAA", "--out", str(out)])
    assert "command: akhcfs experiment instead of akhcfs evaluate" in line and "step limit: none instead of 20" in line
    assert files(out) == before
    assert "energy" not in json.loads((out / "scope.json").read_text())  # on: scope.json as before the option
    line = error_line(capsys, [*base, "--events", "2", "--no-energy"])
    assert "energy: off (--no-energy) instead of on" in line
    assert files(out) == before
    code, stdout, _ = run(capsys, [*base, "--events", "1", "--force"])
    assert code == 0 and "evaluate: 1 of 1 runs finished," in stdout
    assert len(list((out / "runs").glob("*.json"))) == 1


def test_compare_warns_once_per_differing_scope_element(tmp_path: Path, capsys):
    a, b, c = tmp_path / "cacc", tmp_path / "td3", tmp_path / "td3s"
    assert run(capsys, [*EXP, "--events", "1", "--out", str(a)])[0] == 0
    assert run(capsys, [*EXP, "--events", "1", "--controller", "td3", "--out", str(b)])[0] == 0
    assert run(capsys, [*EXP, "--events", "2", "--controller", "td3", "--seed", "1", "--set", "reward.x_max=80",
                        "--out", str(c)])[0] == 0
    code, stdout, err = run(capsys, ["compare", str(a), str(b)])
    assert code == 0 and err == "" and "| cacc" in stdout  # the same scope, other controllers: no warning
    (b / "scope.json").unlink()  # a folder from before scope.json: what its run.json records is compared
    assert run(capsys, ["compare", str(a), str(b)])[2] == ""
    code, stdout, err = run(capsys, ["compare", str(a), str(c)])
    assert code == 0 and "| cacc" in stdout and "| td3" in stdout  # the table all the same
    assert err.splitlines() == [
        f"akhcfs compare: warning: the folders differ in events: 1 of the 143 events of split test (--events 1) in "
        f"{a}; 2 of the 143 events of split test (--events 2) in {c}",
        f"akhcfs compare: warning: the folders differ in seeds: 0 in {a}; 1 in {c}",
        f"akhcfs compare: warning: the folders differ in config: default config in {a}; config reward.x_max=80.0 "
        f"in {c}"]


def test_controller_options_are_in_the_key_and_the_old_key_form_is_kept_for_adoption(catalogue):
    from akhcfs_sumo.config import config_hash, digest_dict
    from akhcfs_sumo.controllers.td3 import DEFAULT_POLICY
    from akhcfs_sumo.sweep import plan_sweep, task_key

    ev = list(catalogue.subset("test"))[:1]
    plain = plan_sweep(["td3"], ["HAAA"], ev, [0])
    t = plain.tasks[0]
    # the configuration as those versions hashed it (settings added since, at their neutral value, left out)
    legacy = config_hash({"config": digest_dict(t.cfg), "controller": plain.describe["td3"]})
    assert t.legacy_key == task_key("td3", "HAAA", ev[0], 0, legacy)  # the key of the versions before content keys
    assert t.config_hash != legacy and t.key == task_key("td3", "HAAA", ev[0], 0, t.config_hash)
    # the same policy file by option: the same description, yet the option is part of the key
    opt = plan_sweep(["td3"], ["HAAA"], ev, [0], controller_options={"td3": {"policy_path": str(DEFAULT_POLICY)}})
    assert opt.describe == plain.describe and opt.tasks[0].key != t.key
