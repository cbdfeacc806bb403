"""What a run's record holds: its identity, the per-follower rows and every figure computed from its trace.

A record (``<out>/runs/<key>.json``) is the unit of resumption. :func:`run_record` turns a
:class:`~akhcfs_sumo.sim.run.RunResult` into its ``rows`` (the metrics of :mod:`akhcfs_sumo.metrics` plus string
stability, energy, leader speeds and, on stress events, avoidability), its ``run`` info, SUMO's energy per vehicle,
the last :data:`WINDOW_BEFORE` steps of a collision and, for the Case-2 event, the speed traces. The column lists
of every table built from records are defined here, once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.metrics import METRIC_COLUMNS, follower_metrics
from akhcfs_sumo.sim.run import RunResult, Trace
from akhcfs_sumo.stress import avoidability_rows, last_avoidable_step
from akhcfs_sumo.sweep.tasks import Task

SCHEMA = "akhcfs-sweep-record/1"
"""Schema tag of every record file."""

WINDOW_BEFORE = 50
"""Steps kept before a collision in its record (Fig. 12)."""

RUN_INFO_COLUMNS = ["controller", "scenario", "event_id", "event_source", "seed", "steps", "n_steps_event",
                    "run_collision", "collision_step_run", "collision_pair", "collision_source",
                    "n_nonfinite_commands", "n_clipped_commands"]
"""Per-run columns that precede the per-follower metrics in ``results.csv`` (no wall time)."""

EXTRA_COLUMNS = ["leader_mean_speed", "leader_min_speed", "leader_max_speed", "ss_l2", "ss_inf", "ss_l2_head",
                 "distance_m", "fuel_mg", "co2_mg", "fuel_g_per_km", "co2_g_per_km", "avoidable_full_brake",
                 "full_brake_min_gap"]
"""Per-follower columns beyond :data:`akhcfs_sumo.metrics.METRIC_COLUMNS`."""

RESULTS_COLUMNS = RUN_INFO_COLUMNS + METRIC_COLUMNS + EXTRA_COLUMNS
"""Columns of the sweep's ``results.csv`` (one row per follower of every run)."""

EXPERIMENT_COLUMNS = [c for c in RUN_INFO_COLUMNS if c != "event_source"] + ["wall_s"] + METRIC_COLUMNS
"""Columns of ``akhcfs experiment``'s ``results.csv``: the run info with the run's wall time, then the metrics."""

RUNS_COLUMNS = ["controller", "scenario", "event_id", "event_source", "seed", "steps", "n_steps_event",
                "collision", "collision_step", "collision_follower", "collision_pair", "collision_source",
                "leader_mean_speed", "leader_min_speed", "leader_max_speed", "ss_l2_platoon", "followers_distance_m",
                "followers_fuel_mg", "followers_co2_mg", "emission_class", "last_avoidable_step",
                "first_follower_avoidable", "n_nonfinite_commands", "key"]
"""Columns of ``runs.csv`` (one row per run)."""

SORT_KEYS = ["controller", "scenario", "event_id", "seed"]
"""Deterministic order of every table."""

DECISION_COLUMNS = ["step", "vehicle", "N", "P_N", "R", "H", "a_td3", "a_cacc", "a"]
"""Columns of an AK-HCFS decision trace (``traces/<key>.decisions.csv``, controller option ``trace_decisions``)."""

def base_record(task: Task) -> dict[str, Any]:
    """The identity part of a record."""
    return {"schema": SCHEMA, "key": task.key, "mode": task.mode, "controller": task.controller,
            "scenario": task.scenario, "event_id": task.event.event_id, "event_source": task.event.source,
            "seed": task.seed, "config_hash": task.config_hash, "max_steps": task.max_steps}


def follower_rows(res: RunResult, cfg: Config) -> list[dict[str, Any]]:
    """The run info and the metrics of every follower of one run (one row per follower, no wall time)."""
    base = {
        "controller": res.controller, "scenario": res.scenario, "event_id": res.event_id, "seed": res.seed,
        "steps": res.steps, "n_steps_event": res.n_steps_event, "run_collision": res.collision,
        "collision_step_run": res.collision_step,
        "collision_pair": "-".join(res.collision_pair) if res.collision_pair else "",
        "collision_source": res.collision_source, "n_nonfinite_commands": res.n_nonfinite_commands,
        "n_clipped_commands": res.n_clipped_commands,
    }
    return [{**base, **m} for m in follower_metrics(res, cfg)]


def run_record(res: RunResult, event: Event, cfg: Config, stress: bool = False,
               keep_trace: bool = False) -> dict[str, Any]:
    """The ``rows``, ``run``, ``energy``, ``collision_window`` and ``traces`` parts of a run's record."""
    tr = res.trace
    rows = follower_rows(res, cfg)
    for r in rows:
        r["event_source"] = event.source
    lead = {"leader_mean_speed": float(np.mean(event.v)), "leader_min_speed": float(np.min(event.v)),
            "leader_max_speed": float(np.max(event.v))}
    ss = string_stability(tr)
    en = energy_rows(res)
    av: list[dict[str, Any]] = []
    if stress:
        av = avoidability_rows(res, event, cfg)
    for j, r in enumerate(rows):
        r.update(lead)
        r.update({k: ss[j][k] for k in ("ss_l2", "ss_inf", "ss_l2_head")})
        r.update({k: en[j][k] for k in ("distance_m", "fuel_mg", "co2_mg", "fuel_g_per_km", "co2_g_per_km")})
        r["avoidable_full_brake"] = av[j]["avoidable_full_brake"] if av else None
        r["full_brake_min_gap"] = av[j]["full_brake_min_gap"] if av else math.nan
    col_f = collision_follower(res)
    window = None
    last_ok = None
    if res.collision and col_f is not None:
        last_ok = last_avoidable_step(tr, col_f, res.collision_step, cfg, event=event)
        window = collision_window(tr, col_f, res.collision_step, res.scenario)
        window["last_avoidable_step"] = last_ok
    energy = res.extras.get("energy") or {}
    v = tr.v
    d = v - v.mean(axis=0)
    norms = np.sqrt((d ** 2).sum(axis=0))
    tol = 1e-3 * math.sqrt(max(len(v), 1))
    fol = slice(1, None)
    run = {
        "steps": res.steps, "n_steps_event": res.n_steps_event, "collision": res.collision,
        "collision_step": res.collision_step, "collision_follower": col_f,
        "collision_pair": "-".join(res.collision_pair) if res.collision_pair else "",
        "collision_source": res.collision_source, "n_nonfinite_commands": res.n_nonfinite_commands,
        "n_clipped_commands": res.n_clipped_commands, **lead,
        "ss_l2_platoon": float(norms[-1] / norms[0]) if norms[0] > tol else math.nan,
        "followers_distance_m": float(sum(r["distance_m"] for r in rows)),
        "followers_fuel_mg": float(np.sum(energy.get("fuel_mg", [math.nan])[fol])) if energy else math.nan,
        "followers_co2_mg": float(np.sum(energy.get("co2_mg", [math.nan])[fol])) if energy else math.nan,
        "emission_class": energy.get("emission_class", ""), "last_avoidable_step": last_ok,
        "first_follower_avoidable": av[0]["avoidable_full_brake"] if av else None,
    }
    out: dict[str, Any] = {"rows": rows, "run": run,
                           "energy": {"fuel_mg": list(energy.get("fuel_mg", [])),
                                      "co2_mg": list(energy.get("co2_mg", [])),
                                      "distance_m": [float(tr.x[-1, i] - tr.x[0, i]) for i in range(tr.x.shape[1])],
                                      "emission_class": energy.get("emission_class", "")},
                           "collision_window": window, "traces": None}
    if keep_trace:
        out["traces"] = {"dt": tr.dt, "v_head": tr.v[:, 0].tolist(), "v_last": tr.v[:, -1].tolist()}
    return out


def collision_follower(res: RunResult) -> int | None:
    """Index of the follower that hit its predecessor (1 = right behind the head), None without a collision."""
    return res.collision_follower if res.collision else None


def string_stability(trace: Trace) -> list[dict[str, float]]:
    """Per follower i: how a speed disturbance grows or shrinks from its predecessor to it.

    With ``d_j = v_j - mean(v_j)`` over the run (the mean removed): ``ss_l2 = ||d_i||_2 / ||d_{i-1}||_2`` (equal
    to the ratio of the standard deviations), ``ss_inf = max|d_i| / max|d_{i-1}|`` and ``ss_l2_head =
    ||d_i||_2 / ||d_0||_2`` (against the platoon head). A ratio <= 1 damps the disturbance (string stable). NaN
    where the denominator's vehicle barely varies (standard deviation below 1 mm/s).
    """
    v = np.asarray(trace.v, dtype=float)
    d = v - v.mean(axis=0)
    l2 = np.sqrt((d ** 2).sum(axis=0))
    inf = np.abs(d).max(axis=0) if len(d) else np.zeros(v.shape[1])
    tol_l2 = 1e-3 * math.sqrt(max(len(v), 1))
    tol_inf = 1e-3
    out = []
    for i in range(1, v.shape[1]):
        out.append({"follower": i,
                    "ss_l2": float(l2[i] / l2[i - 1]) if l2[i - 1] > tol_l2 else math.nan,
                    "ss_inf": float(inf[i] / inf[i - 1]) if inf[i - 1] > tol_inf else math.nan,
                    "ss_l2_head": float(l2[i] / l2[0]) if l2[0] > tol_l2 else math.nan})
    return out


def energy_rows(res: RunResult) -> list[dict[str, float]]:
    """Per follower: distance driven [m], SUMO's fuel and CO2 [mg] and their rates per vehicle-km [g/km].

    ``mg / m`` equals ``g / km``. NaN where the backend recorded no emissions or the vehicle moved under 1 m.
    """
    tr = res.trace
    energy = res.extras.get("energy") or {}
    fuel = energy.get("fuel_mg") or []
    co2 = energy.get("co2_mg") or []
    out = []
    for i in range(1, tr.x.shape[1]):
        dist = float(tr.x[-1, i] - tr.x[0, i])
        f = float(fuel[i]) if i < len(fuel) else math.nan
        c = float(co2[i]) if i < len(co2) else math.nan
        ok = dist >= 1.0
        out.append({"follower": i, "distance_m": dist, "fuel_mg": f, "co2_mg": c,
                    "fuel_g_per_km": f / dist if ok else math.nan, "co2_g_per_km": c / dist if ok else math.nan})
    return out


def trace_window(trace: Trace, start: int, end: int, vehicles: Sequence[int], scenario: str) -> dict[str, Any]:
    """Rows ``start..end`` (clipped to the trace) of the given vehicles: x, v, a, gap to the predecessor, command."""
    last = trace.x.shape[0] - 1
    s, e = max(0, int(start)), min(int(end), last)
    kinds = ["head", *scenario]
    gaps = trace.gaps
    veh = []
    for j in vehicles:
        j = int(j)
        rows = slice(s, e + 1)
        u = trace.u[s:min(e, trace.u.shape[0]), j] if trace.u.size else np.zeros(0)
        veh.append({"index": j, "kind": kinds[j] if j < len(kinds) else "?",
                    "x": trace.x[rows, j].tolist(), "v": trace.v[rows, j].tolist(), "a": trace.a[rows, j].tolist(),
                    "gap": gaps[rows, j - 1].tolist() if j >= 1 else None,
                    "u": [None if not math.isfinite(q) else float(q) for q in u.tolist()]})
    return {"start": s, "end": e, "requested": [int(start), int(end)], "dt": trace.dt, "vehicles": veh}


def collision_window(trace: Trace, follower: int, step: int, scenario: str,
                     before: int = WINDOW_BEFORE) -> dict[str, Any]:
    """The last ``before`` steps up to a collision: the colliding follower, its predecessor and the one ahead."""
    vehicles = [j for j in (follower - 2, follower - 1, follower) if j >= 0]
    w = trace_window(trace, step - before, step, vehicles, scenario)
    w.update({"collision_step": int(step), "follower": int(follower)})
    return w
