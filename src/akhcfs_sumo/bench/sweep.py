"""Benchmarks of the evaluation sweep (called from ``make bench``): throughput, parallel efficiency, memory.

:func:`bench_throughput`, :func:`bench_parallel_efficiency`, :func:`project_paper_scale` and :func:`bench_memory`
run real sweeps in a temporary folder on the shipped test events and return plain dicts, timed by the sweep's own
records, with the machine's load average. What each measures: docs/architecture.md, section "Sweep benchmarks
(`akhcfs_sumo.bench.sweep`)".
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.bench.cosim import shipped_test_events
from akhcfs_sumo.controllers import available
from akhcfs_sumo.provenance import machine
from akhcfs_sumo.report.paper import PAPER_STEPS_PER_CONTROLLER
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS
from akhcfs_sumo.sweep import run_sweep


def _load() -> list[float]:
    """1, 5 and 15 minute load averages (NaN where unavailable)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return [math.nan] * 3


def _timed_sweep(controllers: Sequence[str], scenarios: Sequence[str], events: Sequence[Any], workers: int,
                 max_steps: int | None = None, max_tasks_per_child: int | None = 1000,
                 batch_slots: int = DEFAULT_SLOTS, controller_options: dict[str, dict[str, Any]] | None = None,
                 energy: bool = True) -> dict[str, Any]:
    """One fresh sweep in a temporary folder: end-to-end seconds and its timings table."""
    with tempfile.TemporaryDirectory(prefix="akhcfs-bench-") as tmp:
        t0 = time.perf_counter()
        df = run_sweep(list(controllers), list(scenarios), list(events), [0], Path(tmp), workers=workers,
                       progress=False, max_steps=max_steps, max_tasks_per_child=max_tasks_per_child,
                       companions=False, trace_events=[], batch_slots=batch_slots,
                       controller_options=controller_options, energy=energy)
        wall = time.perf_counter() - t0
        tim = pd.read_csv(Path(tmp) / "timings.csv")
    return {"wall_s": wall, "timings": tim, "summary": df.attrs["summary"]}


def _warm_up(controllers: Sequence[str], events: Sequence[Any], batch_slots: int,
             controller_options: dict[str, dict[str, Any]] | None = None, energy: bool = True) -> None:
    """A few short runs of the same configuration first, so that numba's disk cache holds every compiled kernel.

    A timed sweep's workers then load the kernels instead of compiling them (a fresh checkout, as in CI or a new
    clone, has an empty cache: compiling the batched AK-HCFS kernel takes about a minute, which would otherwise be
    counted as run time).
    """
    _timed_sweep(controllers, mixed_scenarios(4)[:2], list(events)[:1], workers=1, max_steps=20,
                 batch_slots=batch_slots, controller_options=controller_options, energy=energy)


THROUGHPUT_CASES: dict[str, tuple[str, dict[str, Any], dict[str, Any] | None, bool]] = {
    "cacc": ("cacc", {}, None, True), "td3": ("td3", {}, None, True), "hcfs": ("hcfs", {}, None, True),
    "akhcfs": ("akhcfs", {}, None, True),
    "akhcfs_depth_N": ("akhcfs", {"mcts_depth": "N"}, None, True),
    "akhcfs_fastest": ("akhcfs", {"mcts_kernel": "decided_fast_tanh"}, {"mcts_kernel": "reference"}, True),
    "akhcfs_vs_reference": ("akhcfs", {}, {"mcts_kernel": "reference"}, True),
    "cacc_no_energy": ("cacc", {}, None, False), "td3_no_energy": ("td3", {}, None, False),
    "hcfs_no_energy": ("hcfs", {}, None, False), "akhcfs_no_energy": ("akhcfs", {}, None, False),
}
"""what the throughput benchmark measures: a label, the controller, its options batched and, where they differ, its
options unbatched, and whether the runs read SUMO's fuel and CO2 (both paths alike; ``--no-energy`` when not).
``akhcfs_vs_reference`` is the reference search alone against the default path: AK-HCFS at depth M with Pseudo-code 4
as written (``mcts_kernel: reference``), every run alone, against the default exact kernel (``decided``) batched;
``akhcfs_fastest`` the same against ``decided_fast_tanh`` batched (the same chosen R on every decision tested:
``tests/test_mcts_fast.py``)"""


def _throughput(tim: pd.DataFrame, wall: float) -> dict[str, Any]:
    """Runs per minute and steps per second per core of one timed sweep."""
    busy = float(tim["wall_s"].sum())
    steps = int(tim["steps"].sum())
    return {"runs": len(tim), "steps": steps, "wall_s": round(wall, 2), "busy_s": round(busy, 2),
            "runs_per_min": round(60.0 * len(tim) / wall, 1),
            "runs_per_min_per_core": round(60.0 * len(tim) / busy, 1) if busy > 0 else None,
            "steps_per_s_per_core": round(steps / busy) if busy > 0 else None, "overhead_s": round(wall - busy, 2)}


def bench_throughput(controllers: Sequence[str] = ("cacc", "td3", "hcfs"), n_events: int = 10,
                     scenarios: Sequence[str] | None = None, batch_slots: int = DEFAULT_SLOTS,
                     slow_events: int | None = None) -> dict[str, Any]:
    """Per controller, one worker, unbatched (every run alone) and batched: runs per minute and steps/s per core.

    Each timed sweep follows a short warm-up of the same configuration (:func:`_warm_up`: compiled kernels come
    from numba's disk cache, not compiled in the timed runs).

    ``steps_per_s_per_core`` = simulated steps / sum of the runs' in-worker wall times (what one core does; a
    batched run's wall time is its share of its batch's); ``runs_per_min`` = runs / end-to-end wall time (with
    pool start-up and record writing); ``batched_over_unbatched`` the ratio of the two per-core rates. The AK-HCFS
    cases run on ``slow_events`` events (default ``n_events``).
    """
    scs = list(scenarios or mixed_scenarios(4))
    evs = shipped_test_events(n_events)
    slow = shipped_test_events(slow_events or n_events)
    out: dict[str, Any] = {"events": len(evs), "events_akhcfs": len(slow), "scenarios": len(scs), "workers": 1,
                           "batch_slots": batch_slots, "load_before": _load()}
    for label in controllers:
        c, opts, alone_opts, energy = THROUGHPUT_CASES.get(label, (label, {}, None, True))
        if c not in available():
            out[label] = {"skipped": "not registered"}
            continue
        e = slow if c == "akhcfs" else evs
        alone = opts if alone_opts is None else alone_opts
        res = {}
        for mode, slots, o in (("unbatched", 1, alone), ("batched", batch_slots, opts)):
            _warm_up([c], e, slots, {c: o} if o else None, energy)
            r = _timed_sweep([c], scs, e, workers=1, batch_slots=slots, controller_options={c: o} if o else None,
                             energy=energy)
            res[mode] = _throughput(r["timings"], r["wall_s"])
        u, b = res["unbatched"]["steps_per_s_per_core"], res["batched"]["steps_per_s_per_core"]
        out[label] = {**res["batched"], "unbatched": res["unbatched"], "options": opts, "options_unbatched": alone,
                      "energy": energy, "batched_over_unbatched": round(b / u, 2) if u and b else None}
    out["load_after"] = _load()
    return out


def bench_parallel_efficiency(controller: str | Sequence[str] = "hcfs", n_events: int = 30,
                              scenarios: Sequence[str] | None = None, batch_slots: int = DEFAULT_SLOTS
                              ) -> dict[str, Any]:
    """The same task list with 1 and 2 workers: efficiency = T1 / (2 T2) on end-to-end wall times.

    Also the utilisation (sum of in-worker run times over workers x wall) and the per-run slowdown with two
    workers (mean in-worker run time with 2 over that with 1: CPU contention, e.g. from other processes).
    """
    scs = list(scenarios or mixed_scenarios(4))
    evs = shipped_test_events(n_events)
    res = {}
    ctl = [controller] if isinstance(controller, str) else list(controller)
    _warm_up(ctl, evs, batch_slots)
    load0 = _load()
    for w in (1, 2):
        r = _timed_sweep(ctl, scs, evs, workers=w, batch_slots=batch_slots)
        tim = r["timings"]
        res[w] = {"wall_s": r["wall_s"], "busy_s": float(tim["wall_s"].sum()), "runs": len(tim),
                  "mean_run_s": float(tim["wall_s"].mean())}
    t1, t2 = res[1]["wall_s"], res[2]["wall_s"]
    return {"controller": controller if isinstance(controller, str) else ",".join(controller),
            "batch_slots": batch_slots, "runs": res[1]["runs"], "events": len(evs),
            "scenarios": len(scs),
            "t1_s": round(t1, 2), "t2_s": round(t2, 2), "efficiency": round(t1 / (2.0 * t2), 3),
            "speedup": round(t1 / t2, 3),
            "utilisation_1": round(res[1]["busy_s"] / t1, 3), "utilisation_2": round(res[2]["busy_s"] / (2 * t2), 3),
            "per_run_slowdown_2_workers": round(res[2]["mean_run_s"] / res[1]["mean_run_s"], 3),
            "cores": os.cpu_count(), "load_before": load0, "load_after": _load()}


def project_paper_scale(throughput: dict[str, Any], efficiency: float, workers: int = 2,
                        steps_per_controller: int = PAPER_STEPS_PER_CONTROLLER) -> dict[str, Any]:
    """Projected wall time of the paper-scale evaluation with ``workers`` workers at the measured efficiency.

    Per controller: ``steps / (steps_per_s_per_core x workers x efficiency)``; the total over the controllers
    measured (the paper's three plus CACC where present).
    """
    out: dict[str, Any] = {"steps_per_controller": steps_per_controller, "workers": workers,
                           "efficiency": efficiency, "per_controller_h": {}}
    total = 0.0
    for c, v in throughput.items():
        if c not in ("cacc", "td3", "hcfs", "akhcfs") or not isinstance(v, dict) or not v.get("steps_per_s_per_core"):
            continue
        h = steps_per_controller / (v["steps_per_s_per_core"] * workers * max(efficiency, 1e-9)) / 3600.0
        out["per_controller_h"][c] = round(h, 3)
        total += h
    out["total_h"] = round(total, 3)
    out["core_h"] = round(sum(steps_per_controller / throughput[c]["steps_per_s_per_core"] / 3600.0
                              for c in out["per_controller_h"]), 3)
    return out


def bench_memory(n_runs: int = 1000, checkpoints: Sequence[int] = (100, 1000), workers: int = 2,
                 max_steps: int = 100, controller: str = "cacc") -> dict[str, Any]:
    """Worker RSS over a long sweep of cheap runs, recycling off: peak and current RSS at each checkpoint.

    Runs are CACC on the first ``max_steps`` steps of test events in every scenario (enough events for
    ``n_runs`` runs). At each checkpoint (runs finished, in completion order) the largest peak RSS (``ru_maxrss``)
    and the largest current RSS (``VmRSS``) any worker reported so far.
    """
    scs = mixed_scenarios(4)
    evs = shipped_test_events(math.ceil(n_runs / len(scs)))
    r = _timed_sweep([controller], scs, evs, workers=workers, max_steps=max_steps, max_tasks_per_child=None)
    tim = r["timings"].sort_values("finished_unix").reset_index(drop=True)
    out: dict[str, Any] = {"controller": controller, "runs": len(tim), "workers": workers, "max_steps": max_steps,
                           "max_tasks_per_child": None, "wall_s": round(r["wall_s"], 2),
                           "worker_pids": sorted(int(p) for p in tim["worker_pid"].unique()), "at": {}}
    for n in checkpoints:
        upto = tim.iloc[: min(n, len(tim))]
        out["at"][int(n)] = {"runs": len(upto), "peak_rss_mb": round(float(upto["maxrss_mb"].max()), 1),
                             "rss_mb": round(float(upto["rss_mb"].max()), 1)}
    first, last = out["at"][int(checkpoints[0])], out["at"][int(checkpoints[-1])]
    out["peak_growth_mb"] = round(last["peak_rss_mb"] - first["peak_rss_mb"], 1)
    out["flat"] = bool(out["peak_growth_mb"] <= max(20.0, 0.05 * first["peak_rss_mb"]))
    return out


def run_all(quick: bool = False) -> dict[str, Any]:
    """Every sweep benchmark and the paper-scale projection.

    Full: throughput unbatched and batched on 10 test events x 15 scenarios per controller (AK-HCFS at its default
    depth M, at depth N and with the fastest kernel against the reference: 2 events; each of the four also without
    energy, ``--no-energy``), parallel efficiency on 60 x 15
    runs each of HCFS and AK-HCFS (a sweep long
    enough that the workers' start-up does not dominate, as at paper scale), memory over 1000 runs (checkpoints 100
    and 1000); the projection also with AK-HCFS's fastest kernel (``projection_fastest``) and without energy
    (``projection_no_energy``).
    ``quick`` (a smoke run, seconds per benchmark): 1 event x 15 scenarios, 2 x 15 runs, memory over 150 runs
    (checkpoints 100 and 150).
    """
    ctl = [c for c in THROUGHPUT_CASES if THROUGHPUT_CASES[c][0] in available()]
    thr = bench_throughput(ctl, n_events=1 if quick else 10, slow_events=1 if quick else 2)
    eff_ctl = [c for c in ("hcfs", "akhcfs") if c in available()] or ctl[:1]
    eff = bench_parallel_efficiency(eff_ctl, n_events=2 if quick else 60)
    mem = bench_memory(n_runs=150 if quick else 1000, checkpoints=(100, 150) if quick else (100, 1000))
    out = {"machine": machine(), "throughput": thr, "parallel_efficiency": eff,
           "projection": project_paper_scale(thr, eff["efficiency"], workers=2), "memory": mem, "quick": quick}
    fastest = thr.get("akhcfs_fastest")
    if isinstance(fastest, dict) and fastest.get("steps_per_s_per_core"):  # AK-HCFS with its fastest kernel
        out["projection_fastest"] = project_paper_scale({**thr, "akhcfs": fastest}, eff["efficiency"], workers=2)
    no_energy = {c: thr.get(f"{c}_no_energy") for c in ("cacc", "td3", "hcfs", "akhcfs")}
    if all(isinstance(v, dict) and v.get("steps_per_s_per_core") for v in no_energy.values()):
        out["projection_no_energy"] = project_paper_scale(no_energy, eff["efficiency"], workers=2)
    return out
