"""The CACC of Eqs. (3)-(5) (Milanes and Shladover 2014): kp 0.45, kd 0.25, t_hw 0.6 s.

Eq. (5) spacing error, Eq. (4) speed reference and Eq. (3) acceleration, bounded as an action of Eq. (7) and then
passed through the lag of Eq. (22); these formulas are written only here, and the compiled lookahead and the batched
form (:class:`CACCDecider`) call their twins. The formulas and their options (paper_readings R7, R24):
docs/paper_to_code.md, section "The CACC (`akhcfs_sumo.controllers.cacc`)".
"""

from __future__ import annotations

from typing import NamedTuple

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.vehicles.platoon import BatchArrays, PlatoonState, bumper_gap


class CACCParams(NamedTuple):
    """The CACC gains (Eqs. 3-5) as the formulas read them."""

    kp: float
    """gain on the spacing error [1/s]"""
    kd: float
    """gain on its derivative [-]"""
    t_hw: float
    """time headway [s]"""
    standstill_gap: float
    """s_0 of Eq. (5) [m] (R7)"""
    a_bound: float
    """bound of Eq. (7) on the output [m/s^2] (R24)"""
    dt: float
    """step length [s]"""


def cacc_params(cfg: Config) -> CACCParams:
    """The CACC record of a configuration."""
    c = cfg.cacc
    return CACCParams(c.kp, c.kd, c.t_hw, c.standstill_gap, cfg.av.a_bound, cfg.sim.dt)


@formula
def spacing_error(gap: float, v_ego: float, p: CACCParams) -> float:
    """Eq. (5): ``e_k`` from the bumper gap ``x_front - x_ego - L`` [m] and the ego speed."""
    return gap - p.standstill_gap - p.t_hw * v_ego  # Eq. (5)


@formula
def spacing_error_rate(v_front: float, v_ego: float, a_ego: float, p: CACCParams) -> float:
    """The analytic time derivative of Eq. (5): ``v_front - v_ego - t_hw * a_ego`` [m/s]."""
    return v_front - v_ego - p.t_hw * a_ego


@formula
def cacc_command(e: float, e_dot: float, v_ego: float, p: CACCParams) -> float:
    """Eqs. (4) and (3), bounded to the action range of Eq. (7) (R24) [m/s^2]."""
    v_ref = v_ego + p.kp * e + p.kd * e_dot  # Eq. (4)
    acc = (v_ref - v_ego) / p.dt  # Eq. (3)
    return -p.a_bound if acc < -p.a_bound else (p.a_bound if acc > p.a_bound else acc)


@formula
def cacc_acceleration(gap: float, v_front: float, v_ego: float, a_ego: float, p: CACCParams) -> float:
    """The CACC command with the analytic de/dt (what every predicted CACC vehicle of a lookahead does)."""
    return cacc_command(spacing_error(gap, v_ego, p), spacing_error_rate(v_front, v_ego, a_ego, p), v_ego, p)


@formula
def cacc_all(s: BatchArrays, p: CACCParams, length: float) -> None:
    """CACC (Eqs. 3-5, analytic de/dt) for every AV of every active slot of a batch."""
    for b in range(s.active.shape[0]):
        if s.active[b]:
            for i in range(1, s.n_veh[b]):
                if s.is_av[b, i]:
                    s.u[b, i] = cacc_acceleration(bumper_gap(s.x[b, i - 1], s.x[b, i], length), s.v[b, i - 1],
                                                  s.v[b, i], s.a[b, i], p)


class CACCController(Controller):
    """CACC of Eqs. (3)-(5), one spacing-error memory per AV for the finite-difference variant."""

    name = "cacc"

    def __init__(self, cfg: Config) -> None:
        self._configure(cfg)
        self._e_prev: dict[int, float] = {}

    def _configure(self, cfg: Config) -> None:
        self.p = cacc_params(cfg)
        self.difference = cfg.cacc.e_dot == "difference"
        self.cfg = cfg

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """Forget the previous spacing errors."""
        self._configure(cfg)
        self._e_prev.clear()

    def act(self, state: PlatoonState, ego: int) -> float:
        """CACC acceleration of ``ego`` [m/s^2]."""
        p = self.p
        gap, v_ego = state.gap(ego), state.v[ego]
        e = spacing_error(gap, v_ego, p)
        e_prev = self._e_prev.get(ego)
        if self.difference and e_prev is not None:
            e_dot = (e - e_prev) / p.dt
        else:
            e_dot = spacing_error_rate(state.v[ego - 1], v_ego, state.a[ego], p)
        if self.difference:
            self._e_prev[ego] = e
        return cacc_command(e, e_dot, v_ego, p)

    def steady_gap(self, v: float) -> float:
        """Eq. (5)'s spacing policy at zero error: ``s_0 + t_hw * v`` [m] (R33)."""
        return self.p.standstill_gap + self.p.t_hw * v  # Eq. (5), e_k = 0

    def batch_decider(self, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
        """With the analytic de/dt :class:`CACCDecider`; the finite difference (per-AV memory), a subclass: per AV."""
        if type(self) is CACCController and not self.difference:
            return CACCDecider(slots, n_vehicles, self)
        return super().batch_decider(slots, n_vehicles, length, dt)

    def describe(self) -> dict[str, object]:
        """CACC gains."""
        c = self.cfg.cacc
        return {"name": self.name, "kp": c.kp, "kd": c.kd, "t_hw": c.t_hw, "e_dot": c.e_dot}


class CACCDecider(BatchDecider):
    """CACC (analytic de/dt) for every AV of a batch in one compiled call (:func:`cacc_all`)."""

    def __init__(self, slots: int, n_vehicles: int, proto: CACCController) -> None:
        super().__init__(slots, n_vehicles)
        self.p, self.length = proto.p, proto.cfg.vehicle.length
        self._k = Kernel(cacc_all)

    def decide(self, s: BatchArrays) -> None:
        """CACC commands of every AV."""
        self._k(s, self.p, self.length)
