"""The TD3 controller: a trained actor (Section 4.2) driving an AV from the Eq. (6) state, noise-free.

The actor is loaded from a policy file (:class:`akhcfs_sumo.policy.Policy`) named by the configuration's
``policy`` section and evaluated by the package's one forward pass (:func:`akhcfs_sumo.policy.actor_action`,
compiled); its batched form (:class:`TD3Decider`) runs the same forward pass for every AV of a batch in one call.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.batch_decider import BatchDecider
from akhcfs_sumo.jit import Kernel, formula
from akhcfs_sumo.mdp import observation, state_vector
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.policy import ActorNet, Policy, actor_action, actor_forward, actor_workspace
from akhcfs_sumo.vehicles.platoon import BatchArrays

DEFAULT_POLICY = CONTROLLERS_DIR / "td3_policy.pt"
"""the shipped trained policy"""
POLICY_ENV = "AKHCFS_TD3_POLICY"
"""environment variable naming a policy file to use instead of the shipped one"""


def policy_path(cfg: Config, override: str | Path | None = None) -> Path:
    """The policy file of a run: ``override``, else ``cfg.policy.path``, else ``$AKHCFS_TD3_POLICY``, else shipped."""
    return Path(override or cfg.policy.path or os.environ.get(POLICY_ENV) or DEFAULT_POLICY)


_POLICIES: dict[tuple[str, int, int, tuple[int, ...]], Policy] = {}
"""policies read in this process, by file (path, modification time, size) and expected actor size"""


def load_policy(cfg: Config, override: str | Path | None = None) -> Policy:
    """The run's policy, checked against the configured actor size.

    A file is read once per process while it is unchanged (same path, modification time and size): a sweep builds
    a controller per run, and reading the file costs milliseconds (torch's loader). The policy is read-only.
    """
    path = policy_path(cfg, override)
    hidden = tuple(cfg.policy.actor_hidden)
    try:
        st = path.stat()
    except OSError:
        return Policy(path, hidden)  # the policy's own error names the missing file
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, hidden)
    policy = _POLICIES.get(key)
    if policy is None:
        policy = _POLICIES[key] = Policy(path, hidden)
    return policy


@formula
def td3_action(s: BatchArrays, b: int, i: int, length: float, net: ActorNet, work: Any, obs: Any) -> float:
    """The TD3 actor's action of AV i of slot b of a batch from its Eq. (6) state."""
    o = state_vector(s.x[b, i - 1], s.v[b, i - 1], s.x[b, 0], s.v[b, 0], s.x[b, i], s.v[b, i], length)
    obs[0], obs[1], obs[2], obs[3], obs[4] = o
    actor_forward(obs, net, work)
    a: float = work[2, 0]
    return a


@formula
def td3_all(s: BatchArrays, length: float, net: ActorNet, work: Any) -> None:
    """The TD3 actor for every AV of every active slot of a batch."""
    obs = np.zeros(5)
    for b in range(s.active.shape[0]):
        if s.active[b]:
            for i in range(1, s.n_veh[b]):
                if s.is_av[b, i]:
                    s.u[b, i] = td3_action(s, b, i, length, net, work, obs)


class TD3Controller(Controller):
    """Drives an AV with a trained TD3 actor, noise-free (Section 4.3 evaluation)."""

    name = "td3"

    def __init__(self, cfg: Config, policy_path: str | Path | None = None) -> None:
        self.cfg = cfg
        self.policy = load_policy(cfg, policy_path)
        self._work = actor_workspace(self.policy.net)
        self._action = Kernel(actor_action)

    def act(self, state: Any, ego: int) -> float:
        """The actor's deterministic action for the ego's Eq. (6) state [m/s^2]."""
        return float(self._action(np.array(observation(state, ego), dtype=np.float64), self.policy.net, self._work))

    def batch_decider(self, slots: int, n_vehicles: int, length: float, dt: float) -> BatchDecider:
        """:class:`TD3Decider` (a subclass: per AV)."""
        if type(self) is TD3Controller:
            return TD3Decider(slots, n_vehicles, self)
        return super().batch_decider(slots, n_vehicles, length, dt)

    def describe(self) -> dict[str, Any]:
        """Policy file and its training record."""
        m = self.policy.meta
        return {"name": self.name, "policy": str(self.policy.path.name), "hidden": list(self.policy.hidden),
                "trained_steps": m.get("env_steps"), "train_seed": m.get("seed"),
                "train_code_version": m.get("code_version"), "train_data_version": m.get("data_version")}


class TD3Decider(BatchDecider):
    """The TD3 actor for every AV of a batch in one compiled call (:func:`td3_all`)."""

    def __init__(self, slots: int, n_vehicles: int, proto: TD3Controller) -> None:
        super().__init__(slots, n_vehicles)
        self.net, self.length, self.work = proto.policy.net, proto.cfg.vehicle.length, proto._work
        self._k = Kernel(td3_all)

    def decide(self, s: BatchArrays) -> None:
        """TD3 commands of every AV."""
        self._k(s, self.length, self.net, self.work)
