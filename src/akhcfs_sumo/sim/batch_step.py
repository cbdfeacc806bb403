"""The two compiled halves of one co-simulation step for every platoon of a batch.

:func:`prepare_step` (before SUMO's one ``simulationStep``) and :func:`finish_step` (after it) step every active
slot of a :class:`~akhcfs_sumo.vehicles.platoon.BatchArrays`, operation for operation as a run alone, so a run gives
the same bits batched and alone (``tests/test_batch.py``). What each half does: docs/sweep.md, section "The compiled
halves of a step (`akhcfs_sumo.sim.batch_step`)".
"""

from __future__ import annotations

import math
from typing import Any

from akhcfs_sumo.jit import formula
from akhcfs_sumo.vehicles.lag import LagParams, lag_step
from akhcfs_sumo.vehicles.platoon import BatchArrays, bumper_gap


@formula
def prepare_step(s: BatchArrays, lag: LagParams) -> None:
    """Before SUMO's step: every active slot's AV commands ``s.u`` bounded and lagged into ``s.v_next``.

    As :meth:`~akhcfs_sumo.sim.run.PlatoonRun.step`: a command outside +-a_bound is counted (non-finite or
    clipped), the lag of Eq. (22) gives the AV's next speed and lag state; the head's next speed is the
    recording's ``head_v[k]``.
    """
    a_bound = lag.a_bound
    for b in range(s.active.shape[0]):
        if not s.active[b]:
            continue
        s.v_next[b, 0] = s.head_v[b, s.k[b]]
        for i in range(1, s.n_veh[b]):
            if s.is_av[b, i]:
                u = s.u[b, i]
                if not (-a_bound <= u <= a_bound):
                    if u != u or u == math.inf or u == -math.inf:
                        s.n_nonfinite[b] += 1
                    else:
                        s.n_clipped[b] += 1
                vn, an = lag_step(s.v[b, i], s.a[b, i], u, lag)
                s.v_next[b, i] = vn
                s.a_next[b, i] = an


@formula
def finish_step(s: BatchArrays, xr: Any, vr: Any, fr: Any, cr: Any, emissions: bool, dt: float, length: float,
                gap_min: float, humans_only: bool) -> int:
    """After SUMO's step: SUMO's positions ``xr`` and speeds ``vr`` (active slots' vehicles in order) written back.

    As the SUMO backend's read-back and :meth:`~akhcfs_sumo.sim.run.PlatoonRun.step`: the head's and the humans'
    performed accelerations are ``(v_{k+1} - v_k) / dt``, the AVs' their new lag states; fuel and CO2 (``fr``,
    ``cr``, mg/s over the step, every vehicle) accumulate; the step's trace row is written; ``gap_hit[b]`` is the
    first follower whose bumper gap is at or below ``gap_min`` (0 if none). Returns how many active slots have a
    contact or reached their last step.

    With ``humans_only``, ``xr`` and ``vr`` hold the humans' values only, and a scripted vehicle (the head, an AV)
    takes what SUMO does with a speed set under speed mode 0 (SUMO 1.28, measured: the next speed is exactly the one
    set, the position advances by it times dt, Euler): ``v = v_next``, ``x = x + v_next * dt``, the same
    operations as SUMO's ``updateState`` (the caller reads everything when a set speed is outside ``[0, v_max]``,
    where SUMO would change it; ``tests/test_batch.py`` checks the bits against runs read back from SUMO).
    """
    j = 0
    jh = 0
    n_done = 0
    for b in range(s.active.shape[0]):
        if not s.active[b]:
            continue
        n = s.n_veh[b]
        for i in range(n):
            if humans_only and (i == 0 or s.is_av[b, i]):
                vn = s.v_next[b, i]
                xn = s.x[b, i] + vn * dt  # SUMO's updateState: myPos += SPEED2DIST(vNext)
            else:
                h = jh if humans_only else j + i
                vn, xn = vr[h], xr[h]
                jh += 1
            if not s.is_av[b, i]:
                s.a[b, i] = (vn - s.v[b, i]) / dt
            s.v[b, i] = vn
            s.x[b, i] = xn
        if emissions:
            for i in range(n):
                s.fuel[b, i] += fr[j + i] * dt
                s.co2[b, i] += cr[j + i] * dt
        for i in range(1, n):
            if s.is_av[b, i]:
                s.a[b, i] = s.a_next[b, i]
        s.k[b] += 1
        k = s.k[b]
        for i in range(n):
            s.tx[b, k, i] = s.x[b, i]
            s.tv[b, k, i] = s.v[b, i]
            s.ta[b, k, i] = s.a[b, i]
            s.tu[b, k - 1, i] = s.u[b, i]
        s.gap_hit[b] = 0
        for i in range(1, n):
            if bumper_gap(s.x[b, i - 1], s.x[b, i], length) <= gap_min:
                s.gap_hit[b] = i
                break
        if s.gap_hit[b] > 0 or k >= s.end[b]:
            n_done += 1
        j += n
    return n_done
