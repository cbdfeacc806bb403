"""``akhcfs plot``: one run (or a saved trajectory) drawn to PNG, the trajectory optionally exported (CSV/parquet)."""

from __future__ import annotations

import argparse
from pathlib import Path

from akhcfs_sumo.cli import policy_override
from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers import available
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import ConfigError, DataError, UserError
from akhcfs_sumo.plot import (
    check_trajectory_path,
    plot_frame,
    read_trajectory,
    run_for_plot,
    trajectory_frame,
    write_trajectory,
)
from akhcfs_sumo.scenarios import parse_scenario
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.cosim import check_fcd_path, fcd_args

DEFAULTS = {"scenario": "HAAA", "controller": "cacc", "backend": "sumo"}
"""What a run uses where its option is not given (these options do not apply to ``--from-csv``)."""

RUN_OPTIONS = ("scenario", "controller", "event", "steps", "backend", "csv", "fcd", "data", "config", "seed",
               "policy")
"""Options that choose or export a run; with ``--from-csv`` (nothing runs) they are an error."""


def _event(cat: Catalogue, event_id: str | None) -> Event:
    """The event ``event_id`` of ``cat`` (default: the first test event, or the first one without a split)."""
    if event_id is None:
        return cat.subset("test")[0] if cat.split_of and "test" in cat.split_of.values() else cat[0]
    try:
        return cat[event_id]
    except DataError as exc:
        raise DataError(f"--event: {exc}; `akhcfs data events` lists the ids") from None


def run(args: argparse.Namespace) -> int:
    """Draw one run (or ``--from-csv``, a saved trajectory) to the PNG ``--out``; export it with ``--csv``.

    ``--fcd FILE`` also writes SUMO's FCD output of the run (:func:`~akhcfs_sumo.sim.cosim.fcd_args`).
    """
    out = Path(args.out)
    if out.suffix.lower() != ".png":
        raise UserError(f"--out {args.out}: the plot is a PNG image; name the file with the extension .png")
    if args.dpi <= 0 or args.dpi > 600:
        raise UserError(f"--dpi {args.dpi}: must be between 1 and 600")
    if args.from_csv:
        given = [o for o in RUN_OPTIONS if getattr(args, o, None) not in (None, [])]
        sets = [o for o in args.overrides if not (args.policy and o == policy_override(args.policy))]
        if given or sets:
            names = [f"--{o}" for o in given] + (["--set"] if sets else [])
            verb = "does" if len(names) == 1 else "do"
            raise UserError(f"--from-csv plots a saved trajectory without running; {', '.join(names)} {verb} not "
                            "apply (leave them out, or leave out --from-csv to run)")
        frame = read_trajectory(args.from_csv)
        summary = plot_frame(frame, out, title=args.title, dpi=args.dpi)
        print(f"plot: {args.from_csv} ({frame['k'].max()} steps, {frame['vehicle'].nunique()} vehicles) -> "
              f"{summary.path}", flush=True)
        return 0
    scenario = parse_scenario(args.scenario or DEFAULTS["scenario"])
    controller = (args.controller or DEFAULTS["controller"]).strip().lower()
    if controller not in available():
        raise ConfigError(f"unknown controller {args.controller!r}; available: {', '.join(available())}")
    if args.steps is not None and args.steps <= 0:
        raise UserError(f"--steps {args.steps}: must be a positive number of steps")
    csv = check_trajectory_path(args.csv) if args.csv else None
    kind = args.backend or DEFAULTS["backend"]
    fcd = check_fcd_path(args.fcd) if args.fcd else None
    if fcd is not None and kind != "sumo":
        raise UserError(f"--fcd is SUMO's output; --backend {kind} runs no SUMO (leave out --backend, or --fcd; "
                        "--csv writes the per-step trajectory of any backend)")
    cfg = build_config(controller, args.config, args.overrides)
    event = _event(load_data(args.data), args.event)
    backend = make_backend(kind, cfg, **({"extra_args": fcd_args(fcd)} if fcd is not None else {}))
    try:
        res = run_for_plot(event, scenario, controller, cfg, backend=backend, seed=args.seed or 0,
                           max_steps=args.steps)
    finally:
        backend.close()
    frame = trajectory_frame(res)
    if csv is not None:
        write_trajectory(frame, csv)
    summary = plot_frame(frame, out, title=args.title, dpi=args.dpi)
    col = (f"collision {res.collision_pair[0]} -> {res.collision_pair[1]} at step {res.collision_step}"
           if res.collision and res.collision_pair else "collision" if res.collision else "no collision")
    extra = "; H panel" if summary.panels[-1].startswith("blend") else ""
    print(f"plot: {controller} in {scenario}, event {event.event_id} (leader mean {event.mean_speed:.1f} m/s), "
          f"{res.steps} of "
          f"{res.n_steps_event} steps, {col} -> {summary.path}{extra}" + (f"; trajectory {csv}" if csv else "")
          + (f"; FCD {fcd}" if fcd else "") + (f"; policy {args.policy}" if args.policy else ""),
          flush=True)
    return 0
