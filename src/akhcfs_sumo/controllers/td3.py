"""The TD3 controller: a trained actor (Section 4.2) driving an AV from the Eq. (6) state.

The policy file (``controllers/td3_policy.pt``, written by ``make train``) holds only the actor's weights and
the metadata of its training, as tensors and plain types; it is read with ``torch.load(weights_only=True)``
and checked (format, shapes, network size against the configured one), so a corrupt, truncated or mismatched
file is a :class:`~akhcfs_sumo.errors.CheckpointError` naming the file. The forward pass runs in numpy
(about a microsecond; a torch call costs tens), and equals torch's within 1e-6 (tests/test_td3_controller.py).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller, register
from akhcfs_sumo.errors import CheckpointError
from akhcfs_sumo.mdp import OBS_SCALE, observation
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.vehicles.platoon import PlatoonState

POLICY_FORMAT = "akhcfs_sumo.td3_policy"
"""value of the ``format`` key of a policy file"""
POLICY_VERSION = 1
DEFAULT_POLICY = CONTROLLERS_DIR / "td3_policy.pt"
"""the shipped trained policy"""


def save_policy(path: str | Path, weights: list[np.ndarray], biases: list[np.ndarray], activation: str,
                act_low: float, act_high: float, meta: dict[str, Any]) -> Path:
    """Write a policy file atomically (tensors and plain types only)."""
    import torch

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "format": POLICY_FORMAT, "version": POLICY_VERSION, "activation": activation,
        "weights": [torch.from_numpy(np.ascontiguousarray(w, dtype=np.float64)) for w in weights],
        "biases": [torch.from_numpy(np.ascontiguousarray(b, dtype=np.float64)) for b in biases],
        "obs_scale": list(OBS_SCALE), "act_low": float(act_low), "act_high": float(act_high),
        "meta_json": json.dumps(meta, sort_keys=True, default=str),
    }
    import io

    from akhcfs_sumo.data.events import _atomic_write_bytes

    buf = io.BytesIO()
    torch.save(payload, buf)
    _atomic_write_bytes(p, buf.getvalue())
    return p


def default_policy_path() -> Path:
    """The policy the td3/hcfs/akhcfs controllers load: ``AKHCFS_TD3_POLICY`` if set, else the shipped one."""
    return Path(os.environ.get("AKHCFS_TD3_POLICY", DEFAULT_POLICY))


def configured_actor_hidden() -> tuple[int, ...] | None:
    """The actor size the training configuration declares (controllers/td3.yaml ``train.td3.actor_hidden``)."""
    from akhcfs_sumo.config import read_yaml

    p = CONTROLLERS_DIR / "td3.yaml"
    if not p.is_file():
        return None
    h = (read_yaml(p).get("train") or {}).get("td3", {}).get("actor_hidden")
    return tuple(int(v) for v in h) if isinstance(h, list) else None


class Policy:
    """A loaded actor: weights (in, out), biases, activation, bounds and training metadata."""

    def __init__(self, path: str | Path, expect_hidden: tuple[int, ...] | None = None) -> None:
        import torch

        p = Path(path)
        self.path = p
        if not p.is_file():
            raise CheckpointError(f"policy file {p} does not exist (train one with `make train`)")
        try:
            d = torch.load(p, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for corrupt / foreign files
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(f"policy file {p}: not a readable checkpoint ({msg[:160]})") from None
        if not isinstance(d, dict) or d.get("format") != POLICY_FORMAT:
            raise CheckpointError(f"policy file {p}: not an akhcfs TD3 policy (format key missing or wrong)")
        if d.get("version") != POLICY_VERSION:
            raise CheckpointError(f"policy file {p}: version {d.get('version')!r}, this code reads {POLICY_VERSION}")
        try:
            self.weights = [t.numpy().astype(np.float64) for t in d["weights"]]
            self.biases = [t.numpy().astype(np.float64) for t in d["biases"]]
            self.activation = str(d["activation"])
            self.obs_scale = np.asarray(d["obs_scale"], dtype=np.float64)
            self.act_low, self.act_high = float(d["act_low"]), float(d["act_high"])
            self.meta = json.loads(d["meta_json"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CheckpointError(f"policy file {p}: malformed ({exc})") from None
        dims = [w.shape for w in self.weights]
        ok = (len(self.weights) == len(self.biases) >= 1 and all(len(s) == 2 for s in dims)
              and dims[0][0] == 5 and dims[-1][1] == 1
              and all(dims[i][1] == dims[i + 1][0] for i in range(len(dims) - 1))
              and all(b.shape == (w.shape[1],) for w, b in zip(self.weights, self.biases, strict=True))
              and self.activation in ("tanh", "relu") and self.obs_scale.shape == (5,))
        if not ok:
            raise CheckpointError(f"policy file {p}: inconsistent network shapes {dims}")
        hidden = tuple(s[1] for s in dims[:-1])
        if expect_hidden is not None and tuple(expect_hidden) != hidden:
            raise CheckpointError(f"policy file {p}: actor hidden layers {list(hidden)}, the configuration expects "
                                  f"{list(expect_hidden)}")
        if not all(np.all(np.isfinite(w)) for w in self.weights + self.biases):
            raise CheckpointError(f"policy file {p}: non-finite weights")
        self.hidden = hidden
        self._act = np.tanh if self.activation == "tanh" else (lambda z: np.maximum(z, 0.0))
        self._center = 0.5 * (self.act_high + self.act_low)
        self._half = 0.5 * (self.act_high - self.act_low)

    def __call__(self, obs_raw: np.ndarray) -> np.ndarray:
        """Action(s) in m/s^2 for raw Eq. (6) states of shape (5,) or (batch, 5)."""
        h = np.asarray(obs_raw, dtype=np.float64) / self.obs_scale
        n = len(self.weights)
        for i, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            h = h @ w + b
            h = np.tanh(h) if i == n - 1 else self._act(h)
        return self._center + self._half * h


@register("td3")
class TD3Controller(Controller):
    """Drives an AV with a trained TD3 actor, noise-free (Section 4.3 evaluation)."""

    name = "td3"

    def __init__(self, cfg: Config, policy_path: str | Path | None = None,
                 expect_hidden: tuple[int, ...] | None = None) -> None:
        self.cfg = cfg
        path = Path(policy_path) if policy_path else default_policy_path()
        self.policy = Policy(path, expect_hidden if expect_hidden is not None else configured_actor_hidden())

    def act(self, state: PlatoonState, ego: int) -> float:
        """The actor's deterministic action for the ego's Eq. (6) state [m/s^2]."""
        return float(self.policy(np.array(observation(state, ego)))[0])

    def describe(self) -> dict[str, Any]:
        """Policy file and its training record."""
        m = self.policy.meta
        return {"name": self.name, "policy": str(self.policy.path.name), "hidden": list(self.policy.hidden),
                "trained_steps": m.get("env_steps"), "train_seed": m.get("seed"),
                "train_code_version": m.get("code_version"), "train_data_version": m.get("data_version")}
