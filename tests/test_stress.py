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
    braking_event,
    event_from_speeds,
    first_follower_avoidability,
    follower_avoidability,
    full_brake,
    full_brake_margin,
    is_stress,
    last_avoidable_step,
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
    assert len(ids) == len(set(ids)) == len(BRAKE_DECELS) * len(BRAKE_SPEEDS) + 4 + 3
    assert "stress:brake_-9_v30" in ids and "stress:brake_-3_v10" in ids
    assert all(is_stress(i) and e.source == "stress" for i, e in zip(ids, evs, strict=True))
    road = road_length()
    for e in evs:
        e.validate()
        assert 20.0 <= e.duration <= 75.0
        check_fits(e, 4, cfg, road)  # fits the 3000 m road
        # the replayed head drives exactly the listed speeds: (x_{k+1} - x_k) / dt = v_{k+1}
        np.testing.assert_allclose(np.diff(e.x) / e.dt, e.v[1:], atol=1e-9)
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
