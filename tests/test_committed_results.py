"""A dirty code version never writes into a folder of committed results (they must reproduce from their version)."""

from __future__ import annotations

from pathlib import Path

import pytest

from akhcfs_sumo import provenance
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import IN_CHECKOUT, REPO_ROOT
from akhcfs_sumo.sweep.folder import claim_folder
from akhcfs_sumo.sweep.scope import Scope

COMMITTED = REPO_ROOT / "experiments" / "results" / "evaluation"


@pytest.mark.skipif(not IN_CHECKOUT or provenance.committed_files_under(COMMITTED) == 0,
                    reason="needs a git checkout with the committed evaluation")
def test_dirty_code_is_refused_committed_folders_only(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(provenance, "code_version", lambda: "0123456789ab-dirty")
    with pytest.raises(UserError, match=r"holds committed results .* 0123456789ab-dirty: commit"):
        provenance.check_clean_for_committed(COMMITTED)
    with pytest.raises(UserError, match="committed report"):
        provenance.check_clean_for_committed(COMMITTED, "report")
    provenance.check_clean_for_committed(tmp_path / "new")  # not tracked: fine
    provenance.check_clean_for_committed(REPO_ROOT / "experiments" / "results" / "no_such_folder")
    with pytest.raises(UserError):  # the sweep's and experiment's way in: nothing is written first
        claim_folder(COMMITTED, Scope.__new__(Scope))
    monkeypatch.setattr(provenance, "code_version", lambda: "0123456789ab")
    provenance.check_clean_for_committed(COMMITTED)  # clean: fine


def test_files_outside_the_repository_count_as_untracked(tmp_path: Path) -> None:
    assert provenance.committed_files_under(tmp_path) == 0
    assert provenance.committed_files_under(Path("/")) == 0
