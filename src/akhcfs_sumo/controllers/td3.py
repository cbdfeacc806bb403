"""The TD3 controller: a trained actor (Section 4.2) driving an AV from the Eq. (6) state, noise-free.

The actor is loaded from a policy file (:class:`akhcfs_sumo.policy.Policy`) named by the configuration's
``policy`` section and evaluated by the package's one forward pass (:func:`akhcfs_sumo.policy.actor_action`,
compiled).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.jit import Kernel
from akhcfs_sumo.mdp import observation
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.policy import Policy, actor_action, actor_workspace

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

    def describe(self) -> dict[str, Any]:
        """Policy file and its training record."""
        m = self.policy.meta
        return {"name": self.name, "policy": str(self.policy.path.name), "hidden": list(self.policy.hidden),
                "trained_steps": m.get("env_steps"), "train_seed": m.get("seed"),
                "train_code_version": m.get("code_version"), "train_data_version": m.get("data_version")}
