"""Training pipeline: seeded determinism, exact resume, the gymnasium environment, bad hyperparameters."""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest

from akhcfs_sumo.agents import TD3Config
from akhcfs_sumo.cli import main
from akhcfs_sumo.config import Config
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.train import TrainConfig, Trainer

SMALL = dict(total_steps=1200, eval_every=600, eval_events=2, checkpoint_every=600, holdout_fraction=0.2,
             td3=TD3Config(start_steps=300, update_after=200, update_every=25, batch_size=32, buffer_size=2000))


def small_catalogue(catalogue) -> Catalogue:
    train = [e for e in catalogue.subset("train")][:12]
    return Catalogue(train, {e.event_id: "train" for e in train})


def weights(tr: Trainer) -> list[np.ndarray]:
    """Every tensor of the agent's state (networks, targets, optimisers, buffer), flattened in a fixed order."""
    import torch

    out: list[np.ndarray] = []

    def walk(o):
        if isinstance(o, torch.Tensor):
            out.append(o.detach().cpu().numpy().copy())
        elif isinstance(o, np.ndarray):
            out.append(o.copy())
        elif isinstance(o, dict):
            for k in sorted(o, key=str):
                if k != "rng":
                    walk(o[k])
        elif isinstance(o, (list, tuple)):
            for v in o:
                walk(v)

    walk(tr.agent.state_dict())
    return out


def test_seeded_training_is_bit_identical(catalogue, tmp_path: Path):
    cat = small_catalogue(catalogue)
    runs = []
    for name in ("a", "b"):
        tr = Trainer(TrainConfig(**SMALL), Config(), cat, tmp_path / name, progress=False)
        tr.train()
        runs.append(weights(tr))
    for w1, w2 in zip(*runs, strict=True):
        np.testing.assert_array_equal(w1, w2)
    tr = Trainer(TrainConfig(**{**SMALL, "seed": 1}), Config(), cat, tmp_path / "c", progress=False)
    tr.train()
    assert any(not np.array_equal(a, b) for a, b in zip(runs[0], weights(tr), strict=True))


def test_resume_continues_exactly(catalogue, tmp_path: Path):
    cat = small_catalogue(catalogue)
    full = Trainer(TrainConfig(**SMALL), Config(), cat, tmp_path / "full", progress=False)
    full.train()
    half = Trainer(TrainConfig(**SMALL), Config(), cat, tmp_path / "half", progress=False)
    half.train(until=SMALL["total_steps"] // 2 + 7)  # stops mid-episode
    assert half.run is not None
    resumed = Trainer(TrainConfig(**SMALL), Config(), cat, tmp_path / "half", progress=False)
    resumed.resume()
    assert resumed.agent.env_steps == half.agent.env_steps and resumed.run.state.x == half.run.state.x
    resumed.train()
    assert resumed.agent.env_steps == full.agent.env_steps
    for w1, w2 in zip(weights(full), weights(resumed), strict=True):
        np.testing.assert_array_equal(w1, w2)
    for f in ("train_log.csv", "learning_curve.png", "train.json", "checkpoint.pt", "best_policy.pt"):
        assert (tmp_path / "full" / f).is_file()


def test_resume_refuses_other_hyperparameters(catalogue, tmp_path: Path):
    from akhcfs_sumo.errors import CheckpointError

    cat = small_catalogue(catalogue)
    tr = Trainer(TrainConfig(**SMALL), Config(), cat, tmp_path / "t", progress=False)
    tr.train(until=300)
    other = Trainer(TrainConfig(**{**SMALL, "td3": TD3Config(batch_size=64)}), Config(), cat, tmp_path / "t",
                    progress=False)
    with pytest.raises(CheckpointError, match="other hyperparameters"):
        other.resume()


def test_gymnasium_env_passes_check_env(catalogue):
    from gymnasium.utils.env_checker import check_env

    import akhcfs_sumo.envs  # noqa: F401  (registers)

    env = gymnasium.make("akhcfs/CarFollowing-v0", events=list(catalogue.subset("train"))[:5])
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (5,) and info["scenario"] in {"HHA", "HAH", "HAA", "AHH", "AHA", "AAH", "AAA"}
    # braking hard at every step ends the episode by a collision (terminated) or the event's end (truncated)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(np.array([-3.0], dtype=np.float32))
        total += r
        n += 1
        if term or trunc:
            break
    assert term != trunc and n <= env.unwrapped.run.n_steps
    obs2, _ = env.reset(seed=3)
    np.testing.assert_array_equal(env.reset(seed=3)[0], obs2)


def test_env_reward_matches_experiment_metric(catalogue, cfg):
    """The env's episode return for an ego driven by CACC equals the metric the experiment reports."""
    from akhcfs_sumo.controllers.cacc import CACCController
    from akhcfs_sumo.envs.car_following import CarFollowingEnv
    from akhcfs_sumo.metrics import follower_metrics
    from akhcfs_sumo.sim.model import ModelBackend
    from akhcfs_sumo.sim.run import run_event

    ev = next(iter(catalogue.subset("train")))
    env = CarFollowingEnv(events=[ev], scenarios=["HAA"], ego="first")
    env.reset(seed=0)
    cacc = CACCController(cfg)
    total = 0.0
    while True:
        _, r, term, trunc, _ = env.step(np.array([cacc.act(env.run.state, env.ego)]))
        total += r
        if term or trunc:
            break
    res = run_event(ev, "HAA", CACCController(cfg), cfg, backend=ModelBackend(cfg))
    assert total == pytest.approx(follower_metrics(res, cfg)[1]["episode_reward"], rel=1e-9)


def test_cli_train_bad_hyperparameter_exit_2(tmp_path, capsys):
    code = main(["train", "--out", str(tmp_path / "t"), "--train-set", "td3.polcy_delay=3", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "polcy_delay" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "t").exists()


def test_only_the_colliding_avs_transition_is_terminal():
    """R26: a collision ends the transition of the AV that ran into its predecessor; the others are truncated."""
    from akhcfs_sumo.envs.car_following import terminal_flags

    assert terminal_flags([2, 3, 4], False, None, "colliding") == [False, False, False]
    assert terminal_flags([2, 3, 4], True, 3, "colliding") == [False, True, False]
    assert terminal_flags([2, 4], True, 3, "colliding") == [False, False]  # a human (3) ran into its predecessor
    assert terminal_flags([2, 3], True, None, "colliding") == [True, True]  # the rear vehicle is unknown
    assert terminal_flags([2, 3, 4], True, 3, "all") == [True, True, True]  # the policy shipped before 2026-12-17


PUSH = np.array([[-3.0], [3.0], [0.0]])
"""AAA: the first AV brakes at the bound while the second accelerates into it, the third holds its speed"""


def _collide(env, actions=PUSH):
    """Step ``env`` (a CarFollowingPlatoonEnv, reset) with ``actions`` until its episode ends.

    Per step: what it returned, and the platoon's accelerations before it.
    """
    out = []
    while not env.done:
        a_before = list(env.run.state.a)
        out.append((*env.step(actions), a_before))
    return out


def test_platoon_env_ends_the_colliders_transition_or_every_avs(catalogue):
    """Rule ``colliding`` (R26) makes terminal only the rear vehicle's transition, ``all`` every AV's; neither changes
    the dynamics or the rewards; a terminal reward lands on the terminal transitions only."""
    from akhcfs_sumo.envs.car_following import CarFollowingPlatoonEnv
    from akhcfs_sumo.mdp import normalised_observation, reward_params, step_reward
    from akhcfs_sumo.vehicles.platoon import bumper_gap

    ev = next(iter(catalogue.subset("train")))
    runs = {}
    for rule, bonus in (("colliding", 0.0), ("all", 0.0), ("colliding", -7.5)):
        env = CarFollowingPlatoonEnv([ev], ["AAA"], terminal=rule, terminal_reward=bonus)
        obs, info = env.reset(seed=0)
        assert info["avs"] == [1, 2, 3] and obs.shape == (3, 5) and obs.dtype == np.float64
        runs[rule, bonus] = (_collide(env), env)
        with pytest.raises(RuntimeError, match="reset"):
            env.step(PUSH)
    steps, env = runs["colliding", 0.0]
    obs, r, term, trunc, info, _ = steps[-1]
    st = env.run.state
    assert info["collision"] and info["collider"] == 2 and len(steps) < env.run.n_steps
    assert bumper_gap(st.x[1], st.x[2], st.length) <= 0.0 < bumper_gap(st.x[2], st.x[3], st.length)
    assert term.tolist() == [False, True, False] and trunc.tolist() == [True, False, True]
    assert not any(s[2].any() or s[3].any() for s in steps[:-1])  # nothing ends before the contact
    for j, i in enumerate(env.avs):  # each AV's Eq. (6) state / OBS_SCALE and its own Eq. (15) reward
        assert obs[j].tolist() == list(normalised_observation(st, i))
        assert r[j] == step_reward(st, i, steps[-1][5][i], reward_params(env.cfg))
        assert info["jerk"][j] == abs(st.a[i] - steps[-1][5][i]) / st.dt
    steps_all, _ = runs["all", 0.0]
    assert len(steps_all) == len(steps) and steps_all[-1][2].all() and not steps_all[-1][3].any()
    for s, s_all in zip(steps, steps_all, strict=True):
        np.testing.assert_array_equal(s[0], s_all[0])
        np.testing.assert_array_equal(s[1], s_all[1])
    steps_pen, _ = runs["colliding", -7.5]
    np.testing.assert_array_equal(steps_pen[-1][4]["eq15_reward"], r)
    assert steps_pen[-1][1].tolist() == [r[0], r[1] + -7.5, r[2]]
    np.testing.assert_array_equal(steps_pen[-2][1], steps[-2][1])


def test_single_ego_env_is_terminal_by_the_rule(catalogue):
    """The ego that did not run into anyone is truncated at another AV's collision (``colliding``), or terminal
    (``all``); ``info["collision"]`` reports the collision either way."""
    from akhcfs_sumo.envs.car_following import CarFollowingEnv

    ev = next(iter(catalogue.subset("train")))
    co_player = lambda st, i: 3.0 if i == 2 else -3.0  # noqa: E731  (AV 2 runs into AV 1)
    for rule, expected in (("colliding", (False, True)), ("all", (True, False))):
        env = CarFollowingEnv(events=[ev], scenarios=["AAA"], co_player=co_player, terminal=rule)
        env.reset(seed=0, options={"ego": 3})
        while True:
            _, _, term, trunc, info = env.step(np.array([0.0], dtype=np.float32))
            if term or trunc:
                break
        assert info["collision"] and env.run.collision_follower == 2 and (term, trunc) == expected
    with pytest.raises(ConfigError, match="terminal"):
        CarFollowingEnv(events=[ev], terminal="some")


def test_vector_env_tells_sb3_which_transitions_a_collision_ends(catalogue):
    """Stable-Baselines3 bootstraps a done slot whose ``TimeLimit.truncated`` is set: with ``colliding`` that is every
    slot of the platoon but the rear vehicle of the contact, with ``all`` none."""
    from akhcfs_sumo.envs.car_following import CarFollowingVecEnv

    ev = next(iter(catalogue.subset("train")))
    for rule, expected in (("colliding", [True, False, True]), ("all", [False, False, False])):
        venv = CarFollowingVecEnv(events=[ev], scenarios=["AAA"], seed=0, terminal=rule)
        venv.reset()
        dones = np.zeros(3, dtype=bool)
        while not dones.any():
            obs, _, dones, infos = venv.step(PUSH)
        assert dones.all() and [i["TimeLimit.truncated"] for i in infos] == expected
        assert all(i["collision"] and i["collision_pair"] == ("f2_A", "f1_A") for i in infos)
        assert venv.runs[0].state.k == 0 and not np.array_equal(obs, np.stack([i["terminal_observation"]
                                                                                  for i in infos]))
