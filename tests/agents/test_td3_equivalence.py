"""The package's TD3Agent and Stable-Baselines3's TD3 (as SB3TD3Agent configures it) make the same updates.

Why: the study found SB3's best checkpoints slightly better than TD3Agent's on 4 of its 5 seeds. A code reading found
the two learners mathematically identical (initialisation law, Adam's betas / eps, critic loss = sum of the two
mean squared TD errors, target smoothing N(0, target_noise) clipped to +-noise_clip in the normalised [-1, 1]
action space, the global policy-delay counter, Polyak averaging, uniform replay with replacement, update_every
gradient steps per update_every transitions). If so, the two differ only in their random streams (initial
weights, replay indices, smoothing noise) and in float32 rounding (TD3Agent: hand-written backward passes,
``baddbmm`` twin critics, a fused Adam kernel, ``lerp_``; SB3: autograd, ``torch.optim.Adam``, mul / add Polyak),
and the study's gap between them cannot come from an implementation difference (only from the random streams).

What this shows: both agents get the same weights (TD3Agent's initial actor, critics and targets copied into SB3's
modules, checked by a forward pass), the same replay contents (the same transitions through ``observe``, checked
array by array), and, at every gradient step, the same mini-batch rows and the same smoothing noise. The seams are
the random draws only, so each side's own sampling, TD-target, loss, backward, optimiser and Polyak code runs:
TD3Agent's replay index generator (``_rng_replay.integers``, under ``ReplayBuffer.sample``) and its
``torch.randn`` draw in ``update``; SB3's ``replay_buffer.sample`` (replaced by its own ``_get_samples`` on the
given indices) and the ``Tensor.normal_`` draw in ``TD3.train``. After several bursts of ``update_every``
gradient steps (many policy-delay cycles, also with a policy delay that does not divide the burst, so the counter
carries across bursts) the actor, the critics and both targets agree to float32 rounding, and the actor and the
targets are updated at the same gradient steps on both sides.

Tolerance (absolute, ``ATOL = 5e-4`` = half of one Adam step at lr 1e-3; measured with 200 steps, seeds 0-6 and
policy delays 2 and 3, printed with ``-s``): float32 rounding alone leaves at most ~6e-7 in every group (13 of 14
runs; this test's seed: <= 5.4e-7). But the critics are ReLU networks: now and then (1 of the 14 runs, and a
400-step run) a pre-activation lands within rounding of 0 (|z| ~ 1e-8) for one sample, the two sides put it on
opposite sides of the kink, that sample's gradient enters one side's critic (or, through dQ/da, actor) step and
not the other's, and Adam's normalised momentum turns it into a parameter difference of up to 1.3e-4, which then
stays put. That is still rounding, not a different update rule, and a tolerance tight enough to fail on it would
make this test fail on a torch upgrade for no reason. Real differences of the update rule, tried by perturbing the
SB3 side, leave more: a 1% smaller smoothing noise 0.7-1.3e-3 in the critics, a 1% larger tau 1.1e-3-1.7e-2, a batch
shifted by one row 1.2e-2; a changed policy-delay schedule fails the schedule assertions outright.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from torch import nn

pytest.importorskip("stable_baselines3")

import stable_baselines3.td3.td3 as sb3_td3_module

from akhcfs_sumo.agents import TD3Agent, TD3Config
from akhcfs_sumo.agents.networks import _forward
from akhcfs_sumo.agents.sb3_td3 import SB3TD3Agent

OBS_DIM, ACT_DIM, ACT_LOW, ACT_HIGH = 5, 1, -3.0, 3.0  # the car-following task's (tests/agents/test_sb3_agent.py)
N_FILL = 1000  # transitions in both replay buffers
BURSTS = 4  # update(update_every) calls: 4 x 50 = 200 gradient steps
ATOL = 5e-4  # the module docstring
TASK_YAML = Path(__file__).resolve().parents[2] / "controllers" / "td3.yaml"


def task_config(**overrides) -> TD3Config:
    """controllers/td3.yaml's td3 block (architecture, rates, noises, delay, burst), a smaller replay buffer."""
    td3 = dict(yaml.safe_load(TASK_YAML.read_text())["train"]["td3"])
    td3.update(buffer_size=2 * N_FILL, **overrides)
    return TD3Config.from_dict(td3)


def heads(sb3_module) -> list[list[nn.Linear]]:
    """SB3's Linear layers as TD3Agent's heads: the actor is one head, the twin critics are two."""
    nets = [sb3_module.mu] if hasattr(sb3_module, "mu") else list(sb3_module.q_networks)
    return [[m for m in net if isinstance(m, nn.Linear)] for net in nets]


def flat_from_sb3(sb3_module, layout) -> torch.Tensor:
    """SB3's parameters in TD3Agent's flat layout (``x @ W + b``: W is the transposed Linear weight)."""
    flat = torch.empty(layout.numel)
    hs = heads(sb3_module)
    assert len(hs) == layout.heads
    for i, (w, b) in enumerate(zip(*layout.views(flat), strict=True)):
        w3, b3 = w.view(layout.heads, *w.shape[-2:]), b.view(layout.heads, 1, b.shape[-1])
        for h, lins in enumerate(hs):
            w3[h].copy_(lins[i].weight.detach().T)
            b3[h, 0].copy_(lins[i].bias.detach())
    return flat


def copy_into_sb3(flat: torch.Tensor, layout, sb3_module) -> None:
    """TD3Agent's flat parameters into SB3's Linear layers (in place: the optimisers keep their tensors)."""
    hs = heads(sb3_module)
    assert len(hs) == layout.heads and all(len(lins) == len(layout.shapes) for lins in hs)
    with torch.no_grad():
        for i, (w, b) in enumerate(zip(*layout.views(flat), strict=True)):
            w3, b3 = w.view(layout.heads, *w.shape[-2:]), b.view(layout.heads, 1, b.shape[-1])
            for h, lins in enumerate(hs):
                lins[i].weight.copy_(w3[h].T)
                lins[i].bias.copy_(b3[h, 0])


def groups(ours: TD3Agent, sb3: SB3TD3Agent) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Every parameter group as (TD3Agent's flat vector, SB3's in the same layout)."""
    m = sb3.model
    return {name: (getattr(ours, name), flat_from_sb3(getattr(m, name), layout))
            for name, layout in (("actor", ours._a_layout), ("critic", ours._c_layout),
                                 ("actor_target", ours._a_layout), ("critic_target", ours._c_layout))}


class _GivenIndices:
    """Stands in for TD3Agent's replay generator: ``integers`` returns the given mini-batch rows, in order."""

    def __init__(self, idx: np.ndarray, size: int) -> None:
        self.idx, self.size, self.pos = idx, size, 0

    def integers(self, low, high, size):
        assert (low, high) == (0, self.size)
        out = self.idx[self.pos:self.pos + size // self.idx.shape[1]].reshape(-1)
        assert out.size == size
        self.pos += out.size // self.idx.shape[1]
        return out


@pytest.mark.parametrize("policy_delay", [2, 3], ids=["task-delay-2", "delay-3-across-bursts"])
def test_td3agent_and_sb3_make_the_same_updates(policy_delay, monkeypatch):
    assert torch.get_num_threads() == 1  # tests/agents/conftest.py: what `akhcfs train` asks for
    cfg = task_config(policy_delay=policy_delay)
    assert (cfg.actor_hidden, cfg.critic_hidden, cfg.batch_size, cfg.update_every) == ((32, 16), (64, 64), 100, 50)
    ours = TD3Agent(OBS_DIM, ACT_DIM, ACT_LOW, ACT_HIGH, cfg)
    sb3 = SB3TD3Agent(OBS_DIM, ACT_DIM, ACT_LOW, ACT_HIGH, cfg)
    m, rb = sb3.model, sb3.model.replay_buffer
    for opt, lr in ((m.actor.optimizer, cfg.actor_lr), (m.critic.optimizer, cfg.critic_lr)):  # _Adam's settings
        g = opt.param_groups[0]
        assert isinstance(opt, torch.optim.Adam) and len(opt.param_groups) == 1
        assert (g["lr"], g["betas"], g["eps"], g["weight_decay"], g["amsgrad"]) == (lr, (0.9, 0.999), 1e-8, 0, False)
    assert (ours.actor_opt.beta1, ours.actor_opt.beta2, ours.actor_opt.eps) == (0.9, 0.999, 1e-8)

    # 1. the same weights: TD3Agent's into SB3's modules, checked by a forward pass of each network
    for name, (flat, theirs) in groups(ours, sb3).items():
        assert not torch.equal(flat, theirs), name  # different seeds' streams before the copy
        layout = ours._a_layout if name.startswith("actor") else ours._c_layout
        copy_into_sb3(flat, layout, getattr(m, name))
    start = {}
    for name, (flat, theirs) in groups(ours, sb3).items():
        torch.testing.assert_close(theirs, flat, rtol=0, atol=0, msg=name)
        start[name] = flat.clone()
    rng = np.random.default_rng(12345)
    o = rng.normal(size=(64, OBS_DIM)).astype(np.float32)
    a_env = rng.uniform(ACT_LOW, ACT_HIGH, size=(64, ACT_DIM)).astype(np.float32)
    ot, at = torch.from_numpy(o), torch.from_numpy(ours.normalize_action(a_env).astype(np.float32))
    with torch.no_grad():
        torch.testing.assert_close(sb3.actor_torch(o), ours.actor_torch(o))
        target_actor = _forward(ours._aw_t, ours._ab_t, ours.cfg.actor_activation, True, ot)
        torch.testing.assert_close(m.actor_target(ot), target_actor)
        for target, critic in ((False, m.critic), (True, m.critic_target)):
            torch.testing.assert_close(torch.stack(critic(ot, at)), ours.critic_torch(o, a_env, target=target))

    # 2. the same replay contents (terminal transitions included)
    for _ in range(N_FILL):
        obs = rng.normal(size=OBS_DIM)
        act = rng.uniform(ACT_LOW, ACT_HIGH, size=ACT_DIM)
        nxt = 0.9 * obs + 0.1 * rng.normal(size=OBS_DIM)
        rew, term = float(-abs(obs[0]) + 0.1 * rng.normal()), bool(rng.random() < 0.05)
        for agent in (ours, sb3):
            agent.observe(obs, act, rew, nxt, term)
    buf, n = ours.buffer, N_FILL
    assert len(buf) == n and rb.pos == n and not rb.full  # SB3 samples from [0, pos) as TD3Agent from [0, size)
    for cols, arr in ((buf.sl_obs, rb.observations), (buf.sl_act, rb.actions), (buf.sl_next_obs,
                      rb.next_observations), (slice(buf.col_rew, buf.col_rew + 1), rb.rewards[:, :, None]),
                      (slice(buf.col_done, buf.col_done + 1), rb.dones[:, :, None])):
        np.testing.assert_array_equal(buf.data[:n, cols], arr[:n, 0])
    assert 0 < rb.dones[:n].sum() < n and not rb.timeouts.any()

    # 3. the same batch rows and smoothing noise at every gradient step, through each side's random-draw seam
    n_steps = BURSTS * cfg.update_every
    idx = rng.integers(0, n, size=(n_steps, cfg.batch_size))
    z = torch.from_numpy(rng.standard_normal((n_steps, cfg.batch_size, ACT_DIM)).astype(np.float32))
    ours._rng_replay = _GivenIndices(idx, n)  # type: ignore[assignment]
    sb3_sampled: list[int] = []

    def sb3_sample(batch_size, env=None):
        k = m._n_updates - 1  # TD3.train counts the step before it samples
        assert batch_size == cfg.batch_size
        sb3_sampled.append(k)
        return rb._get_samples(idx[k], env=env)

    monkeypatch.setattr(rb, "sample", sb3_sample)
    real_randn, real_normal_ = torch.randn, torch.Tensor.normal_
    ours_drawn = [0]

    def ours_randn(*size, generator=None, **kw):
        shape = tuple(size[0]) if len(size) == 1 else size
        assert generator is ours._gen and shape[1:] == (cfg.batch_size, ACT_DIM) and not kw
        k = ours_drawn[0]
        ours_drawn[0] += shape[0]
        return z[k:k + shape[0]].clone()

    def sb3_normal_(self, mean=0.0, std=1.0, *, generator=None):
        assert (mean, std, generator, tuple(self.shape)) == (0, cfg.target_noise, None, (cfg.batch_size, ACT_DIM))
        return self.copy_(z[m._n_updates - 1] * std)  # TD3Agent's z.mul_(target_noise), bit for bit

    # the schedule: at which gradient steps the actor and the targets move, on each side
    ours_actor, ours_targets, sb3_actor, sb3_targets = [], [], [], []
    ours_actor_step, sb3_actor_opt_step = ours._actor_step, m.actor.optimizer.step
    real_polyak = sb3_td3_module.polyak_update

    def ours_actor_step_rec(rows):
        before = (ours.actor_target.clone(), ours.critic_target.clone())
        ours_actor_step(rows)
        ours_actor.append(ours.critic_updates)
        if not torch.equal(before[0], ours.actor_target) and not torch.equal(before[1], ours.critic_target):
            ours_targets.append(ours.critic_updates)

    def sb3_actor_opt_step_rec(*args, **kwargs):
        sb3_actor.append(m._n_updates)
        return sb3_actor_opt_step(*args, **kwargs)

    def sb3_polyak_rec(params, target_params, tau):
        params, target_params = list(params), list(target_params)
        if params:
            assert tau == cfg.tau
            sb3_targets.append(m._n_updates)
        real_polyak(params, target_params, tau)

    monkeypatch.setattr(ours, "_actor_step", ours_actor_step_rec)
    monkeypatch.setattr(m.actor.optimizer, "step", sb3_actor_opt_step_rec)
    monkeypatch.setattr(sb3_td3_module, "polyak_update", sb3_polyak_rec)

    # 4. bursts of update_every gradient steps, the trainer's schedule; compare after each burst
    worst: dict[str, float] = {}
    for burst in range(1, BURSTS + 1):
        with monkeypatch.context() as mp:
            mp.setattr(torch, "randn", ours_randn)
            ours.update(cfg.update_every)
        with monkeypatch.context() as mp:
            mp.setattr(torch.Tensor, "normal_", sb3_normal_)
            sb3.update(cfg.update_every)
        assert torch.randn is real_randn and torch.Tensor.normal_ is real_normal_
        steps = burst * cfg.update_every
        assert ours.critic_updates == sb3.critic_updates == steps == ours_drawn[0]
        assert sb3_sampled == list(range(steps)) and ours._rng_replay.pos == steps
        assert ours.actor_updates == sb3.actor_updates == steps // policy_delay
        for name, (flat, theirs) in groups(ours, sb3).items():
            worst[name] = max(worst.get(name, 0.0), float((flat - theirs).abs().max()))
            where = f"{name} after {steps} steps"
            torch.testing.assert_close(theirs, flat, rtol=0.0, atol=ATOL, msg=lambda msg, w=where: f"{w}: {msg}")

    expected = [k for k in range(1, n_steps + 1) if k % policy_delay == 0]
    assert ours_actor == ours_targets == sb3_actor == expected
    assert sb3_targets == [k for k in expected for _ in range(2)]  # critic targets, then actor target
    for name, (flat, _) in groups(ours, sb3).items():  # the networks did move: not a trivial agreement
        assert float((flat - start[name]).abs().max()) > 10 * ATOL, name
    print(f"\npolicy_delay {policy_delay}, {n_steps} steps: max |TD3Agent - SB3| "
          + ", ".join(f"{k} {v:.2e}" for k, v in worst.items()))
