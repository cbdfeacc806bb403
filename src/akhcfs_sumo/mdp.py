"""The paper's MDP (Section 3.1): state of Eq. (6) and reward of Eqs. (8)-(15), as pure functions.

Conventions (paper_readings R1, R2, R8):

* ``x_error`` = bumper-to-bumper gap to the preceding vehicle ``x_front - x_ego - L`` [m];
  ``v_error = v_front - v_ego`` [m/s] (positive when the gap opens);
  ``x_error_0 = x_head - x_ego - L``, ``v_error_0 = v_head - v_ego`` (the platoon head, "leading vehicle").
* The reward of the transition k -> k+1 is evaluated on the state reached, s_{k+1}, and on the jerk of the
  acceleration performed over that step: ``Jerk_k = (a_perform_k - a_perform_{k-1}) / dT`` (Eq. 10), with
  ``a_perform_{-1} = 0`` (every follower starts in steady state).
* TTC (Eq. 12) ``= -x_error / v_error`` is +inf when the gap is not closing (``v_error >= 0``) and 0 when the
  gap is gone (``x_error <= 0``); the safety term uses ``max(TTC, ttc_floor)`` inside the log so it stays
  finite at contact.

Every function accepts floats or numpy arrays (broadcasting) unless it says ``_scalar``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from akhcfs_sumo.config import RewardConfig
from akhcfs_sumo.vehicles.platoon import PlatoonState

STATE_NAMES = ("x_error", "v_error", "v_ego", "x_error_0", "v_error_0")
"""Names of the five state components of Eq. (6), in order."""


def observation(state: PlatoonState, ego: int) -> tuple[float, float, float, float, float]:
    """Eq. (6): (x_error, v_error, v_ego, x_error_0, v_error_0) of vehicle ``ego``."""
    x, v, L = state.x, state.v, state.length
    return (x[ego - 1] - L - x[ego], v[ego - 1] - v[ego], v[ego], x[0] - L - x[ego], v[0] - v[ego])  # Eq. (6)


def ttc(x_error: Any, v_error: Any) -> Any:
    """Eq. (12) time to collision [s]: ``-x_error / v_error``; inf if not closing, 0 once the gap is gone."""
    xe = np.asarray(x_error, dtype=float)
    ve = np.asarray(v_error, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(ve < 0.0, -xe / np.where(ve < 0.0, ve, -1.0), np.inf)  # Eq. (12)
    out = np.where(xe <= 0.0, 0.0, out)
    return out if out.ndim else float(out)


def ttc_scalar(x_error: float, v_error: float) -> float:
    """Scalar :func:`ttc` (fast path for rollouts)."""
    if x_error <= 0.0:
        return 0.0
    if v_error >= 0.0:
        return math.inf
    return -x_error / v_error  # Eq. (12)


def reward_terms(x_error: Any, v_error: Any, v_ego: Any, v_error_0: Any, jerk: Any, p: RewardConfig,
                 a_bound: float, dt: float) -> dict[str, Any]:
    """The four reward terms (Eqs. 8, 9, 11, 13) and their sum (Eq. 15), on the state reached."""
    x_error = np.asarray(x_error, dtype=float)
    f_stab = -np.abs(np.asarray(v_error_0, dtype=float)) / p.v_max  # Eq. (8)
    jerk = np.abs(np.asarray(jerk, dtype=float))
    if p.comfort_scale == "max_jerk":
        f_cft = -jerk * dt / (2.0 * a_bound)  # Eq. (9), normalised by the largest jerk 2 a_bound / dT
    else:
        f_cft = -jerk / (2.0 * a_bound * dt)  # Eq. (9) as printed
    t = np.asarray(ttc(x_error, v_error), dtype=float)
    in_range = (t >= 0.0) & (t <= p.ttc_threshold)
    with np.errstate(divide="ignore"):
        f_safe = np.where(in_range, np.log(np.maximum(t, p.ttc_floor) / p.ttc_threshold), 0.0)  # Eq. (11)
    x_exp = np.asarray(v_ego, dtype=float) * p.t_desire  # Eq. (14)
    f_eff = -np.abs(x_exp - x_error) / p.x_max  # Eq. (13)
    total = f_stab + f_cft + f_safe + f_eff  # Eq. (15)
    return {"f_stab": f_stab, "f_cft": f_cft, "f_safe": f_safe, "f_eff": f_eff, "reward": total}


def reward(x_error: Any, v_error: Any, v_ego: Any, v_error_0: Any, jerk: Any, p: RewardConfig,
           a_bound: float, dt: float) -> Any:
    """Eq. (15): the total reward (array or float)."""
    r = reward_terms(x_error, v_error, v_ego, v_error_0, jerk, p, a_bound, dt)["reward"]
    return r if np.ndim(r) else float(r)


def reward_scalar(x_error: float, v_error: float, v_ego: float, v_error_0: float, jerk: float, p: RewardConfig,
                  a_bound: float, dt: float) -> float:
    """Scalar Eq. (15), identical to :func:`reward` (fast path for lookahead rollouts)."""
    f_stab = -abs(v_error_0) / p.v_max  # Eq. (8)
    if p.comfort_scale == "max_jerk":
        f_cft = -abs(jerk) * dt / (2.0 * a_bound)  # Eq. (9)
    else:
        f_cft = -abs(jerk) / (2.0 * a_bound * dt)
    t = ttc_scalar(x_error, v_error)
    f_safe = math.log(max(t, p.ttc_floor) / p.ttc_threshold) if 0.0 <= t <= p.ttc_threshold else 0.0  # Eq. (11)
    f_eff = -abs(v_ego * p.t_desire - x_error) / p.x_max  # Eqs. (13)-(14)
    return f_stab + f_cft + f_safe + f_eff  # Eq. (15)


def step_reward(state_next: PlatoonState, ego: int, a_prev: float, p: RewardConfig, a_bound: float) -> float:
    """Reward of ego's transition into ``state_next``, given its performed acceleration one step earlier."""
    xe, ve, vego, _, ve0 = observation(state_next, ego)
    jerk = (state_next.a[ego] - a_prev) / state_next.dt  # Eq. (10)
    return reward_scalar(xe, ve, vego, ve0, jerk, p, a_bound, state_next.dt)


OBS_SCALE = (20.0, 5.0, 20.0, 80.0, 5.0)
"""Scales dividing the Eq. (6) state before it enters a neural network [m, m/s, m/s, m, m/s] (roughly the
spread of each component on NGSIM car following), so a tanh actor sees inputs of order 1."""


def normalised_observation(state: PlatoonState, ego: int) -> tuple[float, float, float, float, float]:
    """Eq. (6) divided component-wise by :data:`OBS_SCALE` (what the TD3 networks see)."""
    o = observation(state, ego)
    return (o[0] / OBS_SCALE[0], o[1] / OBS_SCALE[1], o[2] / OBS_SCALE[2], o[3] / OBS_SCALE[3], o[4] / OBS_SCALE[4])
