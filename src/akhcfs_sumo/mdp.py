"""The paper's MDP (Section 3.1): state of Eq. (6) and reward of Eqs. (8)-(15), each written once.

The scalar formulas (gaps, TTC of Eq. (12), reward terms) are :func:`akhcfs_sumo.jit.formula` functions, called by
the co-simulation and the controllers, twinned by the compiled lookahead, and looped over by the array forms
(:func:`ttc_array`, :func:`reward_array`). The sign, timing and TTC conventions (paper_readings R1, R2, R8):
docs/paper_to_code.md, section "The MDP's conventions (`akhcfs_sumo.mdp`)".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.jit import compiled, formula
from akhcfs_sumo.vehicles.platoon import PlatoonState, bumper_gap

STATE_NAMES = ("x_error", "v_error", "v_ego", "x_error_0", "v_error_0")
"""Names of the five state components of Eq. (6), in order."""

OBS_SCALE = (20.0, 5.0, 20.0, 80.0, 5.0)
"""Scales dividing the Eq. (6) state before it enters a neural network [m, m/s, m/s, m, m/s] (roughly the
spread of each component on NGSIM car following), so a tanh actor sees inputs of order 1."""


class RewardParams(NamedTuple):
    """The reward's parameters (Eqs. 8-15) as the formulas read them."""

    v_max: float
    """Eq. (8) normaliser [m/s]"""
    x_max: float
    """Eq. (13) normaliser [m]"""
    t_desire: float
    """Eq. (14) desired time headway [s]"""
    ttc_threshold: float
    """Eq. (11) TTC threshold [s]"""
    ttc_floor: float
    """TTC inside the log at contact [s] (R8)"""
    comfort_literal: bool
    """Eq. (9) as printed, ``|J| / (2 a_bound dT)`` (True), or normalised by the largest jerk (False; R10)"""
    a_bound: float
    """action bound of Eq. (7) [m/s^2]"""
    dt: float
    """step length [s]"""


def reward_params(cfg: Config) -> RewardParams:
    """The reward record of a configuration."""
    r = cfg.reward
    return RewardParams(r.v_max, r.x_max, r.t_desire, r.ttc_threshold, r.ttc_floor, r.comfort_scale == "literal",
                        cfg.av.a_bound, cfg.sim.dt)


@formula
def state_vector(x_front: float, v_front: float, x_head: float, v_head: float, x_ego: float, v_ego: float,
                 length: float) -> tuple[float, float, float, float, float]:
    """Eq. (6): (x_error, v_error, v_ego, x_error_0, v_error_0) from the ego, its predecessor and the head."""
    return (bumper_gap(x_front, x_ego, length), v_front - v_ego, v_ego, bumper_gap(x_head, x_ego, length),
            v_head - v_ego)  # Eq. (6)


def observation(state: PlatoonState, ego: int) -> tuple[float, float, float, float, float]:
    """Eq. (6) of vehicle ``ego`` of a platoon state."""
    x, v = state.x, state.v
    return state_vector(x[ego - 1], v[ego - 1], x[0], v[0], x[ego], v[ego], state.length)


def normalised_observation(state: PlatoonState, ego: int) -> tuple[float, float, float, float, float]:
    """Eq. (6) divided component-wise by :data:`OBS_SCALE` (what the TD3 networks see)."""
    o = observation(state, ego)
    return (o[0] / OBS_SCALE[0], o[1] / OBS_SCALE[1], o[2] / OBS_SCALE[2], o[3] / OBS_SCALE[3], o[4] / OBS_SCALE[4])


@formula
def jerk(a_next: Any, a_prev: Any, dt: float) -> Any:
    """Eq. (10): ``(a_perform_k - a_perform_{k-1}) / dT`` [m/s^3] (floats or arrays)."""
    return (a_next - a_prev) / dt  # Eq. (10)


@formula
def ttc(x_error: float, v_error: float) -> float:
    """Eq. (12) time to collision [s]: ``-x_error / v_error``; inf if not closing, 0 once the gap is gone."""
    if x_error <= 0.0:
        return 0.0
    if v_error >= 0.0:
        return math.inf
    return -x_error / v_error  # Eq. (12)


@formula
def comfort_term(jerk: float, p: RewardParams) -> float:
    """Eq. (9): the comfort term of the jerk of Eq. (10)."""
    if p.comfort_literal:
        return -abs(jerk) / (2.0 * p.a_bound * p.dt)  # Eq. (9) as printed
    return -abs(jerk) * p.dt / (2.0 * p.a_bound)  # Eq. (9), normalised by the largest jerk 2 a_bound / dT (R10)


@formula
def reward_terms(x_error: float, v_error: float, v_ego: float, v_error_0: float, jerk: float,
                 p: RewardParams) -> tuple[float, float, float, float]:
    """The four reward terms (f_stab Eq. 8, f_cft Eq. 9, f_safe Eq. 11, f_eff Eq. 13) on the state reached."""
    f_stab = -abs(v_error_0) / p.v_max  # Eq. (8)
    f_cft = comfort_term(jerk, p)  # Eq. (9)
    t = ttc(x_error, v_error)  # Eq. (12)
    f_safe = math.log(max(t, p.ttc_floor) / p.ttc_threshold) if 0.0 <= t <= p.ttc_threshold else 0.0  # Eq. (11)
    f_eff = -abs(v_ego * p.t_desire - x_error) / p.x_max  # Eqs. (13)-(14)
    return f_stab, f_cft, f_safe, f_eff


@formula
def reward(x_error: float, v_error: float, v_ego: float, v_error_0: float, jerk: float, p: RewardParams) -> float:
    """Eq. (15): the total reward of one transition."""
    f_stab, f_cft, f_safe, f_eff = reward_terms(x_error, v_error, v_ego, v_error_0, jerk, p)
    return f_stab + f_cft + f_safe + f_eff  # Eq. (15)


def step_reward(state_next: PlatoonState, ego: int, a_prev: float, p: RewardParams) -> float:
    """Reward of ego's transition into ``state_next``, given its performed acceleration one step earlier."""
    xe, ve, vego, _, ve0 = observation(state_next, ego)
    return reward(xe, ve, vego, ve0, jerk(state_next.a[ego], a_prev, state_next.dt), p)


@formula
def _ttc_loop(x_error: Any, v_error: Any, out: Any) -> None:
    for i in range(out.shape[0]):
        out[i] = ttc(x_error[i], v_error[i])


@formula
def _reward_loop(x_error: Any, v_error: Any, v_ego: Any, v_error_0: Any, jerk: Any, p: RewardParams,
                 out: Any) -> None:
    for i in range(out.shape[1]):
        terms = reward_terms(x_error[i], v_error[i], v_ego[i], v_error_0[i], jerk[i], p)
        out[0, i], out[1, i], out[2, i], out[3, i] = terms
        out[4, i] = terms[0] + terms[1] + terms[2] + terms[3]  # Eq. (15)


def _flat(a: Any) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).ravel()


def ttc_array(x_error: Any, v_error: Any) -> np.ndarray:
    """Eq. (12) element-wise over arrays of the same shape."""
    xe, ve = np.asarray(x_error, dtype=np.float64), np.asarray(v_error, dtype=np.float64)
    out = np.empty(xe.size)
    compiled(_ttc_loop)(_flat(xe), _flat(np.broadcast_to(ve, xe.shape)), out)
    return out.reshape(xe.shape)


REWARD_TERM_NAMES = ("f_stab", "f_cft", "f_safe", "f_eff", "reward")
"""Keys of :func:`reward_array`'s result: the four terms and their sum (Eq. 15)."""


def reward_array(x_error: Any, v_error: Any, v_ego: Any, v_error_0: Any, jerk: Any,
                 p: RewardParams) -> dict[str, np.ndarray]:
    """The reward terms and Eq. (15) element-wise over arrays of one shape (keys :data:`REWARD_TERM_NAMES`)."""
    xe = np.asarray(x_error, dtype=np.float64)
    args = [_flat(np.broadcast_to(np.asarray(z, dtype=np.float64), xe.shape)) for z in
            (x_error, v_error, v_ego, v_error_0, jerk)]
    out = np.empty((5, xe.size))
    compiled(_reward_loop)(*args, p, out)
    return {k: out[i].reshape(xe.shape) for i, k in enumerate(REWARD_TERM_NAMES)}
