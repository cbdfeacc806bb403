"""State (Eq. 6) and reward (Eqs. 8-15) with their documented edge cases."""

import math

import numpy as np
import pytest

from akhcfs_sumo.config import Config, RewardConfig
from akhcfs_sumo.mdp import observation, reward, reward_scalar, reward_terms, step_reward, ttc, ttc_scalar
from akhcfs_sumo.vehicles.platoon import PlatoonState

P = RewardConfig()


def test_observation_eq6():
    s = PlatoonState(0, [100.0, 80.0, 60.0], [20.0, 18.0, 17.0], [0, 0, 0], (False, True, True), 5.0, 0.1)
    assert observation(s, 2) == (15.0, 1.0, 17.0, 35.0, 3.0)
    assert observation(s, 1) == (15.0, 2.0, 18.0, 15.0, 2.0)


def test_ttc_edge_cases():
    assert ttc_scalar(10.0, -2.0) == 5.0
    assert ttc_scalar(10.0, 0.0) == math.inf  # equal speeds: never collides
    assert ttc_scalar(10.0, 1.0) == math.inf  # opening gap
    assert ttc_scalar(0.0, -1.0) == 0.0 and ttc_scalar(-0.5, 2.0) == 0.0  # contact / overlap
    arr = ttc(np.array([10.0, 10.0, 10.0, 0.0]), np.array([-2.0, 0.0, 1.0, -1.0]))
    np.testing.assert_array_equal(arr, [5.0, np.inf, np.inf, 0.0])


def test_safety_term_eq11():
    # TTC = 1.35 s -> log(0.5); TTC > 2.7 -> 0; contact -> log(floor / 2.7), finite
    t = reward_terms(13.5, -10.0, 0.0, 0.0, 0.0, P, 3.0, 0.1)
    assert float(t["f_safe"]) == pytest.approx(math.log(0.5))
    assert float(reward_terms(30.0, -10.0, 0.0, 0.0, 0.0, P, 3.0, 0.1)["f_safe"]) == 0.0
    contact = float(reward_terms(0.0, -1.0, 0.0, 0.0, 0.0, P, 3.0, 0.1)["f_safe"])
    assert contact == pytest.approx(math.log(0.01 / 2.7)) and math.isfinite(contact)


def test_other_terms():
    t = reward_terms(x_error=12.0, v_error=1.0, v_ego=10.0, v_error_0=-3.948, jerk=30.0, p=P, a_bound=3.0, dt=0.1)
    assert float(t["f_stab"]) == pytest.approx(-0.1)  # Eq. (8): |dv0| / v_max
    assert float(t["f_cft"]) == pytest.approx(-0.5)  # Eq. (9): jerk 30 = half the largest jerk 2*3/0.1
    assert float(t["f_eff"]) == pytest.approx(-(12.0 - 6.0) / 100.0)  # Eqs. (13)-(14)
    assert float(t["reward"]) == pytest.approx(-0.1 - 0.5 + 0.0 - 0.06)
    lit = reward_terms(12.0, 1.0, 10.0, 0.0, 30.0, RewardConfig(comfort_scale="literal"), 3.0, 0.1)
    assert float(lit["f_cft"]) == pytest.approx(-30.0 / (2 * 3.0 * 0.1))


def test_scalar_and_vector_reward_agree():
    rng = np.random.default_rng(0)
    for _ in range(500):
        args = (rng.uniform(-1, 40), rng.uniform(-8, 8), rng.uniform(0, 30), rng.uniform(-8, 8), rng.uniform(-60, 60))
        assert reward_scalar(*args, P, 3.0, 0.1) == pytest.approx(reward(*args, P, 3.0, 0.1), rel=1e-12)


def test_step_reward_uses_jerk_of_performed_acceleration():
    s = PlatoonState(1, [100.0, 80.0], [20.0, 20.0], [0.0, 1.0], (False, True), 5.0, 0.1)
    r = step_reward(s, 1, a_prev=0.0, p=P, a_bound=3.0)
    # gap 15, dv 0, v 20: f_eff = -|12 - 15|/100, jerk = 10 m/s^3 -> f_cft = -10*0.1/6
    assert r == pytest.approx(-0.03 - 1.0 / 6.0)
    assert Config().reward == P
