"""docs/walkthrough.md, command by command, as a newcomer would type them (``make setup`` runs in .ci/run).

The commands run in a temporary working folder, so nothing of the walk-through lands in the checkout: ``make``
targets run with ``-C <checkout>``, ``.venv/bin/...`` is the checkout's virtual environment, relative outputs
(``runs/``, the screenshot) land in the temporary folder and default results in ``AKHCFS_RESULTS_DIR`` (a
session temporary folder, see conftest.py).
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from akhcfs_sumo.paths import REPO_ROOT, RESULTS_DIR

DOC = REPO_ROOT / "docs" / "walkthrough.md"


def doc_commands() -> list[str]:
    """The bash code blocks of the walk-through, in order."""
    return [c.strip() for c in re.findall(r"```bash\n(.*?)```", DOC.read_text(), re.S)]


def in_temp_folder(cmd: str) -> str:
    """The documented command, pointed at the checkout's Makefile and virtual environment."""
    cmd = re.sub(r"(^|\s)make\s", rf"\1make -C {REPO_ROOT} ", cmd)
    return re.sub(r"(^|\s)\.venv/bin/", rf"\1{REPO_ROOT}/.venv/bin/", cmd)


@pytest.mark.slow
def test_walkthrough_commands_run_as_documented(tmp_path: Path):
    cmds = doc_commands()
    assert cmds[0] == "make setup" and len(cmds) == 6
    if shutil.which("xvfb-run") is None:
        if os.environ.get("CI"):
            pytest.fail("CI must provide xvfb-run for the walk-through's GUI step (apt-get install xvfb, .ci/run)")
        pytest.skip("the walk-through's GUI step needs xvfb-run (not on this machine; .ci/run installs xvfb)")
    assert Path(os.environ["AKHCFS_RESULTS_DIR"]) == RESULTS_DIR and REPO_ROOT not in RESULTS_DIR.parents
    for cmd in cmds[1:]:
        proc = subprocess.run(["bash", "-c", in_temp_folder(cmd)], cwd=tmp_path, capture_output=True, text=True,
                              timeout=900)
        assert proc.returncode == 0, (cmd, proc.stdout[-1500:], proc.stderr[-1500:])
    assert (RESULTS_DIR / "cacc_HAAA_3ev" / "results.csv").is_file()  # EVENTS=3: the scope is in the name
    for f in ("checkpoint.pt", "learning_curve.png", "train_log.csv", "train.json"):
        assert (tmp_path / "runs" / "walkthrough" / f).is_file(), f
    report = RESULTS_DIR / "walkthrough" / "report.md"
    assert report.is_file() and "Table 3" in report.read_text()
    assert any((RESULTS_DIR / "walkthrough" / "figures").glob("*.png"))
    png = (tmp_path / "walkthrough.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
