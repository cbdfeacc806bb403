"""Injected faults: SUMO missing or failing mid-run, disk full, SIGINT/SIGTERM during experiments and training."""

from __future__ import annotations

import errno
import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import main
from akhcfs_sumo.errors import SumoError
from conftest import default_sigint

AKHCFS = [sys.executable, "-m", "akhcfs_sumo.cli"]


def test_libsumo_missing_is_a_clear_error(monkeypatch, capsys, tmp_path):
    import akhcfs_sumo.sim.cosim as cosim

    monkeypatch.setattr(cosim, "_ls", None)
    monkeypatch.setitem(sys.modules, "libsumo", None)  # import libsumo -> ImportError
    code = main(["experiment", "--events", "1", "--out", str(tmp_path / "o"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "libsumo is not importable" in err and "make setup" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "o" / "results.csv").exists()


def test_sumo_gui_binary_missing(monkeypatch):
    import akhcfs_sumo.sim.cosim as cosim

    monkeypatch.setitem(sys.modules, "sumo", None)  # no eclipse-sumo wheel
    monkeypatch.setenv("PATH", "/nonexistent")
    with pytest.raises(SumoError, match="'sumo-gui' not found"):
        cosim.sumo_binary(True)


@pytest.mark.parametrize("batch", [1, 8])
def test_sumo_failure_mid_run_keeps_finished_runs_and_resumes(monkeypatch, capsys, tmp_path, batch):
    """Alone (SUMO fails in the second run) and batched (SUMO fails once some runs have ended)."""
    import akhcfs_sumo.sim.batch as batch_module
    from akhcfs_sumo.sim.batch import _Roads
    from akhcfs_sumo.sim.cosim import SumoPlatoon

    out = tmp_path / "exp"
    real_step, real_advance = SumoPlatoon.step, _Roads.advance
    calls = {"n": 0}

    def failing_step(self, state, head_v_next, v_next):
        calls["n"] += 1
        if calls["n"] > 700:  # inside the second run
            raise SumoError(f"SUMO failed at step {state.k}: injected fault")
        return real_step(self, state, head_v_next, v_next)

    def failing_advance(self):
        calls["n"] += 1
        if calls["n"] > 350:  # the shortest of the first 3 events (322 steps) has ended by then
            raise SumoError("SUMO failed in a batch step: injected fault")
        return real_advance(self)

    class FailingStepper:
        """The C++ fast step of the batch, failing as :func:`failing_advance` does (its errors are SumoErrors)."""

        def __init__(self, real: Any) -> None:
            self.real = real

        def __getattr__(self, name: str) -> Any:
            return getattr(self.real, name)

        def step(self, *args: Any) -> Any:
            calls["n"] += 1
            if calls["n"] > 350:
                raise SumoError("SUMO failed in a batch step (C++ fast step): injected fault")
            return self.real.step(*args)

    real_open = batch_module.open_stepper

    def failing_open(ls: Any) -> Any:
        real = real_open(ls)
        return None if real is None else FailingStepper(real)

    monkeypatch.setattr(SumoPlatoon, "step", failing_step)
    monkeypatch.setattr(_Roads, "advance", failing_advance)
    monkeypatch.setattr(batch_module, "open_stepper", failing_open)  # the fault in either batch path
    args = ["experiment", "--scenario", "HAAA", "--events", "3", "--out", str(out), "--no-progress",
            "--batch", str(batch)]
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and "injected fault" in err
    assert not (out / "results.csv").exists()
    records = list((out / "runs").glob("*.json"))
    assert len(records) >= 1 and all(json.loads(p.read_text())["rows"] for p in records)
    monkeypatch.setattr(SumoPlatoon, "step", real_step)
    monkeypatch.setattr(_Roads, "advance", real_advance)
    monkeypatch.setattr(batch_module, "open_stepper", real_open)
    assert main(args) == 0
    assert json.loads((out / "run.json").read_text())["n_resumed"] == len(records)
    assert len(pd.read_csv(out / "results.csv")) == 3 * 4


def test_disk_full_while_writing_results(monkeypatch, capsys, tmp_path):
    import akhcfs_sumo.io as aio

    out = tmp_path / "exp"
    real = aio.atomic_write_bytes

    def full(path, data):
        if Path(path).name == "results.csv":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(aio, "atomic_write_bytes", full)
    args = ["experiment", "--events", "2", "--out", str(out), "--no-progress"]
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 1 and "No space left on device" in err and "results.csv" in err and len(err.splitlines()) == 1
    assert not (out / "results.csv").exists() and not list(out.glob(".*.tmp"))
    for p in (out / "runs").glob("*.json"):
        json.loads(p.read_text())  # every record complete
    monkeypatch.setattr(aio, "atomic_write_bytes", real)
    assert main(args) == 0 and len(pd.read_csv(out / "results.csv")) == 2 * 4


def _wait_for(predicate, timeout: float = 60.0) -> None:
    t_end = time.time() + timeout
    while time.time() < t_end:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError("timed out")


@pytest.mark.slow
@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signal_during_experiment_then_resume_equals_uninterrupted(tmp_path, sig, code):
    base = [*AKHCFS, "experiment", "--scenario", "HAAA,AHAA", "--events", "25", "--no-progress"]
    ref = tmp_path / "ref"
    subprocess.run([*base, "--out", str(ref)], check=True, capture_output=True, timeout=300)
    out = tmp_path / "cut"
    proc = subprocess.Popen([*base, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)
    _wait_for(lambda: (out / "runs").is_dir() and len(list((out / "runs").glob("*.json"))) >= 5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == code, err
    assert "rerun the same command" in err and not (out / "results.csv").exists()
    subprocess.run([*base, "--out", str(out)], check=True, capture_output=True, timeout=300)
    a = pd.read_csv(ref / "results.csv").drop(columns=["wall_s"])
    b = pd.read_csv(out / "results.csv").drop(columns=["wall_s"])
    pd.testing.assert_frame_equal(a, b)
    assert not b.duplicated(["scenario", "event_id", "follower"]).any()


def _agent_tensors(path: Path) -> list[np.ndarray]:
    from akhcfs_sumo.agents.td3 import TD3Agent

    st = TD3Agent.load(path).state_dict()
    out = []

    def walk(o):
        import torch

        if isinstance(o, torch.Tensor):
            out.append(o.numpy().copy())
        elif isinstance(o, dict):
            for k in sorted(o, key=str):
                walk(o[k])
        elif isinstance(o, (list, tuple)):
            for v in o:
                walk(v)

    walk({k: v for k, v in st.items() if k != "rng"})
    return out


@pytest.mark.slow
def test_sigterm_during_training_then_resume_equals_uninterrupted(tmp_path):
    sets = ["total_steps=12000", "eval_every=4000", "eval_events=2", "checkpoint_every=4000", "td3.start_steps=1000",
            "td3.update_after=500", "td3.batch_size=64"]
    base = [*AKHCFS, "train", "--no-progress"] + [a for s in sets for a in ("--train-set", s)]
    ref = tmp_path / "ref"
    subprocess.run([*base, "--out", str(ref)], check=True, capture_output=True, timeout=600)
    out = tmp_path / "cut"
    proc = subprocess.Popen([*base, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(lambda: (out / "trainer_state.json").is_file(), timeout=300)  # first checkpoint written
    time.sleep(0.5)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    state = json.loads((out / "trainer_state.json").read_text())
    assert 0 < state["env_steps"] < 12000
    subprocess.run([*base, "--out", str(out), "--resume"], check=True, capture_output=True, timeout=600)
    for a, b in zip(_agent_tensors(ref / "checkpoint.pt"), _agent_tensors(out / "checkpoint.pt"), strict=True):
        np.testing.assert_array_equal(a, b)
