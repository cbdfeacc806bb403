"""The actor network (akhcfs_sumo.policy): one forward pass against torch, the policy file and its checks."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
import torch

from akhcfs_sumo.config import Config, build_config, load_config
from akhcfs_sumo.controllers.td3 import DEFAULT_POLICY, POLICY_ENV, load_policy, policy_path
from akhcfs_sumo.errors import CheckpointError
from akhcfs_sumo.jit import compiled
from akhcfs_sumo.mdp import OBS_SCALE
from akhcfs_sumo.policy import (
    POLICY_FORMAT,
    POLICY_VERSION,
    Policy,
    act,
    actor_action,
    actor_forward,
    actor_net,
    actor_workspace,
    save_policy,
)


def random_layers(rng: np.random.Generator, sizes: list[int]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    ws = [rng.normal(0.0, 1.0 / np.sqrt(a), (a, b)) for a, b in itertools.pairwise(sizes)]
    bs = [rng.normal(0.0, 0.3, b) for b in sizes[1:]]
    return ws, bs


def torch_actor(ws, bs, activation: str, obs_scale, low, high) -> torch.nn.Module:
    """The same network in torch float64: Linear layers, hidden activation, tanh output mapped onto [low, high]."""
    layers: list[torch.nn.Module] = []
    for i, (w, b) in enumerate(zip(ws, bs, strict=True)):
        lin = torch.nn.Linear(w.shape[0], w.shape[1], dtype=torch.float64)
        with torch.no_grad():
            lin.weight.copy_(torch.from_numpy(w.T))
            lin.bias.copy_(torch.from_numpy(b))
        layers.append(lin)
        layers.append(torch.nn.Tanh() if i == len(ws) - 1 or activation == "tanh" else torch.nn.ReLU())
    mlp = torch.nn.Sequential(*layers)
    scale, lo, hi = (torch.as_tensor(np.asarray(z, dtype=np.float64)) for z in (obs_scale, low, high))

    class Actor(torch.nn.Module):
        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return (hi + lo) / 2 + (hi - lo) / 2 * mlp(obs / scale)

    return Actor()


ARCHS = [
    ("tanh", [5, 32, 16, 1]), ("relu", [5, 32, 16, 1]), ("tanh", [5, 7, 1]), ("relu", [3, 9, 2]),
    ("tanh", [4, 16, 8, 6, 3]), ("relu", [6, 12, 12, 12, 2]), ("tanh", [2, 1, 1]),
]


@pytest.mark.parametrize("activation,sizes", ARCHS, ids=[f"{a}-{'x'.join(map(str, s))}" for a, s in ARCHS])
def test_actor_forward_equals_torch(activation, sizes):
    rng = np.random.default_rng(len(sizes) * 10 + sizes[1])
    ws, bs = random_layers(rng, sizes)
    n_in, n_out = sizes[0], sizes[-1]
    scale = rng.uniform(0.5, 30.0, n_in)
    low = rng.uniform(-4.0, -0.5, n_out)
    high = low + rng.uniform(0.5, 5.0, n_out)
    net = actor_net(ws, bs, activation, scale, low, high)
    ref = torch_actor(ws, bs, activation, scale, low, high)
    obs = rng.normal(size=(300, n_in)) * scale * 2.0
    obs[:5] = 0.0
    obs[5:10] *= 50.0  # saturated tanh output
    with torch.no_grad():
        expect = ref(torch.from_numpy(obs)).numpy()
    got = act(net, obs)
    assert got.shape == (300, n_out)
    np.testing.assert_allclose(got, expect, rtol=1e-12, atol=1e-14)
    assert np.all(got >= low) and np.all(got <= high)
    work = actor_workspace(net)
    for r in range(0, 300, 7):
        single = act(net, obs[r])  # one observation: shape (n_out,)
        np.testing.assert_array_equal(single, got[r])
        actor_forward(obs[r], net, work)  # the plain-Python formula: bit for bit the compiled one
        np.testing.assert_array_equal(work[2, :n_out], got[r])
        assert actor_action(obs[r], net, work) == compiled(actor_action)(obs[r], net, actor_workspace(net)) == got[r, 0]


def test_actor_net_packing_and_defaults():
    rng = np.random.default_rng(0)
    ws, bs = random_layers(rng, [3, 4, 2])
    net = actor_net(ws, bs, "relu")
    assert list(net.dims) == [3, 4, 2] and net.relu
    # each layer: W^T (unit by unit, its inputs contiguous) and the bias, float64
    for w_t, b, w, b0 in zip(net.weights_t, net.biases, ws, bs, strict=True):
        assert w_t.dtype == np.float64 and w_t.flags.c_contiguous
        np.testing.assert_array_equal(w_t, w.T)
        np.testing.assert_array_equal(b, b0)
    np.testing.assert_array_equal(net.obs_scale, np.ones(3))
    np.testing.assert_array_equal(net.center, [0.0, 0.0])
    np.testing.assert_array_equal(net.half, [1.0, 1.0])
    x = rng.normal(size=3)
    np.testing.assert_allclose(act(net, x), np.tanh(np.maximum(x @ ws[0] + bs[0], 0.0) @ ws[1] + bs[1]), rtol=1e-12)
    with pytest.raises(ValueError, match="unknown activation"):
        actor_net(ws, bs, "sigmoid")


# ---------------------------------------------------------------------------------------------------------------
# policy files


def test_shipped_policy_loads_and_acts():
    cfg = build_config("td3")
    pol = load_policy(cfg)
    assert pol.path == DEFAULT_POLICY and pol.hidden == cfg.policy.actor_hidden == (32, 16)
    assert pol.activation == "tanh" and (pol.act_low, pol.act_high) == (-3.0, 3.0)
    np.testing.assert_array_equal(pol.obs_scale, OBS_SCALE)
    assert pol.meta["env_steps"] > 0
    rng = np.random.default_rng(1)
    raw = rng.normal(size=(200, 5)) * np.array(OBS_SCALE)
    a = pol(raw)
    assert a.shape == (200, 1) and np.all(np.abs(a) <= 3.0) and np.ptp(a) > 0.1
    with torch.no_grad():
        expect = torch_actor(pol.weights, pol.biases, pol.activation, pol.obs_scale, -3.0, 3.0)(
            torch.from_numpy(raw)).numpy()
    np.testing.assert_allclose(a, expect, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(act(pol.net, raw), a)


def test_save_and_load_round_trip(tmp_path: Path):
    rng = np.random.default_rng(2)
    ws, bs = random_layers(rng, [5, 8, 4, 1])
    path = save_policy(tmp_path / "p.pt", ws, bs, "relu", -2.0, 2.5, {"env_steps": 7, "seed": 3})
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.pt"]  # atomic: no temporary left
    pol = Policy(path, expect_hidden=(8, 4))
    assert pol.hidden == (8, 4) and pol.activation == "relu" and pol.meta == {"env_steps": 7, "seed": 3}
    for a, b in zip(pol.weights + pol.biases, ws + bs, strict=True):
        np.testing.assert_array_equal(a, b)
    raw = rng.normal(size=(50, 5)) * 10
    np.testing.assert_array_equal(pol(raw), act(actor_net(ws, bs, "relu", OBS_SCALE, -2.0, 2.5), raw))
    assert np.all(pol(raw) >= -2.0) and np.all(pol(raw) <= 2.5)
    payload = torch.load(path, weights_only=True)  # tensors and plain types only
    assert payload["format"] == POLICY_FORMAT and payload["version"] == POLICY_VERSION


def test_policy_path_precedence(tmp_path: Path, monkeypatch):
    monkeypatch.delenv(POLICY_ENV, raising=False)
    cfg = Config()
    assert policy_path(cfg) == DEFAULT_POLICY
    monkeypatch.setenv(POLICY_ENV, str(tmp_path / "env.pt"))
    assert policy_path(cfg) == tmp_path / "env.pt"
    cfg2 = load_config(None, [f"policy.path={tmp_path / 'cfg.pt'}"])
    assert policy_path(cfg2) == tmp_path / "cfg.pt"
    assert policy_path(cfg2, tmp_path / "arg.pt") == tmp_path / "arg.pt"
    with pytest.raises(CheckpointError, match=r"arg\.pt does not exist"):
        load_policy(cfg2, tmp_path / "arg.pt")


@pytest.fixture
def good_policy(tmp_path: Path) -> Path:
    ws, bs = random_layers(np.random.default_rng(3), [5, 32, 16, 1])
    return save_policy(tmp_path / "good.pt", ws, bs, "tanh", -3.0, 3.0, {"env_steps": 0})


def test_bad_policy_files(tmp_path: Path, good_policy: Path):
    bad = tmp_path / "text.pt"
    bad.write_text("this is not a checkpoint")
    trunc = tmp_path / "trunc.pt"
    trunc.write_bytes(good_policy.read_bytes()[: len(good_policy.read_bytes()) // 2])
    for p, pattern in ((bad, "not a readable"), (trunc, "not a readable"), (tmp_path / "missing.pt", "does not exist")):
        with pytest.raises(CheckpointError, match=pattern) as e:
            Policy(p)
        assert str(p) in str(e.value)
    with pytest.raises(CheckpointError, match=r"hidden layers \[32, 16\].*expects \[64, 64\]"):
        Policy(good_policy, expect_hidden=(64, 64))
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": [torch.zeros(3)]}, foreign)
    with pytest.raises(CheckpointError, match="not an akhcfs TD3 policy"):
        Policy(foreign)


def _rewrite(src: Path, dst: Path, **changes) -> Path:
    d = torch.load(src, weights_only=True)
    for k, v in changes.items():
        if v is None:
            del d[k]
        else:
            d[k] = v
    torch.save(d, dst)
    return dst


def test_mismatched_policy_contents(tmp_path: Path, good_policy: Path):
    d = torch.load(good_policy, weights_only=True)
    w, b = d["weights"], d["biases"]
    cases = [
        ("version.pt", {"version": POLICY_VERSION + 1}, "version"),
        ("no_weights.pt", {"weights": None}, "malformed"),
        ("four_inputs.pt", {"weights": [w[0][:4], *w[1:]]}, "inconsistent network shapes"),
        ("two_outputs.pt", {"weights": [*w[:2], torch.zeros(16, 2)], "biases": [*b[:2], torch.zeros(2)]},
         "inconsistent network shapes"),
        ("chain.pt", {"weights": [w[0], w[2]], "biases": [b[0], b[2]]}, "inconsistent network shapes"),
        ("bias.pt", {"biases": [b[0][:5], *b[1:]]}, "inconsistent network shapes"),
        ("activation.pt", {"activation": "sigmoid"}, "inconsistent network shapes"),
        ("scale.pt", {"obs_scale": [1.0, 2.0]}, "inconsistent network shapes"),
        ("nan.pt", {"weights": [w[0].clone().fill_(float("nan")), *w[1:]]}, "non-finite weights"),
    ]
    for name, changes, pattern in cases:
        p = _rewrite(good_policy, tmp_path / name, **changes)
        with pytest.raises(CheckpointError, match=pattern) as e:
            Policy(p)
        assert str(p) in str(e.value) and "\n" not in str(e.value), name
