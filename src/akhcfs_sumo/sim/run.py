"""One co-simulation run: an event, a scenario and a controller, stepped in SUMO (or in the platoon model).

The loop at step k (synchronous, as in SUMO): every AV's controller sees the state at k and commands an
acceleration; the command is bounded (Eq. 7) and passed through the lag (Eq. 22) to give the AV's next speed;
the head's next speed is ``(x_{k+1} - x_k) / dt`` of the recording (exact replay); SUMO (or the model) then
moves everybody, humans by IDM. A collision (SUMO's report, or a bumper gap <= ``sim.collision_gap``) ends
the run. The trace holds x, v, a of every vehicle at every step and the AV commands.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.data.events import Event
from akhcfs_sumo.errors import RoadTooShortError
from akhcfs_sumo.vehicles.idm import idm_next_speed
from akhcfs_sumo.vehicles.lag import lag_step
from akhcfs_sumo.vehicles.platoon import PlatoonState, initial_state, platoon_extent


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
        return self.x[:, :-1] - self.length - self.x[:, 1:]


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
    collision_source: str
    n_nonfinite_commands: int
    n_clipped_commands: int
    wall_s: float
    trace: Trace
    extras: dict[str, Any] = field(default_factory=dict)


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


class ModelBackend:
    """Steps the platoon with :class:`~akhcfs_sumo.vehicles.platoon.PlatoonModel` physics instead of SUMO.

    With ``head_x``/``head_v`` given, the head's state is overwritten from them after every step (to feed the
    model SUMO's actual head trajectory in the exactness test).
    """

    def __init__(self, cfg: Config, head_x: np.ndarray | None = None, head_v: np.ndarray | None = None) -> None:
        self.cfg = cfg
        self.head_x = head_x
        self.head_v = head_v

    def reset(self, state: PlatoonState, scenario: str) -> None:
        """Nothing to start; the state is the model's state."""
        if self.head_x is not None and self.head_v is not None:
            state.x[0] = float(self.head_x[0])
            state.v[0] = float(self.head_v[0])

    def step(self, state: PlatoonState, head_v_next: float, v_next: list[float]) -> bool:
        """One model step (humans by SUMO's IDM, AV speeds given, Euler positions)."""
        dt, L, idm = state.dt, state.length, self.cfg.idm
        x, v, a, is_av = state.x, state.v, state.a, state.is_av
        n = len(x)
        vn = list(v_next)
        vn[0] = head_v_next
        for i in range(1, n):
            if not is_av[i]:
                vn[i] = idm_next_speed(v[i], v[i - 1], x[i - 1] - L - x[i], idm, dt)
        for i in range(n):
            if not is_av[i]:
                a[i] = (vn[i] - v[i]) / dt
            x[i] = x[i] + dt * vn[i]
            v[i] = vn[i]
        state.k += 1
        if self.head_x is not None and self.head_v is not None:
            x[0] = float(self.head_x[state.k])
            v[0] = float(self.head_v[state.k])
        return False

    def collisions(self) -> list[tuple[str, str]]:
        """The model reports no collisions itself (the loop checks gaps)."""
        return []

    def close(self) -> None:
        """Nothing to close."""


def run_event(event: Event, scenario: str, controller: Controller, cfg: Config, *, seed: int = 0,
              backend: Any = None, road: float | None = None, max_steps: int | None = None,
              on_step: Any = None) -> RunResult:
    """Run one event in one scenario with one controller driving every AV.

    Args:
        event: the recorded leader the head replays.
        scenario: H/A string (validated by the caller).
        controller: drives every AV of the platoon (reset here).
        cfg: configuration.
        seed: recorded with the result and passed to the controller.
        backend: a :class:`~akhcfs_sumo.sim.cosim.SumoPlatoon` (default) or a :class:`ModelBackend`.
        road: road length [m] for the fit check (default: the SUMO network's).
        max_steps: stop after this many steps (default: the whole event).
        on_step: optional callback ``on_step(state)`` after every step (GUI screenshots, tests).

    Returns:
        the run's :class:`RunResult` with its trace.

    """
    from akhcfs_sumo.sim.cosim import SumoPlatoon, road_length, vehicle_ids

    t0 = time.perf_counter()
    n_f = len(scenario)
    if backend is None:
        backend = SumoPlatoon(cfg)
    if road is None:
        road = road_length() if isinstance(backend, SumoPlatoon) else math.inf
    check_fits(event, n_f, cfg, road)
    x0 = head_start_position(event, n_f, cfg)
    state = initial_state(float(event.v[0]), x0, scenario, cfg)
    controller.reset(scenario, cfg, seed)
    backend.reset(state, scenario)
    dt = cfg.sim.dt
    rec_x = np.asarray(event.x, dtype=float)
    head_v_next = ((rec_x[1:] - rec_x[:-1]) / dt).tolist()  # v_k = (x_{k+1} - x_k) / dt: exact replay
    n_steps = len(head_v_next) if max_steps is None else min(max_steps, len(head_v_next))
    av_idx = [i for i, f in enumerate(state.is_av) if f]
    avcfg, a_bound, L, gap_min = cfg.av, cfg.av.a_bound, cfg.vehicle.length, cfg.sim.collision_gap
    n = state.n_vehicles
    xs = [tuple(state.x)]
    vs = [tuple(state.v)]
    as_ = [tuple(state.a)]
    us: list[tuple[float, ...]] = []
    nan_u = [math.nan] * n
    v_next = [0.0] * n
    n_bad = n_clip = 0
    collision, c_step, c_pair, c_src = False, -1, None, ""
    ids = vehicle_ids(scenario)
    for k in range(n_steps):
        u_row = list(nan_u)
        a_next: dict[int, float] = {}
        for i in av_idx:
            u = controller.act(state, i)
            if not (-a_bound <= u <= a_bound):
                if u != u or u in (math.inf, -math.inf):
                    n_bad += 1
                else:
                    n_clip += 1
            vn, an = lag_step(state.v[i], state.a[i], u, avcfg, dt)
            v_next[i] = vn
            a_next[i] = an
            u_row[i] = u
        sumo_col = backend.step(state, head_v_next[k], v_next)
        for i, an in a_next.items():
            state.a[i] = an
        xs.append(tuple(state.x))
        vs.append(tuple(state.v))
        as_.append(tuple(state.a))
        us.append(tuple(u_row))
        if on_step is not None:
            on_step(state)
        x = state.x
        for i in range(1, n):
            if x[i - 1] - L - x[i] <= gap_min:
                collision, c_step, c_pair, c_src = True, state.k, (ids[i], ids[i - 1]), "gap"
                break
        if sumo_col and not collision:
            pairs = backend.collisions()
            collision, c_step, c_src = True, state.k, "sumo"
            c_pair = pairs[0] if pairs else None
        if collision:
            break
    trace = Trace(np.array(xs), np.array(vs), np.array(as_),
                  np.array(us) if us else np.zeros((0, n)), dt, state.is_av, L)
    return RunResult(event.event_id, scenario, controller.name, seed, len(us), len(head_v_next), collision,
                     c_step, c_pair, c_src, n_bad, n_clip, time.perf_counter() - t0, trace)
