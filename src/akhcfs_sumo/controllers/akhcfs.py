"""AK-HCFS (Section 3.2): TD3 and CACC blended by an adaptive Kalman gain H from lookahead and MCTS.

One decision for AV ``ego`` at step k (Fig. 1 a1):

1. Pseudo-code 2: from the cloned state, roll the ego TD3-only and CACC-only up to M steps ahead (vehicles in
   front predicted by their own models, the head by ``sim.head_prediction``), accumulating
   ``R_X(t) = sum_{j<=t} gamma^(j-1) r_X,j``. N is the first t with ``R_CACC(t) > R_TD3(t)``; if there is none,
   H = 0 and the TD3 action is used (Eq. 17's "else").
2. Pseudo-code 3 / Eqs. (18)-(20): the Kalman iteration gives P_N (Q 0.01, initial R 0.01, A_1 = 1).
3. Pseudo-code 4 / Eq. (21): MCTS chooses the measurement noise R from ``r_actions``.
4. Eqs. (16)-(17): ``H = P_N / (P_N + R)``, ``a = a_TD3 + H (a_CACC - a_TD3)``.

All of it runs in one compiled kernel (:mod:`akhcfs_sumo.controllers.fastmodel`). Every choice the paper leaves
open is an :class:`AKHCFSConfig` field (paper_readings R20-R23), set in ``controllers/akhcfs.yaml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numba import njit

from akhcfs_sumo.config import Config, from_dict, read_yaml
from akhcfs_sumo.controllers import fastmodel as fm
from akhcfs_sumo.controllers.base import Controller, register
from akhcfs_sumo.controllers.td3 import Policy, configured_actor_hidden, default_policy_path
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.paths import CONTROLLERS_DIR
from akhcfs_sumo.vehicles.platoon import PlatoonState


@dataclass(frozen=True)
class AKHCFSConfig:
    """AK-HCFS parameters (``controllers/akhcfs.yaml``, section ``controller``)."""

    horizon: int = 10
    """M, the maximum prediction step of Pseudo-code 2 [steps]; paper_readings R21"""
    gamma: float = 0.99
    """discount of the lookahead sums (Eq. 17) and of MCTS back-propagation (Eq. 21) [-]"""
    q_measure: float = 0.01
    """process noise covariance Q_measure (Pseudo-code 3)"""
    r_measure: float = 0.01
    """initial measurement noise covariance R_measure (Pseudo-code 3)"""
    a1: float = 1.0
    """initial accumulated error A_1 (Pseudo-code 3)"""
    kalman_iterations: Literal["n_minus_1", "loop_literal"] = "n_minus_1"
    """P_N = the N-th term (N-1 updates, as the text says) or the literal `while kal_n < N-1` loop; R20"""
    r_actions: tuple[float, ...] = (1e-4, 1e-3, 1e-2, 1e-1, 1.0)
    """the MCTS action set: candidate measurement noises R; R22"""
    mcts_iterations: int = 1000
    """MCTS iterations per decision (Section 3.2 B)"""
    mcts_c: float = 7.0
    """UCB1 exploration constant C (Eq. 21)"""
    mcts_c_decay: float = 0.995
    """C is multiplied by this after every greedy selection (Pseudo-code 4 line 7)"""
    mcts_random: float = 0.1
    """probability of a random child instead of the UCB1 choice (Pseudo-code 4 line 5)"""
    mcts_reward: Literal["full", "jerk"] = "full"
    """node reward: the full Eq. (15) or only the comfort term built on the jerk of Eq. (10); R23"""
    mcts_depth: Literal["N", "M"] = "N"
    """a node is terminal at the Nth predicted step (Pseudo-code 4 'Get state, N') or at the Mth; R21"""
    trace_decisions: bool = False
    """record N, P_N, R, H, a_TD3, a_CACC and the command of every decision (RunResult.extras['decisions'])"""

    def __post_init__(self) -> None:
        """Range checks (ConfigError naming the key)."""
        if self.horizon < 1:
            raise ConfigError(f"config key 'controller.horizon': must be >= 1, got {self.horizon}")
        if self.mcts_iterations < 1:
            raise ConfigError(f"config key 'controller.mcts_iterations': must be >= 1, got {self.mcts_iterations}")
        if not self.r_actions or any(not (r > 0 and math.isfinite(r)) for r in self.r_actions):
            raise ConfigError(f"config key 'controller.r_actions': positive finite values, got {self.r_actions}")
        if not 0.0 < self.gamma <= 1.0:
            raise ConfigError(f"config key 'controller.gamma': must be in (0, 1], got {self.gamma}")
        if not 0.0 <= self.mcts_random <= 1.0:
            raise ConfigError(f"config key 'controller.mcts_random': must be in [0, 1], got {self.mcts_random}")


def load_akhcfs_config(path: str | None = None, overrides: dict[str, Any] | None = None) -> AKHCFSConfig:
    """The ``controller`` section of ``controllers/akhcfs.yaml`` (or ``path``) plus overrides."""
    p = path or CONTROLLERS_DIR / "akhcfs.yaml"
    data = read_yaml(p).get("controller", {}) if (path or (CONTROLLERS_DIR / "akhcfs.yaml").is_file()) else {}
    return from_dict(AKHCFSConfig, {**(data or {}), **(overrides or {})}, prefix="controller")


@njit(cache=True)
def _decide(x: np.ndarray, v: np.ndarray, a: np.ndarray, kind: np.ndarray, ego: int, head_v: np.ndarray,
            P: np.ndarray, W1: np.ndarray, b1: np.ndarray, W2: np.ndarray, b2: np.ndarray, W3: np.ndarray,
            b3: np.ndarray, scale: np.ndarray, relu: bool, a_center: float, a_half: float, gamma: float,
            q: float, r_meas: float, a1: float, literal_loop: bool, r_actions: np.ndarray, iterations: int,
            c0: float, c_decay: float, p_random: float, jerk_only: bool, depth_m: bool, seed: np.uint64,
            work: np.ndarray, root_visits: np.ndarray, h1: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """One AK-HCFS decision; returns [a, N, P_N, R, H, a_TD3, a_CACC] (N = 0 when H = 0 by Eq. 17)."""
    M = head_v.shape[0]
    xp, vp, vh, xh = work[0], work[1], work[2], work[3]
    r_td3, r_cacc = work[4, :M], work[5, :M]
    fm.front_rollout(x, v, a, kind, ego, head_v, P, xp, vp, vh, xh)
    L = P[1]
    xe, ve, ae = x[ego], v[ego], a[ego]
    gap = xp[0] - L - xe
    a_td3 = fm.actor_nb(gap, vp[0] - ve, ve, xh[0] - L - xe, vh[0] - ve, W1, b1, W2, b2, W3, b3, scale, relu,
                        a_center, a_half, h1, h2)
    a_cacc = fm.cacc_nb(gap, vp[0], ve, ae, P)
    fm.ego_rollout_sums(xe, ve, ae, xp, vp, vh, xh, True, W1, b1, W2, b2, W3, b3, scale, relu, a_center, a_half,
                        P, gamma, r_td3, h1, h2)  # Pseudo-code 2, TD3 branch
    fm.ego_rollout_sums(xe, ve, ae, xp, vp, vh, xh, False, W1, b1, W2, b2, W3, b3, scale, relu, a_center, a_half,
                        P, gamma, r_cacc, h1, h2)  # Pseudo-code 2, CACC branch
    N = 0
    for t in range(M):  # Pseudo-code 2 line 8: first t with R_CACC > R_TD3
        if r_cacc[t] > r_td3[t]:
            N = t + 1
            break
    out = np.empty(7)
    if N == 0:  # Eq. (17), else branch: H = 0, TD3 alone
        out[0], out[1], out[2], out[3], out[4], out[5], out[6] = a_td3, 0.0, math.nan, math.nan, 0.0, a_td3, a_cacc
        return out
    p_n = fm.kalman_pn(N, q, r_meas, a1, literal_loop)  # Pseudo-code 3
    depth = M if depth_m else N
    j = fm.mcts_search(xe, ve, ae, xp, vp, vh, xh, depth, p_n, r_actions, iterations, c0, c_decay, p_random,
                       gamma, jerk_only, seed, W1, b1, W2, b2, W3, b3, scale, relu, a_center, a_half, P, h1, h2,
                       root_visits)  # Pseudo-code 4
    R = r_actions[j]
    H = p_n / (p_n + R)  # Eq. (17)
    out[0] = a_td3 + H * (a_cacc - a_td3)  # Eq. (16)
    out[1], out[2], out[3], out[4], out[5], out[6] = float(N), p_n, R, H, a_td3, a_cacc
    return out


def _mix_seed(*parts: int) -> np.uint64:
    """SplitMix64 of the parts: a per-decision seed that makes reruns bit-identical."""
    z = 0x9E3779B97F4A7C15
    for p in parts:
        z = (z ^ (int(p) & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        z = (z ^ (z >> 27)) * 0x94D049BB133111EB & 0xFFFFFFFFFFFFFFFF
        z ^= z >> 31
    return np.uint64(z or 1)


@register("akhcfs")
class AKHCFSController(Controller):
    """The adaptive Kalman-based hybrid of TD3 and CACC (Eqs. 16-21, Pseudo-codes 2-4)."""

    name = "akhcfs"

    def __init__(self, cfg: Config, policy_path: str | None = None, config_path: str | None = None,
                 **overrides: Any) -> None:
        if cfg.cacc.e_dot != "analytic":
            raise ConfigError("config key 'cacc.e_dot': AK-HCFS's compiled lookahead supports 'analytic' only")
        self.cfg = cfg
        self.p = load_akhcfs_config(config_path, overrides)
        self.policy = Policy(policy_path or default_policy_path(), configured_actor_hidden())
        if len(self.policy.weights) != 3:
            raise ConfigError(f"AK-HCFS needs an actor with two hidden layers, {self.policy.path} has "
                              f"{len(self.policy.weights) - 1}")
        w, b = self.policy.weights, self.policy.biases
        self._W = tuple(np.ascontiguousarray(m, dtype=np.float64) for m in w)
        self._B = tuple(np.ascontiguousarray(m, dtype=np.float64) for m in b)
        self._scale = np.ascontiguousarray(self.policy.obs_scale, dtype=np.float64)
        self._relu = self.policy.activation == "relu"
        self._center = 0.5 * (self.policy.act_high + self.policy.act_low)
        self._half = 0.5 * (self.policy.act_high - self.policy.act_low)
        self._P = fm.pack_params(cfg)
        self._r_actions = np.asarray(self.p.r_actions, dtype=np.float64)
        M = self.p.horizon
        self._work = np.zeros((6, M + 1))
        self._root_visits = np.zeros(len(self.p.r_actions))
        self._h1 = np.zeros(self._B[0].shape[0])
        self._h2 = np.zeros(self._B[1].shape[0])
        self._head_rec: list[float] | None = None
        self.seed = 0
        self.decisions: list[tuple[int, int, float, float, float, float, float, float, float]] = []

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """New run: new parameters (if cfg changed), new seed, empty decision trace."""
        if cfg is not self.cfg:
            self.cfg = cfg
            self._P = fm.pack_params(cfg)
        self.seed = int(seed)
        self.decisions = []
        self._head_rec = None

    def bind_event(self, head_v_next: list[float]) -> None:
        """Keep the recording only for the oracle head prediction (ablation)."""
        self._head_rec = list(head_v_next) if self.cfg.sim.head_prediction == "oracle" else None

    def decide(self, state: PlatoonState, ego: int) -> np.ndarray:
        """Full decision record [a, N, P_N, R, H, a_TD3, a_CACC] for ``ego`` at ``state``."""
        M = self.p.horizon
        if self._head_rec is not None:
            seq = self._head_rec[state.k: state.k + M]
            head_v = np.array(seq + [seq[-1] if seq else state.v[0]] * (M - len(seq)))
        else:
            head_v = np.full(M, state.v[0])  # constant-speed head (R5)
        kind = np.array([0] + [2 if f else 1 for f in state.is_av[1:]], dtype=np.int64)
        p = self.p
        return _decide(np.array(state.x), np.array(state.v), np.array(state.a), kind, ego, head_v, self._P,
                       self._W[0], self._B[0], self._W[1], self._B[1], self._W[2], self._B[2], self._scale,
                       self._relu, self._center, self._half, p.gamma, p.q_measure, p.r_measure, p.a1,
                       p.kalman_iterations == "loop_literal", self._r_actions, p.mcts_iterations, p.mcts_c,
                       p.mcts_c_decay, p.mcts_random, p.mcts_reward == "jerk", p.mcts_depth == "M",
                       _mix_seed(self.seed, state.k, ego), self._work, self._root_visits, self._h1, self._h2)

    def act(self, state: PlatoonState, ego: int) -> float:
        """The AK-HCFS command of ``ego`` [m/s^2] (Eq. 16)."""
        out = self.decide(state, ego)
        if self.p.trace_decisions:
            self.decisions.append((state.k, ego, *(float(z) for z in out[1:]), float(out[0])))
        return float(out[0])

    def describe(self) -> dict[str, Any]:
        """Parameters and the policy used."""
        d = {"name": self.name, "policy": self.policy.path.name, **self.p.__dict__}
        d["r_actions"] = list(self.p.r_actions)
        return d
