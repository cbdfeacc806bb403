"""HCFS, the fixed-coefficient hybrid of Section 2 (Eqs. 1-2, Pseudo-code 1), built from TD3 and CACC.

At each step and for each AV it predicts one step ahead with the TD3 and the CACC action, compares the two rewards
and blends (Eq. 1, beta of Eq. 2): TD3 alone when its reward is higher, else ``0.5 a_CACC + 0.5 a_TD3``. The choice
is one formula (:func:`hcfs_command`), called by :meth:`HCFSController.act` and by the batched
:class:`HCFSDecider`. The branches and the reading of Pseudo-code 1 (paper_readings R15): docs/paper_to_code.md,
section "HCFS's choice (`akhcfs_sumo.controllers.hcfs`)".
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider
from akhcfs_sumo.controllers.batch_sharing import SharingDecider, head_speeds, note_decided, shared_source
from akhcfs_sumo.controllers.cacc import CACCController, cacc_acceleration
from akhcfs_sumo.controllers.lookahead import LookaheadParams, lookahead_params, new_prediction, one_step_rewards
from akhcfs_sumo.controllers.td3 import TD3Controller, td3_action
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.policy import ActorNet
from akhcfs_sumo.vehicles.platoon import HEAD_MODES, BatchArrays, HeadPredictor, PlatoonState, bumper_gap

BETA = 0.5
"""The blending coefficient of Eq. (2) when alpha = 1."""


@formula
def hcfs_command(a_rl: float, a_cacc: float, r_rl: float, r_cacc: float, beta: float) -> float:
    """Eqs. (1)-(2): the learned action alone if its predicted reward is higher, else the beta-blend [m/s^2]."""
    if r_rl > r_cacc:  # Eq. (2): alpha = 0 -> beta = 0
        return a_rl
    return (1.0 - beta) * a_cacc + beta * a_rl  # Eq. (2): alpha = 1 -> beta = 0.5; Eq. (1) second branch


@formula
def hcfs_all(s: BatchArrays, lp: LookaheadParams, net: ActorNet, work: Any, beta: float, head_mode: int,
             pred: Any, last: Any, share: bool, no_seeds: Any, done_b: Any, done_hv: Any) -> int:
    """HCFS (Eqs. 1-2, Pseudo-code 1) over TD3 and CACC for every AV; ``last[b, i]`` = (a_rl, a_cacc, r_rl, r_cacc).

    An HCFS decision reads the ego and the vehicles in front (TD3's state, CACC, the one-step lookahead) and the
    head's prediction; with ``share`` an AV with exactly the inputs of one decided before in this call gets its
    decision copied (:mod:`~akhcfs_sumo.controllers.batch_sharing`; ``no_seeds``: zeros, HCFS draws nothing).
    Returns the number of decisions computed.
    """
    obs = np.zeros(5)
    cand = np.zeros(2)
    r = np.zeros(2)
    hv = np.zeros(1)
    length = lp.platoon.length
    n_done = np.zeros(done_b.shape[0], dtype=np.int64)
    computed = 0
    for b in range(s.active.shape[0]):
        if not s.active[b]:
            continue
        n = s.n_veh[b]
        for i in range(1, n):
            if not s.is_av[b, i]:
                continue
            head_speeds(s, b, head_mode, lp.platoon.idm.dt, hv)
            src = shared_source(s, b, i, hv, no_seeds, done_b, done_hv, n_done) if share else -1
            if src >= 0:
                s.u[b, i] = s.u[src, i]
                for f in range(4):
                    last[b, i, f] = last[src, i, f]
                continue
            computed += 1
            a_rl = td3_action(s, b, i, length, net, work, obs)
            a_cacc = cacc_acceleration(bumper_gap(s.x[b, i - 1], s.x[b, i], length), s.v[b, i - 1], s.v[b, i],
                                       s.a[b, i], lp.cacc)
            cand[0], cand[1] = a_rl, a_cacc
            one_step_rewards(s.x[b, :n], s.v[b, :n], s.a[b, :n], s.is_av[b, :n], i, hv, cand, lp, pred, r)
            s.u[b, i] = hcfs_command(a_rl, a_cacc, r[0], r[1], beta)
            last[b, i, 0], last[b, i, 1], last[b, i, 2], last[b, i, 3] = a_rl, a_cacc, r[0], r[1]
            if share:
                note_decided(b, i, hv, done_b, done_hv, n_done)
    return computed


class HCFSController(Controller):
    """Fixed-blend hybrid of a learned policy (TD3 by default) and CACC (Eqs. 1-2)."""

    name = "hcfs"

    def __init__(self, cfg: Config, rl: Controller | None = None, beta: float = BETA,
                 policy_path: str | Path | None = None) -> None:
        self.rl = rl if rl is not None else TD3Controller(cfg, policy_path)
        self.cacc = CACCController(cfg)
        self.beta = beta
        self.last: dict[int, tuple[float, float, float, float]] = {}
        self._rewards = Kernel(one_step_rewards)
        self._pred = new_prediction(1)
        self._cand = np.zeros(2)
        self._r = np.zeros(2)
        self._configure(cfg)

    def _configure(self, cfg: Config) -> None:
        self.cfg = cfg
        self._lp = lookahead_params(cfg)
        mode = cfg.sim.head_prediction
        self.head = HeadPredictor(mode if mode != "oracle" else "constant_speed")  # the oracle: bound per event

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """Reset both base controllers."""
        self._configure(cfg)
        self.rl.reset(scenario, cfg, seed)
        self.cacc.reset(scenario, cfg, seed)
        self.last.clear()

    def bind_event(self, head_v_next: list[float]) -> None:
        """Oracle head prediction (ablation only) reads the recording."""
        self.rl.bind_event(head_v_next)
        if self.cfg.sim.head_prediction == "oracle":
            self.head = HeadPredictor("oracle", head_v_next)

    def act(self, state: PlatoonState, ego: int) -> float:
        """Eq. (1): TD3 alone if its predicted reward is higher, else the beta-blend."""
        a_rl = self.rl.act(state, ego)
        a_cacc = self.cacc.act(state, ego)
        self._cand[0], self._cand[1] = a_rl, a_cacc
        f8 = np.float64
        self._rewards(np.array(state.x, dtype=f8), np.array(state.v, dtype=f8), np.array(state.a, dtype=f8),
                      np.array(state.is_av, dtype=np.bool_), ego, np.array(self.head.speeds(state, 1), dtype=f8),
                      self._cand, self._lp, self._pred, self._r)  # Pseudo-code 1, line 4
        r_rl, r_cacc = float(self._r[0]), float(self._r[1])
        a: float = hcfs_command(a_rl, a_cacc, r_rl, r_cacc, self.beta)
        self.last[ego] = (a_rl, a_cacc, r_rl, r_cacc)
        return a

    def batch_decider(self, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
        """Over the exact TD3 controller and the analytic CACC, :class:`HCFSDecider`; otherwise per AV.

        Another learned policy, the finite-difference CACC (per-AV memory) or a subclass run per AV.
        """
        if type(self) is HCFSController and type(self.rl) is TD3Controller and not self.cacc.difference:
            return HCFSDecider(slots, n_vehicles, self)
        return super().batch_decider(slots, n_vehicles, length, dt)

    def describe(self) -> dict[str, Any]:
        """The two base controllers and beta."""
        return {"name": self.name, "beta": self.beta, "rl": self.rl.describe(), "cacc": self.cacc.describe(),
                "head_prediction": self.cfg.sim.head_prediction}


class HCFSDecider(SharingDecider):
    """HCFS over the TD3 actor and CACC for every AV of a batch in one compiled call (:func:`hcfs_all`)."""

    def __init__(self, slots: int, n_vehicles: int, proto: HCFSController) -> None:
        super().__init__(slots, n_vehicles, 1)
        rl = proto.rl
        assert isinstance(rl, TD3Controller)
        self.net, self.work, self.beta = rl.policy.net, rl._work, float(proto.beta)
        self.lp, self.pred = proto._lp, proto._pred
        self.head_mode = HEAD_MODES.index(proto.cfg.sim.head_prediction)
        self.last = np.zeros((slots, n_vehicles, 4))
        self.no_seeds = np.zeros((slots, n_vehicles), dtype=np.uint64)
        self.computed = 0
        """of them, the ones computed (the rest were copies of a decision with the same inputs)"""
        self._k = Kernel(hcfs_all)

    def decide(self, s: BatchArrays) -> None:
        """HCFS commands of every AV."""
        self.computed += int(self._k(s, self.lp, self.net, self.work, self.beta, self.head_mode, self.pred,
                                     self.last, self.share, self.no_seeds, self.done_b, self.done_hv))
        self._count(s)
