"""The files that ship with the package (network, controller configs and policy, default config, catalogues, suite).

:data:`RESOURCES` is the one list of them: :mod:`akhcfs_sumo.paths` reads it to find each folder, and ``setup.py``
(which loads this file by its path, without importing the package) to copy the files into the wheel and the sdist.
The module imports nothing but the standard library, so that the build can read it.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

COPIES_DIR = "_resources"
"""Folder inside the installed package that holds the copies of the checkout's top-level resource folders."""


class Resource(NamedTuple):
    """One shipped folder: where it is in a checkout, where it is in the installed package, which files ship."""

    source: str
    """Folder relative to the checkout's root."""
    installed: str
    """Folder relative to the installed package (``akhcfs_sumo/``)."""
    patterns: tuple[str, ...]
    """Glob patterns of the shipped files in that folder (each must match at least one file)."""


def _copied(source: str, *patterns: str) -> Resource:
    """A checkout folder outside the package, copied to ``_resources/<source>`` (the checkout's layout below it)."""
    return Resource(source, f"{COPIES_DIR}/{source}", patterns)


PACKAGE_DIR = "src/akhcfs_sumo"
"""The package's folder relative to the checkout's root."""

RESOURCES: dict[str, Resource] = {
    # the network (sources and built net), routes, vehicle types, sumocfg, GUI view
    "sumo_net": _copied("sumo_net", "*.xml", "*.sumocfg", "*.netccfg"),
    # controller configs and the shipped policy (not the training log, record or learning curve)
    "controllers": _copied("controllers", "*.yaml", "td3_policy.pt"),
    # the default configuration (not the committed results or the experiment scripts)
    "experiments": _copied("experiments", "default.yaml"),
    # the shipped event catalogues, each with its manifest and split
    "catalogue_i80": _copied("data/catalogue", "*.csv", "*.npz", "*.json"),
    "catalogue_us101": _copied("data/us101", "*.csv", "*.npz", "*.json"),
    "catalogue_openacc": _copied("data/openacc", "*.csv", "*.npz", "*.json"),
    # the benchmark's suite files (every version), already inside the package
    "suite": Resource(f"{PACKAGE_DIR}/suite", "suite", ("*.json",)),
}
"""Every shipped resource by name."""


class ShippedFile(NamedTuple):
    """One file of a resource."""

    path: Path
    """The file in the source tree."""
    source: str
    """Its path relative to the checkout's root (in the sdist)."""
    installed: str
    """Its path relative to the installed package (in the wheel)."""


def shipped_files(root: Path) -> list[ShippedFile]:
    """Every file of every resource under the checkout (or unpacked sdist) ``root``.

    Raises:
        FileNotFoundError: a pattern matches no file (a resource of the wheel is missing).
    """
    out: list[ShippedFile] = []
    for res in RESOURCES.values():
        for pattern in res.patterns:
            found = sorted(p for p in (root / res.source).glob(pattern) if p.is_file())
            if not found:
                raise FileNotFoundError(f"{root / res.source}: no file matches {pattern!r} (a resource of the wheel)")
            out.extend(ShippedFile(p, f"{res.source}/{p.name}", f"{res.installed}/{p.name}") for p in found)
    return out
