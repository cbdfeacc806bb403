"""Pseudo-code 4 and Eq. (21): Monte Carlo tree search over the measurement noise R of AK-HCFS.

Each child of a node applies one R of ``r_actions`` (``H`` of Eq. 17, ``a`` of Eq. 16, then the lag and the
reward); selection is UCB1 (Eq. 21) or a random child, and the reward is back-propagated with discount.
:func:`mcts_search` is the search as written (the reference); :func:`mcts_search_lazy` returns the same result with
less work. The tree, the selection and the back-propagation: docs/paper_readings.md, section "The search
(`akhcfs_sumo.controllers.akhcfs.mcts`)".
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.controllers.akhcfs.kalman import blend, kalman_gain, measurement_noise
from akhcfs_sumo.controllers.cacc import cacc_acceleration
from akhcfs_sumo.controllers.lookahead import LookaheadParams, Prediction, ego_observation, ego_step
from akhcfs_sumo.jit import formula
from akhcfs_sumo.policy import ActorNet, actor_forward, actor_forward_fast_tanh
from akhcfs_sumo.vehicles.platoon import bumper_gap

DEFAULT_SEED = 88172645463325252
"""xorshift state used when a decision's seed is 0"""
LOG_COUNTS = np.array([0.0] + [math.log(float(n)) for n in range(1, 4097)])
"""``math.log(n)`` of the visit counts n = 1..4096 (0 at n = 0): libm's values, those :func:`mcts_search`
computes, read from a table by :func:`mcts_search_lazy` (larger counts call the log)"""
SQRT_LOG_COUNTS = np.sqrt(LOG_COUNTS)
"""``sqrt(log n)`` (an IEEE square root, correctly rounded like ``math.sqrt``): the largest bonus factor of Eq. (21)
under a parent visited n times"""
LOG_COUNTS.flags.writeable = False
SQRT_LOG_COUNTS.flags.writeable = False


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
    fast_tanh: bool = False
    """:func:`mcts_search_lazy` only: below the root the actor runs with :func:`~akhcfs_sumo.policy.fast_tanh`"""
    r_times_p_n: bool = False
    """``akhcfs.r_scale: p_n``: an action r stands for the measurement noise R = r P_N (:func:`~.kalman.
    measurement_noise`)"""
    stop_decided: bool = False
    """:func:`mcts_search_lazy` only: stop once the remaining iterations can no longer change the most-visited
    root child (the choice is the same; the root's visit counts are those at the stop)"""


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
        H[j] = kalman_gain(p_n, measurement_noise(s.r_actions[j], p_n, s.r_times_p_n))  # Eq. (17)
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


@formula
def mcts_search_lazy(xe: float, ve: float, ae: float, pred: Prediction, max_depth: int, p_n: float,
                     s: SearchParams, seed: Any, net: ActorNet, work: Any, p: LookaheadParams,
                     root_visits: Any) -> int:
    """:func:`mcts_search`'s search with the same result, doing less work: children are stepped when first reached.

    Exact by construction: the same xorshift draws, the same UCB1 comparisons on the same doubles, so the same
    tree, the same root counts and the same choice (``tests/test_mcts_fast.py`` checks it on recorded states):

    * lazy children: the selection reads only visit counts and values of a child, zero until it is first
      reached, so a child is stepped (``ego_step``, contact check) when a selection first reaches it, and a
      node's a_TD3 and a_CACC are computed when its first child is stepped. At ``mcts_depth: M`` that is about a
      third of the eager expansion's actor forwards and a fifth of its steps.
    * Eq. (21) without most square roots: the child of the first largest mean wins outright when every other
      child's mean plus the largest possible bonus ``C sqrt(ln n_parent)`` stays below that mean; correctly
      rounded operations are monotone, so this bound holds for the computed doubles too. Otherwise every
      child's u is computed as in :func:`mcts_search` (same operations, same order).
    * ``log n`` of a visit count from :data:`LOG_COUNTS`, the mean ``value / visits`` kept by the
      back-propagation, a count of visited children per node, the selected path kept for the back-propagation.

    With ``s.fast_tanh`` the actor below the root is :data:`~akhcfs_sumo.policy.actor_forward_fast_tanh` (the
    same network with :func:`~akhcfs_sumo.policy.fast_tanh`): the tree's doubles then differ from the
    reference's in the last bits, so its result is identical only as far as tested (the root's children, and
    the AV's command, still use the exact a_TD3).
    """
    K = s.r_actions.shape[0]
    cap = 1 + (s.iterations + 1) * K
    parent = np.empty(cap, np.int32)
    first = np.empty(cap, np.int32)  # first child, -1 while not expanded
    depth = np.empty(cap, np.int32)
    visits = np.empty(cap, np.float64)
    value = np.empty(cap, np.float64)
    mean = np.empty(cap, np.float64)  # value / visits of a visited node
    seen = np.empty(cap, np.int32)  # children visited at least once
    stepped = np.empty(cap, np.bool_)  # state, reward and terminal flag computed
    rewards = np.empty(cap, np.float64)
    terminal = np.empty(cap, np.bool_)
    sx = np.empty(cap, np.float64)
    sv = np.empty(cap, np.float64)
    sa = np.empty(cap, np.float64)
    acted = np.empty(cap, np.bool_)  # a_TD3 and a_CACC at the node's state computed
    node_td3 = np.empty(cap, np.float64)
    node_cacc = np.empty(cap, np.float64)
    H = np.empty(K, np.float64)
    for j in range(K):
        H[j] = kalman_gain(p_n, measurement_noise(s.r_actions[j], p_n, s.r_times_p_n))  # Eq. (17)
    ucb = np.empty(K, np.float64)
    path = np.zeros(max_depth + 2, np.int64)  # the selected node at each depth (path[0] = root)
    rng = np.empty(1, np.uint64)
    rng[0] = seed if seed != np.uint64(0) else np.uint64(DEFAULT_SEED)
    length = p.platoon.length
    obs = np.zeros(5)
    parent[0], first[0], depth[0], visits[0], value[0], seen[0] = -1, -1, 0, 0.0, 0.0, 0
    stepped[0], rewards[0], terminal[0], acted[0] = True, 0.0, max_depth <= 0, False
    sx[0], sv[0], sa[0] = xe, ve, ae
    n_nodes = 1
    C = s.c0
    disc_pow = np.empty(max_depth + 2, np.float64)
    disc_pow[0] = 1.0
    for d in range(1, max_depth + 2):
        disc_pow[d] = disc_pow[d - 1] * s.gamma
    for it in range(s.iterations):
        node = 0
        level = 0
        while first[node] >= 0:  # selection (the decisions of mcts_search)
            f = first[node]
            if xorshift_uniform(rng) > s.p_random:
                best = -1
                if seen[node] < K:  # the first unvisited child
                    for c in range(f, f + K):
                        if visits[c] == 0.0:
                            best = c
                            break
                if best < 0:  # every child visited: the first maximum of Eq. (21)
                    n_p = visits[node]
                    in_table = n_p < LOG_COUNTS.shape[0]
                    ln_p = LOG_COUNTS[int(n_p)] if in_table else math.log(n_p)
                    cand, lb, rest = f, mean[f], -math.inf  # the first largest mean; the largest of the others
                    for c in range(f + 1, f + K):
                        m_c = mean[c]
                        higher = m_c > lb
                        rest = max(rest, lb if higher else m_c)
                        cand = c if higher else cand
                        lb = m_c if higher else lb
                    # cand's u is >= lb (its bonus is >= 0); another child's bonus C sqrt(ln_p / n) (n >= 1) is at
                    # most C sqrt(ln_p), so its u is at most rest + C sqrt(ln_p), all as computed in doubles
                    bonus = C * (SQRT_LOG_COUNTS[int(n_p)] if in_table else math.sqrt(ln_p))
                    if C >= 0.0 and rest + bonus < lb:
                        best = cand
                    else:  # Eq. (21) for every child, side by side (the same doubles), then the first maximum
                        for j in range(K):
                            ucb[j] = mean[f + j] + C * math.sqrt(np.divide(ln_p, visits[f + j]))  # Eq. (21)
                        best_u = -math.inf
                        for j in range(K):
                            if ucb[j] > best_u:
                                best, best_u = f + j, ucb[j]
                node = best
                C *= s.c_decay
            else:
                node = f + min(int(xorshift_uniform(rng) * K), K - 1)
            level += 1
            path[level] = node
        if not stepped[node]:  # the step of the child, deferred from its parent's expansion
            q = parent[node]
            d = depth[q]
            x0, v0, a0 = sx[q], sv[q], sa[q]
            if not acted[q]:
                o = ego_observation(x0, v0, pred, d, length)
                obs[0], obs[1], obs[2], obs[3], obs[4] = o
                if s.fast_tanh and q > 0:
                    actor_forward_fast_tanh(obs, net, work)  # the action lands in work[2, 0]
                else:
                    actor_forward(obs, net, work)  # the action lands in work[2, 0]
                node_td3[q] = work[2, 0]
                node_cacc[q] = cacc_acceleration(o[0], pred.vp[d], v0, a0, p.cacc)
                acted[q] = True
            x2, v2, a2, r = ego_step(x0, v0, a0, blend(node_td3[q], node_cacc[q], H[node - first[q]]), pred, d, p,
                                     s.jerk_only)  # Eq. (16)
            sx[node], sv[node], sa[node], rewards[node] = x2, v2, a2, r
            terminal[node] = bumper_gap(pred.xp[d + 1], x2, length) <= p.collision_gap or d + 1 >= max_depth
            stepped[node] = True
        if not terminal[node] and n_nodes + K <= cap:  # expansion: the children exist, not yet stepped
            first[node] = n_nodes
            for c in range(n_nodes, n_nodes + K):
                parent[c], first[c], depth[c], visits[c], value[c], seen[c] = node, -1, depth[node] + 1, 0.0, 0.0, 0
                stepped[c], acted[c] = False, False
            n_nodes += K
        r = rewards[node]
        if visits[node] == 0.0 and node > 0:
            seen[parent[node]] += 1
        for d in range(level, -1, -1):  # back-propagation along the selected path
            c = path[d]
            visits[c] += 1.0
            value[c] += disc_pow[d] * r  # gamma^(l_node - 1) r, root at l = 1
            mean[c] = value[c] / visits[c]
        if s.stop_decided and first[0] >= 0:  # can the remaining iterations still change the choice?
            f = first[0]
            lead, n_lead = f, visits[f]
            for c in range(f + 1, f + K):
                if visits[c] > n_lead:
                    lead, n_lead = c, visits[c]
            left = float(s.iterations - 1 - it)  # each iteration adds one visit to one root child
            decided = True
            for c in range(f, f + K):
                # c overtakes the leader at n_c + left > n_lead, or ties it and wins as the earlier index
                if c != lead and (visits[c] + left > n_lead or (visits[c] + left == n_lead and c < lead)):
                    decided = False
                    break
            if decided:
                break
    f = first[0]
    best, best_n = 0, -1.0
    for j in range(K):
        root_visits[j] = visits[f + j] if f >= 0 else 0.0
        if root_visits[j] > best_n:
            best, best_n = j, root_visits[j]
    return best
