"""The SUMO coupling: exact leader replay, SUMO-vs-model exactness, collisions, road fit, network rebuild."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.errors import RoadTooShortError
from akhcfs_sumo.paths import SUMO_NET_DIR
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.model import ModelBackend
from akhcfs_sumo.sim.run import head_start_position, run_event
from akhcfs_sumo.stress import onset_step, stress_events
from conftest import make_event

TOL = 1e-9


def stop_and_go_event():
    """Accelerations up to about 2.5 m/s^2, a stop of 4 s and a restart (collision-free for every scenario)."""
    dt = 0.1
    acc = np.concatenate([
        np.full(60, 1.0), 0.8 * np.sin(np.arange(100) * dt / 1.5), np.full(60, -2.5), np.zeros(40),
        np.full(50, 2.0), 0.5 * np.sin(np.arange(140) * dt), np.full(30, -1.0),
    ])
    v = np.clip(8.0 + np.concatenate([[0.0], np.cumsum(acc[:-1] * dt)]), 0.0, None)
    return make_event(v, "syn:stopgo")


def compare(event, scenario, cfg, controller="cacc"):
    """Run SUMO, then the model fed with SUMO's head trajectory; return (max |dx|, max |dv|, sumo result)."""
    res = run_event(event, scenario, make_controller(controller, cfg), cfg, backend=make_backend("sumo", cfg))
    tr = res.trace
    mod = run_event(event, scenario, make_controller(controller, cfg), cfg,
                    backend=ModelBackend(cfg, tr.x[:, 0], tr.v[:, 0]), max_steps=res.steps)
    assert mod.steps == res.steps
    return np.abs(mod.trace.x - tr.x).max(), np.abs(mod.trace.v - tr.v).max(), res


def test_leader_replay_is_exact(sine_event, cfg):
    ev = stop_and_go_event()
    for e in (sine_event, ev):
        res = run_event(e, "HAAA", make_controller("cacc", cfg), cfg, backend=make_backend("sumo", cfg))
        x0 = head_start_position(e, 4, cfg)
        rec = e.x[: res.steps + 1] - e.x[0] + x0
        assert np.abs(res.trace.x[:, 0] - rec).max() <= 1e-6


@pytest.mark.parametrize("scenario", mixed_scenarios(4) + mixed_scenarios(3))
def test_sumo_and_model_agree_on_synthetic_stop_and_go(scenario, cfg):
    dx, dv, res = compare(stop_and_go_event(), scenario, cfg)
    assert res.steps > 400
    assert dx <= TOL and dv <= TOL, (dx, dv)


@pytest.mark.parametrize("controller", ["td3", "hcfs", "akhcfs"])
@pytest.mark.parametrize("scenario", ["HAAA", "AHAH", "AAAA"])
def test_sumo_and_model_agree_under_the_learned_and_hybrid_controllers(controller, scenario, cfg):
    """The same exactness with AVs driven by TD3, HCFS and AK-HCFS (their commands feed back into the humans)."""
    dx, dv, res = compare(stop_and_go_event(), scenario, cfg, controller)
    assert res.steps > 400 and not res.collision
    assert dx <= TOL and dv <= TOL, (dx, dv)


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["cacc", "td3", "hcfs", "akhcfs"])
def test_sumo_and_model_agree_through_stops_and_standstill(controller, cfg):
    """Every stress event (hard stops held at standstill, speed drops, stop-and-go waves, cut-outs and cut-ins) x
    four-follower scenarios: the model equals SUMO within 1e-9 at every step, including SUMO's IDM standstill snap
    (next speeds below 1e-5 m/s become 0), the head's jumps and a collision at the same step where one happens."""
    worst, n_stops = 0.0, 0
    for ev in stress_events():
        # the 21 manoeuvres after a 30 s steady state (hard stops, cut-outs, cut-ins: head jumps) in every third
        # scenario, the 19 from step 0 in all 15 (CI time)
        for sc in mixed_scenarios(4)[:: 3 if onset_step(ev) else 1]:
            dx, dv, res = compare(ev, sc, cfg, controller)
            worst = max(worst, dx, dv)
            assert dx <= TOL and dv <= TOL, (ev.event_id, sc, dx, dv)
            v = res.trace.v[:, 1:]
            n_stops += int(((v[:-1] > 0) & (v[1:] == 0)).any())
    assert n_stops > 50  # the followers do come to a standstill
    print(f"{controller}: worst |dx|,|dv| over {len(stress_events())} stress events: {worst:.3e}")


def test_idm_standstill_snap_and_gap_floor(cfg):
    """SUMO's IDM: a next speed below 1e-5 m/s is 0; the interaction term divides by max(gap, 1e-3 m)."""
    from akhcfs_sumo.vehicles.idm import MIN_GAP_DIVISOR, STANDSTILL_SPEED, idm_next_speed, idm_params

    p = idm_params(cfg)
    assert STANDSTILL_SPEED == 1e-5 and MIN_GAP_DIVISOR == 1e-3
    # a follower creeping at d_0 behind a stopped leader: its speed decays geometrically (it never reaches 0
    # without the snap), and the first step below 1e-5 m/s ends at exactly 0
    v, speeds = 0.05, []
    for _ in range(50):
        v = idm_next_speed(v, 0.0, p.min_gap, p)
        speeds.append(v)
    assert speeds[-1] == 0.0 and all(s == 0.0 or s >= STANDSTILL_SPEED for s in speeds)
    assert 0.0 < speeds[speeds.index(0.0) - 1] < 1e-4
    assert idm_next_speed(3.0, 0.0, 0.0, p) == idm_next_speed(3.0, 0.0, 1e-4, p)  # both floored at 1e-3 m


def test_step_length_sumo_would_substep_is_refused(cfg):
    """At dt >= 0.375 s SUMO's IDM integrates in two or more internal steps, which the model does not."""
    from akhcfs_sumo.config import build_config
    from akhcfs_sumo.errors import ConfigError
    from akhcfs_sumo.vehicles.idm import idm_params, idm_substeps

    assert idm_substeps(0.1) == 1 and idm_substeps(0.3) == 1 and idm_substeps(0.375) == 2
    slow = build_config("cacc", None, ["sim.dt=0.4"])
    with pytest.raises(ConfigError, match=r"sim\.dt.*2 internal steps"):
        idm_params(slow)
    with pytest.raises(ConfigError, match=r"sim\.dt"):
        make_backend("sumo", slow)


def test_backend_factory(cfg):
    from akhcfs_sumo.errors import ConfigError
    from akhcfs_sumo.sim.cosim import SumoPlatoon, road_length

    sumo, model = make_backend("sumo", cfg), make_backend("model", cfg)
    assert isinstance(sumo, SumoPlatoon) and isinstance(model, ModelBackend)
    assert sumo.road_length == road_length() and model.road_length == float("inf")
    with pytest.raises(ConfigError, match=r"unknown backend 'carla'.*sumo, model"):
        make_backend("carla", cfg)


def test_sumo_and_model_agree_on_catalogue_events(catalogue, cfg):
    """The acceptance check: 20 test events x 15 scenarios, max |dv|, |dx| <= 1e-9 at every step."""
    events = list(catalogue.subset("test"))[:20]
    assert len(events) == 20
    worst = 0.0
    for ev in events:
        for sc in mixed_scenarios(4):
            dx, dv, _ = compare(ev, sc, cfg)
            worst = max(worst, dx, dv)
            assert dx <= TOL and dv <= TOL, (ev.event_id, sc, dx, dv)
    print(f"worst |dx|,|dv| over 20 events x 15 scenarios: {worst:.3e}")


def test_catalogue_leader_replay_every_test_event(catalogue, cfg):
    ctl = make_controller("cacc", cfg)
    backend = make_backend("sumo", cfg)
    worst = 0.0
    for ev in catalogue.subset("test"):
        res = run_event(ev, "HAAA", ctl, cfg, backend=backend)
        x0 = head_start_position(ev, 4, cfg)
        err = np.abs(res.trace.x[:, 0] - (ev.x[: res.steps + 1] - ev.x[0] + x0)).max()
        worst = max(worst, err)
    assert worst <= 1e-6


class FullThrottle(Controller):
    """Always commands +a_bound: drives into its leader."""

    name = "full_throttle"

    def act(self, state, ego):
        return 3.0


class NaNController(Controller):
    name = "nan"

    def act(self, state, ego):
        return float("nan")


def test_collision_ends_the_run_with_step_and_pair(cfg):
    t = np.arange(0.0, 30.0, 0.1)
    ev = make_event(np.full_like(t, 10.0), "syn:const")
    res = run_event(ev, "HAHH", FullThrottle(), cfg, backend=make_backend("sumo", cfg))
    assert res.collision and res.collision_pair == ("f2_A", "f1_H") and res.collision_follower == 2
    assert res.collision_source == "gap"
    assert res.steps == res.collision_step < res.n_steps_event
    gaps = res.trace.gaps
    assert gaps[-1, 1] <= 0.0 and (gaps[:-1, 1] > 0.0).all()
    # SUMO reports the same overlap when the gap check is switched off
    from akhcfs_sumo.config import load_config

    cfg2 = load_config(None, ["sim.collision_gap=-100"])
    res2 = run_event(ev, "HAHH", FullThrottle(), cfg2, backend=make_backend("sumo", cfg2))
    assert res2.collision and res2.collision_source == "sumo" and res2.collision_step == res.collision_step
    assert res2.collision_pair == ("f2_A", "f1_H") and res2.collision_follower == 2
    # the model backend reports no collision itself: its run ends on the same gap check
    res3 = run_event(ev, "HAHH", FullThrottle(), cfg, backend=ModelBackend(cfg))
    assert (res3.collision_step, res3.collision_follower, res3.collision_source) == (res.collision_step, 2, "gap")


def test_nan_command_falls_back_to_braking_and_is_counted(cfg, sine_event):
    res = run_event(sine_event, "HAAA", NaNController(), cfg, backend=make_backend("sumo", cfg), max_steps=30)
    assert res.n_nonfinite_commands == 30 * 3
    assert np.all(np.diff(res.trace.v[:, 1:][:, 1:], axis=0) <= 1e-12)  # AVs only brake


def test_road_too_short_is_refused(cfg):
    ev = make_event(np.full(2000, 30.0), "syn:long")  # 200 s at 30 m/s = 6 km
    with pytest.raises(RoadTooShortError, match=r"syn:long.*needs .* m of road"):
        run_event(ev, "HAAA", make_controller("cacc", cfg), cfg, backend=make_backend("sumo", cfg))
    # the model's road has no end; an explicit road length is checked whatever the backend
    assert run_event(ev, "HAAA", make_controller("cacc", cfg), cfg, backend=ModelBackend(cfg), max_steps=2).steps == 2
    with pytest.raises(RoadTooShortError, match="syn:long"):
        run_event(ev, "HAAA", make_controller("cacc", cfg), cfg, backend=ModelBackend(cfg), road=3000.0)


def test_initial_conditions(cfg, sine_event):
    res = run_event(sine_event, "AHAH", make_controller("cacc", cfg), cfg, backend=make_backend("sumo", cfg),
                    max_steps=1)
    v0 = sine_event.v[0]
    np.testing.assert_allclose(res.trace.v[0], v0)
    np.testing.assert_allclose(res.trace.gaps[0], 0.6 * v0)


def _strip_header(text: str) -> str:
    return re.sub(r"<!-- generated on .*?-->", "", text, count=1, flags=re.S)


def test_netconvert_rebuilds_the_committed_network(tmp_path: Path):
    for f in ("road.nod.xml", "road.edg.xml", "netconvert.netccfg"):
        shutil.copy(SUMO_NET_DIR / f, tmp_path / f)
    from akhcfs_sumo.sim.cosim import sumo_binary

    netconvert = str(Path(sumo_binary(False)).with_name("netconvert"))
    subprocess.run([netconvert, "-c", "netconvert.netccfg"], cwd=tmp_path, check=True, capture_output=True)
    assert _strip_header((tmp_path / "road.net.xml").read_text()) == _strip_header(
        (SUMO_NET_DIR / "road.net.xml").read_text())


def test_the_batch_network_is_rebuilt_from_its_generator(tmp_path: Path):
    """make_roads.py writes the committed sources; netconvert turns them into the committed roads.net.xml."""
    import runpy

    runpy.run_path(str(SUMO_NET_DIR / "make_roads.py"))["write"](tmp_path)
    for f in ("roads.nod.xml", "roads.edg.xml", "roads.rou.xml"):
        assert (tmp_path / f).read_text() == (SUMO_NET_DIR / f).read_text(), f
    shutil.copy(SUMO_NET_DIR / "roads.netccfg", tmp_path / "roads.netccfg")
    from akhcfs_sumo.sim.cosim import road_length, sumo_binary

    netconvert = str(Path(sumo_binary(False)).with_name("netconvert"))
    subprocess.run([netconvert, "-c", "roads.netccfg"], cwd=tmp_path, check=True, capture_output=True)
    built = (tmp_path / "roads.net.xml").read_text()
    assert _strip_header(built) == _strip_header((SUMO_NET_DIR / "roads.net.xml").read_text())
    lengths = set(re.findall(r'<lane id="road\d+_0"[^>]*length="([0-9.]+)"', built))
    assert lengths == {f"{road_length():.2f}"}  # every road is the single road's length


def test_road_is_long_enough_for_every_shipped_event(catalogue, cfg):
    from akhcfs_sumo.sim.cosim import road_length
    from akhcfs_sumo.sim.run import check_fits

    for ev in catalogue:
        check_fits(ev, 4, cfg, road_length())
