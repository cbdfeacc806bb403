"""The sweep's plan: which runs there are, their record keys, and everything checked before anything runs.

A :class:`Task` is one independent unit of work, a run (``mode = "run"``) or a companion window of a collision
(``mode = "window"``). :func:`plan_sweep` validates the controllers, scenarios, events, seeds and their fit on the
SUMO road, instantiates every controller once (so a bad policy file fails here), and lists the tasks in a fixed
order (seed, event, scenario, controller); it writes nothing. :func:`companion_tasks` plans the second phase from
the first phase's records.
"""

from __future__ import annotations

import hashlib
import importlib
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import available, make_controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import ConfigError, DataError, UserError
from akhcfs_sumo.scenarios import parse_scenario
from akhcfs_sumo.sim.cosim import road_length
from akhcfs_sumo.sim.run import check_fits
from akhcfs_sumo.stress import is_stress
from akhcfs_sumo.sweep.case2 import case2_event
from akhcfs_sumo.sweep.keys import Input, content_hash, controller_inputs, legacy_hash, note_plugin, setup_hash


class SweepError(UserError):
    """A sweep cannot be run as asked (bad argument, unwritable folder, backend unavailable)."""


@dataclass(frozen=True)
class Task:
    """One unit of work: a run (``mode = "run"``) or a companion window of a collision (``mode = "window"``).

    Attributes:
        key: the record's file name stem (:func:`task_key` of the content hash, :mod:`akhcfs_sumo.sweep.keys`).
        mode: ``run`` or ``window``.
        controller: registered controller name.
        controller_options: keyword options of :func:`~akhcfs_sumo.controllers.make_controller`.
        cfg: the run's configuration.
        config_hash: hash of the configuration, the controller's description, its options (if any) and the
            digests of the files it reads (:func:`~akhcfs_sumo.sweep.keys.content_hash`).
        scenario: H/A string.
        event: the leader event.
        seed: the run's seed.
        max_steps: stop after this many steps (None: the whole event).
        keep_trace: store the head's and the last follower's speed traces (the Case-2 event).
        energy: read SUMO's fuel and CO2 every step (the energy metrics; without, they are NaN).
        stress: compute the full-braking avoidability of every follower (stress events).
        window: for ``mode = "window"``: ``{"start", "end", "vehicles", "of"}`` (rows, vehicle indices, source key).
        legacy_key: the key the versions before content keys gave the same task (their records may be adopted,
            :mod:`akhcfs_sumo.sweep.legacy`).
        inputs: the files the controller reads (their digests are in ``config_hash``).
    """

    key: str
    mode: str
    controller: str
    controller_options: tuple[tuple[str, Any], ...]
    cfg: Config
    config_hash: str
    scenario: str
    event: Event
    seed: int
    max_steps: int | None = None
    keep_trace: bool = False
    stress: bool = False
    window: dict[str, Any] | None = None
    energy: bool = True
    legacy_key: str | None = None
    inputs: tuple[Input, ...] = ()


@dataclass(frozen=True)
class Plan:
    """A validated sweep: its controllers with their configurations, and the task list of the first phase."""

    controllers: list[str]
    """controller names (lower case, in the order given)"""
    scenarios: list[str]
    """validated H/A strings"""
    events: list[Event]
    """leader events (recorded and stress)"""
    seeds: list[int]
    """run seeds"""
    cfgs: dict[str, Config]
    """per controller, its configuration"""
    config_hash: dict[str, str]
    """per controller, the hash of its configuration, description, options and the digests of the files it reads
    (:func:`~akhcfs_sumo.sweep.keys.content_hash`; part of every key)"""
    describe: dict[str, Any]
    """per controller, ``Controller.describe()``"""
    options: dict[str, dict[str, Any]]
    """per controller, keyword options of ``make_controller``"""
    max_steps: int | None
    """every run stops after this many steps (None: whole events)"""
    n_ngsim_events: int
    """recorded (non-stress) events"""
    case2: dict[str, Any] | None
    """the Case-2 choice of :func:`~akhcfs_sumo.sweep.case2.case2_event` (None without recorded events)"""
    trace_events: list[str]
    """events whose runs keep the head's and last follower's speed traces (sorted)"""
    tasks: list[Task]
    """the runs, in the order seed, event, scenario, controller"""
    energy: bool = True
    """runs read SUMO's fuel and CO2 (the energy metrics; part of the key when off)"""
    setup_hash: dict[str, str] | None = None
    """per controller, the hash of what the user chose: configuration without the policy path, options"""
    legacy_hash: dict[str, str] | None = None
    """per controller, the hash of the keys before content keys (configuration with the path, description)"""
    inputs: dict[str, tuple[Input, ...]] | None = None
    """per controller, the files it reads with their digests"""


def import_plugins(modules: Iterable[str]) -> None:
    """Import each module (e.g. one registering a controller); SweepError naming the module if it fails.

    The controller names each first import made available are noted (:func:`~akhcfs_sumo.sweep.keys.note_plugin`):
    the module's source is then one of those controllers' inputs, part of their runs' keys.
    """
    for m in modules:
        before = available()
        try:
            importlib.import_module(m)
        except Exception as exc:
            raise SweepError(f"plugin module {m!r} could not be imported ({type(exc).__name__}: {exc})") from None
        note_plugin(m, before)


def event_digest(event: Event) -> str:
    """Content hash of an event's trajectory (12 hex digits): a changed recording changes every key."""
    h = hashlib.sha256(event.event_id.encode())
    h.update(np.float64(event.dt).tobytes())
    for arr in (event.x, event.v):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()[:12]


def run_key(controller: str, scenario: str, event_id: str, seed: int, cfg_hash: str) -> str:
    """File-name-safe key of one run: readable names (no path separators) and a hash of all the parts."""
    raw = f"{controller}|{scenario}|{event_id}|{seed}|{cfg_hash}"
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in f"{controller}_{scenario}_{event_id}")
    return f"{safe[:80]}_{seed}_{hashlib.sha256(raw.encode()).hexdigest()[:10]}"


def task_key(controller: str, scenario: str, event: Event, seed: int, chash: str, max_steps: int | None = None,
             window: dict[str, Any] | None = None, energy: bool = True) -> str:
    """The record key of a task (see :func:`run_key`), folding in the event's content hash and the options.

    A run without energy (``energy`` False: no fuel and CO2 read) has its own key; with energy the key is that of
    the versions before the option existed.
    """
    tag = f"{chash}.{event_digest(event)}"
    if max_steps is not None:
        tag += f".m{int(max_steps)}"
    if not energy:
        tag += ".noenergy"
    if window is not None:
        tag += f".w{window['start']}-{window['end']}-{'_'.join(str(v) for v in window['vehicles'])}"
    return run_key(controller, scenario, event.event_id, seed, tag)


def select_events(cat: Catalogue, split: str, limit: int | None, ids: Sequence[str] | None) -> list[Event]:
    """The events to run: a split, optionally only the first ``limit`` or the given ids."""
    sub = cat.subset(split) if split != "all" else cat
    if ids:
        evs = [cat[i] for i in ids]
    else:
        evs = list(sub)
    if limit is not None:
        if limit < 1:
            raise UserError(f"--events must be >= 1, got {limit}")
        evs = evs[:limit]
    if not evs:
        raise UserError(f"no events selected (split {split!r} of {len(cat)} events)")
    return evs


def validate_fit(events: Sequence[Event], scenarios: Sequence[str], cfg: Config, road: float) -> None:
    """Check every event fits the road for every scenario length before running anything."""
    n_max = max(len(s) for s in scenarios)
    for ev in events:
        check_fits(ev, n_max, cfg, road)


def default_cfg_for(controller: str) -> Config:
    """experiments/default.yaml + controllers/<controller>.yaml (the configuration ``akhcfs experiment`` uses)."""
    return build_config(controller, None, [])


def plan_sweep(controllers: Sequence[str], scenarios: Sequence[str], events: Sequence[Event], seeds: Sequence[int],
               *, cfg_for: Callable[[str], Config] | None = None,
               controller_options: dict[str, dict[str, Any]] | None = None, plugins: Sequence[str] = (),
               max_steps: int | None = None, trace_events: Sequence[str] | None = None, energy: bool = True) -> Plan:
    """Validate a sweep and list its runs; raises a :class:`~akhcfs_sumo.errors.UserError` and writes nothing.

    Args:
        controllers: registered controller names (validated by instantiating each once here).
        scenarios: H/A strings (validated).
        events: leader events (validated, and checked to fit the SUMO road for the longest scenario).
        seeds: run seeds.
        cfg_for: the configuration of a controller (default :func:`default_cfg_for`).
        controller_options: per controller, keyword options of ``make_controller``.
        plugins: modules imported first (e.g. registering extra controllers).
        max_steps: stop every run after this many steps (part of the key).
        trace_events: events whose runs keep speed traces (default: the Case-2 event of the recorded events).
        energy: runs read SUMO's fuel and CO2 every step (off: the energy metrics are NaN, everything else is the
            same, bit for bit; part of the key).

    Returns:
        the :class:`Plan`.
    """
    if max_steps is not None and max_steps < 1:
        raise SweepError(f"max_steps must be >= 1, got {max_steps}")
    if not controllers:
        raise SweepError("no controller given")
    if not seeds:
        raise SweepError("no seed given")
    if not events:
        raise SweepError("no events given")
    import_plugins(plugins)
    ctl_names = list(dict.fromkeys(c.strip().lower() for c in controllers))
    for c in ctl_names:
        if c not in available():
            raise ConfigError(f"unknown controller {c!r}; available: {', '.join(available())}")
    scs = list(dict.fromkeys(parse_scenario(s) for s in scenarios))
    if not scs:
        raise SweepError("no scenario given")
    seed_list = [int(s) for s in dict.fromkeys(seeds)]
    ids = [e.event_id for e in events]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise DataError(f"event id {dup!r} appears twice in the sweep")
    for ev in events:
        ev.validate()
    cfg_for = cfg_for or default_cfg_for
    options = {c: dict((controller_options or {}).get(c, {})) for c in ctl_names}
    cfgs: dict[str, Config] = {}
    chash: dict[str, str] = {}
    setup: dict[str, str] = {}
    legacy: dict[str, str] = {}
    inputs: dict[str, tuple[Input, ...]] = {}
    describe: dict[str, Any] = {}
    road = road_length()
    for c in ctl_names:
        cfg = cfg_for(c)
        ctl = make_controller(c, cfg, **options[c])
        describe[c] = ctl.describe()
        cfgs[c] = cfg
        inputs[c] = tuple(controller_inputs(ctl, c, plugins))
        chash[c] = content_hash(cfg, describe[c], options[c], inputs[c])
        setup[c] = setup_hash(cfg, options[c])
        legacy[c] = legacy_hash(cfg, describe[c], options[c])
        bad_dt = [e.event_id for e in events if abs(e.dt - cfg.sim.dt) > 1e-12]
        if bad_dt:
            raise DataError(f"event {bad_dt[0]} is sampled at {events[ids.index(bad_dt[0])].dt} s but sim.dt is "
                            f"{cfg.sim.dt} s for controller {c}")
        validate_fit(events, scs, cfg, road)
    ngsim = [e for e in events if not is_stress(e.event_id)]
    case2 = case2_event(ngsim) if ngsim else None
    keep = set(trace_events) if trace_events is not None else ({case2["event_id"]} if case2 else set())
    tasks: list[Task] = []
    for seed in seed_list:
        for ev in events:
            for sc in scs:
                for c in ctl_names:
                    key = task_key(c, sc, ev, seed, chash[c], max_steps, energy=energy)
                    old = task_key(c, sc, ev, seed, legacy[c], max_steps, energy=energy)
                    tasks.append(Task(key, "run", c, tuple(sorted(options[c].items())), cfgs[c], chash[c], sc, ev,
                                      seed, max_steps, ev.event_id in keep, is_stress(ev.event_id),
                                      energy=energy, legacy_key=old, inputs=inputs[c]))
    keys = [t.key for t in tasks]
    if len(set(keys)) != len(keys):
        raise SweepError("two tasks have the same key (controller names differing only in case?)")
    return Plan(ctl_names, scs, list(events), seed_list, cfgs, chash, describe, options, max_steps, len(ngsim), case2,
                sorted(keep), tasks, energy, setup, legacy, inputs)


def companion_tasks(plan: Plan, read_run: Callable[[Task], dict[str, Any] | None],
                    max_cases: int) -> list[Task]:
    """For each collision (non-stress, up to ``max_cases`` per controller), the other controllers' same window.

    ``read_run(task)`` gives a finished run's record (None if it has none).
    """
    per_ctl: Counter[str] = Counter()
    out: list[Task] = []
    seen: set[str] = set()
    for t in sorted(plan.tasks, key=lambda t: (t.controller, t.scenario, t.event.event_id, t.seed)):
        if is_stress(t.event.event_id):
            continue
        rec = read_run(t)
        if rec is None or not rec["run"].get("collision") or not rec.get("collision_window"):
            continue
        if per_ctl[t.controller] >= max_cases:
            continue
        per_ctl[t.controller] += 1
        w = rec["collision_window"]
        spec = {"start": w["requested"][0], "end": w["collision_step"],
                "vehicles": [v["index"] for v in w["vehicles"]], "of": t.key}
        for c in plan.controllers:
            if c == t.controller:
                continue
            where = {k: spec[k] for k in ("start", "end", "vehicles")}
            key = task_key(c, t.scenario, t.event, t.seed, plan.config_hash[c], t.max_steps, where,
                           energy=plan.energy)
            if key in seen:
                continue
            seen.add(key)
            old = (task_key(c, t.scenario, t.event, t.seed, plan.legacy_hash[c], t.max_steps, where,
                            energy=plan.energy) if plan.legacy_hash else None)
            out.append(Task(key, "window", c, tuple(sorted(plan.options[c].items())), plan.cfgs[c],
                            plan.config_hash[c], t.scenario, t.event, t.seed, t.max_steps, window=spec,
                            energy=plan.energy, legacy_key=old, inputs=(plan.inputs or {}).get(c, ())))
    return out
