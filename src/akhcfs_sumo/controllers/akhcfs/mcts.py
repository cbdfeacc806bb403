"""Pseudo-code 4 and Eq. (21): Monte Carlo tree search over the measurement noise R of AK-HCFS.

A node at depth d holds the ego's state after d predicted steps; its children apply each R of ``r_actions``
for step d+1: ``H = P_N / (P_N + R)`` (Eq. 17), ``a = a_TD3 + H (a_CACC - a_TD3)`` (Eq. 16) at the node's state,
then the lag and the reward (Eq. 15, or the jerk term; R23). A node is terminal at a predicted contact or at
the search depth. Selection: UCB1 (Eq. 21) with probability 1 - p_random (C decays by c_decay per greedy
selection), else a uniformly random child; expansion generates all children; the reward of the selected node
is back-propagated, each node adding ``gamma^(l_node - 1) r`` (root l = 1).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.controllers.akhcfs.kalman import blend, kalman_gain
from akhcfs_sumo.controllers.cacc import cacc_acceleration
from akhcfs_sumo.controllers.lookahead import LookaheadParams, Prediction, ego_observation, ego_step
from akhcfs_sumo.jit import formula
from akhcfs_sumo.policy import ActorNet, actor_forward
from akhcfs_sumo.vehicles.platoon import bumper_gap

DEFAULT_SEED = 88172645463325252
"""xorshift state used when a decision's seed is 0"""


class SearchParams(NamedTuple):
    """The MCTS settings of one decision (from :class:`~akhcfs_sumo.config.AKHCFSConfig`)."""

    r_actions: np.ndarray
    """candidate measurement noises R (the action set; R22)"""
    iterations: int
    """iterations per decision"""
    c0: float
    """initial UCB1 exploration constant C (Eq. 21)"""
    c_decay: float
    """C is multiplied by this after every greedy selection"""
    p_random: float
    """probability of a uniformly random child"""
    gamma: float
    """discount of the back-propagation"""
    jerk_only: bool
    """node reward = the comfort term only (R23)"""


@formula
def xorshift_uniform(state: Any) -> float:
    """xorshift64* uniform in [0, 1) on a one-element uint64 state (seeded per decision: bit-identical reruns)."""
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    return float((x * np.uint64(2685821657736338717)) >> np.uint64(11)) / 9007199254740992.0


@formula
def mcts_search(xe: float, ve: float, ae: float, pred: Prediction, max_depth: int, p_n: float,
                s: SearchParams, seed: Any, net: ActorNet, work: Any, p: LookaheadParams,
                root_visits: Any) -> int:
    """Pseudo-code 4: returns the index of the most-visited root child (the chosen R); ``root_visits`` gets counts."""
    K = s.r_actions.shape[0]
    cap = 1 + (s.iterations + 1) * K
    parent = np.empty(cap, np.int64)
    depth = np.empty(cap, np.int64)
    first = np.full(cap, -1, np.int64)
    visits = np.zeros(cap, np.float64)
    value = np.zeros(cap, np.float64)
    rewards = np.zeros(cap, np.float64)
    terminal = np.zeros(cap, np.bool_)
    sx = np.empty(cap, np.float64)
    sv = np.empty(cap, np.float64)
    sa = np.empty(cap, np.float64)
    H = np.empty(K, np.float64)
    for j in range(K):
        H[j] = kalman_gain(p_n, s.r_actions[j])  # Eq. (17)
    rng = np.empty(1, np.uint64)
    rng[0] = seed if seed != np.uint64(0) else np.uint64(DEFAULT_SEED)
    length = p.platoon.length
    obs = np.zeros(5)
    parent[0], depth[0], sx[0], sv[0], sa[0] = -1, 0, xe, ve, ae
    terminal[0] = max_depth <= 0
    n_nodes = 1
    C = s.c0
    disc_pow = np.empty(max_depth + 2, np.float64)
    disc_pow[0] = 1.0
    for d in range(1, max_depth + 2):
        disc_pow[d] = disc_pow[d - 1] * s.gamma
    for _ in range(s.iterations):
        node = 0
        while first[node] >= 0:  # selection
            f = first[node]
            if xorshift_uniform(rng) > s.p_random:
                best, best_u = f, -math.inf
                ln_p = math.log(visits[node]) if visits[node] > 0 else 0.0
                for c in range(f, f + K):
                    if visits[c] == 0.0:
                        best = c
                        break
                    u = value[c] / visits[c] + C * math.sqrt(ln_p / visits[c])  # Eq. (21)
                    if u > best_u:
                        best, best_u = c, u
                node = best
                C *= s.c_decay
            else:
                node = f + min(int(xorshift_uniform(rng) * K), K - 1)
        if not terminal[node] and n_nodes + K <= cap:  # expansion: generate all children
            d = depth[node]
            x0, v0, a0 = sx[node], sv[node], sa[node]
            o = ego_observation(x0, v0, pred, d, length)
            obs[0], obs[1], obs[2], obs[3], obs[4] = o
            actor_forward(obs, net, work)  # the actor's action lands in work[2, 0]
            a_td3 = work[2, 0]
            a_cacc = cacc_acceleration(o[0], pred.vp[d], v0, a0, p.cacc)
            first[node] = n_nodes
            for j in range(K):
                c = n_nodes + j
                x2, v2, a2, r = ego_step(x0, v0, a0, blend(a_td3, a_cacc, H[j]), pred, d, p, s.jerk_only)  # Eq. (16)
                parent[c], depth[c], sx[c], sv[c], sa[c] = node, d + 1, x2, v2, a2
                rewards[c] = r
                terminal[c] = bumper_gap(pred.xp[d + 1], x2, length) <= p.collision_gap or d + 1 >= max_depth
            n_nodes += K
        r = rewards[node]
        while node >= 0:  # back-propagation
            visits[node] += 1.0
            value[node] += disc_pow[depth[node]] * r  # gamma^(l_node - 1) r, root at l = 1
            node = parent[node]
    f = first[0]
    best, best_n = 0, -1.0
    for j in range(K):
        root_visits[j] = visits[f + j] if f >= 0 else 0.0
        if root_visits[j] > best_n:
            best, best_n = j, root_visits[j]
    return best
