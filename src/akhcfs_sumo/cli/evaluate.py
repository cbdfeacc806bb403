"""``akhcfs evaluate``: the paper-scale evaluation sweep (:func:`akhcfs_sumo.sweep.run_sweep`).

The results folder holds one scope (:mod:`akhcfs_sumo.sweep.scope`, :mod:`akhcfs_sumo.sweep.folder`) and has one
writer at a time (:mod:`akhcfs_sumo.sweep.lock`).

The parser of the command is :func:`akhcfs_sumo.cli.add_evaluate_parser`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from akhcfs_sumo.cli.common import (
    data_label,
    effective_split,
    event_selection,
    new_folder_hint,
    split_size,
)
from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers import available
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.scenarios import expand_scenarios, mixed_scenarios
from akhcfs_sumo.stress import stress_events
from akhcfs_sumo.sweep import SweepError, check_writable, plan_sweep, run_sweep, select_events
from akhcfs_sumo.sweep.folder import check_folder, claim_folder, count_done, dry_run_lines, write_view_scope
from akhcfs_sumo.sweep.lock import folder_lock
from akhcfs_sumo.sweep.scope import plan_scope, scenario_label, scoped_name
from akhcfs_sumo.sweep.tasks import import_plugins

DEFAULT_CONTROLLERS = ["td3", "hcfs", "akhcfs", "cacc"]
"""The controllers of ``akhcfs evaluate`` by default (its ``--controllers``): the default name leaves them out."""


def parse_seeds(text: str) -> list[int]:
    """``0``, ``0,1,2`` or ``0-4`` (inclusive) -> list of seeds; SweepError otherwise."""
    out: list[int] = []
    for part in str(text).split(","):
        p = part.strip()
        if not p:
            continue
        try:
            if "-" in p[1:]:
                a, b = p.split("-", 1) if not p.startswith("-") else (p, "")
                lo, hi = int(a), int(b)
                if hi < lo:
                    raise ValueError
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(p))
        except ValueError:
            raise SweepError(f"--seeds {text!r}: expected integers, e.g. 0 or 0,1,2 or 0-4") from None
    if not out:
        raise SweepError(f"--seeds {text!r}: no seed given")
    return list(dict.fromkeys(out))


def run(args: argparse.Namespace) -> int:
    """``akhcfs evaluate``: validate everything, run the sweep, print the summary; 1 if runs failed.

    The default folder name is ``evaluation`` plus the scope's suffixes (:func:`~akhcfs_sumo.sweep.scope.
    scoped_name`; controllers and scenarios other than the defaults come first); a folder holding runs of another
    scope is refused unless ``--force``; a scope inside the folder's reuses its runs and writes its tables to the
    folder's view (:mod:`akhcfs_sumo.sweep.folder`); another process writing the folder refuses this one
    (:mod:`akhcfs_sumo.sweep.lock`). ``--dry-run`` prints the plan and exits.
    """
    name = args.name
    if name is not None and (not name or any(c in name for c in "/\\") or name.startswith(".")):
        raise SweepError(f"--name {name!r}: must be a plain folder name")
    if args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
    if not 1 <= args.batch <= 64:
        raise SweepError(f"--batch must be 1..64, got {args.batch}")
    if not (args.run_timeout >= 0):  # NaN too
        raise SweepError(f"--run-timeout must be a number of seconds >= 0 (0: never), got {args.run_timeout}")
    controllers = [c.strip().lower() for c in args.controllers.split(",") if c.strip()]
    if not controllers:
        raise SweepError("--controllers: no controller given")
    import_plugins(args.plugin)
    unknown = [c for c in controllers if c not in available()]
    if unknown:
        raise ConfigError(f"unknown controller {unknown[0]!r}; available: {', '.join(available())}")
    scenarios = expand_scenarios(args.scenarios, n_followers=args.followers)
    seeds = parse_seeds(args.seeds)
    cfgs = {c: build_config(c, args.config, args.overrides) for c in controllers}
    events: list[Any] = []
    data_info: dict[str, Any] = {}
    data_scope: dict[str, Any] = {"data": "", "data_version": None, "split": None}
    if not args.stress_only:
        cat = load_data(args.data)
        split = effective_split(cat, args.split, args.data)
        events = select_events(cat, split, args.events, args.event_id)
        data_info = {"data": data_label(args.data),
                     "data_version": cat.data_version, "split": split, "n_events_selected": len(events)}
        data_scope = {"data": data_label(args.data), "data_version": cat.data_version, "split": split,
                      "has_split": bool(cat.split_of), "split_events": split_size(cat, split),
                      "selection": event_selection(args.events, args.event_id)}
    if args.stress or args.stress_only:
        events += stress_events(cfgs[controllers[0]].sim.dt)
        data_info["stress"] = True
    plan = plan_sweep(controllers, scenarios, events, seeds, cfg_for=cfgs.__getitem__, plugins=args.plugin,
                      max_steps=args.max_steps, energy=not args.no_energy)
    scope = plan_scope(plan, "evaluate", **data_scope)
    base = "_".join(["evaluation"] + (["-".join(plan.controllers)] if plan.controllers != DEFAULT_CONTROLLERS else [])
                    + ([scenario_label(plan.scenarios)] if plan.scenarios != mixed_scenarios(4) else []))
    default_name = scoped_name(base, scope)
    name = name or default_name
    out = Path(args.out) if args.out else RESULTS_DIR / name
    hint = new_folder_hint(args.name is not None, args.out is not None, default_name, out)
    retry_failed = not args.no_retry_failed
    if args.dry_run:
        what = " x ".join(f"{n} {w}{'s' * (n != 1)}" for n, w in (
            (len(plan.controllers), "controller"), (len(plan.scenarios), "scenario"), (len(events), "event"),
            (len(plan.seeds), "seed")))
        print("\n".join(dry_run_lines("evaluate", len(plan.tasks), what + ", then the collisions' companion windows",
                                     count_done(out, plan.tasks, retry_failed),
                                     check_folder(out, scope, default_name), scope, args.force, hint)))
        return 0
    check_writable(out)
    with folder_lock(out, "evaluate"):
        check = claim_folder(out, scope, force=args.force, new_folder=hint, view_name=default_name)
        tables = check.tables_dir
        write_view_scope(check, scope)
        df = run_sweep(controllers, scenarios, events, seeds, out, workers=args.workers, backend=args.backend,
                       cfg_for=cfgs.__getitem__, progress=not args.no_progress, plugins=args.plugin,
                       max_steps=args.max_steps, retry_failed=retry_failed,
                       max_tasks_per_child=args.max_tasks_per_child or None, companions=not args.no_cases,
                       data_info=data_info, batch_slots=args.batch, run_timeout_s=args.run_timeout or None,
                       energy=not args.no_energy, tables_dir=tables)
    s = df.attrs["summary"]
    reused = f" ({s['n_resumed']} reused from {out}, {s['n_tasks'] - s['n_resumed']} run now)" if s["n_resumed"] else ""
    report = (f"akhcfs report --name {name}" + ("" if not args.out else f" --results {out}") if tables == out
              else f"akhcfs report --results {tables}")
    print(f"\nevaluate: {s['n_ok']} of {s['n_tasks']} runs finished{reused}, "
          f"{s['n_collision_runs']} with a collision, {s['n_failed']} failed; {s['wall_s']:.1f} s; results in "
          f"{tables}/results.csv; report: {report}")
    if s.get("n_adopted"):
        print(f"evaluate: {s['n_adopted']} of the reused runs had the key of an earlier version (before content "
              "keys); verified to have read the same files, they now have their content keys")
    if tables != out:
        print(f"evaluate: a part of the scope of {out}: its own scope.json and tables (all its runs) are left as "
              f"they are; this run's tables, summary and scope are in {tables}/")
    if s["n_failed"]:
        print(f"evaluate: {s['n_failed']} runs failed (reasons in {tables}/failed.csv); rerun the same command to "
              "retry them", file=sys.stderr)
        return 1
    return 0
