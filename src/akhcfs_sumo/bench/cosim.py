"""Co-simulation benchmarks: Python-controlled runs against SUMO's own floor, per controller, AK-HCFS latency.

:func:`bench_cosim_vs_floor` and :func:`bench_batch_vs_floor` compare the Python-controlled throughput (alone, and
batched through SWIG or the C++ fast step) with SUMO's own models; :func:`bench_controllers` measures every
controller, :func:`bench_akhcfs_latency` AK-HCFS's decision latency. What each measures and its target:
docs/architecture.md, section "Co-simulation benchmarks (`akhcfs_sumo.bench.cosim`)".
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.report.paper import PAPER_STEPS_PER_CONTROLLER
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS, Job, run_batch, run_floor_batch
from akhcfs_sumo.sim.cosim import SumoPlatoon
from akhcfs_sumo.sim.fast_step import ENV, fallbacks, forced_off, load_extension
from akhcfs_sumo.sim.run import head_start_position, run_event
from akhcfs_sumo.vehicles.platoon import PlatoonState, initial_state


def shipped_test_events(n: int) -> list[Event]:
    """The first ``n`` test events of the shipped catalogue."""
    return list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n]


def _head_speeds(event: Event, dt: float) -> list[float]:
    """The head's replayed next speeds ``(x_{k+1} - x_k) / dt`` of an event."""
    x = np.asarray(event.x, dtype=float)
    speeds: list[float] = ((x[1:] - x[:-1]) / dt).tolist()
    return speeds


def bench_cosim_vs_floor(n_events: int = 40, repeats: int = 5, scenario: str = "HAAA") -> dict[str, Any]:
    """Steps/s of CACC-controlled runs vs the SUMO-only floor on the same events (median of ``repeats``)."""
    cfg = Config()
    events = shipped_test_events(n_events)
    ctl = make_controller("cacc", cfg)
    sumo = SumoPlatoon(cfg)
    total_steps = sum(e.n_samples - 1 for e in events)
    run_event(events[0], scenario, ctl, cfg, backend=sumo)  # warm-up: SUMO start
    t_py, t_floor = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        steps = 0
        for ev in events:
            steps += run_event(ev, scenario, ctl, cfg, backend=sumo).steps
        t_py.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for ev in events:
            st = initial_state(float(ev.v[0]), head_start_position(ev, len(scenario), cfg), scenario, cfg)
            sumo.reset(st, scenario, sumo_models=True)
            sumo.run_floor(_head_speeds(ev, cfg.sim.dt))
        t_floor.append(time.perf_counter() - t0)
    sumo.close()
    py, fl = statistics.median(t_py), statistics.median(t_floor)
    return {
        "scenario": scenario, "events": len(events), "steps_per_repeat": total_steps, "repeats": repeats,
        "python_cacc_steps_per_s": round(steps / py), "sumo_only_steps_per_s": round(total_steps / fl),
        "ratio": round((steps / py) / (total_steps / fl), 3), "target_ratio": 0.5,
        "python_cacc_s": round(py, 4), "sumo_only_s": round(fl, 4),
        "note": "collision-free steps only for the Python run (a collision ends a run); ratio = fraction of "
                "SUMO-only throughput kept",
    }


def bench_batch_vs_floor(n_events: int = 20, repeats: int = 3,
                         slot_counts: tuple[int, ...] = (1, 8, 16, 32, 64)) -> dict[str, Any]:
    """Python-controlled CACC batched against the batched SUMO-only floor, for several batch sizes B.

    All step the same runs (every test event x 15 scenarios) through B roads of the batch network, refilling a
    road when its run ends; the Python side decides every AV (:func:`~akhcfs_sumo.sim.batch.run_batch`, no
    emissions), once with libsumo's calls through SWIG one by one (``fast=False``) and once through the C++ fast
    step (:mod:`akhcfs_sumo.sim.fast_step`, the same runs), the floor leaves every follower to SUMO's models
    (:func:`~akhcfs_sumo.sim.batch.run_floor_batch`). Interleaved repetitions, medians; the ratios are Python
    CACC steps/s over the floor's (target >= 0.8 through the fast step). Where the fast step is unavailable its
    columns are left out and ``fast_step`` says why. The B with the most Python CACC steps/s is reported as the
    best.
    """
    cfg = Config()
    events = shipped_test_events(n_events)
    jobs = [Job(e, sc) for e in events for sc in mixed_scenarios(4)]
    ctl = make_controller("cacc", cfg)
    why = load_extension()
    fast = not isinstance(why, str) and not forced_off()
    for f in ((False, True) if fast else (False,)):
        list(run_batch(jobs[:4], lambda j: ctl, cfg, slots=4, fast=f))  # warm-up: SUMO start, kernels
    fast = fast and not fallbacks()
    rows = []
    for b in slot_counts:
        t_py, t_fast, t_fl, steps, fsteps = [], [], [], 0, 0
        for _ in range(repeats):
            t0 = time.perf_counter()
            steps = sum(r.steps for _, r in run_batch(jobs, lambda j: ctl, cfg, slots=b, fast=False))
            t_py.append(time.perf_counter() - t0)
            if fast:
                t0 = time.perf_counter()
                fast_steps = sum(r.steps for _, r in run_batch(jobs, lambda j: ctl, cfg, slots=b))
                t_fast.append(time.perf_counter() - t0)
                assert fast_steps == steps, (fast_steps, steps)  # the same runs
            t0 = time.perf_counter()
            fsteps = run_floor_batch(jobs, cfg, slots=b)
            t_fl.append(time.perf_counter() - t0)
        py, fl = steps / statistics.median(t_py), fsteps / statistics.median(t_fl)
        row: dict[str, Any] = {"slots": b, "python_cacc_steps_per_s": round(py), "sumo_only_steps_per_s": round(fl),
                               "ratio": round(py / fl, 3)}
        if fast:
            fa = steps / statistics.median(t_fast)
            row.update(fast_cacc_steps_per_s=round(fa), ratio_fast=round(fa / fl, 3))
        rows.append(row)
    fast = fast and not fallbacks()
    best = max(rows, key=lambda r: r.get("fast_cacc_steps_per_s", r["python_cacc_steps_per_s"]))
    return {"events": len(events), "scenarios": 15, "runs": len(jobs), "steps": fsteps, "repeats": repeats,
            "by_slots": rows if fast else [{k: v for k, v in r.items() if "fast" not in k} for r in rows],
            "best_slots": best["slots"], "default_slots": DEFAULT_SLOTS, "target_ratio_fast": 0.8,
            "fast_step": "used" if fast else (why if isinstance(why, str) else
                                              "; ".join(fallbacks()) or f"forced off ({ENV}=0)"),
            "note": "ratio = Python CACC steps/s over SUMO-only steps/s at the same batch size; ratio_fast the same "
                    "through the C++ fast step"}


def bench_controllers(n_events: int = 6, controllers: tuple[str, ...] = ("cacc", "td3", "hcfs", "akhcfs"),
                      scenarios: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Sim-steps/s of each controller in SUMO beside the SUMO-only floor, same events and scenarios, one core.

    Scenarios default to all 15 four-follower ones (so the AV count per step is the paper's mix); the time per
    step gives the projected wall time of the paper-scale evaluation (4,157,745 steps per controller).
    """
    cfg = Config()
    scs = list(scenarios or mixed_scenarios(4))
    events = shipped_test_events(n_events)
    sumo = SumoPlatoon(cfg)
    out: dict[str, Any] = {"events": len(events), "scenarios": len(scs)}
    t0 = time.perf_counter()
    steps = 0
    for ev in events:
        for sc in scs:
            st = initial_state(float(ev.v[0]), head_start_position(ev, len(sc), cfg), sc, cfg)
            sumo.reset(st, sc, sumo_models=True)
            steps += sumo.run_floor(_head_speeds(ev, cfg.sim.dt))
    floor = steps / (time.perf_counter() - t0)
    out["sumo_only"] = {"steps_per_s": round(floor), "us_per_step": round(1e6 / floor, 2)}
    for name in controllers:
        ctl = make_controller(name, cfg)
        run_event(events[0], scs[0], ctl, cfg, backend=sumo, max_steps=5)  # compile / warm up
        t0 = time.perf_counter()
        steps = 0
        for ev in events:
            for sc in scs:
                steps += run_event(ev, sc, ctl, cfg, backend=sumo).steps
        sps = steps / (time.perf_counter() - t0)
        out[name] = {"steps_per_s": round(sps), "us_per_step": round(1e6 / sps, 2),
                     "ratio_to_sumo_only": round(sps / floor, 3),
                     "projected_paper_scale_core_h": round(PAPER_STEPS_PER_CONTROLLER / sps / 3600, 3)}
    sumo.close()
    core_h = sum(out[c]["projected_paper_scale_core_h"] for c in ("td3", "hcfs", "akhcfs") if c in out)
    out["projected_td3_hcfs_akhcfs"] = {"core_hours": round(core_h, 3), "wall_h_2_cores_ideal": round(core_h / 2, 3),
                                        "target_wall_h": 1.0}
    return out


LATENCY_SETTINGS: tuple[tuple[str, str, str], ...] = (
    ("depth_N", "N", "decided"),
    ("depth_M_default", "M", "decided"),
    ("depth_M_decided_fast_tanh", "M", "decided_fast_tanh"),
)
"""the decision-latency benchmark's rows: label, ``akhcfs.mcts_depth``, ``akhcfs.mcts_kernel``"""


def bench_akhcfs_latency(n_events: int = 4, scenario: str = "HAAA", timings: int = 3) -> dict[str, Any]:
    """AK-HCFS decision latency (full 1000-iteration search) on states of real runs, one core: p50 / p99.

    Decisions are timed one by one on recorded platoon states of ``scenario`` runs (each the fastest of
    ``timings`` timings, all settings interleaved decision by decision so that a load change on the machine hits
    them alike): all decisions, those that ran the MCTS (N > 0), for each row of :data:`LATENCY_SETTINGS`. A row
    with another kernel than the default's at its depth also counts the decisions whose record (command, N,
    P_N, R, H) equals that of the default kernel (``same_as_default``).
    """
    cfg = Config()
    events = shipped_test_events(n_events)
    out: dict[str, Any] = {"scenario": scenario, "events": len(events), "iterations": 1000, "timings": timings}
    recorder: Any = make_controller("akhcfs", cfg)
    states: list[tuple[PlatoonState, int]] = []
    for ev in events:
        res = run_event(ev, scenario, recorder, cfg, backend=make_backend("model", cfg))
        tr = res.trace
        for k in range(res.steps):
            s = PlatoonState(k, list(tr.x[k]), list(tr.v[k]), list(tr.a[k]), tr.is_av, tr.length, tr.dt)
            states.extend((s, i) for i, f in enumerate(tr.is_av) if f)
    ctls: list[Any] = [make_controller("akhcfs", cfg, mcts_depth=depth, mcts_kernel=kernel)
                       for _, depth, kernel in LATENCY_SETTINGS]  # AK-HCFS controllers: decide() -> [a, N, ...]
    best = np.full((len(ctls), len(states)), np.inf)
    records = np.zeros((len(ctls), len(states), 7))
    for c in ctls:
        c.decide(*states[0])  # compile outside the timings
    for rep in range(timings):
        for n, (s, i) in enumerate(states):
            for j, c in enumerate(ctls):
                t0 = time.perf_counter()
                o = c.decide(s, i)
                best[j, n] = min(best[j, n], time.perf_counter() - t0)
                if rep == 0:
                    records[j, n] = o
    for j, (key, depth, kernel) in enumerate(LATENCY_SETTINGS):
        la, na = best[j] * 1e3, records[j, :, 1]
        m = na > 0
        out[key] = {
            "depth": depth, "kernel": kernel,
            "decisions": len(la), "mcts_share": round(float(m.mean()), 3),
            "p50_ms": round(float(np.percentile(la, 50)), 4), "p99_ms": round(float(np.percentile(la, 99)), 4),
            "max_ms": round(float(la.max()), 4),
            "mcts_p50_ms": round(float(np.percentile(la[m], 50)), 4) if m.any() else None,
            "mcts_p99_ms": round(float(np.percentile(la[m], 99)), 4) if m.any() else None,
            "N_histogram": np.bincount(na.astype(int), minlength=11).tolist(),
        }
        ref = next((r for r, (_, d, k) in enumerate(LATENCY_SETTINGS) if d == depth and k == "decided"), j)
        if ref != j:
            same = np.all((records[j, :, :5] == records[ref, :, :5])
                          | (np.isnan(records[j, :, :5]) & np.isnan(records[ref, :, :5])), axis=1)
            out[key]["same_as_default"] = int(same.sum())
    out["target_p99_ms"] = 0.4
    return out
