"""``akhcfs evaluate``: the paper-scale evaluation sweep (:func:`akhcfs_sumo.sweep.run_sweep`).

The parser of the command is :func:`akhcfs_sumo.cli.add_evaluate_parser`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from akhcfs_sumo.cli.common import DEFAULT_DATA, effective_split
from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers import available
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.scenarios import expand_scenarios
from akhcfs_sumo.stress import stress_events
from akhcfs_sumo.sweep import SweepError, run_sweep, select_events
from akhcfs_sumo.sweep.tasks import import_plugins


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
    """``akhcfs evaluate``: validate everything, run the sweep, print the summary; 1 if runs failed."""
    name = args.name
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise SweepError(f"--name {name!r}: must be a plain folder name")
    if args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
    if not 1 <= args.batch <= 64:
        raise SweepError(f"--batch must be 1..64, got {args.batch}")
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
    if not args.stress_only:
        cat = load_data(args.data)
        split = effective_split(cat, args.split, args.data)
        events = select_events(cat, split, args.events, args.event_id)
        data_info = {"data": args.data or DEFAULT_DATA,
                     "data_version": cat.data_version, "split": split, "n_events_selected": len(events)}
    if args.stress or args.stress_only:
        events += stress_events(cfgs[controllers[0]].sim.dt)
        data_info["stress"] = True
    out = Path(args.out) if args.out else RESULTS_DIR / name
    df = run_sweep(controllers, scenarios, events, seeds, out, workers=args.workers, backend=args.backend,
                   cfg_for=cfgs.__getitem__, progress=not args.no_progress, plugins=args.plugin,
                   max_steps=args.max_steps, retry_failed=not args.no_retry_failed,
                   max_tasks_per_child=args.max_tasks_per_child or None, companions=not args.no_cases,
                   data_info=data_info, batch_slots=args.batch)
    s = df.attrs["summary"]
    print(f"\nevaluate: {s['n_ok']} of {s['n_tasks']} runs finished ({s['n_resumed']} resumed), "
          f"{s['n_collision_runs']} with a collision, {s['n_failed']} failed; {s['wall_s']:.1f} s; results in "
          f"{out}/results.csv; report: akhcfs report --name {name}" + ("" if not args.out else f" --results {out}"))
    if s["n_failed"]:
        print(f"evaluate: {s['n_failed']} runs failed (reasons in {out}/failed.csv); rerun the same command to "
              "retry them", file=sys.stderr)
        return 1
    return 0
