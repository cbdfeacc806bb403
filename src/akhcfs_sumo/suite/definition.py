"""A benchmark suite as a file: what it lists, how it is generated, the registry of versions, the installed check.

A suite file (``akhcfs_sumo/suite/<id>.json``) lists every run by a stable id and what the runs need (SUMO release,
configuration digest, each site's events and digests, the stress events); :func:`build_suite` / :func:`write_suite`
generate it, :func:`available_suites` / :func:`load_suite` find it by id and :func:`suite_mismatches` says what the
installation lacks. The file's fields: docs/benchmark.md, section "The suite file (`akhcfs_sumo.suite.definition`)".
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import CATALOGUES, SUITE_DIR
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.stress import first_follower_avoidability, stress_events
from akhcfs_sumo.sweep.tasks import event_digest

FORMAT = "akhcfs-suite/1"
"""Format tag of a suite file."""
DEFAULT_SUITE = "cf-v1"
"""The suite ``akhcfs benchmark`` runs by default."""
SITES = ("i80", "us101", "openacc")
"""The sites of the nominal track, in order (the shipped catalogues)."""
STRESS_SITE = "stress"
"""The site name of the stress track's runs."""
TRACKS = ("nominal", "stress", "robust")
"""The tracks of a suite, in order."""
ROBUST_NOTE = ("empty: filled by the imperfection levels to come (sensor noise, delays, packet loss), "
               "as a new suite version")
"""What the robust track of ``cf-v1`` says about itself."""
SPLIT = "test"
"""The split of every site's catalogue that the nominal track runs."""
N_FOLLOWERS = 4
"""Followers per platoon (the 15 four-follower scenarios)."""
class SuiteError(UserError):
    """A suite cannot be loaded, or does not match what is installed."""


@dataclass(frozen=True)
class Run:
    """One run of a suite: its track, site, event, scenario and seed, and its stable id."""

    track: str
    site: str
    event_id: str
    scenario: str
    seed: int

    @property
    def run_id(self) -> str:
        """``<site>/<event id without 'stress:'>/<scenario>/<seed>``."""
        ev = self.event_id.removeprefix("stress:") if self.site == STRESS_SITE else self.event_id
        return f"{self.site}/{ev}/{self.scenario}/{self.seed}"

    @classmethod
    def parse(cls, track: str, run_id: str) -> Run:
        """The run of a stable id (inverse of :attr:`run_id`)."""
        site, rest = run_id.split("/", 1)
        ev, scenario, seed = rest.rsplit("/", 2)
        return cls(track, site, f"stress:{ev}" if site == STRESS_SITE else ev, scenario, int(seed))


def sumo_version() -> str:
    """The installed libsumo's version (``absent`` without it)."""
    try:
        return metadata.version("libsumo")
    except metadata.PackageNotFoundError:
        return "absent"


def major_minor(version: str) -> str:
    """``1.28`` of ``1.28.0``."""
    return ".".join(version.split(".")[:2])


def default_config() -> Config:
    """The default run configuration (``experiments/default.yaml`` over the code's defaults)."""
    return build_config(None)


def stress_data_version(events: list[Event]) -> str:
    """Digest (16 hex digits) of the stress events' ids and content digests, in order."""
    h = hashlib.sha256()
    for e in events:
        h.update(f"{e.event_id}={event_digest(e)};".encode())
    return h.hexdigest()[:16]


def _event_rows(events: list[Event]) -> list[dict[str, Any]]:
    for e in events:
        if "/" in e.event_id:
            raise SuiteError(f"event id {e.event_id!r} holds a '/': it cannot be part of a run id")
    return [{"id": e.event_id, "digest": event_digest(e)} for e in events]


def build_suite(suite_id: str, seeds: tuple[int, ...] = (0,)) -> dict[str, Any]:
    """The suite ``suite_id`` generated from the shipped catalogues, the stress catalogue and the installation."""
    cfg = default_config()
    scenarios = mixed_scenarios(N_FOLLOWERS)
    sites: dict[str, Any] = {}
    nominal: list[str] = []
    for site in SITES:
        cat = load_data(site)
        events = list(cat.subset(SPLIT))
        folder = CATALOGUES[site]
        sites[site] = {"data": folder.relative_to(folder.parents[1]).as_posix(), "data_version": cat.data_version,
                       "split": SPLIT, "events": _event_rows(events)}
        nominal += [Run("nominal", site, e.event_id, s, seed).run_id for seed in seeds for e in events
                    for s in scenarios]
    st = stress_events(cfg.sim.dt)
    stress_rows = [{**row, "avoidable": first_follower_avoidability(e, N_FOLLOWERS, cfg).avoidable}
                   for row, e in zip(_event_rows(st), st, strict=True)]
    stress = [Run("stress", STRESS_SITE, e.event_id, s, seed).run_id for seed in seeds for e in st
              for s in scenarios]
    return {
        "suite": suite_id, "format": FORMAT,
        "description": "closed-loop car following on recorded leaders in SUMO: every test event of I-80, US-101 and "
                       "OpenACC and every synthetic stress event, behind a four-follower platoon in each of the 15 "
                       "mixed scenarios (H: SUMO's IDM, A: the controller entered)",
        "sumo": sumo_version(), "config_digest": cfg.digest(),
        "config": "experiments/default.yaml over the code's defaults (build_config without a controller)",
        "seeds": list(seeds), "scenarios": scenarios, "n_followers": N_FOLLOWERS,
        "sites": sites,
        "stress": {"data_version": stress_data_version(st), "avoidability": "strict: the first follower from the "
                   "platoon's initial state, full braking from the manoeuvre's onset (akhcfs_sumo.stress)",
                   "events": stress_rows},
        "tracks": {"nominal": {"sites": list(SITES), "runs": nominal},
                   "stress": {"sites": [STRESS_SITE], "runs": stress},
                   "robust": {"sites": [], "runs": [], "note": ROBUST_NOTE}},
    }


def suite_text(suite: dict[str, Any]) -> str:
    """The file text of a suite: indented JSON, each run id and each event on one line (a stable layout)."""
    def dump(obj: Any, indent: int) -> str:
        pad, inner = " " * indent, " " * (indent + 1)
        if isinstance(obj, dict) and obj and not all(isinstance(v, str | int | float | bool) for v in obj.values()):
            items = [f"{inner}{json.dumps(k)}: {dump(v, indent + 1)}" for k, v in obj.items()]
            return "{\n" + ",\n".join(items) + f"\n{pad}}}"
        if isinstance(obj, list) and (len(obj) > 16 or (len(obj) > 1 and any(isinstance(v, dict | list)
                                                                              for v in obj))):
            return "[\n" + ",\n".join(inner + json.dumps(v) for v in obj) + f"\n{pad}]"
        return json.dumps(obj)
    return dump(suite, 0) + "\n"


def available_suites() -> dict[str, Path]:
    """Every shipped suite by id (the registry: one file per version, every version kept)."""
    return {p.stem: p for p in sorted(SUITE_DIR.glob("*.json"))}


def file_digest(path: Path) -> str:
    """sha256 (16 hex digits) of a suite file's bytes."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def load_suite(name: str) -> tuple[dict[str, Any], Path]:
    """A suite by id (shipped) or by the path of a suite file; SuiteError naming the shipped ids otherwise."""
    shipped = available_suites()
    path = shipped.get(name) or Path(name)
    if not path.is_file():
        raise SuiteError(f"no suite {name!r}; shipped suites: {', '.join(shipped) or 'none'} (or give a suite file)")
    try:
        suite = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SuiteError(f"suite file {path} cannot be read ({exc})") from None
    if not isinstance(suite, dict) or suite.get("format") != FORMAT:
        raise SuiteError(f"{path} is not a suite file of format {FORMAT}")
    return suite, path


def write_suite(suite_id: str, folder: Path | None = None) -> Path:
    """Generate suite ``suite_id`` and write ``<folder>/<id>.json`` (default the package folder).

    A shipped id whose file would change is refused: a change is a new version (a new id), the old file stays.
    """
    target = (folder or SUITE_DIR) / f"{suite_id}.json"
    text = suite_text(build_suite(suite_id))
    if target.is_file() and target.read_text() != text:
        raise SuiteError(f"{target} exists and the installation would make it differ: a change is a new suite "
                         "version; give a new id (e.g. the next cf-vN)")
    target.write_text(text)
    return target


def suite_runs(suite: dict[str, Any], track: str) -> list[Run]:
    """The runs of one track of a suite."""
    return [Run.parse(track, r) for r in suite["tracks"][track]["runs"]]


def suite_mismatches(suite: dict[str, Any], tracks: tuple[str, ...]) -> list[str]:
    """What the installation does not match of ``suite`` for ``tracks`` (empty: it runs as the suite says).

    The SUMO major.minor, the default configuration's digest, every site's data version and its split's event
    ids and digests, and the stress catalogue's ids, digests and strict avoidability.
    """
    bad: list[str] = []
    have = sumo_version()
    if major_minor(have) != major_minor(suite["sumo"]):
        bad.append(f"SUMO {have} installed, the suite needs {major_minor(suite['sumo'])}.x")
    cfg = default_config()
    if cfg.digest() != suite["config_digest"]:
        bad.append(f"default configuration digest {cfg.digest()}, the suite needs {suite['config_digest']}")
    sites = {s for t in tracks for s in suite["tracks"][t]["sites"]}
    for site in [s for s in SITES if s in sites]:
        need = suite["sites"][site]
        cat = load_data(site)
        if cat.data_version != need["data_version"]:
            bad.append(f"{site} data version {cat.data_version}, the suite needs {need['data_version']}")
        elif _event_rows(list(cat.subset(need["split"]))) != need["events"]:
            bad.append(f"{site} {need['split']} events differ from the suite's")
    if STRESS_SITE in sites:
        st = stress_events(cfg.sim.dt)
        need_s = suite["stress"]
        if stress_data_version(st) != need_s["data_version"]:
            bad.append(f"stress data version {stress_data_version(st)}, the suite needs {need_s['data_version']}")
        elif [first_follower_avoidability(e, N_FOLLOWERS, cfg).avoidable for e in st] != [
                r["avoidable"] for r in need_s["events"]]:
            bad.append("the stress events' strict avoidability differs from the suite's")
    return bad
