"""The diagnosis of AK-HCFS's failures (``akhcfs study --diagnose``): which runs it traces, what it reads from a
decision trace, and the rules of its finding on tables whose verdicts are known."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.td3 import load_policy
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.stress import braking_event
from akhcfs_sumo.study.diagnosis import (
    WINDOW_S,
    TracedRun,
    finding,
    lookahead_reading,
    reference_policy,
    runs_to_trace,
    summary,
    trace_run,
    write_page,
)
from akhcfs_sumo.vehicles.platoon import PlatoonState

SHIPPED = CONTROLLERS_DIR / "td3_policy.pt"


def _runs() -> pd.DataFrame:
    rows = []
    for e in range(10):
        for sc in ("AAAA", "HAAA"):
            rows.append({"controller": "td3", "scenario": sc, "event_id": f"ev{e}", "seed": 0,
                         "collision": e % 2 == 0, "collision_step": 40 + e if e % 2 == 0 else -1,
                         "collision_follower": 3 if e % 2 == 0 else float("nan")})
            rows.append({"controller": "akhcfs", "scenario": sc, "event_id": f"ev{e}", "seed": 0,
                         "collision": e in (0, 3), "collision_step": 60 + e if e in (0, 3) else -1,
                         "collision_follower": 4 if e in (0, 3) else float("nan")})
    return pd.DataFrame(rows)


def test_runs_to_trace_takes_the_contacts_or_the_rescues_evenly_spaced():
    fail = runs_to_trace(_runs(), "d500_x", "failure", n=3)
    assert len(fail) == 3 and all(r.akhcfs_collides and r.ego == 4 for r in fail)
    assert {(r.scenario, r.event_id, r.contact_step) for r in fail} <= {
        (sc, f"ev{e}", 60 + e) for sc in ("AAAA", "HAAA") for e in (0, 3)}
    assert (fail[0].scenario, fail[0].event_id) == ("AAAA", "ev0")  # first and last of the sorted runs
    assert (fail[-1].scenario, fail[-1].event_id) == ("HAAA", "ev3")
    rescue = runs_to_trace(_runs(), "s1", "rescue", n=100)
    # TD3 collides on even events, AK-HCFS on 0 and 3: rescued are events 2, 4, 6, 8 in both scenarios
    assert sorted((r.scenario, r.event_id) for r in rescue) == sorted(
        (sc, f"ev{e}") for sc in ("AAAA", "HAAA") for e in (2, 4, 6, 8))
    assert all(not r.akhcfs_collides and r.ego == 3 and r.contact_step == 40 + int(r.event_id[2:]) for r in rescue)


def test_reference_is_the_project_policy_outside_d500_with_the_most_rescues():
    rescue = pd.DataFrame({"policy": ["d500_last", "s0_last", "s1_last", "sb3_s0_last", "s2_mid"],
                           "agent": ["td3", "td3", "td3", "sb3", "td3"],
                           "hybrid": ["akhcfs", "akhcfs", "akhcfs", "akhcfs", "hcfs"],
                           "rescued": [900, 10, 50, 70, 80]})
    assert reference_policy(rescue) == "s1_last"
    with pytest.raises(UserError, match="no AK-HCFS rescue rows"):
        reference_policy(rescue[rescue["policy"] == "d500_last"])


def _row(policy: str, role: str, n0: float, branch_near: float, err: float, late: float = 0.0) -> dict[str, object]:
    return {"policy": policy, "role": role, "share_N0": n0, "share_td3_branch_contact_near": branch_near,
            "near_decisions": 40, "front_error_p50_m": err, "share_seen_late": late, "first_seen_p50": 4.0,
            "unavoidable_p50": 9.0}


def test_finding_applies_each_rule_at_its_threshold():
    table = pd.DataFrame([
        _row("ref", "rescue", 0.1, 0.5, 0.2),
        _row("a", "failure", 0.6, 0.5, 0.2),  # TD3 alone (0.6 >= 0.5 and 0.5 points above the reference)
        _row("b", "failure", 0.55, 0.05, 0.2),  # TD3 alone and a blind lookahead
        _row("c", "failure", 0.2, 0.5, 0.75),  # the front prediction (0.55 m above the reference)
        _row("d", "failure", 0.45, 0.1, 0.6, 0.49),  # none: just below every threshold
        _row("e", "failure", 0.45, 0.1, 0.6, 0.5),  # seen too late only
    ])
    lines = {ln.split("**")[1]: ln for ln in finding(table, 10)}
    assert "TD3 alone" in lines["a"] and "blind" not in lines["a"] and "front" not in lines["a"]
    assert "TD3 alone" in lines["b"] and "blind lookahead" in lines["b"]
    assert "front prediction" in lines["c"] and "TD3 alone" not in lines["c"]
    assert "none of the causes stated first" in lines["d"] and "too late" not in lines["d"]
    assert "none of the causes stated first" in lines["e"] and "seen too late: in 50%" in lines["e"]
    assert finding(table[table["role"] == "failure"], 10) == ["No reference policy was traced: no finding."]


def test_lateness_counts_runs_whose_first_warning_came_after_the_last_avoidable_step():
    rows = []
    for run, (unav, warned) in enumerate([(8.0, [12, 11, 3]), (8.0, [8, 2]), (5.0, [])]):
        for stc in range(15, 0, -1):
            rows.append({"scenario": "AAAA", "event_id": f"e{run}", "steps_to_contact": stc, "N": 1, "H": 0.9,
                         "a_td3": 0.0, "a_cacc": 0.0, "front_error_m": 0.0, "policy": "p", "role": "failure",
                         "td3_branch_min_gap": -1.0 if stc in warned else 1.0, "unavoidable_steps": unav})
    t = summary(pd.DataFrame(rows), 10).iloc[0]
    # run 0 warned 12 steps before (still avoidable), run 1 at 8 (= unavoidable from 8 on), run 2 never
    assert (t["share_seen_late"], t["first_seen_p50"], t["unavoidable_p50"]) == (pytest.approx(2 / 3), 8.0, 8.0)


def test_lookahead_reading_behind_a_steady_head():
    """Head at constant speed: the front rollout predicts it exactly; the TD3 branch keeps a positive gap."""
    cfg = build_config("akhcfs", None, [])
    net = load_policy(cfg, SHIPPED).net
    v, gap, length = 20.0, 12.0, cfg.vehicle.length
    st = PlatoonState(7, [100.0, 100.0 - length - gap], [v, v], [0.0, 0.0], (False, True), length, cfg.sim.dt)
    m = cfg.akhcfs.horizon
    xp, low = lookahead_reading(cfg, net, st, 1, m)
    assert xp == pytest.approx(100.0 + m * cfg.sim.dt * v, abs=1e-9)
    assert 0.0 < low <= gap + 1.0
    assert lookahead_reading(cfg, net, st, 1, 3)[0] == pytest.approx(100.0 + 3 * cfg.sim.dt * v, abs=1e-9)


@pytest.fixture(scope="module")
def contact():
    """AK-HCFS with a weak brake behind an unavoidable stop from 30 m/s: where and when it collides."""
    ev = braking_event(9.0, 30.0)
    cfg = build_config("akhcfs", None, ["av.a_bound=1.5"])
    backend = make_backend("sumo", cfg)
    try:
        res = run_event(ev, "AAAA", make_controller("akhcfs", cfg), cfg, backend=backend)
    finally:
        backend.close()
    assert res.collision
    return ev, res


def test_trace_run_reads_the_window_before_the_contact(contact, monkeypatch):
    ev, res = contact
    import akhcfs_sumo.study.diagnosis as diag

    monkeypatch.setattr(diag, "policy_overrides", lambda _p: ["av.a_bound=1.5"])  # the shipped policy, weak brake
    job = TracedRun("d500_x", "failure", "AAAA", ev.event_id, int(res.collision_step), int(res.collision_follower),
                    True)
    rows = trace_run(job, ev, SHIPPED)
    n_w = round(WINDOW_S / 0.1)
    assert len(rows) == min(n_w, job.contact_step)  # one decision per step of the window, of the colliding AV
    assert [r["steps_to_contact"] for r in rows] == list(range(len(rows), 0, -1))
    assert all(r["ego"] == job.ego and r["gap"] > 0.0 for r in rows)
    last = rows[-1]
    assert last["gap_after_m"] <= 0.0  # the last decision's reading reaches the contact
    assert all(math.isfinite(r["front_error_m"]) and math.isfinite(r["td3_branch_min_gap"]) for r in rows)
    assert len({r["unavoidable_steps"] for r in rows}) == 1 and 0 <= rows[0]["unavoidable_steps"] <= job.contact_step
    table = summary(pd.DataFrame(rows), 10)
    assert table.loc[0, "near_decisions"] == 10 and table.loc[0, "decisions"] == len(rows)
    wrong = TracedRun(**{**job.__dict__, "contact_step": job.contact_step + 1})
    with pytest.raises(UserError, match="does not collide at step"):
        trace_run(wrong, ev, SHIPPED)


def test_write_page_writes_the_tables_the_figure_and_the_finding(tmp_path):
    rows = []
    for policy, role, n in (("d500_a", "failure", 0), ("s1", "rescue", 1)):
        for stc in range(30, 0, -1):
            rows.append({"policy": policy, "role": role, "scenario": "AAAA", "event_id": "e0", "ego": 2,
                         "k": 100 - stc, "steps_to_contact": stc, "N": n, "H": 0.9, "a_td3": 1.0, "a_cacc": 0.0,
                         "a": 1.0, "front_error_m": 0.1 * stc, "td3_branch_min_gap": -1.0 if stc < 5 else 2.0,
                         "gap": 3.0, "gap_after_m": 1.0, "unavoidable_steps": 12.0 if role == "failure" else math.nan})
    record = {"code_version": "abc", "study": "s", "horizon": 10, "policies": {"d500_a": "f" * 64, "s1": "0" * 64},
              "wall_s": 1.0}
    page = write_page(tmp_path, pd.DataFrame(rows), record)
    md = page.read_text()
    assert "| d500_a | failure | 1 | 30 | 1.000 |" in md and "## Finding" in md
    assert "- **d500_a**: TD3 alone: N = 0 in 100% of the decisions (reference 0%)" in md
    assert "seen too late: in 100% of the runs" in md  # first warned 4 steps before, unavoidable from 12
    assert (tmp_path / "diagnosis" / "diagnosis.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(pd.read_csv(tmp_path / "diagnosis" / "decisions.csv")) == 60
