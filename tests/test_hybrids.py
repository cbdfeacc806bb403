"""TD3 controller (policy file, the one actor forward pass) and HCFS (Eqs. 1-2, Pseudo-code 1).

The policy file's own checks (corrupt, truncated, mismatched files) are in tests/test_policy.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.config import Config, load_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.controllers.lookahead import lookahead_params, new_prediction, one_step_rewards
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.jit import compiled
from akhcfs_sumo.mdp import OBS_SCALE, observation, reward_params, step_reward
from akhcfs_sumo.policy import Policy, save_policy
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.vehicles.platoon import PlatoonModel, PlatoonState


@pytest.fixture
def policy_file(tmp_path: Path) -> Path:
    from akhcfs_sumo.agents import TD3Agent, TD3Config

    agent = TD3Agent(5, 1, -3.0, 3.0, TD3Config(seed=3))
    actor = agent.export_actor_numpy()
    save_policy(tmp_path / "p.pt", list(actor.weights), list(actor.biases), actor.activation, -3.0, 3.0,
                {"env_steps": 0, "seed": 3})
    return tmp_path / "p.pt", agent


def test_policy_equals_agent_greedy_action(policy_file):
    path, agent = policy_file
    pol = Policy(path)
    rng = np.random.default_rng(0)
    raw = rng.normal(size=(64, 5)) * np.array(OBS_SCALE)
    np.testing.assert_allclose(pol(raw)[:, 0], agent.act(raw / np.array(OBS_SCALE), explore=False)[:, 0],
                               atol=1e-6)
    import torch

    with torch.no_grad():
        t = agent.actor_torch(torch.as_tensor(raw / np.array(OBS_SCALE), dtype=torch.float32)).numpy()
    np.testing.assert_allclose(pol(raw)[:, 0], 3.0 * t[:, 0], atol=1e-5)


def test_td3_controller_acts_within_bounds(policy_file):
    path, _ = policy_file
    cfg = Config()
    ctl = TD3Controller(cfg, policy_path=path)
    s = PlatoonState(0, [100.0, 80.0], [15.0, 14.0], [0.0, 0.0], (False, True), 5.0, 0.1)
    a = ctl.act(s, 1)
    assert -3.0 <= a <= 3.0 and a == ctl.policy(np.array(observation(s, 1)))[0]
    assert make_controller("td3", cfg, policy_path=path).act(s, 1) == a
    assert ctl.describe()["policy"] == "p.pt" and ctl.describe()["hidden"] == [32, 16]


class Const(Controller):
    name = "const"

    def __init__(self, a: float) -> None:
        self.a = a

    def act(self, state, ego):
        return self.a


def one_step_reference(cfg: Config, s: PlatoonState, ego: int, a_ego: float) -> float:
    """HCFS's one-step prediction (Pseudo-code 1 line 4) by hand: step a copy with the platoon model (the head at
    constant speed, the ego at ``a_ego``, every other AV by CACC) and take the reward of the state reached."""
    ref, cacc = s.copy(), CACCController(cfg)
    cmds = [(a_ego if i == ego else cacc.act(ref, i)) if ref.is_av[i] else None for i in range(ref.n_vehicles)]
    a_prev = ref.a[ego]
    PlatoonModel(cfg).step(ref, ref.v[0], cmds)
    return step_reward(ref, ego, a_prev, reward_params(cfg))


def test_one_step_rewards_twin_and_reference():
    """The HCFS kernel: compiled = plain Python (bit for bit) = the platoon model + step_reward."""
    rng = np.random.default_rng(7)
    for cfg in (Config(), load_config(None, ["reward.comfort_scale=literal", "av.lag_discretisation=exact"])):
        lp = lookahead_params(cfg)
        kernel = compiled(one_step_rewards)
        for k in range(40):
            n = 4
            s = PlatoonState(k, list(np.cumsum(rng.uniform(5.5, 30, n + 1))[::-1].copy()),
                             list(rng.uniform(0, 25, n + 1)), [0.0, *rng.uniform(-2, 2, n)],
                             (False, bool(k % 2), True, bool(k % 3), True), 5.0, 0.1)
            ego = 2 if k % 2 else 4
            cand = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 3.0, -3.0, 7.0, float("nan")])
            x, v, a, is_av = np.array(s.x), np.array(s.v), np.array(s.a), np.array(s.is_av, dtype=np.bool_)
            head = np.full(1, s.v[0])
            r_nb, r_py = np.zeros(len(cand)), np.zeros(len(cand))
            kernel(x, v, a, is_av, ego, head, cand, lp, new_prediction(1), r_nb)
            one_step_rewards(x, v, a, is_av, ego, head, cand, lp, new_prediction(1), r_py)
            np.testing.assert_array_equal(r_nb, r_py)
            ref = [one_step_reference(cfg, s, ego, float(c)) for c in cand]
            np.testing.assert_allclose(r_nb, ref, rtol=1e-12, atol=1e-12)
            assert r_nb[4] == r_nb[2] and r_nb[5] == r_nb[3]  # beyond the bound and NaN: clipped / full braking


def test_hcfs_uses_rl_alone_when_its_reward_is_higher_else_blends():
    cfg = Config()
    # gap 20 m at 15 m/s behind a leader at 15 m/s: CACC wants to close the gap (accelerate hard).
    s = PlatoonState(0, [100.0, 75.0], [15.0, 15.0], [0.0, 0.0], (False, True), 5.0, 0.1)
    before = s.copy()
    for a_rl in (-3.0, 0.0, 0.3, 3.0):
        h = HCFSController(cfg, rl=Const(a_rl))
        h.reset("A", cfg)
        a = h.act(s, 1)
        _, a_cacc, r_rl, r_cacc = h.last[1]
        assert r_rl == pytest.approx(one_step_reference(cfg, s, 1, a_rl), rel=1e-12, abs=1e-12)
        assert r_cacc == pytest.approx(one_step_reference(cfg, s, 1, a_cacc), rel=1e-12, abs=1e-12)
        if r_rl > r_cacc:
            assert a == a_rl
        else:
            assert a == pytest.approx(0.5 * a_cacc + 0.5 * a_rl)
    assert s == before  # the prediction runs on a copy
    # a clearly bad RL action (full braking with a large gap) is blended; CACC itself is never worse than itself
    h = HCFSController(cfg, rl=Const(-3.0))
    h.reset("A", cfg)
    assert h.act(s, 1) == pytest.approx(0.5 * h.last[1][1] - 1.5)


def test_hcfs_with_cacc_as_rl_is_cacc(sine_event):
    cfg = Config()
    h = HCFSController(cfg, rl=make_controller("cacc", cfg))
    r1 = run_event(sine_event, "HAAA", h, cfg, backend=make_backend("sumo", cfg))
    r2 = run_event(sine_event, "HAAA", make_controller("cacc", cfg), cfg, backend=make_backend("sumo", cfg))
    np.testing.assert_array_equal(r1.trace.v, r2.trace.v)  # equal rewards -> 0.5 a + 0.5 a = a
