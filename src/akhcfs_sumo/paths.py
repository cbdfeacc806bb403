"""Where the shipped files (:data:`akhcfs_sumo.resources.RESOURCES`) and the results are.

In a checkout (editable install) each resource is its repository folder; a built wheel carries copies inside the
package (written by ``setup.py``), found through :mod:`importlib.resources`. Results go to :data:`RESULTS_DIR`
(never inside site-packages).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from akhcfs_sumo.resources import COPIES_DIR, RESOURCES

PACKAGE = "akhcfs_sumo"


def installed_copies() -> Path | None:
    """The installed copies (``akhcfs_sumo/_resources``), or None in a checkout (where they are not built).

    Only a package installed as files counts (SUMO reads the network from files); a zip import falls back to the
    checkout layout.
    """
    res = resources.files(PACKAGE).joinpath(COPIES_DIR)
    return res if isinstance(res, Path) and res.is_dir() else None


_INSTALLED = installed_copies()
_CHECKOUT_ROOT = Path(__file__).resolve().parents[2]

IN_CHECKOUT = _INSTALLED is None
"""True when the package runs from a checkout (editable install), False when it runs from an installed wheel."""

REPO_ROOT = _CHECKOUT_ROOT if _INSTALLED is None else _INSTALLED
"""The repository root in a checkout; when installed, the folder of the resource copies (same layout below it)."""


def resource_dir(name: str) -> Path:
    """Folder of the shipped resource ``name`` (a key of :data:`~akhcfs_sumo.resources.RESOURCES`)."""
    res = RESOURCES[name]
    if IN_CHECKOUT:
        return _CHECKOUT_ROOT / res.source
    return Path(str(resources.files(PACKAGE).joinpath(res.installed)))


SUMO_NET_DIR = Path(os.environ.get("AKHCFS_SUMO_NET", resource_dir("sumo_net")))
"""Folder with the SUMO network, vehicle types, sumocfg and GUI settings (override: ``AKHCFS_SUMO_NET``)."""

DEFAULT_CATALOGUE = resource_dir("catalogue_i80")
"""The shipped event catalogue built from the dev sources (see ``data/catalogue/MANIFEST.json``)."""

US101_CATALOGUE = resource_dir("catalogue_us101")
"""The shipped US-101 catalogue (the paper's site), built from the raw slice (``data/us101/MANIFEST.json``)."""

OPENACC_CATALOGUE = resource_dir("catalogue_openacc")
"""The shipped OpenACC catalogue (real 5-car platoons on the AstaZero track, production ACCs and people; its
recorded followers in ``reference.npz`` / ``followers.csv``; ``docs/openacc.md``)."""

CATALOGUES: dict[str, Path] = {"i80": DEFAULT_CATALOGUE, "us101": US101_CATALOGUE, "openacc": OPENACC_CATALOGUE}
"""Shipped catalogues by name: ``--data i80`` (the default), ``--data us101`` or ``--data openacc`` (``DATA=us101``
in the Makefile)."""

EXPERIMENTS_DIR = resource_dir("experiments")
"""Experiment configs (``default.yaml``); read-only when installed: results go to :data:`RESULTS_DIR`."""

CONTROLLERS_DIR = resource_dir("controllers")
"""Controller configs and the shipped trained policy."""

SUITE_DIR = resource_dir("suite")
"""The benchmark's suite files (one per version)."""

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
