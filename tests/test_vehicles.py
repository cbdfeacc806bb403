"""Physics of the vehicle models: IDM behaviour, the lag of Eq. (22), CACC convergence (Eq. 5)."""

import math

import numpy as np
import pytest

from akhcfs_sumo.config import AVConfig, Config, IDMConfig
from akhcfs_sumo.controllers.cacc import CACCController, cacc_acceleration
from akhcfs_sumo.vehicles.idm import idm_next_speed
from akhcfs_sumo.vehicles.lag import clip_command, lag_step
from akhcfs_sumo.vehicles.platoon import PlatoonModel, initial_state


def test_idm_free_road_accelerates_at_a_max_and_tops_at_v_desired():
    p = IDMConfig()
    v1 = idm_next_speed(0.0, 0.0, 1e6, p, 0.1)
    assert v1 == pytest.approx(0.1 * p.accel)
    v = 39.0
    for _ in range(5000):
        v = idm_next_speed(v, 50.0, 1e6, p, 0.1)
    assert v == pytest.approx(p.v_desired, abs=1e-3) and v <= p.v_desired


def test_idm_stops_at_min_gap_behind_a_standing_obstacle():
    """An IDM car approaching a standing car stops about d_0 short of it, never touching it."""
    p, dt = IDMConfig(), 0.1
    x, v = 0.0, 15.0
    obstacle_rear = 200.0
    for _ in range(3000):
        v = idm_next_speed(v, 0.0, obstacle_rear - x, p, dt)
        x += dt * v
    gap = obstacle_rear - x
    assert v == pytest.approx(0.0, abs=1e-6)
    assert gap > 0.0 and gap == pytest.approx(p.min_gap, abs=0.1)


def test_idm_steady_state_gap_matches_equilibrium():
    """Behind a leader at constant speed the IDM gap converges to s* / sqrt(1 - (v/v0)^4) (Eq. 23 = 0)."""
    p, dt, vl, L = IDMConfig(), 0.1, 15.0, 5.0
    xl, x, v = 100.0, 60.0, 15.0
    for _ in range(6000):
        v = idm_next_speed(v, vl, xl - L - x, p, dt)
        x += dt * v
        xl += dt * vl
    s_eq = (p.min_gap + vl * p.tau) / math.sqrt(1.0 - (vl / p.v_desired) ** 4)
    assert v == pytest.approx(vl, abs=1e-6)
    assert xl - L - x == pytest.approx(s_eq, rel=1e-4)


def test_idm_braking_is_limited_by_emergency_decel():
    p = IDMConfig()
    v1 = idm_next_speed(20.0, 0.0, 0.5, p, 0.1)
    assert v1 == pytest.approx(20.0 - 0.1 * p.emergency_decel)


def test_lag_first_order_response():
    """A step command: a(t) rises as 1 - (1 - dt/tau)^k (Euler) or 1 - exp(-t/tau) (exact); bounded by a_bound."""
    for disc in ("euler", "exact"):
        p = AVConfig(lag_discretisation=disc)
        v, a = 10.0, 0.0
        accs = []
        for _ in range(50):
            v, a = lag_step(v, a, 10.0, p, 0.1)  # command beyond the bound: clipped to 3
            accs.append(a)
        k = np.arange(1, 51)
        expect = 3.0 * (1 - (1 - 0.1 / 0.4) ** k) if disc == "euler" else 3.0 * (1 - np.exp(-0.1 * k / 0.4))
        np.testing.assert_allclose(accs, expect, rtol=1e-12)
        assert max(accs) <= 3.0


def test_lag_never_reverses_and_nan_brakes():
    v, a = lag_step(0.1, -3.0, -3.0, AVConfig(), 0.1)
    assert v == 0.0 and a == pytest.approx(-1.0)
    assert clip_command(float("nan"), 3.0) == -3.0
    assert clip_command(-7.0, 3.0) == -3.0 and clip_command(1.5, 3.0) == 1.5


def test_cacc_formula_eqs_3_to_5():
    p = Config().cacc
    a, e = cacc_acceleration(gap=8.5, v_front=10.1, v_ego=10.0, a_ego=0.5, e_prev=None, p=p, dt=0.1)
    e_expect = 8.5 - 2.0 - 0.6 * 10.0
    assert e == pytest.approx(e_expect)
    assert a == pytest.approx((0.45 * e_expect + 0.25 * (0.1 - 0.6 * 0.5)) / 0.1)
    big, _ = cacc_acceleration(gap=40.0, v_front=12.0, v_ego=10.0, a_ego=0.0, e_prev=None, p=p, dt=0.1)
    assert big == 3.0  # bounded to the action set of Eq. (7)


@pytest.mark.parametrize("e_dot", ["analytic", "difference"])
@pytest.mark.parametrize("v_lead,gap0", [(15.0, 20.0), (8.0, 3.0), (25.0, 5.0)])
def test_cacc_settles_to_zero_spacing_error_behind_constant_speed_leader(e_dot, v_lead, gap0):
    """Eq. (5): behind a constant-speed leader the CACC follower reaches e_k = 0 (gap = s_0 + t_hw v), v = v_lead."""
    from akhcfs_sumo.config import load_config

    cfg = load_config(None, [f"cacc.e_dot={e_dot}"])
    L = cfg.vehicle.length
    st = initial_state(v_lead, 200.0, "A", cfg)
    st.x[1] = 200.0 - L - gap0
    st.v[1] = v_lead * 0.8
    ctl = CACCController(cfg)
    ctl.reset("A", cfg)
    model = PlatoonModel(cfg)
    errors = []
    for _ in range(1200):
        u = ctl.act(st, 1)
        model.step(st, v_lead, [None, u])
        errors.append(st.gap(1) - cfg.cacc.standstill_gap - cfg.cacc.t_hw * st.v[1])
    assert abs(errors[-1]) < 1e-6
    assert st.v[1] == pytest.approx(v_lead, abs=1e-6)
    assert st.gap(1) > 0
