"""A scope inside a folder's reuses its runs and writes its own tables to the folder's view; one writer at a time."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.sweep.lock import LOCK_FILE, FolderBusyError, folder_lock, holder

SRC = Path(__file__).resolve().parents[1] / "src"


def run(capsys: pytest.CaptureFixture[str], argv: list[str]) -> tuple[int, str, str]:
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def files(folder: Path, skip: str = "views") -> dict[str, tuple[int, int]]:
    """Every file under ``folder`` but the views, with its mtime and size."""
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in sorted(folder.rglob("*")) if p.is_file() and skip not in p.relative_to(folder).parts}


def evaluate(out: Path, controllers: str = "td3,cacc", scenarios: str = "HAAA,AHAA", events: str = "2",
             *extra: str) -> list[str]:
    return ["evaluate", "--controllers", controllers, "--scenarios", scenarios, "--events", events, "--max-steps",
            "20", "--workers", "1", "--no-progress", "--out", str(out), *extra]


def test_a_scope_inside_the_folders_reuses_it_and_writes_only_its_view(tmp_path: Path, capsys):
    out = tmp_path / "big"
    assert run(capsys, evaluate(out))[0] == 0  # 2 controllers x 2 scenarios x 2 events
    whole = pd.read_csv(out / "results.csv")
    before = files(out)
    sub = evaluate(out, "cacc", "AHAA", "1")
    code, stdout, _ = run(capsys, [*sub, "--dry-run"])
    view = out / "views" / "evaluation_cacc_AHAA_1ev_m20"
    assert code == 0 and "1 already done in the folder, to run: 0" in stdout
    assert f"holds 8 runs of a larger scope that covers this one: the run reuses what it covers, writes its " \
           f"tables to {view}" in stdout
    code, stdout, _ = run(capsys, sub)
    assert code == 0 and f"evaluate: 1 of 1 runs finished (1 reused from {out}, 0 run now)" in stdout
    assert f"results in {view}/results.csv" in stdout and f"report: akhcfs report --results {view}" in stdout
    assert files(out) == before  # nothing of the folder changed: no record, table, manifest or scope
    part = pd.read_csv(view / "results.csv")
    mine = whole[(whole["controller"] == "cacc") & (whole["scenario"] == "AHAA")
                 & (whole["event_id"] == part["event_id"].iloc[0])].reset_index(drop=True)
    assert len(part) == 4 and set(part["event_id"]) == {whole["event_id"].iloc[0]}
    pd.testing.assert_frame_equal(part, mine)  # exactly the requested runs, the folder's numbers
    assert len(pd.read_csv(view / "runs.csv")) == 1 and json.loads((view / "sweep.json").read_text())["n_tasks"] == 1
    vscope = json.loads((view / "scope.json").read_text())
    assert vscope["controllers"] == ["cacc"] and vscope["view_of"] == str(out)
    assert json.loads((out / "scope.json").read_text())["controllers"] == ["td3", "cacc"]
    # a run the folder lacks (its sweep was interrupted): the sub-scope runs it into the folder's records
    lost = next((out / "runs").glob("cacc_HAAA_*.json"))
    lost.unlink()
    code, stdout, _ = run(capsys, evaluate(out, "cacc", "HAAA,AHAA", "2"))
    assert code == 0 and "(3 reused from" in stdout and "1 run now" in stdout and lost.is_file()
    assert (out / "results.csv").stat().st_mtime_ns == before["results.csv"][0]


def test_a_scope_not_inside_the_folders_is_refused_with_one_line(tmp_path: Path, capsys):
    out = tmp_path / "big"
    assert run(capsys, evaluate(out, "cacc", "HAAA", "2"))[0] == 0
    before = files(out)
    for argv in (evaluate(out, "cacc", "HAAA", "3"), evaluate(out, "cacc,td3", "HAAA", "1"),
                 evaluate(out, "cacc", "HAAA", "1", "--seeds", "1"),
                 evaluate(out, "cacc", "HAAA", "1", "--set", "reward.x_max=80")):
        code, _, err = run(capsys, argv)
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1 and "use --force to replace them" in lines[0], err
    assert files(out) == before and not (out / "views").exists()


def test_an_experiment_inside_the_folders_reuses_it(tmp_path: Path, capsys):
    out = tmp_path / "exp"
    base = ["experiment", "--no-progress", "--out", str(out)]
    assert run(capsys, [*base, "--scenario", "HAAA,AHAA", "--events", "2"])[0] == 0
    before = files(out)
    code, stdout, _ = run(capsys, [*base, "--scenario", "AHAA", "--events", "1"])
    view = out / "views" / "cacc_AHAA_1ev"
    assert code == 0 and f"cacc: 1 runs (1 reused from {out}, 0 run now)" in stdout
    assert f"results in {view}/results.csv" in stdout and files(out) == before
    assert len(pd.read_csv(view / "results.csv")) == 4 and (view / "run.json").is_file()
    code, stdout, _ = run(capsys, [*base, "--scenario", "AHAA,HAAA", "--events", "2"])  # the same runs, reordered
    assert code == 0 and "(4 reused from" in stdout and f"results in {out}/results.csv" in stdout


def test_the_lock_is_reentrant_exclusive_and_released_by_a_killed_holder(tmp_path: Path):
    with folder_lock(tmp_path, "evaluate"):
        with folder_lock(tmp_path, "evaluate"):  # the CLI, then run_sweep: the same process
            assert holder(tmp_path) is None  # no other process
        assert (tmp_path / LOCK_FILE).is_file()
    assert not (tmp_path / LOCK_FILE).exists()
    code = ("import sys, time; from akhcfs_sumo.sweep.lock import folder_lock\n"
            f"with folder_lock({str(tmp_path)!r}, 'experiment'):\n    print('held', flush=True); time.sleep(120)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         env=dict(os.environ, PYTHONPATH=str(SRC)))
    try:
        assert p.stdout is not None and p.stdout.readline().strip() == "held"
        info = holder(tmp_path)
        assert info is not None and info["pid"] == p.pid and info["command"] == "experiment"
        busy = rf"^{re.escape(str(tmp_path))} is being written by pid {p.pid} on host " \
               rf"{re.escape(socket.gethostname())} \(akhcfs experiment, since "
        with pytest.raises(FolderBusyError, match=busy), folder_lock(tmp_path, "evaluate"):
            pass
        p.send_signal(signal.SIGKILL)
        p.wait(30)
        assert holder(tmp_path) is None  # the kernel released it: no stale lock
        with folder_lock(tmp_path, "evaluate"):
            pass
    finally:
        p.kill()
        p.wait(30)
    assert issubclass(FolderBusyError, UserError)


GATE = '''
import os
import time

from akhcfs_sumo.controllers import register
from akhcfs_sumo.controllers.cacc import CACCController


@register("gated")
class Gated(CACCController):
    """CACC that waits at its first command until the file $AKHCFS_TEST_GATE exists."""

    name = "gated"

    def act(self, state, ego):
        gate, t0 = os.environ["AKHCFS_TEST_GATE"], time.monotonic()
        while not os.path.exists(gate) and time.monotonic() - t0 < 300:
            time.sleep(0.05)
        return super().act(state, ego)
'''


@pytest.mark.slow
def test_two_processes_writing_one_folder_the_second_is_refused_and_reuses_later(tmp_path: Path):
    (tmp_path / "gated_controller.py").write_text(GATE)
    gate = tmp_path / "go"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), str(tmp_path)]), AKHCFS_TEST_GATE=str(gate))
    out = tmp_path / "o"
    argv = [sys.executable, "-m", "akhcfs_sumo.cli", *evaluate(out, "cacc,gated", "HAAA", "1"),
            "--plugin", "gated_controller"]
    first = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        t0 = time.monotonic()
        while (holder(out) or {}).get("pid") != first.pid:
            assert first.poll() is None and time.monotonic() - t0 < 300, first.communicate()
            time.sleep(0.2)
        while not any(out.glob("runs/cacc_*.json")):  # the first is running (CACC done, the gated run waits)
            assert first.poll() is None and time.monotonic() - t0 < 300, first.communicate()
            time.sleep(0.2)
        before = files(out, skip=".inflight")
        second = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
        lines = second.stderr.strip().splitlines()
        assert second.returncode == 2 and len(lines) == 1, second.stderr
        assert lines[0].startswith(f"akhcfs: error: {out} is being written by pid {first.pid} on host "
                                   f"{socket.gethostname()} (akhcfs evaluate, since ")
        assert files(out, skip=".inflight") == before  # the second wrote nothing
        gate.touch()
        stdout, stderr = first.communicate(timeout=600)
        assert first.returncode == 0, stderr
        assert "evaluate: 2 of 2 runs finished, 0 with a collision" in stdout
    finally:
        gate.touch()
        first.kill()
        first.wait(60)
    third = subprocess.run(argv, capture_output=True, text=True, env=env, timeout=600)
    assert third.returncode == 0 and f"(2 reused from {out}, 0 run now)" in third.stdout, third.stderr
