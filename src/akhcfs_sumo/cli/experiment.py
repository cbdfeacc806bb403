"""``akhcfs experiment`` (one controller on every event of a split) and ``akhcfs compare`` (their tables)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from akhcfs_sumo.cli.common import (
    data_label,
    effective_split,
    event_selection,
    new_folder_hint,
    plain_name,
    split_size,
)
from akhcfs_sumo.config import build_config, parse_override
from akhcfs_sumo.controllers import available
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.experiment import (
    ExperimentSpec,
    compare_controllers,
    experiment_scope,
    plan_experiment,
    run_experiment,
)
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.paths import RESULTS_DIR
from akhcfs_sumo.plot import plot_tasks
from akhcfs_sumo.scenarios import expand_scenarios
from akhcfs_sumo.sweep import select_events
from akhcfs_sumo.sweep.folder import check_folder, count_done, dry_run_lines
from akhcfs_sumo.sweep.scope import scenario_label, scoped_name
from akhcfs_sumo.sweep.summary import format_table, summary_table
from akhcfs_sumo.sweep.tasks import Task


def run(args: argparse.Namespace) -> int:
    """Run a controller on every event of a split in the given scenarios (``--dry-run``: only say what would run).

    The default folder name says the scope (:func:`~akhcfs_sumo.sweep.scope.scoped_name`); a folder holding runs
    of another scope is refused unless ``--force``, and one whose scope covers this one is reused, this run's
    tables going to its view (:mod:`akhcfs_sumo.sweep.folder`). ``--plots [N]`` then draws every run (the first N) to
    ``<out>/plots/`` (:func:`~akhcfs_sumo.plot.plot_tasks`).
    """
    scenarios = expand_scenarios(args.scenario, n_followers=args.followers)
    controller = args.controller.lower()
    if controller not in available():
        raise ConfigError(f"unknown controller {args.controller!r}; available: {', '.join(available())}")
    cfg = build_config(controller, args.config, args.overrides)
    cat = load_data(args.data)
    split = effective_split(cat, args.split, args.data)
    events = select_events(cat, split, args.events, args.event_id)
    options = {}
    for text in args.controller_set:
        keys, value = parse_override(text)
        if len(keys) != 1:
            raise ConfigError(f"--controller-set {text!r}: expected KEY=VALUE with a plain key")
        options[keys[0]] = tuple(value) if isinstance(value, list) else value
    if not 1 <= args.batch <= 64:
        raise ConfigError(f"--batch must be 1..64, got {args.batch}")
    if args.name is not None:
        plain_name(args.name)
    if args.plots is not None and args.plots != ALL_PLOTS and args.plots < 1:
        raise ConfigError(f"--plots {args.plots}: the number of runs to draw must be at least 1 (--plots alone: "
                          "every run)")
    spec = ExperimentSpec(controller, tuple(scenarios), tuple(events), args.seed or 0, Path("."), cat.data_version,
                          data_label(args.data), split, split_events=split_size(cat, split),
                          selection=event_selection(args.events, args.event_id), has_split=bool(cat.split_of))
    plan = plan_experiment(spec, cfg, options)
    scope = experiment_scope(spec, plan)
    default_name = scoped_name(f"{controller}_{scenario_label(scenarios)}", scope)
    name = plain_name(args.name or default_name)
    out = Path(args.out) if args.out else RESULTS_DIR / name
    spec = dataclasses.replace(spec, out_dir=out)
    hint = new_folder_hint(args.name is not None, args.out is not None, default_name, out)
    if args.dry_run:
        what = f"{len(scenarios)} scenario{'s' * (len(scenarios) != 1)} x {len(events)} event{'s' * (len(events) != 1)}"
        print("\n".join(dry_run_lines("experiment", len(plan.tasks), what, count_done(out, plan.tasks),
                                     check_folder(out, scope, default_name), scope, args.force, hint)))
        if args.plots is not None:
            print(f"plots: {len(_plot_tasks(plan.tasks, args.plots))} PNGs into {out / 'plots'} (each run "
                  "runs again alone to be drawn)")
        return 0
    df = run_experiment(spec, cfg, controller_options=options, progress=not args.no_progress,
                        batch_slots=args.batch, force=args.force, new_folder=hint, plan=plan, view_name=default_name)
    tables = Path(df.attrs.get("tables_dir", out))
    tab = summary_table(df)
    n_runs = df.drop_duplicates(["scenario", "event_id"]).shape[0]
    n_reused = int(json.loads((tables / "run.json").read_text()).get("n_resumed", 0))
    reused = f" ({n_reused} reused from {out}, {n_runs - n_reused} run now)" if n_reused else ""
    print(f"\n{controller}: {n_runs} runs{reused} in {', '.join(scenarios)}; "
          f"collisions: {int(df['collision'].sum())}; results in {tables}/results.csv\n")
    if tables != out:
        print(f"(a part of the scope of {out}: its own scope.json and tables are left as they are; this run's "
              f"results, summary and scope are in {tables}/)\n")
    print(format_table(tab))
    if args.plots is not None:
        _write_plots(plan.tasks, args.plots, tables, df, progress=not args.no_progress)
    return 0


ALL_PLOTS = -1
"""``args.plots`` of ``--plots`` without a number: draw every run."""


def _plot_tasks(tasks: Sequence[Task], n: int) -> list[Task]:
    """The runs ``--plots n`` draws: all (:data:`ALL_PLOTS`) or the first ``n`` of the plan."""
    return list(tasks) if n == ALL_PLOTS else list(tasks)[:n]


def _write_plots(tasks: Sequence[Task], n: int, out: Path, table: pd.DataFrame, progress: bool) -> None:
    """``--plots``: draw the runs to ``<out>/plots/<scenario>_<event>.png`` and say where they are."""
    chosen = _plot_tasks(tasks, n)
    drawn = plot_tasks(chosen, out / "plots", table=table, progress=progress)
    of = "" if len(chosen) == len(tasks) else f" (the first {len(chosen)} of {len(tasks)} runs)"
    print(f"\nplots: {len(drawn)} PNGs{of} in {out / 'plots'}/", flush=True)
    for p in drawn:
        if p.matches is False:
            print(f"akhcfs experiment: warning: {p.path.name}: the run drawn ({p.result.steps} steps, collision "
                  f"{p.result.collision}) differs from its record in results.csv", file=sys.stderr)


def compare(args: argparse.Namespace) -> int:
    """Compare controllers from experiment result folders; print and optionally write a Markdown table.

    One warning line on stderr per scope element in which the folders differ (the table is printed all the same).
    """
    tab = compare_controllers([Path(p) for p in args.results])
    for line in tab.attrs.get("scope_warnings", []):
        print(f"akhcfs compare: {line}", file=sys.stderr)
    text = format_table(tab)
    print(text)
    if args.out:
        header = args.title + "\n\n" if args.title else ""
        atomic_write_text(Path(args.out), header + text + "\n")
    return 0
