"""`make gui` path: libsumo drives sumo-gui under Xvfb for a few steps and writes a screenshot PNG.

The screenshot shows the platoon in its type colours, each vehicle's speed and the simulation time. ``--fcd`` is
tested headless (``plot --fcd`` in tests/test_plot.py): with sumo-gui it needs SUMO closed before the exit, and
libsumo's close of sumo-gui can hang on an X event wait (cli/gui.py works around it; a test must not depend on it).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.gui
def test_gui_run_writes_screenshot(tmp_path: Path):
    xvfb = shutil.which("xvfb-run")
    if xvfb is None and not os.environ.get("DISPLAY"):
        if os.environ.get("CI"):
            pytest.fail("CI must provide xvfb-run (apt-get install xvfb, done by .ci/run)")
        pytest.skip("no X display and no xvfb-run on this machine (CI installs xvfb)")
    shot = tmp_path / "shot.png"
    cmd = [sys.executable, "-m", "akhcfs_sumo.cli", "gui", "--scenario", "HAAA", "--steps", "30", "--delay", "0",
           "--screenshot", str(shot)]
    if xvfb is not None:
        cmd = [xvfb, "-a", "-s", "-screen 0 1280x800x24", *cmd]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = p.communicate(timeout=180)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)  # xvfb-run, Xvfb and sumo-gui: leave nothing running
        out, err = p.communicate()
        pytest.fail(f"sumo-gui run did not finish in 180 s: {err[-1000:]}")
    proc = subprocess.CompletedProcess(cmd, p.returncode, out, err)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "30 steps" in proc.stdout
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    # the view shows the platoon: the AV colour (230,30,30) and the leader colour (0,90,255) are on the picture
    import matplotlib.image as mpimg

    img = (mpimg.imread(shot)[..., :3] * 255).round().astype(int)
    red = ((abs(img[..., 0] - 230) < 25) & (img[..., 1] < 70) & (img[..., 2] < 70)).sum()
    blue = ((img[..., 0] < 40) & (abs(img[..., 1] - 90) < 30) & (img[..., 2] > 200)).sum()
    assert red > 50 and blue > 20, (red, blue)
    # the overlay (sim.cosim.SumoPlatoon.show_overlay): every vehicle's speed in cyan above it, and the time
    # "t = 2.9 s" in white at the upper left, above the road (whose white borders run through the middle)
    cyan = ((img[..., 0] < 60) & (img[..., 1] > 200) & (img[..., 2] > 200)).sum()
    h, w = img.shape[:2]
    clock = (img[: h // 3, : w // 4] > 200).all(axis=-1).sum()
    assert cyan > 100 and clock > 50, (cyan, clock)
