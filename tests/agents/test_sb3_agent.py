"""Stable-Baselines3's TD3 behind the trainer's agent interface (``train.agent: sb3``, akhcfs_sumo.agents.sb3_td3).

The adapter's hyperparameters are TD3Config's (architecture, activations, rates, noises in the normalised space,
the policy delay through SB3's own counter), its random streams are its own, a short training through the
trainer writes a policy file whose actor is SB3's, an interrupted training resumes bit for bit, a bad value or a
missing SB3 is one clear error, and a record made before ``train.agent`` existed is a td3 training.
"""

from __future__ import annotations

import csv
import json
import math
import random
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

pytest.importorskip("stable_baselines3")

from akhcfs_sumo.agents import TD3Agent, TD3Config
from akhcfs_sumo.agents.sb3_td3 import SB3TD3Agent
from akhcfs_sumo.cli import main
from akhcfs_sumo.config import Config, build_config, config_hash
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import CheckpointError, ConfigError, UserError
from akhcfs_sumo.mdp import OBS_SCALE
from akhcfs_sumo.train import TrainConfig, Trainer, hparams_hash

SMALL_TD3 = dict(actor_hidden=(8, 8), critic_hidden=(16, 16), buffer_size=300, batch_size=16, start_steps=40,
                 update_after=30, update_every=5, policy_delay=3)
TRAIN = dict(total_steps=1200, eval_every=600, eval_events=2, checkpoint_every=600, holdout_fraction=0.2,
             agent="sb3", td3=TD3Config(start_steps=300, update_after=200, update_every=25, batch_size=32,
                                        buffer_size=2000))


def small_catalogue(catalogue) -> Catalogue:
    train = list(catalogue.subset("train"))[:12]
    return Catalogue(train, {e.event_id: "train" for e in train})


def feed(agent, n: int, seed: int = 0, update: bool = True) -> None:
    """``n`` transitions of a made-up task (actions from the agent), with the scheduled updates."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        o = rng.normal(size=agent.obs_dim)
        a = agent.act(o, explore=True)
        nxt = 0.9 * o + 0.1 * rng.normal(size=agent.obs_dim)
        agent.observe(o, a, float(-abs(o[0])), nxt, bool(rng.random() < 0.02))
        if update:
            agent.maybe_update()


def tensors(state) -> list[np.ndarray]:
    """Every tensor / array / number of a state dict in a fixed order (rng included)."""
    out: list[np.ndarray] = []

    def walk(o):
        if isinstance(o, torch.Tensor):
            out.append(o.detach().numpy().copy())
        elif isinstance(o, np.ndarray):
            out.append(o.copy())
        elif isinstance(o, dict):
            for k in sorted(o, key=str):
                walk(o[k])
        elif isinstance(o, (list, tuple)):
            for v in o:
                walk(v)
        elif isinstance(o, (int, float, bool)) and not (isinstance(o, float) and math.isnan(o)):
            out.append(np.array(o))

    walk(state)
    return out


def assert_same_state(a, b) -> None:
    ta, tb = tensors(a.state_dict()), tensors(b.state_dict())
    assert len(ta) == len(tb)
    for x, y in zip(ta, tb, strict=True):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------------------------------ hyperparameters


def test_networks_and_hyperparameters_are_td3configs():
    cfg = TD3Config(**{**SMALL_TD3, "actor_lr": 1e-3, "critic_lr": 2e-3, "gamma": 0.97, "tau": 0.01,
                       "target_noise": 0.15, "noise_clip": 0.4})
    agent = SB3TD3Agent(5, 1, -3.0, 3.0, cfg)
    m = agent.model
    for actor in (m.actor, m.actor_target):  # built with relu (the critics'), hidden units replaced by tanh
        kinds = [type(x) for x in actor.mu]
        assert kinds == [nn.Linear, nn.Tanh, nn.Linear, nn.Tanh, nn.Linear, nn.Tanh]
        assert [(x.in_features, x.out_features) for x in actor.mu if isinstance(x, nn.Linear)] == [(5, 8), (8, 8),
                                                                                                   (8, 1)]
    for critic in (m.critic, m.critic_target):
        assert len(critic.q_networks) == 2
        for q in critic.q_networks:
            assert [type(x) for x in q] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear]
            assert [(x.in_features, x.out_features) for x in q if isinstance(x, nn.Linear)] == [(6, 16), (16, 16),
                                                                                                (16, 1)]
    # the actor computes tanh(W3 tanh(W2 tanh(W1 x + b1) + b2) + b3)
    x = torch.randn(7, 5)
    lin = [layer for layer in m.actor.mu if isinstance(layer, nn.Linear)]
    h = torch.tanh(lin[1](torch.tanh(lin[0](x))))
    torch.testing.assert_close(agent.actor_torch(x), torch.tanh(lin[2](h)))
    assert (m.gamma, m.tau, m.batch_size, m.policy_delay) == (0.97, 0.01, 16, 3)
    assert (m.target_policy_noise, m.target_noise_clip) == (0.15, 0.4)  # added to the tanh output, in [-1, 1]
    assert m.replay_buffer.buffer_size == 300 and m.replay_buffer.n_envs == 1
    assert not m.replay_buffer.handle_timeout_termination and not m.replay_buffer.optimize_memory_usage
    assert m.device.type == "cpu" and m.action_noise is None
    feed(agent, 60)  # updates ran: SB3's train() sets the rates, the adapter keeps them per optimiser
    assert agent.critic_updates > 0
    for opt, lr in ((m.actor.optimizer, 1e-3), (m.critic.optimizer, 2e-3)):
        assert isinstance(opt, torch.optim.Adam)
        g = opt.param_groups[0]
        assert (g["lr"], g["betas"], g["eps"], g["weight_decay"]) == (lr, (0.9, 0.999), 1e-8, 0)
    # the other way round: relu actor, tanh critics
    other = SB3TD3Agent(5, 1, -3.0, 3.0, TD3Config(**{**SMALL_TD3, "actor_activation": "relu",
                                                       "critic_activation": "tanh"}))
    assert [type(x) for x in other.model.actor.mu] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear, nn.Tanh]
    assert [type(x) for x in other.model.critic.qf0] == [nn.Linear, nn.Tanh, nn.Linear, nn.Tanh, nn.Linear]
    assert other.export_actor_numpy().activation == "relu"


def test_exploration_noise_is_act_noise_in_the_normalised_space():
    cfg = TD3Config(**{**SMALL_TD3, "start_steps": 0, "act_noise": 0.1})
    agent = SB3TD3Agent(5, 1, -3.0, 3.0, cfg)
    obs = np.zeros((20000, 5))
    det = agent.act(obs, explore=False)
    assert np.all(det == det[0])  # deterministic
    noisy = agent.act(obs, explore=True)
    d = (noisy.astype(np.float64) - det) / 3.0  # back in [-1, 1] units
    assert abs(det[0, 0]) < 1.0  # far from the bounds: clipping leaves the noise as drawn
    assert d.std() == pytest.approx(0.1, rel=0.03)  # act_noise itself, not act_noise x half-range (0.3)
    # warm-up: uniform over the bounds, the same stream (and seed) as TD3Agent's; explore=False draws nothing
    warm = TD3Config(**SMALL_TD3)
    a, b = SB3TD3Agent(5, 1, -3.0, 3.0, warm), TD3Agent(5, 1, -3.0, 3.0, warm)
    a.act(obs[:3], explore=False)
    u = a.act(obs, explore=True)
    np.testing.assert_array_equal(u, b.act(obs, explore=True))
    assert -3.0 <= u.min() < -2.9 and 2.9 < u.max() <= 3.0 and abs(u.mean()) < 0.05


def test_policy_delay_and_schedule_by_the_counters():
    cfg = TD3Config(**SMALL_TD3)  # policy_delay 3, update_after 30, update_every 5
    agent, ours = SB3TD3Agent(5, 1, -1.0, 1.0, cfg), TD3Agent(5, 1, -1.0, 1.0, cfg)
    rng = np.random.default_rng(1)
    for _ in range(80):  # the same schedule as TD3Agent.maybe_update, step by step
        o, a = rng.normal(size=5), rng.uniform(-1, 1, size=1)
        for x in (agent, ours):
            x.observe(o, a, 0.0, o, False)
        assert agent.maybe_update() == ours.maybe_update()
        assert (agent.critic_updates, agent.actor_updates) == (ours.critic_updates, ours.actor_updates)
    assert agent.critic_updates == 5 * (80 // 5 - 30 // 5 + 1)

    def params(module):
        return [p.detach().clone() for p in module.parameters()]

    m = agent.model
    for _ in range(9):  # one gradient step at a time: the actor and every target move on every 3rd only
        before = {k: params(getattr(m, k)) for k in ("actor", "actor_target", "critic", "critic_target")}
        agent.update(1)
        moved = {k: any(not torch.equal(p, q) for p, q in zip(v, params(getattr(m, k)), strict=True))
                 for k, v in before.items()}
        delayed = agent.critic_updates % 3 == 0
        assert moved == {"actor": delayed, "actor_target": delayed, "critic": True, "critic_target": delayed}
        assert agent.actor_updates == agent.critic_updates // 3


def test_random_streams_are_the_agents_own():
    cfg = TD3Config(**SMALL_TD3)
    state = (random.getstate(), np.random.get_state()[1].copy(), torch.get_rng_state())
    a = SB3TD3Agent(5, 1, -1.0, 1.0, cfg)
    feed(a, 100)
    assert random.getstate() == state[0] and np.array_equal(np.random.get_state()[1], state[1])
    assert torch.equal(torch.get_rng_state(), state[2])  # construction and updates left the caller's streams
    b = SB3TD3Agent(5, 1, -1.0, 1.0, cfg)
    rng = np.random.default_rng(0)
    for _ in range(100):  # the caller draws from the global streams between the agent's calls
        np.random.rand(3), torch.rand(3), random.random()
        o = rng.normal(size=5)
        act = b.act(o, explore=True)
        b.observe(o, act, float(-abs(o[0])), 0.9 * o + 0.1 * rng.normal(size=5), bool(rng.random() < 0.02))
        b.maybe_update()
    assert a.critic_updates > 0
    assert_same_state(a, b)


# ------------------------------------------------------------------------------------------ checkpoints


def test_checkpoint_roundtrip_and_refusals(tmp_path: Path):
    cfg = TD3Config(**SMALL_TD3)
    a = SB3TD3Agent(5, 1, -2.0, 2.0, cfg)
    feed(a, 120)
    a.save(tmp_path / "a.pt")
    b = SB3TD3Agent(5, 1, -2.0, 2.0, cfg)
    b.restore(tmp_path / "a.pt")
    assert_same_state(a, b)
    c = SB3TD3Agent.load(tmp_path / "a.pt")
    feed(a, 70, seed=5)
    feed(c, 70, seed=5)
    assert_same_state(a, c)  # the continuation is the same too
    with pytest.raises(CheckpointError, match="batch_size"):
        SB3TD3Agent(5, 1, -2.0, 2.0, TD3Config(**{**SMALL_TD3, "batch_size": 8})).restore(tmp_path / "a.pt")
    with pytest.raises(CheckpointError, match="action bounds"):
        SB3TD3Agent(5, 1, -3.0, 3.0, cfg).restore(tmp_path / "a.pt")
    TD3Agent(5, 1, -2.0, 2.0, cfg).save(tmp_path / "ours.pt")
    with pytest.raises(CheckpointError, match="not a Stable-Baselines3"):
        b.restore(tmp_path / "ours.pt")
    with pytest.raises(CheckpointError, match="not a TD3 agent checkpoint"):
        TD3Agent(5, 1, -2.0, 2.0, cfg).restore(tmp_path / "a.pt")
    raw = bytearray((tmp_path / "a.pt").read_bytes())
    (tmp_path / "cut.pt").write_bytes(bytes(raw[: len(raw) // 2]))
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        b.restore(tmp_path / "cut.pt")


# ------------------------------------------------------------------------------------------ through the trainer


def test_trainer_with_sb3_writes_a_policy_of_sb3s_actor(catalogue, tmp_path: Path):
    from akhcfs_sumo.controllers import make_controller
    from akhcfs_sumo.export import check_export, random_states
    from akhcfs_sumo.policy import Policy

    tr = Trainer(TrainConfig(**{**TRAIN, "total_steps": 2400}), Config(), small_catalogue(catalogue),
                 tmp_path / "t", progress=False)
    assert isinstance(tr.agent, SB3TD3Agent)
    tr.train()
    agent = tr.agent
    assert agent.env_steps >= 2400 and agent.critic_updates > 1000
    assert agent.actor_updates == agent.critic_updates // 2
    rec = json.loads((tmp_path / "t" / "train.json").read_text())
    assert rec["hyperparameters"]["train"]["agent"] == "sb3" and rec["critic_updates"] == agent.critic_updates
    log = list(csv.DictReader((tmp_path / "t" / "train_log.csv").open()))
    assert len(log) == 4 and math.isfinite(float(log[-1]["critic_loss"]))
    last = tmp_path / "t" / "snapshots" / f"step_{agent.env_steps}.pt"
    states = random_states(500)
    reference = lambda s: agent.scale_action(agent.actor_torch(s / np.asarray(OBS_SCALE)).numpy())  # noqa: E731
    assert check_export(last, reference, states, tol=1e-5) < 1e-5  # the file's actor is SB3's
    pol = Policy(last, (32, 16))
    assert pol.activation == "tanh" and [w.shape for w in pol.weights] == [(5, 32), (32, 16), (16, 1)]
    np.testing.assert_allclose(pol(states).reshape(-1), agent.act(states / np.asarray(OBS_SCALE), False).reshape(-1),
                               atol=1e-5)
    ctl = make_controller("td3", build_config("td3", None, ["policy=" + json.dumps({"path": str(last)})]))
    assert ctl.describe()["trained_steps"] == agent.env_steps
    assert (tmp_path / "t" / "best_policy.pt").is_file()


def test_trainer_with_sb3_resumes_exactly(catalogue, tmp_path: Path):
    cat = small_catalogue(catalogue)
    full = Trainer(TrainConfig(**TRAIN), Config(), cat, tmp_path / "full", progress=False)
    full.train()
    half = Trainer(TrainConfig(**TRAIN), Config(), cat, tmp_path / "half", progress=False)
    half.train(until=TRAIN["total_steps"] // 2 + 7)  # stops mid-episode, between two update bursts
    assert half.run is not None
    resumed = Trainer(TrainConfig(**TRAIN), Config(), cat, tmp_path / "half", progress=False)
    resumed.resume()
    assert resumed.agent.env_steps == half.agent.env_steps
    resumed.train()
    assert resumed.agent.env_steps == full.agent.env_steps and full.agent.critic_updates > 0
    assert_same_state(full.agent, resumed.agent)  # networks, optimisers, buffer, counters, every random stream
    logs = [list(csv.DictReader((tmp_path / n / "train_log.csv").open())) for n in ("full", "half")]
    timing = {"steps_per_s", "wall_s"}
    stop = str(half.agent.env_steps)  # train(until=) ends with an evaluation there, which the full run has not
    assert [{k: v for k, v in r.items() if k not in timing} for r in logs[0]] == [
        {k: v for k, v in r.items() if k not in timing} for r in logs[1] if r["env_steps"] != stop]
    # a td3 training's checkpoint is not resumed as sb3 (other hyperparameters)
    td3 = Trainer(TrainConfig(**{**TRAIN, "agent": "td3"}), Config(), cat, tmp_path / "half", progress=False)
    with pytest.raises(CheckpointError, match="other hyperparameters"):
        td3.resume()


# ------------------------------------------------------------------------------------------ errors, compatibility


def test_bad_agent_value_is_a_config_error(catalogue, tmp_path: Path, capsys):
    with pytest.raises(ConfigError, match=r"'agent'.*'td3', 'sb3'.*'sb4'"):
        Trainer(TrainConfig(agent="sb4"), Config(), small_catalogue(catalogue), tmp_path / "x", progress=False)
    code = main(["train", "--out", str(tmp_path / "t"), "--train-set", "agent=sb4", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "agent" in err and len(err.strip().splitlines()) == 1


def test_missing_sb3_names_the_extra(catalogue, tmp_path: Path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import fails as without the package
    with pytest.raises(UserError, match=r"`sb3` extra.*make \.venv/\.extras"):
        Trainer(TrainConfig(agent="sb3"), Config(), small_catalogue(catalogue), tmp_path / "x", progress=False)
    code = main(["train", "--out", str(tmp_path / "t"), "--train-set", "agent=sb3", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "sb3" in err and ".extras" in err and len(err.strip().splitlines()) == 1
    code = main(["study", "--quick", "--seeds", "0", "--out", str(tmp_path / "st"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "--no-peer" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "st" / "train").exists()  # refused before anything ran


def test_records_without_agent_key_are_td3_trainings(catalogue, tmp_path: Path):
    from akhcfs_sumo.study.training import finished

    cat = small_catalogue(catalogue)
    tr = Trainer(TrainConfig(**{**TRAIN, "agent": "td3"}), Config(), cat, tmp_path / "t", progress=False)
    assert tr.hparams["train"]["agent"] == "td3"
    old = {**tr.hparams, "train": {k: v for k, v in tr.hparams["train"].items() if k != "agent"}}
    assert hparams_hash(tr.hparams) == hparams_hash(old) == config_hash(old)  # the hash written before the switch
    sb3 = Trainer(TrainConfig(**TRAIN), Config(), cat, tmp_path / "t", progress=False)
    assert hparams_hash(sb3.hparams) != hparams_hash(old)
    # a train.json of the earlier version (no agent key) is this td3 training, finished; not the sb3 one
    (tmp_path / "t").mkdir()
    (tmp_path / "t" / "train.json").write_text(json.dumps({"hyperparameters": json.loads(json.dumps(old)),
                                                           "env_steps": TRAIN["total_steps"]}))
    assert finished(tmp_path / "t", tr)
    with pytest.raises(UserError, match="other hyperparameters"):
        finished(tmp_path / "t", sb3)
    # and a trainer_state.json of the earlier version is resumed by td3
    tr.train(until=300)
    state = json.loads((tmp_path / "t" / "trainer_state.json").read_text())
    assert state["hparams_hash"] == config_hash(old)
    again = Trainer(TrainConfig(**{**TRAIN, "agent": "td3"}), Config(), cat, tmp_path / "t", progress=False)
    again.resume()
    assert again.agent.env_steps == tr.agent.env_steps


# ------------------------------------------------------------------------------------------ the same transitions


def test_td3_and_sb3_learn_from_the_same_transitions(catalogue, tmp_path: Path):
    """One seed: the trainer's environment hands both learners the same transitions (obs, action, reward, next obs,
    terminal) over the random start, where both act from the same stream; collisions included."""
    cat = small_catalogue(catalogue)
    td3 = TD3Config(start_steps=800, update_after=5000, buffer_size=2000)
    buffers = {}
    for agent in ("td3", "sb3"):
        tcfg = TrainConfig(total_steps=800, eval_every=10**6, checkpoint_every=10**6, holdout_fraction=0.0,
                           agent=agent, td3=td3)
        tr = Trainer(tcfg, Config(), cat, tmp_path / agent, progress=False)
        tr.train()
        buffers[agent] = tr.agent
    ours, theirs = buffers["td3"].buffer, buffers["sb3"]._buffer
    n = len(ours)
    assert n == theirs.size() >= 800
    rows = ours.data[:n]
    np.testing.assert_array_equal(rows[:, ours.sl_obs], theirs.observations[:n, 0])
    np.testing.assert_array_equal(rows[:, ours.sl_act], theirs.actions[:n, 0])  # both normalised to [-1, 1]
    np.testing.assert_array_equal(rows[:, ours.col_rew], theirs.rewards[:n, 0])
    np.testing.assert_array_equal(rows[:, ours.sl_next_obs], theirs.next_observations[:n, 0])
    np.testing.assert_array_equal(rows[:, ours.col_done], theirs.dones[:n, 0])
    assert rows[:, ours.col_done].sum() >= 2  # collisions happened, and ended the colliders' transitions


def test_sb3_learn_on_the_vector_env_stores_the_platoon_envs_transitions(catalogue):
    """SB3's own loop on CarFollowingSB3VecEnv stores, per AV, the transitions of the platoon env the trainer steps:
    the same observations, rewards and next observations, terminal (done, not a time limit) where the env's
    terminal rule says so."""
    from stable_baselines3 import TD3

    from akhcfs_sumo.envs.car_following import CarFollowingPlatoonEnv
    from akhcfs_sumo.envs.sb3 import CarFollowingSB3VecEnv

    events, scenarios = list(catalogue.subset("train"))[:3], ["AAA", "HAA"]

    class Recording(CarFollowingSB3VecEnv):
        sent: list[np.ndarray]

        def step_async(self, actions: np.ndarray) -> None:
            self.sent.append(np.array(actions))
            super().step_async(actions)

    venv = Recording(events=events, scenarios=scenarios, seed=0)
    venv.sent = []
    model = TD3("MlpPolicy", venv, seed=0, learning_starts=10**6, policy_kwargs={"net_arch": [8]})
    model.learn(5 * 200)
    rb, n = model.replay_buffer, len(venv.sent)
    assert rb.pos == n == 200
    # the reference: one platoon env per scenario, events drawn as the vector env draws them
    rng = np.random.default_rng(0)
    platoons = [CarFollowingPlatoonEnv(events, [sc]) for sc in scenarios]
    slots = [[0, 1, 2], [3, 4]]
    obs = [p.reset(options={"event": events[int(rng.integers(3))]})[0] for p in platoons]
    ended = 0
    for t in range(n):
        for g, (p, s) in enumerate(zip(platoons, slots, strict=True)):
            nxt, r, term, _, _ = p.step(venv.sent[t][s])
            np.testing.assert_array_equal(rb.observations[t, s], obs[g].astype(np.float32))
            np.testing.assert_array_equal(rb.rewards[t, s], r.astype(np.float32))
            np.testing.assert_array_equal(rb.next_observations[t, s], nxt.astype(np.float32))
            np.testing.assert_array_equal(rb.dones[t, s] * (1 - rb.timeouts[t, s]), term.astype(np.float32))
            obs[g] = nxt
            if p.done:
                ended += int(term.any())
                obs[g] = p.reset(options={"event": events[int(rng.integers(3))]})[0]
    assert ended >= 2  # collisions ended some AVs' transitions
