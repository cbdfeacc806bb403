"""The evaluation sweep: per-run figures, keys, bad input, resumability, crashes, determinism, backends.

The slow tests run real sweeps in subprocesses and interrupt them (SIGINT / SIGKILL to the parent, SIGKILL to a
worker), then resume: the final tables must equal an uninterrupted sweep's byte for byte.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import add_evaluate_parser
from akhcfs_sumo.cli.evaluate import parse_seeds
from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.errors import ConfigError, ScenarioError, UserError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.sim.model import ModelBackend
from akhcfs_sumo.sim.run import RunResult, Trace, run_event
from akhcfs_sumo.stress import braking_event
from akhcfs_sumo.sweep import (
    SweepError,
    case2_event,
    energy_rows,
    read_record,
    run_record,
    run_sweep,
    string_stability,
    task_key,
)
from akhcfs_sumo.sweep.pool import run_pool
from akhcfs_sumo.sweep.tasks import plan_sweep
from akhcfs_sumo.sweep.worker import WorkerSettings
from conftest import default_sigint, make_event

PY = sys.executable
TABLES = ("results.csv", "runs.csv", "failed.csv")

PLUGIN = textwrap.dedent('''
    """Controllers for the sweep tests: slow (to be interrupted), raising, and killing their own worker."""
    import os, signal, time
    from akhcfs_sumo.controllers import register
    from akhcfs_sumo.controllers.cacc import CACCController

    @register("slow_cacc")
    class SlowCACC(CACCController):
        name = "slow_cacc"
        def act(self, state, ego):
            time.sleep(0.0005)
            return super().act(state, ego)

    class _OnAAAA(CACCController):
        def reset(self, scenario, cfg, seed=0):
            super().reset(scenario, cfg, seed)
            self.scenario = scenario

    @register("boom")
    class Boom(_OnAAAA):
        name = "boom"
        def act(self, state, ego):
            if self.scenario == "AAAA" and state.k == 10:
                raise RuntimeError("injected failure at step 10")
            return super().act(state, ego)

    @register("hang")
    class Hang(_OnAAAA):
        name = "hang"
        def act(self, state, ego):
            if self.scenario == "AAAA" and state.k == 10:
                time.sleep(3600)
            return super().act(state, ego)

    @register("suicide")
    class Suicide(_OnAAAA):
        name = "suicide"
        def act(self, state, ego):
            if self.scenario == "AAAA" and state.k == 10:
                os.kill(os.getpid(), signal.SIGKILL)
            return super().act(state, ego)
''')

DRIVER = textwrap.dedent('''
    import sys
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE
    from akhcfs_sumo.sweep import run_sweep
    if __name__ == "__main__":
        out, workers, controllers, n_events, backend, batch = sys.argv[1:7]
        evs = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:int(n_events)]
        try:
            df = run_sweep(controllers.split(","), ["HAAA", "AAAA"], evs, [0], out, workers=int(workers),
                           backend=backend, progress=False, plugins=["sweep_test_plugin"], max_steps=150,
                           max_attempts=2, poll_s=0.5, batch_slots=int(batch))
        except KeyboardInterrupt:
            sys.exit(130)
        print(df.attrs["summary"])
''')


# ------------------------------------------------------------------------------------------------ fast unit tests


def trace_from_speeds(v: np.ndarray, cfg: Config) -> Trace:
    dt = cfg.sim.dt
    x = np.cumsum(v, axis=0) * dt + np.arange(v.shape[1])[::-1] * 30.0
    return Trace(x, v, np.zeros_like(v), np.full((len(v) - 1, v.shape[1]), np.nan), dt,
                 (False,) + (True,) * (v.shape[1] - 1), cfg.vehicle.length)


def test_string_stability_ratios(cfg):
    t = np.arange(400) * cfg.sim.dt
    s = np.sin(t)
    v = np.stack([10 + s, 10 + 0.5 * s, 10 + 1.0 * s, 10 + 1.0 * s], axis=1)
    r = string_stability(trace_from_speeds(v, cfg))
    np.testing.assert_allclose([x["ss_l2"] for x in r], [0.5, 2.0, 1.0], rtol=1e-9)
    np.testing.assert_allclose([x["ss_inf"] for x in r], [0.5, 2.0, 1.0], rtol=1e-9)
    np.testing.assert_allclose([x["ss_l2_head"] for x in r], [0.5, 1.0, 1.0], rtol=1e-9)
    v[:, 0] = 10.0  # a constant head: no disturbance to compare against
    r = string_stability(trace_from_speeds(v, cfg))
    assert np.isnan(r[0]["ss_l2"]) and np.isnan(r[0]["ss_l2_head"]) and r[1]["ss_l2"] == pytest.approx(2.0)


def test_energy_per_vehicle_km(cfg):
    v = np.full((101, 3), 10.0)
    tr = trace_from_speeds(v, cfg)
    res = RunResult("e", "AA", "cacc", 0, 100, 100, False, -1, None, "", 0, 0, 0.0, tr,
                    {"energy": {"fuel_mg": [1.0, 5000.0, 6000.0], "co2_mg": [3.0, 15000.0, 0.0]}})
    rows = energy_rows(res)
    assert rows[0]["distance_m"] == pytest.approx(100.0)  # 100 steps x 0.1 s x 10 m/s
    assert rows[0]["fuel_g_per_km"] == pytest.approx(50.0)  # 5000 mg over 100 m = 50 mg/m = 50 g/km
    assert rows[1]["co2_g_per_km"] == pytest.approx(0.0)
    res.extras.clear()
    assert np.isnan(energy_rows(res)[0]["fuel_g_per_km"])


def speed_event(mean: float, lo: float, hi: float, eid: str) -> object:
    """An event whose speed has (about) the given mean and exactly the given min and max."""
    n = 300
    v = np.full(n, mean)
    v[10], v[20] = lo, hi
    v[30:40] = mean - (lo + hi - 2 * mean) / 10.0  # keep the mean
    return make_event(v, eid)


def test_case2_rule():
    evs = [
        speed_event(12.5, 5.5, 22.5, "a"),  # in the modal mean bin, modal min and max bins
        speed_event(12.4, 5.8, 22.9, "b"),  # same groups, larger min -> chosen
        speed_event(12.3, 5.1, 22.1, "c"),
        speed_event(12.6, 3.0, 22.2, "d"),  # other min bin
        speed_event(12.7, 5.2, 25.0, "e"),  # other max bin
        speed_event(9.5, 5.9, 22.9, "f"),   # other mean bin (not modal)
    ]
    c = case2_event(evs)
    assert c["event_id"] == "b" and c["mean_bin"] == [12.0, 13.0] and c["n_in_mean_bin"] == 5
    assert c["min_bin"] == [5.0, 6.0] and c["max_bin"] == [22.0, 23.0] and not c["fallback"]
    assert c["n_mean_bins"] == 2 and c["n_candidates"] == 3
    # no event in both modal groups: the modal minimum-speed group is used
    evs2 = [speed_event(12.5, 5.5, 22.5, "a"), speed_event(12.5, 5.7, 24.5, "b"),
            speed_event(12.5, 3.5, 23.5, "c"), speed_event(12.5, 4.5, 23.2, "d")]
    c2 = case2_event(evs2)
    assert c2["fallback"] and c2["event_id"] == "b"


def test_parse_seeds():
    assert parse_seeds("0") == [0]
    assert parse_seeds("0,2,2") == [0, 2]
    assert parse_seeds("1-3") == [1, 2, 3]
    for bad in ("", "x", "3-1", "1,,a"):
        with pytest.raises(SweepError):
            parse_seeds(bad)


def test_run_record_of_a_collision_run(cfg):
    ev = braking_event(9.0, 30.0)
    res = run_event(ev, "HAAA", make_controller("cacc", cfg), cfg, backend=ModelBackend(cfg))
    rec = run_record(res, ev, cfg, stress=True, keep_trace=True)
    assert rec["run"]["collision"] and rec["run"]["collision_follower"] >= 1
    w = rec["collision_window"]
    assert w["collision_step"] == res.collision_step and w["end"] == res.collision_step
    assert w["end"] - w["start"] == min(50, res.collision_step)
    ego = w["vehicles"][-1]
    assert ego["index"] == rec["run"]["collision_follower"] and ego["gap"][-1] <= 0.0
    assert len(ego["x"]) == w["end"] - w["start"] + 1
    assert rec["run"]["first_follower_avoidable"] is False
    assert [r["follower"] for r in rec["rows"]] == [1, 2, 3, 4]
    assert all("wall_s" not in r for r in rec["rows"])
    assert len(rec["traces"]["v_last"]) == res.trace.v.shape[0]
    json.dumps(rec, default=str)  # serialisable


def test_keys_change_with_config_event_and_steps(cfg):
    ev = make_event(np.full(50, 10.0), "syn:k")
    k = task_key("cacc", "HAAA", ev, 0, "h1")
    assert k != task_key("cacc", "HAAA", ev, 0, "h2")
    assert k != task_key("cacc", "HAAA", ev, 0, "h1", max_steps=10)
    assert k != task_key("cacc", "HAAA", make_event(np.full(50, 11.0), "syn:k"), 0, "h1")
    assert k == task_key("cacc", "HAAA", make_event(np.full(50, 10.0), "syn:k"), 0, "h1")
    assert k != task_key("cacc", "HAAA", ev, 0, "h1", energy=False)
    assert k == task_key("cacc", "HAAA", ev, 0, "h1", energy=True)  # the key of the versions before the option


@pytest.mark.parametrize("batch", [1, 4], ids=["alone", "batched"])
def test_no_energy_leaves_every_other_number_the_same(tmp_path, catalogue, batch):
    evs = list(catalogue.subset("test"))[:2]
    outs = {}
    for energy in (True, False):
        out = tmp_path / f"e{int(energy)}"
        run_sweep(["cacc", "td3"], ["HAAA", "AHAH"], evs, [0], out, workers=1, progress=False, max_steps=60,
                  batch_slots=batch, energy=energy)
        outs[energy] = out
    on, off = (pd.read_csv(outs[e] / "results.csv") for e in (True, False))
    energy_cols = [c for c in on.columns if c.startswith(("fuel", "co2"))]
    assert energy_cols and on[energy_cols].notna().all().all() and (on["fuel_mg"] > 0).all()
    assert off[energy_cols].isna().all().all()  # not read: empty, not zero
    pd.testing.assert_frame_equal(on.drop(columns=energy_cols), off.drop(columns=energy_cols))
    man = json.loads((outs[False] / "sweep.json").read_text())
    assert man["energy"] is False and json.loads((outs[True] / "sweep.json").read_text())["energy"] is True
    keys_on = {p.name for p in (outs[True] / "runs").glob("*.json")}
    keys_off = {p.name for p in (outs[False] / "runs").glob("*.json")}
    assert len(keys_on) == len(keys_off) == 8 and not keys_on & keys_off
    assert json.loads(next((outs[False] / "runs").glob("*.json")).read_text())["energy"]["fuel_mg"] == []
    assert len(json.loads(next((outs[True] / "runs").glob("*.json")).read_text())["energy"]["fuel_mg"]) == 5


def evaluate_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    sub = p.add_subparsers()
    add_evaluate_parser(sub)
    return p.parse_args(["evaluate", *argv])


@pytest.mark.parametrize(("argv", "exc", "text"), [
    (["--controllers", "nope"], ConfigError, "unknown controller 'nope'"),
    (["--scenarios", "HXAA"], ScenarioError, "invalid scenario"),
    (["--seeds", "a"], SweepError, "--seeds"),
    (["--workers", "0"], SweepError, "--workers"),
    (["--name", "../x"], SweepError, "--name"),
    (["--out", "/etc/hostname/sub", "--controllers", "cacc", "--events", "1"], SweepError, "not writable"),
    (["--plugin", "no_such_module_xyz"], SweepError, "plugin module"),
])
def test_bad_input_is_one_line_user_error(argv, exc, text, tmp_path):
    args = evaluate_args(["--no-progress", *argv])
    with pytest.raises(exc) as ei:
        args.func(args)
    assert isinstance(ei.value, UserError) and ei.value.exit_code == 2
    msg = str(ei.value)
    assert text in msg and "\n" not in msg


def test_run_sweep_rejects_bad_arguments(tmp_path, cfg):
    ev = make_event(np.full(50, 10.0), "syn:a")
    with pytest.raises(SweepError, match="backend"):
        run_sweep(["cacc"], ["HAAA"], [ev], [0], tmp_path, backend="spark")
    with pytest.raises(ConfigError, match="unknown controller"):
        run_sweep(["zzz"], ["HAAA"], [ev], [0], tmp_path)
    with pytest.raises(UserError, match="twice"):
        run_sweep(["cacc"], ["HAAA"], [ev, ev], [0], tmp_path)
    assert not (tmp_path / "runs").exists()  # nothing written before validation passes


def test_small_sweep_resumes_and_rewrites_damaged_records(tmp_path, catalogue):
    evs = list(catalogue.subset("test"))[:2]
    out = tmp_path / "sw"
    df = run_sweep(["cacc"], ["HAAA", "AHAH"], evs, [0], out, workers=1, progress=False, max_steps=40)
    s = df.attrs["summary"]
    assert s["n_tasks"] == s["n_ok"] == 4 and s["n_failed"] == 0 and s["n_resumed"] == 0
    assert len(df) == 16 and not df.duplicated(["controller", "scenario", "event_id", "seed", "follower"]).any()
    assert "wall_s" not in df.columns
    assert list(df["scenario"]) == sorted(df["scenario"])  # sorted table
    first = {n: (out / n).read_bytes() for n in TABLES}
    man = json.loads((out / "sweep.json").read_text())
    assert man["status"] == "complete" and man["config_hash"]["cacc"] and man["code_version"]
    # a rerun skips everything (no pool), a damaged record is run again, the tables stay identical
    recs = sorted((out / "runs").glob("*.json"))
    assert len(recs) == 4 and read_record(recs[0]) is not None
    recs[0].write_text('{"schema": "akhcfs-sweep-record/1", "key": "trunc')
    (out / "runs" / ".x.json.123.tmp").write_text("partial")
    df2 = run_sweep(["cacc"], ["HAAA", "AHAH"], evs, [0], out, workers=1, progress=False, max_steps=40)
    assert df2.attrs["summary"]["n_resumed"] == 3 and df2.attrs["summary"]["n_run_now"] == 1
    assert {n: (out / n).read_bytes() for n in TABLES} == first
    assert not list((out / "runs").glob(".*.tmp"))
    t0 = time.perf_counter()
    df3 = run_sweep(["cacc"], ["HAAA", "AHAH"], evs, [0], out, workers=1, progress=False, max_steps=40)
    assert df3.attrs["summary"]["n_resumed"] == 4 and time.perf_counter() - t0 < 5.0
    tim = pd.read_csv(out / "timings.csv")
    assert len(tim) == 4 and (tim["wall_s"] > 0).all() and (tim["rss_mb"] > 0).all()


# ------------------------------------------------------------------------------------------------ slow: real sweeps


@pytest.fixture(scope="module")
def plugin_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("plugin")
    (d / "sweep_test_plugin.py").write_text(PLUGIN)
    (d / "driver.py").write_text(DRIVER)
    sys.path.insert(0, str(d))
    yield d
    sys.path.remove(str(d))


def start(plugin_dir: Path, out: Path, workers: int = 2, controllers: str = "slow_cacc", n_events: int = 6,
          backend: str = "process", batch: int = 1) -> subprocess.Popen:
    """The driver in a subprocess; ``batch`` 1 (the default) keeps one record per finished run as it happens (the
    interruption tests stop the sweep part-way), a larger one runs the chunks batched."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(plugin_dir), os.environ.get("PYTHONPATH", "")]))
    return subprocess.Popen([PY, str(plugin_dir / "driver.py"), str(out), str(workers), controllers, str(n_events),
                             backend, str(batch)], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            preexec_fn=default_sigint)


def wait_records(out: Path, n: int, timeout: float = 90.0) -> None:
    t0 = time.time()
    while len(list((out / "runs").glob("*.json"))) < n:
        assert time.time() - t0 < timeout, "the sweep did not produce records"
        time.sleep(0.05)


def inflight_pids(out: Path) -> list[int]:
    d = out / ".inflight"
    return [int(p.name) for p in d.iterdir() if p.name.isdigit()] if d.is_dir() else []


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in ("Z", "X")
    except OSError:
        return True


def tables(out: Path) -> dict[str, bytes]:
    return {n: (out / n).read_bytes() for n in TABLES}


@pytest.fixture(scope="module")
def reference(plugin_dir, tmp_path_factory):
    """The uninterrupted sweep (one worker) the interrupted ones must equal."""
    out = tmp_path_factory.mktemp("ref") / "sw"
    p = start(plugin_dir, out, workers=1)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log
    t = tables(out)
    assert len(pd.read_csv(out / "runs.csv")) == 12 and len(pd.read_csv(out / "failed.csv")) == 0
    return t


def resume(plugin_dir: Path, out: Path) -> None:
    p = start(plugin_dir, out)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log


@pytest.mark.slow
def test_killed_worker_is_replaced_and_the_sweep_completes(plugin_dir, reference, tmp_path):
    out = tmp_path / "sw"
    p = start(plugin_dir, out)
    wait_records(out, 3)
    pids = inflight_pids(out)
    assert pids
    os.kill(pids[0], signal.SIGKILL)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log
    assert tables(out) == reference  # finished by itself, nothing lost, nothing doubled
    assert len(list((out / "runs").glob("*.json"))) == 12


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_interrupted_parent_then_resume_equals_uninterrupted(plugin_dir, reference, tmp_path, sig):
    out = tmp_path / "sw"
    p = start(plugin_dir, out)
    wait_records(out, 3)
    pids = inflight_pids(out)
    p.send_signal(sig)
    log, _ = p.communicate(timeout=60)
    assert p.returncode == (-9 if sig == signal.SIGKILL else 130), log
    time.sleep(3.0)  # orphaned workers notice their parent is gone within a second
    assert all(gone(pid) for pid in pids)
    assert not (out / "results.csv").exists()  # the tables are written only by a complete sweep
    done = len(list((out / "runs").glob("*.json")))
    assert 3 <= done < 12
    resume(plugin_dir, out)
    assert tables(out) == reference


@pytest.mark.slow
def test_failures_are_recorded_and_the_sweep_goes_on(plugin_dir, tmp_path):
    out = tmp_path / "sw"
    p = start(plugin_dir, out, controllers="boom,suicide,cacc", n_events=2, batch=32)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log
    failed = pd.read_csv(out / "failed.csv")
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 12 - 4 and set(runs["controller"]) == {"boom", "suicide", "cacc"}
    assert len(failed) == 4 and set(failed["scenario"]) == {"AAAA"}
    boom = failed[failed["controller"] == "boom"]["reason"]
    assert (boom == "RuntimeError: injected failure at step 10").all()
    sui = failed[failed["controller"] == "suicide"]["reason"]
    assert sui.str.contains("worker process died while running this task \\(2 attempts").all()
    assert len(list((out / "failed").glob("*.json"))) == 4
    man = json.loads((out / "sweep.json").read_text())
    assert man["status"] == "complete_with_failures" and man["summary"]["n_failed"] == 4
    assert "Failed runs (4)" in (out / "summary.md").read_text()
    rec = json.loads(next((out / "failed").glob("boom_*.json")).read_text())
    assert rec["status"] == "failed" and any("injected failure" in line for line in rec["traceback"])


@pytest.mark.slow
def test_one_and_two_workers_give_identical_tables(tmp_path, catalogue):
    from akhcfs_sumo.stress import stress_events

    evs = list(catalogue.subset("test"))[:3] + stress_events()[:2]
    outs = []
    for w in (1, 2):
        out = tmp_path / f"w{w}"
        run_sweep(["cacc", "td3", "hcfs"], ["HAAA", "AHHA", "AAAA"], evs, [0, 1], out, workers=w, progress=False)
        outs.append(out)
    assert tables(outs[0]) == tables(outs[1])
    runs = pd.read_csv(outs[0] / "runs.csv")
    assert len(runs) == 3 * 3 * 5 * 2 and runs["collision"].any()


@pytest.mark.slow
def test_companion_windows_of_collisions(tmp_path, catalogue):
    from akhcfs_sumo.config import build_config

    ev = catalogue["emd:1088-1083:0"]
    # CACC on AVs that cannot brake harder than 1.2 m/s^2: follower 1 runs into the head (no policy involved);
    # TD3 with the normal bound does not
    weak = {"cacc": ["av.a_bound=1.2"]}
    out = tmp_path / "sw"
    run_sweep(["cacc", "td3"], ["AAAA"], [ev], [0], out, workers=1, progress=False,
              cfg_for=lambda c: build_config(c, None, weak.get(c, [])))
    runs = pd.read_csv(out / "runs.csv")
    cases = pd.read_csv(out / "cases.csv")
    col = runs[runs["collision"]]
    assert list(col["controller"]) == ["cacc"] and len(cases) == 1
    c = cases.iloc[0]
    assert c["controller"] == "td3" and c["of"] == col.iloc[0]["key"] and not c["collision"]
    src = json.loads((out / "runs" / f"{c['of']}.json").read_text())["collision_window"]
    win = json.loads((out / "cases" / f"{c['key']}.json").read_text())["window"]
    assert (win["start"], win["end"]) == (src["start"], src["end"])
    assert [v["index"] for v in win["vehicles"]] == [v["index"] for v in src["vehicles"]]
    # the predecessor is the head here: it drives the same replayed trajectory in both runs
    np.testing.assert_allclose(win["vehicles"][0]["x"], src["vehicles"][0]["x"], atol=1e-9)


@pytest.mark.slow
def test_ray_backend_equals_process_backend(plugin_dir, reference, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "sw"
    p = start(plugin_dir, out, backend="ray")
    log, _ = p.communicate(timeout=300)
    assert p.returncode == 0, log
    assert tables(out) == reference


def test_experiment_is_the_sweep_with_one_controller(tmp_path, catalogue):
    """`akhcfs experiment` runs the sweep's tasks in-process: the same record keys and the same numbers."""
    from akhcfs_sumo.config import build_config
    from akhcfs_sumo.experiment import ExperimentSpec, run_experiment
    from akhcfs_sumo.sweep import EXPERIMENT_COLUMNS

    evs = tuple(list(catalogue.subset("test"))[:2])
    spec = ExperimentSpec("cacc", ("HAAA", "AHAA"), evs, 0, tmp_path / "exp", catalogue.data_version, "data/catalogue",
                          "test")
    exp = run_experiment(spec, build_config("cacc", None, []), progress=False)
    assert list(exp.columns) == EXPERIMENT_COLUMNS and len(exp) == 2 * 2 * 4
    sw = run_sweep(["cacc"], ["HAAA", "AHAA"], list(evs), [0], tmp_path / "sw", workers=1, progress=False)
    assert sorted(p.name for p in (tmp_path / "exp" / "runs").glob("*.json")) == \
        sorted(p.name for p in (tmp_path / "sw" / "runs").glob("*.json"))
    cols = [c for c in EXPERIMENT_COLUMNS if c != "wall_s"]
    pd.testing.assert_frame_equal(exp[cols], sw[cols].sort_values(["scenario", "event_id", "follower"],
                                                                  kind="stable").reset_index(drop=True))


@pytest.mark.slow
@pytest.mark.parametrize("batch", [1, 4])
def test_a_worker_that_returned_its_chunk_leaves_no_in_flight_note(tmp_path, catalogue, batch):
    """An idle worker must have no note: the parent stops workers whose note went stale, and one stopped while it
    waits on the task queue (holding the queue's read lock) leaves the pool unable to hand out a task or to
    terminate: a sweep with a hung run then never returned (seen in CI)."""
    plan = plan_sweep(["cacc"], ["HAAA", "AHAA"], list(catalogue.subset("test"))[:1], [0], max_steps=20)
    inflight = tmp_path / "inflight"
    seen: list[list[str]] = []
    settings = WorkerSettings(inflight_dir=str(inflight), batch_slots=batch, run_timeout_s=None)
    run_pool(plan.tasks[:1] if batch == 1 else plan.tasks, backend="process", workers=1, settings=settings,
             max_tasks_per_child=None, max_attempts=1, ray_ctx=None, poll_s=0.2,
             on_record=lambda rec: seen.append(sorted(p.name for p in inflight.iterdir() if p.name.isdigit())))
    assert seen == [[]] * len(seen) and len(seen) == (1 if batch == 1 else 2)


@pytest.mark.slow
@pytest.mark.parametrize("batch", [1, 32])
def test_a_hung_run_times_out_is_recorded_as_failed_and_the_sweep_goes_on(plugin_dir, tmp_path, batch):
    """A controller that never returns in one scenario: that run fails with its reason, every other run is kept."""
    evs = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:3]
    t0 = time.perf_counter()
    df = run_sweep(["hang"], ["HAAA", "AAAA"], evs, [0], tmp_path / "o", workers=2, progress=False,
                   plugins=["sweep_test_plugin"], max_steps=60, poll_s=0.5, batch_slots=batch, run_timeout_s=4.0,
                   companions=False)
    s = df.attrs["summary"]
    assert s["n_tasks"] == 6 and s["n_ok"] == 3 and s["n_failed"] == 3, s
    failed = pd.read_csv(tmp_path / "o" / "failed.csv")
    assert set(failed["scenario"]) == {"AAAA"} and failed["reason"].str.contains("timed out").all()
    assert time.perf_counter() - t0 < 120


def test_worker_initializer_does_the_process_set_up_before_any_run():
    """A pool worker imports libsumo and sets numba's compiler target up in its initializer (not in its first run)."""
    code = textwrap.dedent("""
        import sys
        from akhcfs_sumo.sweep.worker import WorkerSettings, init_worker
        assert "libsumo" not in sys.modules
        init_worker(WorkerSettings(ignore_sigint=False))
        from akhcfs_sumo.jit import warm_up
        print("libsumo" in sys.modules, warm_up())
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True)
    assert out.stdout.split() == ["True", "2.0"]


def test_chunks_keep_one_configuration_and_end_in_short_chunks():
    """make_chunks: every task once, one controller configuration per chunk, and a tail of chunks of B runs."""
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE
    from akhcfs_sumo.sweep.pool import make_chunks
    from akhcfs_sumo.sweep.tasks import plan_sweep

    events = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:12]
    plan = plan_sweep(["cacc", "td3"], ["HAAA", "AHAA", "AAAA", "HHAA", "AHHA"], events, [0], trace_events=[])
    tasks = plan.tasks
    assert len(tasks) == 120
    order = {t.key: i for i, t in enumerate(tasks)}
    by_config = [t.key for t in sorted(tasks, key=lambda t: (t.controller != "cacc", order[t.key]))]
    for workers, sizes in ((1, [32, 28, 32, 28]), (2, [30, 30, 28, 8, 8, 8, 8])):
        chunks = make_chunks(tasks, 8, workers)
        # every task once, in plan order within its configuration; one configuration per chunk
        assert [t.key for c in chunks for t in c] == by_config
        assert all(len({(t.controller, t.config_hash) for t in c}) == 1 for c in chunks)
        # chunk size min(4 B, max(2 B, tasks / (2 workers))); with 2 workers the last 2 * workers * B = 32 runs
        # handed out (the last chunk of 30 and the end of the one before it) go in chunks of B = 8
        assert [len(c) for c in chunks] == sizes
    # a last chunk shorter than the tail (a remainder): the tail takes the end of the chunk before it as well, so
    # the last 2 * workers * B runs handed out are always in chunks of B (here B = 4: 16 runs)
    chunks = make_chunks(tasks, 4, 2)
    assert [len(c) for c in chunks] == [16, 16, 16, 12, 16, 16, 12, 4, 4, 4, 4]
    assert [t.key for c in chunks for t in c] == by_config
    assert all(len({(t.controller, t.config_hash) for t in c}) == 1 for c in chunks)
    assert [len(c) for c in make_chunks(tasks, 1, 2)] == [1] * 120  # slots 1: every run alone
