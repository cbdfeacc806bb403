"""Each controller's batched form (``Controller.batch_decider``): which controllers have one, and that one batch
decision commands every AV exactly what the controller's single-AV ``act`` commands, bit for bit."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.akhcfs import AKHCFSDecider
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider, PerAVDecider
from akhcfs_sumo.controllers.cacc import CACCController, CACCDecider
from akhcfs_sumo.controllers.hcfs import HCFSController, HCFSDecider, hcfs_command
from akhcfs_sumo.controllers.td3 import TD3Controller, TD3Decider
from akhcfs_sumo.vehicles.platoon import PlatoonState, new_batch_arrays
from test_batch import nan_safe

SCENARIOS = ("HAAA", "AAAA", "AHAH", "HHHA")
"""one platoon per slot (head + four followers)"""


class HalfCACC(CACCController):
    """A subclass that changes ``act`` and not the batched form: must be decided per AV."""

    def act(self, state: PlatoonState, ego: int) -> float:
        return 0.5 * super().act(state, ego)


class NamedTD3(TD3Controller):
    """A subclass that changes nothing but its name: still its own class, so per AV."""

    name = "named_td3"


def decider(ctl: Controller) -> BatchDecider:
    return ctl.batch_decider(4, 5, 5.0, 0.1)


def test_the_built_ins_own_their_compiled_form_and_everything_else_runs_per_av():
    cfg = Config()
    diff = build_config("cacc", None, ["cacc.e_dot=difference"])
    assert isinstance(decider(make_controller("cacc", cfg)), CACCDecider)
    assert isinstance(decider(make_controller("td3", cfg)), TD3Decider)
    assert isinstance(decider(make_controller("hcfs", cfg)), HCFSDecider)
    assert isinstance(decider(make_controller("akhcfs", cfg)), AKHCFSDecider)
    per_av = [make_controller("cacc", diff),  # finite-difference de/dt: per-AV memory
              HCFSController(diff),  # HCFS over the finite-difference CACC
              HCFSController(cfg, rl=CACCController(cfg)),  # HCFS over another policy than TD3
              HalfCACC(cfg), NamedTD3(cfg),  # subclasses
              make_controller("akhcfs_sf", cfg)]  # a wrapper of AK-HCFS with a filter of its own
    assert all(type(decider(c)) is PerAVDecider for c in per_av), [type(decider(c)).__name__ for c in per_av]


def test_hcfs_choice_eq_2():
    """TD3 alone when its predicted reward is higher, else the beta-blend (ties blend: Eq. 2's alpha = 1)."""
    assert hcfs_command(1.0, -1.0, 2.0, 1.0, 0.5) == 1.0
    assert hcfs_command(1.0, -1.0, 1.0, 2.0, 0.5) == 0.0
    assert hcfs_command(1.0, -1.0, 1.0, 1.0, 0.5) == 0.0
    assert hcfs_command(0.8, 0.2, 0.0, 0.0, 0.25) == 0.75 * 0.2 + 0.25 * 0.8


def platoons(cfg: Config) -> list[PlatoonState]:
    """Four platoons at step 7 with unequal gaps, speeds and accelerations (some AVs close, one braking)."""
    rng = np.random.default_rng(5)
    out = []
    for sc in SCENARIOS:
        gaps = rng.uniform(6.0, 30.0, len(sc))
        x = (200.0 - np.concatenate([[0.0], np.cumsum(gaps + cfg.vehicle.length)])).tolist()
        v = rng.uniform(8.0, 22.0, len(sc) + 1).tolist()
        a = rng.uniform(-3.0, 1.5, len(sc) + 1).tolist()
        out.append(PlatoonState(7, x, v, a, (False, *(c == "A" for c in sc)), cfg.vehicle.length, cfg.sim.dt))
    return out


@pytest.mark.parametrize(("controller", "overrides", "options"), [
    ("cacc", [], {}), ("td3", [], {}), ("hcfs", [], {}),
    ("akhcfs", ["akhcfs.mcts_depth=N"], {"trace_decisions": True}),
    ("hcfs", ["sim.head_prediction=constant_accel"], {}),
])
def test_one_batch_decision_is_each_avs_single_av_command_bit_for_bit(controller: str, overrides: list[str],
                                                                      options: dict[str, Any]):
    cfg = build_config(controller, None, overrides)
    states = platoons(cfg)
    s = new_batch_arrays(len(states), 5, 50)
    head_v = [15.0] * 50
    d = make_controller(controller, cfg, **options).batch_decider(len(states), 5, cfg.vehicle.length, cfg.sim.dt)
    assert not isinstance(d, PerAVDecider)
    expected = np.full((len(states), 5), np.nan)
    alones: list[Controller] = []
    for b, (sc, st) in enumerate(zip(SCENARIOS, states, strict=True)):
        n = st.n_vehicles
        s.x[b, :n], s.v[b, :n], s.a[b, :n], s.is_av[b, :n] = st.x, st.v, st.a, st.is_av
        s.n_veh[b], s.k[b], s.n_head[b], s.end[b], s.active[b] = n, st.k, 50, 50, True
        s.head_v[b, :] = head_v
        d.start(b, make_controller(controller, cfg, **options), sc, cfg, 3 + b, head_v)
        alone = make_controller(controller, cfg, **options)
        alone.reset(sc, cfg, 3 + b)
        alone.bind_event(head_v)
        for i in range(1, n):
            if st.is_av[i]:
                expected[b, i] = alone.act(st.copy(), i)
        alones.append(alone)
    d.decide(s)
    assert np.array_equal(s.u[:, :5], expected, equal_nan=True), (s.u[:, :5], expected)
    assert np.isfinite(expected[np.array([[False, *(c == "A" for c in sc)] for sc in SCENARIOS])]).all()
    for b, alone in enumerate(alones):  # AK-HCFS's decision trace (k, ego, N, P_N, R, H, ...): the single-AV one
        assert nan_safe(d.extras(b)) == nan_safe({"decisions": alone.decisions} if controller == "akhcfs" else {})
    if controller == "akhcfs":
        assert [row[:2] for row in d.extras(1)["decisions"]] == [(7, 1), (7, 2), (7, 3), (7, 4)]
