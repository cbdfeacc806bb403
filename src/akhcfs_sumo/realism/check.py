"""The realism check: every real follower of a catalogue replaced by each model, and the tables grouped by follower.

:func:`run_check` replays every event of a catalogue with recorded followers (``data/openacc``) twice
(:mod:`akhcfs_sumo.realism.replay`): per pair (each model in the place of each real follower, behind its real
predecessor) and per platoon (four followers of one model behind the real leader). The models: SUMO's IDM with
Table 1's parameters (the project's human drivers), each controller asked for (default CACC) with its default
configuration, and, with CACC, ``cacc_thw``: CACC at the real follower's own time gap (its median
``(spacing - s_0) / speed`` over the pair's run above 5 m/s), which separates the CACC's dynamics from its short
0.6 s headway. :func:`group_table` pools the runs by driver, ACC distance setting and make.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.registry import make_controller
from akhcfs_sumo.data.events import Catalogue
from akhcfs_sumo.data.openacc import N_FOLLOWERS, Reference
from akhcfs_sumo.errors import UserError, one_line
from akhcfs_sumo.realism.replay import HUMAN, pair_sums, platoon_sums, pooled, replay_pair, replay_platoon
from akhcfs_sumo.vehicles.platoon import PlatoonState

MATCHED = "cacc_thw"
"""CACC with the time gap ``t_hw`` of the real follower it replaces (per pair)."""

MIN_THW_SPEED = 5.0
"""Speeds above which the real time gaps are measured for :data:`MATCHED` [m/s]."""

GROUPS: tuple[tuple[str, str, str], ...] = (("people", "human", "none"), ("ACC min", "acc", "min"),
                                            ("ACC max", "acc", "max"))
"""Table groups: label, driver, ACC distance setting (``none`` for people)."""


@dataclass
class CheckResult:
    """What :func:`run_check` measured: one row per pair run and per platoon run, with the sums to pool."""

    pairs: pd.DataFrame
    platoons: pd.DataFrame
    models: list[str]
    platoon_models: list[str]
    thw: dict[tuple[str, int], float]
    """the time gap of :data:`MATCHED` per (run, position)"""


def matched_thw(cat: Sequence[Any], ref: Reference, standstill_gap: float) -> dict[tuple[str, int], float]:
    """Per (run, position) the real follower's median ``(spacing - standstill_gap) / speed`` above 5 m/s [s]."""
    samples: dict[tuple[str, int], list[np.ndarray]] = {}
    for e in cat:
        v, _, gap = ref.of(e.event_id)
        for k in range(N_FOLLOWERS):
            fast = v[:, k] > MIN_THW_SPEED
            samples.setdefault((str(e.meta["run"]), k + 2), []).append((gap[fast, k] - standstill_gap) / v[fast, k])
    return {key: round(float(np.median(np.concatenate(parts))), 3) for key, parts in samples.items()
            if sum(len(p) for p in parts)}


def model_setup(model: str, cfgs: Mapping[str, Config], t_hw: float | None = None) -> tuple[Config,
                                                                                            Controller | None]:
    """The configuration and a fresh controller of one model (None for the humans); ``t_hw`` for :data:`MATCHED`."""
    if model == HUMAN:
        return cfgs[HUMAN], None
    if model == MATCHED:
        base = cfgs["cacc"]
        cfg = dataclasses.replace(base, cacc=dataclasses.replace(base.cacc, t_hw=float(t_hw or base.cacc.t_hw)))
        return cfg, make_controller("cacc", cfg)
    return cfgs[model], make_controller(model, cfgs[model])


class PerFollower(Controller):
    """One controller per AV of a platoon (``controllers[ego]``): CACC at each real follower's own time gap."""

    name = MATCHED

    def __init__(self, controllers: Mapping[int, Controller]) -> None:
        self.controllers = dict(controllers)

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:
        """Reset every controller (each keeps its own configuration)."""
        for ctl in self.controllers.values():
            ctl.reset(scenario, getattr(ctl, "cfg", cfg), seed)

    def bind_event(self, head_v_next: list[float]) -> None:
        """Hand the event to every controller."""
        for ctl in self.controllers.values():
            ctl.bind_event(head_v_next)

    def act(self, state: PlatoonState, ego: int) -> float:
        """The command of ``ego``'s own controller."""
        return self.controllers[ego].act(state, ego)


def _per_follower(cfgs: Mapping[str, Config], thw: Mapping[tuple[str, int], float], run: str) -> PerFollower:
    """A platoon of CACCs, each at the time gap of the real follower in its position of ``run``."""
    out: dict[int, Controller] = {}
    for p in range(2, 2 + N_FOLLOWERS):
        ctl = model_setup(MATCHED, cfgs, thw.get((run, p)))[1]
        assert ctl is not None
        out[p - 1] = ctl
    return PerFollower(out)


def model_configs(controllers: Sequence[str]) -> tuple[list[str], dict[str, Config]]:
    """The model names of the tables and each AV controller's configuration (a UserError for an unknown one)."""
    cfgs: dict[str, Config] = {HUMAN: build_config(None)}
    for c in controllers:
        try:
            cfgs[c] = build_config(c)
            make_controller(c, cfgs[c])
        except Exception as exc:
            raise UserError(f"--controllers {c}: {one_line(exc)}") from None
    names = [HUMAN, *controllers]
    if "cacc" in controllers:
        names.insert(names.index("cacc") + 1, MATCHED)
    return names, cfgs


def _meta(e: Any, ref: Reference, k: int) -> dict[str, Any]:
    """The row keys of follower column ``k`` of event ``e``."""
    run = str(e.meta["run"])
    f = ref.followers_of(run).iloc[k]
    return {"event_id": e.event_id, "run": run, "position": k + 2, "make": str(f["make"]),
            "predecessor_make": str(f["predecessor_make"]), "driver": str(f["driver"]),
            "setting": str(f["distance_setting"]), "split": str(f["split"])}


def run_check(cat: Catalogue, ref: Reference, controllers: Sequence[str] = ("cacc",),
              progress: Callable[[int, int], None] | None = None) -> CheckResult:
    """Replay every event of ``cat`` per pair and per platoon with every model (module docstring)."""
    names, cfgs = model_configs(controllers)
    thw = matched_thw(cat, ref, cfgs["cacc"].cacc.standstill_gap) if MATCHED in names else {}
    pair_rows, platoon_rows = [], []
    platoon_models = list(names)
    for i, e in enumerate(cat):
        for k in range(N_FOLLOWERS):
            meta = _meta(e, ref, k)
            for m in names:
                cfg, ctl = model_setup(m, cfgs, thw.get((meta["run"], k + 2)))
                run = replay_pair(e, ref, k, m, ctl, cfg)
                pair_rows.append({**meta, "model": m, **pair_sums(run)})
        base = _meta(e, ref, 0)
        for m in platoon_models:
            cfg, ctl = model_setup(m, cfgs)
            if m == MATCHED:
                ctl = _per_follower(cfgs, thw, base["run"])
            prun = replay_platoon(e, ref, m, ctl, cfg)
            platoon_rows.append({key: base[key] for key in ("event_id", "run", "driver", "setting", "split")}
                                | {"model": m, **platoon_sums(prun)})
        if progress is not None:
            progress(i + 1, len(cat))
    return CheckResult(pd.DataFrame(pair_rows), pd.DataFrame(platoon_rows), names, platoon_models, thw)


def _sums(df: pd.DataFrame) -> list[dict[str, float]]:
    """The sum columns of ``df``'s rows as dicts (for :func:`~akhcfs_sumo.realism.replay.pooled`)."""
    cols = [c for c in df.columns if c == "n" or c == "collisions" or c.startswith(("se_", "sum_", "dev2_",
                                                                                      "gap_", "thw_"))]
    return [{c: float(v) for c, v in zip(cols, row, strict=True)} for row in df[cols].itertuples(index=False)]


def group_rows(df: pd.DataFrame, models: Sequence[str], by_make: bool = True) -> list[dict[str, Any]]:
    """Pooled statistics per group of :data:`GROUPS` (and per make within it) and model."""
    out = []
    for label, driver, setting in GROUPS:
        g = df[(df["driver"] == driver) & (df["setting"] == setting)]
        if g.empty:
            continue
        parts = [(label, g)]
        if by_make and "make" in g.columns:
            parts += [(f"{label}: {mk}", g[g["make"] == mk]) for mk in sorted(set(g["make"]))]
        for name, sub in parts:
            row: dict[str, Any] = {"group": name, "runs": sorted(set(sub["run"]))}
            for m in models:
                row[m] = pooled(_sums(sub[sub["model"] == m]))
            out.append(row)
    return out
