"""``akhcfs gui``: one run in sumo-gui (libsumo drives it), the same code path as the headless run."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.scenarios import parse_scenario
from akhcfs_sumo.sim.cosim import SumoPlatoon, check_fcd_path, fcd_args
from akhcfs_sumo.sim.run import run_event

SCREENSHOT_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".gif")
"""image formats sumo-gui's screenshot writes (chosen by the file's extension)"""


def run(args: argparse.Namespace) -> int:
    """Open sumo-gui on one run (same code path as the headless run).

    The view shows the simulation time and every vehicle's speed (:meth:`~akhcfs_sumo.sim.cosim.SumoPlatoon.
    show_overlay`); ``--screenshot`` saves it at the end, ``--fcd FILE`` also writes SUMO's FCD output.
    """
    scenario = parse_scenario(args.scenario)
    if args.screenshot and Path(args.screenshot).suffix.lower() not in SCREENSHOT_FORMATS:
        raise UserError(f"--screenshot {args.screenshot}: sumo-gui writes {', '.join(SCREENSHOT_FORMATS)} files; "
                        "name the file with one of these extensions")
    cfg = build_config(args.controller, args.config, args.overrides)
    cat = load_data(args.data)
    event = cat[args.event] if args.event else (cat.subset("test")[0] if cat.split_of else cat[0])
    controller = make_controller(args.controller, cfg)
    fcd = check_fcd_path(args.fcd) if args.fcd else None
    # The delay is slept here between steps: sumo-gui's own --delay stalls the libsumo-driven step loop.
    backend = SumoPlatoon(cfg, gui=True, extra_args=["--delay", "0", *(fcd_args(fcd) if fcd else [])])
    shot = Path(args.screenshot) if args.screenshot else None
    if shot is not None:
        shot.parent.mkdir(parents=True, exist_ok=True)
    # sumo-gui writes a screenshot at the end of the step after the request: ask one step before the last
    last = event.n_samples - 1 if args.steps is None else min(args.steps, event.n_samples - 1)
    seen = {"n": 0}

    def on_step(state: Any) -> None:
        seen["n"] += 1
        backend.center_view(state)
        backend.show_overlay(state)
        if args.delay > 0:
            time.sleep(args.delay / 1000.0)
        if shot is not None and seen["n"] == max(1, last - 1):
            backend.screenshot(shot)

    res = run_event(event, scenario, controller, cfg, seed=args.seed or 0, backend=backend, max_steps=args.steps,
                    on_step=on_step)
    print(f"gui: event {event.event_id}, scenario {scenario}, {res.steps} steps, collision: {res.collision}"
          + (f"; screenshot {shot}" if shot else "") + (f"; FCD {fcd}" if fcd else "")
          + (f"; policy {args.policy}" if args.policy else ""), flush=True)
    if fcd is not None:
        _close_for_fcd(backend, fcd)
    # libsumo's close() of a sumo-gui session can wait for ever on the GUI thread (seen under Xvfb), and there is
    # nothing left to save: end the process here, which closes the window.
    sys.stderr.flush()
    os._exit(0)


FCD_CLOSE_TIMEOUT_S = 20.0
"""How long ``gui --fcd`` waits for SUMO's close, which completes the FCD file [s]"""


def _close_for_fcd(backend: SumoPlatoon, fcd: Path) -> None:
    """Close SUMO right after the run, which completes the FCD file (:meth:`SumoPlatoon.close_gui`)."""
    backend.close_gui(FCD_CLOSE_TIMEOUT_S, note=(
        f"akhcfs gui: error: sumo-gui did not close within {FCD_CLOSE_TIMEOUT_S:.0f} s, so the FCD file {fcd} is "
        "incomplete; stopped (`akhcfs plot --fcd` writes the same run's FCD headless)"))
