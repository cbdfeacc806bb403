"""The switches of AK-HCFS's open readings (docs/akhcfs_selection.md): R scaled by P_N, the constant-acceleration
head prediction, their validation, their kernels (compiled = plain Python, lazy = reference search) and their
batched runs (the same bits as alone)."""

from __future__ import annotations

import importlib.util
import itertools
import math
import sys
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from akhcfs_sumo.config import AKHCFSConfig, Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.akhcfs.decision import DECISION_FIELDS, decide, decision_params, new_workspace
from akhcfs_sumo.controllers.akhcfs.kalman import kalman_gain, kalman_pn, measurement_noise
from akhcfs_sumo.controllers.akhcfs.mcts import mcts_search, mcts_search_lazy
from akhcfs_sumo.controllers.lookahead import front_rollout, lookahead_params, new_prediction
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.jit import compiled
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.batch import Job
from akhcfs_sumo.stress import braking_event
from akhcfs_sumo.vehicles.platoon import HEAD_MODES, HeadPredictor, PlatoonState, constant_accel_speed
from test_batch import alone_and_batched, test_events

ROOT = Path(__file__).resolve().parents[1]
RELATIVE_R = (0.01, 0.1, 1.0, 10.0, 100.0)
"""the relative action set of docs/akhcfs_selection.md (H = 1/(1 + r): 0.990 .. 0.0099)"""
PAPER_R = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)


def state(x: list[float], v: list[float], a: list[float], k: int = 5) -> PlatoonState:
    """A platoon state of len(x) vehicles, every follower an AV."""
    return PlatoonState(k, x, v, a, (False, *([True] * (len(x) - 1))), 5.0, 0.1)


def arrays(s: PlatoonState) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    return np.array(s.x), np.array(s.v), np.array(s.a), np.array(s.is_av, dtype=np.bool_)


# ---------------------------------------------------------------- configuration


def test_new_values_are_accepted_and_defaults_are_the_selected_reading():
    c = Config()  # the paper readings, with the tree depth the pre-registered selection chose (R21: M)
    assert (c.akhcfs.r_scale, c.sim.head_prediction, c.akhcfs.mcts_depth) == ("absolute", "constant_speed", "M")
    assert build_config("akhcfs", None, []).akhcfs.mcts_depth == "M"  # controllers/akhcfs.yaml agrees
    assert c.akhcfs.r_actions == PAPER_R
    c = build_config("akhcfs", None, ["akhcfs.r_scale=p_n", "sim.head_prediction=constant_accel",
                                      f"akhcfs.r_actions={list(RELATIVE_R)}"])
    assert (c.akhcfs.r_scale, c.sim.head_prediction, c.akhcfs.r_actions) == ("p_n", "constant_accel", RELATIVE_R)
    assert make_controller("akhcfs", c).head.mode == "constant_accel"  # type: ignore[attr-defined]
    assert make_controller("hcfs", c).head.mode == "constant_accel"  # type: ignore[attr-defined]
    assert make_controller("akhcfs", Config(), r_scale="p_n").p.r_scale == "p_n"  # type: ignore[attr-defined]


@pytest.mark.parametrize(("override", "key"), [
    ("akhcfs.r_scale=relative", "akhcfs.r_scale"),
    ("akhcfs.r_scale=1", "akhcfs.r_scale"),
    ("sim.head_prediction=constant_acceleration", "sim.head_prediction"),
    ("sim.head_prediction=true", "sim.head_prediction"),
])
def test_bad_values_are_refused_naming_the_key(override: str, key: str):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        build_config("akhcfs", None, [override])


def test_direct_construction_and_controller_options_check_r_scale():
    with pytest.raises(ConfigError, match=r"'akhcfs\.r_scale'"):
        AKHCFSConfig(r_scale="pn")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"'akhcfs\.r_scale'"):
        make_controller("akhcfs", Config(), r_scale="P_N")
    with pytest.raises(ValueError, match="unknown head prediction"):
        HeadPredictor("constant_jerk")


# ---------------------------------------------------------------- R scaled by P_N


def test_paper_set_keeps_h_above_one_half_at_n_1_and_the_relative_set_spans_the_unit_interval():
    """At N = 1 (P_1 = 1.01) the paper's R set gives H in {0.5025 .. 0.9999}; R = r P_N gives 1/(1 + r) at every N."""
    p1 = kalman_pn(1, 0.01, 0.01, 1.0, False)
    h_paper = [kalman_gain(p1, measurement_noise(r, p1, False)) for r in PAPER_R]
    assert min(h_paper) == pytest.approx(1.01 / 2.01) and min(h_paper) > 0.5  # never below HCFS's fixed 0.5
    assert [round(h, 4) for h in h_paper] == [0.9999, 0.999, 0.9902, 0.9099, 0.5025]
    for n in range(1, 11):
        p_n = kalman_pn(n, 0.01, 0.01, 1.0, False)
        assert measurement_noise(0.3, p_n, False) == 0.3  # absolute: the action itself, bit for bit
        h = [kalman_gain(p_n, measurement_noise(r, p_n, True)) for r in RELATIVE_R]
        np.testing.assert_allclose(h, [1.0 / (1.0 + r) for r in RELATIVE_R], rtol=1e-15)
        assert h[0] > 0.98 and h[-1] < 0.01 and h[2] == pytest.approx(0.5)
        assert all(a > b for a, b in itertools.pairwise(h))
    # the paper's set at large N spans (0, 1) too: the limitation is at N = 1 (and N = 2)
    p10 = kalman_pn(10, 0.01, 0.01, 1.0, False)
    assert kalman_gain(p10, 1.0) < 0.02 and kalman_gain(p10, 1e-4) > 0.99


def test_decision_at_n_1_blends_below_one_half_only_with_r_scale_p_n():
    """A single action r = 100 (R = 100 P_N): H = 1/101 at N = 1; the paper's largest R = 1 gives H = 0.5025."""
    cfg = Config()
    found = 0
    for s in braking_states(40):
        for r_scale, r, h_expected in (("p_n", 100.0, 1.0 / 101.0), ("absolute", 1.0, 1.01 / 2.01)):
            ak = make_controller("akhcfs", cfg, r_scale=r_scale, r_actions=[r], mcts_iterations=20)
            out = dict(zip(DECISION_FIELDS, ak.decide(s, 1), strict=True))  # type: ignore[attr-defined]
            if out["N"] != 1.0:
                continue
            found += 1
            assert out["R"] == (r * out["P_N"] if r_scale == "p_n" else r)
            assert out["H"] == pytest.approx(h_expected, rel=1e-14)
            assert out["a"] == out["a_td3"] + out["H"] * (out["a_cacc"] - out["a_td3"])  # Eq. (16)
            assert (out["H"] < 0.5) == (r_scale == "p_n")
    assert found >= 4


def braking_states(n: int):
    """One-AV platoons behind heads of various speeds and accelerations, the AV at various gaps."""
    rng = np.random.default_rng(11)
    for _ in range(n):
        v0 = float(rng.uniform(3, 20))
        gap = float(rng.uniform(4, 30))
        yield state([200.0, 200.0 - 5.0 - gap], [v0, float(rng.uniform(0, 20))],
                    [float(rng.uniform(-3, 1)), float(rng.uniform(-1, 1))])


def test_decide_and_search_kernels_with_r_scale_p_n():
    """compiled decide = plain Python (bit for bit); lazy search = the reference search, with R = r P_N."""
    cfg = Config()
    lp = lookahead_params(cfg)
    net = TD3Controller(cfg).policy.net
    for depth in ("N", "M"):
        p = AKHCFSConfig(mcts_iterations=40, r_scale="p_n", r_actions=RELATIVE_R, mcts_depth=depth)
        d = decision_params(p)
        assert d.search.r_times_p_n
        rng = np.random.default_rng(5)
        searched = 0
        for k in range(12):
            x = list(np.cumsum(rng.uniform(8, 25, 5))[::-1].copy())
            s = PlatoonState(k, x, list(rng.uniform(0, 20, 5)), [0.0, *rng.uniform(-1, 1, 4)],
                             (False, True, bool(k % 2), True, True), 5.0, 0.1)
            head_v = np.maximum(s.v[0] + np.cumsum(rng.uniform(-0.4, 0.3, 10)), 0.0)
            ws_nb, ws_py = (new_workspace(p.horizon, 5, net) for _ in range(2))
            seed = np.uint64(1000 + k)
            compiled(decide)(*arrays(s), 4, head_v, lp, d, net, seed, ws_nb)
            with np.errstate(over="ignore"):
                decide(*arrays(s), 4, head_v, lp, d, net, seed, ws_py)
            np.testing.assert_array_equal(ws_nb.out, ws_py.out)
            rec = dict(zip(DECISION_FIELDS, ws_nb.out, strict=True))
            if rec["N"] == 0:
                continue
            searched += 1
            assert rec["R"] / rec["P_N"] in [pytest.approx(r, rel=1e-15) for r in RELATIVE_R]
            n = int(rec["N"])
            pred = new_prediction(10)
            compiled(front_rollout)(*arrays(s), 4, head_v, lp, pred)
            visits = [np.zeros(5), np.zeros(5)]
            best = [compiled(f)(s.x[4], s.v[4], s.a[4], pred, 10 if depth == "M" else n, rec["P_N"], d.search, seed,
                                net, new_workspace(10, 5, net).actor, lp, vis)
                    for f, vis in zip((mcts_search, mcts_search_lazy), visits, strict=True)]
            assert best[0] == best[1]
            np.testing.assert_array_equal(visits[0], visits[1])
        assert searched > 0


# ---------------------------------------------------------------- constant-acceleration head prediction


def test_constant_accel_prediction_of_a_braking_head_reaches_lower_speeds_and_stops_at_zero():
    s = state([300.0, 280.0], [10.0, 10.0], [-4.0, 0.0])
    cs = HeadPredictor("constant_speed").speeds(s, 30)
    ca = HeadPredictor("constant_accel").speeds(s, 30)
    assert cs == [10.0] * 30
    assert ca[0] == pytest.approx(9.6) and ca[9] == pytest.approx(6.0)
    assert all(a >= b for a, b in itertools.pairwise(ca)) and all(a < b for a, b in zip(ca, cs, strict=True))
    assert ca[24:] == [0.0] * 6 and min(ca) == 0.0  # floored at standstill, never reversing
    up = HeadPredictor("constant_accel").speeds(state([300.0, 280.0], [10.0, 10.0], [1.5, 0.0]), 10)
    assert up[-1] == pytest.approx(11.5)
    assert HeadPredictor("constant_accel").speeds(state([300.0, 280.0], [10.0, 10.0], [0.0, 0.0]), 4) == [10.0] * 4
    for v0, a0, t in ((10.0, -4.0, 3), (0.3, -3.0, 0), (0.0, 0.0, 9), (7.0, 2.0, 5), (0.25, -2.5, 0)):
        assert compiled(constant_accel_speed)(v0, a0, 0.1, t) == constant_accel_speed(v0, a0, 0.1, t)
    assert math.copysign(1.0, constant_accel_speed(0.25, -2.5, 0.1, 0)) == 1.0  # +0.0, not -0.0


def test_constant_accel_lookahead_predicts_a_closer_predecessor_behind_a_braking_head():
    """The front rollout behind a braking head: the predicted head (and so the predecessor) ends slower and nearer."""
    cfg = Config()
    lp = lookahead_params(cfg)
    s = PlatoonState(5, [300.0, 280.0, 262.0], [12.0, 12.0, 12.0], [-3.0, 0.0, 0.0], (False, False, True), 5.0, 0.1)
    preds = {}
    for mode in ("constant_speed", "constant_accel"):
        pred = new_prediction(10)
        front_rollout(*arrays(s), 2, np.array(HeadPredictor(mode).speeds(s, 10)), lp, pred)
        preds[mode] = pred
    assert preds["constant_accel"].vh[-1] == pytest.approx(9.0) and preds["constant_speed"].vh[-1] == 12.0
    assert preds["constant_accel"].xp[-1] < preds["constant_speed"].xp[-1]
    assert preds["constant_accel"].vp[-1] < preds["constant_speed"].vp[-1]


def test_head_modes_are_the_config_literal():
    import typing

    from akhcfs_sumo.config import SimConfig

    assert set(HEAD_MODES) == set(typing.get_args(typing.get_type_hints(SimConfig)["head_prediction"]))


# ---------------------------------------------------------------- batched = alone for the new values


@pytest.mark.parametrize(("controller", "overrides", "options"), [
    ("hcfs", ["sim.head_prediction=constant_accel"], {}),
    ("akhcfs", ["sim.head_prediction=constant_accel"], {"trace_decisions": True}),
    ("akhcfs", ["akhcfs.r_scale=p_n", f"akhcfs.r_actions={list(RELATIVE_R)}"], {"trace_decisions": True}),
    ("akhcfs", ["akhcfs.r_scale=p_n", f"akhcfs.r_actions={list(RELATIVE_R)}", "akhcfs.mcts_depth=M",
                "sim.head_prediction=constant_accel"], {"trace_decisions": True}),
])
def test_new_readings_give_the_same_runs_batched_and_alone(controller: str, overrides: list[str],
                                                           options: dict[str, object]):
    """2 events x 5 scenarios (120 steps) and a hard braking: every run the same bits batched and alone."""
    cfg = build_config(controller, None, overrides)
    jobs = [Job(e, sc, 3, 120) for e in test_events(2) for sc in mixed_scenarios(4)[::3]]
    jobs += [Job(braking_event(7.0, 20.0), sc, 1, None) for sc in ("AAAA", "HAAA")]
    out = alone_and_batched(jobs, lambda j: make_controller(controller, cfg, **options), cfg, slots=4)
    assert all(not d for _, d in out), [(j.event.event_id, j.scenario, d) for j, d in out if d][:3]


# ---------------------------------------------------------------- the ablation and the selection take train events


def load_script(name: str) -> ModuleType:
    """experiments/<name>.py as a module (not run)."""
    path = ROOT / "experiments" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"_exp_{name}", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["akhcfs_ablation", "akhcfs_selection"])
def test_scripts_run_on_held_back_train_events_and_refuse_test_events(name: str, catalogue):
    mod = load_script(name)
    events = mod.heldback_events(catalogue)
    ids = [e.event_id for e in events]
    split = catalogue.split_of
    assert len(ids) == 33 and all(split[i] == "train" for i in ids)
    import json

    record = json.loads((ROOT / "controllers" / "td3_train.json").read_text())
    assert ids[: len(record["eval_events"])] == record["eval_events"]  # the training's own held-back evaluation
    configurations = getattr(mod, "VARIANTS", None) or {n: ov for n, (_, ov) in mod.CANDIDATES.items()}
    for overrides in configurations.values():  # every configuration of the script builds
        build_config("akhcfs", None, overrides)
    test_event = next(iter(catalogue.subset("test")))
    with pytest.raises(ValueError, match="test"):
        mod.check_not_test([*events[:2], test_event], catalogue)


def test_candidates_and_variants_set_their_readings_explicitly():
    """Every configuration of the selection and the ablation resolves to the reading it is labelled with, whatever
    the shipped defaults (which follow the selection); a run set's cache key follows its resolved configuration."""
    sel, abl = load_script("akhcfs_selection"), load_script("akhcfs_ablation")
    for name, (labels, overrides) in sel.CANDIDATES.items():
        cfg = build_config("akhcfs", None, overrides).to_dict()
        assert cfg["akhcfs"]["mcts_depth"] == labels["depth"], name
        assert cfg["akhcfs"]["r_scale"] == {"paper": "absolute", "relative": "p_n"}[labels["r_set"]], name
        assert cfg["sim"]["head_prediction"] == labels["head"], name
    assert sel.CANDIDATES["c0"][0] == {"depth": "N", "r_set": "paper", "head": "constant_speed"}
    depths = {label: build_config("akhcfs", None, ov).to_dict()["akhcfs"]["mcts_depth"]
              for label, ov in abl.VARIANTS.items()}
    assert depths.pop("MCTS depth M") == "M" and set(depths.values()) == {"N"}
    c0 = sel.RunSet("c0", "shipped", "akhcfs", tuple(sel.CANDIDATES["c0"][1]))
    c4 = sel.RunSet("c4", "shipped", "akhcfs", tuple(sel.CANDIDATES["c4"][1]))
    assert c0.label == "heldback__shipped__c0" and c0.key.startswith(c0.label + "__")
    assert c0.key == sel.RunSet(*c0.__dict__.values()).key
    same_as_c4 = sel.RunSet("c0", "shipped", "akhcfs", tuple(sel.CANDIDATES["c4"][1]))
    assert c0.key.split("__")[-1] != c4.key.split("__")[-1] == same_as_c4.key.split("__")[-1]


def test_selection_records_policy_paths_inside_the_repository_relative_to_it():
    """selection.json's configurations name the weak policy relative to the repository (no machine's path)."""
    from akhcfs_sumo.paths import repo_relative  # what the selection's recorded configurations go through

    sel = load_script("akhcfs_selection")
    assert repo_relative(str(sel.WEAK_POLICY.resolve())) == "experiments/results/akhcfs_selection/policies/" \
        "td3_weak_step_300000.pt"
    assert repo_relative("/elsewhere/x.pt") == "/elsewhere/x.pt"
