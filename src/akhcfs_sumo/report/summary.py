"""The report's opening summary: which controller is best on which metric here, and where the paper differs.

Every sentence is built from the numbers of the report's tables (nothing is typed by hand): per criterion of
:data:`CRITERIA` (collisions, Table 3; the AVs' medians of Tables 4-6; the AVs' median time-headway error, beyond
the paper) the controllers ranked best first, ties at the printed precision named together; then, among the
paper's controllers that ran here, whether the best here is the paper's best (:data:`~akhcfs_sumo.report.paper.
PAPER_COLLISIONS`, :data:`~akhcfs_sumo.report.paper.PAPER_STATS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from akhcfs_sumo.report.paper import PAPER_COLLISIONS, PAPER_SCENARIOS, PAPER_STATS, PAPER_TEST_EVENTS, name_of


@dataclass(frozen=True)
class Criterion:
    """One line of the summary: a quantity per controller and which way is better."""

    key: str
    """``collisions``, a Table 4-6 metric (``mean_ttc``, ``mean_abs_jerk``, ``mean_speed``) or ``thw_error``"""
    title: str
    """what the bullet is about, capitalised"""
    source: str
    """where the numbers are in the report"""
    best: str
    """the best end in words (``fewest collisions``, ``lowest median``, ...)"""
    lower_is_better: bool
    unit: str
    nd: int
    """decimals printed (values equal at this precision are a tie)"""


CRITERIA = (
    Criterion("collisions", "Collisions", "Table 3", "fewest collisions", True, "", 0),
    Criterion("mean_ttc", "Mean TTC within 0-2.7 s", "Table 4, median over the AVs", "highest median", False, "s",
              4),
    Criterion("mean_abs_jerk", "Mean |jerk|", "Table 5, median over the AVs", "lowest median", True, "m/s^3", 4),
    Criterion("mean_speed", "Mean speed", "Table 6, median over the AVs", "highest median", False, "m/s", 4),
    Criterion("thw_error", "Time-headway error", "mean |gap / v - t_hw| per AV, median over the AVs",
              "lowest median", True, "s", 4),
)
"""The summary's criteria, in order."""

PAPER_CONTROLLERS = ("td3", "hcfs", "akhcfs")
"""The controllers the paper evaluates (the ones it has numbers for)."""


def values_here(controllers: Sequence[str], collisions: Mapping[str, Any], stats: Mapping[str, Any],
                headway: Mapping[str, Any] | None) -> dict[str, dict[str, float]]:
    """Criterion key -> controller -> the number here (NaN where there is none)."""
    out: dict[str, dict[str, float]] = {"collisions": {c: float(collisions["total"][c]) for c in controllers}}
    for m in ("mean_ttc", "mean_abs_jerk", "mean_speed"):
        out[m] = {c: float(stats[m]["av"][c][2]) for c in controllers}
    if headway is not None:
        out["thw_error"] = {c: float(headway["av"][c][2]) for c in controllers}
    return out


def values_paper() -> dict[str, dict[str, float]]:
    """Criterion key -> controller -> the paper's number (Table 3's collisions, Tables 4-6's medians)."""
    out: dict[str, dict[str, float]] = {"collisions": {c: float(n) for c, n in PAPER_COLLISIONS.items()}}
    for m, per in PAPER_STATS.items():
        out[m] = {c: float(v[2]) for c, v in per.items()}
    return out


def ranked(values: Mapping[str, float], lower_is_better: bool, nd: int) -> list[list[str]]:
    """The controllers with a finite value, best first, grouped by ties at ``nd`` decimals (in the given order)."""
    finite = {c: round(v, nd) for c, v in values.items() if math.isfinite(v)}
    levels = sorted(set(finite.values()), reverse=not lower_is_better)
    return [[c for c in values if finite.get(c) == lev] for lev in levels]


def _num(v: float, nd: int) -> str:
    """A value as the tables print it."""
    return str(round(v)) if nd == 0 else f"{v:.{nd}f}"


def _names(cs: Sequence[str]) -> str:
    """``A``, ``A and B``, ``A, B and C`` in display names."""
    n = [name_of(c) for c in cs]
    return n[0] if len(n) == 1 else ", ".join(n[:-1]) + " and " + n[-1]


def _values(cs: Sequence[str], values: Mapping[str, float], nd: int) -> str:
    """``TD3 0.7238, HCFS 0.7488`` (``-`` for a missing value)."""
    return ", ".join(f"{name_of(c)} {_num(values[c], nd) if math.isfinite(values[c]) else '-'}" for c in cs)


def best_here_line(cr: Criterion, values: Mapping[str, float], runs: Mapping[str, int] | None = None,
                   note: str = "") -> str:
    """The bullet saying which controller is best on ``cr`` here, with every controller's number.

    ``runs``: the runs per controller (said at the end); ``note``: a sentence added at the end.
    """
    groups = ranked(values, cr.lower_is_better, cr.nd)
    unit = f" {cr.unit}" if cr.unit else ""
    missing = [c for c in values if not math.isfinite(values[c])]
    tail = (f" No value for {_names(missing)}." if missing else "") + (f" {note}" if note else "")
    if runs is not None:
        counts = set(runs.values())
        tail = (f" Runs: {counts.pop()} per controller." if len(counts) == 1 else
                " Runs: " + ", ".join(f"{name_of(c)} {n}" for c, n in runs.items()) + ".") + tail
    head = f"- **{cr.title}** ({cr.source}; {cr.best} is best): "
    if not groups:
        return head + "no controller has a value." + tail
    if len(groups) == 1 and len(groups[0]) > 1:
        return head + f"no difference, every controller has {_num(values[groups[0][0]], cr.nd)}{unit}." + tail
    top = groups[0]
    each = " each" if len(top) > 1 else ""
    rest = [c for g in groups[1:] for c in g]
    then = f"; then {_values(rest, values, cr.nd)}" if rest else ""
    return head + f"{_names(top)} {_num(values[top[0]], cr.nd)}{unit}{each}{then}." + tail


def paper_line(cr: Criterion, here: Mapping[str, float], paper: Mapping[str, float], compared: Sequence[str]) -> str:
    """The bullet comparing the best of the paper's controllers here with the paper's best on ``cr``."""
    h = {c: here[c] for c in compared}
    p = {c: paper[c] for c in compared}
    best_h = (ranked(h, cr.lower_is_better, cr.nd) or [[]])[0]
    best_p = (ranked(p, cr.lower_is_better, cr.nd) or [[]])[0]
    what = cr.best if cr.key == "collisions" else f"{cr.best} {cr.title[0].lower() + cr.title[1:]}"
    verb_h = "has" if len(best_h) == 1 else "share"
    numbers = f"here {_values(compared, h, cr.nd)}; the paper {_values(compared, p, cr.nd)}"
    if not best_h:
        return f"- **{cr.title}**: no value here to compare ({numbers})."
    if set(best_h) == set(best_p):
        return f"- **{cr.title}**: as in the paper, {_names(best_h)} {verb_h} the {what} ({numbers})."
    verb_p = "has" if len(best_p) == 1 else "share"
    return (f"- **{cr.title}**: the paper differs: here {_names(best_h)} {verb_h} the {what}, in the paper "
            f"{_names(best_p)} {verb_p} it ({numbers}).")


def summary_lines(controllers: Sequence[str], collisions: Mapping[str, Any], stats: Mapping[str, Any],
                  headway: Mapping[str, Any] | None, n_events: int, n_scenarios: int,
                  max_steps: int | None = None) -> list[str]:
    """The Markdown lines of the summary (a heading, the best per criterion here, the comparison with the paper)."""
    here = values_here(controllers, collisions, stats, headway)
    paper = values_paper()
    L = ["## Summary", ""]
    if not n_events:
        return [*L, "No recorded events ran, so there is nothing to rank (stress events only; see the end of the "
                    "report).", ""]
    cut = f" Every run was cut at {max_steps} steps, so these are not the paper's conditions." if max_steps else ""
    L += [f"Best here, over the AVs of {n_events} recorded events in {n_scenarios} scenarios "
          f"(from the tables below):{cut}", ""]
    ttc = stats["mean_ttc"]
    in_range = ("AVs with a mean TTC in the range (fewer is safer, Fig. 3): " + ", ".join(
        f"{name_of(c)} {ttc['n_av'][c]} of {ttc['n_av_total'][c]}" for c in controllers) + ".") \
        if "n_av" in ttc and "n_av_total" in ttc else ""
    for cr in CRITERIA:
        if cr.key in here:
            runs = dict(collisions["runs"]) if cr.key == "collisions" else None
            L.append(best_here_line(cr, here[cr.key], runs, in_range if cr.key == "mean_ttc" else ""))
    compared = [c for c in PAPER_CONTROLLERS if c in controllers]
    L += ["", f"Against the paper ({PAPER_TEST_EVENTS} test events x {PAPER_SCENARIOS} scenarios), among "
          + (f"its controllers that ran here ({_names(compared)}):" if compared else "its controllers:"), ""]
    if len(compared) < 2:
        what = f"only {_names(compared)} of them ran here" if compared else \
            f"none of them ({_names(PAPER_CONTROLLERS)}) ran here"
        L.append(f"- nothing to rank against the paper: {what}.")
    else:
        L += [paper_line(cr, here[cr.key], paper[cr.key], compared) for cr in CRITERIA if cr.key in paper]
    if "thw_error" in here:
        L.append("- The paper reports no time-headway error.")
    return [*L, ""]


STRESS_CRITERIA = (
    Criterion("collisions_avoidable", "Collisions on avoidable stress events", "the stress section",
              "fewest collisions", True, "", 0),
    Criterion("collisions_unavoidable", "Collisions on unavoidable stress events", "the stress section",
              "fewest collisions", True, "", 0),
)
"""The criteria of a stress-only report's summary (the paper has no stress events: nothing to set beside)."""


def stress_summary_lines(controllers: Sequence[str], stress: Mapping[str, Any], n_scenarios: int) -> list[str]:
    """The Markdown lines of a stress-only report's summary: collisions on avoidable and on unavoidable events."""
    L = ["## Summary", ""]
    per = stress.get("per_controller") or {}
    ctl = [c for c in controllers if c in per]
    if not stress.get("events") or not ctl:
        return [*L, "No recorded events and no stress events ran: nothing to report.", ""]
    L += [f"Stress events only: {len(stress['events'])} synthetic stress events in {n_scenarios} scenarios, none "
          "of the paper's recorded events, so none of its tables and figures (the paper has no stress events). "
          "An event is avoidable when full braking from the manoeuvre's onset avoids contact (the stress section "
          "below):", ""]
    for cr in STRESS_CRITERIA:
        kind = cr.key.split("_", 1)[1]
        values = {c: float(per[c][cr.key]) for c in ctl}
        L.append(best_here_line(cr, values, {c: int(per[c][f"runs_{kind}"]) for c in ctl}))
    for hw in stress.get("hybrid_worse", []):
        if hw.get("checked"):
            bases = " or ".join(name_of(b) for b in hw["bases"])
            L.append(f"- **Runs on avoidable events where {name_of(hw['hybrid'])} collides and {bases} alone does "
                     f"not**: {len(hw['rows'])} of {hw['pairs']} paired runs.")
    return [*L, ""]
