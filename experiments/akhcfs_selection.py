"""AK-HCFS's open readings chosen by the rule fixed in advance in docs/akhcfs_selection.md, on held-back train events.

Every candidate reading (tree depth N or M, the paper's R set or R = r P_N, the head predicted at constant speed or
constant acceleration) runs AK-HCFS on the 33 train events the shipped policy's training held back (never the test
split) in all 15 four-follower scenarios, with the shipped policy and with a weak one (labelled), batched
(:func:`akhcfs_sumo.sim.batch.run_batch`, the same bits as alone) in 2 worker processes. TD3 alone and HCFS run
beside them as references (not candidates). The rule of docs/akhcfs_selection.md is then applied as written
(:func:`apply_rule`) and ``experiments/results/akhcfs_selection/`` gets ``selection.md`` (tables and the rule's
steps), ``selection.csv`` (one row per policy and configuration), ``selection_runs.csv`` (one row per run: every
number the rule reads) and ``selection.json`` (code version, git HEAD, the rule's commit, configurations, seeds,
events, policies, timings). ``--stress`` adds the synthetic stress events of :mod:`akhcfs_sumo.stress` (shipped
policy, reported beside, never read by the rule).

Reproduce (about 40 min on 2 cores), from a clean checkout of a committed version::

    .venv/bin/python experiments/akhcfs_selection.py --stress

Runs are kept per configuration in ``<out>/runs/`` (git-ignored): an interrupted selection resumes.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import itertools
import json
import math
import multiprocessing as mp
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue, load_catalogue
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.mdp import ttc_array
from akhcfs_sumo.metrics import follower_metrics
from akhcfs_sumo.paths import CONTROLLERS_DIR, DEFAULT_CATALOGUE, EXPERIMENTS_DIR, REPO_ROOT
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.batch import Job, run_batch
from akhcfs_sumo.sim.run import RunResult
from akhcfs_sumo.stats import BOOT_SEED, N_BOOT, EventBootstrap
from akhcfs_sumo.stress import stress_events
from akhcfs_sumo.sweep.runner import recorded_config
from akhcfs_sumo.train import split_holdout

OUT = EXPERIMENTS_DIR / "results" / "akhcfs_selection"
WEAK_POLICY = OUT / "policies" / "td3_weak_step_300000.pt"
"""the weak policy (docs/akhcfs_selection.md): the last actor of a seed-0 retraining, 155/210 held-back collisions"""
TTC_CAP = 100.0
"""a run's smallest AV TTC above this (an AV that never closes in: inf) counts as this [s]"""
SLOTS = 32
CHUNK = 64
"""runs per worker task (a batch of SLOTS roads refilled)"""

DEPTH = {"N": ["akhcfs.mcts_depth=N"], "M": ["akhcfs.mcts_depth=M"]}
"""tree depth: N (the paper's 'Get state, N') or M (the maximum step of prediction). Every reading of every
dimension is set explicitly, never left to the shipped default: the defaults follow this selection (depth M since
2026-12-17), and a candidate that read them would change with them"""
R_SET = {"paper": ["akhcfs.r_scale=absolute", "akhcfs.r_actions=[0.0001, 0.001, 0.01, 0.1, 1.0]"],
         "relative": ["akhcfs.r_scale=p_n", "akhcfs.r_actions=[0.01, 0.1, 1.0, 10.0, 100.0]"]}
"""MCTS actions: the paper's R in {1e-4 .. 1} or R = r P_N, r in {0.01 .. 100} (H = 0.990 .. 0.0099)"""
HEAD = {"constant_speed": ["sim.head_prediction=constant_speed"],
        "constant_accel": ["sim.head_prediction=constant_accel"]}
"""head prediction of the lookahead: constant speed (R5) or constant acceleration (V2V)"""


def _candidates() -> dict[str, tuple[dict[str, str], list[str]]]:
    out: dict[str, tuple[dict[str, str], list[str]]] = {}
    for i, (d, r, h) in enumerate(itertools.product(DEPTH, R_SET, HEAD)):
        out[f"c{i}"] = ({"depth": d, "r_set": r, "head": h}, [*DEPTH[d], *R_SET[r], *HEAD[h]])
    return out


CANDIDATES = _candidates()
"""c0 .. c7: the 2 x 2 x 2 readings, c0 the paper reading (depth N, paper R, constant speed)"""
PAPER = "c0"
REFERENCES = {"td3": ("td3", []), "hcfs": ("hcfs", [])}
"""not candidates: the policy alone and HCFS (constant-speed head), for context"""


# ---------------------------------------------------------------------------- events


def check_not_test(events: Sequence[Event], catalogue: Catalogue) -> None:
    """ValueError if any event is in the catalogue's test split (or unknown to its split)."""
    bad = [e.event_id for e in events if catalogue.split_of.get(e.event_id) != "train"]
    if bad:
        raise ValueError(f"{len(bad)} event(s) are not train events (test split is for the final evaluation "
                         f"only): {bad[:3]}")


def heldback_events(catalogue: Catalogue) -> list[Event]:
    """The train events the shipped policy's training held back, exactly as :class:`~akhcfs_sumo.train.Trainer` does.

    ``split_holdout(train split, holdout_fraction, seed)`` with the fraction and seed of the training record
    (``controllers/td3_train.json``), on the catalogue the record names (its data version), checked against the
    record's own held-back evaluation events (the first ``eval_events`` of them). ValueError otherwise.
    """
    record = json.loads((CONTROLLERS_DIR / "td3_train.json").read_text())
    train_cfg = record["hyperparameters"]["train"]
    if catalogue.data_version != record["data_version"]:
        raise ValueError(f"catalogue data version {catalogue.data_version} is not the training's "
                         f"{record['data_version']}: its held-back events cannot be rebuilt")
    train = catalogue.subset("train") if catalogue.split_of else catalogue
    _, hold = split_holdout(train, float(train_cfg["holdout_fraction"]), int(train_cfg["seed"]))
    ids = [e.event_id for e in hold]
    if ids[: len(record["eval_events"])] != list(record["eval_events"]):
        raise ValueError("the rebuilt held-back events differ from the training record's eval_events")
    check_not_test(hold, catalogue)
    return hold


# ---------------------------------------------------------------------------- runs


@dataclass(frozen=True)
class RunSet:
    """One configuration run on a list of events x scenarios: a name, the controller and its overrides."""

    name: str
    policy: str
    controller: str
    overrides: tuple[str, ...]
    phase: str = "heldback"
    """``heldback`` (the rule's runs) or ``stress`` (reported only)"""

    @property
    def label(self) -> str:
        """``phase__policy__name``: what the tables call the run set."""
        return f"{self.phase}__{self.policy}__{self.name}"

    @property
    def key(self) -> str:
        """File stem of the run set's part file: phase, policy, name and :func:`config_digest` of what it runs.

        A part file is reused only for the same resolved configuration and policy weights: a changed default or a
        new policy file gets new runs, never the old ones.
        """
        return f"{self.label}__{config_digest(self)}"


@functools.cache
def config_digest(rs: RunSet) -> str:
    """8 hex digits of a run set's resolved configuration, with its policy file by content (sha256), not path.

    Computed once per run set and process (it builds the configuration and reads the policy file).
    """
    cfg = run_config(rs).to_dict()
    pol = dict(cfg.get("policy") or {})
    path = Path(str(pol.get("path", "")))
    if not path.is_absolute():
        path = REPO_ROOT / path
    pol["path"] = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else f"missing:{path.name}"
    cfg["policy"] = pol
    return hashlib.sha256(json.dumps({"controller": rs.controller, "config": cfg}, sort_keys=True,
                                     default=str).encode()).hexdigest()[:8]


def policy_overrides(policy: str) -> list[str]:
    """The configuration overrides of a policy label (``shipped``: none; ``weak``: the weak policy file)."""
    if policy == "shipped":
        return []
    if policy == "weak":
        return ["policy=" + json.dumps({"path": str(WEAK_POLICY.resolve()), "actor_hidden": []})]
    raise ValueError(f"unknown policy {policy!r}")


def run_config(rs: RunSet) -> Config:
    """The run configuration of a run set."""
    return build_config(rs.controller, None, [*rs.overrides, *policy_overrides(rs.policy)])


_EVENTS: dict[str, Event] = {}


def _event(event_id: str) -> Event:
    if not _EVENTS:
        for e in load_catalogue(DEFAULT_CATALOGUE):
            _EVENTS[e.event_id] = e
        for e in stress_events():
            _EVENTS[e.event_id] = e
    return _EVENTS[event_id]


def _init_worker() -> None:
    from akhcfs_sumo.sweep.worker import WorkerSettings, init_worker

    init_worker(WorkerSettings(watch_parent=True))


def run_rows(res: RunResult, cfg: Config) -> list[dict[str, Any]]:
    """Per follower: the sweep's metrics (:func:`~akhcfs_sumo.metrics.follower_metrics`) and the smallest TTC."""
    tr = res.trace
    ttc = ttc_array(tr.gaps, tr.v[:, :-1] - tr.v[:, 1:])  # Eq. (12), per follower
    rows = follower_metrics(res, cfg)
    for j, r in enumerate(rows):
        r["min_ttc"] = float(np.min(ttc[:, j])) if ttc.shape[0] else math.inf
    return rows


def decision_stats(res: RunResult) -> dict[str, Any]:
    """Counts of an AK-HCFS run's decisions: N = 0, N = 1, N >= 2, H < 0.5, and the mean H where N > 0."""
    d = np.array(res.extras.get("decisions") or [], dtype=float).reshape(-1, 9)  # k, ego, N, P_N, R, H, ...
    n, h = d[:, 2], d[:, 5]
    return {"n_decisions": len(d), "n_N0": int((n == 0).sum()), "n_N1": int((n == 1).sum()),
            "n_N2plus": int((n >= 2).sum()), "n_H_below_half": int(((n > 0) & (h < 0.5)).sum()),
            "sum_H_searched": float(h[n > 0].sum())}


def run_chunk(task: tuple[RunSet, list[tuple[str, str]]]) -> tuple[str, list[dict[str, Any]], float]:
    """Worker: one chunk of (event, scenario) runs of a run set, batched; (run set key, rows, wall seconds)."""
    rs, pairs = task
    cfg = run_config(rs)
    options = {"trace_decisions": True} if rs.controller == "akhcfs" else {}
    jobs = [Job(_event(e), sc, 0, None) for e, sc in pairs]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = []
    for job, res in run_batch(jobs, lambda j: make_controller(rs.controller, cfg, **options), cfg, slots=SLOTS):
        info = {"set": rs.name, "policy": rs.policy, "phase": rs.phase, "controller": rs.controller,
                "event_id": job.event.event_id, "scenario": job.scenario, "seed": job.seed, "steps": res.steps,
                "n_steps_event": res.n_steps_event, "run_collision": bool(res.collision),
                "collision_follower": res.collision_follower if res.collision else -1,
                **(decision_stats(res) if rs.controller == "akhcfs" else {})}
        for r in run_rows(res, cfg):
            rows.append({**info, **r})
    return rs.key, rows, time.perf_counter() - t0


def run_sets(sets: Sequence[RunSet], events: dict[str, list[str]], out: Path, workers: int,
             log: Callable[[str], None] = print) -> dict[str, float]:
    """Run every run set not yet in ``out/runs/`` (``events[phase]`` x 15 scenarios each); wall seconds by label.

    Part files ``out/runs/<key>.csv`` (one row per follower) are written as each run set completes; the wall
    seconds (summed over its chunks: core-seconds) go to ``out/runs/<key>.json``.
    """
    for rs in sets:  # every configuration is valid before anything runs
        run_config(rs)
    parts = out / "runs"
    parts.mkdir(parents=True, exist_ok=True)
    scenarios = mixed_scenarios(4)
    todo = [rs for rs in sets if not (parts / f"{rs.key}.csv").is_file()]
    tasks: list[tuple[RunSet, list[tuple[str, str]]]] = []
    for rs in sorted(todo, key=lambda r: "akhcfs.mcts_depth=M" not in r.overrides):  # the long ones first
        pairs = [(e, sc) for e in events[rs.phase] for sc in scenarios]
        tasks += [(rs, pairs[i: i + CHUNK]) for i in range(0, len(pairs), CHUNK)]
    left = {rs.key: sum(1 for t in tasks if t[0].key == rs.key) for rs in todo}
    got: dict[str, list[dict[str, Any]]] = {k: [] for k in left}
    wall: dict[str, float] = dict.fromkeys(left, 0.0)
    t0 = time.perf_counter()
    if tasks:
        with mp.get_context("spawn").Pool(workers, initializer=_init_worker, maxtasksperchild=20) as pool:
            for key, rows, w in pool.imap_unordered(run_chunk, tasks):
                got[key] += rows
                wall[key] += w
                left[key] -= 1
                if left[key] == 0:
                    df = pd.DataFrame(got.pop(key))
                    atomic_write_text(parts / f"{key}.csv", df.to_csv(index=False, float_format="%.10g"))
                    atomic_write_json(parts / f"{key}.json", {"wall_core_s": round(wall[key], 2)})
                    log(f"{key}: {df['event_id'].nunique()} events, {len(df)} follower rows, "
                        f"{wall[key]:.0f} core-s ({time.perf_counter() - t0:.0f} s elapsed)")
    return {rs.label: json.loads((parts / f"{rs.key}.json").read_text())["wall_core_s"] for rs in sets}


def load_rows(sets: Sequence[RunSet], out: Path) -> pd.DataFrame:
    """The per-follower rows of the run sets (from ``out/runs/``)."""
    dfs = [pd.read_csv(out / "runs" / f"{rs.key}.csv", keep_default_na=True) for rs in sets]
    return pd.concat(dfs, ignore_index=True)


def per_run(rows: pd.DataFrame) -> pd.DataFrame:
    """One row per run: collision, the AVs' mean |jerk|, smallest TTC (capped), mean speed, and more."""
    keys = ["phase", "policy", "set", "controller", "event_id", "scenario", "seed"]
    av = rows[rows["kind"] == "A"].copy()
    av["av_collision"] = av["collision"].astype(bool)
    g = av.groupby(keys, sort=False)
    out = g.agg(steps=("steps", "first"), n_steps_event=("n_steps_event", "first"),
                run_collision=("run_collision", "first"), av_collision=("av_collision", "any"),
                collision_follower=("collision_follower", "first"), av_mean_abs_jerk=("mean_abs_jerk", "mean"),
                av_min_ttc=("min_ttc", "min"), av_mean_speed=("mean_speed", "mean"),
                av_mean_ttc=("mean_ttc", "mean"), av_min_gap=("min_gap", "min"),
                av_reward=("episode_reward", "mean")).reset_index()
    out["av_min_ttc"] = out["av_min_ttc"].clip(upper=TTC_CAP)
    out["run_collision"] = out["run_collision"].astype(bool)
    if "n_decisions" in rows.columns:
        dec = rows.groupby(keys, sort=False)[["n_decisions", "n_N0", "n_N1", "n_N2plus", "n_H_below_half",
                                              "sum_H_searched"]].first().reset_index()
        out = out.merge(dec, on=keys, how="left")
    return out


# ---------------------------------------------------------------------------- the rule


def weighted_lower_median(values: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per row of ``weights`` (resamples x runs), the smallest value whose cumulative weight reaches half the total.

    With unit weights and an odd number of runs this is the ordinary median.
    """
    order = np.argsort(values, kind="stable")
    v = values[order]
    w = np.atleast_2d(weights)[:, order]
    cum = np.cumsum(w, axis=1)
    idx = np.argmax(cum >= 0.5 * cum[:, -1:], axis=1)
    return v[idx]


@dataclass
class Paired:
    """Statistics of the candidates on one policy's runs, paired by (event, scenario) and resampled by event."""

    runs: pd.DataFrame
    event_ids: list[str]
    boot: EventBootstrap = field(init=False)
    run_weights: np.ndarray = field(init=False)
    order: pd.MultiIndex = field(init=False)

    def __post_init__(self) -> None:
        self.boot = EventBootstrap(self.event_ids, N_BOOT, BOOT_SEED)
        first = self.runs[self.runs["set"] == self.runs["set"].iloc[0]]
        self.order = pd.MultiIndex.from_frame(first[["event_id", "scenario"]]).sort_values()
        ev_index = np.array([self.boot.index[str(e)] for e in self.order.get_level_values(0)])
        self.run_weights = self.boot.weights[:, ev_index]  # resamples x runs

    def column(self, name: str, col: str) -> np.ndarray:
        """Run set ``name``'s ``col`` in the common run order (ValueError if its runs are not the same)."""
        g = self.runs[self.runs["set"] == name].set_index(["event_id", "scenario"]).sort_index()
        if not g.index.equals(self.order):
            raise ValueError(f"{name}: not the same runs as the others")
        return g[col].to_numpy(dtype=float)

    def count(self, name: str, col: str = "run_collision") -> tuple[float, float, float]:
        """Total of a 0/1 column and its event-bootstrap 95 % interval."""
        v = self.column(name, col)
        boot = self.run_weights @ v
        lo, hi = np.percentile(boot, [2.5, 97.5])
        return float(v.sum()), float(lo), float(hi)

    def count_diff(self, a: str, b: str, col: str = "run_collision") -> tuple[float, float, float]:
        """``a``'s total minus ``b``'s, paired, with the interval of the difference."""
        d = self.column(a, col) - self.column(b, col)
        boot = self.run_weights @ d
        lo, hi = np.percentile(boot, [2.5, 97.5])
        return float(d.sum()), float(lo), float(hi)

    def median(self, name: str, col: str) -> tuple[float, float, float]:
        """Median over the runs of ``col`` and its interval."""
        v = self.column(name, col)
        boot = weighted_lower_median(v, self.run_weights)
        lo, hi = np.percentile(boot, [2.5, 97.5])
        return float(weighted_lower_median(v, np.ones((1, len(v))))[0]), float(lo), float(hi)

    def median_diff(self, a: str, b: str, col: str) -> tuple[float, float, float]:
        """``median(a) - median(b)`` of ``col`` and the interval of that difference (the same resamples)."""
        va, vb = self.column(a, col), self.column(b, col)
        ones = np.ones((1, len(va)))
        point = weighted_lower_median(va, ones)[0] - weighted_lower_median(vb, ones)[0]
        boot = weighted_lower_median(va, self.run_weights) - weighted_lower_median(vb, self.run_weights)
        boot = boot[np.isfinite(boot)]
        lo, hi = np.percentile(boot, [2.5, 97.5]) if boot.size else (0.0, 0.0)
        return float(point), float(lo), float(hi)


@dataclass
class Step:
    """One step of the rule: the criterion, the best candidate, every candidate's value and difference, who stays."""

    criterion: str
    best: str
    values: dict[str, tuple[float, float, float]]
    diffs: dict[str, tuple[float, float, float]]
    kept: list[str]


def _tie_step(criterion: str, names: list[str], value: Callable[[str], tuple[float, float, float]],
              diff: Callable[[str, str], tuple[float, float, float]], lower_is_better: bool) -> Step:
    """The best of ``names`` (first in order among equals) and those whose difference's interval contains 0."""
    values = {n: value(n) for n in names}
    sign = 1.0 if lower_is_better else -1.0
    best = min(names, key=lambda n: (sign * values[n][0], names.index(n)))
    diffs = {n: diff(n, best) for n in names}
    kept = [n for n in names if n == best or diffs[n][0] == 0.0 or diffs[n][1] <= 0.0 <= diffs[n][2]]
    return Step(criterion, best, values, diffs, kept)


def changed_switches(name: str) -> int:
    """How many switches a candidate changes from the paper reading."""
    paper = CANDIDATES[PAPER][0]
    return sum(v != paper[k] for k, v in CANDIDATES[name][0].items())


def apply_rule(shipped: Paired, weak: Paired | None) -> tuple[list[Step], str, str]:
    """docs/akhcfs_selection.md's rule: (its steps, the selected candidate, why)."""
    names = list(CANDIDATES)
    steps = []
    s = _tie_step("1. runs with a collision, shipped policy", names, shipped.count, shipped.count_diff, True)
    steps.append(s)
    if weak is not None:
        s = _tie_step("2. runs with a collision, weak policy", s.kept, weak.count, weak.count_diff, True)
        steps.append(s)
    s = _tie_step("3. median over runs of the AVs' mean |jerk| [m/s^3], shipped policy", s.kept,
                  lambda n: shipped.median(n, "av_mean_abs_jerk"),
                  lambda a, b: shipped.median_diff(a, b, "av_mean_abs_jerk"), True)
    steps.append(s)
    s = _tie_step(f"4. median over runs of the AVs' smallest TTC (capped at {TTC_CAP:g} s) [s], shipped policy",
                  s.kept, lambda n: shipped.median(n, "av_min_ttc"),
                  lambda a, b: shipped.median_diff(a, b, "av_min_ttc"), False)
    steps.append(s)
    if PAPER in s.kept:
        return steps, PAPER, "the paper reading is still tied after step 4: it is kept (step 5)"
    fewest = min(changed_switches(n) for n in s.kept)
    pool = [n for n in s.kept if changed_switches(n) == fewest]
    j3 = steps[-2].values
    pick = min(pool, key=lambda n: (j3[n][0], names.index(n)))
    return steps, pick, (f"the paper reading left the tie set; of the {len(s.kept)} left, {len(pool)} change(s) the "
                         f"fewest switches ({fewest}); the lowest step-3 value among them (step 5)")


# ---------------------------------------------------------------------------- tables


def _ci(t: tuple[float, float, float], nd: int = 0) -> str:
    return f"{t[0]:.{nd}f} [{t[1]:.{nd}f}, {t[2]:.{nd}f}]"


def summary_table(runs: pd.DataFrame, paired: dict[str, Paired], wall: dict[str, float]) -> pd.DataFrame:
    """One row per (phase, policy, run set): runs, collisions with intervals, the metrics, the decisions."""
    out = []
    for (phase, policy, name), g in runs.groupby(["phase", "policy", "set"], sort=False):
        p = paired[f"{phase}/{policy}"]
        coll = p.count(str(name))
        row: dict[str, Any] = {"phase": phase, "policy": policy, "set": name}
        if str(name) in CANDIDATES:
            row.update(CANDIDATES[str(name)][0])
        else:
            row.update({"depth": "-", "r_set": "-", "head": "-"})
        jerk, ttc = p.median(str(name), "av_mean_abs_jerk"), p.median(str(name), "av_min_ttc")
        speed = p.median(str(name), "av_mean_speed")
        row.update({
            "controller": g["controller"].iloc[0], "runs": len(g), "collisions": coll[0], "collisions_lo": coll[1],
            "collisions_hi": coll[2], "av_collisions": int(g["av_collision"].sum()),
            "median_av_mean_abs_jerk": jerk[0], "jerk_lo": jerk[1], "jerk_hi": jerk[2],
            "median_av_min_ttc": ttc[0], "ttc_lo": ttc[1], "ttc_hi": ttc[2],
            "median_av_mean_speed": speed[0], "speed_lo": speed[1], "speed_hi": speed[2],
            "mean_av_mean_ttc_paper": float(g["av_mean_ttc"].mean()), "min_av_gap": float(g["av_min_gap"].min()),
            "mean_av_reward": float(g["av_reward"].mean()),
        })
        if "n_decisions" in g and g["n_decisions"].notna().any():
            n = float(g["n_decisions"].sum())
            searched = float(g["n_N1"].sum() + g["n_N2plus"].sum())
            row.update({"decisions": int(n), "share_N0": g["n_N0"].sum() / n, "share_N1": g["n_N1"].sum() / n,
                        "share_N2plus": g["n_N2plus"].sum() / n,
                        "share_H_below_half_of_searched": g["n_H_below_half"].sum() / searched if searched else 0.0,
                        "mean_H_searched": g["sum_H_searched"].sum() / searched if searched else math.nan})
        row["wall_core_s"] = wall.get(f"{phase}__{policy}__{name}", math.nan)
        out.append(row)
    return pd.DataFrame(out)


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def candidate_lines(tab: pd.DataFrame, phase: str, policy: str) -> str:
    """The markdown table of one policy's run sets."""
    g = tab[(tab["phase"] == phase) & (tab["policy"] == policy)]
    rows = []
    for _, r in g.iterrows():
        dec = (f"{100 * r['share_N0']:.0f} / {100 * r['share_N1']:.0f} / {100 * r['share_N2plus']:.0f}; "
               f"{100 * r['share_H_below_half_of_searched']:.1f} %; {r['mean_H_searched']:.3f}"
               if isinstance(r.get("decisions"), int | float) and not pd.isna(r.get("decisions")) else "-")
        rows.append([str(r["set"]), str(r["depth"]), str(r["r_set"]), str(r["head"]), str(int(r["runs"])),
                     f"{int(r['collisions'])} [{r['collisions_lo']:.0f}, {r['collisions_hi']:.0f}]",
                     str(int(r["av_collisions"])),
                     f"{r['median_av_mean_abs_jerk']:.4f} [{r['jerk_lo']:.4f}, {r['jerk_hi']:.4f}]",
                     f"{r['median_av_min_ttc']:.3f} [{r['ttc_lo']:.3f}, {r['ttc_hi']:.3f}]",
                     f"{r['median_av_mean_speed']:.3f} [{r['speed_lo']:.3f}, {r['speed_hi']:.3f}]",
                     f"{r['mean_av_mean_ttc_paper']:.3f}", f"{r['min_av_gap']:.3f}", dec,
                     f"{r['wall_core_s']:.0f}"])
    return _md_table(["set", "depth", "R set", "head", "runs", "runs with a collision [95 %]", "AV collided",
                      "median AV mean abs jerk [95 %]", "median AV min TTC [s] [95 %]",
                      "median AV mean speed [m/s] [95 %]", "mean AV TTC (paper, 0-2.7 s)", "min AV gap [m]",
                      "decisions N=0 / N=1 / N>=2 %; H<0.5 of searched; mean H searched", "core-s"], rows)


def step_lines(steps: list[Step]) -> str:
    """The rule's steps as markdown."""
    out = []
    for s in steps:
        nd = 0 if "collision" in s.criterion else 4
        rows = [[n, _ci(s.values[n], nd), _ci(s.diffs[n], nd), "kept" if n in s.kept else "out"] for n in s.values]
        out += [f"**{s.criterion}**: best {s.best}; kept {', '.join(s.kept)}", "",
                _md_table(["candidate", "value [95 %]", f"minus {s.best} [95 %, paired]", ""], rows), ""]
    return "\n".join(out)


# ---------------------------------------------------------------------------- provenance


def git(*args: str) -> str:
    """``git <args>`` in the repository (stripped stdout; empty on failure)."""
    try:
        r = subprocess.run(["git", "-C", str(REPO_ROOT), *args], capture_output=True, text=True, check=False,
                           timeout=20)
    except (OSError, subprocess.SubprocessError):
        return ""
    return r.stdout.strip() if r.returncode == 0 else ""


def sha256(path: Path) -> str:
    """The file's sha256."""
    return hashlib.sha256(path.read_bytes()).hexdigest()


def clean_code_version(allow_dirty: bool) -> str | None:
    """The code version, or None (with the reason on stderr) if it is dirty and ``allow_dirty`` is not set."""
    version = code_version()
    if version.endswith("-dirty") and not allow_dirty:
        print(f"code version {version}: commit first (results come from a clean committed version), or "
              "--allow-dirty", file=sys.stderr)
        return None
    return version


def main(argv: Sequence[str] | None = None) -> int:
    """Run the candidates and the references, apply the rule, write the results."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stress", action="store_true", help="also the stress events (shipped policy, reported only)")
    ap.add_argument("--no-weak", action="store_true", help="leave the weak policy out (step 2 is then skipped)")
    ap.add_argument("--events", type=int, default=None, help="only the first N held-back events (a smoke test; "
                    "refused for the default --out)")
    ap.add_argument("--allow-dirty", action="store_true", help="run although the code differs from its commit")
    a = ap.parse_args(argv)
    out = Path(a.out)
    version = clean_code_version(a.allow_dirty)
    if version is None:
        return 2
    if a.events is not None and out.resolve() == OUT.resolve():
        print("--events N is a smoke test: give another --out", file=sys.stderr)
        return 2
    cat = load_catalogue(DEFAULT_CATALOGUE)
    hold = heldback_events(cat)
    if a.events is not None:
        hold = hold[: a.events]
    stress = stress_events()
    events = {"heldback": [e.event_id for e in hold], "stress": [e.event_id for e in stress]}
    policies = ["shipped"] + ([] if a.no_weak else ["weak"])
    sets = [RunSet(n, p, "akhcfs", tuple(ov)) for p in policies for n, (_, ov) in CANDIDATES.items()]
    sets += [RunSet(n, p, c, tuple(ov)) for p in policies for n, (c, ov) in REFERENCES.items()]
    if a.stress:
        sets += [RunSet(n, "shipped", "akhcfs", tuple(ov), "stress") for n, (_, ov) in CANDIDATES.items()]
        sets += [RunSet(n, "shipped", c, tuple(ov), "stress") for n, (c, ov) in REFERENCES.items()]
    started, t0 = now_iso(), time.perf_counter()
    wall = run_sets(sets, events, out, a.workers)
    elapsed = time.perf_counter() - t0
    runs = per_run(load_rows(sets, out))
    paired = {f"{ph}/{p}": Paired(g, events[ph]) for (ph, p), g in runs.groupby(["phase", "policy"], sort=False)}
    steps, pick, why = apply_rule(paired["heldback/shipped"], paired.get("heldback/weak"))
    tab = summary_table(runs, paired, wall)
    head = git("rev-parse", "HEAD")
    rule_commit = git("log", "-1", "--format=%H", "--", "docs/akhcfs_selection.md")
    configs = {rs.key: recorded_config(run_config(rs).to_dict()) for rs in sets}  # no machine's path
    info = {
        "command": " ".join(["experiments/akhcfs_selection.py", *(argv or sys.argv[1:])]),
        "code_version": version, "git_head": head, "rule": "docs/akhcfs_selection.md", "rule_commit": rule_commit,
        "started": started, "finished": now_iso(), "elapsed_s": round(elapsed, 1), "workers": a.workers,
        "batch_slots": SLOTS, "chunk_runs": CHUNK, "seed": 0, "bootstrap": {"n_boot": N_BOOT, "seed": BOOT_SEED},
        "ttc_cap_s": TTC_CAP, "data_version": cat.data_version, "events": events,
        "scenarios": mixed_scenarios(4), "policies": {
            "shipped": {"path": "controllers/td3_policy.pt", "sha256": sha256(CONTROLLERS_DIR / "td3_policy.pt")},
            "weak": {"path": str(WEAK_POLICY.relative_to(REPO_ROOT)), "sha256": sha256(WEAK_POLICY)}},
        "candidates": {n: {"switches": s, "overrides": ov} for n, (s, ov) in CANDIDATES.items()},
        "references": {n: {"controller": c, "overrides": ov} for n, (c, ov) in REFERENCES.items()},
        "configs": configs, "wall_core_s": wall, "versions": versions(),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
        "selected": pick, "why": why,
        "steps": [{"criterion": s.criterion, "best": s.best, "kept": s.kept, "values": s.values, "diffs": s.diffs}
                  for s in steps],
    }
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "selection_runs.csv", runs.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "selection.csv", tab.to_csv(index=False, float_format="%.6g"))
    atomic_write_json(out / "selection.json", info)
    atomic_write_text(out / "selection.md", render(tab, steps, pick, why, info, a.stress, policies))
    print(f"selected: {pick} ({why})")
    return 0


def render(tab: pd.DataFrame, steps: list[Step], pick: str, why: str, info: dict[str, Any], stress: bool,
           policies: list[str]) -> str:
    """selection.md (generated)."""
    sw = CANDIDATES[pick][0]
    n_ev = len(info["events"]["heldback"])
    lines = [
        "# AK-HCFS readings selected by the pre-registered rule (generated by experiments/akhcfs_selection.py)",
        "",
        f"Rule: docs/akhcfs_selection.md, committed in `{info['rule_commit']}` before these runs. Code: "
        f"`{info['code_version']}` (git HEAD `{info['git_head']}`). Runs: {n_ev} held-back train events of the "
        f"shipped policy's training x 15 four-follower scenarios, seed 0, batched; {info['workers']} workers, "
        f"{info['elapsed_s']:.0f} s wall. Intervals: percentile bootstrap over the events ({N_BOOT} resamples, "
        f"seed {BOOT_SEED}), differences paired by (event, scenario).",
        "",
        f"**Selected: {pick}** (depth {sw['depth']}, R set {sw['r_set']}, head {sw['head']}): {why}.",
        "",
        "## Shipped policy (controllers/td3_policy.pt)", "", candidate_lines(tab, "heldback", "shipped"), "",
    ]
    if "weak" in policies:
        lines += ["## Weak policy (labelled: the last actor of a seed-0 retraining, "
                  f"{info['policies']['weak']['path']})", "", candidate_lines(tab, "heldback", "weak"), ""]
    lines += ["## The rule, step by step", "", step_lines(steps)]
    if stress:
        lines += ["## Stress events (synthetic, shipped policy; reported only, not read by the rule)", "",
                  candidate_lines(tab, "stress", "shipped"), ""]
    lines += ["Columns: collisions count runs with any collision (a run ends at its first); 'AV collided' counts "
              "those where an AV ran into its predecessor. Per run, the AVs' mean |jerk| (Eq. 10) and mean speed are "
              f"averaged over the run's AVs, the smallest TTC (Eq. 12) is over its AVs and steps (capped at "
              f"{TTC_CAP:g} s); the table gives their medians over runs. 'mean AV TTC (paper)' is the paper's "
              "Table 4 quantity averaged over AVs that had any step in 0-2.7 s. td3 and hcfs are references, not "
              "candidates. core-s: the run set's wall time summed over its chunks.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
