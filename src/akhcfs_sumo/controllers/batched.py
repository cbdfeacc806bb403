"""Batched decisions: every AV of every platoon of a batch decided in one compiled call per step.

A :class:`BatchDecider` fills the commands ``s.u[b, i]`` of a :class:`~akhcfs_sumo.sim.batch_state.BatchArrays`
for every active slot b and AV i. The built-in controllers (CACC with the analytic de/dt, TD3, HCFS over TD3,
AK-HCFS) have compiled deciders that call the same formulas as their single-AV ``act`` in the same order, so a
command is the same bits batched and alone; any other controller (a user's, a subclass, a variant without a
compiled form) runs through :class:`PerAVDecider`, which calls its single-AV ``act`` for each AV from a
:class:`~akhcfs_sumo.vehicles.platoon.PlatoonState` of the slot: the same results at single-AV speed.

:func:`decider_for` picks the decider of a run's controller. Slots are filled one run at a time
(:meth:`BatchDecider.start`): a decider keeps the run's controller (per-slot memory, decision traces).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from akhcfs_sumo.controllers.akhcfs import AKHCFSController, mix_seed
from akhcfs_sumo.controllers.akhcfs.decision import decide
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.cacc import CACCController, CACCParams, cacc_acceleration
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.controllers.lookahead import LookaheadParams, one_step_rewards
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.mdp import state_vector
from akhcfs_sumo.policy import ActorNet, actor_forward
from akhcfs_sumo.sim.batch_state import BatchArrays
from akhcfs_sumo.vehicles.platoon import HEAD_MODES, PlatoonState, bumper_gap, constant_accel_speed


@formula
def cacc_all(s: BatchArrays, p: CACCParams, length: float) -> None:
    """CACC (Eqs. 3-5, analytic de/dt) for every AV of every active slot."""
    for b in range(s.active.shape[0]):
        if s.active[b]:
            for i in range(1, s.n_veh[b]):
                if s.is_av[b, i]:
                    s.u[b, i] = cacc_acceleration(bumper_gap(s.x[b, i - 1], s.x[b, i], length), s.v[b, i - 1],
                                                  s.v[b, i], s.a[b, i], p)


@formula
def td3_action(s: BatchArrays, b: int, i: int, length: float, net: ActorNet, work: Any, obs: Any) -> float:
    """The TD3 actor's action of AV i of slot b from its Eq. (6) state."""
    o = state_vector(s.x[b, i - 1], s.v[b, i - 1], s.x[b, 0], s.v[b, 0], s.x[b, i], s.v[b, i], length)
    obs[0], obs[1], obs[2], obs[3], obs[4] = o
    actor_forward(obs, net, work)
    a: float = work[2, 0]
    return a


@formula
def td3_all(s: BatchArrays, length: float, net: ActorNet, work: Any) -> None:
    """The TD3 actor for every AV of every active slot."""
    obs = np.zeros(5)
    for b in range(s.active.shape[0]):
        if s.active[b]:
            for i in range(1, s.n_veh[b]):
                if s.is_av[b, i]:
                    s.u[b, i] = td3_action(s, b, i, length, net, work, obs)


@formula
def head_speeds(s: BatchArrays, b: int, mode: int, dt: float, out: Any) -> None:
    """The head's predicted next speeds of slot b (:class:`~akhcfs_sumo.vehicles.platoon.HeadPredictor`).

    ``mode`` is the index of ``sim.head_prediction`` in :data:`~akhcfs_sumo.vehicles.platoon.HEAD_MODES`:
    0 constant speed, 1 constant acceleration (:func:`~akhcfs_sumo.vehicles.platoon.constant_accel_speed`),
    2 the recording (oracle).
    """
    h = out.shape[0]
    if mode == 0:
        for t in range(h):
            out[t] = s.v[b, 0]
        return
    if mode == 1:
        v0, a0 = s.v[b, 0], s.a[b, 0]
        for t in range(h):
            out[t] = constant_accel_speed(v0, a0, dt, t)
        return
    k, n = s.k[b], s.n_head[b]
    last = s.head_v[b, n - 1] if k < n else s.v[b, 0]
    for t in range(h):
        out[t] = s.head_v[b, k + t] if k + t < n else last


@formula
def hcfs_all(s: BatchArrays, lp: LookaheadParams, net: ActorNet, work: Any, beta: float, head_mode: int,
             pred: Any, last: Any, share: bool, no_seeds: Any, done_b: Any, done_hv: Any) -> int:
    """HCFS (Eqs. 1-2, Pseudo-code 1) over TD3 and CACC for every AV; ``last[b, i]`` = (a_rl, a_cacc, r_rl, r_cacc).

    An HCFS decision reads the ego and the vehicles in front (TD3's state, CACC, the one-step lookahead) and the
    head's prediction; with ``share`` an AV with exactly the inputs of one decided before in this call gets its
    decision copied, as in :func:`akhcfs_all` (``no_seeds``: zeros, HCFS draws nothing). Returns the number of
    decisions computed.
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
            if r[0] > r[1]:  # Eq. (2): alpha = 0 -> beta = 0
                s.u[b, i] = a_rl
            else:  # Eq. (2): alpha = 1 -> beta = 0.5; Eq. (1) second branch
                s.u[b, i] = (1.0 - beta) * a_cacc + beta * a_rl
            last[b, i, 0], last[b, i, 1], last[b, i, 2], last[b, i, 3] = a_rl, a_cacc, r[0], r[1]
            if share:
                note_decided(b, i, hv, done_b, done_hv, n_done)
    return computed


@formula
def same_bits(p: float, q: float) -> bool:
    """Whether two floats are the same bits (NaN never is: a decision with a NaN input is never shared)."""
    return p == q and math.copysign(1.0, p) == math.copysign(1.0, q)


@formula
def same_decision_inputs(s: BatchArrays, b: int, c: int, i: int, hv: Any, hv_c: Any, seeds: Any) -> bool:
    """Whether AV i of slot b has exactly the decision inputs that AV i of slot c had this step.

    An AK-HCFS decision (:func:`~akhcfs_sumo.controllers.akhcfs.decision.decide`) or an HCFS one reads the states
    of vehicles 0..i (the ego and the vehicles in front: the lookaheads predict those only), which of them are
    AVs, the head's predicted speeds ``hv`` and (AK-HCFS) its seed; the parameters and the policy are the
    decider's. Same bits in all of them: the same decision, bit for bit.
    """
    if seeds[b, i] != seeds[c, i]:
        return False
    for t in range(i + 1):
        if s.is_av[b, t] != s.is_av[c, t] or not (same_bits(s.x[b, t], s.x[c, t]) and same_bits(s.v[b, t], s.v[c, t])
                                                   and same_bits(s.a[b, t], s.a[c, t])):
            return False
    for t in range(hv.shape[0]):  # noqa: SIM110 - a loop numba compiles (no generator expression)
        if not same_bits(hv[t], hv_c[t]):
            return False
    return True


@formula
def shared_source(s: BatchArrays, b: int, i: int, hv: Any, seeds: Any, done_b: Any, done_hv: Any,
                  n_done: Any) -> int:
    """The slot whose AV i was decided in this call with exactly the inputs of AV i of slot b, or -1.

    ``done_b[i, :n_done[i]]`` are the slots decided for ego i so far, ``done_hv[i, q]`` their head predictions.
    """
    for q in range(n_done[i]):
        c = done_b[i, q]
        if same_decision_inputs(s, b, c, i, hv, done_hv[i, q], seeds):
            return int(c)
    return -1


@formula
def note_decided(b: int, i: int, hv: Any, done_b: Any, done_hv: Any, n_done: Any) -> None:
    """Remember that AV i of slot b was decided in this call (for :func:`shared_source`)."""
    q = n_done[i]
    done_b[i, q] = b
    for t in range(hv.shape[0]):
        done_hv[i, q, t] = hv[t]
    n_done[i] = q + 1


@formula
def akhcfs_all(s: BatchArrays, lp: LookaheadParams, d: Any, net: ActorNet, seeds: Any, head_mode: int, ws: Any,
               hv: Any, out: Any, share: bool, done_b: Any, done_hv: Any) -> int:
    """One AK-HCFS decision (Eqs. 16-21) for every AV of every active slot; ``out[b, i]`` = the decision record.

    With ``share``, an AV whose decision inputs are exactly those of an AV already decided in this call
    (:func:`same_decision_inputs`: the same event, step, seed and platoon in front, as in two scenarios that
    differ only behind it) gets a copy of that decision instead of a new search. ``done_b[i, q]`` and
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


class BatchDecider:
    """Fills the commands of a batch; one run's controller per slot."""

    def __init__(self, slots: int, n_vehicles: int) -> None:
        self.controllers: list[Controller | None] = [None] * slots
        self.n_vehicles = n_vehicles

    def start(self, b: int, controller: Controller, scenario: str, cfg: Any, seed: int,
              head_v_next: list[float]) -> None:
        """Slot b starts a run driven by ``controller`` (reset and told the event, as ``run_event`` does)."""
        controller.reset(scenario, cfg, seed)
        controller.bind_event(head_v_next)
        self.controllers[b] = controller

    def decide(self, s: BatchArrays) -> None:
        """Write every active slot's AV commands into ``s.u``."""
        raise NotImplementedError

    def extras(self, b: int) -> dict[str, Any]:
        """What the run of slot b adds to its result's extras (the AK-HCFS decision trace)."""
        return {}


class PerAVDecider(BatchDecider):
    """Any controller: its single-AV ``act`` for every AV, from a :class:`PlatoonState` of the slot."""

    def __init__(self, slots: int, n_vehicles: int, length: float, dt: float) -> None:
        super().__init__(slots, n_vehicles)
        self.length, self.dt = length, dt
        self.states: list[PlatoonState | None] = [None] * slots

    def start(self, b: int, controller: Controller, scenario: str, cfg: Any, seed: int,
              head_v_next: list[float]) -> None:
        """Reset the controller and give the slot its state object (updated in place every step)."""
        super().start(b, controller, scenario, cfg, seed, head_v_next)
        self.states[b] = PlatoonState(0, [], [], [], (False, *(c == "A" for c in scenario)), self.length, self.dt)

    def decide(self, s: BatchArrays) -> None:
        """Call each slot's controller for each of its AVs."""
        for b in np.flatnonzero(s.active).tolist():
            st, ctl = self.states[b], self.controllers[b]
            assert st is not None and ctl is not None
            n = int(s.n_veh[b])
            st.k = int(s.k[b])
            st.x, st.v, st.a = s.x[b, :n].tolist(), s.v[b, :n].tolist(), s.a[b, :n].tolist()
            act = ctl.act
            for i in range(1, n):
                if st.is_av[i]:
                    s.u[b, i] = float(act(st, i))

    def extras(self, b: int) -> dict[str, Any]:
        """The controller's decision trace, if it keeps one."""
        decisions = getattr(self.controllers[b], "decisions", None)
        return {"decisions": list(decisions)} if decisions else {}


class SharingDecider(BatchDecider):
    """A compiled decider that copies a decision to AVs with exactly the same inputs in a step (:func:`shared_source`).

    Holds the switch, the scratch space of :func:`shared_source` / :func:`note_decided` and the count of decisions.
    """

    def __init__(self, slots: int, n_vehicles: int, horizon: int) -> None:
        super().__init__(slots, n_vehicles)
        self.share = True
        """copy a decision to AVs with exactly the same inputs this step; the same results either way"""
        self.done_b = np.zeros((n_vehicles, slots), dtype=np.int64)
        self.done_hv = np.zeros((n_vehicles, slots, horizon))
        self.decisions = 0
        """decisions made so far (every AV of every step, copies included)"""

    def _count(self, s: BatchArrays) -> None:
        """Add this step's decisions (every AV of every active slot) to :attr:`decisions`."""
        self.decisions += int(np.count_nonzero(s.is_av[s.active]))


class CACCDecider(BatchDecider):
    """CACC (analytic de/dt) in one compiled call."""

    def __init__(self, slots: int, n_vehicles: int, proto: CACCController) -> None:
        super().__init__(slots, n_vehicles)
        self.p, self.length = proto.p, proto.cfg.vehicle.length
        self._k = Kernel(cacc_all)

    def decide(self, s: BatchArrays) -> None:
        """CACC commands of every AV."""
        self._k(s, self.p, self.length)


class TD3Decider(BatchDecider):
    """The TD3 actor for every AV in one compiled call."""

    def __init__(self, slots: int, n_vehicles: int, proto: TD3Controller) -> None:
        super().__init__(slots, n_vehicles)
        self.net, self.length, self.work = proto.policy.net, proto.cfg.vehicle.length, proto._work
        self._k = Kernel(td3_all)

    def decide(self, s: BatchArrays) -> None:
        """TD3 commands of every AV."""
        self._k(s, self.length, self.net, self.work)


class HCFSDecider(SharingDecider):
    """HCFS over the TD3 actor and CACC for every AV in one compiled call."""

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

    def start(self, b: int, controller: Controller, scenario: str, cfg: Any, seed: int,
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


def decider_for(controller: Controller, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
    """The batch decider of a run's controller: compiled for the built-in ones, :class:`PerAVDecider` otherwise.

    Only the exact built-in classes qualify (a subclass may override ``act``); CACC's finite-difference de/dt
    and HCFS over another learned policy keep per-AV memory or code of their own and go per AV.
    """
    t = type(controller)
    if t is CACCController and not controller.difference:  # type: ignore[attr-defined]
        return CACCDecider(slots, n_vehicles, controller)  # type: ignore[arg-type]
    if t is TD3Controller:
        return TD3Decider(slots, n_vehicles, controller)  # type: ignore[arg-type]
    if (t is HCFSController and type(controller.rl) is TD3Controller  # type: ignore[attr-defined]
            and not controller.cacc.difference):  # type: ignore[attr-defined]
        return HCFSDecider(slots, n_vehicles, controller)  # type: ignore[arg-type]
    if t is AKHCFSController:
        return AKHCFSDecider(slots, n_vehicles, controller)  # type: ignore[arg-type]
    return PerAVDecider(slots, n_vehicles, length, dt)


__all__ = ["BatchDecider", "PerAVDecider", "decider_for"]
