"""Per-step physical plausibility of every event, whatever its format, and splitting events at implausible steps.

:func:`screen` checks every event that ``--data PATH`` loads (and the shipped catalogue) against the event-level
and per-step bounds of this module's constants (:data:`MAX_SPEED_MS`, :data:`MAX_ACCEL_MS2`, ...), refusing it in
one line or, with ``on_implausible="split"``, cutting it into pieces counted in a :class:`SplitReport`. The checks,
how the bounds were measured and the splitting rule: docs/data_format.md, section "The screen of
`akhcfs_sumo.data.validate`".
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import DataError

MIN_DURATION_S = 20.0
"""The paper drops car-following events shorter than 20 s (every format; the NGSIM extraction's
:data:`akhcfs_sumo.data.extract.DEFAULT_MIN_DURATION_S` is this value); measured as ``(n_samples - 1) * dt``."""

MIN_DT_S, MAX_DT_S = 0.01, 1.0
"""Accepted sampling step [s]; every source has NGSIM's 0.1 s. A step of 100 means ``t`` in milliseconds."""

MAX_SPEED_MS = 45.0
"""Largest plausible speed and position change per step [m/s] (162 km/h; overridable: :class:`Bounds`).

Measured maxima: shipped catalogue 21.1 m/s (v) / 21.1 m/s (dx/dt); raw I-80 sources 25.7 / 25.6 (Coifman-Li);
raw US-101 slice 29.0 / 27.9 (a raw NGSIM glitch of vehicle 59, 0.8 -> 29 m/s in 0.6 s): margin 1.55x. A splice
of two trajectories (60-95 m in one 0.1 s step) gives 600-950 m/s; the same events in feet, up to 69 "m/s"."""

MAX_SPEED_MISMATCH_MS = 3.0
"""Largest ``|dx/dt - (v_k + v_{k+1}) / 2|`` at any step [m/s]: position and speed must tell the same story.

Measured maxima: shipped catalogue 0.91 m/s (TeRyZh; EMD 0.10, Zhu 0); raw I-80 sources 2.47 (a 4.8 s Coifman-Li
run; 0.51 for its events >= 20 s); raw US-101 slice 1.67 (99.99th percentile of all steps 1.22): margin 1.2x over
the worst raw value, 1.8x over US-101. A one-sample speed spike of 2 x 3 m/s, km/h speeds (mismatch 2.6 v),
t in milliseconds (mismatch ~v) exceed it."""

MAX_ACCEL_MS2 = 10.0
"""Largest ``|a|`` [m/s^2] of the given acceleration (about 1 g, beyond tyre grip).

Measured maxima: shipped catalogue 4.52 (Zhu); raw I-80 sources 5.53 (Zhu); raw US-101 slice 3.41 (NGSIM's
``v_Acc`` is clipped at +-11.2 ft/s^2): margin 1.8x. Raw NGSIM in feet passed as metres reaches 11.2."""

MAX_DVDT_MS2 = 100.0
"""Largest ``|dv/dt|`` per step [m/s^2].

Loose on purpose: the raw US-101 slice, which must load, has a speed glitch of 74.1 m/s^2 (vehicle 59; its
``Local_Y`` moves with it, so only the speed change is extreme; the next largest event maximum there is 17.5);
shipped catalogue 5.7, raw I-80 sources 6.1: margin 1.35x over US-101. One-sample speed spikes are caught sooner
by :data:`MAX_SPEED_MISMATCH_MS`."""

MAX_JERK_MS3 = 100.0
"""Largest ``|da/dt|`` per step of the given acceleration [m/s^3].

Measured maxima: shipped catalogue 68.2 (EMD, whose leader acceleration is raw NGSIM ``v_Acc`` jumping between
+-3.41 m/s^2 in one frame), raw I-80 sources 68.2, raw US-101 slice 68.3 (= 2 x 3.414 / 0.1, the most the clipped
``v_Acc`` allows): margin 1.46x. Raw NGSIM in feet passed as metres reaches 224."""

MAX_SPECIFIC_POWER_W_PER_KG = 160.0
"""Largest ``a * v`` [W/kg = m^2/s^3]: traction power per unit mass (drag and rolling resistance aside).

Measured maxima: shipped catalogue 64.1; raw I-80 sources 66.5; raw US-101 slice 94.1 (clipped ``v_Acc`` noise at
27.6 m/s): margin 1.7x; 3.414 m/s^2 (the clip) at any speed below 45 m/s stays below it. The main feet-as-metres
check: both ``a`` and ``v`` grow 3.28x, ``a * v`` 10.8x (real events up to 64, in feet up to 690)."""

MAX_SPLIT_FRACTION = 0.05
"""With ``on_implausible="split"``, an event with more than this share of implausible steps (and more than
:data:`MAX_SPLIT_STEPS`) is still refused.

Splices and spikes make 1-2 implausible steps of hundreds; km/h speeds or ``t`` in milliseconds make nearly every
step implausible."""

MAX_SPLIT_STEPS = 5
"""Up to this many implausible steps an event is split whatever its length (a short raw run with one glitch)."""

MIN_REFERENCE_GAP_M = -5.0
"""Smallest recorded ``follower_gap0`` [m] a catalogue may hold (a vehicle length, R3, of overlap).

The recorded follower state is a reference value only: every platoon starts at the leader's first speed with a
gap of ``max(0.6 s x v0, 2 m)`` (the paper's initial condition). Reconstructions can overlap the two vehicles
slightly: the shipped catalogue has one event at -2.31 m (EMD ``emd:232-216:0``)."""

ON_IMPLAUSIBLE = ("refuse", "split")
"""What :func:`screen` does with an implausible step: refuse the event (DataError) or split it there."""

PIECE_SEPARATOR = "#p"
"""Ids of the pieces of a split event: ``<event id>#p<k>``."""


@dataclass(frozen=True)
class Bounds:
    """The per-step bounds of :func:`check_steps` (defaults: the module constants; override any of them)."""

    max_speed: float = MAX_SPEED_MS
    max_speed_mismatch: float = MAX_SPEED_MISMATCH_MS
    max_accel: float = MAX_ACCEL_MS2
    max_dvdt: float = MAX_DVDT_MS2
    max_jerk: float = MAX_JERK_MS3
    max_specific_power: float = MAX_SPECIFIC_POWER_W_PER_KG
    max_split_fraction: float = MAX_SPLIT_FRACTION

    def __post_init__(self) -> None:
        """Every bound a positive finite number (the split fraction in (0, 1])."""
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise DataError(f"plausibility bound {f.name} must be a positive number, got {value!r}")
        if self.max_split_fraction > 1:
            raise DataError(f"max_split_fraction must be at most 1, got {self.max_split_fraction}")


@dataclass(frozen=True)
class Finding:
    """The first implausible value of an event: at ``sample`` (for a step quantity: the step ending there)."""

    sample: int
    step: bool
    quantity: str
    value: float
    bound: float
    unit: str
    hint: str


@dataclass(frozen=True)
class StepCheck:
    """Where an event is implausible: bad samples (cut out), bad steps (cut), the first finding, the count."""

    bad_sample: np.ndarray
    bad_step: np.ndarray
    first: Finding | None
    n_bad_steps: int


@dataclass
class SplitReport:
    """What :func:`screen` split: events split, implausible steps, pieces kept and dropped (too short)."""

    events_split: int = 0
    bad_steps: int = 0
    pieces_kept: int = 0
    pieces_dropped: int = 0
    min_duration: float = MIN_DURATION_S
    pieces: dict[str, list[str]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (recorded in the catalogue's manifest as ``implausible_split``)."""
        return {"events_split": self.events_split, "implausible_steps": self.bad_steps,
                "pieces_kept": self.pieces_kept, "pieces_dropped_short": self.pieces_dropped,
                "min_duration_s": self.min_duration, "pieces": {k: list(v) for k, v in self.pieces.items()}}

    def summary(self) -> str:
        """One line: ``split 2 event(s) at 3 implausible step(s): 3 piece(s) kept, 1 shorter than 20 s dropped``."""
        return (f"split {self.events_split} event(s) at {self.bad_steps} implausible step(s): {self.pieces_kept} "
                f"piece(s) kept, {self.pieces_dropped} shorter than {self.min_duration:g} s dropped")


def check_policy(on_implausible: str) -> str:
    """``on_implausible`` if it is one of :data:`ON_IMPLAUSIBLE`, else a DataError."""
    if on_implausible not in ON_IMPLAUSIBLE:
        raise DataError(f"on_implausible must be one of {', '.join(ON_IMPLAUSIBLE)}, got {on_implausible!r}")
    return on_implausible


def check_min_duration(min_duration: float) -> float:
    """``min_duration`` as a float if it is a non-negative number of seconds, else a DataError."""
    if not (isinstance(min_duration, (int, float)) and math.isfinite(min_duration) and min_duration >= 0):
        raise DataError(f"min_duration must be a non-negative number of seconds, got {min_duration}")
    return float(min_duration)


def dt_problem(dt: float) -> str | None:
    """Why a sampling step ``dt`` [s] is not accepted (``None`` if it is)."""
    if not (math.isfinite(dt) and MIN_DT_S <= dt <= MAX_DT_S):
        hint = " (t in milliseconds?)" if dt > 20 else ""
        return (f"the time step is {dt:g} s, outside {MIN_DT_S:g}-{MAX_DT_S:g} s (NGSIM: 0.1 s): t must be in "
                f"seconds{hint}")
    return None


def check_steps(x: np.ndarray, v: np.ndarray, a: np.ndarray, dt: float, bounds: Bounds | None = None) -> StepCheck:
    """Every bound of :class:`Bounds` at every sample and step of one trajectory (``x``, ``v``, ``a`` at ``dt``)."""
    b = bounds or Bounds()
    n = x.shape[0]
    with np.errstate(all="ignore"):
        dxdt = np.diff(x) / dt
        mismatch = dxdt - 0.5 * (v[1:] + v[:-1])
        dvdt = np.diff(v) / dt
        jerk = np.diff(a) / dt
        power = a * v
    # (step?, quantity, values, |.| exceeds, bound, unit, hint), in the order the first finding is named
    checks: list[tuple[bool, str, np.ndarray, np.ndarray, float, str, str]] = [
        (True, "dx/dt", dxdt, np.abs(dxdt), b.max_speed, "m/s",
         "position jump of {jump:.1f} m in one step: two trajectories spliced?"),
        (True, "dx/dt - v", mismatch, np.abs(mismatch), b.max_speed_mismatch, "m/s",
         "position change and speed disagree: a glitch, or x and v in different units"),
        (False, "speed v", v, np.abs(v), b.max_speed, "m/s", "feet or km/h passed as m/s?"),
        (True, "dv/dt", dvdt, np.abs(dvdt), b.max_dvdt, "m/s^2", "a speed jump"),
        (False, "acceleration a", a, np.abs(a), b.max_accel, "m/s^2", "beyond tyre grip; feet passed as metres?"),
        (False, "a*v", power, power, b.max_specific_power, "W/kg",
         "traction power per kg beyond any car's; feet passed as metres?"),
        (True, "jerk da/dt", jerk, np.abs(jerk), b.max_jerk, "m/s^3", "an acceleration jump"),
    ]
    bad_sample = np.zeros(n, dtype=bool)
    bad_step = np.zeros(max(n - 1, 0), dtype=bool)
    first: Finding | None = None
    first_at = n + 1
    for step, name, values, mag, bound, unit, hint in checks:
        bad = ~(mag <= bound)  # NaN counts as bad
        if not bad.any():
            continue
        (bad_step if step else bad_sample)[:] |= bad
        i = int(np.argmax(bad))
        at = i + 1 if step else i
        if at < first_at:
            first_at = at
            if name == "dx/dt" and abs(mismatch[i]) <= b.max_speed_mismatch:  # v says the same: not a jump
                hint = "speed beyond the plausible maximum: feet or km/h passed as m/s?"
            first = Finding(at, step, name, float(values[i]), bound, unit, hint.format(jump=float(values[i]) * dt))
    cut = bad_step.copy()
    cut |= bad_sample[:-1] | bad_sample[1:]
    return StepCheck(bad_sample, bad_step, first, int(np.count_nonzero(cut)))


def spans(check: StepCheck) -> list[tuple[int, int]]:
    """The pieces ``[start, end)`` of at least 2 samples left when the bad samples and steps of ``check`` are cut."""
    keep = ~check.bad_sample
    if not keep.shape[0]:
        return []
    ok = ~check.bad_step & keep[:-1] & keep[1:]
    starts = keep & np.concatenate([[True], ~ok])
    ends = keep & np.concatenate([~ok, [True]])
    return [(int(s), int(e) + 1) for s, e in zip(np.flatnonzero(starts), np.flatnonzero(ends), strict=True)
            if e > s]


def piece(ev: Event, k: int, start: int, end: int) -> Event:
    """Samples ``start:end`` of ``ev`` as the event ``<id>#p<k>``, ``x`` restarting at 0, provenance in meta."""
    meta = dict(ev.meta)
    meta.update({"split_from": ev.event_id, "piece": k, "first_sample": start + int(meta.get("first_sample", 0))})
    if isinstance(meta.get("t_start_s"), (int, float)):
        meta["t_start_s"] = round(float(meta["t_start_s"]) + start * ev.dt, 6)
    if isinstance(meta.get("start_frame"), int):
        meta["start_frame"] = int(ev.meta["start_frame"]) + start
        meta["end_frame"] = int(ev.meta["start_frame"]) + end - 1
    if isinstance(meta.get("global_time_ms"), int):
        meta["global_time_ms"] = int(ev.meta["global_time_ms"]) + round(start * ev.dt * 1000)
    gap = ev.follower_gap[start:end].copy() if ev.follower_gap is not None else None
    return dataclasses.replace(
        ev, event_id=f"{ev.event_id}{PIECE_SEPARATOR}{k}", x=ev.x[start:end] - ev.x[start],
        v=ev.v[start:end].copy(), a=ev.a[start:end].copy(),
        follower_v0=ev.follower_v0 if start == 0 else math.nan,
        follower_gap0=ev.follower_gap0 if start == 0 else (float(gap[0]) if gap is not None else math.nan),
        meta=meta, follower_gap=gap)


def sample_locator(ev: Event, i: int) -> str:
    """Where sample ``i`` of a catalogue event is: ``sample 152 (t = 15.2 s)``."""
    return f"sample {i} (t = {i * ev.dt:.1f} s)"


def ngsim_locator(ev: Event, i: int) -> str:
    """Where sample ``i`` of an event extracted from an NGSIM file is: ``vehicle 59 frame 236`` (the leader)."""
    leader, frame = ev.meta.get("leader_id"), ev.meta.get("start_frame")
    if isinstance(leader, int) and isinstance(frame, int):
        return f"vehicle {leader} frame {frame + i}"
    return sample_locator(ev, i)


def too_many(check: StepCheck, n_steps: int, fraction: float) -> bool:
    """Whether ``check`` has too many implausible steps to be split (a unit or format problem, not glitches)."""
    return check.n_bad_steps > max(fraction * n_steps, MAX_SPLIT_STEPS)


def describe(prefix: str, ev: Event, check: StepCheck, locate: Callable[[Event, int], str]) -> str:
    """The one-line message of an implausible event (its first finding, the count, the way out)."""
    f = check.first
    assert f is not None
    where = locate(ev, f.sample) + (" (step from the previous sample)" if f.step else "")
    n_steps = max(ev.n_samples - 1, 1)
    if too_many(check, n_steps, MAX_SPLIT_FRACTION):  # the hint only: the default fraction
        vm = 0.5 * (ev.v[1:] + ev.v[:-1])
        use = vm > 1.0
        ratio = f", median dx/dt = {np.median(np.diff(ev.x)[use] / ev.dt / vm[use]):.2f} x v" if use.any() else ""
        tail = f"; so many that the units are likely wrong (feet? km/h? t in ms?{ratio}): not split"
    elif f.step:
        tail = "; --split-implausible (on_implausible='split') cuts the event there"
    else:
        tail = "; if units are right and these are glitches, --split-implausible (on_implausible='split') cuts them"
    return (f"{prefix}: event {ev.event_id}: {where}: {f.quantity} = {f.value:.4g} {f.unit}, beyond the bound of "
            f"{f.bound:g} {f.unit} ({f.hint}); {check.n_bad_steps} implausible step(s) of {n_steps}{tail}")


def check_follower_reference(ev: Event, prefix: str, max_speed: float = MAX_SPEED_MS) -> None:
    """DataError unless the recorded ``follower_v0`` / ``follower_gap0`` are NaN or plausible (reference only)."""
    v0, gap0 = ev.follower_v0, ev.follower_gap0
    if not math.isnan(v0) and not (math.isfinite(v0) and 0 <= v0 <= max_speed):
        raise DataError(f"{prefix}: event {ev.event_id}: follower_v0 = {v0:g} m/s is not a speed in 0-{max_speed:g} "
                        "m/s (a recorded reference value; empty or nan where unknown)")
    if not math.isnan(gap0) and not (math.isfinite(gap0) and gap0 >= MIN_REFERENCE_GAP_M):
        raise DataError(f"{prefix}: event {ev.event_id}: follower_gap0 = {gap0:g} m is not a bumper-to-bumper gap "
                        f">= {MIN_REFERENCE_GAP_M:g} m (a recorded reference value; empty or nan where unknown)")


def screen(events: Sequence[Event], *, prefix: str, locate: Callable[[Event, int], str] = sample_locator,
           on_implausible: str = "refuse", min_duration: float = MIN_DURATION_S,
           bounds: Bounds | None = None) -> tuple[list[Event], SplitReport]:
    """Check every event (module docstring); the events (split where asked and needed) and what was split.

    Args:
        events: the events of one file or catalogue.
        prefix: how messages name the file (``data.csv``, ``catalogue data/mine``).
        locate: ``locate(event, i)`` says where sample ``i`` of ``event`` is in the file (row, frame, sample).
        on_implausible: ``"refuse"`` (DataError at the first implausible event) or ``"split"``.
        min_duration: shortest event [s]; shorter events are refused, shorter pieces dropped.
        bounds: the per-step bounds (default :class:`Bounds`).

    Raises:
        DataError: one line naming the file, the event, where, the quantity, its value and its bound.
    """
    check_policy(on_implausible)
    min_duration = check_min_duration(min_duration)
    b = bounds or Bounds()
    report = SplitReport(min_duration=min_duration)
    out: list[Event] = []
    for ev in events:
        where = f"{prefix}: event {ev.event_id} (from {locate(ev, 0)})"
        if problem := dt_problem(ev.dt):
            raise DataError(f"{where}: {problem}")
        if ev.duration < min_duration - 1e-9:
            raise DataError(f"{where}: lasts {ev.duration:.3g} s ({ev.n_samples} samples), shorter than the minimum "
                            f"of {min_duration:g} s (the paper drops events under 20 s; min_duration= of "
                            "load_events changes it)")
        check = check_steps(ev.x, ev.v, ev.a, ev.dt, b)
        if check.first is None:
            out.append(ev)
            continue
        if on_implausible == "refuse" or too_many(check, max(ev.n_samples - 1, 1), b.max_split_fraction):
            raise DataError(describe(prefix, ev, check, locate))
        kept = []
        for k, (s, e) in enumerate(spans(check)):
            if (e - s - 1) * ev.dt >= min_duration - 1e-9:
                kept.append(piece(ev, k, s, e))
            else:
                report.pieces_dropped += 1
        report.events_split += 1
        report.bad_steps += check.n_bad_steps
        report.pieces_kept += len(kept)
        report.pieces[ev.event_id] = [p.event_id for p in kept]
        out.extend(kept)
    return out, report


def validate_events(events: Sequence[Event], *, where: str, locate: Callable[[Event, int], str] = ngsim_locator,
                    on_implausible: str = "split", min_duration: float = MIN_DURATION_S,
                    bounds: Bounds | None = None) -> list[Event]:
    """:func:`screen` for a catalogue builder: the events it keeps, messages prefixed with ``where``.

    A builder keeps what is usable, so this splits at implausible steps by default (:func:`screen` gives the
    counts); ``locate`` defaults to :func:`ngsim_locator` (vehicle and frame where the meta has them, else sample
    and t).
    """
    return screen(events, prefix=where, locate=locate, on_implausible=on_implausible, min_duration=min_duration,
                  bounds=bounds)[0]
