"""``make bench``: throughput of the co-simulation against SUMO's own floor, measured in the same run.

Results go to ``benchmarks/results.json`` (machine-readable, with the machine described) and
``benchmarks/RESULTS.md`` (a readable table). Timings live here, never in tests.

Figures:

* ``cosim_vs_floor``: sim-steps per second of CACC-controlled ``HAAA`` runs (Python decides every AV's command
  every step, reads the whole platoon back, records the trace) against the same platoon with every follower
  left to SUMO's own models (humans IDM, AVs SUMO's CACC; only the head's replay ``setSpeed`` per step), on
  the same test events, interleaved, several repetitions; the ratio is the fraction of SUMO-only throughput
  the Python-controlled run keeps (target >= 0.5). Both include SUMO (re)loading and platoon insertion.
"""

from __future__ import annotations

import json
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.provenance import code_version, machine, now_iso, versions


def _head_speeds(event: Any, dt: float) -> list[float]:
    x = np.asarray(event.x, dtype=float)
    return ((x[1:] - x[:-1]) / dt).tolist()


def bench_cosim_vs_floor(n_events: int = 40, repeats: int = 5, scenario: str = "HAAA") -> dict[str, Any]:
    """Steps/s of CACC-controlled runs vs the SUMO-only floor on the same events (median of ``repeats``)."""
    from akhcfs_sumo.config import Config
    from akhcfs_sumo.controllers import make_controller
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE
    from akhcfs_sumo.sim.cosim import SumoPlatoon
    from akhcfs_sumo.sim.run import head_start_position, run_event
    from akhcfs_sumo.vehicles.platoon import initial_state

    cfg = Config()
    events = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n_events]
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


PAPER_STEPS_PER_CONTROLLER = 4_157_745
"""Simulation steps of the paper's evaluation per controller (Section 1)."""


def bench_controllers(n_events: int = 6, controllers: tuple[str, ...] = ("cacc", "td3", "hcfs", "akhcfs"),
                      scenarios: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Sim-steps/s of each controller in SUMO beside the SUMO-only floor, same events and scenarios, one core.

    Scenarios default to all 15 four-follower ones (so the AV count per step is the paper's mix); the time per
    step gives the projected wall time of the paper-scale evaluation (4,157,745 steps per controller).
    """
    from akhcfs_sumo.config import Config
    from akhcfs_sumo.controllers import make_controller
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE
    from akhcfs_sumo.scenarios import mixed_scenarios
    from akhcfs_sumo.sim.cosim import SumoPlatoon
    from akhcfs_sumo.sim.run import head_start_position, run_event
    from akhcfs_sumo.vehicles.platoon import initial_state

    cfg = Config()
    scs = list(scenarios or mixed_scenarios(4))
    events = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n_events]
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


def bench_akhcfs_latency(n_events: int = 4, scenario: str = "HAAA") -> dict[str, Any]:
    """AK-HCFS decision latency (full 1000-iteration search) on states of real runs, one core: p50 / p99.

    Decisions are timed one by one on recorded platoon states of ``scenario`` runs: all decisions, those that
    ran the MCTS (N > 0), and the worst-case setting ``mcts_depth: M`` (every search 10 levels deep).
    """
    from akhcfs_sumo.config import Config
    from akhcfs_sumo.controllers import make_controller
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE
    from akhcfs_sumo.sim.run import ModelBackend, run_event
    from akhcfs_sumo.vehicles.platoon import PlatoonState

    cfg = Config()
    events = list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n_events]
    out: dict[str, Any] = {"scenario": scenario, "events": len(events), "iterations": 1000}
    for depth in ("N", "M"):
        ak = make_controller("akhcfs", cfg, mcts_depth=depth)
        lat, ns = [], []
        for ev in events:
            res = run_event(ev, scenario, ak, cfg, backend=ModelBackend(cfg))
            tr = res.trace
            for k in range(res.steps):
                s = PlatoonState(k, list(tr.x[k]), list(tr.v[k]), list(tr.a[k]), tr.is_av, tr.length, tr.dt)
                for i in (j for j, f in enumerate(tr.is_av) if f):
                    t0 = time.perf_counter()
                    o = ak.decide(s, i)
                    lat.append(time.perf_counter() - t0)
                    ns.append(o[1])
        la, na = np.array(lat) * 1e3, np.array(ns)
        m = na > 0
        key = "default_depth_N" if depth == "N" else "worst_case_depth_M"
        out[key] = {
            "decisions": len(la), "mcts_share": round(float(m.mean()), 3),
            "p50_ms": round(float(np.percentile(la, 50)), 4), "p99_ms": round(float(np.percentile(la, 99)), 4),
            "max_ms": round(float(la.max()), 4),
            "mcts_p50_ms": round(float(np.percentile(la[m], 50)), 4) if m.any() else None,
            "mcts_p99_ms": round(float(np.percentile(la[m], 99)), 4) if m.any() else None,
            "N_histogram": np.bincount(na.astype(int), minlength=11).tolist(),
        }
    out["target_p99_ms"] = 2.0
    return out


def bench_td3_vs_sb3(steps: int = 4000, repeats: int = 2) -> dict[str, Any]:
    """Training throughput of this TD3 vs Stable-Baselines3's on the car-following env and on Pendulum-v1.

    Runs ``benchmarks/td3_pendulum.py --compare-sb3`` (one single-threaded subprocess per measurement, the
    same hyperparameters for both: the paper's network sizes); needs the ``sb3`` extra.
    """
    import subprocess
    import sys

    from akhcfs_sumo.paths import REPO_ROOT

    script = REPO_ROOT / "benchmarks" / "td3_pendulum.py"
    out: dict[str, Any] = {}
    for env in ("akhcfs/CarFollowing-v0", "Pendulum-v1"):
        tmp = REPO_ROOT / "benchmarks" / f".sb3_{env.replace('/', '_')}.json"
        proc = subprocess.run([sys.executable, str(script), "--compare-sb3", "--env", env, "--compare-steps",
                               str(steps), "--compare-repeats", str(repeats), "--compare-configs",
                               "paper_sizes_update_every_50", "--out", str(tmp)], capture_output=True, text=True,
                              check=False)
        if proc.returncode != 0:
            out[env] = {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
            continue
        data = json.loads(tmp.read_text())
        tmp.unlink()
        sec = next(v for k, v in data.items() if k.startswith("sb3_comparison"))
        r = sec["paper_sizes_update_every_50"]
        out[env] = {"ours_steps_per_s": round(r["ours_median"]), "sb3_steps_per_s": round(r["sb3_median"]),
                    "ratio": round(r["ratio_vs_sb3"], 2), "steps": steps, "repeats": repeats, "target_ratio": 1.5}
    return out


def render_markdown(res: dict[str, Any]) -> str:
    """Readable table of the benchmark results."""
    m = res["machine"]
    lines = [
        "# Benchmarks", "",
        f"Measured {res['date']} on {m['cpu']} ({m['cores']} cores, {m['memory_gib']} GiB), {m['os']}; "
        f"code {res['code_version']}; " + ", ".join(f"{k} {v}" for k, v in res["versions"].items()) + ".",
        "Reproduce with `make bench`. Each figure compares against the simulator's own floor in the same run.",
        "",
        "## Co-simulation throughput: Python-controlled CACC vs SUMO-only (same platoon, same events)", "",
    ]
    c = res["cosim_vs_floor"]
    lines += [
        "| scenario | events | repeats | Python CACC [steps/s] | SUMO-only floor [steps/s] | ratio | target |",
        "|---|---|---|---|---|---|---|",
        f"| {c['scenario']} | {c['events']} | {c['repeats']} | {c['python_cacc_steps_per_s']:,} | "
        f"{c['sumo_only_steps_per_s']:,} | {c['ratio']:.3f} | >= {c['target_ratio']} |", "",
        "The Python-controlled run decides every AV's command each step (CACC, Eqs. 3-5), applies the lag of "
        "Eq. (22), reads the whole platoon back, checks gaps and records the trace; the floor only replays the "
        "head (humans on SUMO's IDM, AVs on SUMO's own CACC model). Both include SUMO reload and insertion.",
    ]
    if "controllers" in res:
        c = res["controllers"]
        lines += ["", f"## Controllers in the co-simulation ({c['events']} test events x {c['scenarios']} "
                      "four-follower scenarios, one core)", "",
                  "| controller | steps/s | us/step | ratio to SUMO-only | paper-scale (4,157,745 steps) [core-h] |",
                  "|---|---|---|---|---|",
                  f"| SUMO-only floor | {c['sumo_only']['steps_per_s']:,} | {c['sumo_only']['us_per_step']} | 1 | |"]
        for k in ("cacc", "td3", "hcfs", "akhcfs"):
            if k in c:
                r = c[k]
                lines.append(f"| {k} | {r['steps_per_s']:,} | {r['us_per_step']} | {r['ratio_to_sumo_only']} | "
                             f"{r['projected_paper_scale_core_h']} |")
        p = c["projected_td3_hcfs_akhcfs"]
        lines += ["", f"Projected paper-scale evaluation of TD3 + HCFS + AK-HCFS: {p['core_hours']} core-hours, "
                      f"{p['wall_h_2_cores_ideal']} h on this 2-core machine at ideal parallel efficiency "
                      f"(target < {p['target_wall_h']} h; the measured efficiency is in the sweep section)."]
    if "akhcfs_latency" in res:
        a = res["akhcfs_latency"]
        lines += ["", f"## AK-HCFS decision latency (full {a['iterations']}-iteration MCTS, one core, "
                      f"{a['scenario']}, {a['events']} test events)", "",
                  "| setting | decisions | share with MCTS | p50 [ms] | p99 [ms] | max [ms] | MCTS-only p50 | "
                  "MCTS-only p99 |", "|---|---|---|---|---|---|---|---|"]
        for k in ("default_depth_N", "worst_case_depth_M"):
            r = a[k]
            lines.append(f"| {k} | {r['decisions']} | {r['mcts_share']} | {r['p50_ms']} | {r['p99_ms']} | "
                         f"{r['max_ms']} | {r['mcts_p50_ms']} | {r['mcts_p99_ms']} |")
        lines += ["", f"Target p99 <= {a['target_p99_ms']} ms. N histogram (default): "
                      f"{a['default_depth_N']['N_histogram']} (N = 0: TD3 alone, no search)."]
    if "td3_vs_sb3" in res:
        lines += ["", "## TD3 training throughput vs Stable-Baselines3 (same env, same hyperparameters: actor 32-16 "
                      "tanh, critics 64-64 tanh (SB3 has one activation), buffer 20000, batch 100, update every 50, "
                      "1k warm-up; one thread each)", "",
                  "| env | ours [steps/s] | SB3 [steps/s] | ratio | target |", "|---|---|---|---|---|"]
        for env, r in res["td3_vs_sb3"].items():
            if "error" in r:
                lines.append(f"| {env} | error: {r['error']} | | | |")
            else:
                lines.append(f"| {env} | {r['ours_steps_per_s']:,} | {r['sb3_steps_per_s']:,} | {r['ratio']} | "
                             f">= {r['target_ratio']} |")
    if "sweep" in res:
        w = res["sweep"]
        t = w["throughput"]
        lines += ["", f"## Sweep throughput ({t['events']} test events x {t['scenarios']} scenarios per controller, "
                      f"{t['workers']} worker)", "",
                  "| controller | runs | runs/min | runs/min per busy core | sim-steps/s per core |",
                  "|---|---|---|---|---|"]
        for c in ("cacc", "td3", "hcfs", "akhcfs"):
            if c in t:
                r = t[c]
                lines.append(f"| {c} | {r['runs']} | {r['runs_per_min']:,} | {r['runs_per_min_per_core']:,} | "
                             f"{r['steps_per_s_per_core']:,} |")
        e, pj, m = w["parallel_efficiency"], w["projection"], w["memory"]
        at = {str(k): v for k, v in m["at"].items()}  # int keys in a live run, str keys after JSON
        lines += ["", f"Parallel efficiency ({e['controller']}, {e['runs']} runs): T1 = {e['t1_s']} s, T2 = "
                      f"{e['t2_s']} s, efficiency T1 / (2 T2) = {e['efficiency']} (target >= 0.85).", "",
                  f"Projected paper-scale evaluation ({pj['steps_per_controller']:,} steps per controller, "
                  f"{pj['workers']} workers at the measured efficiency): "
                  + ", ".join(f"{k} {v} h" for k, v in pj["per_controller_h"].items())
                  + f"; all four {pj['total_h']} h ({pj['core_h']} core-h); TD3 + HCFS + AK-HCFS "
                  f"{round(sum(v for k, v in pj['per_controller_h'].items() if k != 'cacc'), 3)} h (target < 1 h).",
                  "", f"Memory per worker over a {m['runs']}-run sweep ({m['controller']}, {m['workers']} workers, "
                      f"no worker recycling): RSS {at['100']['rss_mb']} MB at 100 runs, "
                      f"{at['1000']['rss_mb']} MB at 1000 runs; peak {at['100']['peak_rss_mb']} / "
                      f"{at['1000']['peak_rss_mb']} MB (flat: {m['flat']})."]
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: Path | str = "benchmarks") -> int:
    """Run the benchmarks and write ``results.json`` and ``RESULTS.md`` under ``out_dir``."""
    from akhcfs_sumo.experiment import write_atomic

    out = Path(out_dir)
    res: dict[str, Any] = {"date": now_iso(), "machine": machine(), "code_version": code_version(),
                           "versions": versions(), "quick": quick}
    res["cosim_vs_floor"] = bench_cosim_vs_floor(n_events=8 if quick else 40, repeats=2 if quick else 5)
    res["controllers"] = bench_controllers(n_events=1 if quick else 6)
    res["akhcfs_latency"] = bench_akhcfs_latency(n_events=1 if quick else 4)
    res["td3_vs_sb3"] = bench_td3_vs_sb3(steps=1500 if quick else 4000, repeats=1 if quick else 2)
    from akhcfs_sumo import bench_sweep

    res["sweep"] = bench_sweep.run_all(quick=quick)
    write_atomic(out / "results.json", json.dumps(res, indent=2) + "\n")
    write_atomic(out / "RESULTS.md", render_markdown(res))
    print(render_markdown(res))
    return 0
