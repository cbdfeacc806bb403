"""The platoon: its state (plain lists, index 0 = platoon head) and a model that reproduces one SUMO step.

``PlatoonState`` is what every controller observes. ``PlatoonModel.step`` advances a state by one step exactly
as the co-simulation does in SUMO: humans by SUMO's IDM (:mod:`akhcfs_sumo.vehicles.idm`), AVs by the lag of
Eq. (22) (:mod:`akhcfs_sumo.vehicles.lag`), the head by a given next speed, every position by Euler
``x_{k+1} = x_k + dt * v_{k+1}``. The hybrids clone a state and roll it forward with this model for their
lookahead; ``tests/test_cosim.py`` checks it against SUMO over whole events in every scenario. ``BatchArrays`` is
the same state as arrays for a batch of platoons (one slot per run, with the run's trace and counters), the form
the compiled batch step and the batched controllers work on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.jit import formula
from akhcfs_sumo.vehicles.idm import IDMParams, idm_equilibrium_gap, idm_next_speed, idm_params
from akhcfs_sumo.vehicles.lag import LagParams, lag_params, lag_step


@formula
def bumper_gap(x_front: Any, x_ego: Any, length: float) -> Any:
    """The bumper-to-bumper gap ``x_front - L - x_ego`` [m] (x_error of Eq. 6; floats or arrays)."""
    return x_front - length - x_ego


@dataclass
class PlatoonState:
    """State of the platoon at step k (mutable; controllers must copy what they keep).

    Attributes:
        k: step index (0 at the start of the event).
        x: front-bumper positions along the road [m], index 0 = head, i = i-th follower.
        v: speeds [m/s].
        a: performed accelerations over the last step [m/s^2] (for AVs: the lag state of Eq. 22).
        is_av: whether each vehicle is autonomous (index 0 is the head, never an AV).
        length: vehicle length L [m].
        dt: step length [s].

    """

    k: int
    x: list[float]
    v: list[float]
    a: list[float]
    is_av: tuple[bool, ...]
    length: float
    dt: float

    @property
    def n_vehicles(self) -> int:
        """Number of vehicles including the head."""
        return len(self.x)

    def gap(self, i: int) -> float:
        """Bumper-to-bumper gap of vehicle i to its predecessor i-1 [m] (x_error of Eq. 6)."""
        g: float = bumper_gap(self.x[i - 1], self.x[i], self.length)
        return g

    def copy(self) -> PlatoonState:
        """An independent copy (for lookahead rollouts)."""
        return PlatoonState(self.k, list(self.x), list(self.v), list(self.a), self.is_av, self.length, self.dt)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x, v, a) as float64 arrays."""
        return np.array(self.x), np.array(self.v), np.array(self.a)


class BatchArrays(NamedTuple):
    """Per-slot state and trace of a batch (B slots, up to NV vehicles each, runs of up to T steps)."""

    x: np.ndarray
    """positions [m], (B, NV)"""
    v: np.ndarray
    """speeds [m/s], (B, NV)"""
    a: np.ndarray
    """performed accelerations (AVs: the lag state) [m/s^2], (B, NV)"""
    is_av: np.ndarray
    """AV flags, (B, NV) bool"""
    n_veh: np.ndarray
    """vehicles of the slot's platoon (head included), (B,) int64"""
    k: np.ndarray
    """the slot's step index, (B,) int64"""
    end: np.ndarray
    """the slot's last step (the event's steps or max_steps), (B,) int64"""
    n_head: np.ndarray
    """recorded head speeds of the slot's event, (B,) int64"""
    active: np.ndarray
    """slot holds a running run, (B,) bool"""
    u: np.ndarray
    """the AV commands of this step (NaN for other vehicles), (B, NV)"""
    v_next: np.ndarray
    """next speeds of the head and the AVs, (B, NV)"""
    a_next: np.ndarray
    """next lag states of the AVs, (B, NV)"""
    head_v: np.ndarray
    """the head's replayed next speeds ``(x_{k+1} - x_k) / dt``, (B, T)"""
    n_nonfinite: np.ndarray
    """non-finite commands so far, (B,) int64"""
    n_clipped: np.ndarray
    """commands outside +-a_bound so far, (B,) int64"""
    gap_hit: np.ndarray
    """follower index of this step's bumper-gap contact (0: none), (B,) int64"""
    fuel: np.ndarray
    """SUMO's fuel [mg] per vehicle since the run started, (B, NV)"""
    co2: np.ndarray
    """SUMO's CO2 [mg] per vehicle since the run started, (B, NV)"""
    tx: np.ndarray
    """trace of x, (B, T + 1, NV)"""
    tv: np.ndarray
    """trace of v, (B, T + 1, NV)"""
    ta: np.ndarray
    """trace of a, (B, T + 1, NV)"""
    tu: np.ndarray
    """trace of the commands, (B, T, NV)"""


def new_batch_arrays(slots: int, n_vehicles: int, max_steps: int) -> BatchArrays:
    """Zeroed :class:`BatchArrays` for ``slots`` runs of up to ``n_vehicles`` vehicles and ``max_steps`` steps."""
    B, NV, T = slots, n_vehicles, max_steps

    def f(*shape: int) -> np.ndarray:
        return np.zeros(shape, dtype=np.float64)

    def i() -> np.ndarray:
        return np.zeros(B, dtype=np.int64)

    return BatchArrays(f(B, NV), f(B, NV), f(B, NV), np.zeros((B, NV), dtype=np.bool_), i(), i(), i(), i(),
                       np.zeros(B, dtype=np.bool_), np.full((B, NV), math.nan), f(B, NV), f(B, NV), f(B, T), i(),
                       i(), i(), f(B, NV), f(B, NV), f(B, T + 1, NV), f(B, T + 1, NV), f(B, T + 1, NV), f(B, T, NV))


def scenario_is_av(scenario: str) -> tuple[bool, ...]:
    """Per-vehicle AV flags for a scenario string, head first (head is never an AV)."""
    return (False, *(c == "A" for c in scenario))


AVGap = Callable[[float], "float | None"]
"""An AV's steady bumper gap at a speed [m] (a controller's ``steady_gap``; None: the MDP's optimum)."""


def initial_state(v0: float, x_head0: float, scenario: str, cfg: Config, av_gap: AVGap | None = None) -> PlatoonState:
    """The platoon at step 0: every follower at the head's speed ``v0``, the gaps of :func:`initial_gaps`.

    ``sim.initial_condition: paper`` is the paper's (Section 4.1; R4): every bumper gap
    ``max(initial_time_headway * v0, initial_min_gap)``; ``equilibrium`` puts each follower at its own model's
    steady gap (R33), the AVs' from ``av_gap`` (the run's controller).
    """
    is_av = scenario_is_av(scenario)
    n = len(is_av)
    if cfg.sim.initial_condition == "paper":
        gap0 = initial_gap(v0, cfg)
        x = [x_head0 - i * (gap0 + cfg.vehicle.length) for i in range(n)]
    else:
        x = [x_head0]
        for g in initial_gaps(v0, scenario, cfg, av_gap):
            x.append(x[-1] - g - cfg.vehicle.length)
    return PlatoonState(0, x, [float(v0)] * n, [0.0] * n, is_av, cfg.vehicle.length, cfg.sim.dt)


def initial_gap(v0: float, cfg: Config) -> float:
    """The paper's initial bumper gap of every follower [m]: time headway x speed, floored (paper_readings R4)."""
    return max(cfg.sim.initial_time_headway * v0, cfg.sim.initial_min_gap)


def av_steady_gap(v0: float, cfg: Config, av_gap: AVGap | None = None) -> float:
    """An AV's equilibrium bumper gap at ``v0`` [m] (R33): its controller's, else the MDP's optimum.

    The MDP's optimum is the reward's headway ``reward.t_desire`` (Eqs. 13-14), floored at ``sim.initial_min_gap``
    (the reward has no standstill gap).
    """
    g = av_gap(v0) if av_gap is not None else None
    return float(g) if g is not None else max(cfg.reward.t_desire * v0, cfg.sim.initial_min_gap)


def initial_gaps(v0: float, scenario: str, cfg: Config, av_gap: AVGap | None = None) -> list[float]:
    """The bumper gap of each follower at step 0 [m], front first (``sim.initial_condition``; R4, R33)."""
    if cfg.sim.initial_condition == "paper":
        return [initial_gap(v0, cfg)] * len(scenario)
    human = idm_equilibrium_gap(v0, idm_params(cfg))
    return [av_steady_gap(v0, cfg, av_gap) if c == "A" else human for c in scenario]


def platoon_extent(v0: float, n_followers: int, cfg: Config) -> float:
    """Distance from the last follower's rear bumper to the head's front bumper at the start [m].

    The same for every scenario and controller of ``n_followers`` (so that every run of an event starts the head
    at the same place): under ``equilibrium`` each gap is the largest of the paper's, the IDM's, the MDP's optimum
    and the CACC's spacing policy.
    """
    gap = initial_gap(v0, cfg)
    if cfg.sim.initial_condition != "paper":
        cacc = cfg.cacc.standstill_gap + cfg.cacc.t_hw * v0  # Eq. (5) at zero error
        gap = max(gap, idm_equilibrium_gap(v0, idm_params(cfg)), av_steady_gap(v0, cfg), cacc)
    return (n_followers + 1) * cfg.vehicle.length + n_followers * gap


class PlatoonParams(NamedTuple):
    """What the platoon formulas read: the humans' IDM, the AVs' lag and the vehicle length."""

    idm: IDMParams
    """SUMO's IDM of the human drivers (and the step length)"""
    lag: LagParams
    """the AVs' actuation (Eqs. 7, 22)"""
    length: float
    """vehicle length L [m]"""


def platoon_params(cfg: Config) -> PlatoonParams:
    """The platoon record of a configuration."""
    return PlatoonParams(idm_params(cfg), lag_params(cfg), cfg.vehicle.length)


@formula
def move_platoon(x: Any, v: Any, a: Any, is_av: Any, v_next: Any, p: PlatoonParams) -> None:
    """One SUMO step of the whole platoon, in place, given the head's and the AVs' next speeds in ``v_next``.

    Humans' next speeds come from SUMO's IDM on the state at step k (synchronous: SUMO plans every move before
    executing any) and are written into ``v_next``; the performed accelerations of the head and the humans
    become ``(v_{k+1} - v_k) / dt`` (the AVs' lag states are the caller's); every position advances by Euler
    ``x_{k+1} = x_k + dt * v_{k+1}``. Works on lists and on numpy arrays (index 0 = head).
    """
    dt, length = p.idm.dt, p.length
    n = len(x)
    for i in range(1, n):
        if not is_av[i]:
            v_next[i] = idm_next_speed(v[i], v[i - 1], bumper_gap(x[i - 1], x[i], length), p.idm)
    for i in range(n):
        if not is_av[i]:
            a[i] = (v_next[i] - v[i]) / dt
        x[i] = x[i] + dt * v_next[i]
        v[i] = v_next[i]


@formula
def platoon_step(x: Any, v: Any, a: Any, is_av: Any, head_v_next: float, commands: Any, v_next: Any,
                 p: PlatoonParams) -> None:
    """One step of the platoon model in place: AVs by the lag of ``commands`` (Eq. 22), then :func:`move_platoon`.

    ``commands[i]`` is AV i's commanded acceleration (other entries are ignored); ``v_next`` is scratch of the
    platoon's size.
    """
    v_next[0] = head_v_next
    for i in range(1, len(x)):
        if is_av[i]:
            v_next[i], a[i] = lag_step(v[i], a[i], commands[i], p.lag)
    move_platoon(x, v, a, is_av, v_next, p)


class PlatoonModel:
    """Steps a :class:`PlatoonState` exactly as one SUMO step of the co-simulation (:func:`platoon_step`)."""

    def __init__(self, cfg: Config) -> None:
        self.cfg = cfg
        self.params = platoon_params(cfg)

    def step(self, s: PlatoonState, head_v_next: float, commands: Sequence[float | None]) -> PlatoonState:
        """Advance ``s`` in place by one step and return it.

        Args:
            s: state at step k (modified in place).
            head_v_next: the head's speed over the step [m/s].
            commands: per vehicle, the AV's commanded acceleration [m/s^2] (ignored for non-AVs; None = 0).

        """
        cmds = [0.0 if c is None else c for c in commands]
        platoon_step(s.x, s.v, s.a, s.is_av, head_v_next, cmds, [0.0] * len(s.x), self.params)
        s.k += 1
        return s


HEAD_MODES = ("constant_speed", "constant_accel", "oracle")
"""The head predictions of ``sim.head_prediction``, in the order of their codes in the compiled deciders."""


@formula
def constant_accel_speed(v0: float, a0: float, dt: float, t: int) -> float:
    """The head's predicted speed after ``t + 1`` steps holding its acceleration ``a0`` [m/s].

    ``v0 + (t + 1) dt a0``, floored at 0 (a braking head stops, it does not reverse); ``sim.head_prediction:
    constant_accel``.
    """
    v = v0 + (t + 1) * dt * a0
    return v if v > 0.0 else 0.0


class HeadPredictor:
    """How lookahead rollouts predict the platoon head (``sim.head_prediction``; paper_readings R5).

    ``constant_speed`` holds the head's current speed (no recorded data is read); ``constant_accel`` holds its
    current acceleration (``state.a[0]``, the performed acceleration of the last step, as a CACC vehicle receives
    the predecessor's by V2V), the speed floored at 0 (:func:`constant_accel_speed`); ``oracle`` reads the
    recording's future (for ablation only; needs the event).
    """

    def __init__(self, mode: str = "constant_speed", head_v_next: Sequence[float] | None = None) -> None:
        if mode not in HEAD_MODES:
            raise ValueError(f"unknown head prediction {mode!r} (one of {', '.join(HEAD_MODES)})")
        if mode == "oracle" and head_v_next is None:
            raise ValueError("oracle head prediction needs the recorded head speeds")
        self.mode = mode
        self.head_v_next = list(head_v_next or [])

    def speeds(self, state: PlatoonState, horizon: int) -> list[float]:
        """The head's predicted next speeds for steps k .. k+horizon-1 [m/s]."""
        if self.mode == "constant_speed":
            return [state.v[0]] * horizon
        if self.mode == "constant_accel":
            v0, a0, dt = float(state.v[0]), float(state.a[0]), float(state.dt)
            return [constant_accel_speed(v0, a0, dt, t) for t in range(horizon)]
        seq = self.head_v_next[state.k: state.k + horizon]
        last = seq[-1] if seq else state.v[0]
        return seq + [last] * (horizon - len(seq))
