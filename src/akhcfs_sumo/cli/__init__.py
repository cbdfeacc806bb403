"""The ``akhcfs`` command line. Every subcommand has ``--help``; bad input exits with status 2 and one line.

This module holds the parser (:func:`build_parser`, argparse and the light :mod:`akhcfs_sumo.paths` only) and
:func:`main`; :data:`COMMANDS` names the module that implements each command, imported only when that command runs,
so that ``akhcfs --help``, a bad-input error and every spawned sweep worker start fast. The commands, what each
loads and why the parser uses constants: docs/architecture.md, section "The command line (`akhcfs_sumo.cli`)".
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import zipfile
from collections.abc import Callable
from typing import Any

from akhcfs_sumo.errors import Terminated, UserError
from akhcfs_sumo.paths import CONTROLLERS_DIR, DEFAULT_SHARED

BATCH_SLOTS = 32
"""default of ``--batch`` (:data:`akhcfs_sumo.sim.batch.DEFAULT_SLOTS`, checked by ``tests/test_cli.py``)"""

COMMANDS: dict[str, str] = {
    "experiment": "akhcfs_sumo.cli.experiment:run",
    "compare": "akhcfs_sumo.cli.experiment:compare",
    "evaluate": "akhcfs_sumo.cli.evaluate:run",
    "report": "akhcfs_sumo.cli.report:run",
    "sites": "akhcfs_sumo.cli.report:sites",
    "realism": "akhcfs_sumo.cli.realism:run",
    "gui": "akhcfs_sumo.cli.gui:run",
    "plot": "akhcfs_sumo.cli.plot:run",
    "data": "akhcfs_sumo.cli.data:run",
    "train": "akhcfs_sumo.cli.train:run",
    "bench": "akhcfs_sumo.cli.bench:run",
    "scenarios": "akhcfs_sumo.cli.scenarios:run",
    "export-policy": "akhcfs_sumo.cli.export:run",
    "study": "akhcfs_sumo.cli.study:run",
    "benchmark": "akhcfs_sumo.cli.benchmark:run",
}
"""Each subcommand -> ``module:function`` that implements it (``function(args) -> int``), imported when it runs."""

SWEEP_BACKENDS = ("process", "ray")
"""The choices of ``akhcfs evaluate --backend`` (= :data:`akhcfs_sumo.sweep.BACKENDS`, without importing it)."""


def load_command(name: str) -> Callable[[argparse.Namespace], int]:
    """The function that implements subcommand ``name`` (its module imported now); KeyError if there is none."""
    module, _, func = COMMANDS[name].partition(":")
    impl: Callable[[argparse.Namespace], int] = getattr(importlib.import_module(module), func)
    return impl


class Command:
    """A subcommand's ``func`` as the parser sets it: calling it loads the command's module and runs it."""

    def __init__(self, name: str) -> None:
        if name not in COMMANDS:
            raise KeyError(f"no command {name!r} in COMMANDS")
        self.name = name

    def __call__(self, args: argparse.Namespace) -> int:
        """Run the command on parsed arguments; its exit status."""
        return int(load_command(self.name)(args) or 0)

    def __repr__(self) -> str:
        return f"Command({self.name!r})"


def policy_override(path: str) -> str:
    """The ``--set`` override that ``--policy PATH`` stands for: the file, of whatever network size it holds."""
    return "policy=" + json.dumps({"path": os.path.expanduser(path), "actor_hidden": []})


def is_sb3_zip(path: str) -> bool:
    """Whether ``path`` is a saved Stable-Baselines3 model (a zip with ``data`` and ``policy.pth`` at its top)."""
    try:
        with zipfile.ZipFile(path) as z:
            return {"data", "policy.pth"} <= set(z.namelist())
    except (OSError, zipfile.BadZipFile):
        return False


class PolicyAction(argparse.Action):
    """``--policy FILE``: sets ``args.policy`` and adds :func:`policy_override` to ``args.overrides``.

    So the file reaches ``cfg.policy.path`` wherever the command builds its configuration (and is recorded with
    the configuration in run.json / sweep.json); a missing or bad file is the policy loader's CheckpointError.
    """

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        """Record the file and its override (a copy of the list: the parser's default list stays empty)."""
        path = str(values)
        if not path.strip():
            parser.error(f"argument {option_string}: expected a policy file")
        if is_sb3_zip(path):
            parser.error(f"argument {option_string}: {path} is a Stable-Baselines3 model; convert it first: "
                         f"akhcfs export-policy {path} --out policy.pt (then {option_string} policy.pt)")
        setattr(namespace, self.dest, path)
        namespace.overrides = [*(getattr(namespace, "overrides", None) or []), policy_override(path)]


def _add_policy(p: argparse.ArgumentParser) -> None:
    p.add_argument("--policy", action=PolicyAction, default=None, metavar="FILE",
                   help="the TD3 actor of td3, hcfs and akhcfs (a policy file: `make train`, `akhcfs export-policy`; "
                        "default controllers/td3_policy.pt); any network size; = --set policy.path=FILE")


class DataPath(str):
    """``--data PATH`` given with ``--split-implausible`` or ``--reconstruct``: the path and how to read it.

    Every command loads its events with :func:`akhcfs_sumo.data.build.load_data` (``args.data``), which reads the
    ``on_implausible`` and ``reconstruct`` attributes of the path it is given; :func:`main` turns ``args.data`` into
    this when the command line has either option.
    """

    on_implausible: str = "refuse"
    reconstruct: str | None = None

    def __new__(cls, path: str, on_implausible: str = "refuse", reconstruct: str | None = None) -> DataPath:
        """The path ``path``, remembering the two reading options."""
        obj = super().__new__(cls, path)
        obj.on_implausible, obj.reconstruct = on_implausible, reconstruct
        return obj


CATALOGUE_NAMES = ("i80", "us101", "openacc")
"""the shipped catalogues' names (``--data us101``, ``--data openacc``; :data:`akhcfs_sumo.paths.CATALOGUES`)"""

RECONSTRUCT_METHODS = ("emd-butterworth", "butterworth", "none")
"""``--reconstruct`` choices (checked against :data:`akhcfs_sumo.data.reconstruction.METHODS` by the tests)"""


SPLIT_IMPLAUSIBLE_HELP = ("split an event at physically implausible steps (position jumps, speed spikes, ...) instead "
                          "of refusing it: pieces <id>#p0, #p1, ... with x from 0; pieces shorter than 20 s dropped "
                          "and counted on stderr (docs/data_format.md)")


def _add_data(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--data PATH`` and ``--split-implausible``."""
    p.add_argument("--data", default=None, metavar="PATH", help=help_text)
    p.add_argument("--split-implausible", action="store_true", help=SPLIT_IMPLAUSIBLE_HELP)
    p.add_argument("--reconstruct", choices=RECONSTRUCT_METHODS, default=None,
                   help="an original NGSIM file's trajectory reconstruction before the events are cut: "
                        "emd-butterworth (the paper's, Dong et al. 2021), butterworth (low-pass only) or none "
                        "(default: none, the rows as recorded); catalogues are already reconstructed")


def _add_common(p: argparse.ArgumentParser) -> None:
    _add_data(p, "events: a catalogue folder, an original NGSIM trajectory file (feet) or an SI per-event CSV "
                 "(docs/data_format.md); default: the shipped catalogue")
    p.add_argument("--config", default=None, metavar="YAML", help="extra YAML config merged over the defaults")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key, e.g. --set reward.x_max=80 (repeatable)")
    p.add_argument("--seed", type=int, default=None, help="seed of the run (default 0; recorded with every result)")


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
    e.add_argument("--batch", type=int, default=BATCH_SLOTS, metavar="B",
                   help=f"runs each worker steps together in one SUMO simulation, 1-64 (default {BATCH_SLOTS}; "
                        "1: every run alone; results are the same)")
    e.add_argument("--run-timeout", type=float, default=600.0, metavar="S",
                   help="record a run as failed when it makes no progress for S seconds and go on (0: never)")
    e.add_argument("--backend", choices=SWEEP_BACKENDS, default="process",
                   help="process (multiprocessing) or ray (joins RAY_ADDRESS when set, else a local Ray)")
    e.add_argument("--stress", action="store_true", help="also run the synthetic stress events (akhcfs_sumo.stress)")
    e.add_argument("--stress-only", action="store_true", help="run only the stress events")
    e.add_argument("--name", default=None,
                   help="results folder name (default 'evaluation', plus suffixes saying any other scope: "
                        "evaluation_3ev for --events 3, ...; docs/sweep.md)")
    e.add_argument("--out", default=None, help="results folder (default experiments/results/<name>)")
    e.add_argument("--force", action="store_true",
                   help="replace the runs of the folder even if it holds another scope (they are deleted)")
    e.add_argument("--dry-run", action="store_true",
                   help="print the plan (runs, how many are done already, the folder, the scope) and exit")
    e.add_argument("--max-steps", type=int, default=None, help="stop every run after N steps (smoke tests)")
    e.add_argument("--no-energy", action="store_true",
                   help="do not read SUMO's fuel and CO2 (the energy metrics are left empty; every other number is "
                        "the same; a CACC or TD3 sweep runs about 1.4-1.6x faster batched)")
    e.add_argument("--max-tasks-per-child", type=int, default=1000, help="recycle a worker after N runs (0: never)")
    e.add_argument("--no-retry-failed", action="store_true", help="do not retry runs an earlier sweep recorded "
                                                                   "as failed")
    e.add_argument("--no-cases", action="store_true", help="skip the collision companion windows (Fig. 12)")
    e.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                   help="import this module here and in every worker (e.g. one registering a controller)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_data(e, "events: a catalogue folder or data file (default: the shipped catalogue)")
    e.add_argument("--config", default=None, metavar="YAML", help="extra YAML config merged over the defaults")
    e.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config key for every controller (repeatable)")
    _add_policy(e)
    e.set_defaults(func=Command("evaluate"))
    return e


def add_study_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``study`` subcommand (``akhcfs study``, docs/study.md)."""
    st: argparse.ArgumentParser = sub.add_parser(
        "study", help="a spectrum of TD3 policies and whether HCFS / AK-HCFS rescue them (resumable)",
        description="Train TD3 with every seed (and once with policy_delay 500), keep the best held-back, a middle "
                    "and the last policy of each, run td3, hcfs and akhcfs with every one on all test events x 15 "
                    "scenarios (plus CACC and the literal CACC), and write study.md, spectrum.csv, rescue.csv, "
                    "the figure and study.json. Stable-Baselines3's TD3 trains beside it on every seed as a peer "
                    "(sb3_s<seed>, TD3 alone with its policies; peer.csv). Rerun the same command to continue an "
                    "interrupted study.")
    st.add_argument("--out", default=None, metavar="DIR",
                    help="study folder (default experiments/results/study, with --quick .../study_quick)")
    st.add_argument("--seeds", default=None, help="training seeds: 0-4 (default; --quick: 0-1), 0,1,2, ...")
    st.add_argument("--delay-seed", type=int, default=None, metavar="S",
                    help="seed of the policy_delay 500 training (default: the first seed)")
    st.add_argument("--steps", type=int, default=None, metavar="N",
                    help="AV transitions per training (default: controllers/td3.yaml's total_steps)")
    st.add_argument("--quick", action="store_true",
                    help="a tiny study for tests and CI (3000 transitions, 3 test events x 3 scenarios)")
    st.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                    help="trainings side by side, and the sweeps' worker processes")
    st.add_argument("--backend", choices=SWEEP_BACKENDS, default="process",
                    help="the sweeps' backend: process (multiprocessing) or ray")
    st.add_argument("--batch", type=int, default=BATCH_SLOTS, metavar="B",
                    help=f"runs each sweep worker steps together in one SUMO simulation (default {BATCH_SLOTS})")
    st.add_argument("--no-peer", action="store_true",
                    help="leave out the Stable-Baselines3 peer (sb3_s<seed> trainings, their sweeps and peer.csv)")
    st.add_argument("--peer-hybrids", action="store_true",
                    help="run HCFS and AK-HCFS with the peer's policies too (default: TD3 alone with them)")
    st.add_argument("--no-energy", action="store_true",
                    help="the sweeps read no fuel and CO2 (the study uses no energy metric; part of the scope)")
    st.add_argument("--diagnose", action="store_true",
                    help="only trace why AK-HCFS fails with a finished study's policy_delay-500 policies: decision "
                         "traces before its contacts against a rescued reference, into <study>/diagnosis/")
    st.add_argument("--extension", action="store_true",
                    help="only run the project's extension AK-HCFS+SF with every project policy of a finished study "
                         "and compare it with AK-HCFS and TD3 alone, into <study>/extension/ (resumable)")
    st.add_argument("--policies", default=None, metavar="NAMES",
                    help="with --extension: only these policies (comma-separated, e.g. d500_best,d500_mid)")
    st.add_argument("--no-progress", action="store_true", help="no progress bars (the phase lines stay)")
    st.set_defaults(func=Command("study"))
    return st


def add_realism_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``realism`` subcommand (``akhcfs realism``): the models in the place of the real followers."""
    r: argparse.ArgumentParser = sub.add_parser(
        "realism", help="how real is the simulation: SUMO's IDM and the controllers in the place of real followers",
        description="Replays every event of a catalogue with recorded followers (default the OpenACC one): each "
                    "real follower replaced by SUMO's IDM (Table 1) and by each controller, behind its real "
                    "predecessor and from its real state, and whole platoons of each model behind the real leader; "
                    "writes realism.md, realism.png, pairs.csv and platoons.csv (docs/openacc.md).")
    r.add_argument("--data", default="openacc", metavar="PATH",
                   help="a catalogue with reference.npz and followers.csv (default openacc: data/openacc)")
    r.add_argument("--controllers", default="cacc",
                   help="comma list of AV controllers replayed besides the IDM (default cacc; with cacc also CACC "
                        "at the real follower's time gap)")
    r.add_argument("--events", type=int, default=None, metavar="N", help="only the first N events (a quick look)")
    r.add_argument("--out", default=None, metavar="DIR",
                   help="folder to write (default experiments/results/realism)")
    r.set_defaults(func=Command("realism"))
    return r


def add_benchmark_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``benchmark`` subcommand (``akhcfs benchmark``, docs/benchmark.md)."""
    bm: argparse.ArgumentParser = sub.add_parser(
        "benchmark", help="score a controller on a versioned suite (cf-v1): its runs, then card.json and card.md",
        description="Runs the suite's runs (tracks nominal: the test events of I-80, US-101 and OpenACC; stress: the "
                    "stress events; x 15 scenarios) of a controller and of the reference beside it, one resumable "
                    "sweep folder per track and site under <out>/<suite>/<name>/, and writes the score card there. "
                    "A suite whose data versions, SUMO major.minor or configuration digest differ from the "
                    "installation is refused (--off-suite: run and mark the card).")
    bm.add_argument("--controller", default=None, metavar="NAME", help="the controller entered (a registered name)")
    bm.add_argument("--suite", default="cf-v1", metavar="ID", help="a shipped suite id or a suite file (default cf-v1)")
    bm.add_argument("--tracks", default=None, help="comma list of tracks (default: every track with runs)")
    bm.add_argument("--events", type=int, default=None, metavar="N",
                    help="only the first N events of every site (a smoke subset; the card says partial)")
    bm.add_argument("--scenarios", default=None, help="only these of the suite's scenarios (comma list; partial)")
    bm.add_argument("--reference", default="cacc", metavar="NAME",
                    help="the paired reference controller (default cacc; none: no reference)")
    bm.add_argument("--name", default=None, help="the entry's folder and card name (default the controller's)")
    bm.add_argument("--out", default=None, metavar="DIR", help="benchmarks folder (default experiments/results/"
                                                               "benchmark)")
    bm.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    bm.add_argument("--backend", choices=SWEEP_BACKENDS, default="process", help="process (multiprocessing) or ray")
    bm.add_argument("--batch", type=int, default=BATCH_SLOTS, metavar="B",
                    help=f"runs each worker steps together in one SUMO simulation (default {BATCH_SLOTS})")
    bm.add_argument("--plugin", action="append", default=[], metavar="MODULE",
                    help="import this module here and in every worker (e.g. one registering a controller)")
    bm.add_argument("--off-suite", action="store_true",
                    help="run even where the installation does not match the suite; the card is marked off-suite")
    bm.add_argument("--make-suite", default=None, metavar="ID",
                    help="only generate suite ID from the installation into the package's suite folder, or --out "
                         "(a new version; an existing id that would change is refused)")
    bm.add_argument("--no-progress", action="store_true", help="no progress bars")
    _add_policy(bm)
    bm.set_defaults(func=Command("benchmark"), overrides=[])
    return bm


SITE_SWEEPS = ("evaluation", "evaluation_us101", "evaluation_openacc")
"""the evaluations of the three shipped sites (I-80, US-101, OpenACC), the default of ``akhcfs sites --names``"""


def add_sites_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``sites`` subcommand (``akhcfs sites``): evaluations of two or more catalogues side by side."""
    si: argparse.ArgumentParser = sub.add_parser(
        "sites", help="two or more evaluations side by side (I-80, US-101, OpenACC): collisions, TTC, jerk, speed",
        description="One markdown page comparing the recorded-event runs of evaluation sweeps (each folder "
                    "experiments/results/<name>): events and leader speeds per site, and per controller the "
                    "collisions and AV metrics with 95 % bootstrap intervals over each site's events.")
    si.add_argument("--names", default=None,
                    help=f"comma list of sweep names (default {','.join(SITE_SWEEPS)}: the three sites; a default "
                         "sweep not run yet is left out with a note)")
    si.add_argument("--out", default=None, metavar="FILE", help="where to write (default experiments/results/sites.md)")
    si.set_defaults(func=Command("sites"))
    return si


def add_report_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``report`` subcommand to an argparse subparsers object (``akhcfs report``)."""
    r: argparse.ArgumentParser = sub.add_parser(
        "report", help="the paper's tables and figures from an evaluation sweep (report.md + PNGs)",
        description="Build report.md and figures/*.png from an `akhcfs evaluate` results folder.")
    r.add_argument("--name", default="evaluation", help="sweep name (experiments/results/<name>)")
    r.add_argument("--results", default=None, metavar="DIR", help="sweep folder (default experiments/results/<name>)")
    r.add_argument("--out", default=None, metavar="DIR", help="where to write (default: the sweep folder)")
    r.set_defaults(func=Command("report"))
    return r


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``akhcfs`` (imports no command: each subcommand's ``func`` is a :class:`Command`)."""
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
    e.add_argument("--name", default=None,
                   help="results folder name (default <controller>_<scenario>, plus suffixes saying any other "
                        "scope: cacc_HAAA_3ev for --events 3, cacc_HAAA_mine for --data mine.csv, ...; README)")
    e.add_argument("--out", default=None, help="results folder (default experiments/results/<name>)")
    e.add_argument("--force", action="store_true",
                   help="replace the runs of the folder even if it holds another scope (they are deleted)")
    e.add_argument("--dry-run", action="store_true",
                   help="print the plan (runs, how many are done already, the folder, the scope) and exit")
    e.add_argument("--controller-set", action="append", default=[], metavar="KEY=VALUE",
                   help="controller option, e.g. --controller-set horizon=20 for akhcfs (repeatable)")
    e.add_argument("--batch", type=int, default=BATCH_SLOTS, metavar="B",
                   help=f"runs stepped together in one SUMO simulation, 1-64 (default {BATCH_SLOTS}; 1: every run "
                        "alone; results are the same)")
    e.add_argument("--plots", nargs="?", type=int, const=-1, default=None, metavar="N",
                   help="also draw every run (--plots N: the first N) as akhcfs plot does, to "
                        "<out>/plots/<scenario>_<event>.png (each run runs again alone to be drawn)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_common(e)
    _add_policy(e)
    e.set_defaults(func=Command("experiment"))

    g = sub.add_parser("gui", help="open sumo-gui on one run", description="Run one event in sumo-gui (libsumo "
                                                                           "drives it); optional screenshot.")
    g.add_argument("--scenario", default="HAAA", help="H/A string")
    g.add_argument("--event", default=None, help="event id (default: the first test event)")
    g.add_argument("--controller", default="cacc", help="controller name")
    g.add_argument("--steps", type=int, default=None, help="stop after N steps")
    g.add_argument("--delay", type=int, default=20, help="sumo-gui delay per step [ms]")
    g.add_argument("--screenshot", default=None, metavar="PNG", help="write a screenshot of the view at the end")
    g.add_argument("--fcd", default=None, metavar="XML", help="also write SUMO's FCD output (every vehicle's "
                                                               "position and speed per step) to this file")
    _add_common(g)
    _add_policy(g)
    g.set_defaults(func=Command("gui"))

    pl = sub.add_parser("plot", help="draw one run to PNG: speed, gap, acceleration, jerk (and H of the hybrids)",
                        description="Run one event headless (SUMO by default) and draw every vehicle's speed, gap "
                                    "to its predecessor, acceleration and jerk over time, plus the blend weight H "
                                    "for hcfs / akhcfs; --csv also writes the per-step trajectory, --from-csv "
                                    "draws a saved one without running.")
    pl.add_argument("--scenario", default=None, help="H/A string (default HAAA)")
    pl.add_argument("--controller", default=None, help="controller name (default cacc)")
    pl.add_argument("--event", default=None, help="event id (default: the first test event; `akhcfs data events` "
                                                   "lists them)")
    pl.add_argument("--steps", type=int, default=None, help="stop after N steps (default: the whole event)")
    pl.add_argument("--backend", default=None, help="sumo (default: headless libsumo) or model (the platoon model)")
    pl.add_argument("--out", required=True, metavar="PNG", help="the picture to write (.png)")
    pl.add_argument("--csv", default=None, metavar="FILE",
                    help="also write the per-step trajectory here (.csv, or .parquet with pyarrow)")
    pl.add_argument("--fcd", default=None, metavar="XML",
                    help="also write SUMO's FCD output (every vehicle's position, speed and acceleration per step) "
                         "to this file (SUMO backend)")
    pl.add_argument("--from-csv", default=None, metavar="FILE",
                    help="draw a trajectory written by --csv instead of running")
    pl.add_argument("--title", default=None, help="title of the picture (default: controller, scenario, event)")
    pl.add_argument("--dpi", type=int, default=90, help="resolution of the PNG (default 90)")
    _add_common(pl)
    _add_policy(pl)
    pl.set_defaults(func=Command("plot"))

    d = sub.add_parser("data", help="build, describe or list event catalogues")
    dsub = d.add_subparsers(dest="data_cmd", required=True, metavar="ACTION")
    b = dsub.add_parser("build", help="rebuild the shipped catalogues (I-80, US-101, OpenACC) from the dev sources in "
                                      "../shared")
    b.add_argument("--shared", default=str(DEFAULT_SHARED),
                   help="folder holding data/ngsim/ and data/openacc_astazero/ (default ../shared)")
    b.add_argument("--catalogue", choices=("all", *CATALOGUE_NAMES), default="all",
                   help="which shipped catalogue to build (default all: data/catalogue, data/us101 and "
                        "data/openacc)")
    b.add_argument("--out", default=None, help="catalogue folder to write (with one --catalogue; default: the "
                                               "shipped folder)")
    b.add_argument("--seed", type=int, default=0, help="seed of the train/test split")
    b.set_defaults(func=Command("data"))
    i = dsub.add_parser("info", help="describe a catalogue or data file")
    _add_data(i, "catalogue folder or data file (default shipped)")
    i.set_defaults(func=Command("data"))
    ev = dsub.add_parser("events", help="list the events (id, source, split, duration, speeds), with filters",
                         description="One row per event: id, source (the NGSIM reconstruction it comes from), "
                                     "split, duration [s], samples, travel [m] and the leader's mean/min/max "
                                     "speed [m/s].")
    _add_data(ev, "catalogue folder or data file (default shipped)")
    ev.add_argument("--split", default="all", help="train, test or all (default)")
    ev.add_argument("--min-duration", type=float, default=None, metavar="S", help="only events of at least S s")
    ev.add_argument("--source", default=None, metavar="NAME", help="only events of this source (comma list)")
    ev.add_argument("--format", choices=("table", "csv"), default="table", help="stdout as a table or as CSV")
    ev.add_argument("--csv", default=None, metavar="FILE", help="also write the list to this CSV file")
    ev.set_defaults(func=Command("data"))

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
    t.set_defaults(func=Command("train"))

    c = sub.add_parser("compare", help="compare controllers from experiment result folders")
    c.add_argument("results", nargs="+", help="experiment result folders (each with results.csv)")
    c.add_argument("--out", default=None, metavar="MD", help="also write the table here")
    c.add_argument("--title", default="", help="heading written above the table")
    c.set_defaults(func=Command("compare"))

    s = sub.add_parser("scenarios", help="list the mixed scenarios")
    s.add_argument("--followers", type=int, default=4, help="3 or 4")
    s.set_defaults(func=Command("scenarios"))

    x = sub.add_parser("export-policy", help="write an actor trained elsewhere (SB3, torch) as a policy file",
                       description="Convert a Stable-Baselines3 model (.zip: TD3, DDPG, SAC, TQC; read without "
                                   "unpickling), a TD3 checkpoint of this package (TD3Agent.save, `akhcfs train`'s "
                                   "checkpoint.pt) or a torch state_dict of an MLP (Linear layers; give "
                                   "--activation) into the policy file of td3 / hcfs / akhcfs; run it with "
                                   "`akhcfs experiment --policy FILE` (docs/gymnasium.md).")
    x.add_argument("source", metavar="MODEL", help="SB3 .zip, TD3 checkpoint .pt, or state_dict .pt")
    x.add_argument("--out", required=True, metavar="PT", help="the policy file to write")
    x.add_argument("--obs", choices=("normalised", "raw"), default="normalised",
                   help="what the agent saw: the env's default observation, state / OBS_SCALE (default), or the "
                        "raw Eq. (6) state (CarFollowingEnv(normalise=False))")
    x.add_argument("--activation", choices=("tanh", "relu"), default=None,
                   help="hidden activation of a state_dict MLP (its file does not say)")
    x.add_argument("--act-bound", type=float, default=None, metavar="A",
                   help="a state_dict MLP's output is A * tanh (SB3 convention: tanh mapped onto [-A, A]); default "
                        "av.a_bound of the configuration (3 m/s^2)")
    x.add_argument("--force", action="store_true", help="replace --out if it exists")
    x.set_defaults(func=Command("export-policy"))

    add_evaluate_parser(sub)
    add_report_parser(sub)
    add_sites_parser(sub)
    add_realism_parser(sub)
    add_study_parser(sub)
    add_benchmark_parser(sub)

    bn = sub.add_parser("bench", help="run the benchmarks (writes benchmarks/results.json and RESULTS.md)")
    bn.add_argument("--quick", action="store_true",
                    help="short version (for CI smoke; needs --out: its figures are not comparable with a full run)")
    bn.add_argument("--out", default=None, help="output folder (default benchmarks/; required with --quick)")
    bn.add_argument("--skip-sb3", action="store_true",
                    help="leave out the TD3 vs Stable-Baselines3 comparison (needs the sb3 extra)")
    bn.set_defaults(func=Command("bench"))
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
    split_bad, rec = getattr(args, "split_implausible", False), getattr(args, "reconstruct", None)
    if (split_bad or rec) and getattr(args, "data", None) is not None:
        args.data = DataPath(args.data, "split" if split_bad else "refuse", None if rec == "none" else rec)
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
