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
    return "\n".join(lines) + "\n"


def main(quick: bool = False, out_dir: Path | str = "benchmarks") -> int:
    """Run the benchmarks and write ``results.json`` and ``RESULTS.md`` under ``out_dir``."""
    from akhcfs_sumo.experiment import write_atomic

    out = Path(out_dir)
    res: dict[str, Any] = {"date": now_iso(), "machine": machine(), "code_version": code_version(),
                           "versions": versions(), "quick": quick}
    res["cosim_vs_floor"] = bench_cosim_vs_floor(n_events=8 if quick else 40, repeats=2 if quick else 5)
    write_atomic(out / "results.json", json.dumps(res, indent=2) + "\n")
    write_atomic(out / "RESULTS.md", render_markdown(res))
    print(render_markdown(res))
    return 0
