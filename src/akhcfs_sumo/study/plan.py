"""What the study trains, which policies it keeps and where everything goes (no training, no simulation here).

:func:`training_specs` lists the trainings (the paper's TD3 per seed ``s<seed>``, the literal ``policy_delay: 500``
as ``d500``, the Stable-Baselines3 peer ``sb3_s<seed>``); :func:`select_policies` keeps ``_best``, ``_mid`` and
``_last`` of each by rules fixed before anything runs (:func:`weights_hash` merges equal weights);
:data:`PEER_RULE` compares the project's agent with the peer. The trainings and the rules: docs/study.md, section
"Trainings and policies (`akhcfs_sumo.study.plan`)".
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import apply_overrides, from_dict, read_yaml
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.policy import Policy
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.train import TrainConfig

QUICK_TRAIN = ("total_steps=3000", "eval_every=1000", "eval_events=3", "checkpoint_every=3000",
               "td3.start_steps=1000", "td3.update_after=500")
"""training overrides of ``--quick`` (a smoke test of the whole pipeline: its numbers mean nothing)"""
QUICK_EVENTS = 3
"""test events of ``--quick`` (the first ones of the split)"""
QUICK_SCENARIOS = tuple(mixed_scenarios(4)[::7])
"""scenarios of ``--quick``: HHHA, AHHH, AAAA"""
LITERAL_DELAY = 500
"""Table 2's policy_delay taken literally (R16)"""
KINDS = ("best", "mid", "last")
"""the policies kept from each training"""
CACC_RUNS = {"cacc": [], "cacc_literal": ["cacc.standstill_gap=0"]}
"""the CACC sweeps: the default CACC, and the literal one (standstill gap 0, R7): name -> config overrides"""
PROJECT_AGENT = "td3"
"""``train.agent`` of the project's trainings (``s<seed>``, ``d500``): the package's TD3Agent"""
PEER_AGENT = "sb3"
"""``train.agent`` of the peer trainings: Stable-Baselines3's TD3"""
PEER_PREFIX = "sb3_"
"""the peer of training ``s<seed>`` is ``sb3_s<seed>``"""
PEER_KINDS = ("best", "last")
"""the policies of each seed that the comparison of the two agents puts side by side"""
PEER_RULE = ("the project's agent is at least as good as Stable-Baselines3's on a seed and kind if its policy has "
             "fewer held-back collisions, or as many and a mean held-back return at least as high (held-back: the "
             "train events held back from training, as for the selection; not the test split)")
"""how the project's TD3 and the peer are compared per seed and kind (:func:`at_least_as_good`), printed on the page"""
PEER_TEST_RULE = ("added after the study had run and its per-seed table had been read, so it decides nothing on its "
                  "own: the seeds do not pair the two learners (they share the seed's number, not a random stream; "
                  "their update rules are the same, tests/agents/test_td3_equivalence.py), so each learner's seeds "
                  "are compared as two independent samples of its training outcomes: the difference of their means "
                  "with a two-sided permutation test, a difference called detected at p < 0.05")
"""how the two learners are compared across seeds (:func:`~akhcfs_sumo.study.stats.peer_tests`), printed on the page"""


@dataclass(frozen=True)
class StudySettings:
    """What one study runs (``akhcfs study`` options)."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    """seeds of the paper's TD3 trainings"""
    quick: bool = False
    """a tiny study for tests and CI: :data:`QUICK_TRAIN`, :data:`QUICK_EVENTS`, :data:`QUICK_SCENARIOS`"""
    steps: int | None = None
    """AV transitions per training (None: ``total_steps`` of the training configuration, or the quick one)"""
    delay_seed: int | None = None
    """seed of the ``policy_delay: 500`` training (None: the first seed)"""
    train_config: str = str(CONTROLLERS_DIR / "td3.yaml")
    """the training configuration (``akhcfs train --train-config``)"""
    peer: bool = True
    """train Stable-Baselines3's TD3 too, one ``sb3_s<seed>`` per seed, and evaluate its policies (not part of the
    scope: a folder may gain the peer later, as it may gain seeds)"""
    peer_hybrids: bool = False
    """run HCFS and AK-HCFS with the peer's policies too (default: TD3 alone)"""
    energy: bool = True
    """the sweeps read SUMO's fuel and CO2 (the study reads no energy metric: ``--no-energy`` saves their cost;
    part of the scope when off, so a folder of either kind is continued only with the same setting)"""

    def train_overrides(self) -> list[str]:
        """Overrides applied to every training (quick schedule, ``steps``)."""
        return [*(QUICK_TRAIN if self.quick else ()), *([f"total_steps={self.steps}"] if self.steps else [])]

    def n_events(self) -> int | None:
        """How many test events run (None: all of them)."""
        return QUICK_EVENTS if self.quick else None

    def scenarios(self) -> list[str]:
        """The scenarios every policy runs in."""
        return list(QUICK_SCENARIOS) if self.quick else mixed_scenarios(4)

    def scope(self) -> dict[str, Any]:
        """What a results folder must agree on to be continued.

        The seeds and the peer (:attr:`peer`, :attr:`peer_hybrids`) may be added to a folder; nothing else may change.
        """
        scope = {"quick": self.quick, "steps": self.steps, "train_config": Path(self.train_config).name,
                 "n_events": self.n_events(), "scenarios": self.scenarios()}
        if not self.energy:  # only then: the scope of a study with energy is that of the versions before the option
            scope["energy"] = False
        return scope


@dataclass(frozen=True)
class TrainingSpec:
    """One training of the spectrum."""

    name: str
    seed: int
    overrides: tuple[str, ...] = ()
    """training overrides beyond the study's own (e.g. the literal policy delay)"""
    agent: str = PROJECT_AGENT
    """the learner (``train.agent``): the project's TD3 or the peer"""


@dataclass
class PolicyChoice:
    """One policy of the spectrum: where it came from and how it did on the held-back train events."""

    name: str
    training: str
    seed: int
    kind: str
    source: str
    """the training's file it was copied from"""
    env_steps: int
    """transitions trained when it was written"""
    policy_delay: int
    heldback_collisions: float
    heldback_runs: float
    heldback_return: float
    weights: str = ""
    """:func:`weights_hash` of the file"""
    same_as: str = ""
    """an earlier policy with the same weights (evaluated once, under that name), or empty"""
    file: str = ""
    """the copy under ``<out>/policies/``"""
    agent: str = PROJECT_AGENT
    """the training's learner (``train.agent``)"""

    def as_dict(self) -> dict[str, Any]:
        """Plain fields (for study.json)."""
        return asdict(self)


def training_specs(settings: StudySettings) -> list[TrainingSpec]:
    """The trainings of the study: ``s<seed>`` for every seed, then ``d500``, then ``sb3_s<seed>`` (the peer)."""
    if not settings.seeds:
        raise UserError("the study needs at least one seed")
    specs = [TrainingSpec(f"s{s}", s) for s in settings.seeds]
    d_seed = settings.seeds[0] if settings.delay_seed is None else settings.delay_seed
    specs.append(TrainingSpec(f"d{LITERAL_DELAY}", d_seed, (f"td3.policy_delay={LITERAL_DELAY}",)))
    if settings.peer:
        specs += [TrainingSpec(f"{PEER_PREFIX}s{s}", s, agent=PEER_AGENT) for s in settings.seeds]
    return specs


def train_config(settings: StudySettings, spec: TrainingSpec) -> TrainConfig:
    """The :class:`TrainConfig` of one training.

    The training configuration, the study's overrides, the seed and the learner (the spec's, whatever the
    configuration file says).
    """
    path = Path(settings.train_config)
    data = read_yaml(path).get("train", {}) or {}
    return from_dict(TrainConfig, apply_overrides(data, [*settings.train_overrides(), f"seed={spec.seed}",
                                                         f"agent={spec.agent}", *spec.overrides]), prefix="train")


def at_least_as_good(project: tuple[float, float], peer: tuple[float, float]) -> bool | None:
    """:data:`PEER_RULE` on ``(held-back collisions, mean held-back return)`` of the two policies.

    None if a number is missing (a training without held-back evaluations).
    """
    if not all(math.isfinite(v) for v in (*project, *peer)):
        return None
    (c_p, r_p), (c_s, r_s) = project, peer
    return c_p < c_s or (c_p == c_s and r_p >= r_s)


def snapshots(train_dir: Path) -> dict[int, Path]:
    """The snapshots of a training folder by their transition count."""
    out: dict[int, Path] = {}
    for p in (train_dir / "snapshots").glob("step_*.pt"):
        m = re.fullmatch(r"step_(\d+)\.pt", p.name)
        if m:
            out[int(m.group(1))] = p
    return dict(sorted(out.items()))


def heldback_log(train_dir: Path) -> dict[int, dict[str, float]]:
    """The held-back evaluations of a training (``train_log.csv``) by their transition count."""
    p = train_dir / "train_log.csv"
    if not p.is_file():
        return {}
    with p.open(newline="") as f:
        rows = list(csv.DictReader(f))
    out: dict[int, dict[str, float]] = {}
    for r in rows:
        try:
            out[int(float(r["env_steps"]))] = {k: float(r[k]) for k in ("eval_collisions", "eval_runs",
                                                                          "eval_mean_return") if r.get(k)}
        except (KeyError, ValueError):
            continue
    return out


def weights_hash(path: Path) -> str:
    """A digest of a policy file's network (weights, biases, activation, bounds), not of its metadata."""
    pol = Policy(path)
    h = hashlib.sha256(json.dumps([pol.activation, pol.act_low, pol.act_high]).encode())
    for a in [*pol.weights, *pol.biases, pol.obs_scale]:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def select_policies(train_dir: Path, spec: TrainingSpec, total_steps: int, policy_delay: int) -> list[PolicyChoice]:
    """The best, middle and last policies of a finished training (rules in the module docstring)."""
    snaps = snapshots(train_dir)
    record_p = train_dir / "train.json"
    if not snaps or not record_p.is_file() or not (train_dir / "best_policy.pt").is_file():
        raise UserError(f"{train_dir}: no finished training with snapshots and best_policy.pt (a training of an "
                        "older version? delete the folder to train it again)")
    record = json.loads(record_p.read_text())
    best = record.get("best_eval") or {}
    log = heldback_log(train_dir)
    steps = list(snaps)
    mid = min(steps, key=lambda s: (abs(s - total_steps / 2), s))
    chosen = {"best": (int(best.get("env_steps", -1)), train_dir / "best_policy.pt"), "mid": (mid, snaps[mid]),
              "last": (steps[-1], snaps[steps[-1]])}
    out = []
    for kind in KINDS:
        step, src = chosen[kind]
        ev = log.get(step, {})
        out.append(PolicyChoice(
            name=f"{spec.name}_{kind}", training=spec.name, seed=spec.seed, kind=kind, source=str(src),
            env_steps=step, policy_delay=policy_delay, heldback_collisions=ev.get("eval_collisions", float("nan")),
            heldback_runs=ev.get("eval_runs", float("nan")),
            heldback_return=ev.get("eval_mean_return", float("nan")), weights=weights_hash(src), agent=spec.agent))
    return out


def mark_duplicates(policies: list[PolicyChoice]) -> None:
    """Set ``same_as`` of every policy whose weights an earlier one of the list has."""
    first: dict[str, str] = {}
    for p in policies:
        p.same_as = first.get(p.weights, "")
        first.setdefault(p.weights, p.name)
