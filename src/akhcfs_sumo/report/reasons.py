"""Where the differences from the paper may come from: each reason written from the sweep's own records.

:func:`reasons` writes the bullets that end the report's "Differences from the paper" from a
:class:`~akhcfs_sumo.report.facts.ReportFacts` and the report's tables; only the labelled, dated notes of
:data:`HAND_NOTES` are typed by hand, and none holds a figure. What the reasons draw on: docs/sweep.md, section
"Where the differences may come from (`akhcfs_sumo.report.reasons`)".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from akhcfs_sumo.report.facts import PAPER_SITE, ReportFacts
from akhcfs_sumo.report.paper import (
    PAPER_COLLISIONS,
    PAPER_EVENTS,
    PAPER_STATS,
    PAPER_TEST_EVENTS,
    PAPER_TRAIN_EVENTS,
    name_of,
)

READINGS_DOC = "docs/paper_readings.md"
"""Where the readings are listed (by id)."""

ALL = None
"""Read by every controller."""
CACC_USERS = frozenset({"cacc", "hcfs", "akhcfs", "akhcfs_sf"})
HYBRIDS = frozenset({"hcfs", "akhcfs", "akhcfs_sf"})
AKHCFS = frozenset({"akhcfs", "akhcfs_sf"})
KNOWN = CACC_USERS | {"td3"}
"""The built-in controllers (a sweep's other controllers are taken to read every key)."""

READING_SWITCHES: tuple[tuple[str, tuple[str, ...], frozenset[str] | None], ...] = (
    ("R3", ("vehicle.length",), ALL),
    ("R5", ("sim.head_prediction",), HYBRIDS),
    ("R7", ("cacc.standstill_gap", "cacc.e_dot"), CACC_USERS),
    ("R10", ("reward.comfort_scale",), HYBRIDS),
    ("R20", ("akhcfs.kalman_iterations",), AKHCFS),
    ("R21", ("akhcfs.horizon", "akhcfs.mcts_depth"), AKHCFS),
    ("R22", ("akhcfs.r_actions",), AKHCFS),
    ("R23", ("akhcfs.mcts_reward",), AKHCFS),
    ("R30", ("akhcfs.r_scale",), AKHCFS),
)
"""Readings with a configuration key: (id, keys, the controllers that read them), from each controller's config."""

TRAINING_SWITCHES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("R16", ("td3.policy_delay",)),
    ("R25", ("train.collision_penalty",)),
    ("R26", ("train.terminal",)),
)
"""Readings of the TD3 training: (id, keys), from the training record's hyperparameters."""


@dataclass(frozen=True)
class HandNote:
    """A sentence written by hand: where it goes, when it was written, and when it applies."""

    reason: str
    """the reason it is appended to (a key of :func:`reasons`' bullets)"""
    written: str
    """the date it was written (ISO)"""
    text: str
    """no figures: every number of a report is computed"""
    applies: Callable[[ReportFacts], bool]


def _has_humans(f: ReportFacts) -> bool:
    return any("H" in s for s in f.scenarios)


HAND_NOTES: tuple[HandNote, ...] = (
    HandNote("policy", "2026-12-22",
             "The paper's reward has no collision term and every reward is negative, so ending an episode early "
             f"raises the return ({READINGS_DOC} R25): an actor taken without a held-back selection can drift "
             "towards collisions. The paper does not say which actor it evaluated.",
             lambda f: f.training is not None),
    HandNote("statistics", "2026-12-22",
             "The paper does not say whether its per-vehicle statistics count the vehicles of runs that end in a "
             "collision; a minimum and a first quartile of zero in its Table 4 would need vehicles at contact at "
             "every step of theirs in the TTC range (R13).",
             lambda f: "td3" in f.controllers and PAPER_STATS["mean_ttc"]["td3"][:2] == [0.0, 0.0]),
    HandNote("humans", "2026-12-22",
             "SUMO's IDM adds to the paper's Eqs. (23)-(24) a free-road branch, the desired-speed cap and braking "
             "limited by `emergencyDecel` (R11).",
             _has_humans),
)
"""Every hand-written sentence of a report."""


def hand_notes(reason: str, facts: ReportFacts) -> str:
    """The hand-written notes of ``reason`` that apply, labelled and dated ('' if none)."""
    return "".join(f" *Hand-written ({n.written}):* {n.text}" for n in HAND_NOTES
                   if n.reason == reason and n.applies(facts))


def _config_value(cfg: dict[str, Any], key: str) -> Any:
    """``cfg`` at a dotted key (None: missing)."""
    v: Any = cfg
    for part in key.split("."):
        v = v.get(part) if isinstance(v, dict) else None
    return v


def _show(v: Any) -> str:
    """A configuration value as the YAML writes it."""
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return str(v)


def _setting(facts: ReportFacts, key: str, users: frozenset[str] | None) -> str | None:
    """``key`` and its value in the sweep's configurations (per controller where they differ; None: none reads it)."""
    ctl = [c for c in facts.controllers if users is None or c in users or c not in KNOWN]
    vals = {c: _config_value(facts.configs.get(c, {}), key) for c in ctl}
    vals = {c: v for c, v in vals.items() if v is not None}
    if not vals:
        return None
    shown = {c: _show(v) for c, v in vals.items()}
    if len(set(shown.values())) == 1:
        return f"`{key}` {next(iter(shown.values()))}"
    return f"`{key}` " + ", ".join(f"{name_of(c)} {v}" for c, v in shown.items())


def readings_reason(facts: ReportFacts) -> str | None:
    """The readings with a switch, as this sweep's configurations (and its policy's training) set them."""
    parts = []
    for rid, keys, users in READING_SWITCHES:
        got = [s for k in keys if (s := _setting(facts, k, users)) is not None]
        if got:
            parts.append(f"{rid} " + ", ".join(got))
    train = []
    if facts.training is not None:
        hp = facts.training.hyperparameters
        for rid, keys in TRAINING_SWITCHES:
            got = [f"`{k}` {_show(v)}" for k in keys if (v := _config_value(hp, k)) is not None]
            if got:
                train.append(f"{rid} " + ", ".join(got))
    if not parts and not train:
        return None
    text = f"**Readings** of the paper's open points ({READINGS_DOC}), as this sweep's configurations set them: "
    text += "; ".join(parts) if parts else "none of them"
    if train:
        text += "; as the policy's training set them: " + "; ".join(train)
    return text + "."


def policy_reason(facts: ReportFacts, collisions: dict[str, Any]) -> str | None:
    """The TD3 policy the sweep ran: which actor of which training, and what its held-back evaluations found."""
    if not facts.uses_policy():
        return None
    t = facts.training
    if t is None:
        return f"**The TD3 policy**: {facts.training_note or 'its training record is not available'}, so no " \
               "training record is quoted here." + hand_notes("policy", facts)
    files = ", ".join(f"`{p}`" for p in (t.record, t.log) if p)
    head = f"**The TD3 policy** (`{t.policy}`" + (f"; its training record {files}" if files else "") + "): "
    total = f" of its training's {t.total_steps:,}" if t.total_steps else ""
    if t.data is not None:
        site = f", NGSIM {t.data.site}" if t.data.site else ""
        data = f"trained on the events of `{t.data.path}`{site}"
    else:
        data = f"trained on data version {t.data_version}, none of the shipped catalogues"
    text = head + (f"the actor after {t.env_steps:,}{total} transitions (seed {t.seed}, code `{t.code_version}`, "
                   f"{data})")
    n_evals = len(t.evaluations)
    sel = t.selected
    if sel is not None:
        which = (f"the best of the training's {n_evals} held-back evaluations" if t.best_is_selected and n_evals else
                 "its training's best held-back evaluation" if t.best_is_selected else
                 "not its training's best held-back evaluation")
        text += (f", {which}: {sel.collisions} collisions in {sel.runs} held-back runs on {t.eval_events} held-back "
                 f"training events ({READINGS_DOC} R19).")
        later = [e for e in t.evaluations if e.env_steps > sel.env_steps]
        if later:
            worst = max(later, key=lambda e: e.collisions)
            last = later[-1]
            text += (f" Its later evaluations reached {worst.collisions} of {worst.runs} held-back runs with a "
                     f"collision ({worst.env_steps:,} transitions)")
            text += ("; that was the last." if worst == last else
                     f"; the last ({last.env_steps:,}): {last.collisions} of {last.runs} held-back runs.")
    else:
        text += "."
    if "td3" in facts.controllers:
        text += (f" TD3 here: {collisions['total']['td3']} collisions in {collisions['runs']['td3']} runs; the "
                 f"paper's Table 3: {PAPER_COLLISIONS['td3']}.")
    return text + hand_notes("policy", facts)


def data_reason(facts: ReportFacts) -> str | None:
    """The recorded events: their catalogue, its site and size against the paper's, and their leaders' speeds."""
    cat = facts.catalogue
    if cat is None or not facts.n_events:
        return None
    text = f"**Data**: the {facts.n_events} recorded events of `{cat.path}` (data version {cat.version}"
    text += f"; its manifest: \"{cat.name}\")" if cat.name else f"; {cat.note})"
    if cat.site == PAPER_SITE:
        text += f": NGSIM {cat.site}, the paper's site."
    elif cat.site:
        text += f": NGSIM {cat.site}, not the paper's {PAPER_SITE}."
    else:
        text += ": its manifest names no site." if cat.name else "."
    if cat.n_events is not None:
        split = f" ({cat.n_train} train, {cat.n_test} test)" if cat.n_train is not None and cat.n_test is not None \
            else ""
        text += (f" The catalogue holds {cat.n_events} events{split}; the paper's data: {PAPER_EVENTS} events "
                 f"({PAPER_TRAIN_EVENTS} train, {PAPER_TEST_EVENTS} test; {READINGS_DOC} R12).")
    speeds = [v for v in facts.leader_mean_speeds if math.isfinite(v)]
    if speeds:
        p5, p50, p95 = np.percentile(speeds, [5, 50, 95])
        stops = sum(1 for v in facts.leader_min_speeds if math.isfinite(v) and v < 1.0)
        text += (f" The leaders of the {len(speeds)} events here: mean speed median {p50:.1f} m/s (5-95 %: "
                 f"{p5:.1f}-{p95:.1f}); {stops} of them slow below 1 m/s.")
    t = facts.training
    if t is not None and t.data is not None and t.data.path != cat.path:
        site = f", NGSIM {t.data.site}" if t.data.site else ""
        text += f" The TD3 policy was trained on the events of another catalogue (`{t.data.path}`{site})."
    return text


def statistics_reason(facts: ReportFacts, stats: dict[str, Any]) -> str | None:
    """How the per-vehicle statistics are taken here, and the paper's TD3 row of Table 4 beside ours."""
    if not facts.n_events:
        return None
    n_av = stats["mean_abs_jerk"]["n_av_total"]
    counts = set(n_av.values())
    avs = f"{counts.pop()} per controller" if len(counts) == 1 else ", ".join(
        f"{name_of(c)} {n}" for c, n in n_av.items())
    text = (f"**Per-vehicle statistics**: Tables 4-6 here are over the AVs ({avs}), the 'all followers' tables over "
            "every follower; a run ends at its first collision (R14), so the vehicles of a colliding run count up "
            "to the contact.")
    if "td3" in facts.controllers:
        here, paper = stats["mean_ttc"]["av"]["td3"], PAPER_STATS["mean_ttc"]["td3"]
        if all(math.isfinite(x) for x in here[:2]):
            text += (f" TD3's minimum and Q1 in Table 4: {paper[0]:.4f} and {paper[1]:.4f} s in the paper, "
                     f"{here[0]:.4f} and {here[1]:.4f} s here.")
    return text + hand_notes("statistics", facts)


def humans_reason(facts: ReportFacts) -> str | None:
    """The human drivers: SUMO's IDM with the sweep's parameters, and how many follower positions they hold."""
    if not facts.n_events or not _has_humans(facts):
        return None
    idm = next((facts.configs[c].get("idm") for c in facts.controllers
                if isinstance(facts.configs.get(c, {}).get("idm"), dict)), None)
    n_h = sum(s.count("H") for s in facts.scenarios)
    n_all = sum(len(s) for s in facts.scenarios)
    text = f"**Human drivers**: SUMO's IDM ({READINGS_DOC} R11)"
    if idm:
        text += " with this sweep's `idm` parameters " + ", ".join(f"{k} {_show(v)}" for k, v in idm.items())
    text += (f"; {n_h} of the {n_all} follower positions of the {len(facts.scenarios)} scenarios are "
             "human-driven.")
    return text + hand_notes("humans", facts)


def reasons(facts: ReportFacts, collisions: dict[str, Any], stats: dict[str, Any]) -> list[str]:
    """The bullets on where the differences from the paper may come from (reasons that do not apply left out)."""
    out: Sequence[str | None] = (policy_reason(facts, collisions), data_reason(facts), readings_reason(facts),
                                 statistics_reason(facts, stats), humans_reason(facts))
    return [x for x in out if x]
