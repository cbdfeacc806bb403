"""One AK-HCFS decision (Fig. 1 a1): lookahead (Pseudo-code 2), Kalman (Pseudo-code 3), MCTS (Pseudo-code 4), blend.

The lookahead finds N (or uses TD3 alone, Eq. 17's "else"), the Kalman iteration gives P_N (:mod:`.kalman`), MCTS
chooses R (:mod:`.mcts`), and Eqs. (16)-(17) blend the TD3 and CACC actions with ``H = P_N / (P_N + R)``. The four
steps: docs/paper_to_code.md, section "One AK-HCFS decision (`akhcfs_sumo.controllers.akhcfs.decision`)".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.config import AKHCFSConfig
from akhcfs_sumo.controllers.akhcfs.kalman import blend, kalman_gain, kalman_pn, measurement_noise
from akhcfs_sumo.controllers.akhcfs.mcts import SearchParams, mcts_search, mcts_search_lazy
from akhcfs_sumo.controllers.cacc import cacc_acceleration
from akhcfs_sumo.controllers.lookahead import (
    LookaheadParams,
    Prediction,
    ego_observation,
    ego_rollout_sums,
    front_rollout,
    new_prediction,
)
from akhcfs_sumo.jit import formula
from akhcfs_sumo.policy import ActorNet, actor_forward, actor_workspace

DECISION_FIELDS = ("a", "N", "P_N", "R", "H", "a_td3", "a_cacc")
"""What :func:`decide` returns, in order (N = 0 when H = 0 by Eq. 17; P_N and R are then NaN)."""


class DecisionParams(NamedTuple):
    """The AK-HCFS settings a decision reads besides the lookahead physics."""

    gamma: float
    """discount of the lookahead sums (Eq. 17)"""
    q: float
    """Q_measure (Pseudo-code 3)"""
    r_meas: float
    """R_measure (Pseudo-code 3)"""
    a1: float
    """A_1 (Pseudo-code 3)"""
    literal_loop: bool
    """the literal Kalman loop bound (R20)"""
    depth_m: bool
    """search to depth M instead of N (R21)"""
    reference_search: bool
    """run :func:`~.mcts.mcts_search` (Pseudo-code 4 as written) instead of :func:`~.mcts.mcts_search_lazy`"""
    search: SearchParams
    """the MCTS settings"""


def decision_params(p: AKHCFSConfig) -> DecisionParams:
    """The decision record of an AK-HCFS configuration."""
    search = SearchParams(np.asarray(p.r_actions, dtype=np.float64), p.mcts_iterations, p.mcts_c, p.mcts_c_decay,
                          p.mcts_random, p.gamma, p.mcts_reward == "jerk",
                          p.mcts_kernel in ("fast_tanh", "decided_fast_tanh"), p.r_scale == "p_n",
                          p.mcts_kernel in ("decided", "decided_fast_tanh"))
    return DecisionParams(p.gamma, p.q_measure, p.r_measure, p.a1, p.kalman_iterations == "loop_literal",
                          p.mcts_depth == "M", p.mcts_kernel == "reference", search)


class Workspace(NamedTuple):
    """Preallocated arrays of one controller's decisions."""

    pred: Prediction
    """the front rollout"""
    r_td3: np.ndarray
    """R_TD3(t), t = 1..M"""
    r_cacc: np.ndarray
    """R_CACC(t), t = 1..M"""
    actor: np.ndarray
    """the actor's scratch"""
    root_visits: np.ndarray
    """visit counts of the root's children"""
    out: np.ndarray
    """the decision record (:data:`DECISION_FIELDS`)"""


def new_workspace(horizon: int, n_actions: int, net: ActorNet) -> Workspace:
    """A :class:`Workspace` for horizon M and an action set of ``n_actions``."""
    return Workspace(new_prediction(horizon), np.zeros(horizon), np.zeros(horizon), actor_workspace(net),
                     np.zeros(n_actions), np.zeros(len(DECISION_FIELDS)))


@formula
def decide(x: Any, v: Any, a: Any, is_av: Any, ego: int, head_v: Any, p: LookaheadParams, d: DecisionParams,
           net: ActorNet, seed: Any, ws: Workspace) -> None:
    """One AK-HCFS decision for vehicle ``ego``; the record (:data:`DECISION_FIELDS`) is written to ``ws.out``."""
    pred = ws.pred
    front_rollout(x, v, a, is_av, ego, head_v, p, pred)
    xe, ve, ae = x[ego], v[ego], a[ego]
    obs = np.zeros(5)
    o = ego_observation(xe, ve, pred, 0, p.platoon.length)
    obs[0], obs[1], obs[2], obs[3], obs[4] = o
    actor_forward(obs, net, ws.actor)  # the actor's action lands in ws.actor[2, 0]
    a_td3 = ws.actor[2, 0]
    a_cacc = cacc_acceleration(o[0], pred.vp[0], ve, ae, p.cacc)
    ego_rollout_sums(xe, ve, ae, pred, True, net, ws.actor, p, d.gamma, ws.r_td3)  # Pseudo-code 2, TD3 branch
    ego_rollout_sums(xe, ve, ae, pred, False, net, ws.actor, p, d.gamma, ws.r_cacc)  # Pseudo-code 2, CACC branch
    M = head_v.shape[0]
    N = 0
    for t in range(M):  # Pseudo-code 2 line 8: first t with R_CACC > R_TD3
        if ws.r_cacc[t] > ws.r_td3[t]:
            N = t + 1
            break
    out = ws.out
    if N == 0:  # Eq. (17), else branch: H = 0, TD3 alone
        out[0], out[1], out[2], out[3], out[4], out[5], out[6] = a_td3, 0.0, math.nan, math.nan, 0.0, a_td3, a_cacc
        return
    p_n = kalman_pn(N, d.q, d.r_meas, d.a1, d.literal_loop)  # Pseudo-code 3
    depth = M if d.depth_m else N
    if d.reference_search:  # Pseudo-code 4
        j = mcts_search(xe, ve, ae, pred, depth, p_n, d.search, seed, net, ws.actor, p, ws.root_visits)
    else:  # the same search, less work (akhcfs.mcts_kernel)
        j = mcts_search_lazy(xe, ve, ae, pred, depth, p_n, d.search, seed, net, ws.actor, p, ws.root_visits)
    R = measurement_noise(d.search.r_actions[j], p_n, d.search.r_times_p_n)  # the chosen action (akhcfs.r_scale)
    H = kalman_gain(p_n, R)  # Eq. (17)
    out[0] = blend(a_td3, a_cacc, H)  # Eq. (16)
    out[1], out[2], out[3], out[4], out[5], out[6] = float(N), p_n, R, H, a_td3, a_cacc
