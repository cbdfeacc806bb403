"""The hybrids' lookahead from a cloned platoon state (HCFS Pseudo-code 1 line 4; AK-HCFS Pseudo-code 2).

Vehicles in front of the ego do not depend on the ego's commands, so their trajectory over the horizon is
predicted once per decision (:func:`front_rollout`: the head by the configured head prediction, humans by
SUMO's IDM, AVs by CACC with the lag, all through :func:`~akhcfs_sumo.vehicles.platoon.platoon_step`) and
shared by every candidate the ego is evaluated under: HCFS's two one-step candidates
(:func:`one_step_rewards`), AK-HCFS's TD3-only and CACC-only branches (:func:`ego_rollout_sums`) and every MCTS
node. :func:`ego_step` is the ego's step and reward, used by all of them. These are formulas
(:mod:`akhcfs_sumo.jit`); the controllers call their compiled twins.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.cacc import CACCParams, cacc_acceleration, cacc_params
from akhcfs_sumo.jit import formula
from akhcfs_sumo.mdp import RewardParams, comfort_term, jerk, reward, reward_params, state_vector
from akhcfs_sumo.policy import ActorNet, actor_forward
from akhcfs_sumo.vehicles.lag import lag_step
from akhcfs_sumo.vehicles.platoon import PlatoonParams, bumper_gap, platoon_params, platoon_step


class LookaheadParams(NamedTuple):
    """Everything a lookahead rollout reads: platoon physics, the predicted AVs' CACC, the reward."""

    platoon: PlatoonParams
    """IDM, lag and vehicle length"""
    cacc: CACCParams
    """CACC of the AVs in front of the ego"""
    reward: RewardParams
    """Eqs. (8)-(15)"""
    collision_gap: float
    """a predicted bumper gap at or below this is a contact [m]"""


def lookahead_params(cfg: Config) -> LookaheadParams:
    """The lookahead record of a configuration."""
    return LookaheadParams(platoon_params(cfg), cacc_params(cfg), reward_params(cfg), cfg.sim.collision_gap)


class Prediction(NamedTuple):
    """The front rollout's output, index t = 0 (now) .. M: predecessor position/speed, head speed/position."""

    xp: np.ndarray
    vp: np.ndarray
    vh: np.ndarray
    xh: np.ndarray


def new_prediction(horizon: int) -> Prediction:
    """Preallocated :class:`Prediction` arrays for a horizon of ``horizon`` steps."""
    return Prediction(np.zeros(horizon + 1), np.zeros(horizon + 1), np.zeros(horizon + 1), np.zeros(horizon + 1))


@formula
def front_rollout(x: Any, v: Any, a: Any, is_av: Any, ego: int, head_v: Any, p: LookaheadParams,
                  out: Prediction) -> None:
    """Predict vehicles 0..ego-1 for ``len(head_v)`` steps: the head by ``head_v``, humans IDM, AVs CACC + lag.

    Writes the predecessor's position/speed and the head's speed/position at steps 0..M into ``out``.
    """
    n = ego
    xs, vs, as_ = x[:n].copy(), v[:n].copy(), a[:n].copy()
    cmds = np.zeros(n)
    v_next = np.zeros(n)
    length = p.platoon.length
    out.xp[0], out.vp[0], out.vh[0], out.xh[0] = xs[n - 1], vs[n - 1], vs[0], xs[0]
    for t in range(head_v.shape[0]):
        for i in range(1, n):
            if is_av[i]:
                cmds[i] = cacc_acceleration(bumper_gap(xs[i - 1], xs[i], length), vs[i - 1], vs[i], as_[i], p.cacc)
        platoon_step(xs, vs, as_, is_av, head_v[t], cmds, v_next, p.platoon)
        out.xp[t + 1], out.vp[t + 1], out.vh[t + 1], out.xh[t + 1] = xs[n - 1], vs[n - 1], vs[0], xs[0]


@formula
def ego_observation(xe: float, ve: float, pred: Prediction, t: int,
                    length: float) -> tuple[float, float, float, float, float]:
    """Eq. (6) of the ego at predicted step t, from its own state and the prediction of the vehicles in front."""
    return state_vector(pred.xp[t], pred.vp[t], pred.xh[t], pred.vh[t], xe, ve, length)


@formula
def ego_step(xe: float, ve: float, ae: float, u: float, pred: Prediction, t: int, p: LookaheadParams,
             jerk_only: bool) -> tuple[float, float, float, float]:
    """The ego commands ``u`` at predicted step t: its state at t+1 and the reward of the transition.

    Returns (x, v, a, r) with r the full Eq. (15), or with ``jerk_only`` only the comfort term (Eq. 9 on the jerk
    of Eq. 10; paper_readings R23).
    """
    v2, a2 = lag_step(ve, ae, u, p.platoon.lag)
    x2 = xe + p.platoon.idm.dt * v2
    j = jerk(a2, ae, p.platoon.idm.dt)  # Eq. (10)
    if jerk_only:
        return x2, v2, a2, comfort_term(j, p.reward)
    x_err, v_err, v_ego, _, v_err0 = ego_observation(x2, v2, pred, t + 1, p.platoon.length)
    return x2, v2, a2, reward(x_err, v_err, v_ego, v_err0, j, p.reward)


@formula
def one_step_rewards(x: Any, v: Any, a: Any, is_av: Any, ego: int, head_v: Any, candidates: Any,
                     p: LookaheadParams, pred: Prediction, out: Any) -> None:
    """HCFS (Pseudo-code 1 line 4): the reward of the ego's next step under each candidate command."""
    front_rollout(x, v, a, is_av, ego, head_v, p, pred)
    for j in range(candidates.shape[0]):
        out[j] = ego_step(x[ego], v[ego], a[ego], candidates[j], pred, 0, p, False)[3]


@formula
def ego_rollout_sums(xe: float, ve: float, ae: float, pred: Prediction, use_td3: bool, net: ActorNet,
                     work: Any, p: LookaheadParams, gamma: float, out: Any) -> None:
    """Pseudo-code 2, one branch: the ego follows TD3 only (or CACC only) for M = ``len(out)`` steps.

    ``out[t-1]`` = ``sum_{j=1..t} gamma^(j-1) r_j`` (Eq. 17's sums) of the full reward (Eq. 15). A predicted
    contact does not stop the rollout (each step in contact carries the contact reward of Eq. 11).
    """
    length = p.platoon.length
    acc, disc = 0.0, 1.0
    obs = np.zeros(5)
    for t in range(out.shape[0]):
        if use_td3:
            o = ego_observation(xe, ve, pred, t, length)
            obs[0], obs[1], obs[2], obs[3], obs[4] = o
            actor_forward(obs, net, work)  # the actor's action lands in work[2, 0]
            u = work[2, 0]
        else:
            u = cacc_acceleration(bumper_gap(pred.xp[t], xe, length), pred.vp[t], ve, ae, p.cacc)
        xe, ve, ae, r = ego_step(xe, ve, ae, u, pred, t, p, False)
        acc += disc * r
        disc *= gamma
        out[t] = acc
