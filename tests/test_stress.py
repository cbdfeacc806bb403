"""Stress events and the full-braking avoidability calculation, on hand-checkable cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.sim.model import ModelBackend
from akhcfs_sumo.sim.run import Trace, head_start_position, run_event
from akhcfs_sumo.stress import (
    BRAKE_DECELS,
    BRAKE_SPEEDS,
    CUT_INS,
    CUT_OUTS,
    STOPS,
    braking_event,
    cut_in_event,
    cut_out_event,
    event_from_speeds,
    first_follower_avoidability,
    follower_avoidability,
    full_brake,
    full_brake_margin,
    hard_stop_event,
    is_stress,
    last_avoidable_step,
    onset_step,
    predecessor_track,
    stress_events,
    stress_table,
)


def stopping_distance(v0: float, cfg: Config) -> float:
    """Distance an AV at v0 (performed acceleration 0) covers under full braking, by the recursion written out:
    a_{k+1} = a_k + dt/tau (-a_bound - a_k); v_{k+1} = max(0, v_k + dt a_{k+1}); x_{k+1} = x_k + dt v_{k+1}."""
    dt, tau, ab = cfg.sim.dt, cfg.av.lag_tau, cfg.av.a_bound
    a, v, x = 0.0, v0, 0.0
    while v > 0.0:
        a = a + dt / tau * (-ab - a)
        v = max(0.0, v + dt * a)
        x += dt * v
    return x


def test_stress_set_ids_lengths_and_replay(cfg):
    from akhcfs_sumo.sim.cosim import road_length
    from akhcfs_sumo.sim.run import check_fits

    evs = stress_events()
    ids = [e.event_id for e in evs]
    assert len(ids) == len(set(ids)) == len(BRAKE_DECELS) * len(BRAKE_SPEEDS) + 4 + 3 + len(STOPS) + len(CUT_OUTS) \
        + len(CUT_INS) == 40
    assert "stress:brake_-9_v30" in ids and "stress:brake_-3_v10" in ids
    assert "stress:stop_v33_d3.5" in ids and "stress:cutout_v25_g80_u5" in ids and "stress:cutin_v15_h0.3" in ids
    assert all(is_stress(i) and e.source == "stress" for i, e in zip(ids, evs, strict=True))
    road = road_length()
    for e in evs:
        e.validate()
        assert 20.0 <= e.duration <= 75.0
        check_fits(e, 4, cfg, road)  # fits the 3000 m road
        # the replayed head drives exactly the listed speeds: (x_{k+1} - x_k) / dt = v_{k+1}, but over a cut-out's jump
        steps = np.diff(e.x) / e.dt - e.v[1:]
        jump = e.meta.get("head_jump")
        if jump:
            assert steps[jump["step"]] * e.dt == pytest.approx(e.meta.get("gap_jump", 0.0), abs=1e-9)
            steps[jump["step"]] = 0.0
        np.testing.assert_allclose(steps, 0.0, atol=1e-9)
        s = onset_step(e)
        if s:  # steady state up to the onset row, the manoeuvre visible from it
            assert np.all(e.v[:s] == e.v[0]) and (e.v[s] != e.v[0] or jump)
            assert s * e.dt == pytest.approx(30.0, abs=0.11)
    b = braking_event(5.0, 20.0)
    assert b.v[0] == 20.0 and b.v[-1] == 0.0 and abs(b.v[1] - 19.5) < 1e-12  # 5 m/s^2 from step 0
    assert b.duration >= 20.0 + 4.0 - 0.1  # 4 s of braking + 20 s standstill


def test_full_brake_by_hand(cfg):
    # v0 = 1 m/s, a0 = 0, dt 0.1, tau 0.4, a_bound 3: a_1 = 0.25 * -3 = -0.75, v_1 = 0.925, x_1 = 0.0925;
    # a_2 = -0.75 + 0.25 * (-3 + 0.75) = -1.3125, v_2 = 0.79375, x_2 = 0.171875; a_3 = -1.734375, v_3 = 0.6203125;
    # a_4 = -2.05078125, v_4 = 0.415234375; a_5 = -2.2880859375, v_5 = 0.18642578125; v_6 = max(0, ...) = 0.
    xs, vs = full_brake(0.0, 1.0, 0.0, 8, cfg)
    np.testing.assert_allclose(vs[:7], [1.0, 0.925, 0.79375, 0.6203125, 0.415234375, 0.18642578125, 0.0], atol=1e-12)
    np.testing.assert_allclose(xs[:3], [0.0, 0.0925, 0.171875], atol=1e-12)
    assert xs[-1] == pytest.approx(0.0925 + 0.079375 + 0.06203125 + 0.0415234375 + 0.018642578125, abs=1e-12)
    assert xs[-1] == pytest.approx(stopping_distance(1.0, cfg), abs=1e-12)


@pytest.mark.parametrize("v0", [5.0, 10.0, 25.0])
def test_standing_obstacle_avoidable_iff_gap_exceeds_stopping_distance(cfg, v0):
    d = stopping_distance(v0, cfg)
    # bounds by hand: at least the lag-free v0^2 / (2 a_bound), at most that plus the lag's v0 * tau
    assert v0 ** 2 / (2 * cfg.av.a_bound) < d < v0 ** 2 / (2 * cfg.av.a_bound) + v0 * cfg.av.lag_tau
    L = cfg.vehicle.length
    for margin, expect in ((0.01, True), (-0.01, False)):
        gap = d + margin
        pred = np.full(400, gap + L)  # predecessor's front bumper, standing; ego's front bumper starts at 0
        r = full_brake_margin(pred, 0.0, v0, 0.0, cfg)
        assert r.avoidable is expect
        assert r.min_gap == pytest.approx(margin, abs=1e-9)


def test_constant_speed_leader_is_always_avoidable(cfg):
    v = 20.0
    pred = 12.0 + cfg.vehicle.length + v * cfg.sim.dt * np.arange(300)
    r = full_brake_margin(pred, 0.0, v, 0.0, cfg)
    assert r.avoidable and r.min_gap > 12.0


def test_first_follower_emergency_brakings(cfg):
    easy = first_follower_avoidability(braking_event(3.0, 10.0), 4, cfg)
    assert easy.avoidable and 1.0 < easy.min_gap < 5.0
    # the AV's own bound: the leader (no lag) covers sum_k dt (20 - 0.3 k) until it stops, the AV its lagged
    # stopping distance; the AV is faster throughout, so the smallest gap is the final one: 12 m + D_lead - D_av
    same = first_follower_avoidability(braking_event(3.0, 20.0), 4, cfg)
    d_lead = sum(cfg.sim.dt * max(0.0, 20.0 - 0.3 * k) for k in range(1, 100))
    assert same.avoidable and same.min_gap == pytest.approx(12.0 + d_lead - stopping_distance(20.0, cfg), abs=1e-9)
    hard = first_follower_avoidability(braking_event(9.0, 30.0), 4, cfg)
    # leader stops in 50 m, the AV needs about 12 + 150 m: some 90 m short of the 18 m initial gap
    assert not hard.avoidable and hard.min_gap < -80.0
    rows = {r["event_id"]: r for r in stress_table(stress_events(), cfg)}
    assert rows["stress:brake_-3_v30"]["first_follower_avoidable"]
    assert not rows["stress:brake_-5_v10"]["first_follower_avoidable"]
    # a first follower's verdict does not depend on the platoon length
    assert first_follower_avoidability(braking_event(5.0, 10.0), 3, cfg) == \
        first_follower_avoidability(braking_event(5.0, 10.0), 4, cfg)


def trace_of(x: np.ndarray, v: np.ndarray, a: np.ndarray | None = None, cfg: Config | None = None) -> Trace:
    cfg = cfg or Config()
    n = x.shape[1]
    return Trace(x, v, np.zeros_like(v) if a is None else a, np.full((len(x) - 1, n), np.nan), cfg.sim.dt,
                 (False,) + (True,) * (n - 1), cfg.vehicle.length)


def test_last_avoidable_step_against_a_standing_vehicle(cfg):
    # follower 2 closes at a constant 10 m/s on follower 1 standing still; head far ahead (irrelevant)
    dt, L, v0 = cfg.sim.dt, cfg.vehicle.length, 10.0
    k_c = 60
    x2 = v0 * dt * np.arange(k_c + 1)
    x1 = np.full(k_c + 1, x2[k_c] + L)  # gap reaches 0 at row k_c
    x0 = x1 + 100.0
    tr = trace_of(np.stack([x0, x1, x2], axis=1), np.stack([np.zeros(k_c + 1), np.zeros(k_c + 1),
                                                            np.full(k_c + 1, v0)], axis=1), cfg=cfg)
    s = last_avoidable_step(tr, 2, k_c, cfg)
    d = stopping_distance(v0, cfg)
    gaps = x1 - L - x2
    assert gaps[s] > d >= gaps[s + 1]  # the last row with more room than the stopping distance
    # the track of a standing predecessor does not move when extended (the hardest stop from 0 m/s is 0 m/s)
    pred, extended = predecessor_track(tr, 2, cfg)
    assert extended is True and np.all(pred[k_c:] == pred[k_c])


def test_predecessor_track_extension_is_the_hardest_stop(cfg):
    dt = cfg.sim.dt
    n = 20
    x1 = 50.0 + 20.0 * dt * np.arange(n)
    tr = trace_of(np.stack([x1 + 30.0, x1, x1 - 30.0], axis=1), np.full((n, 3), 20.0), cfg=cfg)
    pred, extended = predecessor_track(tr, 2, cfg)
    assert extended
    ext = np.diff(pred[n - 1:]) / dt  # speeds after the known horizon: 20 - 9 dt k, floored at 0
    np.testing.assert_allclose(ext[:3], [20.0 - 0.9, 20.0 - 1.8, 20.0 - 2.7], atol=1e-9)
    assert ext[-1] == 0.0
    ev = event_from_speeds(np.full(n, 20.0), "stress:const")  # the whole event known: no extension
    pred2, ext2 = predecessor_track(tr, 2, cfg, event=ev)
    assert not ext2 and len(pred2) == n


def test_avoidability_of_a_real_run_matches_the_event_check(cfg):
    ev = braking_event(9.0, 30.0)
    res = run_event(ev, "AAAA", make_controller("cacc", cfg), cfg, backend=ModelBackend(cfg))
    assert res.collision and res.collision_pair[0].startswith("f1_")
    assert res.collision_follower == 1 and res.collision_source == "gap"
    # follower 1's check through the trace equals the event-level check (the head replays the event exactly)
    r_tr = follower_avoidability(res.trace, 1, cfg, event=ev)
    r_ev = first_follower_avoidability(ev, 4, cfg)
    assert r_tr.avoidable is r_ev.avoidable is False
    assert r_tr.min_gap == pytest.approx(r_ev.min_gap, abs=1e-6)
    assert last_avoidable_step(res.trace, 1, res.collision_step, cfg, event=ev) is None
    assert head_start_position(ev, 4, cfg) == pytest.approx(res.trace.x[0, 0])
    assert math.isfinite(r_tr.min_gap)


def test_strict_avoidability_is_the_step_0_check_one_row_later(cfg):
    """A hard stop from the steady state is a step-0 braking whose follower reacts one row later (strictly, at the
    first row where the head is slower): from the row before, the two checks are the same geometry."""
    for v0, d in STOPS:
        stop, brake = hard_stop_event(v0, d), braking_event(d, v0)
        s = onset_step(stop)
        assert stop.v[s] == pytest.approx(v0 - d * stop.dt) and stop.v[s - 1] == v0
        strict = first_follower_avoidability(stop, 4, cfg)
        assert strict.start_step == s
        lenient = first_follower_avoidability(brake, 4, cfg)
        # the same check started one row earlier (the follower brakes together with the head) is the step-0 one
        x_head0 = head_start_position(stop, 4, cfg)
        head = x_head0 + stop.x - stop.x[0]
        x_f = x_head0 - max(0.6 * v0, 2.0) - cfg.vehicle.length + (s - 1) * stop.dt * v0
        early = full_brake_margin(head[s - 1:], x_f, v0, 0.0, cfg, start_step=s - 1)
        assert early.min_gap == pytest.approx(lenient.min_gap, abs=1e-6) and early.avoidable is lenient.avoidable
        assert strict.min_gap < lenient.min_gap  # strict: one row less to brake
    # strictly, the stops at 3.5 m/s^2 (> a_bound) are unavoidable, the others avoidable
    assert [first_follower_avoidability(hard_stop_event(v0, d), 4, cfg).avoidable for v0, d in STOPS] == \
        [d < 3.5 for v0, d in STOPS]


def test_braking_from_step_0_would_call_every_new_manoeuvre_avoidable(cfg):
    """The lenient check (full braking from row 0, long before the manoeuvre) finds every hard stop, cut-out and
    cut-in avoidable; the strict one (from the steady state at the onset) finds 5 of the 21 unavoidable."""
    evs = [e for e in stress_events() if onset_step(e) > 0]
    assert len(evs) == 21
    lenient = []
    for ev in evs:
        x_head0 = head_start_position(ev, 4, cfg)
        v0 = float(ev.v[0])
        lenient.append(full_brake_margin(x_head0 + ev.x - ev.x[0], x_head0 - max(0.6 * v0, 2.0) - cfg.vehicle.length,
                                         v0, 0.0, cfg).avoidable)
    strict = {ev.event_id: first_follower_avoidability(ev, 4, cfg).avoidable for ev in evs}
    assert all(lenient)
    assert sorted(k for k, v in strict.items() if not v) == [
        "stress:cutout_v25_g20_u5", "stress:cutout_v25_g50_u5", "stress:stop_v15_d3.5", "stress:stop_v24_d3.5",
        "stress:stop_v33_d3.5"]


def test_cut_out_and_cut_in_checks_by_hand(cfg):
    # a cut-out's margin grows one for one with the gap jump (same follower, same leader behind the jump)
    m = {g: first_follower_avoidability(cut_out_event(15.0, g, 5.0), 4, cfg).min_gap for g in (20.0, 50.0, 80.0)}
    assert m[50.0] - m[20.0] == pytest.approx(30.0, abs=1e-6) and m[80.0] - m[50.0] == pytest.approx(30.0, abs=1e-6)
    # against a leader at 5 m/s: at the onset row the follower at 15 m/s has the gap g0 + G less the step of the jump
    # (the new leader drove 5 m/s over it); it brakes to 5 m/s; the margin is that gap minus the distance it gains
    dt, tau, ab = cfg.sim.dt, cfg.av.lag_tau, cfg.av.a_bound
    a, v, gained, lowest = 0.0, 15.0, 0.0, math.inf
    gap = 0.6 * 15.0 + 20.0 - dt * (15.0 - 5.0)
    while v > 5.0:  # the gap shrinks while the follower is faster; the lowest gap is where it is no more
        a = a + dt / tau * (-ab - a)
        v = max(0.0, v + dt * a)
        gained += dt * (v - 5.0)
        lowest = min(lowest, gap - gained)
    assert m[20.0] == pytest.approx(lowest, abs=1e-6)
    # a cut-in at h s ahead of the reference follower at v0: the first gap is h v0; the entering vehicle drives v0 - 3
    for v0, h, u in CUT_INS:
        ev = cut_in_event(v0, h, u)
        r = first_follower_avoidability(ev, 4, cfg)
        assert r.start_step == onset_step(ev)
        a, v, gained, lowest = 0.0, v0, 0.0, math.inf
        while v > u:
            a = a + dt / tau * (-ab - a)
            v = max(0.0, v + dt * a)
            gained += dt * (v - u)
            lowest = min(lowest, h * v0 - gained)
        assert r.min_gap == pytest.approx(lowest, abs=1e-6), (v0, h)


@pytest.mark.parametrize("backend", ["model", "sumo"])
def test_cut_in_and_cut_out_move_the_head_in_the_run(cfg, backend):
    """The head is placed where the manoeuvre says: a cut-in at h x v_1 ahead of follower 1's actual state, a
    cut-out G m ahead; it then drives the new leader's speed with zero acceleration; SUMO and the model agree."""
    from akhcfs_sumo.sim.backend import make_backend

    cin, cout = cut_in_event(25.0, 0.3, 22.0), cut_out_event(15.0, 50.0, 5.0)
    for ev in (cin, cout):  # CACC behind a human: no run-ending contact on either (no policy involved)
        res = run_event(ev, "HAHH", make_controller("cacc", cfg), cfg, backend=make_backend(backend, cfg))
        tr, s = res.trace, onset_step(ev)
        assert not res.collision and res.steps == len(ev.x) - 1
        if ev is cin:
            assert tr.x[s, 0] - tr.x[s, 1] == pytest.approx(cfg.vehicle.length + 0.3 * tr.v[s, 1], abs=1e-9)
        else:
            assert tr.x[s, 0] - tr.x[s - 1, 0] == pytest.approx(50.0 + cfg.sim.dt * 5.0, abs=1e-9)
        assert tr.v[s, 0] == pytest.approx(ev.v[s]) and tr.a[s, 0] == 0.0 and tr.v[s - 1, 0] == ev.v[0]
        np.testing.assert_allclose(np.diff(tr.x[s:, 0]), cfg.sim.dt * ev.v[s + 1:], atol=1e-9)
    model = run_event(cin, "AHAA", make_controller("cacc", cfg), cfg, backend=make_backend("model", cfg))
    other = run_event(cin, "AHAA", make_controller("cacc", cfg), cfg, backend=make_backend(backend, cfg))
    np.testing.assert_allclose(other.trace.x, model.trace.x, atol=1e-9)


def test_head_jump_events_run_alone_in_sweeps(cfg):
    from akhcfs_sumo.sweep.tasks import Task
    from akhcfs_sumo.sweep.worker import batchable

    evs = {e.event_id: e for e in stress_events()}
    jump = Task("k1", "run", "cacc", (), cfg, "h", "AAAA", evs["stress:cutin_v15_h0.3"], 0, stress=True)
    plain = Task("k2", "run", "cacc", (), cfg, "h", "AAAA", evs["stress:stop_v15_d2"], 0, stress=True)
    assert not batchable(jump) and batchable(plain)


def test_hybrid_worse_runs_lists_only_avoidable_collisions_a_base_avoided():
    import pandas as pd

    from akhcfs_sumo.report.tables import hybrid_worse_runs

    rows = []
    for c, sc, ev, col in [("akhcfs", "HHHA", "stress:e1", True), ("td3", "HHHA", "stress:e1", False),
                           ("cacc", "HHHA", "stress:e1", True),
                           ("akhcfs", "AAAA", "stress:e1", True), ("td3", "AAAA", "stress:e1", True),
                           ("cacc", "AAAA", "stress:e1", True),
                           ("akhcfs", "AAAA", "stress:e2", True), ("td3", "AAAA", "stress:e2", False),
                           ("cacc", "AAAA", "stress:e2", False)]:
        rows.append({"controller": c, "scenario": sc, "event_id": ev, "seed": 0, "collision": col,
                     "collision_step": 300 if col else -1, "collision_follower": 1.0 if col else float("nan"),
                     "first_follower_avoidable": ev == "stress:e1"})
    runs = pd.DataFrame(rows)
    hw = hybrid_worse_runs(runs, ["td3", "hcfs", "akhcfs", "cacc"])
    assert hw["checked"] and hw["pairs"] == 2 and hw["bases"] == ["td3", "cacc"]
    assert hw["rows"] == [{"event_id": "stress:e1", "scenario": "HHHA", "seed": 0, "collision_step": 300,
                           "collision_follower": 1, "no_collision": ["td3"]}]
    assert not hybrid_worse_runs(runs[runs["controller"] != "akhcfs"], ["td3", "cacc"])["checked"]
