"""Locations of the files that ship with the project (network, configs, policy, catalogue) and of the results.

The repository's top-level folders ``sumo_net/``, ``controllers/``, ``experiments/`` and the catalogues
(``data/catalogue/``, ``data/us101/``, ``data/openacc/``) are the canonical sources. A built wheel carries copies
of what a run needs inside the package (``akhcfs_sumo/_resources/``, copied by the build hook in ``setup.py``); an
installed package finds them through :mod:`importlib.resources`.
In a checkout (editable install: no copies are built) the package reads the repository folders.

Results are written to :data:`RESULTS_DIR`: ``experiments/results/`` of the checkout, or ``experiments/results``
under the working directory when installed (never inside site-packages); ``AKHCFS_RESULTS_DIR`` overrides both.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

PACKAGE = "akhcfs_sumo"
RESOURCE_DIR_NAME = "_resources"
"""folder inside the installed package that holds the copies of the repository's resource folders"""


def installed_resources() -> Path | None:
    """The installed copies (``akhcfs_sumo/_resources``), or None in a checkout (where they are not built).

    Only a package installed as files counts (SUMO reads the network from files); a zip import falls back to the
    checkout layout.
    """
    res = resources.files(PACKAGE).joinpath(RESOURCE_DIR_NAME)
    return res if isinstance(res, Path) and res.is_dir() else None


_INSTALLED = installed_resources()
_CHECKOUT_ROOT = Path(__file__).resolve().parents[2]

IN_CHECKOUT = _INSTALLED is None
"""True when the package runs from a checkout (editable install), False when it runs from an installed wheel."""

REPO_ROOT = _CHECKOUT_ROOT if _INSTALLED is None else _INSTALLED
"""The repository root in a checkout; when installed, the folder of the resource copies (same layout below it)."""

SUMO_NET_DIR = Path(os.environ.get("AKHCFS_SUMO_NET", REPO_ROOT / "sumo_net"))
"""Folder with the SUMO network, vehicle types, sumocfg and GUI settings (override: ``AKHCFS_SUMO_NET``)."""

DEFAULT_CATALOGUE = REPO_ROOT / "data" / "catalogue"
"""The shipped event catalogue built from the dev sources (see ``data/catalogue/MANIFEST.json``)."""

US101_CATALOGUE = REPO_ROOT / "data" / "us101"
"""The shipped US-101 catalogue (the paper's site), built from the raw slice (``data/us101/MANIFEST.json``)."""

OPENACC_CATALOGUE = REPO_ROOT / "data" / "openacc"
"""The shipped OpenACC catalogue (real 5-car platoons on the AstaZero track, production ACCs and people; its
recorded followers in ``reference.npz`` / ``followers.csv``; ``docs/openacc.md``)."""

CATALOGUES: dict[str, Path] = {"i80": DEFAULT_CATALOGUE, "us101": US101_CATALOGUE, "openacc": OPENACC_CATALOGUE}
"""Shipped catalogues by name: ``--data i80`` (the default), ``--data us101`` or ``--data openacc`` (``DATA=us101``
in the Makefile)."""

EXPERIMENTS_DIR = REPO_ROOT / "experiments"
"""Experiment configs (``default.yaml``); read-only when installed: results go to :data:`RESULTS_DIR`."""

CONTROLLERS_DIR = REPO_ROOT / "controllers"
"""Controller configs and the shipped trained policy."""

_results_override = os.environ.get("AKHCFS_RESULTS_DIR")
RESULTS_DIR = (Path(_results_override) if _results_override
               else _CHECKOUT_ROOT / "experiments" / "results" if IN_CHECKOUT
               else Path("experiments") / "results")
"""Where results are written by default (``<RESULTS_DIR>/<name>/``): the checkout's ``experiments/results``, or
``experiments/results`` relative to the working directory when installed; override: ``AKHCFS_RESULTS_DIR``."""

DEFAULT_SHARED = _CHECKOUT_ROOT.parent / "shared" if IN_CHECKOUT else Path("..") / "shared"
"""Where the dev sources live on a development machine (``../shared`` of the checkout, or of the working directory
when installed); absent elsewhere."""


def repo_relative(arg: str) -> str:
    """A path as recorded: inside the repository, relative to its root (no machine's path); else as given."""
    p = Path(arg)
    if p.is_absolute() and p.resolve().is_relative_to(REPO_ROOT):
        return str(p.resolve().relative_to(REPO_ROOT))
    return arg
