"""State (Eq. 6) and reward (Eqs. 8-15) with their documented edge cases."""

import math

import numpy as np
import pytest

from akhcfs_sumo.config import Config, RewardConfig, load_config
from akhcfs_sumo.mdp import (
    REWARD_TERM_NAMES,
    comfort_term,
    observation,
    reward,
    reward_array,
    reward_params,
    reward_terms,
    state_vector,
    step_reward,
    ttc,
    ttc_array,
)
from akhcfs_sumo.vehicles.platoon import PlatoonState

P = reward_params(Config())
P_LITERAL = reward_params(load_config(None, ["reward.comfort_scale=literal"]))


def test_observation_eq6():
    s = PlatoonState(0, [100.0, 80.0, 60.0], [20.0, 18.0, 17.0], [0, 0, 0], (False, True, True), 5.0, 0.1)
    assert observation(s, 2) == (15.0, 1.0, 17.0, 35.0, 3.0)
    assert observation(s, 1) == (15.0, 2.0, 18.0, 15.0, 2.0)
    assert state_vector(80.0, 18.0, 100.0, 20.0, 60.0, 17.0, 5.0) == observation(s, 2)


def test_ttc_edge_cases():
    assert ttc(10.0, -2.0) == 5.0
    assert ttc(10.0, 0.0) == math.inf  # equal speeds: never collides
    assert ttc(10.0, 1.0) == math.inf  # opening gap
    assert ttc(0.0, -1.0) == 0.0 and ttc(-0.5, 2.0) == 0.0  # contact / overlap
    arr = ttc_array(np.array([10.0, 10.0, 10.0, 0.0]), np.array([-2.0, 0.0, 1.0, -1.0]))
    np.testing.assert_array_equal(arr, [5.0, np.inf, np.inf, 0.0])
    grid = ttc_array(np.array([[10.0, 0.0], [3.0, -1.0]]), -2.0)  # shape kept, v_error broadcast
    np.testing.assert_array_equal(grid, [[5.0, 0.0], [1.5, 0.0]])


def test_safety_term_eq11():
    # TTC = 1.35 s -> log(0.5); TTC > 2.7 -> 0; contact -> log(floor / 2.7), finite
    f_safe = reward_terms(13.5, -10.0, 0.0, 0.0, 0.0, P)[2]
    assert f_safe == pytest.approx(math.log(0.5))
    assert reward_terms(30.0, -10.0, 0.0, 0.0, 0.0, P)[2] == 0.0
    contact = reward_terms(0.0, -1.0, 0.0, 0.0, 0.0, P)[2]
    assert contact == pytest.approx(math.log(0.01 / 2.7)) and math.isfinite(contact)
    assert reward_terms(-2.0, 3.0, 0.0, 0.0, 0.0, P)[2] == contact  # overlap is contact, whatever the speeds
    assert reward_terms(10.0, 0.0, 0.0, 0.0, 0.0, P)[2] == 0.0  # not closing: no safety cost


def test_other_terms():
    f_stab, f_cft, f_safe, f_eff = reward_terms(x_error=12.0, v_error=1.0, v_ego=10.0, v_error_0=-3.948, jerk=30.0,
                                                p=P)
    assert f_stab == pytest.approx(-0.1)  # Eq. (8): |dv0| / v_max
    assert f_cft == pytest.approx(-0.5)  # Eq. (9): jerk 30 = half the largest jerk 2*3/0.1
    assert f_safe == 0.0
    assert f_eff == pytest.approx(-(12.0 - 6.0) / 100.0)  # Eqs. (13)-(14)
    total = reward(12.0, 1.0, 10.0, -3.948, 30.0, P)
    assert total == pytest.approx(-0.1 - 0.5 + 0.0 - 0.06)  # Eq. (15)
    assert total == f_stab + f_cft + f_safe + f_eff
    lit = reward_terms(12.0, 1.0, 10.0, 0.0, 30.0, P_LITERAL)
    assert lit[1] == pytest.approx(-30.0 / (2 * 3.0 * 0.1))
    assert comfort_term(-30.0, P) == comfort_term(30.0, P) == f_cft
    assert comfort_term(30.0, P_LITERAL) == lit[1] and comfort_term(0.0, P) == 0.0


def reference_terms(xe, ve, vego, ve0, jerk, p):
    """Eqs. (8)-(15) written out independently with numpy (the pre-restructuring vector implementation)."""
    xe, ve, vego, ve0, jerk = (np.asarray(z, dtype=float) for z in (xe, ve, vego, ve0, jerk))
    f_stab = -np.abs(ve0) / p.v_max
    f_cft = -np.abs(jerk) / (2 * p.a_bound * p.dt) if p.comfort_literal else -np.abs(jerk) * p.dt / (2 * p.a_bound)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(ve < 0.0, -xe / np.where(ve < 0.0, ve, -1.0), np.inf)
    t = np.where(xe <= 0.0, 0.0, t)
    f_safe = np.where((t >= 0) & (t <= p.ttc_threshold), np.log(np.maximum(t, p.ttc_floor) / p.ttc_threshold), 0.0)
    f_eff = -np.abs(vego * p.t_desire - xe) / p.x_max
    return {"f_stab": f_stab, "f_cft": f_cft, "f_safe": f_safe, "f_eff": f_eff,
            "reward": f_stab + f_cft + f_safe + f_eff}


@pytest.mark.parametrize("p", [P, P_LITERAL], ids=["max_jerk", "literal"])
def test_scalar_and_array_reward_agree(p):
    """reward_array = reward_terms / reward element by element (bit for bit), and = an independent numpy version."""
    rng = np.random.default_rng(0)
    n = 2000
    args = [rng.uniform(-1, 40, n), rng.uniform(-8, 8, n), rng.uniform(0, 30, n), rng.uniform(-8, 8, n),
            rng.uniform(-60, 60, n)]
    args[0][:20] = 0.0  # contact
    args[1][20:40] = 0.0  # v_error = 0
    arr = reward_array(*args, p)
    assert set(arr) == set(REWARD_TERM_NAMES)
    for i in range(n):
        terms = reward_terms(*(float(a[i]) for a in args), p)
        assert tuple(float(arr[k][i]) for k in REWARD_TERM_NAMES[:4]) == terms
        assert float(arr["reward"][i]) == reward(*(float(a[i]) for a in args), p)
    ref = reference_terms(*args, p)
    for k in REWARD_TERM_NAMES:
        np.testing.assert_allclose(arr[k], ref[k], rtol=1e-12, atol=1e-15, err_msg=k)
    ttc_ref = [ttc(float(a), float(b)) for a, b in zip(args[0], args[1], strict=True)]
    np.testing.assert_array_equal(ttc_array(args[0], args[1]), ttc_ref)
    grid = reward_array(args[0].reshape(40, 50), args[1].reshape(40, 50), 10.0, 0.0, 0.0, p)  # broadcasting
    assert grid["reward"].shape == (40, 50)
    assert float(grid["reward"][1, 2]) == reward(float(args[0][52]), float(args[1][52]), 10.0, 0.0, 0.0, p)


def test_step_reward_uses_jerk_of_performed_acceleration():
    s = PlatoonState(1, [100.0, 80.0], [20.0, 20.0], [0.0, 1.0], (False, True), 5.0, 0.1)
    r = step_reward(s, 1, a_prev=0.0, p=P)
    # gap 15, dv 0, v 20: f_eff = -|12 - 15|/100, jerk = 10 m/s^3 -> f_cft = -10*0.1/6
    assert r == pytest.approx(-0.03 - 1.0 / 6.0)
    assert Config().reward == RewardConfig()
    r_cfg = Config().reward
    assert (P.v_max, P.x_max, P.t_desire, P.ttc_threshold, P.ttc_floor, P.comfort_literal, P.a_bound, P.dt) == (
        r_cfg.v_max, r_cfg.x_max, r_cfg.t_desire, r_cfg.ttc_threshold, r_cfg.ttc_floor, False, 3.0, 0.1)
