"""``experiments/akhcfs_decisions.py``: N and H histograms of AK-HCFS decisions per policy."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.paths import CONTROLLERS_DIR, EXPERIMENTS_DIR

sys.path.insert(0, str(EXPERIMENTS_DIR))
import akhcfs_decisions as dec  # the script, on the path set just above


def test_histograms_count_every_decision_once():
    # rows (k, ego, N, P_N, R, H, a_td3, a_cacc, a): N = 0 has H = 0 and goes to no H bin
    rows = [(0, 1, 0, np.nan, np.nan, 0.0, 0, 0, 0), (0, 2, 1, 0.1, 1e-4, 0.999, 0, 0, 0),
            (1, 1, 1, 0.1, 1.0, 0.5025, 0, 0, 0), (1, 2, 10, 0.2, 1e-2, 1.0, 0, 0, 0),
            (2, 1, 3, 0.2, 0.1, 0.05, 0, 0, 0), (2, 2, 1, 0.1, 1e-3, 0.99, 0, 0, 0)]
    n, h = dec.histograms(rows, 10)
    assert n.tolist() == [1, 3, 0, 1, 0, 0, 0, 0, 0, 0, 1]
    assert h.sum() == 5  # the searched ones
    edges = dec.H_EDGES
    assert h[0] == 1  # 0.05 in [0, 0.1)
    assert h[edges.index(0.5)] == 1  # 0.5025
    assert h[edges.index(0.99)] == 1  # 0.99 in [0.99, 0.999)
    assert h[-1] == 2  # 0.999 and 1.0: the last bin is closed
    assert dec.histograms([], 10)[0].sum() == 0


@pytest.mark.slow
def test_one_event_per_policy_counts_every_run_and_decision(tmp_path: Path):
    pol = tmp_path / "policies"
    pol.mkdir()
    shutil.copy(CONTROLLERS_DIR / "td3_policy.pt", pol / "s9_best.pt")
    shutil.copy(CONTROLLERS_DIR / "td3_policy.pt", pol / "sb3_s9_best.pt")  # the peer's: left out
    out = tmp_path / "out"
    rc = dec.main(["--events", "1", "--workers", "1", "--policies", str(pol), "--out", str(out), "--allow-dirty"])
    assert rc == 0
    info = json.loads((out / "decisions.json").read_text())
    assert sorted(info["counts"]) == ["s9_best", "shipped"]
    a, b = info["counts"]["s9_best"], info["counts"]["shipped"]
    assert a["runs"] == b["runs"] == 15
    assert a["N"] == b["N"] and a["H"] == b["H"]  # the same weights: the same decisions
    assert sum(a["H"]) == sum(a["N"][1:]) > 0  # every searched decision has one H
    md = (out / "decisions.md").read_text()
    assert "| s9_best | 15 |" in md and (out / "decisions.png").stat().st_size > 0
    # the counts are kept by name and file content: a changed file under the same name is run again
    import hashlib

    digest = hashlib.sha256((pol / "s9_best.pt").read_bytes()).hexdigest()[:12]
    assert (out / "runs" / f"s9_best__{digest}.json").is_file()
    shutil.copy(pol / "s9_best.pt", tmp_path / "kept.pt")
    (pol / "s9_best.pt").write_bytes((pol / "s9_best.pt").read_bytes() + b"\0")  # same weights, other bytes
    before = set((out / "runs").iterdir())
    assert dec.main(["--events", "1", "--workers", "1", "--policies", str(pol), "--out", str(out),
                     "--allow-dirty"]) == 0
    new = set((out / "runs").iterdir()) - before
    assert [f.name.split("__")[0] for f in new] == ["s9_best"]
    assert dec.main(["--events", "1", "--policies", str(tmp_path / "none"), "--out", str(out), "--allow-dirty"]) == 2
