"""Synthetic leader manoeuvres beyond NGSIM (stress events) and whether their collisions are avoidable.

The stress events (``source = "stress"``: brakings, waves, speed drops, hard stops, cut-outs, cut-ins) start from
the paper's initial condition or the platoon's steady state; :func:`first_follower_avoidability`,
:func:`follower_avoidability` and :func:`last_avoidable_step` decide by full braking through the lag of Eq. (22)
whether a collision could have been avoided. The events' parameters and the check's rules: docs/stress.md, section
"The stress events and the avoidability check (`akhcfs_sumo.stress`)".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.sim.run import HeadJump, RunResult, Trace, head_start_position
from akhcfs_sumo.vehicles.lag import lag_params, lag_step
from akhcfs_sumo.vehicles.platoon import initial_gap

STRESS_SOURCE = "stress"
"""``Event.source`` of every stress event."""

BRAKE_DECELS = (3.0, 5.0, 7.0, 9.0)
"""emergency-braking decelerations [m/s^2]"""
BRAKE_SPEEDS = (10.0, 20.0, 30.0)
"""initial speeds of the emergency brakings [m/s]"""
WAVES = ((6.0, 10.0), (6.0, 20.0), (10.0, 10.0), (10.0, 20.0))
"""(amplitude A [m/s], period P [s]) of the stop-and-go waves v = A (1 - sin(2 pi t / P))"""
DROPS = ((20.0, 10.0, 3.0), (25.0, 10.0, 6.0), (30.0, 15.0, 9.0))
"""(from [m/s], to [m/s], deceleration [m/s^2]) of the sudden speed drops"""
SETTLE_S = 20.0
"""time held at the final speed after a braking or a drop [s]"""
WARMUP_S = 30.0
"""constant-speed driving before a manoeuvre from the steady state [s]"""
HOLD_S = 40.0
"""time the new leader of a cut-out or a cut-in is followed [s]"""
STOPS = tuple((v, d) for v in (15.0, 24.0, 33.0) for d in (2.0, 2.75, 3.5))
"""(speed [m/s], deceleration [m/s^2]) of the hard stops from the steady state"""
CUT_OUTS = tuple((v, g, 5.0) for v in (15.0, 25.0) for g in (20.0, 50.0, 80.0))
"""(speed V [m/s], gap jump [m], new leader's speed [m/s]) of the cut-outs"""
CUT_INS = tuple((v, h, v - 3.0) for v in (15.0, 25.0) for h in (0.3, 0.45, 0.6))
"""(speed V [m/s], time headway [s] ahead of follower 1, the entering vehicle's speed [m/s]) of the cut-ins"""


def _num(v: float) -> str:
    """Compact number for ids: 9.0 -> '9', 2.5 -> '2.5'."""
    return f"{v:g}"


def event_from_speeds(v: np.ndarray, event_id: str, dt: float = 0.1, meta: dict[str, Any] | None = None) -> Event:
    """An :class:`Event` whose replayed head drives exactly the speeds ``v`` (``x_{k+1} = x_k + dt v_{k+1}``)."""
    v = np.maximum(np.asarray(v, dtype=float), 0.0)
    x = np.concatenate([[0.0], np.cumsum(v[1:] * dt)])
    a = np.concatenate([[0.0], np.diff(v) / dt])
    ev = Event(event_id, STRESS_SOURCE, dt, x, v, a, meta=dict(meta or {}))
    ev.validate()
    return ev


def braking_event(decel: float, v0: float, dt: float = 0.1, settle: float = SETTLE_S) -> Event:
    """Emergency braking from ``v0`` at ``decel`` to a stop from step 0, then standstill for ``settle`` s."""
    n = math.ceil((v0 / decel + settle) / dt) + 1
    t = np.arange(n) * dt
    v = np.maximum(v0 - decel * t, 0.0)
    return event_from_speeds(v, f"stress:brake_-{_num(decel)}_v{_num(v0)}", dt,
                             {"kind": "brake", "decel": decel, "v0": v0, "onset_step": 0})


def wave_event(amplitude: float, period: float, dt: float = 0.1, periods: int = 3, hold: float = 10.0) -> Event:
    """Stop-and-go waves ``v = A (1 - sin(2 pi t / P))`` for ``periods`` periods, then speed A for ``hold`` s."""
    n_wave = round(periods * period / dt)
    t = np.arange(n_wave) * dt
    v = amplitude * (1.0 - np.sin(2.0 * math.pi * t / period))
    v = np.concatenate([v, np.full(round(hold / dt) + 1, amplitude)])
    return event_from_speeds(v, f"stress:wave_a{_num(amplitude)}_p{_num(period)}", dt,
                             {"kind": "wave", "amplitude": amplitude, "period": period, "periods": periods,
                              "onset_step": 0})


def drop_event(v_from: float, v_to: float, decel: float, dt: float = 0.1, settle: float = SETTLE_S) -> Event:
    """A sudden speed drop from ``v_from`` to ``v_to`` at ``decel`` from step 0, then ``v_to`` for ``settle`` s."""
    n = math.ceil(((v_from - v_to) / decel + settle) / dt) + 1
    t = np.arange(n) * dt
    v = np.maximum(v_from - decel * t, v_to)
    return event_from_speeds(v, f"stress:drop_{_num(v_from)}to{_num(v_to)}_d{_num(decel)}", dt,
                             {"kind": "drop", "v_from": v_from, "v_to": v_to, "decel": decel, "onset_step": 0})


def _warmup(v0: float, dt: float) -> np.ndarray:
    """``WARMUP_S`` of constant speed ``v0``: rows 0 .. n_warm - 1 (the onset row is n_warm)."""
    return np.full(round(WARMUP_S / dt), v0)


def hard_stop_event(v0: float, decel: float, dt: float = 0.1, settle: float = SETTLE_S) -> Event:
    """``WARMUP_S`` at ``v0``, then a stop at ``decel`` (the onset row is the first slower one), ``settle`` s still."""
    warm = _warmup(v0, dt)
    n = math.ceil((v0 / decel + settle) / dt) + 1
    v = np.concatenate([warm, np.maximum(v0 - decel * np.arange(1, n + 1) * dt, 0.0)])
    return event_from_speeds(v, f"stress:stop_v{_num(v0)}_d{_num(decel)}", dt,
                             {"kind": "stop", "v0": v0, "decel": decel, "onset_step": len(warm)})


def _jump_event(v0: float, v_new: float, event_id: str, dt: float, meta: dict[str, Any], offset: float,
                headway: float | None) -> Event:
    """``WARMUP_S`` at ``v0``, a head jump on the step into the onset row, then ``v_new`` for ``HOLD_S``."""
    warm = _warmup(v0, dt)
    v = np.concatenate([warm, np.full(round(HOLD_S / dt) + 1, v_new)])
    k = len(warm) - 1  # the jump step: row k -> k + 1 (the onset row)
    meta = {**meta, "onset_step": k + 1, "head_jump": {"step": k, "headway": headway}}
    ev = event_from_speeds(v, event_id, dt, meta)
    ev.x[k + 1:] += offset  # the recording jumps as the head does (a cut-in is placed by the run: no jump here)
    ev.a[k + 1] = 0.0  # the new leader drives at constant speed; the jump is not an acceleration
    ev.validate()
    return ev


def cut_out_event(v0: float, gap_jump: float, v_new: float, dt: float = 0.1) -> Event:
    """A cut-out: after ``WARMUP_S`` at ``v0`` the gap jumps by ``gap_jump`` m to a leader driving ``v_new``."""
    return _jump_event(v0, v_new, f"stress:cutout_v{_num(v0)}_g{_num(gap_jump)}_u{_num(v_new)}", dt,
                       {"kind": "cutout", "v0": v0, "gap_jump": gap_jump, "v_new": v_new}, gap_jump, None)


def cut_in_event(v0: float, headway: float, v_new: float, dt: float = 0.1) -> Event:
    """A cut-in: after ``WARMUP_S`` at ``v0`` a vehicle driving ``v_new`` enters ``headway`` s ahead of follower 1."""
    return _jump_event(v0, v_new, f"stress:cutin_v{_num(v0)}_h{_num(headway)}", dt,
                       {"kind": "cutin", "v0": v0, "headway": headway, "v_new": v_new}, 0.0, headway)


def stress_events(dt: float = 0.1) -> list[Event]:
    """The stress event set: 12 emergency brakings, 4 stop-and-go waves, 3 sudden speed drops, then 21 more.

    The first 19 start at step 0; then, from the steady state, 9 hard stops, 6 cut-outs and 6 cut-ins.
    """
    evs = [braking_event(d, v0, dt) for v0 in BRAKE_SPEEDS for d in BRAKE_DECELS]
    evs += [wave_event(a, p, dt) for a, p in WAVES]
    evs += [drop_event(f, t, d, dt) for f, t, d in DROPS]
    evs += [hard_stop_event(v0, d, dt) for v0, d in STOPS]
    evs += [cut_out_event(v0, g, u, dt) for v0, g, u in CUT_OUTS]
    evs += [cut_in_event(v0, h, u, dt) for v0, h, u in CUT_INS]
    return evs


def onset_step(event: Event) -> int:
    """The manoeuvre's onset row (``meta['onset_step']``; 0 for a recorded event)."""
    return int(event.meta.get("onset_step", 0)) if event.meta else 0


def is_stress(event_id: str) -> bool:
    """True for the id of a stress event."""
    return str(event_id).startswith("stress:")


@dataclass(frozen=True)
class Avoidability:
    """Outcome of the best-case (full-braking) check of one follower against its predecessor's trajectory.

    Attributes:
        avoidable: full braking keeps the bumper gap above ``sim.collision_gap`` over the whole horizon.
        min_gap: the smallest gap under full braking over the horizon [m].
        min_gap_step: trace row of that smallest gap.
        start_step: the row full braking starts from.
        end_step: the last row checked (the predecessor's trajectory is known up to it).

    """

    avoidable: bool
    min_gap: float
    min_gap_step: int
    start_step: int
    end_step: int


def full_brake(x0: float, v0: float, a0: float, n_steps: int, cfg: Config) -> tuple[np.ndarray, np.ndarray]:
    """Positions and speeds (rows 0..n_steps) of a vehicle commanding ``-a_bound`` at every step through the lag.

    Row 0 is the given state; each step is :func:`~akhcfs_sumo.vehicles.lag.lag_step` then
    ``x_{k+1} = x_k + dt v_{k+1}`` (exactly how an AV moves in the co-simulation).
    """
    dt, lag = cfg.sim.dt, lag_params(cfg)
    xs = np.empty(n_steps + 1)
    vs = np.empty(n_steps + 1)
    x, v, a = float(x0), float(v0), float(a0)
    xs[0], vs[0] = x, v
    for k in range(1, n_steps + 1):
        v, a = lag_step(v, a, -lag.a_bound, lag)
        x += dt * v
        xs[k], vs[k] = x, v
    return xs, vs


def full_brake_margin(pred_x: np.ndarray, x0: float, v0: float, a0: float, cfg: Config,
                      start_step: int = 0) -> Avoidability:
    """Full braking from state (x0, v0, a0) at row ``start_step`` against the predecessor's positions ``pred_x``.

    ``pred_x[j]`` is the predecessor's front bumper at row ``start_step + j`` (j = 0 is the start row). The gap is
    checked at rows ``start_step + 1 ..`` (the start row's gap is the given state's).
    """
    pred_x = np.asarray(pred_x, dtype=float)
    n = len(pred_x) - 1
    end = start_step + max(n, 0)
    if n < 1:
        gap0 = float(pred_x[0] - cfg.vehicle.length - x0) if len(pred_x) else math.inf
        return Avoidability(gap0 > cfg.sim.collision_gap, gap0, start_step, start_step, end)
    xs, _ = full_brake(x0, v0, a0, n, cfg)
    gaps = pred_x[1:] - cfg.vehicle.length - xs[1:]
    j = int(np.argmin(gaps))
    return Avoidability(bool(np.all(gaps > cfg.sim.collision_gap)), float(gaps[j]), start_step + 1 + j,
                        start_step, end)


def first_follower_avoidability(event: Event, n_followers: int, cfg: Config) -> Avoidability:
    """Exact check of the first follower over the whole event, from the paper's initial platoon state (strict).

    The head replays the event exactly (row k at ``x_head0 + x_k - x_0``); the first follower starts at the head's
    speed, at the initial gap, with zero acceleration, holds that speed up to the onset row s
    (:func:`onset_step`; the head drives that constant speed until then) and brakes fully from row s. A cut-in's
    head is placed at its headway ahead of this reference follower at row s. The answer does not depend on the
    scenario (the head's start position cancels out).
    """
    x_head0 = head_start_position(event, n_followers, cfg)
    head_x = x_head0 + (np.asarray(event.x, dtype=float) - float(event.x[0]))
    v0, s = float(event.v[0]), onset_step(event)
    x0 = x_head0 - initial_gap(v0, cfg) - cfg.vehicle.length
    if s == 0:
        return full_brake_margin(head_x, x0, v0, 0.0, cfg)
    x_s = x0 + s * event.dt * v0  # cruising at v0 up to the onset row (the head does too)
    jump = HeadJump.of(event)
    if jump is not None and jump.headway is not None and jump.step + 1 == s:
        head_x = head_x.copy()
        head_x[s:] += jump.target(0.0, x_s, v0, cfg.vehicle.length) - head_x[s]
    return full_brake_margin(head_x[s:], x_s, v0, 0.0, cfg, start_step=s)


def predecessor_track(trace: Trace, follower: int, cfg: Config, end_step: int | None = None,
                      event: Event | None = None) -> tuple[np.ndarray, bool]:
    """Positions (from row 0) of ``follower``'s predecessor over which a full-braking check runs.

    Follower 1's predecessor is the scripted head: with ``event`` given, its replay over the whole event (exact,
    whatever the run's length). Otherwise the trace's rows up to ``end_step`` (default the last row); if that
    horizon ends before the event does (a collision ended the run, or ``end_step`` cuts it), the predecessor is
    assumed to brake to a stop at the physical limit ``idm.emergency_decel`` right after it -- the worst it can do
    -- so "avoidable" then holds whatever the predecessor did next. Returns (positions, extended).
    """
    last = trace.x.shape[0] - 1
    end = last if end_step is None else min(int(end_step), last)
    if follower == 1 and event is not None:
        rec = np.asarray(event.x, dtype=float)
        jump = HeadJump.of(event)
        if jump is not None and jump.headway is not None:  # placed by the run: its rows, then the replay's steps
            known = np.asarray(trace.x[: last + 1, 0], dtype=float)
            return np.concatenate([known, known[-1] + (rec[last + 1:] - rec[last])]), False
        head = float(trace.x[0, 0]) + (rec - float(rec[0]))
        return head[: max(end, len(head) - 1) + 1], False
    pred = np.asarray(trace.x[: end + 1, follower - 1], dtype=float)
    event_end = (len(event.x) - 1) if event is not None else math.inf
    if end >= event_end:
        return pred, False
    dt, d = cfg.sim.dt, cfg.idm.emergency_decel
    v = float(trace.v[end, follower - 1])
    v_ego = float(np.max(trace.v[: end + 1, follower]))
    n_ext = math.ceil(v / d / dt) + math.ceil(v_ego / cfg.av.a_bound / dt + 4 * cfg.av.lag_tau / dt) + 10
    ext = np.empty(n_ext)
    x = float(pred[-1])
    for k in range(n_ext):
        v = max(0.0, v - d * dt)
        x += dt * v
        ext[k] = x
    return np.concatenate([pred, ext]), True


def follower_avoidability(trace: Trace, follower: int, cfg: Config, start_step: int = 0,
                          end_step: int | None = None, event: Event | None = None) -> Avoidability:
    """Full braking of ``follower`` from its state at row ``start_step`` of ``trace`` against its predecessor.

    The predecessor's track is :func:`predecessor_track` (the head's exact replay for follower 1 when ``event``
    is given; otherwise the actual trajectory up to ``end_step``, extended by the hardest physical stop when the
    horizon ends before the event). The follower's performed acceleration at the start row is the lag state it
    brakes from.
    """
    s = int(start_step)
    pred, _ = predecessor_track(trace, follower, cfg, end_step, event)
    return full_brake_margin(pred[s:], float(trace.x[s, follower]), float(trace.v[s, follower]),
                             float(trace.a[s, follower]), cfg, start_step=s)


def last_avoidable_step(trace: Trace, follower: int, collision_step: int, cfg: Config, event: Event | None = None,
                        lookback: int = 200) -> int | None:
    """The last row from whose actual state full braking would have avoided the contact.

    The predecessor's track is :func:`predecessor_track` cut at ``collision_step`` (so for a later follower the
    predecessor is assumed to stop as hard as physically possible right after the collision step; for follower 1
    the head's replay is known to the end of the event). Scans back from ``collision_step - 1`` over at most
    ``lookback`` rows; ``None`` if full braking fails from every row scanned. Unavoidability is upward closed (the
    actual state at k+1 is reachable from k, and full braking from k dominates it), so every row after the returned
    one is unavoidable.
    """
    k_c = int(collision_step)
    pred, _ = predecessor_track(trace, follower, cfg, k_c, event)
    for s in range(k_c - 1, max(-1, k_c - 1 - lookback), -1):
        r = full_brake_margin(pred[s:], float(trace.x[s, follower]), float(trace.v[s, follower]),
                              float(trace.a[s, follower]), cfg, start_step=s)
        if r.avoidable:
            return s
    return None


def avoidability_rows(result: RunResult, event: Event, cfg: Config) -> list[dict[str, Any]]:
    """Per follower of a run: ``avoidable_full_brake`` and ``full_brake_min_gap`` of full braking from the onset.

    Follower 1 is checked exactly (strictly: from the steady state, :func:`first_follower_avoidability`) against
    the head's replay over the whole event; later followers from their actual state at the onset row against the
    predecessor's trajectory in the run's trace, extended by the hardest physical stop if the run ended early.
    """
    tr = result.trace
    n_f = tr.x.shape[1] - 1
    s = min(onset_step(event), tr.x.shape[0] - 1)
    rows = []
    for i in range(1, n_f + 1):
        r = first_follower_avoidability(event, n_f, cfg) if i == 1 else follower_avoidability(tr, i, cfg, s,
                                                                                               event=event)
        rows.append({"follower": i, "avoidable_full_brake": r.avoidable, "full_brake_min_gap": r.min_gap,
                     "full_brake_end_step": r.end_step})
    return rows


def stress_table(events: list[Event], cfg: Config, n_followers: int = 4) -> list[dict[str, Any]]:
    """One row per stress event: its parameters and the exact first-follower avoidability."""
    out = []
    for ev in events:
        r = first_follower_avoidability(ev, n_followers, cfg)
        out.append({"event_id": ev.event_id, "kind": ev.meta.get("kind", ""), "duration_s": round(ev.duration, 1),
                    "onset_s": round(onset_step(ev) * ev.dt, 1),
                    "v0": float(ev.v[0]), "v_min": float(np.min(ev.v)), "max_decel": float(-np.min(np.diff(ev.v))
                                                                                       / ev.dt),
                    "first_follower_avoidable": r.avoidable, "full_brake_min_gap_m": r.min_gap})
    return out
