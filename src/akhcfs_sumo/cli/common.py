"""What the command modules of :mod:`akhcfs_sumo.cli` share: the provenance name of the shipped data, name checks."""

from __future__ import annotations

from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE

DEFAULT_DATA = str(DEFAULT_CATALOGUE.relative_to(DEFAULT_CATALOGUE.parents[1]))
"""How the shipped catalogue is named in the provenance of a result (``data/catalogue``)."""


def plain_name(name: str | None, option: str = "--name") -> str:
    """``name`` if it is a plain folder name, else a UserError."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise UserError(f"{option} {name!r}: must be a plain folder name")
    return name
