"""The realism page: how close SUMO's IDM is to real people and CACC to production ACCs, from :func:`run_check`.

:func:`write_realism` runs the check (:mod:`akhcfs_sumo.realism.check`) on a catalogue with recorded followers and
writes into one folder: ``realism.md`` (the verdict, the tables by driver, ACC setting and make, the string
stability along the platoon, the method), ``realism.png`` (two example replays, the spacing errors, the
amplification along the platoon) and ``pairs.csv`` / ``platoons.csv`` (every replay's numbers). Every number on the
page is computed by the run; the page records the data and code versions it was made with.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from akhcfs_sumo.config import build_config
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.data.openacc import Reference
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.markdown import md_table
from akhcfs_sumo.provenance import code_version
from akhcfs_sumo.realism.check import GROUPS, MATCHED, CheckResult, group_rows, model_configs, model_setup, run_check
from akhcfs_sumo.realism.replay import HUMAN, replay_pair
from akhcfs_sumo.report.paper import name_of

LABELS = {HUMAN: "SUMO IDM", MATCHED: "CACC at the real time gap"}
"""Table names of the models that are not controllers."""

COLORS = {HUMAN: "tab:orange", "cacc": "tab:purple", MATCHED: "tab:pink", "td3": "tab:blue", "hcfs": "tab:green",
          "akhcfs": "tab:red"}


EXAMPLE_MIN_V0 = 10.0
"""The figure's examples start at this speed or above (not a start-up from standstill) [m/s]."""


def label(model: str) -> str:
    """How the page names a model."""
    return LABELS.get(model, name_of(model))


def _f(v: float, nd: int = 2, sign: bool = False) -> str:
    """A number with ``nd`` decimals (``-`` where undefined)."""
    if not math.isfinite(v):
        return "-"
    return f"{v:+.{nd}f}" if sign else f"{v:.{nd}f}"


def _per_run(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` with every replay's own statistics next to its sums (for the CSV files)."""
    out = df.copy()
    n = out["n"].clip(lower=1)
    if "se_gap" in out.columns:
        out["spacing_rmse"] = np.sqrt(out["se_gap"] / n)
        out["speed_rmse"] = np.sqrt(out["se_v"] / n)
        out["spacing_bias"] = out["sum_dgap"] / n
        out["amp_real"] = np.sqrt(out["dev2_real"] / out["dev2_lead"])
        out["amp_sim"] = np.sqrt(out["dev2_sim"] / out["dev2_lead"])
    return out


def _tables(res: CheckResult) -> list[str]:
    """The three pair tables and the platoon table (markdown lines)."""
    models = res.models
    rows = group_rows(res.pairs, models)
    lines = ["## Spacing: each model in the place of each real follower", "",
             "Pooled over every pair event of the group (a replay that ended in a collision is left out here and "
             "counted below). Bias: simulated minus real spacing. Floor: the spacing that the real follower's own "
             "speed integrates to (a model reproducing the speed exactly would be that far off: the data's own "
             "speed-spacing inconsistency).", ""]
    head = ["group", "pair events", "real spacing [m]", "real time gap [s]",
            *[f"RMSE {label(m)} [m]" for m in models], *[f"bias {label(m)} [m]" for m in models], "floor [m]"]
    body = []
    for r in rows:
        first = r[HUMAN]
        body.append([r["group"], int(first["runs"]), _f(first["gap_real"], 1), _f(first["thw_real"], 2),
                     *[_f(r[m]["spacing_rmse"]) for m in models], *[_f(r[m]["spacing_bias"], 2, True) for m in models],
                     _f(first["floor_rmse"])])
    lines += [md_table(head, body), "", "## Speed and oscillations", "",
              "Speed RMSE against the real follower; amplification: the ratio of the L2 norms of the speed "
              "deviations from each event's mean, follower over its (real) predecessor, pooled over the group's "
              "events (above 1: the follower's speed swings more than its leader's).", ""]
    head = ["group", *[f"speed RMSE {label(m)} [m/s]" for m in models], "amplification real",
            *[f"amplification {label(m)}" for m in models]]
    body = [[r["group"], *[_f(r[m]["speed_rmse"]) for m in models], _f(r[HUMAN]["amp_real"], 3),
             *[_f(r[m]["amp_sim"], 3) for m in models]] for r in rows]
    lines += [md_table(head, body), "", "## Collisions", "",
              "Pair events in which the model ran into the real predecessor (replays start from the real "
              "follower's speed and spacing).", ""]
    body = [[r["group"], *[f"{int(r[m]['collisions'])} / {int(r[m]['runs'])}" for m in models]]
            for r in group_rows(res.pairs, models, by_make=False)]
    lines += [md_table(["group", *[label(m) for m in models]], body), ""]
    lines += ["## String stability along the platoon", "",
              "The real leader replayed and four followers of one model behind it (`HHHH`: SUMO's IDM; `AAAA`: one "
              "controller), from the real followers' speeds and spacings; per position the amplification relative "
              "to the leader (the same ratio, position p over position 1), simulated and real, each pooled over "
              "the group's events in which that model did not collide (the real values over the same events; "
              "collisions: runs with one). CACC at the real time gap: each follower's CACC at its own real "
              "follower's time gap.", ""]
    pm = res.platoon_models
    head = ["group", "model", "collisions", *[f"position {p} real / sim" for p in range(2, 6)]]
    body = []
    for r in group_rows(res.platoons, pm, by_make=False):
        for m in pm:
            s = r[m]
            body.append([r["group"], label(m), f"{int(s['collisions'])} / {int(s['runs'])}",
                         *[f"{_f(s[f'amp_real_{p}'], 3)} / {_f(s[f'amp_sim_{p}'], 3)}" for p in range(2, 6)]])
    lines += [md_table(head, body), ""]
    return lines


def _closest(r: Mapping[str, Any], models: Sequence[str], key: str) -> str:
    """The model with the smallest ``key`` in a group row."""
    vals = {m: r[m][key] for m in models if math.isfinite(r[m][key])}
    return label(min(vals, key=lambda m: vals[m])) if vals else "-"


def _verdict(res: CheckResult) -> list[str]:
    """The generated verdict: per group how far each model is from the real followers."""
    models = res.models
    out = ["## Verdict", ""]
    for r in group_rows(res.pairs, models, by_make=False):
        who = "the people" if r["group"] == "people" else f"the production ACCs ({r['group'].split()[-1]} setting)"
        h = r[HUMAN]
        parts = [f"{label(m)} spacing RMSE {_f(r[m]['spacing_rmse'])} m (bias {_f(r[m]['spacing_bias'], 1, True)} m), "
                 f"speed RMSE {_f(r[m]['speed_rmse'])} m/s, amplification {_f(r[m]['amp_sim'], 3)}, "
                 f"collisions {int(r[m]['collisions'])} / {int(r[m]['runs'])}" for m in models]
        out.append(f"- **In the place of {who}** ({int(h['runs'])} pair events of {len(r['runs'])} run(s); real "
                   f"spacing {_f(h['gap_real'], 1)} m, time gap {_f(h['thw_real'], 2)} s, amplification "
                   f"{_f(h['amp_real'], 3)}): " + "; ".join(parts) + f". Closest in spacing: "
                   f"{_closest(r, models, 'spacing_rmse')}; in speed: {_closest(r, models, 'speed_rmse')}.")
    plat = {r["group"]: r for r in group_rows(res.platoons, res.platoon_models, by_make=False)}
    for g, r in plat.items():
        sims = ", ".join(f"{label(m)} {_f(r[m]['amp_sim_5'], 3)}" for m in res.platoon_models)
        out.append(f"- **Along the platoon ({g})**: speed oscillations at position 5 relative to the leader: real "
                   f"{_f(r[HUMAN]['amp_real_5'], 3)}; simulated {sims}.")
    return [*out, ""]


def _example(cat: Catalogue, res: CheckResult, driver: str, setting: str) -> str | None:
    """The event of a group whose leader's speed varies most, start-ups left out (the figure's example), or None."""
    ids = set(res.pairs[(res.pairs["driver"] == driver) & (res.pairs["setting"] == setting)]["event_id"])
    evs = [e for e in cat if e.event_id in ids and e.v[0] >= EXAMPLE_MIN_V0] or [e for e in cat if e.event_id in ids]
    return max(evs, key=lambda e: (float(np.std(e.v)), e.event_id)).event_id if evs else None


def figure(cat: Catalogue, ref: Reference, res: CheckResult, path: Path) -> None:
    """``realism.png``: two example replays (speed and spacing), spacing RMSE per group, amplification per position."""
    fig = Figure(figsize=(13, 9))
    axs = fig.subplots(2, 2)
    models = [m for m in res.models if m in (HUMAN, "cacc", MATCHED)]
    cfgs = model_configs([m for m in models if m not in (HUMAN, MATCHED)])[1]
    for col, (g, driver, setting) in enumerate(GROUPS[:2]):
        eid = _example(cat, res, driver, setting)
        ax = axs[0, col]
        if eid is None:
            ax.set_axis_off()
            continue
        e = cat[eid]
        t = np.arange(e.n_samples) * e.dt
        twin = ax.twinx()
        for m in models:
            cfg, ctl = model_setup(m, cfgs, res.thw.get((str(e.meta["run"]), 2)))
            run = replay_pair(e, ref, 0, m, ctl, cfg)
            n = len(run.v_sim)
            if m == HUMAN:
                ax.plot(t, run.v_lead, color="black", lw=1.2, label="real leader")
                ax.plot(t, run.v_real, color="tab:gray", lw=1.6, label="real follower")
                twin.plot(t, run.gap_real, color="tab:gray", lw=1.0, ls="--")
            ax.plot(t[:n], run.v_sim, color=COLORS.get(m, "C0"), lw=1.0, label=label(m))
            twin.plot(t[:n], run.gap_sim, color=COLORS.get(m, "C0"), lw=0.8, ls="--")
        ax.set_title(f"{g}: {eid}, position 2 ({cat[eid].meta['followers'][0]})", fontsize=9)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("speed [m/s] (solid)")
        twin.set_ylabel("spacing [m] (dashed)")
        ax.legend(fontsize=7, loc="best")
    rows = group_rows(res.pairs, res.models, by_make=False)
    ax = axs[1, 0]
    x = np.arange(len(rows))
    w = 0.8 / max(len(res.models), 1)
    for i, m in enumerate(res.models):
        ax.bar(x - 0.4 + w * (i + 0.5), [r[m]["spacing_rmse"] for r in rows], width=w, label=label(m),
               color=COLORS.get(m, f"C{i}"))
    ax.set_xticks(x, [r["group"] for r in rows])
    ax.set_ylabel("spacing RMSE [m]")
    ax.set_title("spacing error in the place of the real followers", fontsize=9)
    ax.legend(fontsize=7)
    ax = axs[1, 1]
    pos = np.arange(1, 6)
    for r in group_rows(res.platoons, res.platoon_models, by_make=False):
        style = {"people": "-", "ACC min": "--"}.get(r["group"])
        if style is None:  # one run at the max setting: in the table only
            continue
        ax.plot(pos, [1.0, *[r[HUMAN][f"amp_real_{p}"] for p in range(2, 6)]], color="black", ls=style,
                marker="o", label=f"real, {r['group']}")
        for i, m in enumerate(models):
            ax.plot(pos, [1.0, *[r[m][f"amp_sim_{p}"] for p in range(2, 6)]], color=COLORS.get(m, f"C{i}"),
                    ls=style, marker=".", label=f"{label(m)}, {r['group']}")
    ax.axhline(1.0, color="tab:gray", lw=0.5)
    ax.set_xticks(pos)
    ax.set_xlabel("position in the platoon (1 = the real leader)")
    ax.set_ylabel("speed oscillation relative to the leader")
    ax.set_title("string stability: oscillation amplification along the platoon (people, ACC min)", fontsize=9)
    ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def write_realism(cat: Catalogue, ref: Reference, out: Path, data: str, controllers: Sequence[str] = ("cacc",),
                  progress: Callable[[int, int], None] | None = None, command: str = "akhcfs realism") -> Path:
    """Run the check on ``cat`` and write the page, its figure and its CSV files into ``out``; the page's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = run_check(cat, ref, controllers, progress)
    cfg = build_config("cacc")
    i, c = cfg.idm, cfg.cacc
    thw = sorted(res.thw.items())
    lines = ["# How real is the simulation? The project's models in the place of real followers (OpenACC)", "",
             f"Generated by `{command}` from `{data}` (data version {cat.data_version}, {len(cat)} events, "
             f"{len(cat) * 4} pair events) with code version {code_version()}. Every number below is computed by "
             "that run (`pairs.csv`, `platoons.csv`: every replay).", "",
             "Each replay starts from the **real** state at the event's first sample (speeds, spacings, "
             "accelerations; not the paper's 0.6 s start) and runs on the platoon model, the formulas the test suite "
             "holds to SUMO within 1e-9 m: the real predecessor is replayed (its position the integral of its "
             "recorded speed) and the model drives the follower: SUMO's IDM with Table 1's parameters "
             f"(a {i.accel} m/s^2, b {i.decel} m/s^2, s0 {i.min_gap} m, T {i.tau} s, v0 {i.v_desired} m/s, "
             f"delta {i.delta:g}; the project's humans), CACC of Eqs. (3)-(5) (kp {c.kp}, kd {c.kd}, t_hw {c.t_hw} s, "
             f"s0 {c.standstill_gap} m, bound {cfg.av.a_bound} m/s^2, lag {cfg.av.lag_tau} s), and CACC at the real "
             "follower's own time gap (its median (spacing - s0) / speed above 5 m/s over the run: "
             + ", ".join(f"{r} p{p} {v:.2f} s" for (r, p), v in thw) + ")."
             + (f" Other controllers: {', '.join(label(m) for m in controllers if m != 'cacc')}." if
                [m for m in controllers if m != "cacc"] else ""), ""]
    lines += [*_verdict(res), "![realism](realism.png)", "", *_tables(res)]
    lines += ["## Limits", "",
              "- The IDM is not calibrated to these drivers: Table 1's parameters are the paper's for NGSIM "
              "humans. CACC has no gap-closing mode: started at the production ACCs' long gaps it closes them at its "
              "acceleration bound, which the paper's 0.6 s start never asks of it.",
              "- The events are the catalogue's 60 s windows (docs/openacc.md); every replay restarts from the real "
              "state at its window's start, so errors do not accumulate over a whole run.",
              "- One run of the 8 had people driving the followers, one the ACCs at the `max` setting: those groups "
              "are one run each.", ""]
    atomic_write_text(out / "realism.md", "\n".join(lines))
    _per_run(res.pairs).to_csv(out / "pairs.csv", index=False, float_format="%.6g")
    res.platoons.to_csv(out / "platoons.csv", index=False, float_format="%.6g")
    figure(cat, ref, res, out / "realism.png")
    return out / "realism.md"
