"""The report's Markdown: one function per section, each writing its lines from a :class:`ReportData`.

:func:`render` puts the sections together: the generated summary (:mod:`~akhcfs_sumo.report.summary`: the best
controller per metric here, and where the paper differs), then in the paper's order what ran, Table 3, Tables 4-6,
Figures 3-11, Case 1 (Fig. 12), Case 2 (Fig. 13), string stability, time-headway error, energy and stress events
beyond the paper, the differences from the paper (ending with where they may come from, written from the sweep's
records: :mod:`~akhcfs_sumo.report.reasons`) and the provenance. A sweep of stress events only has none of the
paper's tables and figures to show: its report (:data:`STRESS_ONLY_SECTIONS`) opens with a summary of the stress
events, then what ran, the stress section and the provenance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from akhcfs_sumo.markdown import cell, md_table
from akhcfs_sumo.provenance import code_version
from akhcfs_sumo.report.differences import differences
from akhcfs_sumo.report.facts import ReportFacts
from akhcfs_sumo.report.paper import METRICS, PAPER_COLLISIONS, PAPER_STATS, STAT_NAMES, name_of
from akhcfs_sumo.report.reasons import reasons
from akhcfs_sumo.report.summary import stress_summary_lines, summary_lines
from akhcfs_sumo.report.tables import truthy


@dataclass(frozen=True)
class ReportData:
    """Everything the report's text is written from: the sweep's tables and the tables computed from them."""

    manifest: dict[str, Any]
    """the sweep's ``sweep.json``"""
    tables: dict[str, Any]
    """the sweep folder's tables (:func:`~akhcfs_sumo.sweep.results.load_tables`)"""
    controllers: list[str]
    """the sweep's controllers, in its order"""
    scenarios: list[str]
    """the sweep's scenarios"""
    n_events: int
    """recorded events that ran"""
    collisions: dict[str, Any]
    """Table 3 (:func:`~akhcfs_sumo.report.tables.collision_tables`)"""
    stats: dict[str, Any]
    """Tables 4-6 (:func:`~akhcfs_sumo.report.tables.stats_tables`)"""
    jerk: dict[str, Any]
    """AVs above the comfort limit (:func:`~akhcfs_sumo.report.tables.jerk_counts`)"""
    ttc_hist: dict[str, list[int]]
    """Fig. 3's counts per controller"""
    case1: dict[str, Any]
    """Fig. 12's choice (:func:`~akhcfs_sumo.report.tables.choose_case1`)"""
    case1_detail: dict[str, Any] | None
    """what Fig. 12 drew, per controller, one step before the contact (None without the figure)"""
    case2: dict[str, Any] | None
    """the Case-2 event of the sweep (None without recorded events)"""
    n_fig13: int
    """curves drawn in Fig. 13"""
    string_stability: dict[str, Any]
    """:func:`~akhcfs_sumo.report.tables.string_stability_tables`"""
    energy: dict[str, Any]
    """:func:`~akhcfs_sumo.report.tables.energy_tables`"""
    stress: dict[str, Any]
    """:func:`~akhcfs_sumo.report.tables.stress_tables`"""
    figures: dict[str, Path]
    """the figures drawn, by name (fig3 ... fig13, string_stability)"""
    out: Path
    """the folder of ``report.md`` (figure links are relative to it)"""
    headway: dict[str, Any] | None = None
    """the AVs' time-headway error (:func:`~akhcfs_sumo.report.tables.headway_tables`; None: not computed)"""
    facts: ReportFacts | None = None
    """the sweep's records the prose is written from (:func:`~akhcfs_sumo.report.facts.gather_facts`; None: the
    differences end without their reasons)"""
    rendered_by: str | None = None
    """the code version that renders the report (None: :func:`~akhcfs_sumo.provenance.code_version` now)"""
    transient: dict[str, Any] | None = None
    """the start-up transient's shares (:func:`~akhcfs_sumo.report.tables.transient_tables`; None: not computed)"""


def _rel(p: Path, base: Path) -> str:
    """``p`` relative to ``base`` where it lies below it, else as it is."""
    try:
        return str(p.relative_to(base))
    except ValueError:
        return str(p)


def _img(rd: ReportData, key: str, caption: str) -> list[str]:
    """The lines of a figure with its caption (none if the figure was not drawn)."""
    if key not in rd.figures:
        return []
    return [f"![{key}]({_rel(rd.figures[key], rd.out)})", "", f"*{caption}*", ""]


def _paper_beside(metric: str, stats: dict[str, Any], controllers: Sequence[str], key: str = "av") -> str:
    """A Table 4-6 with our five numbers and the paper's side by side."""
    header = ["statistic"]
    for c in controllers:
        header.append(f"{name_of(c)} (here)")
        if c in PAPER_STATS[metric]:
            header.append(f"{name_of(c)} (paper)")
    rows = []
    for i, s in enumerate(STAT_NAMES):
        r: list[Any] = [s]
        for c in controllers:
            r.append(stats[metric][key][c][i])
            if c in PAPER_STATS[metric]:
                r.append(PAPER_STATS[metric][c][i])
        rows.append(r)
    n_key = "n_av" if key == "av" else "n_all"
    r = ["vehicles"]
    for c in controllers:
        r.append(f"{stats[metric][n_key][c]} of {stats[metric][n_key + '_total'][c]}")
        if c in PAPER_STATS[metric]:
            r.append("-")
    rows.append(r)
    return md_table(header, rows)


def _verdict(stress: dict[str, Any], event_id: str, controllers: Sequence[str]) -> str:
    """'yes' / 'no' when every controller's configuration agrees, else the verdict per controller."""
    v = {c: stress["event_avoidable"].get(c, {}).get(event_id) for c in controllers}
    vals = {x for x in v.values() if x is not None}
    if len(vals) == 1:
        return "yes" if vals.pop() else "no"
    return ", ".join(f"{name_of(c)}: {'yes' if x else 'no'}" for c, x in v.items() if x is not None)


def _hybrid_worse(hw: dict[str, Any]) -> list[str]:
    """The list of avoidable-event runs where the hybrid collides and a base controller alone does not."""
    if not hw.get("checked"):
        return []
    bases = " or ".join(name_of(b) for b in hw["bases"])
    head = (f"Runs on avoidable events where {name_of(hw['hybrid'])} collides and {bases} alone does not "
            f"(paired on event, scenario and seed; {hw['pairs']} pairs): **{len(hw['rows'])}**.")
    if not hw["rows"]:
        return [head, ""]
    rows = [[r["event_id"], r["scenario"], r["seed"], r["collision_step"], r["collision_follower"],
             ", ".join(name_of(b) for b in r["no_collision"])] for r in hw["rows"]]
    return [head, "", md_table(["event", "scenario", "seed", "collision step", "colliding follower",
                                "no collision with"], rows), ""]


def _title(rd: ReportData) -> list[str]:
    """The report's title."""
    return [f"# Evaluation report: {', '.join(name_of(c) for c in rd.controllers)}", ""]


def _summary(rd: ReportData) -> list[str]:
    """The generated summary: the best controller per metric here, and where the paper differs."""
    return summary_lines(rd.controllers, rd.collisions, rd.stats, rd.headway, rd.n_events, len(rd.scenarios),
                         rd.manifest.get("max_steps"))


def _header(rd: ReportData) -> list[str]:
    """The paragraph saying what ran."""
    man, data, scs, n_events = rd.manifest, rd.tables, rd.scenarios, rd.n_events
    s = man.get("summary", {})
    L: list[str] = []
    L += ["## What ran", "",
          f"Sweep status: **{man.get('status', '?')}**; {s.get('n_ok', '?')} of {s.get('n_tasks', '?')} runs "
          f"finished, {s.get('n_failed', 0)} failed"
          + (f" (see `failed.csv`: {', '.join(sorted(set(data['failed']['reason'].astype(str))))[:300]})"
             if len(data["failed"]) else "") + ".", "",
          (f"Recorded events: {n_events} ({man.get('data', {}).get('split', '?')} split of "
           f"`{man.get('data', {}).get('data', '?')}`)" if n_events else "Recorded events: none (stress events only)")
          + f", {len(scs)} scenarios, seeds "
          f"{', '.join(str(x) for x in man['seeds'])}: {len(data['runs'])} runs in all "
          f"({int(data['runs']['steps'].sum()) if len(data['runs']) else 0:,} simulation steps; the paper: "
          "4,157,745 per controller). "
          + ("The paper's tables and figures below use the recorded events only; the stress events are reported "
             "apart. Per-vehicle statistics are over the **AVs** (the vehicles the controllers drive) unless a table "
             "says 'all followers'." if n_events else
             "Without recorded events there are none of the paper's tables and figures; the stress events follow.")
          + (f" **Every run was cut at {man['max_steps']} steps** (`--max-steps`): not the paper's evaluation."
             if man.get("max_steps") else ""), ""]
    return L


def _table3(rd: ReportData) -> list[str]:
    """Table 3: collisions per controller, by follower position and by scenario."""
    ctl, scs, col = rd.controllers, rd.scenarios, rd.collisions
    L: list[str] = []
    L += ["## Table 3: collisions", ""]
    hdr = ["", *[name_of(c) for c in ctl]]
    rows: list[list[Any]] = [["collisions (here)", *[col["total"][c] for c in ctl]],
                             ["runs (here)", *[col["runs"][c] for c in ctl]],
                             ["collisions (paper)", *[PAPER_COLLISIONS.get(c, "-") if c in PAPER_COLLISIONS else "-"
                                                      for c in ctl]]]
    L += [md_table(hdr, rows, 0), "",
          "A collision ends a run, so each run has at most one. The paper found every collision at the fourth "
          "vehicle (none in 3-follower scenarios).", ""]
    if col["positions"]:
        L += ["By follower position of the colliding vehicle:", "",
              md_table(["follower", *[name_of(c) for c in ctl]],
                       [[p, *[col["by_position"][c][p] for c in ctl]] for p in col["positions"]], 0), ""]
    sc_rows = [[sc, *[col["by_scenario"][c][sc] for c in ctl]] for sc in scs
               if any(col["by_scenario"][c][sc] for c in ctl)]
    if sc_rows:
        L += ["By scenario (scenarios without any collision omitted):", "",
              md_table(["scenario", *[name_of(c) for c in ctl]], sc_rows, 0), ""]
    return L


def _tables_4_6(rd: ReportData) -> list[str]:
    """Tables 4-6 beside the paper's numbers, over the AVs and over all followers; AVs above 2 m/s^3."""
    ctl, stats, jerk = rd.controllers, rd.stats, rd.jerk
    L: list[str] = []
    for m, (title, unit, tab) in METRICS.items():
        L += [f"## Table {tab}: {title} [{unit}]", "",
              f"Per AV: the mean over its run of {'TTC (Eq. 12) over the steps with 0 <= TTC <= 2.7 s' if m == 'mean_ttc' else title}; "  # noqa: E501
              "then minimum, Q1, median, Q3, maximum over the AVs.", "",
              _paper_beside(m, stats, ctl), ""]
        if m == "mean_ttc":
            L += ["AVs never in the TTC range are excluded: " + ", ".join(
                f"{name_of(c)} {stats[m]['n_av_total'][c] - stats[m]['n_av'][c]} of {stats[m]['n_av_total'][c]}"
                for c in ctl) + ".", ""]
        L += ["All followers (AVs and human drivers):", "",
              md_table(["statistic", *[name_of(c) for c in ctl]],
                       [[STAT_NAMES[i], *[stats[m]["all"][c][i] for c in ctl]] for i in range(5)]
                       + [["vehicles", *[f"{stats[m]['n_all'][c]} of {stats[m]['n_all_total'][c]}" for c in ctl]]]),
              ""]
    L += ["AVs whose mean |jerk| is above the 2 m/s^3 comfort limit (the count of Fig. 6's last bar):", "",
          md_table(["", *[name_of(c) for c in ctl]],
                   [["mean |jerk| > 2 m/s^3", *[jerk[c]["mean_above"] for c in ctl]],
                    ["AVs", *[jerk[c]["n"] for c in ctl]]], 0), ""]
    return L


def _figures_3_11(rd: ReportData) -> list[str]:
    """Figures 3-11 with their captions and the counts of Fig. 3."""
    ctl, ttc_hist = rd.controllers, rd.ttc_hist
    L: list[str] = []
    L += ["## Figures 3-11", ""]
    L += _img(rd, "fig3",
              "Fig. 3. Number of following vehicles (AVs) whose mean TTC lies in 0-2.7 s, per 0.3 s interval of "
              "the mean TTC, per controller.")
    L += _img(rd, "fig4",
              "Fig. 4. Box plot of the mean TTC values within 0-2.7 s per controller (whiskers: min and max; "
              "the five numbers are Table 4).")
    L += _img(rd, "fig5",
              "Fig. 5. Number of following vehicles (AVs) whose mean TTC lies in 0-2.7 s, per 1 m/s interval of "
              "the leading vehicle's mean speed.")
    L += _img(rd, "fig6",
              "Fig. 6. Number of following vehicles (AVs) per interval of the mean |jerk| (the last bar: 2 m/s^3 "
              "and above).")
    L += _img(rd, "fig7", "Fig. 7. Box plot of the mean |jerk| per controller (Table 5).")
    L += _img(rd, "fig8",
              "Fig. 8. Mean of the AVs' mean |jerk| per 1 m/s interval of the leading vehicle's mean speed.")
    L += _img(rd, "fig9", "Fig. 9. Number of following vehicles (AVs) per 1 m/s interval of their mean speed.")
    L += _img(rd, "fig10", "Fig. 10. Box plot of the mean speed per controller (Table 6).")
    L += _img(rd, "fig11",
              "Fig. 11. Mean of the AVs' mean speed per 1 m/s interval of the leading vehicle's mean speed.")
    if ttc_hist:
        edges = [f"{0.3 * i:.1f}-{0.3 * (i + 1):.1f}" for i in range(9)]
        L += ["Counts of Fig. 3:", "", md_table(["mean TTC [s]", *[name_of(c) for c in ctl]],
                                               [[e, *[ttc_hist[c][i] for c in ctl]] for i, e in enumerate(edges)], 0),
              ""]
    return L


def _case1(rd: ReportData) -> list[str]:
    """Case 1 (Fig. 12): a collision beside the other controller at the same steps."""
    ctl, case1, case1_detail = rd.controllers, rd.case1, rd.case1_detail
    L: list[str] = []
    L += ["## Case 1 (Fig. 12): a collision beside the other controller at the same steps", ""]
    if case1["status"] == "none":
        L += ["No controller had a collision on the recorded events, so there is no Case 1 here (the paper's HCFS "
              "had one, at timestep 479).", ""]
    else:
        who, partner, r = case1["controller"], case1.get("partner"), case1["run"]
        note = "" if who == "hcfs" else (f" HCFS had no collision here, so the case is {name_of(who)}'s."
                                         if "hcfs" in ctl else f" HCFS is not in this sweep; the case is "
                                                               f"{name_of(who)}'s.")
        L += [f"{name_of(who)} collides in scenario {r['scenario']} on event `{r['event_id']}` (seed {r['seed']}): "
              f"follower {int(r['collision_follower'])} hits its predecessor at timestep {int(r['collision_step'])}."
              + note, ""]
        if case1_detail:
            d = case1_detail.get(name_of(who), {})
            L += [f"One step before the contact (timestep {d.get('step')}): clear distance {cell(d.get('gap'))} m, "
                  f"front vehicle {cell(d.get('v_front'))} m/s, ego {cell(d.get('v_ego'))} m/s, ego acceleration "
                  f"{cell(d.get('a_ego'))} m/s^2. "
                  + (f"Full braking (-a_bound through the lag) from the actual state would still have avoided the "
                     f"contact up to timestep {case1_detail['last_avoidable_step']}; from the next timestep on it "
                     "was unavoidable."
                     if case1_detail.get("last_avoidable_step") is not None else
                     "Full braking from the actual state could not avoid the contact from any of the 200 timesteps "
                     "before it."), ""]
            if partner and name_of(partner) in case1_detail:
                p = case1_detail[name_of(partner)]
                comp = case1.get("companion") or {}
                L += [f"{name_of(partner)} at the same timesteps: clear distance {cell(p.get('gap'))} m, front "
                      f"{cell(p.get('v_front'))} m/s, ego {cell(p.get('v_ego'))} m/s, acceleration "
                      f"{cell(p.get('a_ego'))} m/s^2; "
                      + ("it collides too in this window." if truthy(comp.get("collision")) and
                         int(comp.get("collision_step", -1)) <= int(r["collision_step"]) else "no collision."), ""]
            L += _img(rd, "fig12",
                      f"Fig. 12. Clear distance, speed and acceleration around the collision of {name_of(who)} "
                      f"(left) and of {name_of(partner) if partner else '-'} (right) at the same timesteps; dashed: "
                      "the front vehicle, solid: the ego (the colliding follower); dotted red: the collision "
                      "timestep.")
        else:
            L += ["(The collision record or its companion window is missing; rerun the sweep to complete it.)", ""]
    return L


def _case2(rd: ReportData) -> list[str]:
    """Case 2 (Fig. 13): the representative event and the last follower's speed in every scenario."""
    ctl, case2, n13 = rd.controllers, rd.case2, rd.n_fig13
    L: list[str] = []
    L += ["## Case 2 (Fig. 13): the last follower's speed in every scenario", ""]
    if case2:
        L += [f"Representative event `{case2['event_id']}`, chosen by the paper's rule (`akhcfs_sumo.sweep."
              f"case2_event`): the {case2['n_events']} recorded events fall into {case2['n_mean_bins']} 1-m/s groups "
              f"of the leader's mean speed; the largest has {case2['n_in_mean_bin']} events "
              f"({case2['mean_bin'][0]:g}-{case2['mean_bin'][1]:g} m/s; the paper: 13 groups, 86 events at 12-13 "
              f"m/s). Within it, {case2['n_min_bins']} groups by minimum speed (largest {case2['n_in_min_bin']} at "
              f"{case2['min_bin'][0]:g}-{case2['min_bin'][1]:g} m/s; paper 9, 27 at 5-6) and {case2['n_max_bins']} "
              f"by maximum speed (largest {case2['n_in_max_bin']} at {case2['max_bin'][0]:g}-"
              f"{case2['max_bin'][1]:g} m/s; paper 11, 20 at 22-23). Of the {case2['n_candidates']} events in both "
              f"modal groups{' (none: the modal minimum-speed group instead)' if case2['fallback'] else ''}, the "
              f"one with the largest minimum and then maximum speed: mean {case2['mean_speed']:.2f}, min "
              f"{case2['min_speed']:.2f}, max {case2['max_speed']:.2f} m/s.", ""]
        L += _img(rd, "fig13",
                  "Fig. 13. Speed of the last following vehicle in Case 2 under every mixed-traffic scenario. (a) "
                  "the leading vehicle; (b)-(p) the last follower per scenario (A: autonomous, H: human; e.g. (H, "
                  "A, A, A): the first follower is human). Yellow: the leading vehicle; blue TD3, green HCFS, red "
                  "AK-HCFS" + (", purple CACC" if "cacc" in ctl else "") + f". {n13} curves drawn.")
    else:
        L += ["No recorded events in this sweep.", ""]
    return L


def _string_stability(rd: ReportData) -> list[str]:
    """Beyond the paper: string stability by position, kind and scenario."""
    ctl, scs, ss = rd.controllers, rd.scenarios, rd.string_stability
    L: list[str] = []
    L += ["## Beyond the paper: string stability", "",
          "Per follower i, with the mean removed from each speed trace, the ratio ||v_i - mean||_2 / ||v_{i-1} - "
          "mean||_2 (the ratio of the standard deviations) of its speed disturbance to its predecessor's (the head "
          "for follower 1): <= 1 damps the disturbance vehicle to vehicle (string stable), > 1 amplifies it. "
          "Median and share of vehicles above 1 (all followers):", "",
          md_table(["follower", *[f"{name_of(c)} median" for c in ctl], *[f"{name_of(c)} share > 1" for c in ctl]],
                   [[p, *[ss["by_position"][c][p]["median_l2"] for c in ctl],
                     *[ss["by_position"][c][p]["share_l2_above_1"] for c in ctl]] for p in ss["positions"]], 3), "",
          "By kind of the vehicle (A: AV, H: human driver), median ratio (share > 1):", "",
          md_table(["kind", *[name_of(c) for c in ctl]],
                   [[k, *[f"{cell(ss['by_kind'][c][k]['median_l2'], 3)} "
                          f"({cell(ss['by_kind'][c][k]['share_l2_above_1'], 2)})" for c in ctl]] for k in ("A", "H")]),
          "",
          "Per scenario, median over events of the platoon ratio ||v_last - mean|| / ||v_head - mean||:", "",
          md_table(["scenario", *[name_of(c) for c in ctl]], [[sc, *[ss["by_scenario"][c][sc] for c in ctl]]
                                                              for sc in scs], 3), ""]
    L += _img(rd, "string_stability", "Speed-disturbance ratio to the predecessor by follower position (boxes without "
                            "outliers; red: ratio 1).")
    return L


def _headway(rd: ReportData) -> list[str]:
    """Beyond the paper: the AVs' time-headway error, five numbers per controller."""
    if rd.headway is None:
        return []
    ctl, hw = rd.controllers, rd.headway
    return ["## Beyond the paper: time-headway error [s]", "",
            "Per AV: the mean over its run of |gap / v - t_hw| (the CACC's time headway t_hw; steps with v > 1 m/s); "
            "then minimum, Q1, median, Q3, maximum over the AVs.", "",
            md_table(["statistic", *[name_of(c) for c in ctl]],
                     [[STAT_NAMES[i], *[hw["av"][c][i] for c in ctl]] for i in range(5)]
                     + [["vehicles", *[f"{hw['n_av'][c]} of {hw['n_av_total'][c]}" for c in ctl]]]), ""]


def _share(part: float, whole: float) -> str:
    """``part of whole (pct)``, or ``0 of 0``."""
    return f"{part:g} of {whole:g}" + (f" ({100.0 * part / whole:.0f} %)" if whole else "")


def _transient(rd: ReportData) -> list[str]:
    """Beyond the paper: how much of the collisions, |jerk| and TTC-window steps the first seconds hold (R33)."""
    tr = rd.transient
    if tr is None or not tr["controllers"]:
        return []
    w, ic = tr["window_s"], tr["initial_condition"]
    rows, missing = [], []
    for c, r in tr["controllers"].items():
        for kind in ("A", "H"):
            k = r[kind]
            if not k["vehicles"]:
                continue
            if k["covered"] < k["vehicles"]:
                missing.append(f"{name_of(c)} {kind}: {k['covered']} of {k['vehicles']}")
            rows.append([name_of(c), kind, _share(r["collisions_start"], r["collisions"]) if kind == "A" else "",
                         k["jerk_share"], k["ttc_share"], k["ttc_steps"], k["time_share"]])
    L = ["## Beyond the paper: the start-up transient", "",
         f"The first {w:g} s of every run (steps k < {tr['window_steps']}; the window was fixed before any share was "
         f"computed). Initial condition: `sim.initial_condition: {ic}` (docs/paper_readings.md R4, R33). Per "
         "controller: its runs' collisions at a step inside the window; per vehicle kind (A: AV, H: human "
         "driver), the window's share of the summed |jerk| and of the steps with 0 <= TTC <= 2.7 s, beside the "
         "window's share of all transitions (what a uniform spread would give).", "",
         md_table(["controller", "kind", "collisions in the window", "jerk share", "TTC-step share",
                   "TTC steps", "transitions share"], rows, 3), ""]
    if tr.get("events"):
        L += [f"{tr['manoeuvre_in_window']} of these {tr['events']} stress events start their manoeuvre inside the "
              "window (the brakings, waves and drops at step 0): there the window holds the manoeuvre as well as the "
              "start-up transient.", ""]
    if missing:
        L += ["Follower rows without the window's columns (their records predate them; left out of the shares): "
              + "; ".join(missing) + ".", ""]
    return L


def _energy(rd: ReportData) -> list[str]:
    """Beyond the paper: SUMO's fuel and CO2 per vehicle-km."""
    data, ctl, scs, energy = rd.tables, rd.controllers, rd.scenarios, rd.energy
    L: list[str] = []
    ec = next((x for x in data["runs"].get("emission_class", []) if isinstance(x, str) and x), "")
    if rd.manifest.get("energy") is False:
        return ["## Beyond the paper: energy", "",
                "Not recorded: the sweep ran with `--no-energy` (SUMO's fuel and CO2 were not read).", ""]
    L += ["## Beyond the paper: energy", "",
          f"SUMO's emission model ({ec or 'the vTypes default'}) integrated over each run; per vehicle-km = total "
          "mg over total m (= g/km). Runs that end in a collision count up to the contact.", "",
          md_table(["controller", "AV fuel [g/km]", "AV CO2 [g/km]", "human fuel [g/km]", "all fuel [g/km]",
                    "all CO2 [g/km]", "vehicle-km"],
                   [[name_of(c), energy["overall"][c]["A"][0], energy["overall"][c]["A"][1],
                     energy["overall"][c]["H"][0], energy["overall"][c]["all"][0], energy["overall"][c]["all"][1],
                     energy["overall"][c]["all"][2]] for c in ctl], 2), "",
          "Fuel of all followers per scenario [g/km]:", "",
          md_table(["scenario", *[name_of(c) for c in ctl]],
                   [[sc, *[energy["by_scenario"][c][sc][0] for c in ctl]] for sc in scs], 2), ""]
    return L


def _stress(rd: ReportData) -> list[str]:
    """Beyond the paper: collisions on avoidable and on unavoidable stress events."""
    ctl, stress = rd.controllers, rd.stress
    L: list[str] = []
    L += ["## Beyond the paper: stress events", ""]
    if stress.get("events"):
        L += ["Synthetic leader manoeuvres (`akhcfs_sumo.stress`): emergency braking to a stop, stop-and-go waves, "
              "sudden speed drops, each from the paper's initial condition at step 0; and, after 30 s at constant "
              "speed, hard stops, cut-outs (the gap jumps by 20-80 m to a slower leader) and cut-ins (a vehicle "
              "enters at 0.3-0.6 s headway). An event is **avoidable** when an AV bounded at a_bound with the lag "
              "of Eq. (22), right behind the head, in the steady state the platoon starts from (the head's speed, "
              "0.6 s headway) until the manoeuvre's onset, avoids contact by braking fully from the onset (exact; "
              "full braking is the best case, so otherwise no admissible command avoids it).",
              "", md_table(["controller", "runs on avoidable events", "collisions", "runs on unavoidable events",
                            "collisions", "colliding vehicle could have avoided it", "could not"],
                           [[name_of(c), *[stress["per_controller"][c][k] for k in
                                           ("runs_avoidable", "collisions_avoidable", "runs_unavoidable",
                                            "collisions_unavoidable", "colliding_vehicle_could_avoid",
                                            "colliding_vehicle_could_not")]] for c in ctl], 0), "",
              "'Could have avoided it' is the colliding vehicle's own check: full braking from the onset against its "
              "predecessor's actual trajectory (follower 1: the check above; later followers: from their actual "
              "state at the onset, against the run's trace, then the hardest physical stop after the contact).", "",
              *[line for hw in stress.get("hybrid_worse", []) for line in _hybrid_worse(hw)],
              "Collisions per event (out of the runs of all scenarios):", "",
              md_table(["event", "avoidable", *[name_of(c) for c in ctl]],
                       [[e, _verdict(stress, e, ctl),
                         *[f"{stress['per_event'][c][e][0]}/{stress['per_event'][c][e][1]}" for c in ctl]]
                        for e in stress["events"]]), ""]
    else:
        L += ["No stress events in this sweep (run `akhcfs evaluate --stress`).", ""]
    return L


def _differences(rd: ReportData) -> list[str]:
    """The differences from the paper, generated from the numbers, and where they may come from."""
    ctl, n_events, col = rd.controllers, rd.n_events, rd.collisions
    stats, jerk, ttc_hist = rd.stats, rd.jerk, rd.ttc_hist
    L: list[str] = []
    L += ["## Differences from the paper", "", "Generated from the numbers above:", ""]
    L += [f"- {x}" for x in differences(ctl, col, stats, jerk, ttc_hist, n_events)]
    why = reasons(rd.facts, col, stats) if rd.facts is not None else []
    if why:
        L += ["", "Where they may come from, each written from this sweep's records (the policy's training record, "
              "the events' catalogue, the configurations; hand-written sentences are labelled and dated; nothing "
              "here was tuned to match the paper):", ""]
        L += [f"- {x}" for x in why]
    L += [""]
    return L


def _stress_summary(rd: ReportData) -> list[str]:
    """The summary of a stress-only report: collisions on avoidable and unavoidable stress events."""
    return stress_summary_lines(rd.controllers, rd.stress, len(rd.scenarios))


def _provenance(rd: ReportData) -> list[str]:
    """Config hashes, seeds, data, code versions, packages, machine, backend."""
    man, data, ctl, scs = rd.manifest, rd.tables, rd.controllers, rd.scenarios
    L: list[str] = []
    tim = data.get("timings")
    code_versions = sorted(set(tim["code_version"].dropna().astype(str))) if tim is not None and len(tim) and \
        "code_version" in tim else []
    mach = man.get("machine", {})
    L += ["## Provenance", "",
          "- config hashes: " + ", ".join(f"{name_of(c)} `{man['config_hash'][c]}`" for c in ctl),
          f"- seeds: {', '.join(str(x) for x in man['seeds'])}; scenarios: {', '.join(scs)}",
          f"- data: `{man.get('data', {}).get('data', '-')}`, version `{man.get('data', {}).get('data_version', '-')}`"
          f", split {man.get('data', {}).get('split', '-')}; {man.get('n_ngsim_events', 0)} recorded + "
          f"{man.get('n_stress_events', 0)} stress events",
          f"- code: sweep started at `{man.get('code_version')}`; runs recorded by "
          + (", ".join(f"`{v}`" for v in code_versions) or "-")
          + (" (**more than one code version**: the runs do not all come from the same code)"
             if len(code_versions) > 1 else ""),
          "- versions: " + ", ".join(f"{k} {v}" for k, v in man.get("versions", {}).items()),
          f"- machine: {mach.get('cpu', '?')}, {mach.get('cores', '?')} cores, {mach.get('memory_gib', '?')} GiB, "
          f"{mach.get('os', '?')}; backend {man.get('backend')} with {man.get('workers')} workers",
          f"- sweep: started {man.get('started')}, finished {man.get('finished', '-')}; max_steps "
          f"{man.get('max_steps') or 'none'}",
          f"- report: rendered by `{rd.rendered_by or code_version()}` from the sweep's tables", ""]
    return L


SECTIONS = (_title, _summary, _header, _table3, _tables_4_6, _figures_3_11, _case1, _case2, _string_stability,
            _headway, _transient, _energy, _stress, _differences, _provenance)
"""The report's sections, in order."""

STRESS_ONLY_SECTIONS = (_title, _stress_summary, _header, _stress, _transient, _provenance)
"""The sections of a report without recorded events (stress events only): nothing of the paper's to show."""


def render(rd: ReportData) -> str:
    """The Markdown text of the report."""
    lines: list[str] = []
    for section in SECTIONS if rd.n_events else STRESS_ONLY_SECTIONS:
        lines += section(rd)
    return "\n".join(lines)
