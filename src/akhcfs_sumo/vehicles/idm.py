"""SUMO's IDM (``carFollowModel="IDM"``) one-step speed update, reproduced exactly (SUMO 1.28, Euler update).

The paper's Eqs. (23)-(24) with what SUMO adds (free-road branch, speed limit, minimum next speed), the only place
these formulas are written; the compiled lookahead calls their twins (:mod:`akhcfs_sumo.jit`). How it follows SUMO's
step: docs/paper_to_code.md, section "SUMO's IDM (`akhcfs_sumo.vehicles.idm`)".
"""

from __future__ import annotations

import math
from typing import NamedTuple

from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.jit import formula

FREE_GAP = 1e6
"""gap used for the free-road branch [m] (SUMO: maximum next speed without a leader)"""
MIN_GAP_DIVISOR = 1e-3
"""floor of the gap in the interaction term of Eq. (23) [m]: SUMO's ``NUMERICAL_EPS`` (MSCFModel_IDM::_v)"""
STANDSTILL_SPEED = 1e-5
"""SUMO sets an IDM next speed below this to 0 [m/s] (measured on SUMO 1.28: the largest speed snapped at the first
divergence from an unsnapped model was 9.9e-6 m/s, the smallest one kept 1.0038e-5 m/s; scripted vehicles at speed
mode 0, the head and the AVs, are never snapped)"""
IDM_STEPPING = 0.25
"""SUMO's IDM integrates in ``max(1, int(dt / stepping + 0.5))`` internal steps of the vType's ``stepping``
(default 0.25 s); the formulas here are the one-step case"""


def idm_substeps(dt: float) -> int:
    """How many internal steps SUMO's IDM takes per simulation step of ``dt`` seconds."""
    return max(1, int(dt / IDM_STEPPING + 0.5))


class IDMParams(NamedTuple):
    """The human driver's IDM (Table 1) and the step length, as the formulas read them."""

    accel: float
    """a_max [m/s^2]"""
    decel: float
    """b, comfortable deceleration [m/s^2]"""
    emergency_decel: float
    """SUMO's emergencyDecel [m/s^2]"""
    min_gap: float
    """d_0 [m]"""
    tau: float
    """T, desired time headway [s]"""
    v_desired: float
    """v_desire [m/s]"""
    delta: float
    """acceleration exponent of Eq. (23)"""
    dt: float
    """step length [s]"""


def idm_params(cfg: Config) -> IDMParams:
    """The IDM record of a configuration; ConfigError for a step length SUMO would integrate in sub-steps."""
    if idm_substeps(cfg.sim.dt) != 1:
        raise ConfigError(f"config key 'sim.dt': {cfg.sim.dt} s makes SUMO's IDM take {idm_substeps(cfg.sim.dt)} "
                          f"internal steps (stepping {IDM_STEPPING} s); the platoon model reproduces one, so use "
                          f"dt < {1.5 * IDM_STEPPING} s")
    i = cfg.idm
    return IDMParams(i.accel, i.decel, i.emergency_decel, i.min_gap, i.tau, i.v_desired, i.delta, cfg.sim.dt)


@formula
def idm_candidate_speed(v: float, v_lead: float, gap: float, p: IDMParams, respect_min_gap: bool) -> float:
    """IDM candidate next speed from the current speed, the leader speed and the front-to-rear gap [m/s]."""
    two_sqrt_ab = 2.0 * math.sqrt(p.accel * p.decel)
    s0 = p.min_gap if respect_min_gap else 0.0
    d_star = s0 + max(0.0, v * p.tau + v * (v - v_lead) / two_sqrt_ab)  # Eq. (24)
    g = max(gap, MIN_GAP_DIVISOR)
    acc: float = p.accel * (1.0 - (v / p.v_desired) ** p.delta
                            - (d_star * d_star) / (g * g))  # Eq. (23), as SUMO writes it
    return max(0.0, v + acc * p.dt)


@formula
def idm_next_speed(v: float, v_lead: float, gap: float, p: IDMParams) -> float:
    """SUMO's next speed of an IDM follower.

    Args:
        v: follower speed at step k [m/s].
        v_lead: leader speed at step k [m/s].
        gap: ``x_lead - length_lead - x_follower`` at step k, the bumper gap [m] (= TraCI ``getLeader`` gap +
            minGap).
        p: IDM parameters (Table 1) and step length.

    Returns:
        the follower speed at step k+1 [m/s]; its position advances by ``dt * v_next`` (Euler).

    """
    dt = p.dt
    v_follow = idm_candidate_speed(v, v_lead, gap, p, True)  # followSpeed
    v_free = idm_candidate_speed(v, p.v_desired, FREE_GAP, p, False)  # freeSpeed (no leader, no s0)
    v_pos = min(v_follow, v_free)
    # MSCFModel::minNextSpeed / finalizeSpeed: braking is limited to emergencyDecel,
    # and below decel only where the follow speed demands it.
    v_min = min(max(v - dt * max(p.decel, min(p.emergency_decel, 1.5)), 0.0), max(v_pos, v - dt * p.emergency_decel))
    v_max = min(p.v_desired, v + dt * p.accel, v_pos)
    v_next = max(v_min, v_max)
    return 0.0 if v_next < STANDSTILL_SPEED else v_next  # SUMO's standstill snap


def idm_equilibrium_gap(v: float, p: IDMParams) -> float:
    """The bumper gap at which an IDM follower keeps speed ``v`` behind a leader at ``v`` [m].

    Eq. (23) at zero acceleration with Eq. (24) at zero speed difference: ``(s0 + v T) / sqrt(1 - (v/v0)^delta)``.
    ValueError at or above the desired speed, where the IDM has no steady state behind a leader.
    """
    free = 1.0 - (v / p.v_desired) ** p.delta
    if v < 0.0 or free <= 0.0:
        raise ValueError(f"no IDM steady state at {v:.3f} m/s (desired speed {p.v_desired} m/s)")
    return (p.min_gap + v * p.tau) / math.sqrt(free)  # Eqs. (23)-(24), dv = 0, acceleration 0
