"""A safety filter beyond the paper: keep every command from which full braking still avoids the predecessor.

The paper's AK-HCFS (``akhcfs``) is unchanged; the filtered controllers are separate ones (``akhcfs_sf``). The
filter passes a command through when one step with it and full braking after still keep the gap above
``sim.collision_gap + margin`` against a braking predecessor, else it returns the largest command that does
(bisection), or ``-a_bound``. The condition and why bisection works: docs/stress.md, section "The filter
(`akhcfs_sumo.controllers.safety`)".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.akhcfs import AKHCFSController
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.vehicles.lag import LagParams, clip_command, lag_params, lag_step
from akhcfs_sumo.vehicles.platoon import PlatoonState, bumper_gap

DEFAULT_MARGIN = 2.0
"""gap kept above ``sim.collision_gap`` at the worst point of the braking [m] (the paper's 2 m standstill gap, R4)"""
BISECTION_TOL = 1e-6
"""the filtered command's resolution [m/s^2]"""


class SafetyParams(NamedTuple):
    """What the filter reads."""

    pred_decel: float
    """the predecessor is assumed to brake at least this hard [m/s^2] (default: the AV's own a_bound)"""
    need: float
    """the gap to keep: ``sim.collision_gap + margin`` [m]"""
    length: float
    """vehicle length [m]"""
    lag: LagParams
    """the AV's actuation (Eqs. 7, 22)"""


def safety_params(cfg: Config, pred_decel: float | None = None, margin: float = DEFAULT_MARGIN) -> SafetyParams:
    """The filter's record for a configuration (``pred_decel`` None: ``av.a_bound``)."""
    b = cfg.av.a_bound if pred_decel is None else float(pred_decel)
    return SafetyParams(b, cfg.sim.collision_gap + float(margin), cfg.vehicle.length, lag_params(cfg))


@formula
def braking_margin(x: float, v: float, a: float, u: float, x_p: float, v_p: float, b_p: float,
                   s: SafetyParams) -> float:
    """The smallest bumper gap when the AV commands ``u`` for one step and ``-a_bound`` after it.

    Meanwhile the predecessor (front bumper ``x_p``, speed ``v_p``) brakes at ``b_p`` to a stop; Euler positions
    as in SUMO; the AV's state (``x``, ``v``, lag state ``a``) moves through :func:`~akhcfs_sumo.vehicles.lag.lag_step`.
    """
    lag = s.lag
    dt = lag.dt
    low = math.inf
    cmd = u
    while True:
        v, a = lag_step(v, a, cmd, lag)
        x += dt * v
        v_p = max(v_p - b_p * dt, 0.0)
        x_p += dt * v_p
        g: float = bumper_gap(x_p, x, s.length)
        low = min(low, g)
        if v <= 0.0:  # the AV stands: the gap can only grow from here (the predecessor does not reverse)
            return low
        cmd = -lag.a_bound


@formula
def safe_command(u: float, x: float, v: float, a: float, x_p: float, v_p: float, a_p: float,
                 s: SafetyParams) -> float:
    """The filtered command: ``u`` (clipped, Eq. 7) if its braking margin is at least ``s.need``.

    Otherwise the largest command that has that margin (bisection to :data:`BISECTION_TOL`), else ``-a_bound``.
    """
    lo = -s.lag.a_bound
    hi = clip_command(u, s.lag.a_bound)
    b_p = max(s.pred_decel, -a_p)
    if braking_margin(x, v, a, hi, x_p, v_p, b_p, s) >= s.need:
        return hi
    if hi <= lo or braking_margin(x, v, a, lo, x_p, v_p, b_p, s) < s.need:
        return lo
    while hi - lo > BISECTION_TOL:
        mid = 0.5 * (lo + hi)
        if braking_margin(x, v, a, mid, x_p, v_p, b_p, s) >= s.need:
            lo = mid
        else:
            hi = mid
    return lo


class SafetyFiltered(Controller):
    """A controller whose every command passes through :func:`safe_command` (an extension, not the paper's)."""

    def __init__(self, inner: Controller, cfg: Config, pred_decel: float | None = None,
                 margin: float = DEFAULT_MARGIN) -> None:
        self.inner = inner
        self.name = f"{inner.name}_sf"
        self.pred_decel, self.margin = pred_decel, float(margin)
        self._kernel = Kernel(safe_command)
        self._s = safety_params(cfg, pred_decel, margin)
        self.n_filtered = 0
        """commands lowered by the filter in this run"""

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """Reset the inner controller; the filter reads the run's configuration."""
        self.inner.reset(scenario, cfg, seed)
        self._s = safety_params(cfg, self.pred_decel, self.margin)
        self.n_filtered = 0

    def bind_event(self, head_v_next: list[float]) -> None:
        """Passed to the inner controller."""
        self.inner.bind_event(head_v_next)

    def observe(self, state: PlatoonState, ego: int, applied: float) -> None:
        """Passed to the inner controller."""
        self.inner.observe(state, ego, applied)

    @property
    def decisions(self) -> Any:
        """The inner controller's decision trace, if it keeps one."""
        return getattr(self.inner, "decisions", None)

    def act(self, state: PlatoonState, ego: int) -> float:
        """The inner controller's command, lowered where full braking would no longer avoid the predecessor."""
        u = float(self.inner.act(state, ego))
        p = ego - 1
        out = float(self._kernel(u, float(state.x[ego]), float(state.v[ego]), float(state.a[ego]),
                                 float(state.x[p]), float(state.v[p]), float(state.a[p]), self._s))
        if out < clip_command(u, self._s.lag.a_bound):
            self.n_filtered += 1
        return out

    def describe(self) -> dict[str, Any]:
        """The inner controller's description and the filter's parameters."""
        return {"name": self.name, "inner": self.inner.describe(),
                "safety_filter": {"pred_decel": self._s.pred_decel, "margin": self.margin}}


class AKHCFSSafetyFiltered(SafetyFiltered):
    """``akhcfs_sf``: the paper's AK-HCFS, every command through the safety filter (beyond the paper)."""

    def __init__(self, cfg: Config, policy_path: Any = None, pred_decel: float | None = None,
                 margin: float = DEFAULT_MARGIN, **overrides: Any) -> None:
        super().__init__(AKHCFSController(cfg, policy_path, **overrides), cfg, pred_decel, margin)
