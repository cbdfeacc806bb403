"""``akhcfs benchmark``: a versioned suite's runs of one controller and its score card (:mod:`akhcfs_sumo.suite`).

The suite is checked against the installation first (refused on a mismatch unless ``--off-suite``), the runs go
through the sweep, one folder per track and site, and ``card.json`` / ``card.md`` are written from them;
``--make-suite ID`` only generates a suite file. The parser is :func:`akhcfs_sumo.cli.add_benchmark_parser`.
Details: docs/benchmark.md, section "The command's module (`akhcfs_sumo.cli.benchmark`)".
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from akhcfs_sumo.cli.common import plain_name
from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import available
from akhcfs_sumo.errors import ConfigError, UserError
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.paths import RESULTS_DIR, repo_relative
from akhcfs_sumo.provenance import code_version, machine, now_iso, versions
from akhcfs_sumo.suite.card import build_card
from akhcfs_sumo.suite.definition import (
    TRACKS,
    SuiteError,
    file_digest,
    load_suite,
    suite_mismatches,
    write_suite,
)
from akhcfs_sumo.suite.render import card_markdown
from akhcfs_sumo.suite.runner import benchmark_plan, run_benchmark
from akhcfs_sumo.sweep.keys import file_digest as input_digest
from akhcfs_sumo.sweep.tasks import import_plugins

DEFAULT_OUT = RESULTS_DIR / "benchmark"
"""Where benchmarks go by default: ``<results>/benchmark/<suite>/<entry>/``."""


def parse_list(text: str | None, option: str) -> list[str] | None:
    """A comma list (None for None), or UserError if it is empty."""
    if text is None:
        return None
    out = [t.strip() for t in text.split(",") if t.strip()]
    if not out:
        raise UserError(f"{option}: nothing given")
    return list(dict.fromkeys(out))


def run(args: argparse.Namespace) -> int:
    """``akhcfs benchmark``: check the suite, run its sweeps, write the card; 1 if runs failed."""
    if args.make_suite:
        path = write_suite(plain_name(args.make_suite, "--make-suite"), Path(args.out) if args.out else None)
        print(f"benchmark: wrote suite {args.make_suite} to {path}")
        return 0
    if not args.controller:
        raise UserError("--controller NAME is required (or --make-suite ID)")
    t0 = time.perf_counter()
    started = now_iso()
    suite, suite_path = load_suite(args.suite)
    tracks = parse_list(args.tracks, "--tracks") or [t for t in TRACKS if suite["tracks"][t]["runs"]]
    bad = [t for t in tracks if t not in suite["tracks"]]
    if bad:
        raise SuiteError(f"--tracks: no track {bad[0]!r} in suite {suite['suite']} ({', '.join(suite['tracks'])})")
    empty = [t for t in tracks if not suite["tracks"][t]["runs"]]
    if empty:
        raise SuiteError(f"track {empty[0]} of suite {suite['suite']} has no runs yet "
                         f"({suite['tracks'][empty[0]].get('note', '')})")
    mismatches = suite_mismatches(suite, tuple(tracks))
    if mismatches and not args.off_suite:
        raise SuiteError(f"suite {suite['suite']} does not match this installation: {'; '.join(mismatches)} "
                         "(a run under it would not be the suite's; --off-suite runs it anyway, marking the card)")
    import_plugins(args.plugin)
    controller = args.controller.strip().lower()
    reference = args.reference.strip().lower() if args.reference else None
    reference = None if reference in ("", "none") else reference
    for c in (controller, reference):
        if c and c not in available():
            raise ConfigError(f"unknown controller {c!r}; available: {', '.join(available())}")
    name = plain_name(args.name or controller, "--name")
    overrides = list(args.overrides or [])
    cfgs: dict[str, Config] = {controller: build_config(controller, None, overrides)}
    controllers = [controller]
    if reference and reference != controller:
        cfgs[reference] = build_config(reference, None, [])
        controllers.append(reference)
    scenarios = parse_list(args.scenarios, "--scenarios")
    specs = benchmark_plan(suite, tracks, args.events, scenarios)
    entry_dir = Path(args.out or DEFAULT_OUT) / suite["suite"] / name
    sweeps = run_benchmark(specs, entry_dir, controllers, cfgs.__getitem__, suite=suite, workers=args.workers,
                           backend=args.backend, plugins=args.plugin, batch_slots=args.batch,
                           progress=not args.no_progress)
    subset: dict[str, Any] = {}
    if args.events is not None:
        subset["events"] = f"first {args.events} per site"
    if scenarios:
        subset["scenarios"] = ",".join(s for s in suite["scenarios"] if s in scenarios)
    full_tracks = [t for t in TRACKS if suite["tracks"][t]["runs"]]
    if sorted(tracks) != sorted(full_tracks):
        subset["tracks"] = ",".join(tracks)
    policy = getattr(args, "policy", None)
    entry = {"name": name, "controller": controller, "reference": reference if reference != controller else None,
             "policy": repo_relative(policy) if policy else None,
             "policy_digest": input_digest(Path(policy)) if policy else None, "plugins": list(args.plugin),
             "config_digest": cfgs[controller].digest()}
    n_failed = sum(s["summary"]["n_failed"] for s in sweeps)
    n_reused = sum(s["summary"]["n_resumed"] for s in sweeps)
    n_total = sum(s["summary"]["n_tasks"] for s in sweeps)
    provenance = {"code_version": code_version(), "versions": versions(), "machine": machine(), "started": started,
                  "finished": now_iso(), "wall_s": round(time.perf_counter() - t0, 2), "runs_total": n_total,
                  "runs_reused": n_reused}
    card = build_card(entry_dir, sweeps, entry=entry, suite=suite,
                      suite_file={"suite_file": suite_path.name, "suite_digest": file_digest(suite_path)},
                      partial=subset, off_suite=mismatches, provenance=provenance)
    atomic_write_json(entry_dir / "card.json", card)
    atomic_write_text(entry_dir / "card.md", card_markdown(card))
    marks = [m for m, on in (("partial", card["partial"]), ("off-suite", card["off_suite"])) if on]
    print(f"benchmark: {name} on {suite['suite']}{' (' + ', '.join(marks) + ')' if marks else ''}: {n_total} runs "
          f"({n_reused} reused), {n_failed} failed; {card['wall_s']:.1f} s; card: {entry_dir}/card.md")
    if n_failed:
        print(f"benchmark: {n_failed} runs failed (each sweep folder's failed.csv); rerun the same command to retry "
              "them", file=sys.stderr)
        return 1
    return 0
