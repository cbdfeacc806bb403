"""The replays of the realism check: the project's models in the place of the real followers of the OpenACC events.

:func:`replay_pair` puts one model behind each real follower's real predecessor and :func:`replay_platoon` four
model followers behind the real leader, both on the platoon model from the real first state;
:func:`amplification` measures how speed oscillations grow. The replays and the measure: docs/openacc.md, section
"The replays (`akhcfs_sumo.realism.replay`)".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.openacc import N_FOLLOWERS, Reference
from akhcfs_sumo.vehicles.platoon import PlatoonModel, PlatoonState, bumper_gap, scenario_is_av

HUMAN = "idm"
"""The name of the human driver model in the realism tables (SUMO's IDM, Table 1)."""


@dataclass(frozen=True)
class Replay:
    """A simulated platoon behind a replayed head: speeds and bumper gaps per step (vehicle 0 = the head).

    Attributes:
        v: speeds [m/s], shape (T, n).
        gap: bumper gaps of vehicles 1..n-1 to their predecessors [m], shape (T, n-1).
        collision_step: the step at which a gap reached ``sim.collision_gap`` (the replay stops there), or -1.

    """

    v: np.ndarray
    gap: np.ndarray
    collision_step: int


def integrate(v: np.ndarray, dt: float) -> np.ndarray:
    """Positions from speeds by the trapezoidal rule, starting at 0 [m]."""
    return np.concatenate([[0.0], np.cumsum(0.5 * dt * (v[1:] + v[:-1]))])


def simulate(head_x: np.ndarray, v0: Sequence[float], gap0: Sequence[float], a0: Sequence[float], scenario: str,
             controller: Controller | None, cfg: Config) -> Replay:
    """A platoon of ``len(scenario)`` followers behind a head that replays the positions ``head_x``.

    Args:
        head_x: the head's front-bumper positions at every step [m].
        v0: the initial speeds of the head and every follower [m/s].
        gap0: the initial bumper gaps of the followers [m].
        a0: the initial accelerations of the head and every follower (the AVs' lag state) [m/s^2].
        scenario: H/A per follower (H: SUMO's IDM, A: ``controller``).
        controller: drives every AV (None where there is none).
        cfg: the configuration (IDM, lag, step, vehicle length, collision gap).

    Over every step the head moves by the recorded ``head_x`` (its speed over the step ``(x_{k+1} - x_k) / dt``,
    as :class:`~akhcfs_sumo.sim.run.PlatoonRun` replays a head); AVs take their controller's command through the
    bound and lag, humans SUMO's IDM.
    """
    is_av = scenario_is_av(scenario)
    if "A" in scenario and controller is None:
        raise ValueError("an AV scenario needs a controller")
    dt, length = cfg.sim.dt, cfg.vehicle.length
    x = [float(head_x[0])]
    for g in gap0:
        x.append(x[-1] - length - float(g))
    state = PlatoonState(0, x, [float(v) for v in v0], [float(a) for a in a0], is_av, length, dt)
    head_v_next = (np.diff(head_x) / dt).tolist()
    if controller is not None:
        controller.reset(scenario, cfg, 0)
        controller.bind_event(head_v_next)
    model = PlatoonModel(cfg)
    av = [i for i, f in enumerate(is_av) if f]
    vs, gaps = [list(state.v)], [[state.gap(i) for i in range(1, len(x))]]
    commands: list[float | None] = [None] * len(x)
    collision = -1
    for k, hv in enumerate(head_v_next):
        for i in av:
            assert controller is not None
            commands[i] = controller.act(state, i)
        model.step(state, hv, commands)
        vs.append(list(state.v))
        gaps.append([bumper_gap(state.x[i - 1], state.x[i], length) for i in range(1, len(x))])
        if min(gaps[-1]) <= cfg.sim.collision_gap:
            collision = k + 1
            break
    return Replay(np.array(vs), np.array(gaps), collision)


@dataclass(frozen=True)
class PairRun:
    """One model in the place of one real follower over one event: the real and simulated series (same length)."""

    event_id: str
    position: int
    """the real follower's position in the platoon (2-5)"""
    model: str
    v_lead: np.ndarray
    v_real: np.ndarray
    gap_real: np.ndarray
    v_sim: np.ndarray
    gap_sim: np.ndarray
    gap_floor: np.ndarray
    """the spacing that the real follower's own speed integrates to (what a perfect speed model would give)"""
    collision: bool


def pair_series(event: Event, ref: Reference, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                                               np.ndarray]:
    """Follower column ``k``'s predecessor (positions, speeds) and its real speed, spacing, acceleration."""
    v, a, gap = ref.of(event.event_id)
    if k == 0:
        return np.asarray(event.x, dtype=np.float64), np.asarray(event.v, dtype=np.float64), v[:, 0], gap[:, 0], a[:, 0]
    v_lead = v[:, k - 1]
    return integrate(v_lead, event.dt), v_lead, v[:, k], gap[:, k], a[:, k]


def replay_pair(event: Event, ref: Reference, k: int, model: str, controller: Controller | None,
                cfg: Config) -> PairRun:
    """The model ``model`` (:data:`HUMAN` or an AV controller's name) in the place of follower column ``k``."""
    x_lead, v_lead, v_real, gap_real, a_real = pair_series(event, ref, k)
    scenario = "H" if model == HUMAN else "A"
    a_lead0 = float(event.a[0]) if k == 0 else float(ref.of(event.event_id)[1][0, k - 1])
    rep = simulate(x_lead, [v_lead[0], v_real[0]], [gap_real[0]], [a_lead0, a_real[0]], scenario, controller, cfg)
    n = rep.v.shape[0]
    x_f = x_lead[0] - cfg.vehicle.length - gap_real[0] + integrate(v_real, event.dt)
    floor = x_lead - cfg.vehicle.length - x_f
    return PairRun(event.event_id, k + 2, model, v_lead[:n], v_real[:n], gap_real[:n], rep.v[:, 1], rep.gap[:, 0],
                   floor[:n], rep.collision_step >= 0)


@dataclass(frozen=True)
class PlatoonRunResult:
    """A whole simulated platoon over one event next to the real one: speeds of the leader and positions 2-5."""

    event_id: str
    model: str
    v_real: np.ndarray
    """shape (T, 5): the real leader and followers"""
    v_sim: np.ndarray
    """shape (T, 5): the replayed leader and the simulated followers"""
    collision: bool


def replay_platoon(event: Event, ref: Reference, model: str, controller: Controller | None,
                   cfg: Config) -> PlatoonRunResult:
    """Four followers of one model (all humans, or all AVs of ``controller``) behind the event's leader."""
    v, a, gap = ref.of(event.event_id)
    scenario = ("H" if model == HUMAN else "A") * N_FOLLOWERS
    rep = simulate(np.asarray(event.x, dtype=np.float64), [float(event.v[0]), *v[0]], list(gap[0]),
                   [float(event.a[0]), *a[0]], scenario, controller, cfg)
    n = rep.v.shape[0]
    real = np.column_stack([event.v, v])[:n]
    return PlatoonRunResult(event.event_id, model, real, rep.v, rep.collision_step >= 0)


def _dev2(v: np.ndarray) -> float:
    """Sum of the squared deviations of ``v`` from its mean."""
    return float(np.sum((v - np.mean(v)) ** 2))


def pair_sums(run: PairRun) -> dict[str, float]:
    """What the pooled statistics of a group of pair runs add up (:func:`pooled`)."""
    return {"n": float(len(run.v_sim)), "collisions": float(run.collision),
            "se_gap": float(np.sum((run.gap_sim - run.gap_real) ** 2)),
            "se_v": float(np.sum((run.v_sim - run.v_real) ** 2)),
            "sum_dgap": float(np.sum(run.gap_sim - run.gap_real)),
            "se_floor": float(np.sum((run.gap_floor - run.gap_real) ** 2)),
            "gap_real": float(np.sum(run.gap_real)),
            "thw_real": float(np.sum(run.gap_real / np.maximum(run.v_real, 1.0))),
            "dev2_lead": _dev2(run.v_lead), "dev2_real": _dev2(run.v_real), "dev2_sim": _dev2(run.v_sim)}


def platoon_sums(run: PlatoonRunResult) -> dict[str, float]:
    """Per position (1 = the leader, 2-5 the followers) the squared speed deviations, real and simulated."""
    out = {"n": float(run.v_sim.shape[0]), "collisions": float(run.collision)}
    for p in range(run.v_sim.shape[1]):
        out[f"dev2_real_{p + 1}"] = _dev2(run.v_real[:, p])
        out[f"dev2_sim_{p + 1}"] = _dev2(run.v_sim[:, p])
    return out


def pooled(sums: Sequence[dict[str, float]]) -> dict[str, float]:
    """The pooled statistics of a group from its runs' sums (``nan`` where a group has no sample).

    ``spacing_rmse``, ``speed_rmse``, ``spacing_bias`` (simulated minus real), ``floor_rmse`` (the real follower's
    own speed integrated), ``gap_real`` (mean real spacing), ``thw_real`` (mean real spacing / speed),
    ``amp_real`` / ``amp_sim`` (:func:`amplification`, pooled), ``runs`` and ``collisions``. A run that ended in a
    collision counts in ``collisions`` only: every other statistic pools the runs without one.
    """
    tot: dict[str, float] = {}
    for s in sums:
        if s["collisions"]:
            continue
        for k, v in s.items():
            tot[k] = tot.get(k, 0.0) + v

    def ratio(a: str, b: str, root: bool = False) -> float:
        den = tot.get(b, 0.0)
        if not den:
            return float("nan")
        return float(np.sqrt(tot.get(a, 0.0) / den)) if root else tot.get(a, 0.0) / den

    out = {"runs": float(len(sums)), "collisions": float(sum(s["collisions"] for s in sums))}
    if any("se_gap" in s for s in sums):
        out.update({"spacing_rmse": ratio("se_gap", "n", True), "speed_rmse": ratio("se_v", "n", True),
                    "spacing_bias": ratio("sum_dgap", "n"), "floor_rmse": ratio("se_floor", "n", True),
                    "gap_real": ratio("gap_real", "n"), "thw_real": ratio("thw_real", "n"),
                    "amp_real": ratio("dev2_real", "dev2_lead", True), "amp_sim": ratio("dev2_sim", "dev2_lead", True)})
    for p in range(2, 2 + N_FOLLOWERS):
        if any(f"dev2_real_{p}" in s for s in sums):
            out[f"amp_real_{p}"] = ratio(f"dev2_real_{p}", "dev2_real_1", True)
            out[f"amp_sim_{p}"] = ratio(f"dev2_sim_{p}", "dev2_sim_1", True)
    return out


def rmse(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> float:
    """Root mean square of ``a - b`` pooled over every sample of every pair of arrays."""
    num = sum(float(np.sum((x - y) ** 2)) for x, y in zip(a, b, strict=True))
    n = sum(len(x) for x in a)
    return float(np.sqrt(num / n)) if n else float("nan")


def bias(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> float:
    """Mean of ``a - b`` pooled over every sample."""
    n = sum(len(x) for x in a)
    return sum(float(np.sum(x - y)) for x, y in zip(a, b, strict=True)) / n if n else float("nan")


def amplification(follower: Sequence[np.ndarray], leader: Sequence[np.ndarray]) -> float:
    """Pooled ratio of the L2 norms of the speed deviations from each series' mean, follower over leader."""
    num = sum(float(np.sum((f - np.mean(f)) ** 2)) for f in follower)
    den = sum(float(np.sum((lead - np.mean(lead)) ** 2)) for lead in leader)
    return float(np.sqrt(num / den)) if den > 0 else float("nan")
