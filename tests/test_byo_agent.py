"""Bring your own agent (issue 12 item 5): --policy, the exporter, controller plugins, training hooks, the
all-AV env, torch settings, and the docs/gymnasium.md path end to end (SB3 training, export, experiment, compare)."""

from __future__ import annotations

import json
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from torch import nn

from akhcfs_sumo.cli import build_parser, main, policy_override
from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.export import (
    ExportError,
    check_export,
    export_mlp,
    export_sb3,
    export_torch,
    policy_actions,
    random_states,
    sb3_predict_reference,
)
from akhcfs_sumo.mdp import OBS_SCALE
from akhcfs_sumo.policy import Policy

sb3 = pytest.importorskip("stable_baselines3")


@pytest.fixture(autouse=True)
def one_torch_thread():
    """SB3 on these tiny networks is ~10x faster on one thread (and the machine is shared)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def events():
    from akhcfs_sumo.data.events import load_catalogue
    from akhcfs_sumo.paths import DEFAULT_CATALOGUE

    train = sorted(load_catalogue(DEFAULT_CATALOGUE).subset("train"), key=lambda e: len(e.x))
    return train[:6]  # the shortest train events: quick episodes


def sb3_model(algo, events, steps=200, normalise=True, net_arch=(16, 8), **kw):
    from akhcfs_sumo.envs.car_following import CarFollowingEnv

    env = CarFollowingEnv(events=events, normalise=normalise)
    model = getattr(sb3, algo)("MlpPolicy", env, seed=0, learning_starts=50, batch_size=32,
                               policy_kwargs={"net_arch": list(net_arch), **kw}, verbose=0)
    model.learn(steps)
    return model


def float64_actor(model):
    """SB3's deterministic actor in float64, tanh output mapped onto the bounds: raw obs -> m/s^2."""
    import copy

    from akhcfs_sumo.export import sb3_actor_modules

    net = copy.deepcopy(nn.Sequential(*sb3_actor_modules(model))).double()
    lo, hi = float(model.action_space.low[0]), float(model.action_space.high[0])
    return lambda obs: (lo + hi) / 2 + (hi - lo) / 2 * net(torch.from_numpy(obs)).detach().numpy().ravel()


# ----------------------------------------------------------------------------------------------- the exporter


@pytest.mark.parametrize("algo,obs", [("TD3", "normalised"), ("SAC", "normalised"), ("TD3", "raw")])
def test_export_sb3_gives_predicts_action(algo, obs, events, tmp_path: Path):
    """The exported policy's action for a raw state = SB3 predict(obs, deterministic=True), zip or in memory."""
    model = sb3_model(algo, events, normalise=obs == "normalised", activation_fn=nn.Tanh if algo == "TD3" else nn.ReLU)
    model.save(tmp_path / "m.zip")
    states = random_states(2000, seed=5)
    ref = sb3_predict_reference(model, obs=obs)
    scale = np.asarray(OBS_SCALE) if obs == "normalised" else np.ones(5)
    for source in (tmp_path / "m.zip", model):
        p = export_sb3(tmp_path / f"{algo}_{obs}_{type(source).__name__}.pt", source, obs=obs)
        err = check_export(p, ref, states, tol=2e-6)  # SB3 computes in float32: ~4e-7 m/s^2 measured
        assert err < 2e-6
        exact = float(np.max(np.abs(policy_actions(p, states) - float64_actor(model)(states / scale))))
        assert exact < 1e-12, exact  # the same network: only float32 rounding separates it from predict
    pol = Policy(tmp_path / f"{algo}_{obs}_PosixPath.pt")
    assert pol.hidden == (16, 8) and (pol.act_low, pol.act_high) == (-3.0, 3.0)
    assert pol.meta["source"] == "stable-baselines3" and pol.meta["env_steps"] == 200 and pol.meta["obs"] == obs
    assert pol.activation == ("tanh" if algo == "TD3" else "relu")


def test_export_torch_mlps_and_their_errors(tmp_path: Path):
    torch.manual_seed(0)
    seq = nn.Sequential(nn.Linear(5, 12), nn.ReLU(), nn.Linear(12, 6), nn.ReLU(), nn.Linear(6, 1), nn.Tanh())
    p = export_torch(tmp_path / "seq.pt", seq, -2.0, 2.0, obs="raw")
    s = random_states(500)
    with torch.no_grad():
        ref = 2.0 * seq.double()(torch.from_numpy(s)).numpy().ravel()
    assert np.max(np.abs(policy_actions(p, s) - ref)) < 1e-12

    class Fujimoto(nn.Module):  # functional activations, output max_action * tanh
        def __init__(self):
            super().__init__()
            self.l1, self.l2 = nn.Linear(5, 8), nn.Linear(8, 1)

        def forward(self, x):
            return 3.0 * torch.tanh(self.l2(torch.relu(self.l1(x))))

    export_torch(tmp_path / "fuji.pt", Fujimoto(), -3.0, 3.0, activation="relu", output="action")
    with pytest.raises(ExportError, match="differs from the torch module"):  # the wrong activation is caught
        export_torch(tmp_path / "bad.pt", Fujimoto(), -3.0, 3.0, activation="tanh", output="action")
    cases = {
        "needs activation": (Fujimoto(), {}, "pass activation="),
        "4 inputs": (nn.Sequential(nn.Linear(4, 3), nn.Tanh(), nn.Linear(3, 1), nn.Tanh()), {}, "4 inputs"),
        "2 outputs": (nn.Sequential(nn.Linear(5, 3), nn.Tanh(), nn.Linear(3, 2), nn.Tanh()), {}, "2 outputs"),
        "layer": (nn.Sequential(nn.Linear(5, 3), nn.ELU(), nn.Linear(3, 1), nn.Tanh()), {}, "ELU is not supported"),
        "mixed": (nn.Sequential(nn.Linear(5, 3), nn.Tanh(), nn.Linear(3, 3), nn.ReLU(), nn.Linear(3, 1), nn.Tanh()),
                  {}, "one kind"),
        "no tanh out": (nn.Sequential(nn.Linear(5, 3), nn.Tanh(), nn.Linear(3, 1)), {}, "must be a Tanh"),
    }
    for name, (mod, kw, pattern) in cases.items():
        with pytest.raises(ExportError, match=pattern):
            export_torch(tmp_path / f"{name}.pt", mod, -3.0, 3.0, **kw)
    with pytest.raises(ExportError, match="obs"):
        export_mlp(tmp_path / "x.pt", [np.ones((5, 1))], [np.zeros(1)], "tanh", -1, 1, obs="scaled")
    # an affine input normalisation (e.g. VecNormalize's mean / std) folds into the first layer
    off, sc = np.array([10.0, 0.0, 12.0, 40.0, 0.0]), np.array([8.0, 2.0, 6.0, 30.0, 3.0])
    lin = nn.Sequential(nn.Linear(5, 4), nn.Tanh(), nn.Linear(4, 1), nn.Tanh())
    p = export_torch(tmp_path / "affine.pt", lin, -3.0, 3.0, obs=list(sc), obs_offset=list(off))
    with torch.no_grad():
        ref = 3.0 * lin.double()(torch.from_numpy((s - off) / sc)).numpy().ravel()
    assert np.max(np.abs(policy_actions(p, s) - ref)) < 1e-12


def test_export_policy_command(events, tmp_path: Path, capsys):
    from akhcfs_sumo.agents import TD3Agent, TD3Config

    model = sb3_model("TD3", events, steps=60)
    model.save(tmp_path / "sb3.zip")
    out = tmp_path / "sb3.pt"
    assert main(["export-policy", str(tmp_path / "sb3.zip"), "--out", str(out)]) == 0
    assert "5-16-8-1 relu MLP" in capsys.readouterr().out
    check_export(out, sb3_predict_reference(model), tol=2e-6)
    agent = TD3Agent(5, 1, -3.0, 3.0, TD3Config(actor_hidden=(8,), seed=2))
    agent.save(tmp_path / "ckpt.pt")
    assert main(["export-policy", str(tmp_path / "ckpt.pt"), "--out", str(tmp_path / "ours.pt")]) == 0
    s = random_states(200)
    np.testing.assert_allclose(policy_actions(tmp_path / "ours.pt", s),
                               agent.act(s / np.asarray(OBS_SCALE), explore=False)[:, 0], atol=1e-6)
    seq = nn.Sequential(nn.Linear(5, 4), nn.Tanh(), nn.Linear(4, 1), nn.Tanh())
    torch.save(seq.state_dict(), tmp_path / "sd.pt")
    assert main(["export-policy", str(tmp_path / "sd.pt"), "--out", str(tmp_path / "sd_pol.pt"),
                 "--activation", "tanh", "--obs", "raw"]) == 0
    capsys.readouterr()
    bad = {  # argv -> what the one line says
        ("sd.pt", "new1.pt"): "give --activation",
        ("sb3.zip", "sb3.pt"): "exists; use --force",
        ("sb3.pt", "new2.pt"): "already a policy file",
        ("missing.zip", "new3.pt"): "does not exist",
        ("sb3.zip", "new4.txt"): "extension .pt",
    }
    (tmp_path / "notes.txt").write_text("x")
    bad[("notes.txt", "new5.pt")] = "neither an SB3 .zip nor a readable torch file"
    for (src, dst), pattern in bad.items():
        code = main(["export-policy", str(tmp_path / src), "--out", str(tmp_path / dst)])
        err = capsys.readouterr().err
        assert code == 2 and pattern in err and len(err.strip().splitlines()) == 1, (src, err)


# ----------------------------------------------------------------------------------------------- --policy


def test_policy_option_on_every_command(tmp_path: Path, capsys):
    parser = build_parser()
    for argv in (["experiment"], ["evaluate"], ["gui"], ["plot", "--out", "x.png"]):
        args = parser.parse_args([*argv, "--set", "reward.x_max=80", "--policy", "mine.pt"])
        assert args.policy == "mine.pt" and args.overrides == ["reward.x_max=80", policy_override("mine.pt")]
        assert parser.parse_args(argv).overrides == []  # the default list is not mutated
    from akhcfs_sumo.config import build_config

    cfg = build_config("td3", None, [policy_override("mine.pt")])
    assert cfg.policy.path == "mine.pt" and cfg.policy.actor_hidden == ()
    # a bad file is the policy loader's one line, for every TD3-based controller, before anything is written
    for controller in ("td3", "hcfs", "akhcfs"):
        out = tmp_path / controller
        code = main(["experiment", "--controller", controller, "--policy", str(tmp_path / "nope.pt"), "--events", "1",
                     "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err
        assert code == 2 and "nope.pt does not exist" in err and len(err.strip().splitlines()) == 1
        assert not out.exists() or not any(out.rglob("*.csv"))
    (tmp_path / "junk.pt").write_text("not a policy")
    code = main(["plot", "--controller", "td3", "--policy", str(tmp_path / "junk.pt"), "--backend", "model",
                 "--steps", "5", "--out", str(tmp_path / "p.png")])
    assert code == 2 and "not a readable checkpoint" in capsys.readouterr().err
    with zipfile.ZipFile(tmp_path / "fake_sb3.zip", "w") as z:
        z.writestr("data", "{}")
        z.writestr("policy.pth", b"")
    with pytest.raises(SystemExit) as e:
        main(["evaluate", "--policy", str(tmp_path / "fake_sb3.zip")])
    assert e.value.code == 2 and "akhcfs export-policy" in capsys.readouterr().err
    # plot runs a TD3 policy of any size given by --policy (and --from-csv refuses it: nothing runs)
    pol = export_mlp(tmp_path / "wide.pt", [np.full((5, 40), 0.01), np.full((40, 1), -0.1)], [np.zeros(40), [0.0]],
                     "relu", -3.0, 3.0)
    assert main(["plot", "--controller", "hcfs", "--policy", str(pol), "--backend", "model", "--steps", "20",
                 "--csv", str(tmp_path / "t.csv"), "--out", str(tmp_path / "p.png")]) == 0
    assert "policy " + str(pol) in capsys.readouterr().out
    code = main(["plot", "--from-csv", str(tmp_path / "t.csv"), "--policy", str(pol), "--out", str(tmp_path / "q.png")])
    assert code == 2 and "--policy does not apply" in capsys.readouterr().err


# ----------------------------------------------------------------------------------------------- plugins

PLUGIN = '''
from akhcfs_sumo.controllers import Controller


class Mine(Controller):
    """Keeps a 1.5 s time gap."""

    name = "{name}"

    def __init__(self, cfg, k=0.3):
        self.k = k

    def act(self, state, ego):
        return self.k * (state.gap(ego) - 2.0 - 1.5 * state.v[ego]) + 0.5 * (state.v[ego - 1] - state.v[ego])

    def describe(self):
        return {{"name": self.name, "k": self.k}}


def broken(cfg):
    raise RuntimeError("plugin bug")


def not_a_controller(cfg):
    return 42


NOT_CALLABLE = 3
'''


@pytest.fixture
def plugin_dist(tmp_path: Path, monkeypatch):
    """A distribution 'mine-plugins' installed in a temporary folder on sys.path, declaring controller plugins."""
    from akhcfs_sumo.controllers import registry

    site = tmp_path / "site"
    (site / "mine_plugins").mkdir(parents=True)
    (site / "mine_plugins" / "__init__.py").write_text(PLUGIN.format(name="mine"))
    dist = site / "mine_plugins-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: mine-plugins\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(textwrap.dedent("""\
        [akhcfs_sumo.controllers]
        mine = mine_plugins:Mine
        broken = mine_plugins:broken
        notctl = mine_plugins:not_a_controller
        notcallable = mine_plugins:NOT_CALLABLE
        missing = mine_plugins_gone:Thing
        """))
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_PLUGINS", {})
    yield site
    sys.modules.pop("mine_plugins", None)


def test_controller_plugins_from_entry_points(plugin_dist, tmp_path: Path, capsys):
    from akhcfs_sumo.controllers import available, make_controller

    assert {"mine", "broken", "notctl", "missing", "cacc", "td3"} <= set(available())
    cfg = Config()
    assert make_controller("mine", cfg, k=0.4).describe() == {"name": "mine", "k": 0.4}
    errors = {
        "broken": "controller plugin 'broken' (mine_plugins:broken from distribution mine-plugins 0.1, entry-point "
                  "group akhcfs_sumo.controllers) failed to build the controller: RuntimeError: plugin bug",
        "notctl": "controller plugin 'notctl' (mine_plugins:not_a_controller from distribution mine-plugins 0.1, "
                  "entry-point group akhcfs_sumo.controllers) returned an object of type int, not an "
                  "akhcfs_sumo.controllers.Controller",
        "notcallable": "is an object of type int, not a controller factory",
        "missing": "controller plugin 'missing' (mine_plugins_gone:Thing from distribution mine-plugins 0.1, "
                   "entry-point group akhcfs_sumo.controllers) could not be loaded: ModuleNotFoundError",
    }
    for name, pattern in errors.items():
        with pytest.raises(ConfigError) as e:
            make_controller(name, cfg)
        assert pattern in str(e.value), str(e.value)
    with pytest.raises(ConfigError, match="unknown option"):
        make_controller("mine", cfg, gain=1)
    # the command line runs it without any edit of the package, and reports a broken one in one line
    out = tmp_path / "mine_run"
    assert main(["experiment", "--controller", "mine", "--controller-set", "k=0.35", "--events", "1", "--out", str(out),
                 "--no-progress"]) == 0
    rec = json.loads((out / "run.json").read_text())
    assert rec["controller"] == {"name": "mine", "k": 0.35}
    assert set(pd.read_csv(out / "results.csv")["controller"]) == {"mine"}
    capsys.readouterr()
    code = main(["experiment", "--controller", "missing", "--events", "1", "--out", str(tmp_path / "m2"),
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "controller plugin 'missing'" in err and len(err.strip().splitlines()) == 1


def test_plugin_declared_twice_is_an_error(plugin_dist, tmp_path: Path):
    from akhcfs_sumo.controllers import make_controller

    other = plugin_dist / "other_plugins-0.2.dist-info"
    other.mkdir()
    (other / "METADATA").write_text("Metadata-Version: 2.1\nName: other-plugins\nVersion: 0.2\n")
    (other / "entry_points.txt").write_text("[akhcfs_sumo.controllers]\nmine = other_pkg:Mine\n")
    with pytest.raises(ConfigError, match="declared by 2 plugins"):
        make_controller("mine", Config())


# ----------------------------------------------------------------------------------------------- training hooks


def test_train_on_env_snapshots_and_best_checkpoint(events, tmp_path: Path):
    from akhcfs_sumo.agents import BestCheckpoint, PolicySnapshots, TD3Agent, TD3Config, train_on_env
    from akhcfs_sumo.envs.car_following import CarFollowingEnv

    env = CarFollowingEnv(events=events[:4])
    held = CarFollowingEnv(events=events[4:], scenarios=["HAA", "AAA"])
    agent = TD3Agent(5, 1, -3.0, 3.0, TD3Config(actor_hidden=(8,), critic_hidden=(16,), start_steps=100,
                                                update_after=100, batch_size=32, seed=1))
    snaps = PolicySnapshots(tmp_path / "snaps", meta={"run": "test"})
    best = BestCheckpoint(held, episodes=2, path=tmp_path / "best.pt")
    hist = train_on_env(env, agent, 500, snapshot_every=200, snapshot=snaps, best=best)
    assert hist.snapshot_steps == [200, 400, 500] and [Path(p).name for p in hist.snapshot_paths] == [
        "policy_step000000200.pt", "policy_step000000400.pt", "policy_step000000500.pt"]
    steps = zip(hist.snapshot_paths, hist.snapshot_steps, strict=True)
    assert all(Policy(p).meta["snapshot_step"] == s for p, s in steps)
    cands = best.candidates
    winner = min(cands, key=lambda c: (c.failures, -c.mean_return, c.step))
    assert hist.best == {"step": winner.step, "failures": winner.failures, "mean_return": winner.mean_return,
                         "path": winner.path}
    s = random_states(300)
    np.testing.assert_array_equal(policy_actions(tmp_path / "best.pt", s), policy_actions(winner.path, s))
    rec = json.loads((tmp_path / "best.pt.json").read_text())
    assert rec["rule"].startswith("fewest failed") and len(rec["candidates"]) == 3
    with pytest.raises(ValueError, match="snapshot_every"):
        train_on_env(env, agent, 10, best=best)


def test_best_checkpoint_rule(tmp_path: Path):
    """Fewest failures first, then the highest mean return; a tie keeps the earlier snapshot."""
    from akhcfs_sumo.agents import BestCheckpoint, TD3Agent, TD3Config

    agent = TD3Agent(5, 1, -3.0, 3.0, TD3Config(actor_hidden=(4,), critic_hidden=(4,)))
    scores = iter([(2, -1.0), (0, -10.0), (0, -5.0), (0, -5.0), (1, 100.0)])
    sel = BestCheckpoint(env=None)
    sel.score = lambda _agent: next(scores)  # type: ignore[method-assign]
    flags = [sel(step, agent) for step in (1, 2, 3, 4, 5)]
    assert flags == [True, True, True, False, False] and sel.best is not None and sel.best.step == 3


# ----------------------------------------------------------------------------------------------- all-AV env


def test_all_av_vector_env_drives_every_av_like_the_evaluation(events, cfg):
    """Every AV driven by CACC through the vector env gets, per slot, the episode reward the experiment reports."""
    from akhcfs_sumo.controllers.cacc import CACCController
    from akhcfs_sumo.envs.car_following import CarFollowingEnv, CarFollowingVecEnv
    from akhcfs_sumo.metrics import follower_metrics
    from akhcfs_sumo.sim.model import ModelBackend
    from akhcfs_sumo.sim.run import run_event

    ev = events[0]
    venv = CarFollowingVecEnv(events=[ev], scenarios=["HAA", "AAA"], seed=0)
    assert venv.num_envs == 5 and venv.slots == [(0, "HAA", 2), (0, "HAA", 3), (1, "AAA", 1), (1, "AAA", 2),
                                                 (1, "AAA", 3)]
    assert CarFollowingVecEnv().num_envs == 12  # the 7 three-follower scenarios: 1+1+2+1+2+2+3 AVs
    obs = venv.reset()
    assert obs.shape == (5, 5) and obs.dtype == np.float32
    caccs = [CACCController(cfg) for _ in venv.runs]  # one per platoon: CACC keeps memory per AV
    for c, run in zip(caccs, venv.runs, strict=True):
        c.reset(run.scenario, cfg)
    done_info = {}
    while not done_info:
        acts = np.array([[caccs[g].act(venv.runs[g].state, i)] for g, _, i in venv.slots])
        obs, _, dones, infos = venv.step(acts)
        if dones.any():
            assert dones.all()  # same event: every platoon ends together, and restarts at once
            done_info = {j: infos[j] for j in range(venv.num_envs)}
    for j, (_, sc, i) in enumerate(venv.slots):
        info = done_info[j]
        assert info["TimeLimit.truncated"] and not info["collision"] and info["terminal_observation"].shape == (5,)
        res = run_event(ev, sc, CACCController(cfg), cfg, backend=ModelBackend(cfg))
        assert info["episode"]["r"] == pytest.approx(follower_metrics(res, cfg)[i - 1]["episode_reward"], rel=1e-9)
    assert all(r.state.k == 0 for r in venv.runs)  # autoreset
    with pytest.raises(ConfigError, match="CarFollowingVecEnv"):
        CarFollowingEnv(events=[ev], ego="all")


def test_all_av_env_trains_with_sb3(events):
    from stable_baselines3.common.vec_env import VecEnv

    from akhcfs_sumo.envs.sb3 import CarFollowingSB3VecEnv

    venv = CarFollowingSB3VecEnv(events=events[:3], scenarios=["HAA", "AAA"])
    assert isinstance(venv, VecEnv) and venv.num_envs == 5
    model = sb3.TD3("MlpPolicy", venv, seed=0, learning_starts=50, batch_size=16, policy_kwargs={"net_arch": [8]})
    model.learn(300)
    buf = model.replay_buffer  # one column per slot: every AV's own transitions
    assert model.num_timesteps == 300 and buf.size() == 60 and buf.observations.shape[1:] == (5, 5)
    assert model._n_updates > 0


# ----------------------------------------------------------------------------------------------- torch settings


def test_td3_agent_changes_no_process_wide_torch_setting(monkeypatch, tmp_path: Path):
    from akhcfs_sumo.agents import TD3Agent, TD3Config, configure_torch

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        torch.set_flush_denormal(False)
        TD3Agent(5, 1, -3.0, 3.0, TD3Config(actor_hidden=(4,), critic_hidden=(4,)))
        assert torch.get_num_threads() == 2
        tiny = torch.tensor([1e-310], dtype=torch.float64)
        assert float(tiny * 1.0) != 0.0  # subnormals are not flushed
        assert configure_torch(threads=1) == 2 and torch.get_num_threads() == 1
        if torch.set_flush_denormal(True):  # supported here (x86 with SSE3)
            assert float(tiny * 1.0) == 0.0
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(before)
    # `akhcfs train` asks for one thread before it builds the trainer
    import akhcfs_sumo.cli.train as cli_train

    seen = []

    class StopError(Exception):
        pass

    def fake_trainer(*a, **k):
        seen.append(torch.get_num_threads())
        raise StopError

    monkeypatch.setattr(cli_train, "Trainer", fake_trainer)
    try:
        torch.set_num_threads(2)
        with pytest.raises(StopError):
            main(["train", "--out", str(tmp_path / "t"), "--no-progress"])
    finally:
        torch.set_flush_denormal(False)
        torch.set_num_threads(before)
    assert seen == [1]


# ----------------------------------------------------------------------------------------------- end to end


def test_docs_gymnasium_path_end_to_end(events, tmp_path: Path, capsys):
    """docs/gymnasium.md: train with SB3, export, `akhcfs experiment --policy`, compare with the shipped policy."""
    model = sb3_model("TD3", events, steps=300, net_arch=(32, 16))
    model.save(tmp_path / "td3_sb3.zip")
    pol = tmp_path / "mine.pt"
    assert main(["export-policy", str(tmp_path / "td3_sb3.zip"), "--out", str(pol)]) == 0
    check_export(pol, sb3_predict_reference(model), tol=2e-6)
    mine, shipped = tmp_path / "mine", tmp_path / "shipped"
    assert main(["experiment", "--controller", "td3", "--policy", str(pol), "--events", "1", "--scenario", "HAAA",
                 "--out", str(mine), "--no-progress"]) == 0
    assert main(["experiment", "--controller", "td3", "--events", "1", "--scenario", "HAAA", "--out", str(shipped),
                 "--no-progress"]) == 0
    md = tmp_path / "cmp.md"
    assert main(["compare", str(mine), str(shipped), "--out", str(md)]) == 0
    capsys.readouterr()
    res = pd.read_csv(mine / "results.csv")
    assert len(res) == 4 and set(res["controller"]) == {"td3"} and set(res["scenario"]) == {"HAAA"}
    rec, ref = json.loads((mine / "run.json").read_text()), json.loads((shipped / "run.json").read_text())
    assert rec["config"]["policy"] == {"path": str(pol), "actor_hidden": []}
    assert rec["controller"]["policy"] == "mine.pt" and rec["controller"]["hidden"] == [32, 16]
    assert rec["controller"]["trained_steps"] == 300
    assert ref["controller"]["policy"] == "td3_policy.pt" and rec["config_hash"] != ref["config_hash"]
    assert len([ln for ln in md.read_text().splitlines() if ln.startswith("| td3")]) == 2
