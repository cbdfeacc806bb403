"""SUMO's IDM (``carFollowModel="IDM"``) one-step speed update, reproduced exactly (SUMO 1.28, Euler update).

This is the update SUMO applies to a human driver at step length dt (with dt <= 0.25 s SUMO's internal IDM
``stepping`` is one sub-step). Leader state is taken at the start of the step (SUMO plans all moves before
executing any). See ``../shared/notes/sumo_facts.md`` and the exactness test ``tests/test_exactness.py``.

Eqs. (23)-(24) of the paper are the continuous IDM; SUMO adds the free-road branch, the speed limit, and the
minimum next speed (braking limited by emergencyDecel), all reproduced here.
"""

from __future__ import annotations

import math

from akhcfs_sumo.config import IDMConfig

FREE_GAP = 1e6
"""gap used for the free-road branch [m] (SUMO: maximum next speed without a leader)"""


def _idm_speed(v: float, v_lead: float, gap: float, p: IDMConfig, dt: float, respect_min_gap: bool) -> float:
    """IDM candidate next speed from the current speed, the leader speed and the front-to-rear gap s."""
    two_sqrt_ab = 2.0 * math.sqrt(p.accel * p.decel)
    d_star = (p.min_gap if respect_min_gap else 0.0) + max(0.0, v * p.tau + v * (v - v_lead) / two_sqrt_ab)  # Eq. (24)
    a = p.accel * (1.0 - (v / p.v_desired) ** p.delta - (d_star / max(gap, 1e-6)) ** 2)  # Eq. (23)
    return max(0.0, v + a * dt)


def idm_next_speed(v: float, v_lead: float, gap: float, p: IDMConfig, dt: float) -> float:
    """SUMO's next speed of an IDM follower.

    Args:
        v: follower speed at step k [m/s].
        v_lead: leader speed at step k [m/s].
        gap: ``x_lead - length_lead - x_follower`` at step k, i.e. bumper gap INCLUDING nothing else [m]
            (= TraCI ``getLeader`` gap + minGap).
        p: IDM parameters (Table 1).
        dt: step length [s].

    Returns:
        the follower speed at step k+1 [m/s]; its position advances by ``dt * v_next`` (Euler).

    """
    v_follow = _idm_speed(v, v_lead, gap, p, dt, True)  # followSpeed
    v_free = _idm_speed(v, p.v_desired, FREE_GAP, p, dt, False)  # freeSpeed (no leader, no s0)
    v_pos = min(v_follow, v_free)
    # MSCFModel::minNextSpeed / finalizeSpeed: braking is limited to emergencyDecel,
    # and below decel only where the follow speed demands it.
    v_min = min(max(v - dt * max(p.decel, min(p.emergency_decel, 1.5)), 0.0), max(v_pos, v - dt * p.emergency_decel))
    v_max = min(p.v_desired, v + dt * p.accel, v_pos)
    return max(v_min, v_max)
