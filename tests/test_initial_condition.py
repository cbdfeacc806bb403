"""The initial condition (R4, R33): the paper's 0.6 s start, the equilibrium start, and the start-up transient's
share in the metrics and reports."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.config import Config, build_config, config_hash, digest_dict
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.metrics import START_WINDOW, follower_metrics, start_steps
from akhcfs_sumo.report.tables import sim_settings, transient_tables
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.batch import Job
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.stress import braking_event
from akhcfs_sumo.vehicles.idm import idm_equilibrium_gap, idm_next_speed, idm_params
from akhcfs_sumo.vehicles.platoon import initial_gap, initial_gaps, initial_state, platoon_extent
from conftest import make_event
from test_batch import alone_and_batched, test_events

EQ = ["sim.initial_condition=equilibrium"]


def test_idm_equilibrium_gap_keeps_the_speed_exactly():
    """At the gap of Eqs. (23)-(24) with zero acceleration, SUMO's IDM update returns the same speed."""
    p = idm_params(Config())
    for v in (0.0, 3.0, 12.5, 25.0, 33.0):
        g = idm_equilibrium_gap(v, p)
        assert idm_next_speed(v, v, g, p) == pytest.approx(v, abs=1e-12)
        assert idm_next_speed(v, v, g * 0.98, p) < v < idm_next_speed(v, v, g * 1.02, p) or v == 0.0
    assert idm_equilibrium_gap(0.0, p) == p.min_gap
    with pytest.raises(ValueError, match="no IDM steady state"):
        idm_equilibrium_gap(p.v_desired, p)


def test_equilibrium_gaps_per_vehicle_kind_and_controller():
    cfg = build_config("cacc", None, EQ)
    v0 = 20.0
    human = idm_equilibrium_gap(v0, idm_params(cfg))
    cacc = make_controller("cacc", cfg)
    gaps = initial_gaps(v0, "HAHA", cfg, cacc.steady_gap)
    assert gaps == [human, cfg.cacc.standstill_gap + cfg.cacc.t_hw * v0, human, 2.0 + 0.6 * v0]
    td3_gaps = initial_gaps(v0, "AH", cfg, make_controller("td3", cfg).steady_gap)
    assert td3_gaps == [cfg.reward.t_desire * v0, human]  # the reward's optimum (Eqs. 13-14)
    assert initial_gaps(0.0, "A", cfg) == [cfg.sim.initial_min_gap]  # floored at standstill
    paper = Config()
    assert initial_gaps(v0, "HAHA", paper, cacc.steady_gap) == [initial_gap(v0, paper)] * 4
    st = initial_state(v0, 500.0, "HAHA", cfg, cacc.steady_gap)
    assert [st.gap(i) for i in range(1, 5)] == pytest.approx(gaps, abs=1e-9)
    assert st.v == [v0] * 5 and st.a == [0.0] * 5
    # the head starts where the widest platoon fits, the same for every scenario
    assert platoon_extent(v0, 4, cfg) >= 5 * cfg.vehicle.length + sum(gaps) - 1e-9
    assert platoon_extent(v0, 4, paper) == 5 * paper.vehicle.length + 4 * initial_gap(v0, paper)


def test_bad_initial_condition_is_refused_naming_the_key():
    with pytest.raises(ConfigError, match=r"sim\.initial_condition"):
        build_config("cacc", None, ["sim.initial_condition=steady"])


def test_the_paper_setting_leaves_digests_and_keys_as_before():
    """The setting at its default is left out of every digest; another value enters it."""
    c = Config()
    plain = c.to_dict()
    del plain["sim"]["initial_condition"]
    assert c.digest() == config_hash(plain)  # what the digest was before the setting existed
    assert "initial_condition" in c.to_dict()["sim"]  # the records still show it
    eq = build_config(None, None, EQ)
    assert eq.digest() != c.digest() and digest_dict(eq)["sim"]["initial_condition"] == "equilibrium"


@pytest.mark.parametrize("scenario", ["HHHH", "AAAA", "HAHA"])
def test_in_sumo_an_equilibrium_start_behind_a_steady_head_stays_at_rest(scenario: str):
    """Constant head speed: from equilibrium no follower accelerates; from the paper's start a human brakes hard."""
    ev = make_event(np.full(120, 22.0), "syn:steady")
    cfg_eq = build_config("cacc", None, EQ)
    backend = make_backend("sumo", cfg_eq)
    try:
        r = run_event(ev, scenario, make_controller("cacc", cfg_eq), cfg_eq, backend=backend)
        assert not r.collision
        assert np.abs(r.trace.a[:, 1:]).max() < 1e-6
        assert np.abs(r.trace.v[:, 1:] - 22.0).max() < 1e-6
        paper = build_config("cacc", None, [])
        r0 = run_event(ev, scenario, make_controller("cacc", paper), paper, backend=make_backend("sumo", paper))
    finally:
        backend.close()
    first = r0.trace.a[1:10, 1:].min()
    if "H" in scenario:
        assert first < -3.0  # the IDM wants 1.22 s of headway, not 0.6 s
    else:
        assert first > -3.0 - 1e-9  # the CACC is bounded by a_bound


@pytest.mark.parametrize(("controller", "options"), [("cacc", {}), ("hcfs", {}), ("akhcfs", {"trace_decisions": True})])
def test_equilibrium_runs_are_the_same_batched_and_alone(controller: str, options: dict[str, object]):
    cfg = build_config(controller, None, EQ)
    jobs = [Job(e, sc, 2, 80) for e in test_events(2) for sc in mixed_scenarios(4)[::4]]
    jobs += [Job(braking_event(7.0, 20.0), "HAAA", 1, 120)]
    out = alone_and_batched(jobs, lambda j: make_controller(controller, cfg, **options), cfg, slots=3)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d][:3]


def test_window_metrics_split_jerk_and_ttc_steps_at_the_window():
    cfg = Config()
    ev = make_event(np.concatenate([np.full(5, 20.0), np.linspace(20.0, 0.0, 25), np.full(100, 0.0)]), "syn:stop")
    backend = make_backend("sumo", cfg)
    try:
        r = run_event(ev, "HHHH", make_controller("cacc", cfg), cfg, backend=backend)
    finally:
        backend.close()
    n_w = start_steps(cfg.sim.dt)
    assert n_w == round(START_WINDOW / cfg.sim.dt) == 50
    rows = follower_metrics(r, cfg)
    a = r.trace.a
    for row in rows:
        i = row["follower"]
        jerk = np.abs(np.diff(a[:, i])) / cfg.sim.dt
        assert row["sum_abs_jerk"] == pytest.approx(jerk.sum(), rel=1e-12)
        assert row["sum_abs_jerk_start"] == pytest.approx(jerk[:n_w].sum(), rel=1e-12)
        assert row["sum_abs_jerk"] == pytest.approx(row["mean_abs_jerk"] * len(jerk), rel=1e-12)
        assert 0 <= row["n_ttc_steps_start"] <= min(row["n_ttc_steps"], n_w)
    # the head stops at 8 m/s^2 inside the window: the humans close in on it inside the window and after it
    assert any(row["n_ttc_steps"] > row["n_ttc_steps_start"] > 0 for row in rows)


def test_transient_tables_on_known_rows():
    runs = pd.DataFrame({"controller": ["x"] * 4, "collision": [True, True, True, False],
                         "collision_step": [10, 49, 50, -1]})
    res = pd.DataFrame({
        "controller": ["x"] * 4, "kind": ["A", "A", "H", "A"], "steps": [100, 200, 100, 25],
        "sum_abs_jerk": [10.0, 30.0, 8.0, math.nan], "sum_abs_jerk_start": [5.0, 5.0, 6.0, math.nan],
        "n_ttc_steps": [4, 6, 0, 3], "n_ttc_steps_start": [2, 1, 0, math.nan]})
    t = transient_tables(res, runs, ["x"], {"dt": 0.1, "initial_condition": "equilibrium"})
    assert (t["window_steps"], t["initial_condition"]) == (50, "equilibrium")
    r = t["controllers"]["x"]
    assert (r["collisions"], r["collisions_start"], r["runs"]) == (3, 2, 4)  # step 50 is the window's first outside
    assert (r["A"]["vehicles"], r["A"]["covered"]) == (3, 2)  # the row without the columns is left out
    assert r["A"]["jerk_share"] == pytest.approx(10.0 / 40.0)
    assert r["A"]["ttc_share"] == pytest.approx(3.0 / 10.0)
    assert r["A"]["time_share"] == pytest.approx(100.0 / 300.0)
    assert r["H"]["jerk_share"] == pytest.approx(0.75) and math.isnan(r["H"]["ttc_share"])


def test_sim_settings_keep_what_every_controller_shares():
    man = {"configs": {"a": {"sim": {"dt": 0.1, "initial_condition": "paper", "x": 1}},
                       "b": {"sim": {"dt": 0.1, "initial_condition": "paper", "x": 2}}}}
    assert sim_settings(man) == {"dt": 0.1, "initial_condition": "paper"}
    assert sim_settings({}) == {}
