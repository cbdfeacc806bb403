"""What the hybrids' compiled batch deciders share: the head's prediction per slot and decisions made once.

HCFS and AK-HCFS decide from the ego and the vehicles in front of it (their lookaheads predict only those) and
the head's predicted speeds (:func:`head_speeds`, the batched
:class:`~akhcfs_sumo.vehicles.platoon.HeadPredictor`). An AV whose decision inputs are exactly those of an AV
already decided in the same step (:func:`same_decision_inputs`: the same event, step, seed and platoon in front,
as in two scenarios that differ only behind it) gets a copy of that decision (:func:`shared_source`): the same
bits, without the work. :class:`SharingDecider` holds the switch, the scratch space and the counts.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from akhcfs_sumo.controllers.batch_decider import BatchDecider
from akhcfs_sumo.jit import formula
from akhcfs_sumo.vehicles.platoon import BatchArrays, constant_accel_speed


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


__all__ = ["SharingDecider", "head_speeds", "note_decided", "same_decision_inputs", "shared_source"]
