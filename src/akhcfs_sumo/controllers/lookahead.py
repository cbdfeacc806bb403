"""Lookahead from a cloned platoon state: what would the ego's reward be under a candidate command?

Used by the hybrids. The clone is stepped by :class:`~akhcfs_sumo.vehicles.platoon.PlatoonModel` (exact
against SUMO): humans by IDM, the head by a :class:`~akhcfs_sumo.vehicles.platoon.HeadPredictor`, the other
AVs by CACC (a controller the ego can compute from the shared state), the ego by the candidate command.
"""

from __future__ import annotations

from collections.abc import Callable

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.mdp import step_reward
from akhcfs_sumo.vehicles.platoon import HeadPredictor, PlatoonModel, PlatoonState

Policy = Callable[[PlatoonState, int], float]
"""(state, vehicle index) -> commanded acceleration."""


class Lookahead:
    """Rolls cloned platoon states forward with a fixed ego policy and sums discounted ego rewards."""

    def __init__(self, cfg: Config, head: HeadPredictor | None = None) -> None:
        self.cfg = cfg
        self.model = PlatoonModel(cfg)
        self.head = head or HeadPredictor(cfg.sim.head_prediction)
        self._cacc = CACCController(cfg)

    def one_step_reward(self, state: PlatoonState, ego: int, a_ego: float) -> float:
        """Reward (Eq. 15) of the ego's next step if it commands ``a_ego`` now (HCFS, Pseudo-code 1 line 4)."""
        s = state.copy()
        cmds: list[float | None] = [None] * s.n_vehicles
        for i, av in enumerate(s.is_av):
            if av:
                cmds[i] = a_ego if i == ego else self._cacc.act_stateless(s, i)
        a_prev = s.a[ego]
        self.model.step(s, self.head.speeds(s, 1)[0], cmds)
        return step_reward(s, ego, a_prev, self.cfg.reward, self.cfg.av.a_bound)

    def rollout(self, state: PlatoonState, ego: int, policy: Policy, horizon: int, gamma: float) -> list[float]:
        """Cumulative discounted ego rewards ``R_t = sum_{j<=t} gamma^(j-1) r_j`` for t = 1..horizon (Eq. 17).

        The ego follows ``policy`` at every rollout step; a predicted contact does not stop the rollout (each step
        in contact carries the contact reward of Eq. 11), as in the compiled kernel of AK-HCFS.
        """
        s = state.copy()
        speeds = self.head.speeds(s, horizon)
        out: list[float] = []
        acc, disc = 0.0, 1.0
        cfg = self.cfg
        for t in range(horizon):
            cmds: list[float | None] = [None] * s.n_vehicles
            for i, av in enumerate(s.is_av):
                if av:
                    cmds[i] = policy(s, i) if i == ego else self._cacc.act_stateless(s, i)
            a_prev = s.a[ego]
            self.model.step(s, speeds[t], cmds)
            acc += disc * step_reward(s, ego, a_prev, cfg.reward, cfg.av.a_bound)
            disc *= gamma
            out.append(acc)
        return out
