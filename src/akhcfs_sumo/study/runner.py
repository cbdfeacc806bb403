"""``akhcfs study``: the four phases, each skipping what an earlier invocation finished.

The phases train, select the policies, evaluate them (one sweep per distinct policy and the two CACC sweeps) and
analyse (``spectrum.csv``, ``rescue.csv``, ``verdict.csv``, ``peer.csv`` by :func:`peer_table`, ``study.md``,
``study.json``); a folder holds one study scope, to which more seeds and the peer may be added. The phases' inputs
and outputs: docs/study.md, section "The runner (`akhcfs_sumo.study.runner`)".
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.provenance import check_clean_for_committed, code_version, now_iso
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS
from akhcfs_sumo.stats import EventBootstrap, controller_row
from akhcfs_sumo.study.evaluation import evaluate_cacc, evaluate_policy, policy_controllers
from akhcfs_sumo.study.plan import (
    CACC_RUNS,
    PEER_AGENT,
    PEER_KINDS,
    PEER_PREFIX,
    PROJECT_AGENT,
    PolicyChoice,
    StudySettings,
    at_least_as_good,
    mark_duplicates,
    select_policies,
    training_specs,
    weights_hash,
)
from akhcfs_sumo.study.render import FIGURE, draw_figure, study_markdown
from akhcfs_sumo.study.stats import check_tables, peer_tests, policy_tables
from akhcfs_sumo.study.training import run_trainings
from akhcfs_sumo.study.verdict import check_verdict, policy_evidence, verdict_table
from akhcfs_sumo.sweep import load_tables, select_events
from akhcfs_sumo.train import sb3_agent_class

POLICY_COLUMNS = ["policy", "training", "agent", "seed", "kind", "policy_delay", "env_steps", "heldback_collisions",
                  "heldback_runs", "heldback_return", "same_as"]
"""the columns of ``spectrum.csv`` and ``rescue.csv`` that say which policy a row is about"""


def check_scope(out: Path, settings: StudySettings) -> dict[str, Any]:
    """The folder's earlier ``study.json`` (empty if none); UserError if it holds a study of another scope."""
    p = out / "study.json"
    if not p.is_file():
        return {}
    try:
        old = json.loads(p.read_text())
    except (OSError, ValueError):
        return {}
    if old.get("scope") != json.loads(json.dumps(settings.scope())):
        raise UserError(f"{out} holds a study of another scope ({old.get('scope')}); use another --out")
    return dict(old)


def collect_policies(out: Path, specs: list[Any], trainings: list[dict[str, Any]]) -> list[PolicyChoice]:
    """Phase 2: the policies of every training, marked where duplicated, copied to ``<out>/policies/``."""
    policies: list[PolicyChoice] = []
    for spec, tr in zip(specs, trainings, strict=True):
        policies += select_policies(out / "train" / spec.name, spec, int(tr["total_steps"]), int(tr["policy_delay"]))
    mark_duplicates(policies)
    (out / "policies").mkdir(parents=True, exist_ok=True)
    for p in policies:
        dest = out / "policies" / f"{p.name}.pt"
        if not dest.is_file() or weights_hash(dest) != p.weights:
            shutil.copyfile(p.source, dest)
        p.file = str(dest)
    return policies


def analyse(out: Path, policies: list[PolicyChoice], event_ids: list[str], peer_hybrids: bool = False
            ) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """Phase 4's tables: ``spectrum`` (per policy and controller, and the CACC sweeps), ``rescue`` and ``verdict``.

    Each policy's rows are those of the controllers its sweep ran (:func:`~.evaluation.policy_controllers`: the
    peer's policies with TD3 alone unless ``peer_hybrids``). ``verdict``
    (:func:`~akhcfs_sumo.study.verdict.verdict_table`) judges the paper's claims on every distinct policy of the
    project's agent, with the same bootstrap draws as the other two.
    """
    boot = EventBootstrap(event_ids)
    spec_rows: list[dict[str, Any]] = []
    rescue_rows: list[dict[str, Any]] = []
    evidence: list[dict[str, Any]] = []
    for p in policies:
        t = load_tables(out / "eval" / (p.same_as or p.name))
        rows, rescue = policy_tables(boot, t["runs"], t["results"], policy_controllers(p.agent, peer_hybrids))
        meta = {k: getattr(p, k) if k != "policy" else p.name for k in POLICY_COLUMNS}
        spec_rows += [{**meta, **r} for r in rows]
        rescue_rows += [{**meta, **r} for r in rescue]
        if not p.same_as and p.agent == PROJECT_AGENT:
            evidence += [{"policy": p.name, **r} for r in policy_evidence(boot, t["runs"], t["results"])]
    for name in CACC_RUNS:
        t = load_tables(out / "eval" / name)
        meta = dict.fromkeys(POLICY_COLUMNS, "")
        meta.update({"policy": name, "seed": -1, "policy_delay": -1, "env_steps": 0,
                     "heldback_collisions": float("nan"), "heldback_runs": float("nan"),
                     "heldback_return": float("nan")})
        spec_rows.append({**meta, **controller_row(boot, t["runs"], t["results"], "cacc")})
    return pd.DataFrame(spec_rows), pd.DataFrame(rescue_rows), verdict_table(pd.DataFrame(evidence))


PEER_SIDES = {"project": PROJECT_AGENT, "sb3": PEER_AGENT}
"""the two sides of ``peer.csv``: column prefix -> learner"""


def peer_table(policies: list[PolicyChoice], spectrum: pd.DataFrame, seeds: Sequence[int]) -> pd.DataFrame:
    """The project's TD3 against Stable-Baselines3's, per seed and kind of :data:`~.plan.PEER_KINDS` (``peer.csv``).

    One row per seed and kind that both ``s<seed>_<kind>`` and ``sb3_s<seed>_<kind>`` have: per side (``project_``,
    ``sb3_``) the policy, ``same_as``, transitions, held-back collisions / runs / mean return (the training's log, as
    in ``spectrum.csv``) and the test runs and collisions of TD3 alone with their interval (``spectrum.csv``'s td3
    row); then ``project_at_least_as_good`` (:func:`~.plan.at_least_as_good`, empty if a number is missing).
    """
    by = {p.name: p for p in policies}
    td3 = {str(r["policy"]): r for _, r in spectrum[spectrum["controller"] == "td3"].iterrows()}
    columns = ["seed", "kind"] + [f"{side}_{k}" for side in PEER_SIDES for k in (
        "policy", "same_as", "env_steps", "heldback_collisions", "heldback_runs", "heldback_return", "test_runs",
        "test_collisions", "test_collisions_lo", "test_collisions_hi")] + ["project_at_least_as_good"]
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        for kind in PEER_KINDS:
            names = {"project": f"s{seed}_{kind}", "sb3": f"{PEER_PREFIX}s{seed}_{kind}"}
            if not all(n in by and n in td3 for n in names.values()):
                continue
            row: dict[str, Any] = {"seed": seed, "kind": kind}
            for side, n in names.items():
                p, t = by[n], td3[n]
                row.update({f"{side}_policy": n, f"{side}_same_as": p.same_as, f"{side}_env_steps": p.env_steps,
                            f"{side}_heldback_collisions": p.heldback_collisions,
                            f"{side}_heldback_runs": p.heldback_runs, f"{side}_heldback_return": p.heldback_return,
                            f"{side}_test_runs": int(t["runs"]), f"{side}_test_collisions": t["collisions"],
                            f"{side}_test_collisions_lo": t["collisions_lo"],
                            f"{side}_test_collisions_hi": t["collisions_hi"]})
            row["project_at_least_as_good"] = at_least_as_good(
                (row["project_heldback_collisions"], row["project_heldback_return"]),
                (row["sb3_heldback_collisions"], row["sb3_heldback_return"]))
            rows.append(row)
    return pd.DataFrame(rows, columns=columns)


def run_study(settings: StudySettings, out_dir: str | Path, *, workers: int = 2, backend: str = "process",
              batch: int = DEFAULT_SLOTS, progress: bool = True, data: str | None = None,
              log: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or continue) the study in ``out_dir``; its ``study.json`` record (also written there)."""
    if workers < 1:
        raise UserError(f"--workers must be >= 1, got {workers}")
    out = Path(out_dir).resolve()
    check_clean_for_committed(out, "study results")
    if settings.peer:  # before anything runs: the peer needs Stable-Baselines3
        sb3_agent_class("or leave the peer out with --no-peer")
    out.mkdir(parents=True, exist_ok=True)
    old = check_scope(out, settings)
    started, t_all = now_iso(), time.perf_counter()
    walls: dict[str, float] = {}
    info: dict[str, Any] = {"command": "study", "status": "running", "started": started,
                            "scope": settings.scope(), "settings": {**settings.scope(), "seeds": list(settings.seeds),
                                                                    "train_overrides": settings.train_overrides(),
                                                                    "peer": settings.peer,
                                                                    "peer_hybrids": settings.peer_hybrids},
                            "workers": workers, "backend": backend, "batch": batch, "code_version": code_version(),
                            "history": list(old.get("history", []))}
    cat = load_data(data)
    events = select_events(cat, "test", settings.n_events(), None)
    scenarios = settings.scenarios()
    info.update({"data_version": cat.data_version, "n_events": len(events), "event_ids": [e.event_id for e in events]})
    atomic_write_json(out / "study.json", info)

    t = time.perf_counter()
    specs = training_specs(settings)
    log(f"study: phase 1/4 train -- {len(specs)} trainings into {out / 'train'}")
    trainings = run_trainings(settings, specs, out / "train", workers, data, progress, log)
    walls["train"] = time.perf_counter() - t
    info["trainings"] = trainings

    t = time.perf_counter()
    log("study: phase 2/4 policies -- best, mid and last of every training")
    policies = collect_policies(out, specs, trainings)
    distinct = [p for p in policies if not p.same_as]
    log(f"study: {len(policies)} policies ({len(distinct)} distinct) in {out / 'policies'}"
        + "".join(f"; {p.name} = {p.same_as}" for p in policies if p.same_as))
    walls["policies"] = time.perf_counter() - t
    info["policies"] = [p.as_dict() for p in policies]

    t = time.perf_counter()
    kw: dict[str, Any] = {"workers": workers, "backend": backend, "batch": batch, "progress": progress,
                          "energy": settings.energy,
                          "data_info": {"data": data or "data/catalogue", "data_version": cat.data_version,
                                        "split": "test", "n_events_selected": len(events)}}
    n_sweeps = len(distinct) + len(CACC_RUNS)
    log(f"study: phase 3/4 evaluate -- {n_sweeps} sweeps of {len(events)} test events x {len(scenarios)} scenarios")
    sweeps: dict[str, Any] = {}
    for i, p in enumerate(distinct, start=1):
        ctl = policy_controllers(p.agent, settings.peer_hybrids)
        log(f"study: evaluate {i}/{n_sweeps} {p.name}: {', '.join(ctl)}")
        sweeps[p.name] = evaluate_policy(Path(p.file), events, scenarios, out / "eval" / p.name, controllers=ctl,
                                         **kw)
        log(_sweep_line(p.name, sweeps[p.name]))
    for j, (name, overrides) in enumerate(CACC_RUNS.items(), start=len(distinct) + 1):
        log(f"study: evaluate {j}/{n_sweeps} {name}: cacc" + (f" ({', '.join(overrides)})" if overrides else ""))
        sweeps[name] = evaluate_cacc(overrides, events, scenarios, out / "eval" / name, **kw)
        log(_sweep_line(name, sweeps[name]))
    walls["evaluate"] = time.perf_counter() - t
    info["sweeps"] = sweeps

    t = time.perf_counter()
    log("study: phase 4/4 analyse")
    spectrum, rescue, verdict = analyse(out, policies, [e.event_id for e in events], settings.peer_hybrids)
    peer = peer_table(policies, spectrum, settings.seeds) if settings.peer else None
    bad = check_tables(spectrum, rescue) + check_verdict(verdict, rescue)
    if bad:
        raise RuntimeError("study tables are inconsistent (a bug): " + "; ".join(bad[:5]))
    atomic_write_text(out / "spectrum.csv", spectrum.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "rescue.csv", rescue.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "verdict.csv", verdict.to_csv(index=False, float_format="%.6g"))
    tests = None
    if peer is not None:
        tests = peer_tests(peer)
        atomic_write_text(out / "peer.csv", peer.to_csv(index=False, float_format="%.6g"))
        atomic_write_text(out / "peer_tests.csv", tests.to_csv(index=False, float_format="%.6g"))
    else:  # the analysis is this invocation's: no table of a peer it left out
        (out / "peer.csv").unlink(missing_ok=True)
        (out / "peer_tests.csv").unlink(missing_ok=True)
    draw_figure(spectrum, out / FIGURE)
    walls["analyse"] = time.perf_counter() - t
    walls["total"] = time.perf_counter() - t_all
    info["walls"] = {k: round(v, 2) for k, v in walls.items()}
    info["n_failed_runs"] = int(sum(s.get("n_failed", 0) for s in sweeps.values()))
    info.update({"status": "complete", "finished": now_iso()})
    info["history"].append({"started": started, "finished": info["finished"], "code_version": info["code_version"],
                            "walls": info["walls"], "seeds": list(settings.seeds), "peer": settings.peer})
    atomic_write_text(out / "study.md", study_markdown(spectrum, rescue, info, verdict, peer, tests))
    atomic_write_json(out / "study.json", info)
    log(f"study: done in {walls['total']:.0f} s -- {out / 'study.md'}")
    return info


def _sweep_line(name: str, s: dict[str, Any]) -> str:
    """One progress line for a finished sweep."""
    return (f"study:   {name}: {s['n_ok']} of {s['n_tasks']} runs ({s['n_run_now']} run now, {s['n_failed']} failed) "
            f"in {s['call_wall_s']:.0f} s; {s['n_collision_runs']} with a collision")
