"""What the command modules of :mod:`akhcfs_sumo.cli` share: the provenance name of the shipped data, name checks."""

from __future__ import annotations

import sys

from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import DEFAULT_CATALOGUE

DEFAULT_DATA = str(DEFAULT_CATALOGUE.relative_to(DEFAULT_CATALOGUE.parents[1]))
"""How the shipped catalogue is named in the provenance of a result (``data/catalogue``)."""


def plain_name(name: str | None, option: str = "--name") -> str:
    """``name`` if it is a plain folder name, else a UserError."""
    if not name or any(c in name for c in "/\\") or name.startswith("."):
        raise UserError(f"{option} {name!r}: must be a plain folder name")
    return name


def effective_split(cat: Catalogue, split: str, data: str | None) -> str:
    """The split to run: ``split``, or ``all`` for data without a train/test split (said on stderr)."""
    if cat.split_of or split == "all":
        return split
    print(f"note: {data or DEFAULT_DATA} has no train/test split, so all {len(cat)} events run "
          f"(--split {split} does not apply; --split all says so)", file=sys.stderr)
    return "all"

