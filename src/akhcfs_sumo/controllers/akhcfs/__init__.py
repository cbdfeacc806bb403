"""AK-HCFS (Section 3.2): TD3 and CACC blended by an adaptive Kalman gain H from lookahead and MCTS.

The paper's parts, one file each: the shared lookahead rollouts (``controllers/lookahead.py``, Pseudo-code 2),
the Kalman iteration and the blend (:mod:`.kalman`, Pseudo-code 3, Eqs. 16-20), the tree search
(:mod:`.mcts`, Pseudo-code 4, Eq. 21) and the decision that chains them (:mod:`.decision`). The decision runs
as one compiled kernel; every choice the paper leaves open is an :class:`~akhcfs_sumo.config.AKHCFSConfig`
field (paper_readings R20-R23), set in the ``akhcfs`` section of ``controllers/akhcfs.yaml``. The batched form
(:class:`AKHCFSDecider`) runs the same decision kernel for every AV of a batch in one call, with the same seeds.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import AKHCFSConfig, Config, from_dict
from akhcfs_sumo.controllers.akhcfs.decision import decide, decision_params, new_workspace
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider, RunController
from akhcfs_sumo.controllers.batch_sharing import SharingDecider, head_speeds, note_decided, shared_source
from akhcfs_sumo.controllers.lookahead import LookaheadParams, lookahead_params
from akhcfs_sumo.controllers.td3 import load_policy
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.policy import ActorNet
from akhcfs_sumo.vehicles.platoon import HEAD_MODES, BatchArrays, HeadPredictor, PlatoonState

__all__ = ["AKHCFSController", "AKHCFSDecider", "mix_seed"]


def mix_seed(*parts: int) -> np.uint64:
    """SplitMix64 of the parts: a per-decision seed that makes reruns bit-identical."""
    z = 0x9E3779B97F4A7C15
    for p in parts:
        z = (z ^ (int(p) & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        z = (z ^ (z >> 27)) * 0x94D049BB133111EB & 0xFFFFFFFFFFFFFFFF
        z ^= z >> 31
    return np.uint64(z or 1)


@formula
def akhcfs_all(s: BatchArrays, lp: LookaheadParams, d: Any, net: ActorNet, seeds: Any, head_mode: int, ws: Any,
               hv: Any, out: Any, share: bool, done_b: Any, done_hv: Any) -> int:
    """One AK-HCFS decision (Eqs. 16-21) for every AV of every active slot; ``out[b, i]`` = the decision record.

    With ``share``, an AV whose decision inputs are exactly those of an AV already decided in this call
    (:func:`~akhcfs_sumo.controllers.batch_sharing.same_decision_inputs`: the same event, step, seed and platoon
    in front, as in two scenarios that differ only behind it) gets a copy of that decision instead of a new
    search. ``done_b[i, q]`` and
    ``done_hv[i, q]`` are scratch space (slot and head prediction of the q-th decision searched for ego i).
    Returns the number of searches run (decisions not copied).
    """
    n_done = np.zeros(done_b.shape[0], dtype=np.int64)
    searched = 0
    for b in range(s.active.shape[0]):
        if not s.active[b]:
            continue
        n = s.n_veh[b]
        for i in range(1, n):
            if not s.is_av[b, i]:
                continue
            head_speeds(s, b, head_mode, lp.platoon.idm.dt, hv)
            src = shared_source(s, b, i, hv, seeds, done_b, done_hv, n_done) if share else -1
            if src >= 0:
                for f in range(out.shape[2]):
                    out[b, i, f] = out[src, i, f]
                s.u[b, i] = out[b, i, 0]
                continue
            decide(s.x[b, :n], s.v[b, :n], s.a[b, :n], s.is_av[b, :n], i, hv, lp, d, net, seeds[b, i], ws)
            searched += 1
            for f in range(ws.out.shape[0]):
                out[b, i, f] = ws.out[f]
            s.u[b, i] = ws.out[0]
            if share:
                note_decided(b, i, hv, done_b, done_hv, n_done)
    return searched


class AKHCFSController(Controller):
    """The adaptive Kalman-based hybrid of TD3 and CACC (Eqs. 16-21, Pseudo-codes 2-4)."""

    name = "akhcfs"

    def __init__(self, cfg: Config, policy_path: str | Path | None = None, **overrides: Any) -> None:
        if cfg.cacc.e_dot != "analytic":
            raise ConfigError("config key 'cacc.e_dot': AK-HCFS's compiled lookahead supports 'analytic' only")
        self.p: AKHCFSConfig = (from_dict(AKHCFSConfig, {**dataclasses.asdict(cfg.akhcfs), **overrides},
                                          prefix="akhcfs") if overrides else cfg.akhcfs)
        self.policy = load_policy(cfg, policy_path)
        self._decide = Kernel(decide)
        self._d = decision_params(self.p)
        self._ws = new_workspace(self.p.horizon, len(self.p.r_actions), self.policy.net)
        self._configure(cfg)
        self.seed = 0
        self.decisions: list[tuple[float, ...]] = []  # (k, ego, N, P_N, R, H, a_TD3, a_CACC, command)

    def _configure(self, cfg: Config) -> None:
        self.cfg = cfg
        self._lp = lookahead_params(cfg)
        mode = cfg.sim.head_prediction
        self.head = HeadPredictor(mode if mode != "oracle" else "constant_speed")  # the oracle: bound per event

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """New run: the run's parameters, its seed, an empty decision trace."""
        self._configure(cfg)  # also resets the head prediction (the oracle is bound per event)
        self.seed = int(seed)
        self.decisions = []

    def bind_event(self, head_v_next: list[float]) -> None:
        """Keep the recording only for the oracle head prediction (ablation)."""
        if self.cfg.sim.head_prediction == "oracle":
            self.head = HeadPredictor("oracle", head_v_next)

    def decide(self, state: PlatoonState, ego: int) -> np.ndarray:
        """Full decision record [a, N, P_N, R, H, a_TD3, a_CACC] for ``ego`` at ``state``."""
        head_v = np.array(self.head.speeds(state, self.p.horizon), dtype=np.float64)
        is_av = np.array(state.is_av, dtype=np.bool_)
        f8 = np.float64
        self._decide(np.array(state.x, dtype=f8), np.array(state.v, dtype=f8), np.array(state.a, dtype=f8), is_av, ego,
                     head_v, self._lp, self._d, self.policy.net, mix_seed(self.seed, state.k, ego), self._ws)
        return self._ws.out.copy()

    def act(self, state: PlatoonState, ego: int) -> float:
        """The AK-HCFS command of ``ego`` [m/s^2] (Eq. 16)."""
        out = self.decide(state, ego)
        if self.p.trace_decisions:
            self.decisions.append((state.k, ego, *(float(z) for z in out[1:]), float(out[0])))
        return float(out[0])

    def batch_decider(self, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
        """:class:`AKHCFSDecider` (a subclass: per AV)."""
        if type(self) is AKHCFSController:
            return AKHCFSDecider(slots, n_vehicles, self)
        return super().batch_decider(slots, n_vehicles, length, dt)

    def describe(self) -> dict[str, Any]:
        """Parameters and the policy used."""
        d = {"name": self.name, "policy": self.policy.path.name, **dataclasses.asdict(self.p)}
        d["r_actions"] = list(self.p.r_actions)
        return d


class AKHCFSDecider(SharingDecider):
    """AK-HCFS decisions of every AV in one compiled call (per-decision seeds as the single-AV controller's)."""

    def __init__(self, slots: int, n_vehicles: int, proto: AKHCFSController) -> None:
        super().__init__(slots, n_vehicles, proto.p.horizon)
        self.lp, self.d, self.net, self.ws = proto._lp, proto._d, proto.policy.net, proto._ws
        self.head_mode = HEAD_MODES.index(proto.cfg.sim.head_prediction)
        self.trace = bool(proto.p.trace_decisions)
        self.hv = np.zeros(proto.p.horizon)
        self.seeds = np.zeros((slots, n_vehicles), dtype=np.uint64)
        self.out = np.zeros((slots, n_vehicles, proto._ws.out.shape[0]))
        self.run_seed = [0] * slots
        self.rows: list[list[tuple[float, ...]]] = [[] for _ in range(slots)]
        self.searched = 0
        """of them, the ones searched (the rest were copies of a decision with the same inputs)"""
        self._k = Kernel(akhcfs_all)

    def start(self, b: int, controller: RunController, scenario: str, cfg: Any, seed: int,
              head_v_next: list[float]) -> None:
        """Keep the run's seed; an empty decision trace."""
        super().start(b, controller, scenario, cfg, seed, head_v_next)
        self.run_seed[b] = int(seed)
        self.rows[b] = []

    def decide(self, s: BatchArrays) -> None:
        """AK-HCFS commands of every AV (and the decision trace when the controller keeps one)."""
        active = np.flatnonzero(s.active).tolist()
        for b in active:
            k, seed = int(s.k[b]), self.run_seed[b]
            for i in np.flatnonzero(s.is_av[b, :int(s.n_veh[b])]).tolist():
                self.seeds[b, i] = mix_seed(seed, k, i)
        self.searched += int(self._k(s, self.lp, self.d, self.net, self.seeds, self.head_mode, self.ws, self.hv,
                                     self.out, self.share, self.done_b, self.done_hv))
        self._count(s)
        if self.trace:
            for b in active:
                k = int(s.k[b])
                for i in np.flatnonzero(s.is_av[b, :int(s.n_veh[b])]).tolist():
                    o = self.out[b, i]
                    self.rows[b].append((k, i, *(float(z) for z in o[1:]), float(o[0])))

    def extras(self, b: int) -> dict[str, Any]:
        """The slot's decision trace (controller option ``trace_decisions``)."""
        return {"decisions": list(self.rows[b])} if self.rows[b] else {}
