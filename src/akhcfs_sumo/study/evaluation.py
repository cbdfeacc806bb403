"""The study's sweeps: TD3, HCFS and AK-HCFS with every policy of the spectrum, and CACC twice.

Each policy gets its own sweep folder ``<out>/eval/<policy>/`` (:func:`akhcfs_sumo.sweep.run_sweep`: every test
event x the study's scenarios, seed 0, no companion windows), with the policy set in the configuration of the
three controllers exactly as ``--policy FILE`` sets it (``policy = {path: FILE, actor_hidden: []}``); the peer's
policies (Stable-Baselines3's TD3) run with TD3 alone unless ``--peer-hybrids`` (:func:`policy_controllers`): a
sweep's runs are keyed per controller, so hybrids added later reuse its TD3 runs. CACC runs
once as configured (``<out>/eval/cacc/``) and once literally, standstill gap 0 (R7, ``<out>/eval/cacc_literal/``).
The sweep resumes by itself: a rerun skips the finished runs (and starts no worker when all are done).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.sim.batch import DEFAULT_SLOTS
from akhcfs_sumo.study.plan import PROJECT_AGENT
from akhcfs_sumo.sweep import run_sweep

POLICY_CONTROLLERS = ("td3", "hcfs", "akhcfs")
"""the controllers that run a policy of the spectrum"""


def policy_controllers(agent: str, peer_hybrids: bool) -> tuple[str, ...]:
    """The controllers a policy of learner ``agent`` runs with.

    All three for the project's policies; TD3 alone for the peer's unless ``peer_hybrids``.
    """
    return POLICY_CONTROLLERS if agent == PROJECT_AGENT or peer_hybrids else ("td3",)


def policy_overrides(path: Path) -> list[str]:
    """The configuration override of ``--policy PATH``: the file, of whatever network size it holds."""
    return ["policy=" + json.dumps({"path": str(Path(path).resolve()), "actor_hidden": []})]


def sweep(controllers: Sequence[str], cfg_for: Callable[[str], Config], events: Sequence[Event],
          scenarios: Sequence[str], out_dir: Path, *, workers: int, backend: str, batch: int = DEFAULT_SLOTS,
          progress: bool = True, data_info: dict[str, Any] | None = None, energy: bool = True) -> dict[str, Any]:
    """One resumable sweep of ``controllers``; its summary (``run_sweep``'s) plus this call's wall time."""
    t0 = time.perf_counter()
    df = run_sweep(list(controllers), list(scenarios), list(events), [0], out_dir, workers=workers, backend=backend,
                   cfg_for=cfg_for, progress=progress, companions=False, batch_slots=batch, data_info=data_info,
                   energy=energy)
    return {**df.attrs["summary"], "call_wall_s": round(time.perf_counter() - t0, 2)}


def evaluate_policy(policy_file: Path, events: Sequence[Event], scenarios: Sequence[str], out_dir: Path,
                    controllers: Sequence[str] = POLICY_CONTROLLERS, **kw: Any) -> dict[str, Any]:
    """``controllers`` (default TD3, HCFS and AK-HCFS) with the policy in ``policy_file``, in ``out_dir``."""
    cfgs = {c: build_config(c, None, policy_overrides(policy_file)) for c in controllers}
    return sweep(tuple(controllers), cfgs.__getitem__, events, scenarios, out_dir, **kw)


def evaluate_cacc(overrides: Sequence[str], events: Sequence[Event], scenarios: Sequence[str], out_dir: Path,
                  **kw: Any) -> dict[str, Any]:
    """CACC with the configuration ``overrides`` (e.g. the literal standstill gap), in ``out_dir``."""
    cfg = build_config("cacc", None, list(overrides))
    return sweep(["cacc"], lambda _c: cfg, events, scenarios, out_dir, **kw)
