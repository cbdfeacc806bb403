"""What a report may say about where its numbers come from: the facts of a sweep's own records.

:func:`gather_facts` reads them from the sweep's manifest and runs, the manifest of the catalogue its events came
from (its site: :data:`SITES`) and the training record of the TD3 policy it ran, each used only where it matches
the sweep; the report's reasons are written from them and its text checked against them. Which record is used
when: docs/sweep.md, section "The facts a report may state (`akhcfs_sumo.report.facts`)".
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.controllers.td3 import DEFAULT_POLICY
from akhcfs_sumo.errors import CheckpointError
from akhcfs_sumo.paths import CATALOGUES, REPO_ROOT, repo_relative
from akhcfs_sumo.policy import Policy

SITES = ("US-101", "I-80")
"""The NGSIM sites a catalogue's manifest may name (the first one its ``name`` contains is its site)."""

PAPER_SITE = "US-101"
"""The paper's site (Section 4.1)."""

POLICY_CONTROLLERS = ("td3", "hcfs", "akhcfs", "akhcfs_sf")
"""The built-in controllers that run the TD3 policy (alone, or inside a hybrid)."""


@dataclass(frozen=True)
class CatalogueFacts:
    """A catalogue as its manifest describes it."""

    path: str
    """the data path as recorded (inside the repository: relative to its root)"""
    version: str
    """the data version as recorded"""
    name: str | None = None
    """the manifest's ``name`` (None: no matching manifest)"""
    site: str | None = None
    """the first of :data:`SITES` the name contains (None: none, or no manifest)"""
    n_events: int | None = None
    n_train: int | None = None
    n_test: int | None = None
    note: str = ""
    """why the manifest is not used, where it is not"""


@dataclass(frozen=True)
class Evaluation:
    """One held-back evaluation of a training (a row of its ``train_log.csv``)."""

    env_steps: int
    collisions: int
    runs: int


@dataclass(frozen=True)
class TrainingRecord:
    """The training of the policy a sweep ran, from the policy file and the records beside it."""

    policy: str
    """the policy file (inside the repository: relative to its root)"""
    env_steps: int
    """transitions when the shipped actor was taken"""
    seed: Any
    code_version: str
    data_version: str
    eval_events: int
    """held-back training events of each evaluation"""
    selected: Evaluation | None
    """the evaluation of the shipped actor"""
    best_is_selected: bool
    """the shipped actor is the training's best held-back evaluation (``best_eval``)"""
    hyperparameters: dict[str, Any]
    record: str | None = None
    """the training's final record (``td3_train.json``), where it belongs to this training"""
    log: str | None = None
    """its evaluations (``td3_train_log.csv``), where they belong to this training"""
    total_steps: int | None = None
    """transitions of the whole training (from its final record)"""
    evaluations: tuple[Evaluation, ...] = ()
    """every held-back evaluation of the training, in order (from its log)"""
    data: CatalogueFacts | None = None
    """the shipped catalogue of the training's data version (None: none of them)"""


@dataclass(frozen=True)
class ReportFacts:
    """Everything a report's prose may say about its sweep's provenance."""

    controllers: list[str]
    scenarios: list[str]
    n_events: int
    """recorded events that ran"""
    n_stress: int
    """stress events that ran"""
    configs: dict[str, Any]
    """each controller's configuration as run"""
    catalogue: CatalogueFacts | None
    """the recorded events' catalogue (None: no recorded events)"""
    training: TrainingRecord | None
    """the training of the policy the sweep ran (None: none ran, or it cannot be told; see ``training_note``)"""
    training_note: str = ""
    leader_mean_speeds: list[float] = field(default_factory=list)
    """per recorded event, its leader's mean speed [m/s]"""
    leader_min_speeds: list[float] = field(default_factory=list)
    """per recorded event, its leader's minimum speed [m/s]"""

    @property
    def site(self) -> str | None:
        """The site of the recorded events (None: not recorded, or no recorded events)."""
        return self.catalogue.site if self.catalogue else None

    def uses_policy(self) -> bool:
        """Whether a controller of the sweep runs the TD3 policy."""
        return any(c in POLICY_CONTROLLERS for c in self.controllers)


def site_of(name: str | None) -> str | None:
    """The first of :data:`SITES` that ``name`` names (None: none)."""
    for s in SITES:
        if name and re.search(rf"(?<![\w-]){re.escape(s)}(?![\w-])", name):
            return s
    return None


def _resolve(path: str) -> Path:
    """A recorded path as a file here (relative ones below the repository root, shipped names as their folder)."""
    if path in CATALOGUES:
        return CATALOGUES[path]
    p = Path(path)
    return p if p.is_absolute() else REPO_ROOT / p


def _read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from a file (None: missing, unreadable or not an object)."""
    try:
        obj = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return obj if isinstance(obj, dict) else None


def catalogue_facts(path: str, version: str) -> CatalogueFacts:
    """The catalogue at ``path`` as its ``MANIFEST.json`` describes it, if that manifest is of data ``version``."""
    man = _read_json(_resolve(path) / "MANIFEST.json")
    if man is None:
        return CatalogueFacts(path, version, note=f"no catalogue manifest at `{path}`")
    if str(man.get("data_version")) != str(version):
        return CatalogueFacts(path, version, note=f"the manifest at `{path}` is of data version "
                                                  f"{man.get('data_version')}, not the sweep's {version}")
    counts: dict[str, Any] = man["counts"] if isinstance(man.get("counts"), dict) else {}

    def count(v: Any) -> int | None:
        return int(v) if isinstance(v, int | float) and not isinstance(v, bool) else None

    name = str(man["name"]) if man.get("name") else None
    return CatalogueFacts(path, version, name, site_of(name), count(man.get("n_events")), count(counts.get("train")),
                          count(counts.get("test")))


def shipped_catalogue(version: str) -> CatalogueFacts | None:
    """The shipped catalogue of data ``version`` (None: none of them)."""
    for p in CATALOGUES.values():
        rel = repo_relative(str(p))
        facts = catalogue_facts(rel, version)
        if facts.name is not None:
            return facts
    return None


def _policy_file(configs: dict[str, Any], controllers: list[str]) -> Path:
    """The policy file the sweep's configurations name (the shipped one where they name none)."""
    for c in controllers:
        path = (configs.get(c, {}).get("policy") or {}).get("path")
        if path:
            return _resolve(str(path))
    return DEFAULT_POLICY


def _described_training(describe: dict[str, Any]) -> dict[str, Any] | None:
    """The first controller description that records its policy's training (TD3's, or HCFS's ``rl``)."""
    for d in describe.values():
        for cand in (d, d.get("rl") if isinstance(d, dict) else None):
            if isinstance(cand, dict) and cand.get("trained_steps") is not None:
                return cand
    return None


def _evaluations(log: Path) -> tuple[Evaluation, ...]:
    """The held-back evaluations of a training log (empty: missing or unreadable)."""
    try:
        rows = pd.read_csv(log)[["env_steps", "eval_collisions", "eval_runs"]].to_numpy(dtype=float)
        return tuple(Evaluation(int(a), int(b), int(c)) for a, b, c in rows if all(map(math.isfinite, (a, b, c))))
    except (OSError, ValueError, KeyError, pd.errors.ParserError):
        return ()


def training_record(manifest: dict[str, Any]) -> tuple[TrainingRecord | None, str]:
    """The training of the sweep's policy and, where it cannot be told, why not."""
    ctl = list(manifest.get("controllers", []))
    described = _described_training(manifest.get("describe") or {})
    if described is None:
        return None, ("the sweep does not record the training of the policy it ran (only its file name)"
                      if any(c in POLICY_CONTROLLERS for c in ctl) else "")
    path = _policy_file(manifest.get("configs") or {}, ctl)
    shown = repo_relative(str(path))
    try:
        meta = Policy(path).meta
    except CheckpointError as exc:
        return None, f"its policy file cannot be read here ({exc})"
    mine = {"trained_steps": meta.get("env_steps"), "train_seed": meta.get("seed"),
            "train_code_version": meta.get("code_version"), "train_data_version": meta.get("data_version")}
    differ = [k for k, v in mine.items() if described.get(k) != v]
    if differ:
        return None, (f"the policy file `{shown}` is not the one the sweep ran (" + ", ".join(
            f"{k} {mine[k]} here, {described.get(k)} in the sweep" for k in differ) + ")")
    last = meta.get("last_eval") or {}
    selected = (Evaluation(int(last["env_steps"]), int(last["eval_collisions"]), int(last["eval_runs"]))
                if {"env_steps", "eval_collisions", "eval_runs"} <= set(last) else None)
    best = meta.get("best_eval") or {}
    rec = TrainingRecord(
        policy=shown, env_steps=int(meta["env_steps"]), seed=meta.get("seed"),
        code_version=str(meta.get("code_version")), data_version=str(meta.get("data_version")),
        eval_events=len(meta.get("eval_events") or []), selected=selected,
        best_is_selected=best.get("env_steps") == meta.get("env_steps"),
        hyperparameters=meta.get("hyperparameters") or {},
        data=shipped_catalogue(str(meta.get("data_version"))))
    final_p, log_p = path.with_name("td3_train.json"), path.with_name("td3_train_log.csv")
    final = _read_json(final_p)
    same = final is not None and all(final.get(k) == meta.get(k) for k in
                                     ("seed", "code_version", "data_version", "hyperparameters", "best_eval"))
    if not same or final is None:
        return rec, ""
    evals = _evaluations(log_p)
    ok_log = bool(evals) and selected in evals and evals[-1].env_steps == final.get("env_steps")
    return replace(rec, record=repo_relative(str(final_p)), total_steps=int(final.get("env_steps") or 0) or None,
                   log=repo_relative(str(log_p)) if ok_log else None, evaluations=evals if ok_log else ()), ""


def gather_facts(manifest: dict[str, Any], runs: pd.DataFrame) -> ReportFacts:
    """The facts of a sweep: its manifest, its recorded runs (``runs``: stress runs left out) and their records."""
    ctl = list(manifest.get("controllers", []))
    data: dict[str, Any] = manifest["data"] if isinstance(manifest.get("data"), dict) else {}
    n_events = int(runs["event_id"].nunique()) if len(runs) else 0
    cat = (catalogue_facts(str(data.get("data")), str(data.get("data_version")))
           if n_events and data.get("data") else None)
    training, note = training_record(manifest)
    per_event = runs.drop_duplicates("event_id") if len(runs) else runs

    def col(name: str) -> list[float]:
        return [float(x) for x in per_event[name]] if name in per_event else []

    return ReportFacts(controllers=ctl, scenarios=list(manifest.get("scenarios", [])), n_events=n_events,
                       n_stress=int(manifest.get("n_stress_events") or 0), configs=manifest.get("configs") or {},
                       catalogue=cat, training=training, training_note=note,
                       leader_mean_speeds=col("leader_mean_speed"), leader_min_speeds=col("leader_min_speed"))
