"""A finished study read back for the analyses that follow it: its record, its catalogue, its distinct policies."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from akhcfs_sumo.data.build import load_data
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.provenance import check_clean_for_committed
from akhcfs_sumo.study.plan import PROJECT_AGENT


def finished_study(study_dir: Path, writes: str) -> tuple[dict[str, Any], Catalogue]:
    """The ``study.json`` of a complete study and the catalogue it ran on; UserError otherwise.

    ``writes`` is the sub-folder the caller will write (refused for a committed folder from a dirty code version).
    """
    if not (study_dir / "study.json").is_file():
        raise UserError(f"{study_dir / 'study.json'} does not exist: run `akhcfs study` for this folder first")
    info = json.loads((study_dir / "study.json").read_text())
    if info.get("status") != "complete":
        raise UserError(f"the study in {study_dir} is not complete (status {info.get('status')!r}): finish it first")
    check_clean_for_committed(study_dir / writes, writes)
    cat = load_data(None)
    if cat.data_version != info.get("data_version"):
        raise UserError(f"the catalogue's data version {cat.data_version} is not the study's "
                        f"{info.get('data_version')}")
    return info, cat


def project_policies(info: dict[str, Any]) -> list[dict[str, Any]]:
    """The distinct policies of the project's agent in a study's ``study.json`` (no peer, no duplicate weights)."""
    return [p for p in info.get("policies", []) if p.get("agent", PROJECT_AGENT) == PROJECT_AGENT
            and not p.get("same_as")]
