"""Compiled (numba) kernels of AK-HCFS's lookahead: the platoon physics, the actor, the reward, Pseudo-codes 2-4.

Why numba: one AK-HCFS decision runs up to 2 M rollout steps and a 1000-iteration MCTS whose every expansion
evaluates the actor (5-32-16-1 tanh) and steps the ego; in Python that is tens of milliseconds, in numba
about a millisecond. Everything here works on preallocated float64 arrays, with no Python object on the hot
path, and mirrors the Python reference implementations exactly in formula (``vehicles/idm.py``,
``vehicles/lag.py``, ``controllers/cacc.py``, ``mdp.py``); ``tests/test_akhcfs.py`` checks the two agree.

The key structural fact used for speed: vehicles in front of the ego do not depend on the ego's commands, so
their trajectory over the horizon (``front_rollout``) is computed once per decision and shared by the TD3 and
CACC rollouts and by every MCTS node; each node then only advances the ego.

Parameter vector ``P`` (float64) layout, built by :func:`pack_params`:
    0 dt, 1 L, 2 idm accel, 3 idm decel, 4 idm emergency decel, 5 idm min gap, 6 idm tau, 7 idm v0,
    8 idm delta, 9 lag tau, 10 a_bound, 11 lag exact (0/1), 12 cacc kp, 13 cacc kd, 14 cacc t_hw,
    15 cacc standstill gap, 16 reward v_max, 17 x_max, 18 t_desire, 19 ttc threshold, 20 ttc floor,
    21 comfort literal (0/1), 22 collision gap
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from akhcfs_sumo.config import Config

N_PARAMS = 23


def pack_params(cfg: Config) -> np.ndarray:
    """The configuration as the float64 parameter vector the kernels read (layout in the module docstring)."""
    i, av, c, r = cfg.idm, cfg.av, cfg.cacc, cfg.reward
    return np.array([
        cfg.sim.dt, cfg.vehicle.length, i.accel, i.decel, i.emergency_decel, i.min_gap, i.tau, i.v_desired,
        i.delta, av.lag_tau, av.a_bound, 1.0 if av.lag_discretisation == "exact" else 0.0, c.kp, c.kd, c.t_hw,
        c.standstill_gap, r.v_max, r.x_max, r.t_desire, r.ttc_threshold, r.ttc_floor,
        1.0 if r.comfort_scale == "literal" else 0.0, cfg.sim.collision_gap,
    ], dtype=np.float64)


@njit(cache=True)
def _idm_speed(v: float, v_lead: float, gap: float, P: np.ndarray, respect_min_gap: bool) -> float:
    two_sqrt_ab = 2.0 * math.sqrt(P[2] * P[3])
    s0 = P[5] if respect_min_gap else 0.0
    d_star = s0 + max(0.0, v * P[6] + v * (v - v_lead) / two_sqrt_ab)  # Eq. (24)
    a = P[2] * (1.0 - (v / P[7]) ** P[8] - (d_star / max(gap, 1e-6)) ** 2)  # Eq. (23)
    return max(0.0, v + a * P[0])


@njit(cache=True)
def idm_next_speed_nb(v: float, v_lead: float, gap: float, P: np.ndarray) -> float:
    """SUMO's IDM next speed (as :func:`akhcfs_sumo.vehicles.idm.idm_next_speed`)."""
    dt = P[0]
    v_follow = _idm_speed(v, v_lead, gap, P, True)
    v_free = _idm_speed(v, P[7], 1e6, P, False)
    v_pos = min(v_follow, v_free)
    v_min = min(max(v - dt * max(P[3], min(P[4], 1.5)), 0.0), max(v_pos, v - dt * P[4]))
    v_max = min(P[7], v + dt * P[2], v_pos)
    return max(v_min, v_max)


@njit(cache=True)
def lag_step_nb(v: float, a: float, a_cmd: float, P: np.ndarray) -> tuple[float, float]:
    """Eq. (22) with the bound of Eq. (7) (as :func:`akhcfs_sumo.vehicles.lag.lag_step`)."""
    dt, ab = P[0], P[10]
    if a_cmd != a_cmd or a_cmd < -ab:  # NaN brakes
        u = -ab
    elif a_cmd > ab:
        u = ab
    else:
        u = a_cmd
    if P[11] == 0.0:
        a_next = a + (dt / P[9]) * (u - a)
    else:
        a_next = u + (a - u) * math.exp(-dt / P[9])
    v_next = v + dt * a_next
    if v_next < 0.0:
        v_next = 0.0
        a_next = (v_next - v) / dt
    return v_next, a_next


@njit(cache=True)
def cacc_nb(gap: float, v_front: float, v_ego: float, a_ego: float, P: np.ndarray) -> float:
    """Eqs. (3)-(5), analytic de/dt (as :func:`akhcfs_sumo.controllers.cacc.cacc_acceleration`)."""
    e = gap - P[15] - P[14] * v_ego  # Eq. (5)
    e_dot = v_front - v_ego - P[14] * a_ego
    v_ref = v_ego + P[12] * e + P[13] * e_dot  # Eq. (4)
    acc = (v_ref - v_ego) / P[0]  # Eq. (3)
    return -P[10] if acc < -P[10] else (P[10] if acc > P[10] else acc)  # an action of Eq. (7) (R24)


@njit(cache=True)
def reward_nb(x_error: float, v_error: float, v_ego: float, v_error_0: float, jerk: float, P: np.ndarray,
              jerk_only: bool) -> float:
    """Eq. (15) (or only its comfort term, Eq. 9 on the jerk of Eq. 10) as :func:`akhcfs_sumo.mdp.reward_scalar`."""
    dt, ab = P[0], P[10]
    if P[21] == 0.0:
        f_cft = -abs(jerk) * dt / (2.0 * ab)  # Eq. (9), normalised (R10)
    else:
        f_cft = -abs(jerk) / (2.0 * ab * dt)
    if jerk_only:
        return f_cft
    f_stab = -abs(v_error_0) / P[16]  # Eq. (8)
    if x_error <= 0.0:
        t = 0.0
    elif v_error >= 0.0:
        t = math.inf
    else:
        t = -x_error / v_error  # Eq. (12)
    f_safe = math.log(max(t, P[20]) / P[19]) if 0.0 <= t <= P[19] else 0.0  # Eq. (11)
    f_eff = -abs(v_ego * P[18] - x_error) / P[17]  # Eqs. (13)-(14)
    return f_stab + f_cft + f_safe + f_eff  # Eq. (15)


@njit(cache=True)
def actor_nb(o0: float, o1: float, o2: float, o3: float, o4: float, W1: np.ndarray, b1: np.ndarray,
             W2: np.ndarray, b2: np.ndarray, W3: np.ndarray, b3: np.ndarray, scale: np.ndarray,
             relu: bool, a_center: float, a_half: float, h1: np.ndarray, h2: np.ndarray) -> float:
    """The TD3 actor (two hidden layers, tanh output) on the raw Eq. (6) state; ``h1``/``h2`` are scratch."""
    x0, x1, x2, x3, x4 = o0 / scale[0], o1 / scale[1], o2 / scale[2], o3 / scale[3], o4 / scale[4]
    n1 = b1.shape[0]
    for j in range(n1):
        z = b1[j] + x0 * W1[0, j] + x1 * W1[1, j] + x2 * W1[2, j] + x3 * W1[3, j] + x4 * W1[4, j]
        h1[j] = max(z, 0.0) if relu else math.tanh(z)
    n2 = b2.shape[0]
    for j in range(n2):
        z = b2[j]
        for m in range(n1):
            z += h1[m] * W2[m, j]
        h2[j] = max(z, 0.0) if relu else math.tanh(z)
    z = b3[0]
    for m in range(n2):
        z += h2[m] * W3[m, 0]
    return a_center + a_half * math.tanh(z)


@njit(cache=True)
def front_rollout(x: np.ndarray, v: np.ndarray, a: np.ndarray, kind: np.ndarray, ego: int, head_v: np.ndarray,
                  P: np.ndarray, out_xp: np.ndarray, out_vp: np.ndarray, out_vh: np.ndarray,
                  out_xh: np.ndarray) -> None:
    """Predict vehicles 0..ego-1 for ``len(head_v)`` steps (head by ``head_v``, humans IDM, AVs CACC + lag).

    Writes the predecessor's position/speed and the head's speed/position at steps 0..M into the ``out_*``
    arrays (index 0 = now). ``kind``: 0 head, 1 human, 2 AV.
    """
    M = head_v.shape[0]
    n = ego
    xs = x[:n].copy()
    vs = v[:n].copy()
    as_ = a[:n].copy()
    vn = np.empty(n)
    an = np.empty(n)
    dt, L = P[0], P[1]
    out_xp[0], out_vp[0], out_vh[0], out_xh[0] = xs[n - 1], vs[n - 1], vs[0], xs[0]
    for t in range(M):
        vn[0] = head_v[t]
        an[0] = (head_v[t] - vs[0]) / dt
        for i in range(1, n):
            gap = xs[i - 1] - L - xs[i]
            if kind[i] == 1:
                vn[i] = idm_next_speed_nb(vs[i], vs[i - 1], gap, P)
                an[i] = (vn[i] - vs[i]) / dt
            else:
                u = cacc_nb(gap, vs[i - 1], vs[i], as_[i], P)
                vn[i], an[i] = lag_step_nb(vs[i], as_[i], u, P)
        for i in range(n):
            xs[i] = xs[i] + dt * vn[i]
            vs[i] = vn[i]
            as_[i] = an[i]
        out_xp[t + 1], out_vp[t + 1], out_vh[t + 1], out_xh[t + 1] = xs[n - 1], vs[n - 1], vs[0], xs[0]


@njit(cache=True)
def ego_rollout_sums(xe: float, ve: float, ae: float, xp: np.ndarray, vp: np.ndarray, vh: np.ndarray,
                     xh: np.ndarray, use_td3: bool, W1: np.ndarray, b1: np.ndarray, W2: np.ndarray,
                     b2: np.ndarray, W3: np.ndarray, b3: np.ndarray, scale: np.ndarray, relu: bool,
                     a_center: float, a_half: float, P: np.ndarray, gamma: float, out: np.ndarray,
                     h1: np.ndarray, h2: np.ndarray) -> None:
    """Pseudo-code 2, one branch: the ego follows TD3 only (or CACC only) for M steps.

    ``out[t-1]`` = ``sum_{j=1..t} gamma^(j-1) r_j`` (Eq. 17's sums) of the full reward (Eq. 15).
    """
    L, dt = P[1], P[0]
    M = out.shape[0]
    acc, disc = 0.0, 1.0
    for t in range(M):
        gap = xp[t] - L - xe
        if use_td3:
            u = actor_nb(gap, vp[t] - ve, ve, xh[t] - L - xe, vh[t] - ve, W1, b1, W2, b2, W3, b3, scale, relu,
                         a_center, a_half, h1, h2)
        else:
            u = cacc_nb(gap, vp[t], ve, ae, P)
        v2, a2 = lag_step_nb(ve, ae, u, P)
        jerk = (a2 - ae) / dt
        xe = xe + dt * v2
        ve, ae = v2, a2
        r = reward_nb(xp[t + 1] - L - xe, vp[t + 1] - ve, ve, vh[t + 1] - ve, jerk, P, False)
        acc += disc * r
        disc *= gamma
        out[t] = acc


@njit(cache=True)
def kalman_pn(N: int, q: float, r_meas: float, a1: float, literal_loop: bool) -> float:
    """Pseudo-code 3 / Eqs. (18)-(20): P_N after the Kalman iteration (paper_readings R20)."""
    A = a1
    P_ = A + q  # Eq. (18), kal_n = 1
    n_updates = N - 1 if not literal_loop else max(N - 2, 0)
    for _ in range(n_updates):
        K = P_ / (P_ + r_meas)  # Eq. (19)
        A = (1.0 - K) * P_  # Eq. (20)
        P_ = A + q  # Eq. (18)
    return P_


@njit(cache=True)
def _rand(state: np.ndarray) -> float:
    """xorshift64* uniform in [0, 1) on a one-element uint64 state (seeded per decision: bit-identical reruns)."""
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    return float((x * np.uint64(2685821657736338717)) >> np.uint64(11)) / 9007199254740992.0


@njit(cache=True)
def mcts_search(xe: float, ve: float, ae: float, xp: np.ndarray, vp: np.ndarray, vh: np.ndarray, xh: np.ndarray,
                max_depth: int, p_n: float, r_actions: np.ndarray, iterations: int, c0: float, c_decay: float,
                p_random: float, gamma: float, jerk_only: bool, seed: np.uint64, W1: np.ndarray, b1: np.ndarray,
                W2: np.ndarray, b2: np.ndarray, W3: np.ndarray, b3: np.ndarray, scale: np.ndarray, relu: bool,
                a_center: float, a_half: float, P: np.ndarray, h1: np.ndarray, h2: np.ndarray,
                root_visits: np.ndarray) -> int:
    """Pseudo-code 4: MCTS over the measurement noise R; returns the index of the most-visited root child.

    A node at depth d holds the ego's state after d predicted steps; its children apply each R of
    ``r_actions`` for step d+1: ``H = P_N / (P_N + R)`` (Eq. 17), ``a = a_TD3 + H (a_CACC - a_TD3)``
    (Eq. 16) at the node's state, then the lag and the reward (Eq. 15, or the jerk term). A node is terminal at
    a collision or at ``max_depth``. Selection: UCB1 (Eq. 21) with probability 1 - p_random (C decays by
    c_decay per greedy selection), else a uniformly random child; expansion generates all children; the
    reward of the selected node is back-propagated, each node adding ``gamma^(l_node - 1) r`` (root l = 1).
    """
    K = r_actions.shape[0]
    cap = 1 + (iterations + 1) * K
    parent = np.empty(cap, np.int64)
    depth = np.empty(cap, np.int64)
    first = np.full(cap, -1, np.int64)
    visits = np.zeros(cap, np.float64)
    value = np.zeros(cap, np.float64)
    reward = np.zeros(cap, np.float64)
    terminal = np.zeros(cap, np.bool_)
    sx = np.empty(cap, np.float64)
    sv = np.empty(cap, np.float64)
    sa = np.empty(cap, np.float64)
    H = np.empty(K, np.float64)
    for j in range(K):
        H[j] = p_n / (p_n + r_actions[j])  # Eq. (17)
    rng = np.empty(1, np.uint64)
    rng[0] = seed if seed != np.uint64(0) else np.uint64(88172645463325252)
    L, dt = P[1], P[0]
    parent[0], depth[0], sx[0], sv[0], sa[0] = -1, 0, xe, ve, ae
    terminal[0] = max_depth <= 0
    n_nodes = 1
    C = c0
    disc_pow = np.empty(max_depth + 2, np.float64)
    disc_pow[0] = 1.0
    for d in range(1, max_depth + 2):
        disc_pow[d] = disc_pow[d - 1] * gamma
    for _ in range(iterations):
        node = 0
        while first[node] >= 0:  # selection
            f = first[node]
            if _rand(rng) > p_random:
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
                C *= c_decay
            else:
                node = f + min(int(_rand(rng) * K), K - 1)
        if not terminal[node] and n_nodes + K <= cap:  # expansion: generate all children
            d = depth[node]
            x0, v0, a0 = sx[node], sv[node], sa[node]
            gap = xp[d] - L - x0
            a_td3 = actor_nb(gap, vp[d] - v0, v0, xh[d] - L - x0, vh[d] - v0, W1, b1, W2, b2, W3, b3, scale, relu,
                             a_center, a_half, h1, h2)
            a_cacc = cacc_nb(gap, vp[d], v0, a0, P)
            first[node] = n_nodes
            for j in range(K):
                c = n_nodes + j
                u = a_td3 + H[j] * (a_cacc - a_td3)  # Eq. (16)
                v2, a2 = lag_step_nb(v0, a0, u, P)
                x2 = x0 + dt * v2
                g2 = xp[d + 1] - L - x2
                parent[c], depth[c], sx[c], sv[c], sa[c] = node, d + 1, x2, v2, a2
                reward[c] = reward_nb(g2, vp[d + 1] - v2, v2, vh[d + 1] - v2, (a2 - a0) / dt, P, jerk_only)
                terminal[c] = g2 <= P[22] or d + 1 >= max_depth
            n_nodes += K
        r = reward[node]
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
