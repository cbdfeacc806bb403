"""``akhcfs evaluate``: the paper-scale evaluation sweep, in parallel over processes (or a Ray cluster), resumable.

Every (controller, scenario, event, seed) is one independent task. Tasks run in worker processes -- one libsumo
simulation per process, ``torch.set_num_threads(1)`` in every worker -- through the standard library's
``multiprocessing.Pool`` (spawn context, ``imap_unordered``, ``maxtasksperchild``) or, with backend ``ray``,
``ray.util.multiprocessing.Pool`` (joining ``RAY_ADDRESS`` when set, else a local Ray); the code path is the same.

Each finished run's record is written atomically by the parent to ``<out>/runs/<key>.json`` (key: controller,
scenario, event id, seed, config hash and event content hash): the per-follower rows (the metrics of
:mod:`akhcfs_sumo.metrics` plus string stability, energy, leader speeds, avoidability on stress events), the run
info, SUMO's fuel/CO2 per vehicle, and what the report needs beyond the table (for a collision the last 50 steps
of the colliding vehicle, its predecessor and the one ahead of that; for the Case-2 event the last follower's speed
trace). A rerun skips finished runs; an interrupted sweep (Ctrl-C, SIGTERM, a killed parent or worker) resumes,
and its final tables equal an uninterrupted sweep's: they are built from the records of the task list only,
sorted, with no wall-time columns (those are in ``timings.csv``). A run that fails (SUMO error, non-finite state,
exception, a worker process that died under it ``max_attempts`` times) is written to ``<out>/failed/<key>.json``
with its reason; the sweep goes on, the summary says so, and the next run of the same sweep retries it.

After the runs, a second phase re-runs, for every collision (up to ``max_cases_per_controller`` per controller),
each *other* controller on the same event, scenario and seed and keeps the same vehicles over the same steps
(``<out>/cases/``), so the report can put the collision beside the other controllers "at the same step" (Fig. 12).

Outputs (``<out>/``): ``results.csv`` (one row per follower of every run), ``runs.csv`` (one row per run),
``failed.csv``, ``timings.csv`` (wall times, worker memory), ``cases.csv`` (the companion windows), ``sweep.json``
(provenance: configs and their hashes, seeds, code and data versions, machine) and ``summary.md``.
``akhcfs report`` turns them into the paper's tables and figures.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from akhcfs_sumo.errors import ConfigError, DataError, UserError

if TYPE_CHECKING:
    import pandas as pd

    from akhcfs_sumo.config import Config
    from akhcfs_sumo.data.events import Event
    from akhcfs_sumo.sim.run import RunResult, Trace

SCHEMA = "akhcfs-sweep-record/1"
"""Schema tag of every record file."""

BACKENDS = ("process", "ray")
"""Supported execution backends."""

WINDOW_BEFORE = 50
"""Steps kept before a collision in its record (Fig. 12)."""

PAPER_STEPS_PER_CONTROLLER = 4_157_745
"""Simulation steps of the paper's evaluation per controller (Section 4.3)."""

RUN_INFO_COLUMNS = ["controller", "scenario", "event_id", "event_source", "seed", "steps", "n_steps_event",
                    "run_collision", "collision_step_run", "collision_pair", "collision_source",
                    "n_nonfinite_commands", "n_clipped_commands"]
"""Per-run columns that precede the per-follower metrics in ``results.csv`` (no wall time)."""

EXTRA_COLUMNS = ["leader_mean_speed", "leader_min_speed", "leader_max_speed", "ss_l2", "ss_inf", "ss_l2_head",
                 "distance_m", "fuel_mg", "co2_mg", "fuel_g_per_km", "co2_g_per_km", "avoidable_full_brake",
                 "full_brake_min_gap"]
"""Per-follower columns beyond :data:`akhcfs_sumo.metrics.METRIC_COLUMNS`."""

RUNS_COLUMNS = ["controller", "scenario", "event_id", "event_source", "seed", "steps", "n_steps_event",
                "collision", "collision_step", "collision_follower", "collision_pair", "collision_source",
                "leader_mean_speed", "leader_min_speed", "leader_max_speed", "ss_l2_platoon", "followers_distance_m",
                "followers_fuel_mg", "followers_co2_mg", "emission_class", "last_avoidable_step",
                "first_follower_avoidable", "n_nonfinite_commands", "key"]
"""Columns of ``runs.csv`` (one row per run)."""

SORT_KEYS = ["controller", "scenario", "event_id", "seed"]
"""Deterministic order of every table."""


class SweepError(UserError):
    """A sweep cannot be run as asked (bad argument, unwritable folder, backend unavailable)."""


# --------------------------------------------------------------------------------------------------------------
# Tasks and worker side
# --------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """One unit of work: a run (``mode = "run"``) or a companion window of a collision (``mode = "window"``).

    Attributes:
        key: the record's file name stem.
        mode: ``run`` or ``window``.
        controller: registered controller name.
        controller_options: keyword options of :func:`~akhcfs_sumo.controllers.make_controller`.
        cfg: the run's configuration.
        config_hash: hash of the configuration and the controller's description.
        scenario: H/A string.
        event: the leader event.
        seed: the run's seed.
        max_steps: stop after this many steps (None: the whole event).
        keep_trace: store the head's and the last follower's speed traces (the Case-2 event).
        stress: compute the full-braking avoidability of every follower (stress events).
        window: for ``mode = "window"``: ``{"start", "end", "vehicles", "of"}`` (rows, vehicle indices, source key).

    """

    key: str
    mode: str
    controller: str
    controller_options: tuple[tuple[str, Any], ...]
    cfg: Config
    config_hash: str
    scenario: str
    event: Event
    seed: int
    max_steps: int | None = None
    keep_trace: bool = False
    stress: bool = False
    window: dict[str, Any] | None = None


@dataclass(frozen=True)
class WorkerSettings:
    """What every worker process is set up with (passed to the pool initializer and carried by the sweep)."""

    inflight_dir: str | None = None
    """folder where each worker notes the key it is running (``<pid>`` files), to attribute a worker's death"""
    plugins: tuple[str, ...] = ()
    """modules to import in every worker (e.g. ones that register extra controllers)"""
    watch_parent: bool = False
    """exit when the parent process dies (process backend: orphaned pool workers would otherwise linger)"""
    torch_threads: int = 1
    """``torch.set_num_threads`` in every worker"""
    ignore_sigint: bool = True
    """ignore Ctrl-C in the worker (the parent handles it and terminates the pool)"""


_WORKER: dict[str, Any] = {"init": False, "tasks": 0, "backends": {}, "code_version": None}


def _init_worker(settings: WorkerSettings) -> None:
    """Pool initializer: ignore Ctrl-C (the parent handles it), one torch thread, plugins, parent watchdog."""
    if _WORKER["init"]:
        return
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, str(settings.torch_threads))
    if settings.ignore_sigint:
        with contextlib.suppress(ValueError):  # not the main thread (some Ray actors): nothing to do
            signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import torch

        torch.set_num_threads(settings.torch_threads)
    except ImportError:  # pragma: no cover - torch is a dependency
        pass
    import_plugins(settings.plugins)
    if settings.watch_parent:
        ppid = os.getppid()

        def watchdog() -> None:
            while True:
                time.sleep(1.0)
                if os.getppid() != ppid:
                    os._exit(3)

        threading.Thread(target=watchdog, name="akhcfs-parent-watchdog", daemon=True).start()
    _WORKER["settings"] = settings
    _WORKER["init"] = True


def import_plugins(modules: Iterable[str]) -> None:
    """Import each module (e.g. one registering a controller); SweepError naming the module if it fails."""
    import importlib

    for m in modules:
        try:
            importlib.import_module(m)
        except Exception as exc:
            raise SweepError(f"plugin module {m!r} could not be imported ({type(exc).__name__}: {exc})") from None


def _note_inflight(settings: WorkerSettings | None, key: str) -> None:
    """Note the key this worker is about to run (best effort; only where the folder exists)."""
    if settings is None or not settings.inflight_dir:
        return
    d = Path(settings.inflight_dir)
    if not d.is_dir():
        return
    p = d / str(os.getpid())
    tmp = d / f".{os.getpid()}.tmp"
    try:
        tmp.write_text(key)
        os.replace(tmp, p)
    except OSError:
        pass


def _rss_mb() -> tuple[float, float]:
    """(current RSS, peak RSS) of this process [MiB]."""
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    cur = math.nan
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    cur = int(line.split()[1]) / 1024.0
                    break
    except OSError:
        pass
    return cur, peak


def _task_rng_seed(task: Task) -> int:
    """A 32-bit seed of the run (controller, scenario, event, seed): global RNGs are seeded with it per task."""
    raw = f"{task.controller}|{task.scenario}|{task.event.event_id}|{task.seed}".encode()
    return int.from_bytes(hashlib.sha256(raw).digest()[:4], "little")


def _seed_globals(seed: int) -> None:
    """Seed Python's, numpy's and torch's global generators, so a run never depends on what ran before it."""
    import random

    import numpy as np

    random.seed(seed)
    np.random.seed(seed)
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(seed)


def execute_task(task: Task) -> dict[str, Any]:
    """Run one task in this process and return its record (``status`` ``ok`` or ``failed``); never raises.

    This is the function the pools map over. It is also usable in-process (one libsumo simulation per process).
    """
    settings = _WORKER.get("settings")
    if not _WORKER["init"]:  # called in-process (not as a pool worker): leave Ctrl-C alone
        _init_worker(settings or WorkerSettings(ignore_sigint=False))
        settings = _WORKER.get("settings")
    _note_inflight(settings, task.key)
    _WORKER["tasks"] += 1
    t0 = time.perf_counter()
    try:
        rec = _compute(task)
        rec["status"] = "ok"
    except Exception as exc:  # a failing run is recorded, the sweep goes on
        tb = traceback.format_exc(limit=8).strip().splitlines()
        rec = _base_record(task)
        rec.update({"status": "failed", "reason": one_line(f"{type(exc).__name__}: {exc}"), "traceback": tb[-12:]})
    rss, peak = _rss_mb()
    if _WORKER["code_version"] is None:
        from akhcfs_sumo.provenance import code_version

        _WORKER["code_version"] = code_version()
    rec["info"] = {"wall_s": round(time.perf_counter() - t0, 6), "worker_pid": os.getpid(),
                   "host": os.uname().nodename, "rss_mb": round(rss, 2), "maxrss_mb": round(peak, 2),
                   "worker_tasks": _WORKER["tasks"], "code_version": _WORKER["code_version"],
                   "finished_unix": round(time.time(), 3)}
    return rec


def one_line(text: object, limit: int = 400) -> str:
    """``text`` on one line, at most ``limit`` characters."""
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _base_record(task: Task) -> dict[str, Any]:
    """The identity part of a record."""
    return {"schema": SCHEMA, "key": task.key, "mode": task.mode, "controller": task.controller,
            "scenario": task.scenario, "event_id": task.event.event_id, "event_source": task.event.source,
            "seed": task.seed, "config_hash": task.config_hash, "max_steps": task.max_steps}


def _backend_for(cfg: Config) -> Any:
    """The worker's SumoPlatoon for ``cfg`` (emissions on); one libsumo simulation per process, reloaded per run."""
    from akhcfs_sumo.config import config_hash
    from akhcfs_sumo.sim.cosim import SumoPlatoon

    h = config_hash(cfg)
    cache = _WORKER["backends"]
    if h not in cache:
        cache.clear()
        cache[h] = SumoPlatoon(cfg, emissions=True)
    return cache[h]


def _compute(task: Task) -> dict[str, Any]:
    """The run itself and everything computed from its trace."""
    import numpy as np

    from akhcfs_sumo.controllers import make_controller
    from akhcfs_sumo.sim.cosim import road_length
    from akhcfs_sumo.sim.run import run_event

    cfg, ev = task.cfg, task.event
    _seed_globals(_task_rng_seed(task))
    controller = make_controller(task.controller, cfg, **dict(task.controller_options))
    backend = _backend_for(cfg)
    max_steps = task.max_steps
    if task.mode == "window" and task.window is not None:
        max_steps = int(task.window["end"]) if max_steps is None else min(max_steps, int(task.window["end"]))
    res = run_event(ev, task.scenario, controller, cfg, seed=task.seed, backend=backend, road=road_length(),
                    max_steps=max_steps)
    tr = res.trace
    for name in ("x", "v", "a"):
        arr = getattr(tr, name)
        bad = ~np.isfinite(arr)
        if bad.any():
            k, i = (int(j) for j in np.argwhere(bad)[0])
            raise FloatingPointError(f"non-finite {name} of vehicle {i} at step {k}")
    rec = _base_record(task)
    if task.mode == "window":
        w = task.window or {}
        rec["window"] = trace_window(tr, int(w["start"]), int(w["end"]), list(w["vehicles"]), task.scenario)
        rec["window"]["of"] = w.get("of", "")
        rec["run"] = {"steps": res.steps, "collision": res.collision, "collision_step": res.collision_step}
        return rec
    rec.update(run_record(res, ev, cfg, stress=task.stress, keep_trace=task.keep_trace))
    return rec


def run_record(res: RunResult, event: Event, cfg: Config, stress: bool = False,
               keep_trace: bool = False) -> dict[str, Any]:
    """The ``rows``, ``run``, ``energy``, ``collision_window`` and ``traces`` parts of a run's record."""
    import numpy as np

    from akhcfs_sumo.experiment import result_rows

    tr = res.trace
    rows = result_rows(res, cfg)
    for r in rows:
        r.pop("wall_s", None)
        r["event_source"] = event.source
    lead = {"leader_mean_speed": float(np.mean(event.v)), "leader_min_speed": float(np.min(event.v)),
            "leader_max_speed": float(np.max(event.v))}
    ss = string_stability(tr)
    en = energy_rows(res)
    av: list[dict[str, Any]] = []
    if stress:
        from akhcfs_sumo.stress import avoidability_rows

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
        from akhcfs_sumo.stress import last_avoidable_step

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
    if not res.collision or not res.collision_pair:
        return None
    vid = res.collision_pair[0]
    if vid.startswith("f") and "_" in vid:
        try:
            return int(vid[1:vid.index("_")])
        except ValueError:
            return None
    return None


def string_stability(trace: Trace) -> list[dict[str, float]]:
    """Per follower i: how a speed disturbance grows or shrinks from its predecessor to it.

    With ``d_j = v_j - mean(v_j)`` over the run (the mean removed): ``ss_l2 = ||d_i||_2 / ||d_{i-1}||_2`` (equal
    to the ratio of the standard deviations), ``ss_inf = max|d_i| / max|d_{i-1}|`` and ``ss_l2_head =
    ||d_i||_2 / ||d_0||_2`` (against the platoon head). A ratio <= 1 damps the disturbance (string stable). NaN
    where the denominator's vehicle barely varies (standard deviation below 1 mm/s).
    """
    import numpy as np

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
    import numpy as np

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


# --------------------------------------------------------------------------------------------------------------
# Case 2 (Fig. 13): the representative event
# --------------------------------------------------------------------------------------------------------------


def _modal_bin(values: Sequence[float], width: float = 1.0) -> tuple[float, dict[float, int]]:
    """The most populated ``width`` bin (floor) of ``values`` (ties: the lower bin) and all bin counts."""
    counts = Counter(math.floor(v / width) * width for v in values)
    best = max(counts.items(), key=lambda kv: (kv[1], -kv[0]))[0]
    return best, dict(sorted(counts.items()))


def case2_event(events: Sequence[Event], width: float = 1.0) -> dict[str, Any]:
    """The paper's Case-2 rule for the representative event (Fig. 13), on the given (test) events.

    1. Bin the events by the leader's mean speed (``width`` = 1 m/s bins) and keep the most populated bin (the
       paper: 13 groups of its 456 test events, the largest 86 events at 12-13 m/s).
    2. Within it, bin by the leader's minimum speed and, separately, by its maximum speed; keep the most populated
       group of each (paper: 9 groups, largest 27 at 5-6 m/s; 11 groups, largest 20 at 22-23 m/s).
    3. Among the events in both modal groups take the one with the largest minimum speed, then the largest maximum
       speed (paper: "the leading vehicle with the largest minimum speed and maximum speed in the group").

    Ties between bins go to the lower bin; ties between events to the smaller event id. If no event lies in both
    modal groups, the candidates are the modal minimum-speed group (``fallback = True``).
    """
    import numpy as np

    evs = [e for e in events]
    if not evs:
        raise DataError("no events to choose the Case-2 event from")
    mean = {e.event_id: float(np.mean(e.v)) for e in evs}
    vmin = {e.event_id: float(np.min(e.v)) for e in evs}
    vmax = {e.event_id: float(np.max(e.v)) for e in evs}
    mbin, mcounts = _modal_bin(list(mean.values()), width)
    group = [e.event_id for e in evs if math.floor(mean[e.event_id] / width) * width == mbin]
    lo_bin, lo_counts = _modal_bin([vmin[i] for i in group], width)
    hi_bin, hi_counts = _modal_bin([vmax[i] for i in group], width)
    in_lo = {i for i in group if math.floor(vmin[i] / width) * width == lo_bin}
    in_hi = {i for i in group if math.floor(vmax[i] / width) * width == hi_bin}
    cand = sorted(in_lo & in_hi)
    fallback = not cand
    if fallback:
        cand = sorted(in_lo)
    best = sorted(cand, key=lambda i: (-vmin[i], -vmax[i], i))[0]
    return {"event_id": best, "rule": "case2", "bin_width": width, "n_events": len(evs),
            "mean_bin": [mbin, mbin + width], "n_mean_bins": len(mcounts), "n_in_mean_bin": len(group),
            "min_bin": [lo_bin, lo_bin + width], "n_min_bins": len(lo_counts), "n_in_min_bin": len(in_lo),
            "max_bin": [hi_bin, hi_bin + width], "n_max_bins": len(hi_counts), "n_in_max_bin": len(in_hi),
            "n_candidates": len(cand), "fallback": fallback, "mean_speed": mean[best], "min_speed": vmin[best],
            "max_speed": vmax[best]}


# --------------------------------------------------------------------------------------------------------------
# Parent side: keys, records, pools
# --------------------------------------------------------------------------------------------------------------


def event_digest(event: Event) -> str:
    """Content hash of an event's trajectory (12 hex digits): a changed recording changes every key."""
    import numpy as np

    h = hashlib.sha256(event.event_id.encode())
    h.update(np.float64(event.dt).tobytes())
    for arr in (event.x, event.v):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()[:12]


def task_key(controller: str, scenario: str, event: Event, seed: int, chash: str, max_steps: int | None = None,
             window: dict[str, Any] | None = None) -> str:
    """The record key of a task (see :func:`akhcfs_sumo.experiment.run_key`), folding in event hash and options."""
    from akhcfs_sumo.experiment import run_key

    tag = f"{chash}.{event_digest(event)}"
    if max_steps is not None:
        tag += f".m{int(max_steps)}"
    if window is not None:
        tag += f".w{window['start']}-{window['end']}-{'_'.join(str(v) for v in window['vehicles'])}"
    return run_key(controller, scenario, event.event_id, seed, tag)


def _json_default(o: Any) -> Any:
    """JSON encoder for numpy scalars, arrays and paths."""
    if hasattr(o, "tolist"):
        return o.tolist()
    if hasattr(o, "item"):
        return o.item()
    return str(o)


def write_record(path: Path, rec: dict[str, Any]) -> None:
    """Write a record atomically."""
    from akhcfs_sumo.experiment import write_atomic

    write_atomic(path, json.dumps(rec, default=_json_default, separators=(",", ":")))


def read_record(path: Path, key: str | None = None) -> dict[str, Any] | None:
    """A valid record at ``path`` (right schema, status ok, matching key), else None (absent or damaged)."""
    try:
        rec = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(rec, dict) or rec.get("schema") != SCHEMA or rec.get("status") != "ok":
        return None
    if key is not None and rec.get("key") != key:
        return None
    return rec


def _alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc; signal 0 elsewhere)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat") as f:
            state = f.read().rsplit(")", 1)[1].split()[0]
        return state not in ("Z", "X")
    except (OSError, IndexError):
        return True


def _dead_inflight(inflight: Path | None) -> dict[int, str]:
    """Workers noted in ``inflight`` whose process is gone: pid -> the key they were running (files removed)."""
    out: dict[int, str] = {}
    if inflight is None or not inflight.is_dir():
        return out
    for p in inflight.iterdir():
        if not p.name.isdigit():
            continue
        pid = int(p.name)
        if not _alive(pid):
            try:
                out[pid] = p.read_text().strip()
            except OSError:
                out[pid] = ""
            p.unlink(missing_ok=True)
    return out


def _pool_crashes(pool: Any, seen: dict[int, Any]) -> list[tuple[int, int]]:
    """(pid, exit code) of multiprocessing pool workers that exited abnormally since the last call."""
    procs = getattr(pool, "_pool", None)
    if not isinstance(procs, list):
        return []
    for p in procs:
        if getattr(p, "pid", None) is not None:
            seen.setdefault(p.pid, p)
    out = []
    for pid, p in list(seen.items()):
        code = p.exitcode
        if code is not None:
            del seen[pid]
            if code != 0:
                out.append((pid, code))
    return out


class _Ray:
    """Ray lifecycle of one sweep: join ``RAY_ADDRESS`` when set, else start (and later stop) a local Ray."""

    def __init__(self, workers: int) -> None:
        try:
            import ray
        except ImportError:
            raise SweepError("backend 'ray' needs Ray: pip install 'akhcfs-sumo[ray]' (or pip install 'ray>=2.9')"
                             ) from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            addr = os.environ.get("RAY_ADDRESS")
            try:
                if addr:
                    ray.init(address=addr, logging_level="ERROR")
                else:
                    path = os.pathsep.join(p for p in sys.path if p and Path(p).is_dir())
                    ray.init(num_cpus=workers, include_dashboard=False, logging_level="ERROR",
                             object_store_memory=200 * 1024 * 1024,
                             runtime_env={"env_vars": {"PYTHONPATH": path}})
                    self.started = True
            except Exception as exc:
                raise SweepError(f"could not {'join Ray at ' + addr if addr else 'start a local Ray'}: "
                                 f"{one_line(exc, 200)}") from None
        cpus = int(ray.cluster_resources().get("CPU", 0))
        if cpus < workers:
            self.close()
            raise SweepError(f"--workers {workers}: the Ray cluster has only {cpus} CPUs")

    def pool(self, workers: int, settings: WorkerSettings, max_tasks_per_child: int | None) -> Any:
        """A ``ray.util.multiprocessing.Pool`` with the sweep's worker initializer."""
        from ray.util.multiprocessing import Pool

        return Pool(processes=workers, initializer=_init_worker, initargs=(settings,),
                    maxtasksperchild=max_tasks_per_child)

    def close(self) -> None:
        """Stop the local Ray this sweep started (a joined cluster is left running)."""
        if self.started:
            self.ray.shutdown()
            self.started = False


def _make_pool(backend: str, workers: int, settings: WorkerSettings, max_tasks_per_child: int | None,
               ray_ctx: _Ray | None) -> Any:
    """A pool of ``workers`` processes for ``backend``."""
    if backend == "ray":
        assert ray_ctx is not None
        return ray_ctx.pool(workers, settings, max_tasks_per_child)
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    return ctx.Pool(processes=workers, initializer=_init_worker, initargs=(settings,),
                    maxtasksperchild=max_tasks_per_child)


@dataclass
class _Progress:
    """Counters shown on the progress bar and returned in the summary."""

    done: int = 0
    failed: int = 0
    collisions: int = 0
    crashes: int = 0
    bar: Any = None

    def update(self, rec: dict[str, Any]) -> None:
        if rec.get("status") == "ok":
            self.done += 1
            if rec.get("mode") == "run" and (rec.get("run") or {}).get("collision"):
                self.collisions += 1
        else:
            self.failed += 1
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(failed=self.failed, collisions=self.collisions, refresh=False)


def _interruptible() -> Callable[[], None]:
    """Turn SIGTERM into KeyboardInterrupt while the sweep runs; returns the restorer.

    Only where SIGTERM still has its default action and in the main thread: a caller that handles SIGTERM itself
    (the ``akhcfs`` command line turns it into a clean stop, exit 143) keeps its handler.
    """
    if threading.current_thread() is not threading.main_thread():
        return lambda: None
    if signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None):
        return lambda: None

    def on_term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt("SIGTERM")

    old = signal.signal(signal.SIGTERM, on_term)
    return lambda: signal.signal(signal.SIGTERM, old)


def _run_tasks(tasks: Sequence[Task], *, backend: str, workers: int, settings: WorkerSettings,
               max_tasks_per_child: int | None, max_attempts: int, on_record: Callable[[dict[str, Any]], None],
               ray_ctx: _Ray | None, poll_s: float = 1.0) -> None:
    """Run ``tasks`` in rounds of a fresh pool until each has a record (ok or failed).

    A round ends when every task of it returned, or when a worker died (a pool worker exiting abnormally, a
    worker's in-flight note naming a process that is gone, a Ray actor error): the pool is then terminated and the
    unfinished tasks start again in a new round. A task whose worker died under it (known from that worker's
    in-flight note) counts an attempt; after ``max_attempts`` it is recorded as failed. Three rounds in a row that
    lose workers without finishing or attributing anything raise :class:`SweepError` (the tasks stay pending).
    """
    import multiprocessing as mp

    pending: dict[str, Task] = {t.key: t for t in tasks}
    attempts: Counter[str] = Counter()
    barren = 0
    inflight = Path(settings.inflight_dir) if settings.inflight_dir else None
    while pending:
        if inflight is not None:
            inflight.mkdir(parents=True, exist_ok=True)
            for p in inflight.iterdir():
                p.unlink(missing_ok=True)
        pool = _make_pool(backend, workers, settings, max_tasks_per_child, ray_ctx)
        crashed: list[str] = []
        lost: set[str] = set()
        progress = 0
        seen: dict[int, Any] = {}
        try:
            batch = list(pending.values())
            it = pool.imap_unordered(execute_task, batch, chunksize=1)
            got = 0
            last_check = time.monotonic()
            while got < len(batch):
                try:
                    rec = it.next(timeout=poll_s)
                except StopIteration:
                    break
                except (mp.TimeoutError, TimeoutError):
                    rec = None
                if rec is not None:
                    got += 1
                    if isinstance(rec, BaseException) or not isinstance(rec, dict):  # Ray: a lost task
                        crashed.append(f"worker error: {one_line(rec, 200)}")
                        time.sleep(0.2)  # let the dead process be reaped before looking at the notes
                        lost |= set(_dead_inflight(inflight).values())
                        break
                    if rec.get("key") in pending:
                        pending.pop(rec["key"])
                        progress += 1
                        on_record(rec)
                    if time.monotonic() - last_check < 5.0:
                        continue
                last_check = time.monotonic()
                dead_codes = _pool_crashes(pool, seen)
                dead_keys = _dead_inflight(inflight)
                if dead_codes or dead_keys:
                    crashed += [f"worker {pid} exited with code {code}" for pid, code in dead_codes]
                    crashed += [f"worker {pid} died" for pid in dead_keys if pid not in dict(dead_codes)]
                    lost |= set(dead_keys.values())
                    break
        finally:
            try:
                pool.terminate()
                if backend == "process":
                    pool.join()
            except Exception:  # the pool is being discarded either way
                pass
        if not crashed:
            if not pending:
                break
            barren += 1  # the iterator ended without every result and without a crash: try again
        lost &= set(pending)
        for k in sorted(lost):
            attempts[k] += 1
            if attempts[k] >= max_attempts:
                t = pending.pop(k)
                rec = _base_record(t)
                rec.update({"status": "failed", "attempts": attempts[k],
                            "reason": f"the worker process died while running this task ({attempts[k]} attempts; "
                                      f"last: {crashed[0] if crashed else 'no exit code'})"})
                on_record(rec)
        if crashed:
            barren = 0 if (progress or lost) else barren + 1
        if barren >= 3 and pending:
            raise SweepError(f"worker processes keep dying without finishing or naming any task ("
                             f"{'; '.join(crashed[:2]) or 'no exit code'}); {len(pending)} runs left pending, "
                             "nothing recorded as failed (a pool started from an unguarded __main__? out of memory?)")


# --------------------------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------------------------


def default_cfg_for(controller: str) -> Config:
    """experiments/default.yaml + controllers/<controller>.yaml (the configuration ``akhcfs experiment`` uses)."""
    from akhcfs_sumo.config import build_config

    return build_config(controller, None, [])


def check_writable(out_dir: Path) -> None:
    """Create ``out_dir`` and check a file can be written there; SweepError with the reason otherwise."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".write_probe.{os.getpid()}"
        probe.write_text("ok")
        probe.unlink()
    except OSError as exc:
        raise SweepError(f"output folder {out_dir} is not writable ({exc.strerror or exc})") from None


def _clean_temp(folder: Path) -> None:
    """Remove temp files a killed writer left behind."""
    if folder.is_dir():
        for p in folder.glob(".*.tmp"):
            p.unlink(missing_ok=True)


def run_sweep(controllers: Sequence[str], scenarios: Sequence[str], events: Sequence[Event], seeds: Sequence[int],
              out_dir: str | Path, workers: int = 2, backend: str = "process",
              cfg_for: Callable[[str], Config] | None = None, progress: bool = True, *,
              controller_options: dict[str, dict[str, Any]] | None = None, plugins: Sequence[str] = (),
              max_steps: int | None = None, retry_failed: bool = True, max_tasks_per_child: int | None = 1000,
              max_attempts: int = 3, companions: bool = True, max_cases_per_controller: int = 20,
              trace_events: Sequence[str] | None = None, data_info: dict[str, Any] | None = None,
              poll_s: float = 1.0) -> pd.DataFrame:
    """Run every (controller, scenario, event, seed) not yet done; write the records and the tables.

    Args:
        controllers: registered controller names (validated by instantiating each once here).
        scenarios: H/A strings (validated).
        events: leader events (validated, and checked to fit the SUMO road for the longest scenario).
        seeds: run seeds.
        out_dir: results folder (created; must be writable).
        workers: worker processes (>= 1).
        backend: ``process`` (multiprocessing, spawn) or ``ray``.
        cfg_for: the configuration of a controller (default :func:`default_cfg_for`).
        progress: show a tqdm bar (runs done, failures, collisions, ETA).
        controller_options: per controller, keyword options of ``make_controller``.
        plugins: modules imported here and in every worker (e.g. registering extra controllers).
        max_steps: stop every run after this many steps (benchmarks, smoke tests; part of the key).
        retry_failed: run again the tasks recorded as failed by an earlier sweep.
        max_tasks_per_child: recycle a worker after this many tasks (memory hygiene; None: never).
        max_attempts: attempts of a task whose worker process died under it.
        companions: run the Fig. 12 companion windows of the collisions (second phase).
        max_cases_per_controller: collisions per controller that get companion windows.
        trace_events: events whose runs keep the head's and last follower's speed traces (default: the Case-2
            event of the non-stress events).
        data_info: provenance of the events (``data``, ``data_version``, ``split``) recorded in ``sweep.json``.
        poll_s: how often the parent checks on its workers while waiting [s].

    Returns:
        the per-follower results table (the content of ``results.csv``), with the sweep's summary in
        ``df.attrs["summary"]``.
    """
    from tqdm import tqdm

    from akhcfs_sumo.config import config_hash
    from akhcfs_sumo.controllers import available, make_controller
    from akhcfs_sumo.experiment import validate_fit
    from akhcfs_sumo.provenance import code_version, machine, now_iso, versions
    from akhcfs_sumo.scenarios import parse_scenario
    from akhcfs_sumo.sim.cosim import road_length
    from akhcfs_sumo.stress import is_stress

    started = now_iso()
    t_start = time.perf_counter()
    if backend not in BACKENDS:
        raise SweepError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    if not isinstance(workers, int) or workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    if max_steps is not None and max_steps < 1:
        raise SweepError(f"max_steps must be >= 1, got {max_steps}")
    if not controllers:
        raise SweepError("no controller given")
    if not seeds:
        raise SweepError("no seed given")
    if not events:
        raise SweepError("no events given")
    import_plugins(plugins)
    ctl_names = list(dict.fromkeys(c.strip().lower() for c in controllers))
    for c in ctl_names:
        if c not in available():
            raise ConfigError(f"unknown controller {c!r}; available: {', '.join(available())}")
    scs = list(dict.fromkeys(parse_scenario(s) for s in scenarios))
    if not scs:
        raise SweepError("no scenario given")
    seeds = [int(s) for s in dict.fromkeys(seeds)]
    ids = [e.event_id for e in events]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise DataError(f"event id {dup!r} appears twice in the sweep")
    for ev in events:
        ev.validate()
    cfg_for = cfg_for or default_cfg_for
    options = {c: dict((controller_options or {}).get(c, {})) for c in ctl_names}
    cfgs: dict[str, Config] = {}
    chash: dict[str, str] = {}
    describe: dict[str, Any] = {}
    road = road_length()
    for c in ctl_names:
        cfg = cfg_for(c)
        ctl = make_controller(c, cfg, **options[c])
        describe[c] = ctl.describe()
        cfgs[c] = cfg
        chash[c] = config_hash({"config": cfg.to_dict(), "controller": describe[c]})
        bad_dt = [e.event_id for e in events if abs(e.dt - cfg.sim.dt) > 1e-12]
        if bad_dt:
            raise DataError(f"event {bad_dt[0]} is sampled at {events[ids.index(bad_dt[0])].dt} s but sim.dt is "
                            f"{cfg.sim.dt} s for controller {c}")
        validate_fit(events, scs, cfg, road)
    out = Path(out_dir)
    check_writable(out)
    runs_dir, failed_dir, cases_dir = out / "runs", out / "failed", out / "cases"
    for d in (runs_dir, failed_dir, cases_dir):
        d.mkdir(parents=True, exist_ok=True)
        _clean_temp(d)
    ngsim = [e for e in events if not is_stress(e.event_id)]
    case2 = case2_event(ngsim) if ngsim else None
    keep = set(trace_events) if trace_events is not None else ({case2["event_id"]} if case2 else set())

    tasks: list[Task] = []
    for seed in seeds:
        for ev in events:
            for sc in scs:
                for c in ctl_names:
                    key = task_key(c, sc, ev, seed, chash[c], max_steps)
                    tasks.append(Task(key, "run", c, tuple(sorted(options[c].items())), cfgs[c], chash[c], sc, ev,
                                      seed, max_steps, ev.event_id in keep, is_stress(ev.event_id)))
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise SweepError("two tasks have the same key (controller names differing only in case?)")

    settings = WorkerSettings(inflight_dir=str(out / ".inflight"), plugins=tuple(plugins),
                              watch_parent=backend == "process")
    manifest: dict[str, Any] = {
        "command": "evaluate", "status": "running", "started": started, "controllers": ctl_names,
        "config_hash": chash, "describe": describe, "configs": {c: cfgs[c].to_dict() for c in ctl_names},
        "controller_options": options, "scenarios": scs, "seeds": seeds, "n_events": len(events),
        "n_ngsim_events": len(ngsim), "n_stress_events": len(events) - len(ngsim), "event_ids": ids,
        "data": dict(data_info or {}), "max_steps": max_steps, "case2": case2, "trace_events": sorted(keep),
        "backend": backend, "workers": workers, "max_tasks_per_child": max_tasks_per_child,
        "ray_address": os.environ.get("RAY_ADDRESS") if backend == "ray" else None, "plugins": list(plugins),
        "code_version": code_version(), "versions": versions(), "machine": machine(), "n_tasks": len(tasks),
    }
    _write_json(out / "sweep.json", manifest)

    def is_done(t: Task) -> bool:
        folder = cases_dir if t.mode == "window" else runs_dir
        if read_record(folder / f"{t.key}.json", t.key) is not None:
            return True
        return not retry_failed and (failed_dir / f"{t.key}.json").is_file()

    todo = [t for t in tasks if not is_done(t)]
    n_resumed = len(tasks) - len(todo)
    prog = _Progress()
    ray_ctx = _Ray(workers) if backend == "ray" and todo else None

    def on_record(rec: dict[str, Any]) -> None:
        folder = cases_dir if rec.get("mode") == "window" else runs_dir
        if rec.get("status") == "ok":
            write_record(folder / f"{rec['key']}.json", rec)
            (failed_dir / f"{rec['key']}.json").unlink(missing_ok=True)
        else:
            write_record(failed_dir / f"{rec['key']}.json", rec)
        prog.update(rec)

    restore = _interruptible()
    try:
        if todo:
            prog.bar = tqdm(total=len(tasks), initial=n_resumed, desc="evaluate", unit="run", disable=not progress,
                            dynamic_ncols=True, mininterval=0.5, smoothing=0.05)
            try:
                _run_tasks(todo, backend=backend, workers=workers, settings=settings,
                           max_tasks_per_child=max_tasks_per_child, max_attempts=max_attempts, on_record=on_record,
                           ray_ctx=ray_ctx, poll_s=poll_s)
            finally:
                prog.bar.close()
        case_tasks: list[Task] = []
        if companions and len(ctl_names) > 1:
            case_tasks = _companion_tasks(tasks, runs_dir, ctl_names, cfgs, chash, options,
                                          max_cases_per_controller)
            case_todo = [t for t in case_tasks if not is_done(t)]
            if case_todo:
                if ray_ctx is None and backend == "ray":
                    ray_ctx = _Ray(workers)
                prog.bar = tqdm(total=len(case_tasks), initial=len(case_tasks) - len(case_todo),
                                desc="collision cases", unit="run", disable=not progress, dynamic_ncols=True,
                                mininterval=0.5)
                try:
                    _run_tasks(case_todo, backend=backend, workers=workers, settings=settings,
                               max_tasks_per_child=max_tasks_per_child, max_attempts=max_attempts,
                               on_record=on_record, ray_ctx=ray_ctx, poll_s=poll_s)
                finally:
                    prog.bar.close()
    finally:
        restore()
        if ray_ctx is not None:
            ray_ctx.close()
        if (out / ".inflight").is_dir():
            for p in (out / ".inflight").iterdir():
                p.unlink(missing_ok=True)

    tables = collect(out, tasks, case_tasks)
    df = tables["results"]
    n_failed = len(tables["failed"])
    summary = {"n_tasks": len(tasks), "n_ok": len(tables["runs"]), "n_failed": n_failed, "n_resumed": n_resumed,
               "n_run_now": prog.done + prog.failed, "n_case_tasks": len(case_tasks),
               "n_collision_runs": int(tables["runs"]["collision"].sum()) if len(tables["runs"]) else 0,
               "wall_s": round(time.perf_counter() - t_start, 2)}
    manifest.update({"status": "complete" if n_failed == 0 else "complete_with_failures", "finished": now_iso(),
                     "summary": summary})
    from akhcfs_sumo.experiment import write_atomic

    write_atomic(out / "results.csv", df.to_csv(index=False, float_format="%.10g"))
    write_atomic(out / "runs.csv", tables["runs"].to_csv(index=False, float_format="%.10g"))
    write_atomic(out / "failed.csv", tables["failed"].to_csv(index=False))
    write_atomic(out / "timings.csv", tables["timings"].to_csv(index=False, float_format="%.13g"))
    write_atomic(out / "cases.csv", tables["cases"].to_csv(index=False))
    _write_json(out / "sweep.json", manifest)
    write_atomic(out / "summary.md", summary_markdown(tables, manifest))
    df.attrs["summary"] = summary
    return df


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Pretty JSON, atomically."""
    from akhcfs_sumo.experiment import write_atomic

    write_atomic(path, json.dumps(data, indent=2, default=_json_default) + "\n")


def _companion_tasks(tasks: Sequence[Task], runs_dir: Path, ctl_names: Sequence[str], cfgs: dict[str, Config],
                     chash: dict[str, str], options: dict[str, dict[str, Any]], max_cases: int) -> list[Task]:
    """For each collision (non-stress, up to ``max_cases`` per controller), the other controllers' same window."""
    from akhcfs_sumo.stress import is_stress

    per_ctl: Counter[str] = Counter()
    out: list[Task] = []
    seen: set[str] = set()
    for t in sorted(tasks, key=lambda t: (t.controller, t.scenario, t.event.event_id, t.seed)):
        if is_stress(t.event.event_id):
            continue
        rec = read_record(runs_dir / f"{t.key}.json", t.key)
        if rec is None or not rec["run"].get("collision") or not rec.get("collision_window"):
            continue
        if per_ctl[t.controller] >= max_cases:
            continue
        per_ctl[t.controller] += 1
        w = rec["collision_window"]
        spec = {"start": w["requested"][0], "end": w["collision_step"],
                "vehicles": [v["index"] for v in w["vehicles"]], "of": t.key}
        for c in ctl_names:
            if c == t.controller:
                continue
            key = task_key(c, t.scenario, t.event, t.seed, chash[c], t.max_steps,
                           {k: spec[k] for k in ("start", "end", "vehicles")})
            if key in seen:
                continue
            seen.add(key)
            out.append(Task(key, "window", c, tuple(sorted(options[c].items())), cfgs[c], chash[c], t.scenario,
                            t.event, t.seed, t.max_steps, window=spec))
    return out


def collect(out_dir: str | Path, tasks: Sequence[Task], case_tasks: Sequence[Task] = ()) -> dict[str, pd.DataFrame]:
    """The sweep's tables from the records of exactly these tasks: results, runs, failed, timings, cases.

    Sorted by controller, scenario, event id, seed (and follower), so the tables do not depend on the order runs
    finished in, on the number of workers, or on interruptions.
    """
    import pandas as pd

    from akhcfs_sumo.metrics import METRIC_COLUMNS

    out = Path(out_dir)
    rows: list[dict[str, Any]] = []
    runs: list[dict[str, Any]] = []
    failed: list[dict[str, Any]] = []
    timings: list[dict[str, Any]] = []
    cases: list[dict[str, Any]] = []
    for t, folder in [(t, "runs") for t in tasks] + [(t, "cases") for t in case_tasks]:
        rec = read_record(out / folder / f"{t.key}.json", t.key)
        ident = {"controller": t.controller, "scenario": t.scenario, "event_id": t.event.event_id, "seed": t.seed}
        if rec is None:
            fr = None
            with contextlib.suppress(OSError, ValueError):
                fr = json.loads((out / "failed" / f"{t.key}.json").read_text())
            failed.append({**ident, "mode": t.mode, "key": t.key,
                           "reason": (fr or {}).get("reason", "not run (interrupted?)")})
            continue
        info = rec.get("info") or {}
        timings.append({**ident, "mode": t.mode, "key": t.key, "steps": (rec.get("run") or {}).get("steps"),
                        **{k: info.get(k) for k in ("wall_s", "worker_pid", "host", "rss_mb", "maxrss_mb",
                                                    "worker_tasks", "code_version", "finished_unix")}})
        if t.mode == "window":
            cases.append({**ident, "key": t.key, "of": rec["window"].get("of", ""),
                          "start": rec["window"]["start"], "end": rec["window"]["end"],
                          "collision": rec["run"]["collision"], "collision_step": rec["run"]["collision_step"]})
            continue
        rows.extend(rec["rows"])
        runs.append({**ident, "event_source": rec.get("event_source", ""), **rec["run"], "key": t.key})
    res_cols = RUN_INFO_COLUMNS + METRIC_COLUMNS + EXTRA_COLUMNS
    df = pd.DataFrame(rows)
    for c in res_cols:
        if c not in df.columns:
            df[c] = pd.Series(dtype=float)
    df = df[res_cols + [c for c in df.columns if c not in res_cols]]
    if len(df):
        df = df.sort_values([*SORT_KEYS, "follower"], kind="stable").reset_index(drop=True)
    rdf = pd.DataFrame(runs)
    for c in RUNS_COLUMNS:
        if c not in rdf.columns:
            rdf[c] = pd.Series(dtype=float)
    rdf = rdf[RUNS_COLUMNS]
    if len(rdf):
        rdf = rdf.sort_values(SORT_KEYS, kind="stable").reset_index(drop=True)
    fdf = pd.DataFrame(failed, columns=[*SORT_KEYS, "mode", "key", "reason"])
    fdf = fdf.sort_values([*SORT_KEYS, "mode"], kind="stable").reset_index(drop=True)
    tdf = pd.DataFrame(timings, columns=[*SORT_KEYS, "mode", "key", "steps", "wall_s", "worker_pid", "host",
                                         "rss_mb", "maxrss_mb", "worker_tasks", "code_version", "finished_unix"])
    tdf = tdf.sort_values([*SORT_KEYS, "mode", "key"], kind="stable").reset_index(drop=True)
    cdf = pd.DataFrame(cases, columns=[*SORT_KEYS, "key", "of", "start", "end", "collision", "collision_step"])
    cdf = cdf.sort_values([*SORT_KEYS, "of"], kind="stable").reset_index(drop=True)
    return {"results": df, "runs": rdf, "failed": fdf, "timings": tdf, "cases": cdf}


def summary_markdown(tables: dict[str, pd.DataFrame], manifest: dict[str, Any]) -> str:
    """A short page: what ran, failures, collisions per controller (the full report is ``akhcfs report``)."""
    from akhcfs_sumo.experiment import format_table

    runs, failed = tables["runs"], tables["failed"]
    s = manifest.get("summary", {})
    lines = [f"# Evaluation sweep ({manifest['status']})", "",
             f"- controllers: {', '.join(manifest['controllers'])}; scenarios: {len(manifest['scenarios'])}; "
             f"events: {manifest['n_ngsim_events']} recorded + {manifest['n_stress_events']} stress; "
             f"seeds: {', '.join(str(x) for x in manifest['seeds'])}",
             f"- runs: {s.get('n_ok', 0)} of {s.get('n_tasks', 0)} finished, {s.get('n_failed', 0)} failed "
             f"({s.get('n_resumed', 0)} resumed from earlier records); backend {manifest['backend']}, "
             f"{manifest['workers']} workers",
             f"- code {manifest['code_version']}; data {manifest['data'].get('data_version', '-')}", ""]
    if len(runs):
        g = runs.groupby("controller", sort=True).agg(runs=("event_id", "count"), collisions=("collision", "sum"),
                                                      steps=("steps", "sum"))
        lines += [format_table(g.reset_index()), ""]
    if len(failed):
        lines += [f"## Failed runs ({len(failed)}); rerun the same command to retry them", "",
                  format_table(failed.drop(columns=["key"]).head(50)), ""]
    return "\n".join(lines)


def load_tables(out_dir: str | Path) -> dict[str, Any]:
    """The written tables and manifest of a sweep folder: results, runs, failed, cases, timings, manifest, dir."""
    import pandas as pd

    out = Path(out_dir)
    need = ["results.csv", "runs.csv", "sweep.json"]
    for n in need:
        if not (out / n).is_file():
            raise SweepError(f"{out / n} does not exist: run `akhcfs evaluate` for this folder first")
    try:
        manifest = json.loads((out / "sweep.json").read_text())
        res = pd.read_csv(out / "results.csv", keep_default_na=True)
        runs = pd.read_csv(out / "runs.csv", keep_default_na=True)
        failed = pd.read_csv(out / "failed.csv") if (out / "failed.csv").is_file() else pd.DataFrame()
        cases = pd.read_csv(out / "cases.csv") if (out / "cases.csv").is_file() else pd.DataFrame()
        timings = pd.read_csv(out / "timings.csv") if (out / "timings.csv").is_file() else pd.DataFrame()
    except (ValueError, OSError) as exc:
        raise SweepError(f"{out}: unreadable sweep output ({one_line(exc, 200)})") from None
    for d in (res, runs):
        if "collision_pair" in d.columns:
            d["collision_pair"] = d["collision_pair"].fillna("")
    return {"results": res, "runs": runs, "failed": failed, "cases": cases, "timings": timings,
            "manifest": manifest, "dir": out}


# --------------------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------------------


def parse_seeds(text: str) -> list[int]:
    """``0``, ``0,1,2`` or ``0-4`` (inclusive) -> list of seeds; SweepError otherwise."""
    out: list[int] = []
    for part in str(text).split(","):
        p = part.strip()
        if not p:
            continue
        try:
            if "-" in p[1:]:
                a, b = p.split("-", 1) if not p.startswith("-") else (p, "")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(p))
        except ValueError:
            raise SweepError(f"--seeds {text!r}: expected integers, e.g. 0 or 0,1,2 or 0-4") from None
    if not out:
        raise SweepError(f"--seeds {text!r}: no seed given")
    return list(dict.fromkeys(out))


def add_evaluate_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``evaluate`` subcommand to an argparse subparsers object (``akhcfs evaluate``)."""
    e = sub.add_parser(
        "evaluate", help="the paper-scale evaluation sweep (controllers x scenarios x events x seeds, in parallel)",
        description="Every (controller, scenario, event, seed) of the test split in parallel worker processes "
                    "(or on Ray); resumable; writes experiments/results/<name>/ (runs/, results.csv, runs.csv, "
                    "failed.csv, sweep.json). Build the report with `akhcfs report --name NAME`.")
    e.add_argument("--controllers", default="td3,hcfs,akhcfs,cacc", help="comma list of controller names")
    e.add_argument("--scenarios", default="all", help="H/A strings (comma list) or 'all' (15 four-follower ones)")
    e.add_argument("--followers", type=int, default=4, help="followers per platoon for 'all' (3 or 4)")
    e.add_argument("--split", default="test", help="train, test or all")
    e.add_argument("--events", type=int, default=None, metavar="N", help="only the first N events of the split")
    e.add_argument("--event-id", action="append", default=None, metavar="ID", help="only this event (repeatable)")
    e.add_argument("--seeds", default="0", help="seeds: 0, 0,1,2 or 0-4")
    e.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    e.add_argument("--backend", choices=BACKENDS, default="process",
                   help="process (multiprocessing) or ray (joins RAY_ADDRESS when set, else a local Ray)")
    e.add_argument("--stress", action="store_true", help="also run the synthetic stress events (akhcfs_sumo.stress)")
    e.add_argument("--stress-only", action="store_true", help="run only the stress events")
    e.add_argument("--name", default="evaluation", help="results folder name (experiments/results/<name>)")
    e.add_argument("--out", default=None, help="results folder (default experiments/results/<name>)")
    e.add_argument("--max-steps", type=int, default=None, help="stop every run after N steps (smoke tests)")
    e.add_argument("--max-tasks-per-child", type=int, default=1000, help="recycle a worker after N runs (0: never)")
    e.add_argument("--no-retry-failed", action="store_true", help="do not retry runs an earlier sweep recorded "
                                                                   "as failed")
    e.add_argument("--no-cases", action="store_true", help="skip the collision companion windows (Fig. 12)")
    e.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module here and in every worker (e.g. one registering a controller)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument("--data", default=None, metavar="PATH", help="events: a catalogue folder or data file "
                                                                "(default: the shipped catalogue)")
    e.add_argument("--config", default=None, metavar="YAML", help="extra YAML config merged over the defaults")
    e.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key for every controller (repeatable)")
    e.set_defaults(func=cmd_evaluate)
    return e


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``akhcfs evaluate``: validate everything, run the sweep, print the summary; 1 if runs failed."""
    from akhcfs_sumo.config import build_config
    from akhcfs_sumo.data.build import load_data
    from akhcfs_sumo.experiment import select_events
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE, EXPERIMENTS_DIR
    from akhcfs_sumo.scenarios import expand_scenarios
    from akhcfs_sumo.stress import stress_events

    name = args.name
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise SweepError(f"--name {name!r}: must be a plain folder name")
    if args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
    controllers = [c.strip().lower() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise SweepError("--controllers: no controller given")
    import_plugins(args.plugin)
    from akhcfs_sumo.controllers import available

    unknown = [c for c in controllers if c not in available()]
    if unknown:
        raise ConfigError(f"unknown controller {unknown[0]!r}; available: {', '.join(available())}")
    scenarios = expand_scenarios(args.scenarios, n_followers=args.followers)
    seeds = parse_seeds(args.seeds)
    cfgs = {c: build_config(c, args.config, args.overrides) for c in controllers}
    events: list[Any] = []
    data_info: dict[str, Any] = {}
    if not args.stress_only:
        cat = load_data(args.data)
        split = args.split if (cat.split_of or args.split == "all") else "all"
        events = select_events(cat, split, args.events, args.event_id)
        data_info = {"data": args.data or str(DEFAULT_CATALOGUE.relative_to(DEFAULT_CATALOGUE.parents[1])),
                     "data_version": cat.data_version, "split": split, "n_events_selected": len(events)}
    if args.stress or args.stress_only:
        events += stress_events(cfgs[controllers[0]].sim.dt)
        data_info["stress"] = True
    out = Path(args.out) if args.out else EXPERIMENTS_DIR / "results" / name
    df = run_sweep(controllers, scenarios, events, seeds, out, workers=args.workers, backend=args.backend,
                   cfg_for=cfgs.__getitem__, progress=not args.no_progress, plugins=args.plugin,
                   max_steps=args.max_steps, retry_failed=not args.no_retry_failed,
                   max_tasks_per_child=args.max_tasks_per_child or None, companions=not args.no_cases,
                   data_info=data_info)
    s = df.attrs["summary"]
    print(f"\nevaluate: {s['n_ok']} of {s['n_tasks']} runs finished ({s['n_resumed']} resumed), "
          f"{s['n_collision_runs']} with a collision, {s['n_failed']} failed; {s['wall_s']:.1f} s; results in "
          f"{out}/results.csv; report: akhcfs report --name {name}" + ("" if not args.out else f" --results {out}"))
    if s["n_failed"]:
        print(f"evaluate: {s['n_failed']} runs failed (reasons in {out}/failed.csv); rerun the same command to "
              "retry them", file=sys.stderr)
        return 1
    return 0


__all__ = [
    "BACKENDS", "PAPER_STEPS_PER_CONTROLLER", "SweepError", "Task", "WorkerSettings", "add_evaluate_parser",
    "case2_event", "check_writable", "cmd_evaluate", "collect", "collision_window", "energy_rows", "event_digest",
    "execute_task", "load_tables", "parse_seeds", "read_record", "run_record", "run_sweep", "string_stability",
    "task_key", "trace_window",
]
