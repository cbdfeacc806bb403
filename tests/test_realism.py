"""The realism check: its replays are the project's platoon model from the real state, its page the run's numbers."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.config import build_config
from akhcfs_sumo.controllers.registry import make_controller
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.data.openacc import load_reference
from akhcfs_sumo.paths import OPENACC_CATALOGUE
from akhcfs_sumo.realism.check import MATCHED, matched_thw
from akhcfs_sumo.realism.replay import (
    HUMAN,
    amplification,
    integrate,
    pooled,
    replay_pair,
    simulate,
)
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.vehicles.platoon import initial_gap


@pytest.fixture(scope="module")
def cat():
    return load_catalogue(OPENACC_CATALOGUE)


@pytest.fixture(scope="module")
def ref(cat):
    return load_reference(OPENACC_CATALOGUE, cat)


def test_simulate_is_the_runs_model_from_a_given_state(cat) -> None:
    """From the paper's initial state, simulate() gives what run_event gives on the model backend."""
    cfg = build_config("cacc")
    e = cat["openacc:040719_platoon4:w03"]
    for scenario in ("HHHH", "AHAA"):
        got = run_event(e, scenario, make_controller("cacc", cfg), cfg, backend=make_backend("model", cfg))
        gap = initial_gap(float(e.v[0]), cfg)
        sim = simulate(np.asarray(e.x) + 7.0, [float(e.v[0])] * 5, [gap] * 4, [0.0] * 5, scenario,
                       make_controller("cacc", cfg), cfg)
        assert sim.collision_step == -1
        np.testing.assert_allclose(sim.v, got.trace.v, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.gap, got.trace.gaps, rtol=0, atol=1e-9)


def test_a_follower_at_equilibrium_stays_there() -> None:
    cfg = build_config("cacc")
    v = 20.0
    x = np.arange(301) * 0.1 * v
    gap = cfg.cacc.standstill_gap + cfg.cacc.t_hw * v  # CACC's equilibrium (Eq. 5)
    sim = simulate(x, [v, v], [gap], [0.0, 0.0], "A", make_controller("cacc", cfg), cfg)
    assert np.max(np.abs(sim.v[:, 1] - v)) < 1e-9 and np.max(np.abs(sim.gap[:, 0] - gap)) < 1e-9
    with pytest.raises(ValueError, match="needs a controller"):
        simulate(x, [v, v], [gap], [0.0, 0.0], "A", None, cfg)


def test_amplification_and_pooling() -> None:
    rng = np.random.default_rng(0)
    lead = [rng.normal(15, 1, 200) for _ in range(3)]
    assert amplification(lead, lead) == pytest.approx(1.0)
    assert amplification([2 * v + 3 for v in lead], lead) == pytest.approx(2.0)
    assert math.isnan(amplification(lead, [np.full(5, 10.0)]))
    assert integrate(np.full(11, 2.0), 0.1)[-1] == pytest.approx(2.0)
    a = {"n": 10.0, "collisions": 0.0, "se_gap": 40.0, "se_v": 10.0, "sum_dgap": -20.0, "se_floor": 0.0,
         "gap_real": 200.0, "thw_real": 15.0, "dev2_lead": 4.0, "dev2_real": 4.0, "dev2_sim": 16.0}
    crashed = dict(a, collisions=1.0, se_gap=1e9)
    p = pooled([a, a, crashed])  # the crashed replay counts as a collision only
    assert (p["runs"], p["collisions"]) == (3.0, 1.0)
    assert p["spacing_rmse"] == pytest.approx(2.0) and p["spacing_bias"] == pytest.approx(-2.0)
    assert p["amp_sim"] == pytest.approx(2.0) and p["gap_real"] == pytest.approx(20.0)


def test_replay_pair_follows_the_real_predecessor(cat, ref) -> None:
    cfg = build_config("cacc")
    e = cat["openacc:040719_platoon5:w05"]
    v, _, gap = ref.of(e.event_id)
    for k in range(4):
        run = replay_pair(e, ref, k, HUMAN, None, cfg)
        lead = e.v if k == 0 else v[:, k - 1]
        np.testing.assert_array_equal(run.v_lead, lead)
        assert run.v_sim[0] == v[0, k] and run.gap_sim[0] == pytest.approx(gap[0, k], abs=1e-9)
        assert np.sqrt(np.mean((run.gap_floor - run.gap_real) ** 2)) < 1.0  # the data's own consistency
        assert not run.collision
    thw = matched_thw(cat, ref, 2.0)
    assert len(thw) == 32 and all(0.5 < t < 4.0 for t in thw.values())


def test_realism_command_writes_the_page_from_its_run(tmp_path: Path, capsys) -> None:
    from akhcfs_sumo.cli import main

    out = tmp_path / "realism"
    assert main(["realism", "--events", "3", "--out", str(out)]) == 0
    assert "realism.md (3 events" in capsys.readouterr().out
    text = (out / "realism.md").read_text()
    assert (out / "realism.png").stat().st_size > 10_000
    pairs = pd.read_csv(out / "pairs.csv")
    assert len(pairs) == 3 * 4 * 3 and set(pairs["model"]) == {HUMAN, "cacc", MATCHED}
    idm = pairs[(pairs["model"] == HUMAN) & (pairs["collisions"] == 0)]
    rmse = math.sqrt(idm["se_gap"].sum() / idm["n"].sum())
    row = next(line for line in text.splitlines() if line.startswith("| people |") and "[m]" not in line)
    assert row.split(" | ")[4] == f"{rmse:.2f}"  # the table's IDM spacing RMSE is the replays' pooled one
    assert re.search(r"data version [0-9a-f]{16}, 3 events, 12 pair events", text)
    assert len(pd.read_csv(out / "platoons.csv")) == 3 * 3
    assert main(["realism", "--data", str(tmp_path), "--out", str(tmp_path / "x")]) == 2
    assert main(["realism", "--events", "0"]) == 2


def test_events_without_followers_are_refused(tmp_path: Path, capsys) -> None:
    from akhcfs_sumo.cli import main

    assert main(["realism", "--data", "us101", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "missing reference.npz" in err and len(err.strip().splitlines()) == 1
