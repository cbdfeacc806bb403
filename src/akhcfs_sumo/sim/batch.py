"""Many platoons in one SUMO simulation: B independent roads, one run per road, one ``simulationStep`` for all.

:func:`run_batch` keeps up to ``slots`` runs going on the 64 roads of ``sumo_net/roads.net.xml``, deciding every
road's AV commands in one call and giving each run the same :class:`~akhcfs_sumo.sim.run.RunResult`, bit for bit,
as :func:`~akhcfs_sumo.sim.run.run_event` alone; a step's libsumo calls go through :mod:`akhcfs_sumo.sim.fast_step`
when it is built. What is read and how: docs/sweep.md, section "The batch driver (`akhcfs_sumo.sim.batch`)".
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import ConfigError, SumoError
from akhcfs_sumo.jit import Kernel
from akhcfs_sumo.sim.batch_step import finish_step, prepare_step
from akhcfs_sumo.sim.cosim import (
    TYPE_OF,
    check_sumo_config,
    libsumo_module,
    road_length,
    start_simulation,
    sumo_args,
    vehicle_ids,
)
from akhcfs_sumo.sim.fast_step import note_fallback, open_stepper, same_reads
from akhcfs_sumo.sim.run import RunResult, Trace, check_fits, head_start_position
from akhcfs_sumo.vehicles.lag import lag_params
from akhcfs_sumo.vehicles.platoon import BatchArrays, initial_state, new_batch_arrays

MAX_SLOTS = 64
"""roads in the batch network"""
DEFAULT_SLOTS = 32
"""runs stepped together by default (``make bench`` measures the choice: benchmarks/RESULTS.md)"""
Layout = tuple[list[str], np.ndarray, np.ndarray, list[str], list[str]]
"""one step's call order (:func:`_layout`): set ids, their slot and vehicle indices, every vehicle, the humans"""


@dataclass
class Job:
    """One run of a batch: an event in a scenario with a seed; ``tag`` is the caller's (e.g. the sweep task)."""

    event: Event
    scenario: str
    seed: int = 0
    max_steps: int | None = None
    tag: Any = None


@dataclass
class _Slot:
    """What the driver keeps per road besides the arrays."""

    job: Job
    ids: list[str]
    sumo_ids: list[str]
    controller: Controller
    n_steps: int
    t0: float


class _Roads:
    """The batch network in the process's one libsumo simulation: platoons in, removed, stepped, read back."""

    def __init__(self, cfg: Config, emissions: bool, fast: bool = False) -> None:
        self.cfg, self.emissions = cfg, emissions
        self.ls = libsumo_module()
        check_sumo_config(cfg)
        start_simulation(self.ls, sumo_args(False, cfg, batch=True), False, cfg)
        self.serial = 0
        lib = self.ls
        self.setspeed, self.pos, self.spd = lib.vehicle.setSpeed, lib.vehicle.getLanePosition, lib.vehicle.getSpeed
        self.fuel, self.co2 = lib.vehicle.getFuelConsumption, lib.vehicle.getCO2Emission
        self._step = lib.simulationStep
        self.ncol = lib.simulation.getCollidingVehiclesNumber
        # the highest speed SUMO takes as set from a scripted vehicle: its type's and the road's limits
        self.v_max = min([lib.vehicletype.getMaxSpeed(t) for t in ("leader", "av")]
                         + [lib.lane.getMaxSpeed(f"road{r}_0") for r in range(MAX_SLOTS)])
        try:  # the SWIG functions themselves: one Python frame less per call
            from libsumo import _libsumo as raw

            self.setspeed, self.pos, self.spd = raw.vehicle_setSpeed, raw.vehicle_getLanePosition, raw.vehicle_getSpeed
            self.fuel, self.co2 = raw.vehicle_getFuelConsumption, raw.vehicle_getCO2Emission
        except (ImportError, AttributeError):
            pass
        self.stepper: Any = open_stepper(lib) if fast else None
        """the C++ fast step (:mod:`akhcfs_sumo.sim.fast_step`), or None: the SWIG calls one by one"""
        self._reads_checked = False

    def check_reads(self, sids: list[str], x: list[float], v: list[float]) -> None:
        """Once: the fast step must read a new platoon as SWIG does (positions ``x``, speeds ``v``, energy)."""
        if self.stepper is None or self._reads_checked:
            return
        self._reads_checked = True
        swig = [x, v, [self.fuel(i) for i in sids], [self.co2(i) for i in sids]]
        if not same_reads(self.stepper, sids, swig):
            note_fallback("the C++ fast step reads other values than libsumo's Python module (ABI mismatch)")
            self.stepper = None

    def insert(self, road: int, scenario: str, x: list[float], v: list[float], sumo_models: bool = False
               ) -> list[str]:
        """Add a platoon on ``road`` at positions ``x``, speeds ``v``; returns its SUMO ids (unique per run).

        With ``sumo_models`` the AVs get SUMO's own CACC model instead of Python control (the benchmark floor).
        """
        self.serial += 1
        names = vehicle_ids(scenario)
        sids = [f"r{road}.{self.serial}.{n}" for n in names]
        lib = self.ls
        types = dict(TYPE_OF, A="av_sumo") if sumo_models else TYPE_OF
        try:
            for vid, kind, xi, vi in zip(sids, ["head", *scenario], x, v, strict=True):
                lib.vehicle.add(vid, f"route{road}", typeID=types[kind], depart="now", departLane="0",
                                departPos=repr(xi), departSpeed=repr(vi))
                lib.vehicle.moveTo(vid, f"road{road}_0", xi)
                if kind == "head" or (kind == "A" and not sumo_models):
                    lib.vehicle.setSpeedMode(vid, 0)
        except Exception as exc:
            raise SumoError(f"SUMO refused to insert the platoon: {exc}") from None
        return sids

    def advance(self) -> None:
        """One ``simulationStep`` of every road; SumoError if SUMO fails."""
        try:
            self._step()
        except Exception as exc:
            raise SumoError(f"SUMO failed in a batch step: {exc}") from None

    def remove(self, sids: list[str]) -> None:
        """Take a platoon off its road (immediately: the road is free for the next run in the same step)."""
        for vid in sids:
            self.ls.vehicle.remove(vid)

    def collisions(self) -> list[tuple[str, str]]:
        """(collider, victim) SUMO ids of the collisions of the last step."""
        return [(c.collider, c.victim) for c in self.ls.simulation.getCollisions()]

    def emission_class(self) -> str:
        """SUMO's emission class of the human type (recorded with the energy)."""
        return str(self.ls.vehicletype.getEmissionClass("human"))


def run_batch(jobs: Iterable[Job], make: Callable[[Job], Controller], cfg: Config, *, slots: int = DEFAULT_SLOTS,
              emissions: bool = False, on_error: Callable[[Job, BaseException], None] | None = None,
              fast: bool = True) -> Iterator[tuple[Job, RunResult]]:
    """Run ``jobs`` ``slots`` at a time on the batch network; yields ``(job, result)`` as each run ends.

    Args:
        jobs: the runs (all with the same configuration ``cfg`` and controller configuration).
        make: builds the controller of a job (a fresh one per run, reset here as ``run_event`` does).
        cfg: the runs' configuration.
        slots: roads used at once (1..64).
        emissions: accumulate SUMO's fuel and CO2 per vehicle (``extras["energy"]``, as the SUMO backend with
            ``emissions=True``).
        on_error: called with a job whose set-up failed (e.g. its platoon does not fit the road) instead of
            raising; the batch goes on.
        fast: step through the C++ extension when it is available (:mod:`akhcfs_sumo.sim.fast_step`); False:
            the pure-Python path (the same results).

    A collision ends its run as alone: SUMO's report (``--collision.action warn``) or a bumper gap at or below
    ``sim.collision_gap``.
    """
    if not 1 <= slots <= MAX_SLOTS:
        raise ConfigError(f"batch slots must be 1..{MAX_SLOTS}, got {slots}")
    queue = list(jobs)
    if not queue:
        return
    n_max = 1 + max(len(j.scenario) for j in queue)
    t_max = max(j.event.n_samples - 1 for j in queue)
    slots = min(slots, len(queue))
    s = new_batch_arrays(slots, n_max, t_max)
    roads = _Roads(cfg, emissions, fast)
    road = road_length()
    lag, dt, length, gap_min = lag_params(cfg), cfg.sim.dt, cfg.vehicle.length, cfg.sim.collision_gap
    prepare, finish = Kernel(prepare_step), Kernel(finish_step)
    held: list[_Slot | None] = [None] * slots
    decider: BatchDecider | None = None
    owner: dict[str, tuple[int, int]] = {}
    empty = np.zeros(0)
    buffers = [np.zeros(slots * n_max) for _ in range(4)]  # the fast step's read-back: x, v, fuel, CO2
    if roads.stepper is not None:
        roads.stepper.bind(s.v_next, *buffers)
    queue.reverse()

    def fill(b: int) -> None:
        nonlocal decider
        while queue:
            job = queue.pop()
            try:
                held[b] = _start(b, job)
                return
            except Exception as exc:
                if on_error is None:
                    raise
                on_error(job, exc)
        held[b] = None
        s.active[b] = False

    def _start(b: int, job: Job) -> _Slot:
        nonlocal decider
        ev, sc = job.event, job.scenario
        n_f = len(sc)
        check_fits(ev, n_f, cfg, road)
        ctl = make(job)
        st = initial_state(float(ev.v[0]), head_start_position(ev, n_f, cfg), sc, cfg, ctl.steady_gap)
        if decider is None:
            decider = ctl.batch_decider(slots, n_max, length, dt)
        rec_x = np.asarray(ev.x, dtype=float)
        hv = ((rec_x[1:] - rec_x[:-1]) / dt).tolist()  # v_k = (x_{k+1} - x_k) / dt, as PlatoonRun
        sids = roads.insert(b, sc, st.x, st.v)
        n = len(sids)
        x0 = [roads.pos(v) for v in sids]
        v0 = [roads.spd(v) for v in sids]
        roads.check_reads(sids, x0, v0)
        s.x[b, :], s.v[b, :], s.a[b, :], s.u[b, :] = 0.0, 0.0, 0.0, math.nan
        s.x[b, :n], s.v[b, :n] = x0, v0
        s.is_av[b, :] = False
        s.is_av[b, :n] = st.is_av
        s.n_veh[b], s.k[b], s.n_head[b] = n, 0, len(hv)
        s.end[b] = len(hv) if job.max_steps is None else min(job.max_steps, len(hv))
        s.head_v[b, :len(hv)] = hv
        s.n_nonfinite[b] = s.n_clipped[b] = s.gap_hit[b] = 0
        s.fuel[b, :], s.co2[b, :] = 0.0, 0.0
        s.tx[b, 0, :n], s.tv[b, 0, :n], s.ta[b, 0, :n] = x0, v0, 0.0
        decider.start(b, ctl, sc, cfg, job.seed, hv)
        for i, vid in enumerate(sids):
            owner[vid] = (b, i)
        s.active[b] = s.end[b] > 0
        return _Slot(job, vehicle_ids(sc), sids, ctl, len(hv), time.perf_counter())

    for b in range(slots):
        fill(b)
    layout: Layout | None = None
    while any(held):  # a road holds a run (a _Slot is always true)
        done: list[tuple[int, int, str]] = []  # (slot, follower or 0, collision source or "")
        if layout is None:  # slots changed: runs with nothing to step (max_steps 0) end at once
            done += [(b, 0, "") for b in range(slots) if held[b] is not None and not s.active[b]]
        if not done and (layout is not None or s.active.any()):  # a layout exists only while a slot is active
            assert decider is not None
            decider.decide(s)
            prepare(s, lag)
            fast_step = roads.stepper
            if layout is None:
                layout = _layout(s, held)
                if fast_step is not None:
                    fast_step.layout(layout[0], layout[1] * s.v_next.shape[1] + layout[2], layout[3], layout[4],
                                     roads.v_max)
            if fast_step is not None:  # the same libsumo calls in one C++ call
                humans_only, _, n_col = fast_step.step(emissions)
                xr, vr, fr, cr = buffers
            else:
                humans_only, xr, vr, fr, cr = _python_step(roads, layout, s.v_next, emissions, empty)
                n_col = roads.ncol()
            n_done = finish(s, xr, vr, fr, cr, emissions, dt, length, gap_min, humans_only)
            sumo_hit: dict[int, int | None] = {}
            if n_col > 0:
                for collider, victim in roads.collisions():
                    for vid, is_collider in ((collider, True), (victim, False)):
                        if vid in owner:
                            b, i = owner[vid]
                            if is_collider and sumo_hit.get(b) is None:
                                sumo_hit[b] = i
                            else:
                                sumo_hit.setdefault(b, None)
            if n_done or sumo_hit:
                for b in np.flatnonzero(s.active).tolist():
                    if s.gap_hit[b] > 0:
                        done.append((b, int(s.gap_hit[b]), "gap"))
                    elif b in sumo_hit:
                        done.append((b, sumo_hit[b] or 0, "sumo"))
                    elif s.k[b] >= s.end[b]:
                        done.append((b, 0, ""))
        for b, follower, source in done:
            h = held[b]
            assert h is not None and decider is not None
            yield h.job, _result(s, b, h, follower, source, roads, decider, emissions)
            roads.remove(h.sumo_ids)
            for vid in h.sumo_ids:
                owner.pop(vid, None)
            s.active[b] = False
            fill(b)
            layout = None


def _python_step(roads: _Roads, layout: Layout, v_next: np.ndarray, emissions: bool, empty: np.ndarray
                 ) -> tuple[bool, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step's libsumo calls through SWIG, one by one: the speeds set, the step, the reads (``finish_step``'s).

    ``v_next`` holds the set speeds (:func:`~akhcfs_sumo.sim.batch_step.prepare_step`). Returns whether only the
    humans were read (every set speed in ``[0, v_max]``), their or everyone's positions and speeds, and every
    vehicle's fuel and CO2 (``empty`` without emissions).
    """
    set_ids, set_b, set_i, read_ids, human_ids = layout
    v_set = v_next[set_b, set_i]
    deque(map(roads.setspeed, set_ids, v_set.tolist()), maxlen=0)
    roads.advance()
    humans_only = bool(np.all((v_set >= 0.0) & (v_set <= roads.v_max)))  # as set: computed, not read
    pv_ids = human_ids if humans_only else read_ids
    n_read = len(pv_ids)
    xr = np.fromiter(map(roads.pos, pv_ids), np.float64, n_read)
    vr = np.fromiter(map(roads.spd, pv_ids), np.float64, n_read)
    n_read = len(read_ids)
    if emissions:
        fr = np.fromiter(map(roads.fuel, read_ids), np.float64, n_read)
        cr = np.fromiter(map(roads.co2, read_ids), np.float64, n_read)
    else:
        fr = cr = empty
    return humans_only, xr, vr, fr, cr


def _layout(s: BatchArrays, held: list[_Slot | None]) -> Layout:
    """The flat order of one step's libsumo calls over the active slots.

    The vehicles whose speed is set (the head and the AVs: ids, slot and vehicle indices into ``s.v_next``), all
    vehicles and the humans alone, each in the order :func:`~akhcfs_sumo.sim.batch_step.finish_step` reads them.
    """
    set_ids: list[str] = []
    set_b: list[int] = []
    set_i: list[int] = []
    read_ids: list[str] = []
    human_ids: list[str] = []
    for b in np.flatnonzero(s.active).tolist():
        h = held[b]
        assert h is not None
        for i, vid in enumerate(h.sumo_ids):
            if i == 0 or s.is_av[b, i]:
                set_ids.append(vid)
                set_b.append(b)
                set_i.append(i)
            else:
                human_ids.append(vid)
        read_ids.extend(h.sumo_ids)
    return set_ids, np.array(set_b, dtype=np.int64), np.array(set_i, dtype=np.int64), read_ids, human_ids


def _result(s: BatchArrays, b: int, h: _Slot, follower: int, source: str, roads: _Roads, decider: BatchDecider,
            emissions: bool) -> RunResult:
    """The :class:`RunResult` of slot b's finished run (as ``run_event`` builds it)."""
    n, k = int(s.n_veh[b]), int(s.k[b])
    is_av = tuple(bool(f) for f in s.is_av[b, :n])
    cfg = roads.cfg
    trace = Trace(s.tx[b, :k + 1, :n].copy(), s.tv[b, :k + 1, :n].copy(), s.ta[b, :k + 1, :n].copy(),
                  s.tu[b, :k, :n].copy() if k else np.zeros((0, n)), cfg.sim.dt, is_av, cfg.vehicle.length)
    extras: dict[str, Any] = {}
    if emissions:
        extras["energy"] = {"fuel_mg": s.fuel[b, :n].tolist(), "co2_mg": s.co2[b, :n].tolist(),
                            "emission_class": roads.emission_class()}
    extras.update(decider.extras(b))
    collision = bool(source)
    pair = (h.ids[follower], h.ids[follower - 1]) if collision and follower else None
    job = h.job
    return RunResult(job.event.event_id, job.scenario, h.controller.name, job.seed, k, h.n_steps, collision,
                     k if collision else -1, pair, source, int(s.n_nonfinite[b]), int(s.n_clipped[b]),
                     time.perf_counter() - h.t0, trace, extras, (follower or None) if collision else None)


def run_floor_batch(jobs: list[Job], cfg: Config, slots: int = DEFAULT_SLOTS) -> int:
    """Benchmark floor of the batch: the same platoons on the same roads, refilled the same way, nothing decided.

    Every follower is left to SUMO's own models (humans IDM, AVs SUMO's CACC); per step only the heads' replay
    ``setSpeed`` and one ``simulationStep``, nothing read back. Returns the run-steps simulated.
    """
    roads = _Roads(cfg, False)
    road = road_length()
    dt = cfg.sim.dt
    queue = list(reversed(jobs))
    held: list[tuple[list[str], list[float], int] | None] = [None] * min(slots, len(jobs))
    steps = 0

    def fill(b: int) -> None:
        while queue:
            job = queue.pop()
            ev, sc = job.event, job.scenario
            check_fits(ev, len(sc), cfg, road)
            st = initial_state(float(ev.v[0]), head_start_position(ev, len(sc), cfg), sc, cfg)
            rec_x = np.asarray(ev.x, dtype=float)
            hv = ((rec_x[1:] - rec_x[:-1]) / dt).tolist()
            end = len(hv) if job.max_steps is None else min(job.max_steps, len(hv))
            if end > 0:
                held[b] = (roads.insert(b, sc, st.x, st.v, sumo_models=True), hv, end)
                return
        held[b] = None

    for b in range(len(held)):
        fill(b)
    k = [0] * len(held)
    setspeed = roads.setspeed
    while any(h is not None for h in held):
        for b, h in enumerate(held):
            if h is not None:
                setspeed(h[0][0], h[1][k[b]])
        roads.advance()
        for b, h in enumerate(held):
            if h is not None:
                k[b] += 1
                steps += 1
                if k[b] >= h[2]:
                    roads.remove(h[0])
                    k[b] = 0
                    fill(b)
    return steps
