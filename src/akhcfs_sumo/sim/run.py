"""One co-simulation run: an event, a scenario and a controller, stepped in SUMO (or in the platoon model).

The loop at step k (synchronous, as in SUMO): every AV's controller sees the state at k and commands an
acceleration; the command is bounded (Eq. 7) and passed through the lag (Eq. 22) to give the AV's next speed;
the head's next speed is ``(x_{k+1} - x_k) / dt`` of the recording (exact replay); SUMO (or the model) then
moves everybody, humans by IDM. A synthetic event may make its head jump once (a cut-out or a cut-in,
:class:`HeadJump`): the head is then placed where the event says after that step. A collision (SUMO's report,
or a bumper gap <= ``sim.collision_gap``) ends the run. The trace holds x, v, a of every vehicle at every step
and the AV commands.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import RoadTooShortError
from akhcfs_sumo.sim.backend import Backend
from akhcfs_sumo.sim.cosim import vehicle_ids
from akhcfs_sumo.vehicles.lag import lag_params, lag_step
from akhcfs_sumo.vehicles.platoon import AVGap, bumper_gap, initial_state, platoon_extent


@dataclass
class Trace:
    """Per-step record of a run (T = steps + 1 rows; vehicle 0 = head).

    Attributes:
        x: positions [m], shape (T, n).
        v: speeds [m/s], shape (T, n).
        a: performed accelerations over the step that led to each row [m/s^2] (row 0: 0), shape (T, n).
        u: commanded accelerations of the AVs at each step (NaN for non-AVs), shape (T-1, n).
        dt: step length [s].
        is_av: AV flags.
        length: vehicle length [m].

    """

    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    u: np.ndarray
    dt: float
    is_av: tuple[bool, ...]
    length: float

    @property
    def gaps(self) -> np.ndarray:
        """Bumper gap of each follower to its predecessor, shape (T, n-1)."""
        gaps: np.ndarray = bumper_gap(self.x[:, :-1], self.x[:, 1:], self.length)
        return gaps


@dataclass
class RunResult:
    """Outcome of one run: collision info, counters and the trace."""

    event_id: str
    scenario: str
    controller: str
    seed: int
    steps: int
    n_steps_event: int
    collision: bool
    collision_step: int
    collision_pair: tuple[str, str] | None
    """SUMO ids (rear vehicle, front vehicle) of the collision, e.g. ("f2_A", "f1_H")"""
    collision_source: str
    n_nonfinite_commands: int
    n_clipped_commands: int
    wall_s: float
    trace: Trace
    extras: dict[str, Any] = field(default_factory=dict)
    collision_follower: int | None = None
    """platoon index (1..n) of the rear vehicle of the collision, None without one"""


@dataclass(frozen=True)
class HeadJump:
    """A jump of the head during one step of a synthetic event (``event.meta['head_jump']``; :mod:`akhcfs_sumo.stress`).

    Over the step ``step -> step + 1`` the head drives at ``event.v[step + 1]`` and is then placed anew: with
    ``headway`` None, ``offset`` metres ahead of where that speed took it (a cut-out: the vehicle ahead leaves the
    lane and a farther, slower one becomes the leader; the recording's positions jump by the same amount); with
    ``headway`` [s], at that time headway ahead of the first follower's front bumper, ``headway x v_1`` plus a
    vehicle length (a cut-in: a vehicle enters the lane right ahead of follower 1). Its performed acceleration
    over the step is ``event.a[step + 1]`` (the new leader's, not the jump's).
    """

    step: int
    offset: float
    headway: float | None

    @staticmethod
    def of(event: Event) -> HeadJump | None:
        """The event's jump, or None (every recorded event)."""
        j = event.meta.get("head_jump") if event.meta else None
        if not j:
            return None
        k = int(j["step"])
        x = np.asarray(event.x, dtype=float)
        h = j.get("headway")
        offset = float(x[k + 1] - x[k] - event.dt * float(event.v[k + 1]))
        return HeadJump(k, offset, None if h is None else float(h))

    def target(self, x_head: float, x_1: float, v_1: float, length: float) -> float:
        """Where the head's front bumper goes after the jump step (head at ``x_head``, follower 1 at ``x_1, v_1``)."""
        if self.headway is None:
            return x_head + self.offset
        return x_1 + length + self.headway * v_1


def has_head_jump(event: Event) -> bool:
    """True for a synthetic event whose head jumps (:class:`HeadJump`)."""
    return HeadJump.of(event) is not None


def head_start_position(event: Event, n_followers: int, cfg: Config) -> float:
    """Where the head's front bumper starts [m]: the platoon fits behind it with ``road_margin`` to spare."""
    return cfg.sim.road_margin + platoon_extent(float(event.v[0]), n_followers, cfg)


def check_fits(event: Event, n_followers: int, cfg: Config, road: float) -> None:
    """RoadTooShortError if the platoon plus the event's travel distance do not fit on a road of ``road`` m."""
    need = head_start_position(event, n_followers, cfg) + event.travel + cfg.sim.road_margin
    if need > road:
        raise RoadTooShortError(
            f"event {event.event_id}: needs {need:.0f} m of road (leader travels {event.travel:.0f} m, platoon "
            f"{platoon_extent(float(event.v[0]), n_followers, cfg):.0f} m), the SUMO road is {road:.0f} m; "
            "lengthen sumo_net/road.edg.xml and rebuild the network (make net)")


class PlatoonRun:
    """One event x scenario being stepped: AV commands in, next state and collision check out.

    The single stepping path shared by :func:`run_event`, the gymnasium environment and training. At each
    step the commands (one per AV, indexed by vehicle) are bounded (Eq. 7) and passed through the lag
    (Eq. 22); the head replays the recording exactly; the backend moves everybody; a collision (SUMO's report
    or a bumper gap <= ``sim.collision_gap``) is recorded and ends the run.
    """

    collision_pair: tuple[str, str] | None
    """SUMO ids (rear vehicle, front vehicle) of the collision; None without one or when no follower was named"""

    def __init__(self, event: Event, scenario: str, cfg: Config, backend: Backend, road: float | None = None,
                 av_gap: AVGap | None = None) -> None:
        self.event, self.scenario, self.cfg = event, scenario, cfg
        n_f = len(scenario)
        check_fits(event, n_f, cfg, backend.road_length if road is None else road)
        self.backend = backend
        self.dt = cfg.sim.dt
        self.lag = lag_params(cfg)
        self.state = initial_state(float(event.v[0]), head_start_position(event, n_f, cfg), scenario, cfg, av_gap)
        backend.reset(self.state, scenario)
        rec_x = np.asarray(event.x, dtype=float)
        self.head_v_next = ((rec_x[1:] - rec_x[:-1]) / self.dt).tolist()  # v_k = (x_{k+1} - x_k) / dt
        self.jump = HeadJump.of(event)
        if self.jump is not None:  # the step of the jump drives the new leader's speed; the jump is a placement
            self.head_v_next[self.jump.step] = float(event.v[self.jump.step + 1])
        self.n_steps = len(self.head_v_next)
        self.av_idx = [i for i, f in enumerate(self.state.is_av) if f]
        self.ids = vehicle_ids(scenario)
        self._v_next = [0.0] * self.state.n_vehicles
        self.collision, self.collision_step, self.collision_pair, self.collision_source = False, -1, None, ""
        self.collision_follower: int | None = None
        self.n_nonfinite = self.n_clipped = 0

    @property
    def done(self) -> bool:
        """True after a collision or at the end of the event."""
        return self.collision or self.state.k >= self.n_steps

    def step(self, commands: Sequence[float]) -> bool:
        """Advance one step with ``commands[i]`` for every AV i (other entries ignored); True on collision."""
        state, cfg, lag = self.state, self.cfg, self.lag
        a_bound = lag.a_bound
        v_next = self._v_next
        a_next = []
        for i in self.av_idx:
            u = commands[i]
            if not (-a_bound <= u <= a_bound):
                if u != u or u in (math.inf, -math.inf):
                    self.n_nonfinite += 1
                else:
                    self.n_clipped += 1
            vn, an = lag_step(state.v[i], state.a[i], u, lag)
            v_next[i] = vn
            a_next.append(an)
        sumo_col = self.backend.step(state, self.head_v_next[state.k], v_next)
        for i, an in zip(self.av_idx, a_next, strict=True):
            state.a[i] = an
        jump = self.jump
        if jump is not None and state.k == jump.step + 1:
            self.backend.place_head(state, jump.target(state.x[0], state.x[1], state.v[1], state.length))
            state.a[0] = float(self.event.a[jump.step + 1])
        x, L, gap_min = state.x, state.length, cfg.sim.collision_gap
        for i in range(1, len(x)):
            if bumper_gap(x[i - 1], x[i], L) <= gap_min:
                self._collide(i, "gap")
                return True
        if sumo_col:
            followers = self.backend.colliding_followers()
            self._collide(followers[0] if followers else None, "sumo")
            return True
        return False

    def _collide(self, follower: int | None, source: str) -> None:
        """Record a collision of ``follower`` (the rear vehicle; None if the backend did not say) at this step."""
        self.collision, self.collision_step, self.collision_source = True, self.state.k, source
        self.collision_follower = follower
        self.collision_pair = (self.ids[follower], self.ids[follower - 1]) if follower else None


def run_event(event: Event, scenario: str, controller: Controller, cfg: Config, *, backend: Backend, seed: int = 0,
              road: float | None = None, max_steps: int | None = None,
              on_step: Any = None) -> RunResult:
    """Run one event in one scenario with one controller driving every AV.

    Args:
        event: the recorded leader the head replays.
        scenario: H/A string (validated by the caller).
        controller: drives every AV of the platoon (reset here).
        cfg: configuration.
        seed: recorded with the result and passed to the controller.
        backend: what moves the platoon (:func:`~akhcfs_sumo.sim.backend.make_backend`).
        road: road length [m] for the fit check (default: the backend's).
        max_steps: stop after this many steps (default: the whole event).
        on_step: optional callback ``on_step(state)`` after every step (GUI screenshots, tests).

    Returns:
        the run's :class:`RunResult` with its trace.
    """
    t0 = time.perf_counter()
    run = PlatoonRun(event, scenario, cfg, backend, road, controller.steady_gap)
    controller.reset(scenario, cfg, seed)
    controller.bind_event(run.head_v_next)
    state = run.state
    n_steps = run.n_steps if max_steps is None else min(max_steps, run.n_steps)
    n = state.n_vehicles
    xs = [tuple(state.x)]
    vs = [tuple(state.v)]
    as_ = [tuple(state.a)]
    us: list[tuple[float, ...]] = []
    nan_u = [math.nan] * n
    av_idx = run.av_idx
    act = controller.act
    for _ in range(n_steps):
        u_row = list(nan_u)
        for i in av_idx:
            u_row[i] = act(state, i)
        hit = run.step(u_row)
        xs.append(tuple(state.x))
        vs.append(tuple(state.v))
        as_.append(tuple(state.a))
        us.append(tuple(u_row))
        if on_step is not None:
            on_step(state)
        if hit:
            break
    trace = Trace(np.array(xs), np.array(vs), np.array(as_),
                  np.array(us) if us else np.zeros((0, n)), cfg.sim.dt, state.is_av, state.length)
    extras: dict[str, Any] = {}
    energy = run.backend.energy()
    if energy is not None:
        extras["energy"] = energy
    decisions: Sequence[tuple[float, ...]] | None = getattr(controller, "decisions", None)
    if decisions:
        extras["decisions"] = list(decisions)
    return RunResult(event.event_id, scenario, controller.name, seed, len(us), run.n_steps, run.collision,
                     run.collision_step, run.collision_pair, run.collision_source, run.n_nonfinite, run.n_clipped,
                     time.perf_counter() - t0, trace, extras, run.collision_follower)
