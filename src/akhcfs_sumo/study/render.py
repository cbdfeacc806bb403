"""The study's page (``study.md``) and figure (``hybrid_vs_td3.png``), from its two tables.

Everything written here is generated from the tables (:mod:`akhcfs_sumo.study.stats`,
:mod:`akhcfs_sumo.study.verdict`); the page has no sentence written by hand (the verdict's rules are printed as the
code states them). A collision count is shown as ``count [2.5 %, 97.5 %]`` of the event bootstrap.
"""

from __future__ import annotations

import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from akhcfs_sumo.io import atomic_write_bytes
from akhcfs_sumo.markdown import md_table
from akhcfs_sumo.stats import BOOT_SEED, METRICS, N_BOOT
from akhcfs_sumo.study.plan import PEER_KINDS, PEER_RULE, PEER_TEST_RULE
from akhcfs_sumo.study.stats import HYBRIDS, PEER_TEST_ALPHA, PEER_TEST_MEASURES
from akhcfs_sumo.study.verdict import COLLISIONS, OVERALL, RULES

NAMES = {"td3": "TD3", "hcfs": "HCFS", "akhcfs": "AK-HCFS", "cacc": "CACC"}
"""how the page names the controllers"""
FIGURE = "hybrid_vs_td3.png"
"""file name of the figure"""


def ci(r: Any, m: str, nd: int = 0) -> str:
    """``value [lo, hi]`` of column ``m`` of row ``r`` with ``nd`` decimals (``-`` when NaN)."""
    v = r[m]
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return f"{v:.{nd}f} [{r[f'{m}_lo']:.{nd}f}, {r[f'{m}_hi']:.{nd}f}]"


def _num(v: Any, nd: int = 1) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def spectrum_lines(spec: pd.DataFrame) -> list[str]:
    """The collision table: one line per policy (TD3, HCFS, AK-HCFS), then the CACC sweeps."""
    pol = spec[spec["controller"] != "cacc"]
    rows = []
    for name, g in pol.groupby("policy", sort=False):
        by = {r["controller"]: r for _, r in g.iterrows()}
        first = g.iloc[0]
        held = (f"{first['heldback_collisions']:.0f} / {first['heldback_runs']:.0f}"
                if math.isfinite(first["heldback_collisions"]) else "-")
        same = f" (= {first['same_as']})" if first["same_as"] else ""
        rows.append([f"{name}{same}", str(int(first["env_steps"])), held, _num(first["heldback_return"]),
                     str(int(by["td3"]["runs"])) if "td3" in by else "-",
                     *[ci(by[c], "collisions") if c in by else "-" for c in ("td3", *HYBRIDS)]])
    header = ["policy", "trained", "held-back collisions / runs", "held-back return", "test runs",
              *[f"{NAMES[c]} collisions" for c in ("td3", *HYBRIDS)]]
    out = [md_table(header, rows, 0), ""]
    cacc = spec[spec["controller"] == "cacc"]
    if len(cacc):
        out += ["CACC alone (no policy; `cacc_literal`: standstill gap 0, R7):", "",
                md_table(["sweep", "test runs", "CACC collisions"],
                         [[str(r["policy"]), str(int(r["runs"])), ci(r, "collisions")] for _, r in cacc.iterrows()],
                         0)]
    return out


def rescue_lines(rescue: pd.DataFrame) -> list[str]:
    """The paired table and, per hybrid, what it computes to over the spectrum."""
    rows = []
    for _, r in rescue.iterrows():
        rows.append([str(r["policy"]), NAMES[str(r["hybrid"])], str(int(r["pairs"])), str(int(r["td3_collisions"])),
                     str(int(r["hybrid_collisions"])), str(int(r["both"])), ci(r, "rescued"), ci(r, "harmed"),
                     ci(r, "net")])
    header = ["policy", "hybrid", "paired runs", "TD3 collisions", "hybrid collisions", "both collide",
              "rescued", "harmed", "hybrid - TD3"]
    out = [md_table(header, rows, 0), ""]
    first = rescue[rescue["same_as"] == ""] if "same_as" in rescue else rescue
    for h in HYBRIDS:
        g = first[first["hybrid"] == h]
        if not len(g):
            continue
        fewer = int((g["net_hi"] < 0).sum())
        more = int((g["net_lo"] > 0).sum())
        out.append(f"- {NAMES[h]} over the {len(g)} distinct policies: fewer collisions than TD3 alone with "
                   f"{int((g['net'] < 0).sum())}, as many with {int((g['net'] == 0).sum())}, more with "
                   f"{int((g['net'] > 0).sum())}; the 95 % interval of the difference is below 0 for {fewer} and "
                   f"above 0 for {more}; in all, {int(g['rescued'].sum())} of the {int(g['td3_collisions'].sum())} "
                   f"TD3 collisions rescued, harmed in {int(g['harmed'].sum())} runs.")
    return out


def _signed(v: float, nd: int | None) -> str:
    """``v`` with a sign and ``nd`` decimals (None: as few as it needs; ``-`` when NaN)."""
    if not math.isfinite(v):
        return "-"
    return f"{v + 0.0:+g}" if nd is None else f"{v + 0.0:+.{nd}f}"  # + 0.0: no "-0"


def verdict_cell(r: Any) -> str:
    """One policy's verdict on one claim: ``verdict: d [lo, hi], C n`` (collisions) or ``..., m margin``."""
    if r["metric"] == COLLISIONS:
        return (f"{r['verdict']}: {_signed(r['estimate'], None)} [{_signed(r['lo'], None)}, "
                f"{_signed(r['hi'], None)}], C {_num(r['comparator_value'], 0)}")
    return (f"{r['verdict']}: {_signed(r['estimate'], 3)} [{_signed(r['lo'], 3)}, {_signed(r['hi'], 3)}], "
            f"m {_num(r['margin'], 3)}")


def overall_text(r: Any) -> str:
    """A claim's verdict over the spectrum and its counts (the ``overall`` row of the verdict table)."""
    counts = [f"{int(r[f'n_{k}'])} {name}" for k, name in (("not_reproduced", "not reproduced"),
                                                            ("inconclusive", "inconclusive"),
                                                            ("untestable", "untestable")) if r[f"n_{k}"]]
    return (f"**{r['verdict']}** ({int(r['n_reproduced'])} of {int(r['n_testable'])} testable policies reproduced"
            + "".join(f"; {c}" for c in counts) + ")")


def verdict_lines(verdict: pd.DataFrame) -> list[str]:
    """The verdict section's body: the rules (:mod:`akhcfs_sumo.study.verdict`), then one row per claim.

    Columns: the claim (``|`` escaped), its overall verdict, and one column per distinct policy
    (:func:`verdict_cell`); then one line per claim with its overall verdict. Everything but the rules is
    generated from ``verdict``.
    """
    out = [f"- {rule}" for rule in RULES]
    out.append("")
    if not len(verdict):
        return out
    policies = list(dict.fromkeys(str(p) for p in verdict["policy"] if p != OVERALL))
    rows, summary = [], []
    for _, g in verdict.groupby("claim", sort=False):
        over = g[g["policy"] == OVERALL].iloc[0]
        by = {str(r["policy"]): r for _, r in g.iterrows()}
        rows.append([str(over["statement"]).replace("|", "\\|"), overall_text(over),
                     *[verdict_cell(by[p]) if p in by else "-" for p in policies]])
        summary.append(f"- {over['group']}: {over['statement']}: {overall_text(over)}.")
    out += [md_table(["claim", OVERALL, *policies], rows, 0), "", *summary]
    return out


def metric_lines(spec: pd.DataFrame) -> list[str]:
    """The AV metrics with intervals: one line per policy and controller."""
    rows = []
    for _, r in spec.iterrows():
        rows.append([str(r["policy"]), NAMES[str(r["controller"])],
                     *[f"{ci(r, m, 3)} (n {int(r[f'n_{m}'])})" if m == "mean_ttc" else ci(r, m, 3)
                       for m in METRICS]])
    return [md_table(["policy", "controller", *METRICS.values()], rows, 3)]


PEER_SECTION = "The project's TD3 against Stable-Baselines3's"
"""the heading of the page's section on ``peer.csv``"""


def _pair(r: Any, side: str) -> str:
    """Held-back ``collisions / runs`` of one side of a ``peer.csv`` row (``-`` when missing)."""
    c, n = r[f"{side}_heldback_collisions"], r[f"{side}_heldback_runs"]
    return "-" if not (math.isfinite(c) and math.isfinite(n)) else f"{c:.0f} / {n:.0f}"


def _test(r: Any, side: str) -> str:
    """TD3 alone's test collisions of one side of a ``peer.csv`` row, ``count [lo, hi] / runs``."""
    m = f"{side}_test_collisions"
    return f"{r[m]:.0f} [{r[m + '_lo']:.0f}, {r[m + '_hi']:.0f}] / {int(r[side + '_test_runs'])}"


def _verdict_word(v: Any) -> str:
    """``yes`` / ``no`` / ``-`` (not comparable) for ``project_at_least_as_good``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return "yes" if bool(v) else "no"


def peer_lines(peer: pd.DataFrame, tests: pd.DataFrame | None = None) -> list[str]:
    """The section on ``peer.csv``: the rule (:data:`~akhcfs_sumo.study.plan.PEER_RULE`), the table, the counts.

    With ``tests`` (``peer_tests.csv``), the comparison across seeds after them (:func:`peer_test_lines`).
    """
    out = [f"- rule: {PEER_RULE}", ""]
    rows = []
    for _, r in peer.iterrows():
        names = [f"{r[f'{s}_policy']}" + (f" (= {r[f'{s}_same_as']})" if r[f"{s}_same_as"] else "")
                 for s in ("project", "sb3")]
        rows.append([str(int(r["seed"])), str(r["kind"]), names[0], _pair(r, "project"),
                     _num(r["project_heldback_return"]), names[1], _pair(r, "sb3"), _num(r["sb3_heldback_return"]),
                     _test(r, "project"), _test(r, "sb3"), _verdict_word(r["project_at_least_as_good"])])
    header = ["seed", "kind", "project's policy", "project's held-back collisions / runs", "project's held-back return",
              "SB3's policy", "SB3's held-back collisions / runs", "SB3's held-back return",
              "test collisions, project's TD3 alone", "test collisions, SB3's TD3 alone",
              "project's at least as good"]
    out += [md_table(header, rows, 0), ""]
    for kind in PEER_KINDS:
        g = peer[peer["kind"] == kind]
        words = [_verdict_word(v) for v in g["project_at_least_as_good"]]
        seeds = [int(x) for x in g["seed"]]
        yes = [str(sd) for sd, w in zip(seeds, words, strict=True) if w == "yes"]
        no = [str(sd) for sd, w in zip(seeds, words, strict=True) if w == "no"]
        n_cmp = len(yes) + len(no)
        out.append(f"- {kind}: the project's agent is at least as good as Stable-Baselines3's on {len(yes)} of "
                   f"{n_cmp} seeds" + (f" ({', '.join(yes)})" if yes else "")
                   + (f"; not on {', '.join(no)}" if no else "")
                   + (f"; {len(words) - n_cmp} not comparable" if len(words) > n_cmp else "") + ".")
    if tests is not None and len(tests):
        out += ["", *peer_test_lines(tests)]
    return out


def peer_test_lines(tests: pd.DataFrame) -> list[str]:
    """The two learners across seeds: the rule, the table of ``peer_tests.csv`` and one conclusion per kind."""
    out = [f"Across the seeds ({PEER_TEST_RULE}):", ""]
    rows = [[str(r["kind"]), PEER_TEST_MEASURES.get(str(r["measure"]), str(r["measure"])), str(int(r["n_seeds"])),
             _num(r["project_mean"]), _num(r["sb3_mean"]), _num(r["difference"]), _num(r["p"], 3)]
            for _, r in tests.iterrows()]
    out += [md_table(["kind", "measure", "seeds", "project's mean", "SB3's mean", "project - SB3", "p"], rows, 0), ""]
    for kind in dict.fromkeys(tests["kind"]):
        g = tests[(tests["kind"] == kind) & tests["p"].notna()]
        if not len(g):
            out.append(f"- {kind}: not testable.")
            continue
        hit = g[g["detected"].astype(bool)]
        if len(hit):
            parts = [f"{PEER_TEST_MEASURES.get(str(r['measure']), r['measure'])} "
                     f"({'higher' if r['difference'] > 0 else 'lower'} for the project's agent, p = {r['p']:.3f})"
                     for _, r in hit.iterrows()]
            out.append(f"- {kind}: the two learners differ in " + "; ".join(parts) + ".")
        else:
            low = g.loc[g["p"].idxmin()]
            out.append(f"- {kind}: no difference between the two learners detected over {int(g['n_seeds'].max())} "
                       f"seeds (every p >= {PEER_TEST_ALPHA:g}; the smallest, {low['p']:.3f}, for "
                       f"{PEER_TEST_MEASURES.get(str(low['measure']), low['measure'])}).")
    return out


def wall_lines(walls: dict[str, float], trainings: Sequence[dict[str, Any]], sweeps: dict[str, Any],
               history: Sequence[dict[str, Any]] = ()) -> list[str]:
    """Wall times: the phases of this invocation, the completed invocations (``history``), every training, sweep."""
    out = [md_table(["phase", "this invocation [s]"], [[k, f"{v:.1f}"] for k, v in walls.items()], 1), ""]
    if history:
        out += ["Completed invocations (`study.json` history; an interrupted one is not listed, its work is resumed "
                "by the next): " + "; ".join(
                    f"{h.get('started', '?')} by {h.get('code_version', '?')}, "
                    f"{_num((h.get('walls') or {}).get('total'), 0)} s" for h in history) + ".", ""]
    out.append("Trainings (the trainer's own wall time, over all its resumes): " + ", ".join(
        f"{t['name']} {_num(t.get('train_wall_s'), 0)} s" for t in trainings) + ".")
    out.append("")
    out.append("Sweeps (this invocation; 0 runs run now = already done): " + ", ".join(
        f"{k} {v.get('n_run_now', 0)} runs in {v.get('call_wall_s', 0):.0f} s" for k, v in sweeps.items()) + ".")
    return out


def study_markdown(spec: pd.DataFrame, rescue: pd.DataFrame, info: dict[str, Any],
                   verdict: pd.DataFrame | None = None, peer: pd.DataFrame | None = None,
                   peer_tests: pd.DataFrame | None = None) -> str:
    """The whole page.

    With the verdict section when ``verdict`` (the table of ``verdict.csv``) is given, and the section on the
    Stable-Baselines3 peer when ``peer`` (the table of ``peer.csv``) is, ending with the comparison across seeds
    when ``peer_tests`` (``peer_tests.csv``) is.
    """
    s = info["settings"]
    has_peer = peer is not None
    L = ["# Does the hybrid rescue TD3? (`akhcfs study`)", "",
         "Generated by `akhcfs study` from the sweeps under `eval/` (runs.csv, results.csv) and the trainings under "
         "`train/`; no sentence on this page is written by hand (the verdict's rules are the code's). Tables: "
         "`spectrum.csv`, `rescue.csv`"
         + (", `verdict.csv`" if verdict is not None else "") + "; "
         "provenance: `study.json`.", "",
         f"- code version {info['code_version']}, data version {info['data_version']}"
         + (" -- **quick**: a smoke test, its numbers mean nothing" if s["quick"] else ""),
         f"- trainings: {', '.join(t['name'] for t in info['trainings'])} "
         f"({info['trainings'][0]['total_steps']} transitions each; d500: td3.policy_delay 500, R16"
         + ("; sb3_s<seed>: Stable-Baselines3's TD3 (train.agent sb3), the same settings and seed as s<seed>"
            if has_peer else "") + ")",
         f"- test runs per controller and policy: {info['n_events']} test events x {len(s['scenarios'])} scenarios "
         f"x seed 0",
         f"- intervals: 95 % percentile bootstrap over the events ({N_BOOT} resamples, seed {BOOT_SEED}; every run "
         "of a drawn event comes with it)", "",
         "## Selection rules (fixed before running)", "",
         "- `<training>_best`: the held-back evaluation (train events held back from training, never the test "
         "split) with the fewest collisions, then the highest mean return, ties to the earlier one",
         "- `<training>_mid`: the snapshot nearest half the training's transitions (ties: the earlier one)",
         "- `<training>_last`: the last snapshot", "- a policy with the same weights as an earlier one is shown as "
         "`(= earlier)` and evaluated once", "",
         *(["## Verdict: the paper's claims", "",
            *(["Judged on the project's policies only; Stable-Baselines3's (`sb3_...`) are compared with them in "
               f"the section \"{PEER_SECTION}\".", ""] if has_peer else []),
            "Rules (fixed before the study was run; `akhcfs_sumo.study.verdict`):", "", *verdict_lines(verdict), ""]
           if verdict is not None else []),
         "## Collisions (runs with a collision)", "", *spectrum_lines(spec), "",
         *([f"## {PEER_SECTION}", "",
            "Stable-Baselines3's TD3 (`sb3_s<seed>`: its policy, replay buffer and gradient steps, "
            "`akhcfs_sumo.agents.sb3_td3`) trained by the same trainer as the project's TD3 (`s<seed>`): the same "
            "task, hyperparameters and seed; its policies chosen by the same selection rules. Held-back numbers "
            "from each training's log; test collisions of TD3 alone with each policy on the study's test runs "
            "(95 % intervals)" + ("; the peer's policies ran with HCFS and AK-HCFS too (tables above)."
                                   if s.get("peer_hybrids") else "; the peer's policies ran with TD3 alone."), "",
            *peer_lines(peer, peer_tests), ""] if peer is not None else []),
         "## Rescued and harmed (paired: the same event, scenario and seed)", "",
         "rescued: TD3 alone collides and the hybrid does not; harmed: the hybrid collides and TD3 alone does not; "
         "hybrid - TD3 = harmed - rescued.", "", *rescue_lines(rescue), "",
         "## Hybrid against TD3 collisions across the spectrum", "",
         f"![hybrid vs TD3]({FIGURE})", "",
         "## AV metrics (mean over the AVs of every run, 95 % intervals)", "",
         "mean TTC: each AV's mean TTC over its steps with 0 <= TTC <= 2.7 s (AVs never in that range left out, n: "
         "AVs counted).", "", *metric_lines(spec), "",
         "## Wall times", "",
         *wall_lines(info["walls"], info["trainings"], info["sweeps"], info.get("history", [])), ""]
    return "\n".join(L)


def draw_figure(spec: pd.DataFrame, path: Path) -> Path:
    """Hybrid collisions against TD3 collisions, one point per distinct policy and hybrid, with the diagonal."""
    pol = spec[(spec["controller"] != "cacc") & (spec["same_as"] == "")]
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    top = 1.0
    for h, marker, colour in (("hcfs", "s", "tab:blue"), ("akhcfs", "o", "tab:red")):
        xs: list[float] = []
        ys: list[float] = []
        xerr: list[list[float]] = [[], []]
        yerr: list[list[float]] = [[], []]
        labels: list[str] = []
        for name, g in pol.groupby("policy", sort=False):
            by = {r["controller"]: r for _, r in g.iterrows()}
            if "td3" not in by or h not in by:
                continue
            t, y = by["td3"], by[h]
            xs.append(t["collisions"])
            ys.append(y["collisions"])
            xerr[0].append(t["collisions"] - t["collisions_lo"])
            xerr[1].append(t["collisions_hi"] - t["collisions"])
            yerr[0].append(y["collisions"] - y["collisions_lo"])
            yerr[1].append(y["collisions_hi"] - y["collisions"])
            labels.append(str(name))
            top = max(top, t["collisions_hi"], y["collisions_hi"])
        if xs:
            ax.errorbar(xs, ys, xerr=np.array(xerr), yerr=np.array(yerr), fmt=marker, color=colour, ms=5,
                        capsize=2, lw=0.8, alpha=0.85, label=NAMES[h])
            for x, y_, lab in zip(xs, ys, labels, strict=True):
                ax.annotate(lab, (x, y_), fontsize=6, xytext=(3, 3), textcoords="offset points")
    for (_, r), style in zip(spec[spec["controller"] == "cacc"].iterrows(), ("--", ":"), strict=False):
        ax.axhline(r["collisions"], color="0.4", ls=style, lw=1, label=f"{r['policy']} ({r['collisions']:.0f})")
        top = max(top, r["collisions"])
    lim = top * 1.08 + 1
    ax.plot([0, lim], [0, lim], color="0.6", lw=1, label="hybrid = TD3")
    ax.set_xlim(-0.02 * lim, lim)
    ax.set_ylim(-0.02 * lim, lim)
    ax.set_xlabel("TD3 alone: test runs with a collision")
    ax.set_ylabel("hybrid with the same policy: test runs with a collision")
    ax.set_title("Does the hybrid rescue TD3? (95 % event-bootstrap intervals)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(path, buf.getvalue())
    return path
