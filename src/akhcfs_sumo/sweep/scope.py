"""The scope of a results folder: which runs it holds, so that runs of different scopes never mix.

A scope is what a user asked for (controllers, scenarios, data, split, events, seeds, configurations, options, step
limit, energy); each run writes it to ``<out>/scope.json`` and the next run compares (:func:`differences`,
:func:`covers`); :func:`scoped_name` gives the default folder name that says the scope. What a scope compares and
the name's suffixes: docs/sweep.md, section "Scopes and the default folder names (`akhcfs_sumo.sweep.scope`)".
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import repo_relative
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.stress import is_stress
from akhcfs_sumo.sweep.keys import recorded_inputs
from akhcfs_sumo.sweep.tasks import Plan, default_cfg_for, event_digest

SCOPE_FILE = "scope.json"
"""The file of a results folder that records its scope."""

SCHEMA = 2
"""Version of the content of :data:`SCOPE_FILE` (2: content keys; a folder's schema 1 is read too)."""

DEFAULT_DATA = "data/catalogue"
"""How the shipped catalogue is named in a scope (as in every result's provenance)."""

DEFAULT_SPLIT = "test"
"""The split a default name stands for."""


class ScopeError(UserError):
    """A run of another scope into a folder that holds runs (refused: ``--force`` or a new ``--name``)."""


def _plain(obj: Any) -> Any:
    """``obj`` as JSON gives it back (tuples become lists, keys strings): what a scope read from a file holds."""
    return json.loads(json.dumps(obj, sort_keys=True, default=str))


def short_hash(obj: Any, n: int = 6) -> str:
    """The first ``n`` hex digits of the sha256 of ``obj`` as sorted JSON."""
    return hashlib.sha256(json.dumps(_plain(obj), sort_keys=True).encode()).hexdigest()[:n]


def _count(n: int, word: str) -> str:
    """``1 event``, ``2 events``."""
    return f"{n} {word}{'s' * (n != 1)}"


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested dict as ``{"section.key": value}``."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_changes(cfg: Config, default: Config) -> dict[str, Any]:
    """The configuration keys of ``cfg`` whose value differs from ``default`` (``{"reward.x_max": 80.0}``)."""
    new, old = _flat(_plain(cfg.to_dict())), _flat(_plain(default.to_dict()))
    return {k: v for k, v in sorted(new.items()) if k not in old or old[k] != v}


def assignments(d: dict[str, Any], limit: int = 160) -> str:
    """``key=value, ...`` (cut at about ``limit`` characters)."""
    text = ", ".join(f"{k}={json.dumps(v) if isinstance(v, (list, dict)) else v}" for k, v in d.items())
    return text if len(text) <= limit else text[:limit].rsplit(",", 1)[0] + ", ..."


def scenario_label(scenarios: Sequence[str]) -> str:
    """The scenarios in a folder name.

    ``all`` (15 four-follower), ``all3`` (7 three-follower), ``HAAA-AHAA`` (up to 3), else ``<n>sc-<hash>``.
    """
    scs = list(scenarios)
    if scs == mixed_scenarios(4):
        return "all"
    if scs == mixed_scenarios(3):
        return "all3"
    if len(scs) < 4:
        return "-".join(scs)
    return f"{len(scs)}sc-{short_hash(scs)}"


def scenario_text(scenarios: Sequence[str]) -> str:
    """The scenarios in a sentence: ``all 15 four-follower scenarios``, ``HAAA,AHAA``, ``6 scenarios (HAAA,...)``."""
    scs = list(scenarios)
    if scs == mixed_scenarios(4):
        return "all 15 four-follower scenarios"
    if scs == mixed_scenarios(3):
        return "all 7 three-follower scenarios"
    if len(scs) <= 4:
        return ",".join(scs)
    return f"{len(scs)} scenarios ({','.join(scs[:3])},...)"


@dataclass(frozen=True)
class Scope:
    """What a results folder holds: everything that selects its runs, in JSON-friendly form.

    Fields that a folder written before ``scope.json`` does not record are None there (a *legacy* scope) and are
    not compared.
    """

    command: str
    """``experiment`` or ``evaluate``"""
    controllers: list[str]
    """controller names, in the order given"""
    scenarios: list[str]
    """H/A strings"""
    data: str
    """the data as named by the user (``data/catalogue`` for the shipped catalogue; empty for stress events only)"""
    data_version: str | None
    """content hash of the data (events and split)"""
    split: str | None
    """the split the events are from (``all`` for data without a split)"""
    seeds: list[int]
    """run seeds"""
    config_hash: dict[str, str]
    """per controller, the hash in every record key (:func:`~akhcfs_sumo.sweep.keys.content_hash`; schema 1: the
    old key form's)"""
    n_events: int
    """events (recorded and stress)"""
    n_stress: int = 0
    """stress events among them"""
    has_split: bool = True
    """whether the data has a train/test split"""
    split_events: int | None = None
    """how many (recorded) events the split has, so a subset can be told from the whole"""
    selection: str = ""
    """how the events were chosen, as typed (``--events 3``, ``--event-id X``); empty: the whole split"""
    event_ids: list[str] | None = None
    """the events, in order"""
    events_digest: str | None = None
    """hash of the events' content hashes"""
    config_changes: dict[str, dict[str, Any]] | None = None
    """per controller, the configuration keys that differ from its default configuration"""
    controller_options: dict[str, dict[str, Any]] | None = None
    """per controller, the keyword options of ``make_controller``"""
    max_steps: int | None = None
    """every run stops after this many steps (None: whole events)"""
    energy: bool = True
    """runs read SUMO's fuel and CO2 (``--no-energy``: False)"""
    setup_hash: dict[str, str] | None = None
    """per controller, the hash of what the user chose (:func:`~akhcfs_sumo.sweep.keys.setup_hash`: configuration
    without the policy path, options); None in a folder of schema 1"""
    inputs: dict[str, dict[str, str]] | None = None
    """per controller, the files it reads (inside the repository relative to its root) and their digests"""
    legacy: str | None = field(default=None, compare=False)
    """for a folder written before ``scope.json``: the file the scope was read from"""
    legacy_hash: dict[str, str] | None = field(default=None, compare=False)
    """of a plan's scope (not written): per controller, the hash of the old key form, compared with a folder's
    ``config_hash`` of schema 1"""

    def to_dict(self) -> dict[str, Any]:
        """The content of :data:`SCOPE_FILE`."""
        d = {"schema": SCHEMA, **asdict(self)}
        d.pop("legacy")
        d.pop("legacy_hash")
        if d["energy"]:  # recorded only when off: a folder's scope.json is that of the versions before the option
            d.pop("energy")
        return dict(_plain(d))

    @classmethod
    def from_dict(cls, d: dict[str, Any], legacy: str | None = None) -> Scope:
        """A scope from :meth:`to_dict`'s output (unknown keys are ignored, missing optional ones default)."""
        names = {f.name for f in fields(cls)} - {"legacy", "legacy_hash"}
        return cls(**{k: v for k, v in d.items() if k in names}, legacy=legacy)

    @property
    def n_recorded(self) -> int:
        """Recorded (non-stress) events."""
        return self.n_events - self.n_stress

    @property
    def whole_split(self) -> bool:
        """Whether the recorded events are the whole split (or no recorded event runs at all)."""
        return self.n_recorded == 0 or self.split_events is None or self.n_recorded == self.split_events

    def events_text(self) -> str:
        """The events in a sentence: ``all 143 events of split test``, ``3 of the 143 ... (--events 3)``."""
        parts = []
        n = self.n_recorded
        if n:
            of = f" of split {self.split}" if self.has_split and self.split else ""
            if self.split_events is not None and n == self.split_events:
                parts.append((f"all {n} events" if n != 1 else "the 1 event") + of)
            elif self.split_events is not None:
                parts.append(f"{n} of the {self.split_events} events{of}"
                             + (f" ({self.selection})" if self.selection else ""))
            else:
                parts.append(f"{_count(n, 'event')}{of}")
        if self.n_stress:
            parts.append(_count(self.n_stress, "stress event"))
        return " + ".join(parts) or "no events"

    def events_count_text(self) -> str:
        """The events in a few words (the other side of a difference): ``all 143``, ``2 (--events 2)``."""
        n = self.n_recorded
        text = (f"all {n}" if self.split_events is not None and n == self.split_events else
                f"{n} ({self.selection})" if self.selection else str(n)) if n else ""
        if self.n_stress:
            text += f"{' + ' if text else ''}{self.n_stress} stress"
        return text or "none"

    def data_text(self) -> str:
        """The data in a sentence: ``data/catalogue (3edec4061a19)``."""
        if not self.data:
            return "no recorded data"
        return f"{self.data} ({self.data_version[:12]})" if self.data_version else self.data

    def seeds_text(self) -> str:
        """``seed 0`` or ``seeds 0,1,2``."""
        return ("seed " if len(self.seeds) == 1 else "seeds ") + ",".join(str(s) for s in self.seeds)

    def config_text(self) -> str:
        """``default config`` or the changed keys (``config reward.x_max=80``); the hash when they are unknown."""
        if self.config_changes is None:
            return "config " + ",".join(self.config_hash.values())
        changes = self.merged_changes()
        return f"config {assignments(changes)}" if changes else "default config"

    def merged_changes(self) -> dict[str, Any]:
        """The changed configuration keys of every controller (one dict; the first controller's value wins)."""
        merged: dict[str, Any] = {}
        for ch in (self.config_changes or {}).values():
            for k, v in ch.items():
                merged.setdefault(k, v)
        return dict(sorted(merged.items()))

    def options_text(self) -> str:
        """``horizon=20`` (with the controller's name when there are several), or ``none``."""
        opts = {c: o for c, o in (self.controller_options or {}).items() if o}
        if not opts:
            return "none"
        if len(self.controllers) == 1:
            return assignments(next(iter(opts.values())))
        return "; ".join(f"{c}: {assignments(o)}" for c, o in opts.items())

    def describe(self) -> str:
        """One phrase: controllers, scenarios, events, data, seeds, configuration (options and step limit if any)."""
        text = (f"{','.join(self.controllers)} on {scenario_text(self.scenarios)}: {self.events_text()}, "
                f"data {self.data_text()}, {self.seeds_text()}, {self.config_text()}")
        if self.controller_options and any(self.controller_options.values()):
            text += f", controller options {self.options_text()}"
        if self.max_steps is not None:
            text += f", at most {self.max_steps} steps a run"
        if not self.energy:
            text += ", no energy"
        return text


def plan_scope(plan: Plan, command: str, *, data: str, data_version: str | None, split: str | None,
               has_split: bool = True, split_events: int | None = None, selection: str = "",
               defaults: dict[str, Config] | None = None) -> Scope:
    """The scope of a validated plan (:func:`~akhcfs_sumo.sweep.tasks.plan_sweep`) and of its data.

    Args:
        plan: the validated plan.
        command: ``experiment`` or ``evaluate``.
        data: the data as the user named it (``data/catalogue`` for the shipped catalogue).
        data_version: the data's content hash.
        split: the split the events are from.
        has_split: whether the data has a train/test split.
        split_events: how many events the split has.
        selection: how the events were chosen, as typed (``--events 3``).
        defaults: per controller, the default configuration its changes are relative to (default:
            :func:`~akhcfs_sumo.sweep.tasks.default_cfg_for`).
    """
    defaults = defaults or {}
    changes = {c: config_changes(plan.cfgs[c], defaults.get(c) or default_cfg_for(c)) for c in plan.controllers}
    for ch in changes.values():  # a policy inside the repository by its path from the root: no machine's path
        if isinstance(ch.get("policy.path"), str):
            ch["policy.path"] = repo_relative(ch["policy.path"])
    inputs = {c: recorded_inputs((plan.inputs or {}).get(c, ())) for c in plan.controllers}
    n_stress = sum(1 for e in plan.events if is_stress(e.event_id))
    return Scope(command=command, controllers=list(plan.controllers), scenarios=list(plan.scenarios), data=data,
                 data_version=data_version, split=split, seeds=list(plan.seeds),
                 config_hash=dict(plan.config_hash), n_events=len(plan.events), n_stress=n_stress,
                 has_split=has_split, split_events=split_events, selection=selection,
                 event_ids=[e.event_id for e in plan.events],
                 events_digest=short_hash([event_digest(e) for e in plan.events], 16),
                 config_changes=_plain(changes), controller_options=_plain(plan.options), max_steps=plan.max_steps,
                 energy=plan.energy, setup_hash=dict(plan.setup_hash) if plan.setup_hash is not None else None,
                 inputs=inputs, legacy_hash=dict(plan.legacy_hash) if plan.legacy_hash is not None else None)


def scoped_name(base: str, scope: Scope) -> str:
    """``base`` and the suffixes of every element of ``scope`` that is not the default (module docstring)."""
    parts = [base]
    if scope.data and scope.data != DEFAULT_DATA:
        stem = Path(scope.data.rstrip("/\\")).name
        stem = stem.split(".", 1)[0] or stem
        parts.append("".join(c if c.isalnum() or c in "-_" else "_" for c in stem)[:24])
    if scope.has_split and scope.split and scope.n_recorded and scope.split != DEFAULT_SPLIT:
        parts.append("allevents" if scope.split == "all" else scope.split)
    if "--event-id" in scope.selection and scope.event_ids is not None:
        ids = [e for e in scope.event_ids if not is_stress(e)]
        parts.append(f"{len(ids)}ev-{short_hash(ids)}")
    elif not scope.whole_split:
        parts.append(f"{scope.n_recorded}ev")
    if scope.n_stress:
        parts.append("stress" if scope.n_recorded else "stressonly")
    if scope.max_steps is not None:
        parts.append(f"m{scope.max_steps}")
    if not scope.energy:
        parts.append("noenergy")
    changes = scope.merged_changes()
    if changes:
        parts.append(f"cfg{short_hash(changes)}")
    options = {k: v for o in (scope.controller_options or {}).values() for k, v in sorted(o.items())}
    if options:
        parts.append(f"opt{short_hash(options)}")
    if scope.seeds != [0]:
        s = scope.seeds
        contiguous = len(s) > 1 and s == list(range(s[0], s[0] + len(s)))
        parts.append("s" + (f"{s[0]}-{s[-1]}" if contiguous else ".".join(str(x) for x in s)))
    return "_".join(parts)


def read_scope(out_dir: str | Path) -> Scope | None:
    """The scope of a results folder, or None.

    Read from ``scope.json``, else built from ``run.json`` / ``sweep.json`` (older folders; only what they record).
    """
    out = Path(out_dir)
    try:
        d = json.loads((out / SCOPE_FILE).read_text())
        if isinstance(d, dict) and d.get("schema") in (1, SCHEMA):
            return Scope.from_dict(d)
    except (OSError, ValueError, TypeError):
        pass
    for name in ("run.json", "sweep.json"):
        try:
            m = json.loads((out / name).read_text())
        except (OSError, ValueError):
            continue
        if isinstance(m, dict):
            legacy = _legacy_scope(m, name)
            if legacy is not None:
                return legacy
    return None


def _legacy_scope(m: dict[str, Any], name: str) -> Scope | None:
    """A scope from a manifest written before ``scope.json`` (None if it is not one of ours)."""
    try:
        if m.get("command") == "experiment":
            ctl = str((m.get("controller") or {}).get("name", ""))
            setup = {ctl: str(m["setup_hash"])} if m.get("setup_hash") else None
            return Scope(command="experiment", controllers=[ctl], scenarios=list(m["scenarios"]),
                         data=str(m.get("data", "")), data_version=m.get("data_version"), split=m.get("split"),
                         seeds=[int(m.get("seed", 0))], config_hash={ctl: str(m.get("config_hash"))},
                         n_events=int(m["n_events"]), setup_hash=setup, legacy=name)
        if m.get("command") == "evaluate":
            data = m.get("data") or {}
            ids = [str(i) for i in m["event_ids"]]
            return Scope(command="evaluate", controllers=list(m["controllers"]), scenarios=list(m["scenarios"]),
                         data=str(data.get("data", "")), data_version=data.get("data_version"),
                         split=data.get("split"), seeds=[int(s) for s in m["seeds"]],
                         config_hash=dict(m["config_hash"]), n_events=len(ids),
                         n_stress=sum(1 for i in ids if is_stress(i)), event_ids=ids,
                         controller_options=_plain(m.get("controller_options") or {}), max_steps=m.get("max_steps"),
                         energy=bool(m.get("energy", True)),
                         setup_hash=dict(m["setup_hash"]) if m.get("setup_hash") else None, legacy=name)
    except (KeyError, TypeError, ValueError, AttributeError):
        return None
    return None


def _chosen(old: Scope, new: Scope) -> tuple[dict[str, str], dict[str, str], str]:
    """The per-controller hashes of what the user chose in both scopes, and what they are called.

    The setup hashes where both record one; against a folder of the old key form (schema 1, or a manifest), its
    ``config_hash`` and the plan's old-form hash (a policy's training record is in both); else the key hashes.
    """
    if old.setup_hash is not None and new.setup_hash is not None:
        return old.setup_hash, new.setup_hash, "config"
    if old.setup_hash is None and new.legacy_hash is not None:
        return old.config_hash, new.legacy_hash, "config or controller description"
    return old.config_hash, new.config_hash, "config or controller description"


def changed_inputs(old: Scope, new: Scope) -> list[str]:
    """The controllers of both scopes, chosen alike, whose key hash differs: the files they read changed since.

    (A policy retrained to the same path, an edited plugin module.) Only where both scopes record setup hashes.
    """
    if old.setup_hash is None or new.setup_hash is None:
        return []
    return [c for c in new.controllers if c in old.config_hash and c in new.config_hash
            and old.setup_hash.get(c) == new.setup_hash.get(c) and old.config_hash[c] != new.config_hash[c]]


def covers(old: Scope, new: Scope) -> bool:
    """Whether ``new`` asks for a part of ``old``.

    Its controllers, scenarios, seeds and event ids among old's, and everything else (command, data,
    configuration and options of its controllers, step limit, energy) the same. Needs both scopes to record their
    event ids (a folder from before ``scope.json`` that does not is covered by its own scope only).
    """
    if old.event_ids is None or new.event_ids is None:
        return False
    if not (set(new.controllers) <= set(old.controllers) and set(new.scenarios) <= set(old.scenarios)
            and set(new.seeds) <= set(old.seeds) and set(new.event_ids) <= set(old.event_ids)):
        return False

    def mine(d: dict[str, Any] | None) -> Any:
        return None if d is None else {c: v for c, v in d.items() if c in new.controllers}

    part = replace(old, controllers=list(new.controllers), scenarios=list(new.scenarios), seeds=list(new.seeds),
                   event_ids=list(new.event_ids), n_events=new.n_events, n_stress=new.n_stress, split=new.split,
                   has_split=new.has_split, split_events=new.split_events, selection=new.selection,
                   events_digest=new.events_digest, config_hash=mine(old.config_hash), setup_hash=mine(old.setup_hash),
                   config_changes=mine(old.config_changes), controller_options=mine(old.controller_options),
                   inputs=mine(old.inputs))
    return not differences(part, new)


def same_runs(old: Scope, new: Scope) -> bool:
    """Whether two scopes of which one covers the other ask for the same runs (only their order differs)."""
    return (set(old.controllers) == set(new.controllers) and set(old.scenarios) == set(new.scenarios)
            and set(old.seeds) == set(new.seeds) and set(old.event_ids or ()) == set(new.event_ids or ()))


def differences(old: Scope, new: Scope) -> list[str]:
    """What ``new`` changes from ``old``, one phrase per element (``events: 3 ... instead of all 143 ...``).

    Only what both record is compared (a legacy ``old`` records less); an empty list means the same scope.
    """
    out: list[str] = []

    def diff(element: str, a: Any, b: Any, a_text: str, b_text: str) -> None:
        if a is not None and b is not None and _plain(a) != _plain(b):
            out.append(f"{element}: {b_text} instead of {a_text}" if a_text != b_text else
                       f"{element}: not those of the folder ({b_text})")

    diff("command", old.command, new.command, f"akhcfs {old.command}", f"akhcfs {new.command}")
    diff("controllers", old.controllers, new.controllers, ",".join(old.controllers), ",".join(new.controllers))
    diff("scenarios", old.scenarios, new.scenarios, scenario_text(old.scenarios), scenario_text(new.scenarios))
    diff("data", old.data_version, new.data_version, old.data_text(), new.data_text())
    same_data = old.data_version == new.data_version
    if old.data_version is None or new.data_version is None or same_data:
        diff("split", old.split if old.n_recorded else None, new.split if new.n_recorded else None,
             str(old.split), str(new.split))
    if old.event_ids is not None and new.event_ids is not None:
        diff("events", old.event_ids, new.event_ids, old.events_count_text(), new.events_text())
        if old.event_ids == new.event_ids and same_data:
            diff("event content", old.events_digest, new.events_digest, "the folder's", "other trajectories")
    else:
        diff("events", old.n_events, new.n_events, old.events_count_text(), new.events_text())
    diff("seeds", old.seeds, new.seeds, ",".join(map(str, old.seeds)), ",".join(map(str, new.seeds)))
    a, b, what = _chosen(old, new)
    common = [c for c in new.controllers if c in a and c in b]
    if [a[c] for c in common] != [b[c] for c in common]:
        if old.config_changes is not None and new.config_changes is not None \
                and old.merged_changes() != new.merged_changes():
            out.append(f"config: {assignments(new.merged_changes()) or 'the defaults'} instead of "
                       f"{assignments(old.merged_changes()) or 'the defaults'}")
        else:  # the same keys changed (or unknown), yet another hash
            out.append(f"{what}: hash " + ",".join(b[c] for c in common) + " instead of "
                       + ",".join(a[c] for c in common) + " (other defaults of another code version?)")
    if old.controller_options is not None and new.controller_options is not None:
        norm = {c: o for c, o in old.controller_options.items() if o}, \
            {c: o for c, o in new.controller_options.items() if o}
        diff("controller options", norm[0], norm[1], old.options_text(), new.options_text())
    if old.legacy is None or old.command == "evaluate":
        diff("step limit", old.max_steps or 0, new.max_steps or 0, str(old.max_steps or "none"),
             str(new.max_steps or "none"))
    diff("energy", old.energy, new.energy, "on" if old.energy else "off (--no-energy)",
         "on" if new.energy else "off (--no-energy)")
    return out
