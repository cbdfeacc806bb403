"""``build_report``: a sweep folder in, ``report.md`` and ``figures/*.png`` out.

Reads the sweep's tables (:func:`~akhcfs_sumo.sweep.results.load_tables`) and records
(:func:`~akhcfs_sumo.report.facts.gather_facts`), computes the paper's tables (:mod:`~akhcfs_sumo.report.tables`),
draws the figures (:mod:`~akhcfs_sumo.report.figures`; none of the paper's without recorded events, and a figure
of an earlier report that is not drawn again is removed), writes the text (:mod:`~akhcfs_sumo.report.render`) and
checks it against the records (:func:`~akhcfs_sumo.report.claims.check_claims`) before writing it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.errors import UserError
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.provenance import check_clean_for_committed, code_version
from akhcfs_sumo.report.claims import check_claims
from akhcfs_sumo.report.facts import gather_facts
from akhcfs_sumo.report.figures import (
    figure_box,
    figure_by_leader_speed,
    figure_case1,
    figure_case2,
    figure_hist,
    figure_string_stability,
)
from akhcfs_sumo.report.render import ReportData, render
from akhcfs_sumo.report.summary import summary_lines
from akhcfs_sumo.report.tables import (
    choose_case1,
    collision_tables,
    energy_tables,
    headway_tables,
    jerk_counts,
    sim_settings,
    split_sets,
    stats_tables,
    stress_tables,
    string_stability_tables,
    transient_tables,
)
from akhcfs_sumo.stress import onset_step, stress_events
from akhcfs_sumo.sweep.results import load_tables


def _figures_3_11(res: pd.DataFrame, ctl: list[str], figs: Path) -> tuple[dict[str, Path], dict[str, Any]]:
    """Draw Figs. 3-11 (AVs of the recorded events) into ``figs``: their paths, and the numbers they show."""
    fig: dict[str, Path] = {}
    drawn: dict[str, Any] = {}
    ttc_edges = [round(0.3 * i, 1) for i in range(10)]
    fig["fig3"] = figs / "fig3_ttc_hist.png"
    drawn["ttc_hist"] = figure_hist(res, ctl, "mean_ttc", ttc_edges, fig["fig3"], "mean TTC within 0-2.7 s [s]")
    fig["fig4"] = figs / "fig4_ttc_box.png"
    figure_box(res, ctl, "mean_ttc", fig["fig4"], "mean TTC within 0-2.7 s [s]")
    fig["fig5"] = figs / "fig5_ttc_count_by_leader_speed.png"
    drawn["ttc_by_leader_speed"] = figure_by_leader_speed(res, ctl, "mean_ttc", fig["fig5"],
                                                          "AVs with mean TTC in 0-2.7 s", "count")
    jerk_edges = [round(0.2 * i, 1) for i in range(11)]
    fig["fig6"] = figs / "fig6_jerk_hist.png"
    drawn["jerk_hist"] = figure_hist(res, ctl, "mean_abs_jerk", jerk_edges, fig["fig6"], "mean |jerk| [m/s^3]",
                                     overflow=True)
    fig["fig7"] = figs / "fig7_jerk_box.png"
    figure_box(res, ctl, "mean_abs_jerk", fig["fig7"], "mean |jerk| [m/s^3]")
    fig["fig8"] = figs / "fig8_jerk_by_leader_speed.png"
    drawn["jerk_by_leader_speed"] = figure_by_leader_speed(res, ctl, "mean_abs_jerk", fig["fig8"],
                                                           "mean of the mean |jerk| [m/s^3]", "mean")
    vmax = float(res["mean_speed"].max()) if len(res) else 1.0
    speed_edges = list(range(0, math.floor(vmax if math.isfinite(vmax) else 1.0) + 2))
    fig["fig9"] = figs / "fig9_speed_hist.png"
    drawn["speed_hist"] = figure_hist(res, ctl, "mean_speed", speed_edges, fig["fig9"], "mean speed [m/s]")
    fig["fig10"] = figs / "fig10_speed_box.png"
    figure_box(res, ctl, "mean_speed", fig["fig10"], "mean speed [m/s]")
    fig["fig11"] = figs / "fig11_speed_by_leader_speed.png"
    drawn["speed_by_leader_speed"] = figure_by_leader_speed(res, ctl, "mean_speed", fig["fig11"],
                                                            "mean of the mean speed [m/s]", "mean")
    return fig, drawn


FIGURE_FILES = ("fig3_ttc_hist.png", "fig4_ttc_box.png", "fig5_ttc_count_by_leader_speed.png", "fig6_jerk_hist.png",
                "fig7_jerk_box.png", "fig8_jerk_by_leader_speed.png", "fig9_speed_hist.png", "fig10_speed_box.png",
                "fig11_speed_by_leader_speed.png", "fig12_collision_case.png", "fig13_case2_last_follower.png",
                "string_stability_by_position.png")
"""Every figure file a report draws (one not drawn this time is removed from the report's ``figures/``)."""


class ReportError(UserError):
    """The report's text contradicts its sweep's records (nothing is written)."""


def _stress_onsets(runs: pd.DataFrame) -> dict[str, int]:
    """The manoeuvre's onset step of every stress event of ``runs`` (the stress set's own definitions)."""
    ids = set(runs["event_id"].astype(str)) if len(runs) else set()
    return {e.event_id: onset_step(e) for e in stress_events() if e.event_id in ids}


def build_report(sweep_dir: str | Path, out_dir: str | Path | None = None) -> dict[str, Any]:
    """Write ``report.md`` and ``figures/*.png`` for a sweep folder; return the computed tables and paths.

    Args:
        sweep_dir: a folder written by :func:`akhcfs_sumo.sweep.run_sweep`.
        out_dir: where to write (default: ``sweep_dir``).

    Returns:
        ``{"path": report.md, "figures": {name: path}, "collisions": ..., "stats": ..., ...}``.
    """
    sdir = Path(sweep_dir)
    data = load_tables(sdir)
    out = Path(out_dir) if out_dir else sdir
    check_clean_for_committed(out, "report")
    figs = out / "figures"
    try:
        figs.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"report folder {out} is not writable ({exc.strerror or exc})") from None
    man = data["manifest"]
    ctl = list(man["controllers"])
    scs = list(man["scenarios"])
    sets = split_sets(data["results"], data["runs"])
    res, runs = sets["res"], sets["runs"]

    n_events = int(runs["event_id"].nunique()) if len(runs) else 0
    fig, drawn = _figures_3_11(res, ctl, figs) if n_events else ({}, {"ttc_hist": {}})
    case1 = choose_case1(runs, data["cases"], ctl)
    case1_detail = None
    if case1["status"] == "ok" or case1["status"] == "no_companion":
        fig["fig12"] = figs / "fig12_collision_case.png"
        case1_detail = figure_case1(sdir, case1, fig["fig12"])
        if case1_detail is None:
            fig.pop("fig12")
    case2 = man.get("case2")
    n13 = 0
    if case2:
        fig["fig13"] = figs / "fig13_case2_last_follower.png"
        n13 = figure_case2(sdir, runs, case2["event_id"], ctl, scs, fig["fig13"])
    if n_events:
        fig["string_stability"] = figs / "string_stability_by_position.png"
        figure_string_stability(res, ctl, fig["string_stability"])
    facts = gather_facts(man, runs)

    rd = ReportData(
        manifest=man, tables=data, controllers=ctl, scenarios=scs,
        n_events=n_events, collisions=collision_tables(runs, ctl, scs),
        stats=stats_tables(res, ctl), jerk=jerk_counts(res, ctl), ttc_hist=drawn["ttc_hist"], case1=case1,
        case1_detail=case1_detail, case2=case2, n_fig13=n13,
        string_stability=string_stability_tables(res, runs, ctl, scs), energy=energy_tables(res, ctl, scs),
        stress=stress_tables(sets["res_stress"], sets["runs_stress"], ctl), figures=fig, out=out,
        headway=headway_tables(res, ctl), facts=facts, rendered_by=code_version(),
        transient=transient_tables(*((res, runs) if n_events else (sets["res_stress"], sets["runs_stress"])), ctl,
                                   sim_settings(man), None if n_events else _stress_onsets(sets["runs_stress"])))
    md = render(rd)
    problems = check_claims(md, facts)
    if problems:
        raise ReportError(f"the report of {sdir} contradicts its sweep's records ({len(problems)}): "
                          + "; ".join(problems)[:1500])
    for name in FIGURE_FILES:
        if figs / name not in fig.values() and (figs / name).is_file():
            (figs / name).unlink()
    path = out / "report.md"
    atomic_write_text(path, md)
    return {"path": path, "figures": fig, "collisions": rd.collisions, "stats": rd.stats, "jerk": rd.jerk,
            **drawn, "facts": facts, "case1": case1, "case1_detail": case1_detail, "case2": case2,
            "string_stability": rd.string_stability, "energy": rd.energy, "stress": rd.stress, "headway": rd.headway,
            "summary": summary_lines(ctl, rd.collisions, rd.stats, rd.headway, rd.n_events, len(scs),
                                     man.get("max_steps")), "markdown": md}
