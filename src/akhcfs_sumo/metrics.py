"""Per-run, per-follower metrics (the paper's Section 4.3 quantities) computed from a run's trace.

For each follower: collision and its step, smallest gap, mean TTC (Eq. 12) within 0-2.7 s, mean |jerk| (Eq. 10),
mean speed, time-headway error, episode reward (Eq. 15) and the start-up transient's jerk and TTC shares (R33). The
definition of each: docs/paper_to_code.md, section "The per-follower metrics (`akhcfs_sumo.metrics`)".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from akhcfs_sumo.config import Config
from akhcfs_sumo.mdp import jerk, reward_array, reward_params, ttc_array
from akhcfs_sumo.sim.run import RunResult

METRIC_COLUMNS = ["follower", "kind", "collision", "collision_step", "min_gap", "mean_ttc", "n_ttc_steps",
                  "mean_abs_jerk", "max_abs_jerk", "mean_speed", "mean_abs_thw_error", "episode_reward",
                  "sum_abs_jerk", "sum_abs_jerk_start", "n_ttc_steps_start"]
"""Per-follower metric columns, in table order."""

START_WINDOW = 5.0
"""The first seconds of a run counted as its start-up transient [s] (R33): steps k with k * dt < 5 s, and the
transitions that leave them. Stated before any share was computed: the first collisions seen at the paper's start
came 2.5-4.6 s in."""


def start_steps(dt: float) -> int:
    """How many steps (and transitions) of a run fall in its first :data:`START_WINDOW` seconds."""
    return round(START_WINDOW / dt)


def follower_metrics(result: RunResult, cfg: Config) -> list[dict[str, Any]]:
    """One row per following vehicle of ``result`` (see the module docstring for the definitions)."""
    tr = result.trace
    n = tr.x.shape[1]
    gaps = tr.gaps  # (T, n-1)
    dv = tr.v[:, :-1] - tr.v[:, 1:]  # v_front - v_ego
    dv0 = tr.v[:, :1] - tr.v[:, 1:]  # v_head - v_ego
    jerk_ = jerk(tr.a[1:], tr.a[:-1], tr.dt)  # (T-1, n): Eq. (10), a[0] = 0 is a_perform_{-1}
    terms = reward_array(gaps[1:], dv[1:], tr.v[1:, 1:], dv0[1:], jerk_[:, 1:], reward_params(cfg))
    t = ttc_array(gaps, dv)
    n_w = start_steps(tr.dt)
    rows = []
    for j in range(n - 1):
        i = j + 1
        tj = t[:, j]
        in_range = (tj >= 0.0) & (tj <= cfg.reward.ttc_threshold)
        v = tr.v[:, i]
        moving = v > 1.0
        thw = gaps[moving, j] / v[moving]
        hit = result.collision and result.collision_follower == i
        rows.append({
            "follower": i,
            "kind": "A" if tr.is_av[i] else "H",
            "collision": bool(hit),
            "collision_step": int(result.collision_step) if hit else -1,
            "min_gap": float(gaps[:, j].min()),
            "mean_ttc": float(tj[in_range].mean()) if in_range.any() else float("nan"),
            "n_ttc_steps": int(in_range.sum()),
            "mean_abs_jerk": float(np.abs(jerk_[:, i]).mean()) if len(jerk_) else 0.0,
            "max_abs_jerk": float(np.abs(jerk_[:, i]).max()) if len(jerk_) else 0.0,
            "mean_speed": float(v.mean()),
            "mean_abs_thw_error": float(np.abs(thw - cfg.cacc.t_hw).mean()) if thw.size else float("nan"),
            "episode_reward": float(terms["reward"][:, j].sum()),
            "sum_abs_jerk": float(np.abs(jerk_[:, i]).sum()),
            "sum_abs_jerk_start": float(np.abs(jerk_[:n_w, i]).sum()),
            "n_ttc_steps_start": int(in_range[:n_w].sum()),
        })
    return rows
