"""The CACC of Eqs. (3)-(5) (Milanes and Shladover 2014): kp 0.45, kd 0.25, t_hw 0.6 s.

Eq. (5) spacing error ``e_k = x_front - x_ego - L - s_0 - t_hw * v_ego`` (``s_0`` = ``cacc.standstill_gap``,
2 m by default, 0 for the literal Eq. (5), which aims at a zero bumper gap at standstill and so touches a
stopped leader; paper_readings R7); Eq. (4) speed reference
``v_ref = v_ego + kp * e_k + kd * de_k``; Eq. (3) acceleration ``a_CACC = (v_ref - v_ego) / dT``.
``de_k`` is ``v_front - v_ego - t_hw * a_ego`` (analytic derivative of Eq. 5) or ``(e_k - e_{k-1}) / dT``
(``cacc.e_dot``; paper_readings R7). The command then passes the bound of Eq. (7) and the lag of Eq. (22).
"""

from __future__ import annotations

from akhcfs_sumo.config import CACCConfig, Config
from akhcfs_sumo.controllers.base import Controller, register
from akhcfs_sumo.vehicles.platoon import PlatoonState


def cacc_acceleration(gap: float, v_front: float, v_ego: float, a_ego: float, e_prev: float | None,
                      p: CACCConfig, dt: float, a_bound: float = 3.0) -> tuple[float, float]:
    """CACC command from the ego's gap, speeds and acceleration.

    Args:
        gap: bumper-to-bumper gap ``x_front - x_ego - L`` [m].
        v_front: speed of the preceding vehicle [m/s].
        v_ego: ego speed [m/s].
        a_ego: ego performed acceleration [m/s^2].
        e_prev: spacing error of the previous step (``e_dot="difference"`` only; None at the first step).
        p: CACC parameters.
        dt: step length [s].
        a_bound: the CACC output is an action of Eq. (7), so it is bounded to [-a_bound, a_bound] (R24).

    Returns:
        (a_CACC [m/s^2], e_k [m]).

    """
    e = gap - p.standstill_gap - p.t_hw * v_ego  # Eq. (5)
    if p.e_dot == "analytic" or e_prev is None:
        e_dot = v_front - v_ego - p.t_hw * a_ego  # d/dt of Eq. (5)
    else:
        e_dot = (e - e_prev) / dt
    v_ref = v_ego + p.kp * e + p.kd * e_dot  # Eq. (4)
    a = (v_ref - v_ego) / dt  # Eq. (3)
    return (-a_bound if a < -a_bound else (a_bound if a > a_bound else a)), e


@register("cacc")
class CACCController(Controller):
    """CACC of Eqs. (3)-(5), one spacing-error memory per AV for the finite-difference variant."""

    name = "cacc"

    def __init__(self, cfg: Config) -> None:
        self.p = cfg.cacc
        self.dt = cfg.sim.dt
        self.a_bound = cfg.av.a_bound
        self._e_prev: dict[int, float] = {}

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """Forget the previous spacing errors."""
        self.p = cfg.cacc
        self.dt = cfg.sim.dt
        self.a_bound = cfg.av.a_bound
        self._e_prev.clear()

    def act(self, state: PlatoonState, ego: int) -> float:
        """CACC acceleration of ``ego`` [m/s^2]."""
        a, e = cacc_acceleration(state.x[ego - 1] - state.length - state.x[ego], state.v[ego - 1],
                                 state.v[ego], state.a[ego], self._e_prev.get(ego), self.p, self.dt, self.a_bound)
        if self.p.e_dot == "difference":
            self._e_prev[ego] = e
        return a

    def act_stateless(self, state: PlatoonState, ego: int) -> float:
        """CACC acceleration without touching the per-AV memory (for lookahead rollouts)."""
        return cacc_acceleration(state.x[ego - 1] - state.length - state.x[ego], state.v[ego - 1],
                                 state.v[ego], state.a[ego], self._e_prev.get(ego), self.p, self.dt, self.a_bound)[0]

    def describe(self) -> dict[str, object]:
        """CACC gains."""
        return {"name": self.name, "kp": self.p.kp, "kd": self.p.kd, "t_hw": self.p.t_hw, "e_dot": self.p.e_dot}
