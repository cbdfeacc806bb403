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
from akhcfs_sumo.sim.cosim import SumoPlatoon
from akhcfs_sumo.sim.run import run_event

SCREENSHOT_FORMATS = (".png", ".jpg", ".jpeg", ".bmp", ".gif")
"""image formats sumo-gui's screenshot writes (chosen by the file's extension)"""


def run(args: argparse.Namespace) -> int:
    """Open sumo-gui on one run (same code path as the headless run)."""
    scenario = parse_scenario(args.scenario)
    if args.screenshot and Path(args.screenshot).suffix.lower() not in SCREENSHOT_FORMATS:
        raise UserError(f"--screenshot {args.screenshot}: sumo-gui writes {', '.join(SCREENSHOT_FORMATS)} files; "
                        "name the file with one of these extensions")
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
          + (f"; screenshot {shot}" if shot else "") + (f"; policy {args.policy}" if args.policy else ""), flush=True)
    # libsumo's close() of a sumo-gui session can wait for ever on the GUI thread (seen under Xvfb), and there is
    # nothing left to save: end the process here, which closes the window.
    sys.stderr.flush()
    os._exit(0)
