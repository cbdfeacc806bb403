"""docs/walkthrough.md, command by command, as a newcomer would type them (``make setup`` runs in .ci/run)."""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from akhcfs_sumo.paths import REPO_ROOT

DOC = REPO_ROOT / "docs" / "walkthrough.md"


def doc_commands() -> list[str]:
    """The bash code blocks of the walk-through, in order."""
    return [c.strip() for c in re.findall(r"```bash\n(.*?)```", DOC.read_text(), re.S)]


@pytest.mark.slow
def test_walkthrough_commands_run_as_documented():
    cmds = doc_commands()
    assert cmds[0] == "make setup" and len(cmds) == 6
    if shutil.which("xvfb-run") is None:
        pytest.fail("the walk-through's GUI step needs xvfb-run (.ci/run installs xvfb)")
    made = [REPO_ROOT / "runs" / "walkthrough", REPO_ROOT / "experiments" / "results" / "walkthrough",
            REPO_ROOT / "walkthrough.png"]
    try:
        for cmd in cmds[1:]:
            proc = subprocess.run(["bash", "-c", cmd], cwd=REPO_ROOT, capture_output=True, text=True, timeout=900)
            assert proc.returncode == 0, (cmd, proc.stdout[-1500:], proc.stderr[-1500:])
        assert (REPO_ROOT / "experiments/results/cacc_HAAA/results.csv").is_file()
        for f in ("checkpoint.pt", "learning_curve.png", "train_log.csv", "train.json"):
            assert (made[0] / f).is_file(), f
        report = made[1] / "report.md"
        assert report.is_file() and "Table 3" in report.read_text()
        assert any((made[1] / "figures").glob("*.png"))
        png = made[2].read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    finally:
        for p in made:
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)
            elif p.exists():
                p.unlink()
