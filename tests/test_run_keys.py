"""Run keys by content: a retrained policy or an edited plugin reruns exactly its controller's runs, no key names a
path, and the records of the old key form are adopted where git shows the files were the same."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers.td3 import DEFAULT_POLICY
from akhcfs_sumo.paths import IN_CHECKOUT, REPO_ROOT
from akhcfs_sumo.policy import Policy, save_policy
from akhcfs_sumo.sweep import plan_sweep
from akhcfs_sumo.sweep.legacy import LegacyCheck, blob_id

SRC = Path(__file__).resolve().parents[1] / "src"


def sweep_argv(out: Path, controllers: str, *extra: str) -> list[str]:
    """A small evaluate sweep: 2 events x 2 scenarios x the controllers, 20 steps a run, one worker."""
    return ["evaluate", "--controllers", controllers, "--scenarios", "HAAA,AHAA", "--events", "2", "--max-steps", "20",
            "--workers", "1", "--no-progress", "--no-cases", "--out", str(out), *extra]


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def keys(out: Path) -> dict[tuple[str, str, str], str]:
    """(controller, scenario, event) -> key, from the folder's runs.csv."""
    runs = pd.read_csv(out / "runs.csv")
    return {(r.controller, r.scenario, r.event_id): r.key for r in runs.itertuples()}


def retrain(path: Path, factor: float = 1.05) -> None:
    """Rewrite the policy at ``path`` with other weights and the same training record (a retrain to the same path)."""
    p = Policy(path)
    save_policy(path, [w * factor for w in p.weights], p.biases, p.activation, p.act_low, p.act_high, p.meta)


def test_a_retrained_policy_at_the_same_path_reruns_exactly_its_controllers_runs(tmp_path: Path, capsys):
    pol = tmp_path / "policy.pt"
    shutil.copy(DEFAULT_POLICY, pol)
    out = tmp_path / "o"
    argv = sweep_argv(out, "td3,cacc", "--set", f"policy.path={pol}")
    assert run(capsys, argv)[0] == 0
    before, results = keys(out), pd.read_csv(out / "results.csv")
    assert len(before) == 8
    retrain(pol)  # same path, same training record, other weights
    code, stdout, _ = run(capsys, [*argv, "--dry-run"])
    assert code == 0 and "8 runs of this scope: the run resumes; the files of td3 changed since" in stdout
    assert "4 already done in the folder, to run: 4" in stdout
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and f"8 of 8 runs finished (4 reused from {out}, 4 run now)" in stdout
    after = keys(out)
    assert {k for k in before if before[k] == after[k]} == {k for k in before if k[0] == "cacc"}
    new = pd.read_csv(out / "results.csv")
    td3 = (new["controller"] == "td3").to_numpy()
    assert not new[td3].equals(results[td3])  # the new weights ran
    pd.testing.assert_frame_equal(new[~td3], results[~td3])
    scope = json.loads((out / "scope.json").read_text())
    assert scope["schema"] == 2 and list(scope["inputs"]["td3"]) == [str(pol)] and scope["inputs"]["cacc"] == {}
    assert run(capsys, argv)[1].count("(8 reused from") == 1  # and then everything is reused


def test_no_key_names_a_path(tmp_path: Path, catalogue):
    ev = list(catalogue.subset("test"))[:1]
    copies = [tmp_path / "a" / "mine.pt", tmp_path / "b" / "other.pt"]  # another folder, another name: same bytes
    for c in copies:
        c.parent.mkdir()
        shutil.copy(DEFAULT_POLICY, c)

    def plan(path: str) -> list[str]:
        cfgs = {c: build_config(c, None, [f"policy.path={path}"] if path else []) for c in ("td3", "hcfs", "cacc")}
        p = plan_sweep(["td3", "hcfs", "cacc"], ["HAAA"], ev, [0], cfg_for=cfgs.__getitem__)
        return [t.key for t in p.tasks]

    shipped = plan("")
    assert plan(str(copies[0])) == shipped and plan(str(copies[1])) == shipped
    retrain(copies[1])
    other = plan(str(copies[1]))
    assert [a == b for a, b in zip(other, shipped, strict=True)] == [False, False, True]  # td3, hcfs; not cacc


PLUGIN = '''
from akhcfs_sumo.controllers import register
from akhcfs_sumo.controllers.cacc import CACCController

GAIN = {gain}


@register("mine")
class Mine(CACCController):
    name = "mine"

    def act(self, state, ego):
        return GAIN * super().act(state, ego)
'''


def cli(argv: list[str], pythonpath: Path) -> subprocess.CompletedProcess[str]:
    """``akhcfs argv`` in a fresh process (a plugin edited between two calls is imported anew)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), str(pythonpath)]))
    return subprocess.run([sys.executable, "-m", "akhcfs_sumo.cli", *argv], capture_output=True, text=True,
                          timeout=600, env=env)


@pytest.mark.slow
def test_an_edited_plugin_reruns_exactly_its_controllers_runs(tmp_path: Path):
    mod = tmp_path / "mine_controller.py"
    mod.write_text(PLUGIN.format(gain=1.0))
    out = tmp_path / "o"
    argv = sweep_argv(out, "mine,cacc", "--plugin", "mine_controller")
    p = cli(argv, tmp_path)
    assert p.returncode == 0, p.stderr
    before = keys(out)
    mod.write_text(PLUGIN.format(gain=0.9))
    p = cli(argv, tmp_path)
    assert p.returncode == 0 and f"8 of 8 runs finished (4 reused from {out}, 4 run now)" in p.stdout, p.stdout
    after = keys(out)
    assert {k for k in before if before[k] == after[k]} == {k for k in before if k[0] == "cacc"}
    scope = json.loads((out / "scope.json").read_text())
    assert list(scope["inputs"]["mine"]) == [str(mod.resolve())]


def as_old_key_form(out: Path, commit: str) -> None:
    """Make a folder look written before content keys, by ``commit``: old keys, schema-1 scope.json."""
    sweep = json.loads((out / "sweep.json").read_text())
    cfgs = {c: build_config(c, None, []) for c in sweep["controllers"]}
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE

    cat = load_catalogue(DEFAULT_CATALOGUE)
    plan = plan_sweep(sweep["controllers"], sweep["scenarios"], [cat[i] for i in sweep["event_ids"]], [0],
                      cfg_for=cfgs.__getitem__, max_steps=sweep["max_steps"])
    for t in plan.tasks:
        assert t.legacy_key is not None
        rec = json.loads((out / "runs" / f"{t.key}.json").read_text())
        rec.update(key=t.legacy_key, config_hash=(plan.legacy_hash or {})[t.controller])
        rec["info"]["code_version"] = commit
        (out / "runs" / f"{t.legacy_key}.json").write_text(json.dumps(rec))
        (out / "runs" / f"{t.key}.json").unlink()
    scope = json.loads((out / "scope.json").read_text())
    scope.update(schema=1, config_hash=plan.legacy_hash)
    for k in ("setup_hash", "inputs"):
        scope.pop(k)
    (out / "scope.json").write_text(json.dumps(scope))


def head_commit() -> str:
    return subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()


@pytest.mark.skipif(not IN_CHECKOUT or not (REPO_ROOT / ".git").exists(), reason="needs a git checkout")
def test_records_of_the_old_key_form_are_adopted_when_git_shows_the_same_files(tmp_path: Path, capsys):
    if LegacyCheck()._committed(head_commit(), "controllers/td3_policy.pt") != blob_id(DEFAULT_POLICY.read_bytes()):
        pytest.skip("the shipped policy differs from the committed one in this checkout")
    out = tmp_path / "o"
    argv = sweep_argv(out, "td3,cacc")
    assert run(capsys, argv)[0] == 0
    results, first = (out / "results.csv").read_bytes(), keys(out)
    as_old_key_form(out, head_commit())
    code, stdout, _ = run(capsys, [*argv, "--dry-run"])
    assert code == 0 and "8 already done in the folder, to run: 0" in stdout and "the run resumes" in stdout
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and "(8 reused from" in stdout and "8 of the reused runs had the key of an earlier" in stdout
    assert (out / "results.csv").read_bytes() == results and keys(out) == first
    assert sorted(p.stem for p in (out / "runs").glob("*.json")) == sorted(first.values())  # old files moved
    assert json.loads((out / "scope.json").read_text())["schema"] == 2
    # written by a dirty version: the policy's runs cannot be shown to be the same and run again; CACC's are
    as_old_key_form(out, head_commit() + "-dirty")
    code, stdout, _ = run(capsys, argv)
    assert code == 0 and "(4 reused from" in stdout and "4 run now" in stdout
    assert (out / "results.csv").read_bytes() == results and keys(out) == first


def test_legacy_check_needs_the_committed_bytes(tmp_path: Path):
    from akhcfs_sumo.sweep.keys import Input

    f = tmp_path / "x.pt"
    f.write_bytes(b"abc")
    ok = LegacyCheck(use_git=False)
    assert ok.verified({"info": {"code_version": "0123456789ab"}}, [])  # reads no file: nothing to show
    assert not ok.verified({"info": {"code_version": "0123456789ab"}}, [Input("policy", f, "d")])  # no git
    check = LegacyCheck(root=tmp_path, use_git=True)
    assert not check.verified({"info": {"code_version": "0123456789ab-dirty"}}, [Input("policy", f, "d")])
    assert not check.verified({"info": {}}, [Input("policy", f, "d")])
    assert blob_id(b"abc") == "f2ba8f84ab5c1bce84a7b441cb1959cfc7093b7f"  # git hash-object of "abc"


def test_files_a_controller_names_are_in_its_key(tmp_path: Path, cfg):
    from akhcfs_sumo.controllers.cacc import CACCController
    from akhcfs_sumo.sweep.keys import content_hash, controller_inputs

    table = tmp_path / "table.bin"
    table.write_bytes(b"one")

    class WithTable(CACCController):
        name = "with_table"

        def input_files(self) -> list[Path]:
            return [table]

    ctl = WithTable(cfg)
    inputs = controller_inputs(ctl, "with_table")
    assert [(i.role, i.path) for i in inputs] == [("code", Path(__file__).resolve()), ("file", table.resolve())]
    before = content_hash(cfg, ctl.describe(), {}, inputs)
    table.write_bytes(b"two")
    assert content_hash(cfg, ctl.describe(), {}, controller_inputs(ctl, "with_table")) != before
    assert controller_inputs(CACCController(cfg), "cacc") == []  # the package's own code: no input
