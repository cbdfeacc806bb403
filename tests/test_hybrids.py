"""TD3 controller (policy file, numpy forward) and HCFS (Eqs. 1-2, Pseudo-code 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.controllers.lookahead import Lookahead
from akhcfs_sumo.controllers.td3 import Policy, TD3Controller, save_policy
from akhcfs_sumo.errors import CheckpointError
from akhcfs_sumo.mdp import OBS_SCALE, observation
from akhcfs_sumo.sim.run import run_event
from akhcfs_sumo.vehicles.platoon import PlatoonState


@pytest.fixture
def policy_file(tmp_path: Path) -> Path:
    from akhcfs_sumo.agents.td3 import TD3Agent, TD3Config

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


def test_bad_policy_files(tmp_path: Path, policy_file):
    path, _ = policy_file
    bad = tmp_path / "text.pt"
    bad.write_text("this is not a checkpoint")
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(path.read_bytes()[: len(path.read_bytes()) // 2])
    for p, pattern in ((bad, "not a readable"), (trunc, "not a readable"), (tmp_path / "missing.pt", "does not exist")):
        with pytest.raises(CheckpointError, match=pattern) as e:
            Policy(p)
        assert str(p) in str(e.value)
    with pytest.raises(CheckpointError, match=r"hidden layers \[32, 16\].*expects \[64, 64\]"):
        Policy(path, expect_hidden=(64, 64))
    import torch

    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": [torch.zeros(3)]}, foreign)
    with pytest.raises(CheckpointError, match="not an akhcfs TD3 policy"):
        Policy(foreign)


class Const(Controller):
    name = "const"

    def __init__(self, a: float) -> None:
        self.a = a

    def act(self, state, ego):
        return self.a


def test_hcfs_uses_rl_alone_when_its_reward_is_higher_else_blends():
    cfg = Config()
    # gap 20 m at 15 m/s behind a leader at 15 m/s: CACC wants to close the gap (accelerate hard).
    s = PlatoonState(0, [100.0, 75.0], [15.0, 15.0], [0.0, 0.0], (False, True), 5.0, 0.1)
    look = Lookahead(cfg)
    for a_rl in (-3.0, 0.0, 0.3, 3.0):
        h = HCFSController(cfg, rl=Const(a_rl))
        h.reset("A", cfg)
        a = h.act(s, 1)
        _, a_cacc, r_rl, r_cacc = h.last[1]
        assert r_rl == look.one_step_reward(s, 1, a_rl) and r_cacc == look.one_step_reward(s, 1, a_cacc)
        if r_rl > r_cacc:
            assert a == a_rl
        else:
            assert a == pytest.approx(0.5 * a_cacc + 0.5 * a_rl)
    # a clearly bad RL action (full braking with a large gap) is blended; CACC itself is never worse than itself
    h = HCFSController(cfg, rl=Const(-3.0))
    h.reset("A", cfg)
    assert h.act(s, 1) == pytest.approx(0.5 * h.last[1][1] - 1.5)


def test_hcfs_with_cacc_as_rl_is_cacc(sine_event):
    cfg = Config()
    h = HCFSController(cfg, rl=make_controller("cacc", cfg))
    r1 = run_event(sine_event, "HAAA", h, cfg)
    r2 = run_event(sine_event, "HAAA", make_controller("cacc", cfg), cfg)
    np.testing.assert_array_equal(r1.trace.v, r2.trace.v)  # equal rewards -> 0.5 a + 0.5 a = a
