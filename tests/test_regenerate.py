"""``experiments/regenerate_results.sh --dry-run``: every step's command is valid and plans the committed folder."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from akhcfs_sumo.paths import REPO_ROOT

SCRIPT = REPO_ROOT / "experiments" / "regenerate_results.sh"
FOLDERS = [f"{c}_all{n}" for c in ("td3", "hcfs", "akhcfs", "cacc") for n in (4, 3)] + [
    "evaluation", "evaluation_us101", "stress", "akhcfs_sf_40ev"]


@pytest.mark.slow
def test_dry_run_plans_every_committed_folder_and_writes_nothing():
    if not (REPO_ROOT / ".venv" / "bin" / "python").exists():
        pytest.skip("the script runs .venv/bin/python: needs the project's .venv (make setup)")
    results = REPO_ROOT / "experiments" / "results"

    def stamps() -> dict[Path, int]:
        return {q: q.stat().st_mtime_ns for f in FOLDERS for q in (results / f).glob("*") if q.is_file()}

    before = stamps()
    # this checkout's package first, whichever checkout the .venv was installed from
    p = subprocess.run(["bash", str(SCRIPT), "--dry-run"], capture_output=True, text=True, timeout=600,
                       env=dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path)))
    assert p.returncode == 0, p.stdout + p.stderr
    planned = re.findall(r"folder: (\S+)", p.stdout)
    assert [Path(f).name for f in planned] == FOLDERS, p.stdout
    assert p.stdout.count("--dry-run: nothing is run or written") == len(FOLDERS)
    assert stamps() == before
