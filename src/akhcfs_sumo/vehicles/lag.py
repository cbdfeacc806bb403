"""Autonomous-vehicle actuation: the first-order lag of Eq. (22) with the action bound of Eq. (7).

The only definition of the lag step (Euler or exact discretisation, paper_readings R6), the clip to ``a_bound`` and
the no-reversing speed update; the compiled lookahead calls their twins (:mod:`akhcfs_sumo.jit`). The formulas:
docs/paper_to_code.md, section "The actuation lag (`akhcfs_sumo.vehicles.lag`)".
"""

from __future__ import annotations

import math
from typing import NamedTuple

from akhcfs_sumo.config import Config
from akhcfs_sumo.jit import formula


class LagParams(NamedTuple):
    """The AV actuation of Eqs. (7) and (22) as the formulas read it."""

    tau: float
    """lag time constant of Eq. (22) [s]"""
    a_bound: float
    """action bound of Eq. (7) [m/s^2]"""
    exact: bool
    """exact zero-order-hold discretisation (True) or explicit Euler (False) (R6)"""
    dt: float
    """step length [s]"""


def lag_params(cfg: Config) -> LagParams:
    """The lag record of a configuration."""
    return LagParams(cfg.av.lag_tau, cfg.av.a_bound, cfg.av.lag_discretisation == "exact", cfg.sim.dt)


@formula
def clip_command(a_cmd: float, a_bound: float) -> float:
    """Clip a commanded acceleration to [-a_bound, a_bound] (Eq. 7); NaN is treated as full braking."""
    if a_cmd != a_cmd:  # NaN: the safe fallback is to brake
        return -a_bound
    return -a_bound if a_cmd < -a_bound else (a_bound if a_cmd > a_bound else a_cmd)


@formula
def lag_step(v: float, a: float, a_cmd: float, p: LagParams) -> tuple[float, float]:
    """One step of the AV lag.

    Args:
        v: speed at step k [m/s].
        a: performed acceleration (lag state) at step k [m/s^2].
        a_cmd: controller command at step k [m/s^2] (clipped to +-a_bound here).
        p: lag parameters and step length.

    Returns:
        (v_{k+1}, a_{k+1}): next speed [m/s] and performed acceleration [m/s^2].

    """
    dt = p.dt
    u = clip_command(a_cmd, p.a_bound)
    if p.exact:
        a_next = u + (a - u) * math.exp(-dt / p.tau)  # Eq. (22), exact zero-order hold
    else:
        a_next = a + (dt / p.tau) * (u - a)  # Eq. (22), explicit Euler
    v_next = v + dt * a_next
    if v_next < 0.0:
        v_next = 0.0
        a_next = (v_next - v) / dt
    return v_next, a_next
