"""TD3 agent: seeding, resume, export, action scaling, terminal handling, checkpoints, learning."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from akhcfs_sumo.agents import TD3Agent, TD3Config, evaluate, networks, train_on_env
from akhcfs_sumo.errors import CheckpointError, ConfigError
from akhcfs_sumo.policy import act as policy_act

REPO = Path(__file__).resolve().parents[2]


class LineEnv(gym.Env):
    """1-D point x' = x + gain a, reward -x^2; terminal (real) when |x| > 2, start x0 ~ U(-1.5, 1.5)."""

    def __init__(self, low: float = -1.0, high: float = 1.0, gain: float = 0.2) -> None:
        self.gain = gain
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Box(np.float32(low), np.float32(high), (1,), np.float32)
        self.x = 0.0
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.array([self.x, self.t / 10.0], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1.5, 1.5))
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        a = float(np.clip(action[0], self.action_space.low[0], self.action_space.high[0]))
        self.x += self.gain * a
        self.t += 1
        return self._obs(), -self.x ** 2, abs(self.x) > 2.0, False, {}


class BanditEnv(gym.Env):
    """One-step task: observe x ~ U(-1, 1), the best action is a* = 0.5 + x, reward -(a - a*)^2."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = spaces.Box(np.float32(-2.0), np.float32(3.0), (1,), np.float32)
        self.x = 0.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(-1.0, 1.0))
        return np.array([self.x], dtype=np.float32), {}

    def step(self, action):
        r = -(float(action[0]) - (0.5 + self.x)) ** 2
        return np.array([self.x], dtype=np.float32), r, True, False, {}


def line_env(limit: int = 15) -> gym.Env:
    return TimeLimit(LineEnv(), max_episode_steps=limit)


SMALL = dict(actor_hidden=(8, 8), critic_hidden=(16, 16), buffer_size=300, batch_size=16, start_steps=40,
             update_after=30, update_every=5, policy_delay=3)


def small_cfg(**kw) -> TD3Config:
    return TD3Config(**{**SMALL, **kw})


def make_agent(cfg: TD3Config, env: gym.Env | None = None) -> TD3Agent:
    env = env or line_env()
    return TD3Agent(env.observation_space.shape[0], env.action_space.shape[0], env.action_space.low,
                    env.action_space.high, cfg)


def run_steps(env: gym.Env, agent: TD3Agent, n: int, obs: np.ndarray) -> np.ndarray:
    """Continue an interaction for n steps from ``obs``; returns the observation to continue from."""
    for _ in range(n):
        a = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(a)
        agent.observe(obs, a, r, nxt, term)
        agent.maybe_update()
        obs = env.reset()[0] if term or trunc else nxt
    return obs


def assert_same_state(a: TD3Agent, b: TD3Agent) -> None:
    for name in ("actor", "critic", "actor_target", "critic_target"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    for opt in ("actor_opt", "critic_opt"):
        sa, sb = getattr(a, opt).state_dict(), getattr(b, opt).state_dict()
        for k in ("exp_avg", "exp_avg_sq", "step"):
            assert torch.equal(sa[k], sb[k]), (opt, k)
    assert a.buffer.size == b.buffer.size and a.buffer.ptr == b.buffer.ptr
    assert np.array_equal(a.buffer.data, b.buffer.data)
    assert (a.env_steps, a.critic_updates, a.actor_updates) == (b.env_steps, b.critic_updates, b.actor_updates)


# ----------------------------------------------------------------------------------------------- config


def test_config_defaults_follow_table_2() -> None:
    c = TD3Config()
    assert c.actor_hidden == (32, 16) and c.actor_activation == "tanh"
    assert (c.buffer_size, c.actor_lr, c.critic_lr) == (20000, 1e-3, 1e-3)
    assert (c.act_noise, c.target_noise) == (0.1, 0.2)
    assert isinstance(c.policy_delay, int)


def test_config_unknown_key_names_it() -> None:
    with pytest.raises(ConfigError, match="polcy_delay"):
        TD3Config.from_dict({"polcy_delay": 500})


def test_config_from_dict_roundtrip_and_validation() -> None:
    c = TD3Config.from_dict({"critic_hidden": [32, 16], "policy_delay": 500, "seed": 3})
    assert c.critic_hidden == (32, 16) and c.policy_delay == 500
    assert TD3Config.from_dict(c.to_dict()) == c
    with pytest.raises(ConfigError, match="policy_delay"):
        TD3Config.from_dict({"policy_delay": 0})
    with pytest.raises(ConfigError, match="batch_size"):
        TD3Config.from_dict({"batch_size": "big"})
    with pytest.raises(ConfigError, match="actor_activation"):
        TD3Config.from_dict({"actor_activation": "sigmoid"})


# ----------------------------------------------------------------------------------------------- seeding, resume


def test_same_seed_identical_training_different_seed_differs() -> None:
    runs = []
    for seed in (7, 7, 8):
        agent = make_agent(small_cfg(seed=seed))
        hist = train_on_env(line_env(), agent, 400)
        runs.append((agent, hist))
    (a, ha), (b, hb), (c, _) = runs
    assert a.critic_updates > 50 and a.actor_updates > 10
    assert_same_state(a, b)
    assert ha.episode_returns == hb.episode_returns
    obs = np.array([0.3, 0.1], dtype=np.float32)
    assert np.array_equal(a.act(obs, explore=True), b.act(obs, explore=True))
    assert not torch.equal(a.actor, c.actor)


def test_resume_is_exact(tmp_path: Path) -> None:
    n1, n2 = 253, 247  # the save falls inside an update_every period and a policy_delay period
    env_a, env_b = line_env(), line_env()
    ref = make_agent(small_cfg(seed=1))
    run_steps(env_a, ref, n1 + n2, env_a.reset(seed=5)[0])

    first = make_agent(small_cfg(seed=1))
    obs = run_steps(env_b, first, n1, env_b.reset(seed=5)[0])
    path = first.save(tmp_path / "ck.pt")
    del first
    resumed = TD3Agent.load(path)
    run_steps(env_b, resumed, n2, obs)
    assert resumed.env_steps == n1 + n2
    assert_same_state(ref, resumed)
    o = np.array([0.5, 0.0], dtype=np.float32)
    assert np.array_equal(ref.act(o, explore=True), resumed.act(o, explore=True))


def test_restore_into_existing_agent(tmp_path: Path) -> None:
    a = make_agent(small_cfg())
    train_on_env(line_env(), a, 200)
    a.save(tmp_path / "a.pt")
    b = make_agent(small_cfg())
    b.restore(tmp_path / "a.pt")
    assert_same_state(a, b)
    assert list(tmp_path.iterdir()) == [tmp_path / "a.pt"]  # no temp file left behind


# ----------------------------------------------------------------------------------------------- acting, export


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_export_numpy_equals_torch(activation: str) -> None:
    agent = make_agent(small_cfg(actor_hidden=(32, 16), actor_activation=activation))
    train_on_env(line_env(), agent, 150)
    exp = agent.export_actor_numpy()
    obs = np.random.default_rng(0).normal(size=(64, 2)).astype(np.float32) * 3
    ref = agent.actor_torch(obs).numpy()
    assert np.max(np.abs(exp.forward(obs) - ref)) < 1e-6
    for o in obs[:8]:
        assert np.max(np.abs(exp.forward(o) - ref[obs.tolist().index(o.tolist())])) < 1e-6
        assert np.allclose(exp(o), agent.act(o, explore=False), atol=1e-6)
    # the snapshot is evaluated by the package's one actor forward pass (akhcfs_sumo.policy.act)
    net = exp.net()
    assert list(net.dims) == [2, 32, 16, 1] and net.relu is (activation == "relu")
    np.testing.assert_array_equal(exp.forward(obs), policy_act(exp.net(normalised=True), obs))
    np.testing.assert_array_equal(exp(obs), policy_act(net, obs).astype(np.float32))
    # a snapshot: later training does not change it
    w0 = exp.weights[0].copy()
    train_on_env(line_env(), agent, 100)
    assert np.array_equal(exp.weights[0], w0) and not np.array_equal(agent.export_actor_numpy().weights[0], w0)


def test_explore_false_is_deterministic_and_within_arbitrary_bounds() -> None:
    low, high = np.array([-3.0, 0.5]), np.array([1.0, 2.5])
    agent = TD3Agent(3, 2, low, high, small_cfg(start_steps=0))
    state = agent._rng_act.bit_generator.state
    obs = np.random.default_rng(1).normal(size=(200, 3)) * 10  # large inputs saturate the output tanh
    acts = np.stack([agent.act(o, explore=False) for o in obs])
    assert np.array_equal(acts, np.stack([agent.act(o, explore=False) for o in obs]))
    assert agent._rng_act.bit_generator.state == state  # no random stream touched
    assert np.all(acts >= low.astype(np.float32)) and np.all(acts <= high.astype(np.float32))
    noisy = np.stack([agent.act(o, explore=True) for o in obs])
    assert np.all(noisy >= low.astype(np.float32)) and np.all(noisy <= high.astype(np.float32))
    assert not np.array_equal(noisy, acts)


def test_action_scaling_to_arbitrary_bounds() -> None:
    low, high = np.array([-3.0, 0.5]), np.array([1.0, 2.5])
    agent = TD3Agent(3, 2, low, high, small_cfg(start_steps=1000))
    np.testing.assert_allclose(agent.scale_action(np.array([-1.0, 1.0])), [-3.0, 2.5])
    np.testing.assert_allclose(agent.scale_action(np.array([0.0, 0.0])), [-1.0, 1.5])
    np.testing.assert_allclose(agent.normalize_action(np.array([1.0, 0.5])), [1.0, -1.0])
    np.testing.assert_allclose(agent.normalize_action(np.array([9.0, -9.0])), [1.0, -1.0])  # clipped
    obs = np.zeros(3)
    expected = (high + low) / 2 + (high - low) / 2 * agent.actor_torch(obs).numpy()[0]
    np.testing.assert_allclose(agent.act(obs, explore=False), expected, atol=1e-6)
    warm = np.stack([agent.act(obs, explore=True) for _ in range(2000)])  # uniform warm-up over the box
    assert np.all(warm.min(0) < low + 0.05) and np.all(warm.max(0) > high - 0.05)
    # the stored action is the executed one, normalised
    agent.observe(obs, np.array([1.0, 0.5]), 0.0, obs, False)
    np.testing.assert_allclose(agent.buffer.data[0, agent.buffer.sl_act], [1.0, -1.0])
    with pytest.raises(ValueError, match="bounds"):
        TD3Agent(3, 1, -np.inf, 1.0, small_cfg())


# ----------------------------------------------------------------------------------------------- terminal flags


def test_truncation_is_not_terminal() -> None:
    env = TimeLimit(LineEnv(gain=0.6), max_episode_steps=6)
    agent = make_agent(small_cfg(start_steps=10_000, update_after=10_000, buffer_size=1000), env)
    flags = []
    obs, _ = env.reset(seed=0)
    for _ in range(300):
        a = agent.act(obs, explore=True)
        nxt, r, term, trunc, _ = env.step(a)
        flags.append((term, trunc))
        agent.observe(obs, a, r, nxt, term)
        obs = env.reset()[0] if term or trunc else nxt
    done = agent.buffer.data[:300, agent.buffer.col_done]
    term = np.array([t for t, _ in flags])
    trunc = np.array([u and not t for t, u in flags])
    assert term.any() and trunc.any()
    assert np.array_equal(done == 1.0, term) and np.all(done[trunc] == 0.0)
    # train_on_env stores the same flags
    agent2 = make_agent(small_cfg(start_steps=10_000, update_after=10_000, buffer_size=1000), env)
    hist = train_on_env(env, agent2, 300, seed=0)
    assert np.array_equal(agent2.buffer.data[:300, agent2.buffer.col_done], done)
    assert any(n == 6 for n in hist.episode_lengths)


def test_td_target_bootstraps_unless_terminated() -> None:
    cfg = small_cfg(target_noise=0.0, gamma=0.9)
    agent = make_agent(cfg)
    s, s2 = np.array([0.2, 0.1], np.float32), np.array([0.4, 0.2], np.float32)
    agent.observe(s, np.array([0.5]), 1.5, s2, False)  # e.g. cut by the time limit
    agent.observe(s, np.array([0.5]), 1.5, s2, True)  # real terminal state
    rows = torch.from_numpy(agent.buffer.data[:2].copy()).view(1, 2, -1)
    with torch.no_grad():
        y = agent._td_targets(rows, torch.zeros(1, 2, 1))[0, :, 0]
        pi2 = networks._forward(agent._aw_t, agent._ab_t, "tanh", True, torch.from_numpy(s2[None]))
    q2 = agent.critic_torch(s2[None], agent.scale_action(pi2.numpy()), target=True)[:, 0, 0]
    assert y[0].item() == pytest.approx(1.5 + 0.9 * min(q2[0].item(), q2[1].item()), abs=1e-5)
    assert y[1].item() == pytest.approx(1.5, abs=1e-7)


# ----------------------------------------------------------------------------------------------- update rules


def test_policy_delay_counts_critic_updates_across_bursts() -> None:
    agent = make_agent(small_cfg(policy_delay=3, start_steps=0))
    train_on_env(line_env(), agent, 20)  # below update_after: no update yet
    assert agent.critic_updates == 0
    targets = (agent.actor_target.clone(), agent.critic_target.clone())
    agent.update(2)
    assert (agent.critic_updates, agent.actor_updates) == (2, 0)
    assert torch.equal(agent.actor_target, targets[0]) and torch.equal(agent.critic_target, targets[1])
    agent.update(2)  # the 3rd critic update of the run triggers the actor, across the burst boundary
    assert (agent.critic_updates, agent.actor_updates) == (4, 1)
    assert not torch.equal(agent.actor_target, targets[0])
    agent.update(8)
    assert (agent.critic_updates, agent.actor_updates) == (12, 4)


def test_maybe_update_schedule() -> None:
    agent = make_agent(small_cfg(update_after=30, update_every=5))
    train_on_env(line_env(), agent, 29)
    assert agent.critic_updates == 0
    train_on_env(line_env(), agent, 1)  # the 30th transition: first burst of 5
    assert agent.critic_updates == 5
    train_on_env(line_env(), agent, 12)  # transitions 35 and 40
    assert agent.critic_updates == 15


def autograd_mlp(ws: list[torch.Tensor], bs: list[torch.Tensor], activation: str, out_tanh: bool,
                 x: torch.Tensor) -> torch.Tensor:
    """The agent's MLP written with differentiable torch ops (the reference of the hand-written passes)."""
    act = {"tanh": torch.tanh, "relu": torch.relu}[activation]
    for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
        x = torch.baddbmm(b, x, w) if w.dim() == 3 else torch.addmm(b, x, w)
        x = act(x) if i < len(ws) - 1 else (torch.tanh(x) if out_tanh else x)
    return x


@pytest.mark.parametrize("activation", ["tanh", "relu"])
def test_hand_written_gradients_equal_autograd(activation: str) -> None:
    agent = make_agent(small_cfg(actor_activation=activation, critic_activation=activation, start_steps=0))
    train_on_env(line_env(), agent, 60)
    rows = agent.buffer.sample(np.random.default_rng(0), 1, 16)[0]
    y = torch.randn(16, 1)
    # critic: autograd on a copy
    cp = agent.critic.clone().requires_grad_(True)
    ws, bs = agent._c_layout.views(cp)
    x = rows[:, agent.buffer.sl_obs_act].unsqueeze(0).expand(2, -1, -1)
    loss = (autograd_mlp(ws, bs, activation, False, x) - y).square().sum() / 16
    (g_ref,) = torch.autograd.grad(loss, cp)
    agent._critic_step(x, y)
    torch.testing.assert_close(agent._critic_grad, g_ref, rtol=1e-5, atol=1e-7)
    # actor: autograd through the (now updated) first critic head
    cp = agent.critic.clone().requires_grad_(True)
    ws, bs = agent._c_layout.views(cp)
    ap = agent.actor.clone().requires_grad_(True)
    aw, ab = agent._a_layout.views(ap)
    obs = rows[:, agent.buffer.sl_obs]
    pi = autograd_mlp(aw, ab, activation, True, obs)
    q1 = autograd_mlp([w[0] for w in ws], [b[0] for b in bs], activation, False, torch.cat((obs, pi), 1))
    (g_ref,) = torch.autograd.grad(-q1.mean(), ap)
    agent._actor_step(rows)
    torch.testing.assert_close(agent._actor_grad, g_ref, rtol=1e-5, atol=1e-7)


def test_adam_matches_torch_optim() -> None:
    p = torch.randn(50)
    g = torch.zeros(50)
    ref_p = p.clone().requires_grad_(True)
    mine = networks._Adam(p, g, 1e-3)
    ref = torch.optim.Adam([ref_p], lr=1e-3)
    gen = torch.Generator().manual_seed(0)
    for _ in range(30):
        grad = torch.randn(50, generator=gen)
        g.copy_(grad)
        ref_p.grad = grad.clone()
        mine.step()
        ref.step()
    torch.testing.assert_close(p, ref_p.detach(), rtol=1e-6, atol=1e-7)


# ----------------------------------------------------------------------------------------------- checkpoints


@pytest.fixture
def checkpoint(tmp_path: Path) -> Path:
    agent = make_agent(small_cfg())
    train_on_env(line_env(), agent, 120)
    return agent.save(tmp_path / "agent.pt")


def _expect_error(path: Path, match: str, **kw) -> str:
    with pytest.raises(CheckpointError, match=match) as info:
        TD3Agent.load(path, **kw)
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg
    return msg


def test_checkpoint_corrupt_bytes(checkpoint: Path) -> None:
    data = bytearray(checkpoint.read_bytes())
    for k in range(len(data) // 3, len(data) // 3 + 64):  # inside the tensor data: torch reads it silently
        data[k] ^= 0x5A
    bad = checkpoint.with_name("corrupt.pt")
    bad.write_bytes(bytes(data))
    _expect_error(bad, "corrupt")


def test_checkpoint_truncated(checkpoint: Path) -> None:
    bad = checkpoint.with_name("truncated.pt")
    bad.write_bytes(checkpoint.read_bytes()[: checkpoint.stat().st_size // 2])
    _expect_error(bad, "corrupt or truncated")


def test_checkpoint_text_file_renamed(tmp_path: Path) -> None:
    bad = tmp_path / "notes.pt"
    bad.write_text("these are my notes, not a checkpoint\n")
    _expect_error(bad, "not a readable torch checkpoint")
    (tmp_path / "empty.pt").write_bytes(b"")
    _expect_error(tmp_path / "empty.pt", "not a readable torch checkpoint")
    _expect_error(tmp_path / "missing.pt", "no such file")


def test_checkpoint_foreign_torch_file(tmp_path: Path) -> None:
    other = tmp_path / "model.pt"
    torch.save({"weight": torch.zeros(3)}, other)
    _expect_error(other, "not a TD3 agent checkpoint")


def test_checkpoint_other_network_size_or_dims(checkpoint: Path) -> None:
    _expect_error(checkpoint, "critic_hidden", cfg=small_cfg(critic_hidden=(32, 32)))
    _expect_error(checkpoint, "obs_dim 2 in the file, 5 expected", obs_dim=5)
    other = TD3Agent(2, 1, -1.0, 1.0, small_cfg(actor_hidden=(16, 16)))
    with pytest.raises(CheckpointError, match="actor_hidden") as info:
        other.restore(checkpoint)
    assert str(checkpoint) in str(info.value)
    wider = TD3Agent(5, 1, -1.0, 1.0, small_cfg())
    with pytest.raises(CheckpointError, match="obs_dim"):
        wider.restore(checkpoint)


def test_checkpoint_holds_only_safe_types(checkpoint: Path) -> None:
    payload = torch.load(checkpoint, weights_only=True)
    allowed = (torch.Tensor, int, float, str, bool, type(None))

    def walk(o):
        if isinstance(o, dict):
            for k, v in o.items():
                assert isinstance(k, (str, int))
                walk(v)
        elif isinstance(o, (list, tuple)):
            for v in o:
                walk(v)
        else:
            assert isinstance(o, allowed), type(o)

    walk(payload)
    assert payload["state"]["replay"]["data"].shape[0] == payload["state"]["replay"]["size"] == 120


# ----------------------------------------------------------------------------------------------- learning


def test_learns_a_one_step_task_quickly() -> None:
    env = BanditEnv()
    cfg = TD3Config(actor_hidden=(32, 16), critic_hidden=(64, 64), batch_size=64, start_steps=300,
                    update_after=300, update_every=1, buffer_size=5000, seed=0)
    agent = TD3Agent(1, 1, env.action_space.low, env.action_space.high, cfg)
    xs = np.linspace(-1, 1, 41, dtype=np.float32)[:, None]

    def greedy_mse() -> float:
        return float(np.mean((np.stack([agent.act(x, explore=False) for x in xs])[:, 0] - (0.5 + xs[:, 0])) ** 2))

    before = greedy_mse()
    train_on_env(env, agent, 2000)
    after = greedy_mse()
    assert before > 0.3 and after < 0.05 * before and after < 0.02, (before, after)


def test_evaluate_is_deterministic() -> None:
    agent = make_agent(small_cfg())
    train_on_env(line_env(), agent, 150)
    env = line_env()
    assert evaluate(env, agent, 3, seed=4) == evaluate(env, agent, 3, seed=4)


def test_train_on_env_history_and_callback() -> None:
    agent = make_agent(small_cfg())
    seen = []

    def cb(step, ag, hist):
        seen.append(step)
        return len(hist.eval_steps) < 2

    hist = train_on_env(line_env(), agent, 400, eval_env=line_env(), eval_every=100, eval_episodes=2, callback=cb)
    assert hist.stopped_early and hist.steps == 200 and hist.eval_steps == [100, 200]
    assert len(hist.eval_returns[0]) == 2 and hist.steps_per_second > 0 and seen


def test_benchmark_smoke(tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    res = subprocess.run([sys.executable, str(REPO / "benchmarks" / "td3_pendulum.py"), "--smoke", "--out", str(out)],
                         capture_output=True, text=True, timeout=120, check=False)
    assert res.returncode == 0, res.stderr[-2000:]
    import json

    data = json.loads(out.read_text())
    assert data["smoke"]["steps"] == 1500 and "machine" in data["provenance"]
