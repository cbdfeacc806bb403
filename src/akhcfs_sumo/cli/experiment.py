"""``akhcfs experiment`` (one controller on every event of a split) and ``akhcfs compare`` (their tables)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from akhcfs_sumo.cli.common import DEFAULT_DATA, effective_split, plain_name
from akhcfs_sumo.config import build_config, parse_override
from akhcfs_sumo.controllers import available
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.experiment import ExperimentSpec, compare_controllers, run_experiment
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.scenarios import expand_scenarios
from akhcfs_sumo.sweep import select_events
from akhcfs_sumo.sweep.summary import format_table, summary_table


def run(args: argparse.Namespace) -> int:
    """Run a controller on every event of a split in the given scenarios."""
    scenarios = expand_scenarios(args.scenario, n_followers=args.followers)
    controller = args.controller.lower()
    if controller not in available():
        raise ConfigError(f"unknown controller {args.controller!r}; available: {', '.join(available())}")
    cfg = build_config(controller, args.config, args.overrides)
    cat = load_data(args.data)
    split = effective_split(cat, args.split, args.data)
    events = select_events(cat, split, args.events, args.event_id)
    name = args.name or f"{controller}_{'-'.join(scenarios) if len(scenarios) < 4 else 'all'}"
    plain_name(name)
    out = Path(args.out) if args.out else RESULTS_DIR / name
    spec = ExperimentSpec(controller, tuple(scenarios), tuple(events), args.seed or 0, out, cat.data_version,
                          args.data or DEFAULT_DATA, split)
    options = {}
    for text in args.controller_set:
        keys, value = parse_override(text)
        if len(keys) != 1:
            raise ConfigError(f"--controller-set {text!r}: expected KEY=VALUE with a plain key")
        options[keys[0]] = tuple(value) if isinstance(value, list) else value
    if not 1 <= args.batch <= 64:
        raise ConfigError(f"--batch must be 1..64, got {args.batch}")
    df = run_experiment(spec, cfg, controller_options=options, progress=not args.no_progress,
                        batch_slots=args.batch)
    tab = summary_table(df)
    n_runs = df.drop_duplicates(["scenario", "event_id"]).shape[0]
    n_reused = int(json.loads((out / "run.json").read_text()).get("n_resumed", 0))
    reused = f" ({n_reused} reused from {out}, {n_runs - n_reused} run now)" if n_reused else ""
    print(f"\n{controller}: {n_runs} runs{reused} in {', '.join(scenarios)}; "
          f"collisions: {int(df['collision'].sum())}; results in {out}/results.csv\n")
    print(format_table(tab))
    return 0


def compare(args: argparse.Namespace) -> int:
    """Compare controllers from experiment result folders; print and optionally write a Markdown table."""
    tab = compare_controllers([Path(p) for p in args.results])
    text = format_table(tab)
    print(text)
    if args.out:
        header = args.title + "\n\n" if args.title else ""
        atomic_write_text(Path(args.out), header + text + "\n")
    return 0
