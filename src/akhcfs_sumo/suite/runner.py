"""A suite's runs of one entry (a controller) and its reference, through the sweep, one folder per track and site.

:func:`benchmark_plan` turns a suite, the tracks and an optional subset (the first N events of every site, some of
the suite's scenarios) into :class:`SweepSpec` objects: per track and site the events, scenarios and seeds, checked to
be runs the suite lists (a run outside the suite is refused, never mixed in). :func:`run_benchmark` runs each with
:func:`akhcfs_sumo.sweep.run_sweep` into ``<entry folder>/<track>_<site>/`` (``stress/`` for the stress track),
the entry's controller and the reference controller side by side in one sweep (so every pair of runs comes from
the same folder); the sweep's content keys make a rerun reuse every finished run, and an interrupted benchmark
resume where it stopped.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.stress import stress_events
from akhcfs_sumo.suite.definition import STRESS_SITE, Run, SuiteError, default_config, suite_runs
from akhcfs_sumo.sweep import run_sweep


@dataclass(frozen=True)
class SweepSpec:
    """One sweep of a benchmark: a track and site, its events, scenarios and seeds, and its folder name."""

    track: str
    site: str
    events: list[Event] = field(repr=False)
    scenarios: list[str]
    seeds: list[int]
    n_suite_runs: int
    """the suite's runs of this track and site (more than this sweep's when it is a subset)"""

    @property
    def folder(self) -> str:
        """``nominal_i80``, ..., ``stress``."""
        return self.track if self.site == STRESS_SITE else f"{self.track}_{self.site}"

    @property
    def n_runs(self) -> int:
        """Runs of one controller in this sweep."""
        return len(self.events) * len(self.scenarios) * len(self.seeds)


def _site_events(site: str, ids: list[str], dt: float) -> list[Event]:
    """The events of ``ids`` of a site's catalogue (or of the stress catalogue), in the suite's order."""
    if site == STRESS_SITE:
        by_id = {e.event_id: e for e in stress_events(dt)}
    else:
        cat = load_data(site)
        by_id = {e.event_id: e for e in cat}
    missing = [i for i in ids if i not in by_id]
    if missing:
        raise SuiteError(f"the suite's event {missing[0]!r} of {site} is not in the installed catalogue")
    return [by_id[i] for i in ids]


def benchmark_plan(suite: dict[str, Any], tracks: Sequence[str], n_events: int | None = None,
                   scenarios: Sequence[str] | None = None) -> list[SweepSpec]:
    """The sweeps of ``tracks`` of ``suite``, optionally the first ``n_events`` per site and some scenarios.

    Every planned run is checked to be one the suite lists; a scenario the suite does not have is refused.
    """
    dt = default_config().sim.dt
    if n_events is not None and n_events < 1:
        raise SuiteError(f"--events must be >= 1, got {n_events}")
    unknown = [s for s in scenarios or () if s not in suite["scenarios"]]
    if unknown:
        raise SuiteError(f"scenario {unknown[0]!r} is not in suite {suite['suite']} ({', '.join(suite['scenarios'])})")
    specs: list[SweepSpec] = []
    for track in tracks:
        runs = suite_runs(suite, track)
        by_site: dict[str, list[Run]] = {}
        for r in runs:
            by_site.setdefault(r.site, []).append(r)
        for site in suite["tracks"][track]["sites"]:
            site_runs = by_site.get(site, [])
            ids = list(dict.fromkeys(r.event_id for r in site_runs))[:n_events]
            scs = [s for s in dict.fromkeys(r.scenario for r in site_runs) if not scenarios or s in scenarios]
            seeds = list(dict.fromkeys(r.seed for r in site_runs))
            listed = {r.run_id for r in site_runs}
            outside = [r for r in (Run(track, site, e, s, seed) for seed in seeds for e in ids for s in scs)
                       if r.run_id not in listed]
            if outside:
                raise SuiteError(f"run {outside[0].run_id} is not a run of suite {suite['suite']}")
            if ids and scs:
                specs.append(SweepSpec(track, site, _site_events(site, ids, dt), scs, seeds, len(site_runs)))
    return specs


def run_benchmark(specs: Sequence[SweepSpec], entry_dir: Path, controllers: Sequence[str],
                  cfg_for: Callable[[str], Config], *, suite: dict[str, Any], workers: int = 2,
                  backend: str = "process", plugins: Sequence[str] = (), batch_slots: int = 32,
                  progress: bool = True, say: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run every sweep of ``specs`` for ``controllers`` (the entry, then the reference) under ``entry_dir``.

    Returns per sweep: track, site, folder, runs of one controller, the sweep's summary (runs reused, run now,
    failed, wall time).
    """
    out: list[dict[str, Any]] = []
    for i, spec in enumerate(specs, 1):
        folder = entry_dir / spec.folder
        n = spec.n_runs * len(controllers)
        say(f"benchmark: [{i}/{len(specs)}] {spec.track}/{spec.site}: {len(spec.events)} events x "
            f"{len(spec.scenarios)} scenarios x {len(spec.seeds)} seed(s) x {len(controllers)} controller(s) = "
            f"{n} runs -> {folder}")
        t0 = time.perf_counter()
        df = run_sweep(controllers, spec.scenarios, spec.events, spec.seeds, folder, workers=workers,
                       backend=backend, cfg_for=cfg_for, progress=progress, plugins=plugins, companions=False,
                       batch_slots=batch_slots,
                       data_info={"data": spec.site, "split": "test" if spec.site != STRESS_SITE else None,
                                  "suite": suite["suite"], "track": spec.track,
                                  "data_version": (suite["sites"].get(spec.site) or suite["stress"])["data_version"],
                                  "stress": spec.site == STRESS_SITE})
        s = df.attrs["summary"]
        say(f"benchmark: {spec.track}/{spec.site}: {s['n_ok']} of {s['n_tasks']} runs finished "
            f"({s['n_resumed']} reused, {s['n_run_now']} run now, {s['n_failed']} failed) in "
            f"{time.perf_counter() - t0:.1f} s")
        out.append({"track": spec.track, "site": spec.site, "folder": spec.folder, "runs": spec.n_runs,
                    "summary": s})
    return out
