"""Why AK-HCFS fails with some policies of the spectrum: decision traces before its contacts, against what happened.

For the ``d500_*`` policies and a reference policy (:func:`reference_policy`), at most :data:`RUNS_PER_POLICY` runs
each are rerun alone with the decision trace on; each decision in the :data:`WINDOW_S` seconds before the contact
(N and H of Pseudo-code 2 and Eq. 17, the actions, the lookahead against what happened) is read, and
:func:`finding` states the conclusion by fixed rules. The runs chosen and what is read: docs/study.md, section "The
diagnosis (`akhcfs_sumo.study.diagnosis`)".
"""

from __future__ import annotations

import hashlib
import io
import json
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.lookahead import (
    ego_observation,
    ego_step,
    front_rollout,
    lookahead_params,
    new_prediction,
)
from akhcfs_sumo.controllers.td3 import load_policy
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.io import atomic_write_bytes, atomic_write_json, atomic_write_text
from akhcfs_sumo.policy import actor_action, actor_workspace
from akhcfs_sumo.provenance import code_version, now_iso, shown_path
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.stress import last_avoidable_step
from akhcfs_sumo.study.evaluation import policy_overrides
from akhcfs_sumo.study.finished import finished_study, project_policies
from akhcfs_sumo.vehicles.platoon import HeadPredictor, PlatoonState, bumper_gap

RUNS_PER_POLICY = 24
"""traced runs per policy (evenly spaced over its sorted runs)"""
WINDOW_S = 3.0
"""seconds before the contact whose decisions are read [s]"""
FAILING_PREFIX = "d500_"
"""the policies whose AK-HCFS failures are diagnosed (the literal ``td3.policy_delay: 500`` training)"""
DECISION_COLUMNS = ["policy", "role", "scenario", "event_id", "ego", "k", "steps_to_contact", "N", "H", "a_td3",
                    "a_cacc", "a", "front_error_m", "td3_branch_min_gap", "gap", "gap_after_m", "unavoidable_steps"]
"""one row per decision of the traced AV in the window"""


@dataclass(frozen=True)
class TracedRun:
    """A run to trace: its policy, role (``failure`` or ``rescue``), identity, the contact step and the AV read."""

    policy: str
    role: str
    scenario: str
    event_id: str
    contact_step: int
    ego: int
    akhcfs_collides: bool


def reference_policy(rescue: pd.DataFrame) -> str:
    """The distinct project policy outside :data:`FAILING_PREFIX` with the most AK-HCFS rescues (first on ties)."""
    distinct = rescue["same_as"].isna() | (rescue["same_as"].astype(str) == "") if "same_as" in rescue else True
    r = rescue[(rescue["hybrid"] == "akhcfs") & (rescue["agent"] == "td3") & distinct
               & ~rescue["policy"].astype(str).str.startswith(FAILING_PREFIX)]
    if r.empty:
        raise UserError("the study has no AK-HCFS rescue rows outside the d500 policies (rescue.csv)")
    return str(r.sort_values(["rescued", "policy"], ascending=[False, True]).iloc[0]["policy"])


def _spaced(df: pd.DataFrame, n: int) -> pd.DataFrame:
    """At most ``n`` rows of ``df`` (sorted by scenario and event), evenly spaced."""
    df = df.sort_values(["scenario", "event_id"]).reset_index(drop=True)
    if len(df) <= n:
        return df
    return df.iloc[np.linspace(0, len(df) - 1, n).round().astype(int)]


def runs_to_trace(runs: pd.DataFrame, policy: str, role: str, n: int = RUNS_PER_POLICY) -> list[TracedRun]:
    """The runs of one policy's sweep (``runs.csv``) to trace: AK-HCFS's contacts, or the runs it rescued."""
    ak = runs[runs["controller"] == "akhcfs"].set_index(["scenario", "event_id", "seed"])
    td3 = runs[runs["controller"] == "td3"].set_index(["scenario", "event_id", "seed"])
    if role == "failure":
        pick = ak[ak["collision"].astype(bool)].reset_index()
        src = pick
    else:
        both = td3.join(ak[["collision"]].rename(columns={"collision": "collision_ak"}))
        src = both[both["collision"].astype(bool) & ~both["collision_ak"].astype(bool)].reset_index()
    out = []
    for _, r in _spaced(src, n).iterrows():
        out.append(TracedRun(policy, role, str(r["scenario"]), str(r["event_id"]), int(r["collision_step"]),
                             int(r["collision_follower"]), role == "failure"))
    return out


def lookahead_reading(cfg: Config, net: Any, st: PlatoonState, ego: int, t_read: int) -> tuple[float, float]:
    """The front rollout's predecessor position ``t_read`` steps ahead, and the TD3-only branch's smallest gap.

    The predecessor position is returned as predicted (the caller subtracts what happened); the branch follows
    Pseudo-code 2 (the ego's actor on its predicted observation, the lag, the predicted front) for M steps.
    """
    lp = lookahead_params(cfg)
    m = cfg.akhcfs.horizon
    head_v = np.array(HeadPredictor(cfg.sim.head_prediction if cfg.sim.head_prediction != "oracle"
                                    else "constant_speed").speeds(st, m), dtype=np.float64)
    pred = new_prediction(m)
    x, v, a = (np.array(z, dtype=np.float64) for z in (st.x, st.v, st.a))
    front_rollout(x, v, a, np.array(st.is_av, dtype=np.bool_), ego, head_v, lp, pred)
    xe, ve, ae = float(x[ego]), float(v[ego]), float(a[ego])
    work, obs, length = actor_workspace(net), np.zeros(5), lp.platoon.length
    low = np.inf
    for t in range(m):
        obs[:] = ego_observation(xe, ve, pred, t, length)
        u = actor_action(obs, net, work)
        xe, ve, ae, _ = ego_step(xe, ve, ae, u, pred, t, lp, False)
        low = min(low, float(bumper_gap(pred.xp[t + 1], xe, length)))
    return float(pred.xp[t_read]), low


def trace_run(job: TracedRun, event: Event, policy_file: Path) -> list[dict[str, Any]]:
    """Rerun one run alone with the decision trace; the window's decisions of the traced AV (DECISION_COLUMNS)."""
    cfg = build_config("akhcfs", None, policy_overrides(policy_file))
    ctl = make_controller("akhcfs", cfg, trace_decisions=True)
    backend = make_backend("sumo", cfg)
    try:
        res = run_event(event, job.scenario, ctl, cfg, backend=backend, seed=0)
    finally:
        backend.close()
    if job.akhcfs_collides and (not res.collision or res.collision_step != job.contact_step):
        raise UserError(f"{job.policy} {job.scenario} {job.event_id}: the rerun does not collide at step "
                        f"{job.contact_step} as the study's sweep recorded (got {res.collision_step})")
    if not job.akhcfs_collides and res.collision:
        raise UserError(f"{job.policy} {job.scenario} {job.event_id}: the rerun collides, the study's did not")
    net = load_policy(cfg, policy_file).net
    unavoidable = float("nan")  # steps before the contact from which full braking no longer avoids it
    if job.akhcfs_collides:
        las = last_avoidable_step(res.trace, job.ego, job.contact_step, cfg, event if job.ego == 1 else None)
        unavoidable = float(job.contact_step - las - 1) if las is not None else float(job.contact_step)
    m, dt = cfg.akhcfs.horizon, cfg.sim.dt
    k0 = max(0, job.contact_step - round(WINDOW_S / dt))
    tr = res.trace
    length = cfg.vehicle.length
    rows = []
    for k, ego, n, _pn, _r, h, a_td3, a_cacc, a in ctl.decisions:  # type: ignore[attr-defined]
        k, ego = int(k), int(ego)
        if ego != job.ego or not k0 <= k < job.contact_step:
            continue
        t = min(m, len(tr.x) - 1 - k)  # a run ends at its contact: read the prediction up to what happened
        st = PlatoonState(k, tr.x[k].tolist(), tr.v[k].tolist(), tr.a[k].tolist(),
                          tuple(bool(b) for b in tr.is_av), length, dt)
        xp_pred, low = lookahead_reading(cfg, net, st, ego, t)
        rows.append({"policy": job.policy, "role": job.role, "scenario": job.scenario, "event_id": job.event_id,
                     "ego": ego, "k": k, "steps_to_contact": job.contact_step - k, "N": int(n), "H": float(h),
                     "a_td3": float(a_td3), "a_cacc": float(a_cacc), "a": float(a),
                     "front_error_m": xp_pred - float(tr.x[k + t, ego - 1]), "td3_branch_min_gap": low,
                     "gap": float(tr.gaps[k, ego - 1]), "gap_after_m": float(tr.gaps[k + t, ego - 1]),
                     "unavoidable_steps": unavoidable})
    return rows


def summary(decisions: pd.DataFrame, horizon: int) -> pd.DataFrame:
    """Per policy and role: the share of decisions with N = 0 (TD3 alone) and what the lookahead saw.

    Also the median H where N > 0, the share where TD3 commands a higher acceleration than CACC, the front
    rollout's error and the share of decisions whose TD3 branch predicted a contact; ``*_near`` over the
    decisions at most ``horizon`` (M) steps before the real contact.
    """
    rows = []
    for (pol, role), g in decisions.groupby(["policy", "role"], sort=True):
        searched = g[g["N"] > 0]
        near = g[g["steps_to_contact"] <= horizon]
        err = g["front_error_m"].abs()
        rows.append({"policy": pol, "role": role, "runs": g[["scenario", "event_id"]].drop_duplicates().shape[0],
                     "decisions": len(g), "share_N0": float((g["N"] == 0).mean()),
                     "median_H_searched": float(searched["H"].median()) if len(searched) else float("nan"),
                     "share_td3_above_cacc": float((g["a_td3"] > g["a_cacc"]).mean()),
                     "front_error_p50_m": float(err.median()), "front_error_p95_m": float(err.quantile(0.95)),
                     "share_td3_branch_contact": float((g["td3_branch_min_gap"] <= 0.0).mean()),
                     "near_decisions": len(near),
                     "share_td3_branch_contact_near": float((near["td3_branch_min_gap"] <= 0.0).mean())
                     if len(near) else float("nan"),
                     "share_N0_near": float((near["N"] == 0).mean()) if len(near) else float("nan"),
                     **_lateness(g)})
    return pd.DataFrame(rows)


def _lateness(g: pd.DataFrame) -> dict[str, float]:
    """Per run of a failing policy: how long before the contact it became unavoidable, and when the lookahead saw it.

    ``unavoidable_p50`` is the median over runs of the steps before the contact from which full braking no longer
    avoided it (:func:`~akhcfs_sumo.stress.last_avoidable_step`); ``first_seen_p50`` the median of the earliest
    decision (steps before the contact) whose TD3 branch predicted a contact; ``share_seen_late`` the runs where
    that earliest warning came when the contact was already unavoidable (or never came in the window).
    """
    if g["unavoidable_steps"].isna().all():
        return {"unavoidable_p50": float("nan"), "first_seen_p50": float("nan"), "share_seen_late": float("nan")}
    unav, seen, late = [], [], []
    for _, r in g.groupby(["scenario", "event_id"], sort=True):
        u = float(r["unavoidable_steps"].iloc[0])
        warned = r.loc[r["td3_branch_min_gap"] <= 0.0, "steps_to_contact"]
        first = float(warned.max()) if len(warned) else 0.0
        unav.append(u)
        seen.append(first)
        late.append(first <= u)
    return {"unavoidable_p50": float(np.median(unav)), "first_seen_p50": float(np.median(seen)),
            "share_seen_late": float(np.mean(late))}


def finding(table: pd.DataFrame, horizon: int) -> list[str]:
    """The conclusion, by rules fixed before the traces were read, and one added after the first reading.

    Compared with the reference's rescued runs, a failing policy's contacts are put down to (any that hold):
    **TD3 alone** where N = 0 in at least half of its window's decisions and at least 20 points more often than in
    the reference; **a blind lookahead** where its TD3 branch predicted a contact in under a tenth of the decisions
    that were at most M steps from the real one; **the front prediction** where the rollout's median error exceeds
    the reference's by 0.5 m or more. Added after the first reading of the d500 traces (which met none of the
    three): **seen too late** where in at least half of the runs the TD3 branch first predicted the contact when
    full braking could no longer avoid it (:func:`_lateness`).
    """
    ref = table[table["role"] == "rescue"]
    if ref.empty:
        return ["No reference policy was traced: no finding."]
    r = ref.iloc[0]
    if (table["role"] == "failure").sum() == 0:
        return [f"AK-HCFS has no contact with a `{FAILING_PREFIX}*` policy in this study: nothing to diagnose."]
    lines = []
    for _, f in table[table["role"] == "failure"].iterrows():
        causes = []
        if f["share_N0"] >= 0.5 and f["share_N0"] - r["share_N0"] >= 0.2:
            causes.append(f"TD3 alone: N = 0 in {f['share_N0']:.0%} of the decisions (reference {r['share_N0']:.0%})")
        if f["share_td3_branch_contact_near"] < 0.1:
            causes.append("a blind lookahead: its TD3 branch predicted a contact in "
                          f"{f['share_td3_branch_contact_near']:.0%} of the {f['near_decisions']} decisions at most M "
                          "steps before the real one")
        if f["front_error_p50_m"] - r["front_error_p50_m"] >= 0.5:
            causes.append(f"the front prediction: median error {f['front_error_p50_m']:.2f} m "
                          f"(reference {r['front_error_p50_m']:.2f} m)")
        late = []
        if f["share_seen_late"] >= 0.5:  # the rule added after the first reading
            late.append(f"seen too late: in {f['share_seen_late']:.0%} of the runs the TD3 branch first predicted "
                        f"the contact {f['first_seen_p50']:.0f} steps before it (median), when it was already "
                        f"unavoidable ({f['unavoidable_p50']:.0f} steps before it, median; M = {horizon})")
        lines.append(f"- **{f['policy']}**: " + ("; ".join(causes) if causes else "none of the causes stated first "
                                                  "holds") + (f"; {late[0]}" if late else "") + ".")
    return lines


def trace_policies(study_dir: Path, events: dict[str, Event], rescue: pd.DataFrame,
                   policies: Sequence[str] | None = None, progress: Any = None) -> pd.DataFrame:
    """Trace the failing policies (default every distinct ``d500_*`` of the study) and the reference; all rows."""
    if policies is None:
        info = json.loads((study_dir / "study.json").read_text())
        policies = [p["name"] for p in project_policies(info) if p["name"].startswith(FAILING_PREFIX)]
    names = sorted(policies)
    jobs: list[TracedRun] = []
    for name in names:
        jobs += runs_to_trace(pd.read_csv(study_dir / "eval" / name / "runs.csv"), name, "failure")
    ref = reference_policy(rescue)
    jobs += runs_to_trace(pd.read_csv(study_dir / "eval" / ref / "runs.csv"), ref, "rescue")
    rows: list[dict[str, Any]] = []
    for i, job in enumerate(jobs):
        if job.event_id not in events:
            raise UserError(f"event {job.event_id} of the study is not in the catalogue")
        rows += trace_run(job, events[job.event_id], study_dir / "policies" / f"{job.policy}.pt")
        if progress is not None:
            progress(i + 1, len(jobs))
    return pd.DataFrame(rows, columns=DECISION_COLUMNS)


def _md(df: pd.DataFrame) -> str:
    """A Markdown table of ``df`` (floats to 3 decimals, shares as given)."""
    head = "| " + " | ".join(df.columns) + " |\n|" + "---|" * len(df.columns)
    body = ["| " + " | ".join(f"{v:.3f}" if isinstance(v, float) else str(v) for v in r) + " |"
            for r in df.itertuples(index=False)]
    return "\n".join([head, *body])


def write_page(study_dir: Path, decisions: pd.DataFrame, record: dict[str, Any]) -> Path:
    """``<study>/diagnosis/``: diagnosis.md (generated), decisions.csv, summary.csv, diagnosis.json, diagnosis.png."""
    out = study_dir / "diagnosis"
    out.mkdir(parents=True, exist_ok=True)
    table = summary(decisions, int(record["horizon"]))
    atomic_write_text(out / "decisions.csv", decisions.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "summary.csv", table.to_csv(index=False, float_format="%.6g"))
    atomic_write_json(out / "diagnosis.json", {**record, "summary": table.to_dict(orient="records")})
    fig = Figure(figsize=(10, 4.0))
    axes = fig.subplots(1, 2)
    labels = [f"{r.policy}\n({r.role})" for r in table.itertuples()]
    axes[0].bar(labels, table["share_N0"], color=["C3" if r == "failure" else "C0" for r in table["role"]])
    axes[0].set_ylabel("decisions with N = 0 (TD3 alone)")
    axes[0].set_ylim(0, 1)
    groups = [decisions.loc[(decisions["policy"] == r.policy) & (decisions["role"] == r.role), "front_error_m"]
              for r in table.itertuples()]
    axes[1].boxplot(groups, showfliers=False)
    axes[1].set_xticks(range(1, len(labels) + 1), labels)
    axes[1].set_ylabel("predecessor at M steps:\npredicted - actual [m]")
    for ax in axes:
        ax.tick_params(axis="x", labelsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    atomic_write_bytes(out / "diagnosis.png", buf.getvalue())
    ref = table[table["role"] == "rescue"]["policy"].tolist()
    lines = [
        "# Why AK-HCFS fails with the policy_delay-500 policies: decision traces before the contacts", "",
        f"Generated by `akhcfs study --diagnose` from code `{record['code_version']}` on the study's own sweeps "
        f"({record['study']}). Rules (written before any trace was read; `akhcfs_sumo.study.diagnosis`): at most "
        f"{RUNS_PER_POLICY} runs per policy, evenly spaced over its sorted runs; for each `{FAILING_PREFIX}*` policy "
        "the runs where AK-HCFS collided, for the reference "
        f"(`{ref[0] if ref else '-'}`: the project's policy outside d500 whose AK-HCFS rescued the most runs) the runs "
        f"it rescued; every rerun collides at the step the study recorded. Read: the {WINDOW_S:g} s before the "
        "contact (the reference: before TD3 alone's contact), every decision of the AV that collided.", "",
        "Columns: `share_N0` the decisions with N = 0 (no t <= M with R_CACC(t) > R_TD3(t): Eq. 17's else, TD3 "
        "alone); `median_H_searched` the median H where N > 0; `share_td3_above_cacc` the decisions where TD3 "
        "commanded a higher acceleration than CACC; `front_error_*` |predicted - actual| position of the "
        "predecessor M steps ahead (the front rollout from the recorded state, the configured head prediction); "
        "`share_td3_branch_contact` the decisions whose TD3-only branch (Pseudo-code 2) predicted a contact within "
        "M steps; `near_decisions` those at most M steps before the real contact, `*_near` the shares among them. "
        "A run ends at its contact, so near it the prediction is read as far ahead as the run went.", "",
        _md(table), "",
        "## Finding", "",
        *finding(table, int(record["horizon"])), "",
        "Reading the rules: *TD3 alone* means the lookahead judged TD3's branch at least as good as CACC's over the "
        "whole horizon, so the hybrid did not blend (Eq. 17); *a blind lookahead* means the horizon of M steps did "
        "not reach the contact the TD3 branch led to; *the front prediction* means the predicted predecessor was "
        "further off than in the rescued runs; *seen too late* (a rule added after the first reading of these "
        "traces, which met none of the other three) means the lookahead's warning came when no braking could "
        "avoid the contact any more.", "",
        "![N = 0 share and front-rollout error per policy](diagnosis.png)", "",
        "## Provenance", "",
        f"Code `{record['code_version']}`; policies (sha256): "
        + ", ".join(f"`{k}` {v[:12]}" for k, v in record["policies"].items())
        + f"; {len(decisions)} decisions of {int(table['runs'].sum())} runs; wall {record['wall_s']:.0f} s.", ""]
    atomic_write_text(out / "diagnosis.md", "\n".join(lines))
    return out / "diagnosis.md"


def run_diagnosis(study_dir: str | Path, progress: bool = True) -> Path:
    """``akhcfs study --diagnose``: trace a finished study's d500 failures and write ``<study>/diagnosis/``."""
    out = Path(study_dir)
    info, cat = finished_study(out, "diagnosis")
    if not (out / "rescue.csv").is_file():
        raise UserError(f"{out / 'rescue.csv'} does not exist: the study's analysis has not run")
    events = {e.event_id: e for e in cat.subset("test")}
    t0 = time.perf_counter()

    def tick(i: int, n: int) -> None:
        if progress:
            print(f"\rdiagnosis: {i}/{n} runs traced", end="" if i < n else "\n", file=sys.stderr, flush=True)

    failing = [p["name"] for p in project_policies(info) if p["name"].startswith(FAILING_PREFIX)]
    decisions = trace_policies(out, events, pd.read_csv(out / "rescue.csv"), failing, progress=tick)
    pols = sorted(set(decisions["policy"]))
    shas = {p: hashlib.sha256((out / "policies" / f"{p}.pt").read_bytes()).hexdigest() for p in pols}
    record = {"command": "study --diagnose", "created": now_iso(), "code_version": code_version(),
              "study": shown_path(out), "data_version": cat.data_version, "runs_per_policy": RUNS_PER_POLICY,
              "window_s": WINDOW_S, "horizon": build_config("akhcfs", None, []).akhcfs.horizon, "policies": shas,
              "wall_s": round(time.perf_counter() - t0, 1)}
    return write_page(out, decisions, record)
