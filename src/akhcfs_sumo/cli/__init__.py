"""The ``akhcfs`` command line. Every subcommand has ``--help``; bad input exits with status 2 and one line.

The command line only parses arguments and calls the library: configuration (:func:`~akhcfs_sumo.config.
build_config`) and events (:func:`~akhcfs_sumo.data.build.load_data`), then the experiment
(:mod:`akhcfs_sumo.experiment`), the sweep (:mod:`akhcfs_sumo.sweep`), the report (:mod:`akhcfs_sumo.report`),
training (:mod:`akhcfs_sumo.train`), the GUI run or the benchmarks (:mod:`akhcfs_sumo.bench`).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.bench import main as bench_main
from akhcfs_sumo.config import apply_overrides, build_config, from_dict, parse_override, read_yaml
from akhcfs_sumo.controllers import available, make_controller
from akhcfs_sumo.data.build import build_default_catalogue, load_data
from akhcfs_sumo.errors import ConfigError, Terminated, UserError
from akhcfs_sumo.experiment import ExperimentSpec, compare_controllers, run_experiment
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.paths import CONTROLLERS_DIR, DEFAULT_CATALOGUE, DEFAULT_SHARED, RESULTS_DIR
from akhcfs_sumo.report import build_report
from akhcfs_sumo.scenarios import expand_scenarios, mixed_scenarios, parse_scenario
from akhcfs_sumo.sim.cosim import SumoPlatoon
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.stress import stress_events
from akhcfs_sumo.sweep import BACKENDS, SweepError, run_sweep, select_events
from akhcfs_sumo.sweep.summary import format_table, summary_table
from akhcfs_sumo.sweep.tasks import import_plugins
from akhcfs_sumo.train import TrainConfig, Trainer, export_policy

DEFAULT_DATA = str(DEFAULT_CATALOGUE.relative_to(DEFAULT_CATALOGUE.parents[1]))
"""How the shipped catalogue is named in the provenance of a result (``data/catalogue``)."""


def _plain_name(name: str | None, option: str = "--name") -> str:
    """``name`` if it is a plain folder name, else a UserError."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise UserError(f"{option} {name!r}: must be a plain folder name")
    return name


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--data", default=None, metavar="PATH",
                   help="events: a catalogue folder, an original NGSIM trajectory file (feet) or an SI per-event "
                        "CSV (docs/data_format.md); default: the shipped catalogue")
    p.add_argument("--config", default=None, metavar="YAML", help="extra YAML config merged over the defaults")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key, e.g. --set reward.x_max=80 (repeatable)")
    p.add_argument("--seed", type=int, default=None, help="seed of the run (default 0; recorded with every result)")


def cmd_experiment(args: argparse.Namespace) -> int:
    """Run a controller on every event of a split in the given scenarios."""
    scenarios = expand_scenarios(args.scenario, n_followers=args.followers)
    controller = args.controller.lower()
    if controller not in available():
        raise ConfigError(f"unknown controller {args.controller!r}; available: {', '.join(available())}")
    cfg = build_config(controller, args.config, args.overrides)
    cat = load_data(args.data)
    events = select_events(cat, args.split if (cat.split_of or args.split == "all") else "all", args.events,
                           args.event_id)
    name = args.name or f"{controller}_{'-'.join(scenarios) if len(scenarios) < 4 else 'all'}"
    _plain_name(name)
    out = Path(args.out) if args.out else RESULTS_DIR / name
    spec = ExperimentSpec(controller, tuple(scenarios), tuple(events), args.seed or 0, out, cat.data_version,
                          args.data or DEFAULT_DATA, args.split)
    options = {}
    for text in args.controller_set:
        keys, value = parse_override(text)
        if len(keys) != 1:
            raise ConfigError(f"--controller-set {text!r}: expected KEY=VALUE with a plain key")
        options[keys[0]] = tuple(value) if isinstance(value, list) else value
    df = run_experiment(spec, cfg, controller_options=options, progress=not args.no_progress)
    tab = summary_table(df)
    n_runs = df.drop_duplicates(["scenario", "event_id"]).shape[0]
    print(f"\n{controller}: {n_runs} runs in {', '.join(scenarios)}; "
          f"collisions: {int(df['collision'].sum())}; results in {out}/results.csv\n")
    print(format_table(tab))
    return 0


def cmd_gui(args: argparse.Namespace) -> int:
    """Open sumo-gui on one run (same code path as the headless run)."""
    scenario = parse_scenario(args.scenario)
    cfg = build_config(args.controller, args.config, args.overrides)
    cat = load_data(args.data)
    event = cat[args.event] if args.event else (cat.subset("test")[0] if cat.split_of else cat[0])
    controller = make_controller(args.controller, cfg)
    # The delay is slept here between steps: sumo-gui's own --delay stalls the libsumo-driven step loop.
    backend = SumoPlatoon(cfg, gui=True, extra_args=["--delay", "0"])
    shot = Path(args.screenshot) if args.screenshot else None
    if shot is not None:
        shot.parent.mkdir(parents=True, exist_ok=True)
    seen = {"n": 0}

    def on_step(state: Any) -> None:
        seen["n"] += 1
        backend.center_view(state)
        if args.delay > 0:
            time.sleep(args.delay / 1000.0)
        if shot is not None and seen["n"] == max(1, args.steps - 1):
            backend.screenshot(shot)

    res = run_event(event, scenario, controller, cfg, seed=args.seed or 0, backend=backend, max_steps=args.steps,
                    on_step=on_step)
    print(f"gui: event {event.event_id}, scenario {scenario}, {res.steps} steps, collision: {res.collision}"
          + (f"; screenshot {shot}" if shot else ""), flush=True)
    # libsumo's close() of a sumo-gui session can wait for ever on the GUI thread (seen under Xvfb), and there is
    # nothing left to save: end the process here, which closes the window.
    sys.stderr.flush()
    os._exit(0)


def cmd_data(args: argparse.Namespace) -> int:
    """Build the shipped catalogue from ../shared, or describe a catalogue / data file."""
    if args.data_cmd == "build":
        cat = build_default_catalogue(Path(args.shared), Path(args.out), seed=args.seed)
        counts = {s: sum(1 for v in cat.split_of.values() if v == s) for s in sorted(set(cat.split_of.values()))}
        print(f"catalogue: {len(cat)} events {counts}, data version {cat.data_version}, written to {args.out}")
        return 0
    cat = load_data(args.data)
    durations = np.array([e.duration for e in cat])
    print(f"{len(cat)} events, data version {cat.data_version}")
    if cat.split_of:
        for s in sorted(set(cat.split_of.values())):
            print(f"  {s}: {sum(1 for v in cat.split_of.values() if v == s)}")
    sources: dict[str, int] = {}
    for e in cat:
        sources[e.source] = sources.get(e.source, 0) + 1
    print("  sources: " + ", ".join(f"{k} {v}" for k, v in sorted(sources.items())))
    print(f"  duration: {durations.min():.1f}-{durations.max():.1f} s (median {np.median(durations):.1f}); "
          f"longest travel {max(e.travel for e in cat):.0f} m")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    """Train the TD3 car-following policy; export it to controllers/td3_policy.pt."""
    tpath = Path(args.train_config)
    data = read_yaml(tpath).get("train", {}) if tpath.is_file() else {}
    if tpath.is_file() and set(read_yaml(tpath)) - {"train"}:
        raise ConfigError(f"{tpath}: unknown top-level key(s) {sorted(set(read_yaml(tpath)) - {'train'})}")
    tcfg = from_dict(TrainConfig, apply_overrides(data, args.train_overrides), prefix="train")
    extra = ([f"total_steps={args.steps}"] if args.steps is not None else []) + (
        [f"seed={args.seed}"] if args.seed is not None else [])
    if extra:
        tcfg = from_dict(TrainConfig, apply_overrides(data, [*args.train_overrides, *extra]), prefix="train")
    cfg = build_config(None, args.config, args.overrides)
    cat = load_data(args.data)
    out = Path(args.out)
    trainer = Trainer(tcfg, cfg, cat, out, progress=not args.no_progress)
    if args.resume:
        trainer.resume()
    elif (out / "trainer_state.json").exists() and not args.force:
        raise UserError(f"{out} already holds a training; use --resume to continue it or --force to restart")
    trainer.train()
    if args.export:
        best = out / "best_policy.pt"
        if args.select == "best" and best.is_file():  # the policy of the best held-back evaluation
            Path(args.export).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(best, args.export)
            p = Path(args.export)
        else:
            p = export_policy(trainer, Path(args.export))

        for f in ("learning_curve.png", "train_log.csv", "train.json"):
            if (out / f).is_file():
                shutil.copy(out / f, Path(args.export).with_name(f"td3_{f}"))
        print(f"policy written to {p}")
    last = trainer.log[-1] if trainer.log else {}
    print(f"trained {trainer.agent.env_steps} steps in {trainer.wall_s:.0f} s; last evaluation: return "
          f"{last.get('eval_mean_return', float('nan')):.2f}, collisions {last.get('eval_collisions', 0):.0f}")
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    """Compare controllers from experiment result folders; print and optionally write a Markdown table."""
    tab = compare_controllers([Path(p) for p in args.results])
    text = format_table(tab)
    print(text)
    if args.out:
        header = args.title + "\n\n" if args.title else ""
        atomic_write_text(Path(args.out), header + text + "\n")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """Print the mixed scenarios."""
    print(" ".join(mixed_scenarios(args.followers)))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmarks and write benchmarks/results.json and benchmarks/RESULTS.md."""
    return bench_main(quick=args.quick, out_dir=Path(args.out))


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


def add_evaluate_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``evaluate`` subcommand to an argparse subparsers object (``akhcfs evaluate``)."""
    e: argparse.ArgumentParser = sub.add_parser(
        "evaluate", help="the paper-scale evaluation sweep (controllers x scenarios x events x seeds, in parallel)",
        description="Every (controller, scenario, event, seed) of the test split in parallel worker processes "
                    "(or on Ray); resumable; writes experiments/results/<name>/ (runs/, results.csv, runs.csv, "
                    "failed.csv, sweep.json). Build the report with `akhcfs report --name NAME`.")
    e.add_argument("--controllers", default="td3,hcfs,akhcfs,cacc", help="comma list of controller names")
    e.add_argument("--scenarios", default="all", help="H/A strings (comma list) or 'all' (15 four-follower ones)")
    e.add_argument("--followers", type=int, default=4, help="followers per platoon for 'all' (3 or 4)")
    e.add_argument("--split", default="test", help="train, test or all")
    e.add_argument("--events", type=int, default=None, metavar="N", help="only the first N events of the split")
    e.add_argument("--event-id", action="append", default=None, metavar="ID", help="only this event (repeatable)")
    e.add_argument("--seeds", default="0", help="seeds: 0, 0,1,2 or 0-4")
    e.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    e.add_argument("--backend", choices=BACKENDS, default="process",
                   help="process (multiprocessing) or ray (joins RAY_ADDRESS when set, else a local Ray)")
    e.add_argument("--stress", action="store_true", help="also run the synthetic stress events (akhcfs_sumo.stress)")
    e.add_argument("--stress-only", action="store_true", help="run only the stress events")
    e.add_argument("--name", default="evaluation", help="results folder name (experiments/results/<name>)")
    e.add_argument("--out", default=None, help="results folder (default experiments/results/<name>)")
    e.add_argument("--max-steps", type=int, default=None, help="stop every run after N steps (smoke tests)")
    e.add_argument("--max-tasks-per-child", type=int, default=1000, help="recycle a worker after N runs (0: never)")
    e.add_argument("--no-retry-failed", action="store_true", help="do not retry runs an earlier sweep recorded "
                                                                   "as failed")
    e.add_argument("--no-cases", action="store_true", help="skip the collision companion windows (Fig. 12)")
    e.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module here and in every worker (e.g. one registering a controller)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument("--data", default=None, metavar="PATH", help="events: a catalogue folder or data file "
                                                                "(default: the shipped catalogue)")
    e.add_argument("--config", default=None, metavar="YAML", help="extra YAML config merged over the defaults")
    e.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key for every controller (repeatable)")
    e.set_defaults(func=cmd_evaluate)
    return e


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``akhcfs evaluate``: validate everything, run the sweep, print the summary; 1 if runs failed."""
    name = args.name
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise SweepError(f"--name {name!r}: must be a plain folder name")
    if args.workers < 1:
        raise SweepError(f"--workers must be >= 1, got {args.workers}")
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
        split = args.split if (cat.split_of or args.split == "all") else "all"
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
                   data_info=data_info)
    s = df.attrs["summary"]
    print(f"\nevaluate: {s['n_ok']} of {s['n_tasks']} runs finished ({s['n_resumed']} resumed), "
          f"{s['n_collision_runs']} with a collision, {s['n_failed']} failed; {s['wall_s']:.1f} s; results in "
          f"{out}/results.csv; report: akhcfs report --name {name}" + ("" if not args.out else f" --results {out}"))
    if s["n_failed"]:
        print(f"evaluate: {s['n_failed']} runs failed (reasons in {out}/failed.csv); rerun the same command to "
              "retry them", file=sys.stderr)
        return 1
    return 0


def add_report_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand to an argparse subparsers object (``akhcfs report``)."""
    r: argparse.ArgumentParser = sub.add_parser(
        "report", help="the paper's tables and figures from an evaluation sweep (report.md + PNGs)",
        description="Build report.md and figures/*.png from an `akhcfs evaluate` results folder.")
    r.add_argument("--name", default="evaluation", help="sweep name (experiments/results/<name>)")
    r.add_argument("--results", default=None, metavar="DIR", help="sweep folder (default experiments/results/<name>)")
    r.add_argument("--out", default=None, metavar="DIR", help="where to write (default: the sweep folder)")
    r.set_defaults(func=cmd_report)
    return r


def cmd_report(args: argparse.Namespace) -> int:
    """``akhcfs report``: build the report and print where it is."""
    sdir = Path(args.results) if args.results else RESULTS_DIR / _plain_name(args.name)
    rep = build_report(sdir, args.out)
    print(f"report: {rep['path']} ({len(rep['figures'])} figures in {Path(rep['path']).parent / 'figures'})")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``akhcfs``."""
    p = argparse.ArgumentParser(prog="akhcfs", description="AK-HCFS car-following co-simulation in SUMO")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    e = sub.add_parser("experiment", help="run a controller on every event of a split in some scenarios",
                       description="Headless libsumo runs of every event of a split in each scenario; writes "
                                   "experiments/results/<name>/ (results.csv, run.json, summary.md) and resumes "
                                   "an interrupted run.")
    e.add_argument("--scenario", default="HAAA", help="H/A string (first letter = first follower), a comma list, "
                                                       "or 'all' (15 four-follower / 7 three-follower scenarios)")
    e.add_argument("--controller", default="cacc", help="controller name (cacc, ...)")
    e.add_argument("--followers", type=int, default=4, help="followers per platoon for 'all' (3 or 4)")
    e.add_argument("--split", default="test", help="train, test or all")
    e.add_argument("--events", type=int, default=None, metavar="N", help="only the first N events of the split")
    e.add_argument("--event-id", action="append", default=None, metavar="ID", help="run only this event (repeat)")
    e.add_argument("--name", default=None, help="results folder name (default <controller>_<scenario>)")
    e.add_argument("--out", default=None, help="results folder (default experiments/results/<name>)")
    e.add_argument("--controller-set", action="append", default=[], metavar="KEY=VALUE",
                   help="controller option, e.g. --controller-set horizon=20 for akhcfs (repeatable)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_common(e)
    e.set_defaults(func=cmd_experiment)

    g = sub.add_parser("gui", help="open sumo-gui on one run", description="Run one event in sumo-gui (libsumo "
                                                                           "drives it); optional screenshot.")
    g.add_argument("--scenario", default="HAAA", help="H/A string")
    g.add_argument("--event", default=None, help="event id (default: the first test event)")
    g.add_argument("--controller", default="cacc", help="controller name")
    g.add_argument("--steps", type=int, default=None, help="stop after N steps")
    g.add_argument("--delay", type=int, default=20, help="sumo-gui delay per step [ms]")
    g.add_argument("--screenshot", default=None, metavar="PNG", help="write a screenshot of the view at the end")
    _add_common(g)
    g.set_defaults(func=cmd_gui)

    d = sub.add_parser("data", help="build or describe event catalogues")
    dsub = d.add_subparsers(dest="data_cmd", required=True, metavar="ACTION")
    b = dsub.add_parser("build", help="rebuild the shipped catalogue from the dev sources in ../shared")
    b.add_argument("--shared", default=str(DEFAULT_SHARED), help="folder holding data/ngsim/ (default ../shared)")
    b.add_argument("--out", default=str(DEFAULT_CATALOGUE), help="catalogue folder to write")
    b.add_argument("--seed", type=int, default=0, help="seed of the train/test split")
    b.set_defaults(func=cmd_data)
    i = dsub.add_parser("info", help="describe a catalogue or data file")
    i.add_argument("--data", default=None, metavar="PATH", help="catalogue folder or data file (default shipped)")
    i.set_defaults(func=cmd_data)

    t = sub.add_parser("train", help="train the TD3 policy on the train split (3 followers)",
                       description="Shared-policy TD3 on every AV of 3-follower platoons over the train split; "
                                   "checkpoints, TensorBoard, CSV log and learning curve in --out; --resume "
                                   "continues exactly.")
    t.add_argument("--train-config", default=str(CONTROLLERS_DIR / "td3.yaml"), metavar="YAML",
                   help="training + TD3 hyperparameters (default controllers/td3.yaml)")
    t.add_argument("--train-set", dest="train_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a training key, e.g. --train-set td3.policy_delay=500 (repeatable)")
    t.add_argument("--steps", type=int, default=None, help="total AV transitions (overrides total_steps)")
    t.add_argument("--out", default="runs/td3", help="training folder (checkpoints, logs)")
    t.add_argument("--resume", action="store_true", help="continue the training in --out exactly")
    t.add_argument("--force", action="store_true", help="start over even if --out holds a training")
    t.add_argument("--export", default=None, metavar="PT",
                   help="write the trained policy here (make train: controllers/td3_policy.pt)")
    t.add_argument("--select", choices=("best", "last"), default="best",
                   help="export the policy of the best held-back evaluation (default) or the last one")
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_common(t)
    t.set_defaults(func=cmd_train)

    c = sub.add_parser("compare", help="compare controllers from experiment result folders")
    c.add_argument("results", nargs="+", help="experiment result folders (each with results.csv)")
    c.add_argument("--out", default=None, metavar="MD", help="also write the table here")
    c.add_argument("--title", default="", help="heading written above the table")
    c.set_defaults(func=cmd_compare)

    s = sub.add_parser("scenarios", help="list the mixed scenarios")
    s.add_argument("--followers", type=int, default=4, help="3 or 4")
    s.set_defaults(func=cmd_scenarios)

    add_evaluate_parser(sub)
    add_report_parser(sub)

    bn = sub.add_parser("bench", help="run the benchmarks (writes benchmarks/results.json and RESULTS.md)")
    bn.add_argument("--quick", action="store_true", help="short version (for CI smoke)")
    bn.add_argument("--out", default="benchmarks", help="output folder")
    bn.set_defaults(func=cmd_bench)
    return p


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def main(argv: list[str] | None = None) -> int:
    """Entry point: parse, run, turn user errors into one line on stderr and exit status 2.

    Ctrl-C (exit 130) and SIGTERM (exit 143) stop cleanly: training saves a checkpoint, experiments keep their
    finished runs; the same command (``--resume`` for training) continues. An OS error while writing (disk full,
    read-only folder) is one line and exit status 1; files already written are complete (atomic writes).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not in the main thread
        previous = None
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"akhcfs: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        print(f"akhcfs: error: cannot write or read{where}: {exc.strerror or exc}; nothing already written was "
              "changed, rerun to continue", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        what = "terminated" if isinstance(exc, Terminated) else "interrupted"
        print(f"akhcfs: {what}; finished runs and checkpoints are kept, rerun the same command to resume "
              "(train: --resume)", file=sys.stderr)
        return 143 if isinstance(exc, Terminated) else 130
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
