"""Autonomous-vehicle actuation: the first-order lag of Eq. (22) with the action bound of Eq. (7).

Eq. (22) ``a_cmd = a + tau * da/dt`` relates the controller's command ``a_cmd`` to the acceleration ``a`` the
vehicle performs. Discretised at step dt (paper_readings R6)::

    euler:  a_{k+1} = a_k + (dt / tau) * (u_k - a_k)
    exact:  a_{k+1} = u_k + (a_k - u_k) * exp(-dt / tau)

with ``u_k = clip(a_cmd_k, -a_bound, a_bound)`` (Eq. 7); then ``v_{k+1} = max(0, v_k + dt * a_{k+1})`` and,
like every SUMO vehicle, ``x_{k+1} = x_k + dt * v_{k+1}``. A vehicle cannot reverse: when the speed clamps at 0
the performed acceleration (and the lag state) becomes ``(v_{k+1} - v_k) / dt``. The only definition of these
formulas; the compiled lookahead calls their twins (:mod:`akhcfs_sumo.jit`).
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
