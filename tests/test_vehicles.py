"""Physics of the vehicle models: IDM behaviour, the lag of Eq. (22), CACC convergence (Eq. 5)."""

import math

import numpy as np
import pytest

from akhcfs_sumo.config import Config, load_config
from akhcfs_sumo.controllers.cacc import (
    CACCController,
    cacc_acceleration,
    cacc_command,
    cacc_params,
    spacing_error,
    spacing_error_rate,
)
from akhcfs_sumo.vehicles.idm import idm_next_speed, idm_params
from akhcfs_sumo.vehicles.lag import clip_command, lag_params, lag_step
from akhcfs_sumo.vehicles.platoon import PlatoonModel, PlatoonState, initial_state

IDM = idm_params(Config())  # Table 1, dt = 0.1 s


def test_idm_free_road_accelerates_at_a_max_and_tops_at_v_desired():
    p = IDM
    assert p.dt == 0.1
    v1 = idm_next_speed(0.0, 0.0, 1e6, p)
    assert v1 == pytest.approx(0.1 * p.accel)
    v = 39.0
    for _ in range(5000):
        v = idm_next_speed(v, 50.0, 1e6, p)
    assert v == pytest.approx(p.v_desired, abs=1e-3) and v <= p.v_desired


def test_idm_stops_at_min_gap_behind_a_standing_obstacle():
    """An IDM car approaching a standing car stops about d_0 short of it, never touching it."""
    p, dt = IDM, IDM.dt
    x, v = 0.0, 15.0
    obstacle_rear = 200.0
    for _ in range(3000):
        v = idm_next_speed(v, 0.0, obstacle_rear - x, p)
        x += dt * v
    gap = obstacle_rear - x
    assert v == pytest.approx(0.0, abs=1e-6)
    assert gap > 0.0 and gap == pytest.approx(p.min_gap, abs=0.1)


def test_idm_steady_state_gap_matches_equilibrium():
    """Behind a leader at constant speed the IDM gap converges to s* / sqrt(1 - (v/v0)^4) (Eq. 23 = 0)."""
    p, dt, vl, L = IDM, IDM.dt, 15.0, 5.0
    xl, x, v = 100.0, 60.0, 15.0
    for _ in range(6000):
        v = idm_next_speed(v, vl, xl - L - x, p)
        x += dt * v
        xl += dt * vl
    s_eq = (p.min_gap + vl * p.tau) / math.sqrt(1.0 - (vl / p.v_desired) ** 4)
    assert v == pytest.approx(vl, abs=1e-6)
    assert xl - L - x == pytest.approx(s_eq, rel=1e-4)


def test_idm_braking_is_limited_by_emergency_decel():
    p = IDM
    v1 = idm_next_speed(20.0, 0.0, 0.5, p)
    assert v1 == pytest.approx(20.0 - 0.1 * p.emergency_decel)


def test_idm_params_follow_the_configuration():
    p = idm_params(load_config(None, ["idm.accel=2.5", "sim.dt=0.05"]))
    assert (p.accel, p.dt) == (2.5, 0.05) and (p.decel, p.min_gap, p.tau, p.v_desired) == (3.5, 1.08, 1.22, 39.48)
    assert idm_next_speed(0.0, 0.0, 1e6, p) == pytest.approx(0.05 * 2.5)


def test_lag_first_order_response():
    """A step command: a(t) rises as 1 - (1 - dt/tau)^k (Euler) or 1 - exp(-t/tau) (exact); bounded by a_bound."""
    for disc in ("euler", "exact"):
        p = lag_params(load_config(None, [f"av.lag_discretisation={disc}"]))
        assert p.exact is (disc == "exact") and (p.tau, p.a_bound, p.dt) == (0.4, 3.0, 0.1)
        v, a = 10.0, 0.0
        accs = []
        for _ in range(50):
            v, a = lag_step(v, a, 10.0, p)  # command beyond the bound: clipped to 3
            accs.append(a)
        k = np.arange(1, 51)
        expect = 3.0 * (1 - (1 - 0.1 / 0.4) ** k) if disc == "euler" else 3.0 * (1 - np.exp(-0.1 * k / 0.4))
        np.testing.assert_allclose(accs, expect, rtol=1e-12)
        assert max(accs) <= 3.0


def test_lag_never_reverses_and_nan_brakes():
    v, a = lag_step(0.1, -3.0, -3.0, lag_params(Config()))
    assert v == 0.0 and a == pytest.approx(-1.0)
    assert clip_command(float("nan"), 3.0) == -3.0
    assert clip_command(-7.0, 3.0) == -3.0 and clip_command(1.5, 3.0) == 1.5
    v, a = lag_step(10.0, 0.0, float("nan"), lag_params(Config()))  # NaN command: full braking through the lag
    assert a == pytest.approx(0.25 * -3.0) and v == pytest.approx(10.0 - 0.1 * 0.75)


def test_cacc_formula_eqs_3_to_5():
    p = cacc_params(Config())
    assert (p.kp, p.kd, p.t_hw, p.standstill_gap, p.a_bound, p.dt) == (0.45, 0.25, 0.6, 2.0, 3.0, 0.1)
    a = cacc_acceleration(gap=8.5, v_front=10.1, v_ego=10.0, a_ego=0.5, p=p)
    e_expect = 8.5 - 2.0 - 0.6 * 10.0
    assert spacing_error(8.5, 10.0, p) == pytest.approx(e_expect)
    assert spacing_error_rate(10.1, 10.0, 0.5, p) == pytest.approx(0.1 - 0.6 * 0.5)
    assert a == pytest.approx((0.45 * e_expect + 0.25 * (0.1 - 0.6 * 0.5)) / 0.1)
    big = cacc_acceleration(gap=40.0, v_front=12.0, v_ego=10.0, a_ego=0.0, p=p)
    assert big == 3.0  # bounded to the action set of Eq. (7)
    assert cacc_command(-40.0, 0.0, 10.0, p) == -3.0


def test_cacc_difference_variant_uses_the_previous_spacing_error():
    """cacc.e_dot=difference: de/dt = (e_k - e_{k-1}) / dT from the second step on (analytic at the first)."""
    cfg = load_config(None, ["cacc.e_dot=difference"])
    p = cacc_params(cfg)
    ctl = CACCController(cfg)
    ctl.reset("A", cfg)
    s = PlatoonState(0, [100.0, 86.5], [10.1, 10.0], [0.0, 0.5], (False, True), 5.0, 0.1)
    e0 = spacing_error(8.5, 10.0, p)
    assert ctl.act(s, 1) == cacc_acceleration(8.5, 10.1, 10.0, 0.5, p)
    s.x[1], s.v[1] = 86.4, 10.2  # gap 8.6
    e1 = spacing_error(8.6, 10.2, p)
    assert ctl.act(s, 1) == pytest.approx(cacc_command(e1, (e1 - e0) / 0.1, 10.2, p), rel=1e-12)
    ctl.reset("A", cfg)  # the memory is cleared: analytic again
    assert ctl.act(s, 1) == cacc_acceleration(s.gap(1), 10.1, 10.2, 0.5, p)


@pytest.mark.parametrize("e_dot", ["analytic", "difference"])
@pytest.mark.parametrize("v_lead,gap0", [(15.0, 20.0), (8.0, 3.0), (25.0, 5.0)])
def test_cacc_settles_to_zero_spacing_error_behind_constant_speed_leader(e_dot, v_lead, gap0):
    """Eq. (5): behind a constant-speed leader the CACC follower reaches e_k = 0 (gap = s_0 + t_hw v), v = v_lead."""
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


def test_platoon_model_step_is_synchronous_idm_lag_and_euler():
    """PlatoonModel.step = every human by SUMO's IDM on the state at k, every AV by the lag, x += dt v_{k+1}."""
    cfg = Config()
    ip, lp, L, dt = idm_params(cfg), lag_params(cfg), cfg.vehicle.length, cfg.sim.dt
    rng = np.random.default_rng(4)
    model = PlatoonModel(cfg)
    for _ in range(50):
        n = 5
        x = list(np.cumsum(rng.uniform(6.0, 30.0, n))[::-1] + 100.0)
        s = PlatoonState(3, x, list(rng.uniform(0.0, 25.0, n)), [0.0, *rng.uniform(-2, 2, n - 1)],
                         (False, *(bool(b) for b in rng.integers(0, 2, n - 1))), L, dt)
        cmds = [None, *(float(c) for c in rng.uniform(-4.0, 4.0, n - 1))]
        head_v = float(rng.uniform(0.0, 25.0))
        ref_v, ref_a = [head_v], [(head_v - s.v[0]) / dt]
        for i in range(1, n):
            if s.is_av[i]:
                vn, an = lag_step(s.v[i], s.a[i], cmds[i], lp)
            else:
                vn = idm_next_speed(s.v[i], s.v[i - 1], s.x[i - 1] - L - s.x[i], ip)
                an = (vn - s.v[i]) / dt
            ref_v.append(vn)
            ref_a.append(an)
        ref_x = [s.x[i] + dt * ref_v[i] for i in range(n)]
        out = model.step(s.copy(), head_v, cmds)
        assert out.k == 4
        assert out.v == ref_v and out.a == ref_a and out.x == ref_x
