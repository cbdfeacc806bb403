"""AK-HCFS sensitivity to the horizon M, the MCTS action set and the other open choices, on held-back train events.

Runs AK-HCFS with the shipped policy on the train events that policy's training held back (the 33 of
:func:`akhcfs_selection.heldback_events`; never the test split, which is for the final evaluation only:
:func:`akhcfs_selection.check_not_test`) in all 15 four-follower scenarios for each variant, batched in 2 worker
processes, and writes ``experiments/results/akhcfs_ablation/ablation.md``, ``ablation.csv`` and ``ablation.json``
(code version, git HEAD, configurations, events). A variant changes one thing from the paper reading
(depth N, set explicitly: the shipped default is depth M).
This table informs; it chooses nothing (readings are chosen by the pre-registered rule of
docs/akhcfs_selection.md). Reproduce (about 20 min on 2 cores), from a clean checkout of a committed version:
``.venv/bin/python experiments/akhcfs_ablation.py``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from akhcfs_selection import (  # the sibling script, on the path set just above
    RunSet,
    check_not_test,
    git,
    heldback_events,
    load_rows,
    per_run,
    run_config,
    run_sets,
)

from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.paths import DEFAULT_CATALOGUE, EXPERIMENTS_DIR
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.stats import BOOT_SEED, N_BOOT, EventBootstrap
from akhcfs_sumo.sweep.summary import format_table

__all__ = ["VARIANTS", "check_not_test", "heldback_events", "main"]

RELATIVE = "akhcfs.r_scale=p_n"
PAPER_READING = ["akhcfs.mcts_depth=N"]
"""what makes the shipped defaults the paper reading the variants change one thing of: depth N (the shipped default
is depth M since the selection of 2026-12-17, docs/akhcfs_selection.md); set explicitly in every variant"""
_VARIANTS: dict[str, list[str]] = {
    "paper reading (M=10, R 1e-4..1, full reward, depth N, constant-speed head)": [],
    "M=1": ["akhcfs.horizon=1"],
    "M=5": ["akhcfs.horizon=5"],
    "M=20": ["akhcfs.horizon=20"],
    "R narrow {1e-3, 1e-2, 1e-1}": ["akhcfs.r_actions=[0.001, 0.01, 0.1]"],
    "R wide {1e-5 .. 1e3, 9 values}": [
        "akhcfs.r_actions=[0.00001, 0.0001, 0.001, 0.01, 0.1, 1.0, 10.0, 100.0, 1000.0]"],  # YAML: 1e-05 is a string
    "R single {1e-2} (fixed R; H = P_N/(P_N + R) still varies with N)": ["akhcfs.r_actions=[0.01]"],
    "R = r P_N, r in {0.01 .. 100} (H 0.99 .. 0.0099 at every N)": [
        RELATIVE, "akhcfs.r_actions=[0.01, 0.1, 1.0, 10.0, 100.0]"],
    "R = r P_N, r = 1 (H = 0.5 whenever N > 0)": [RELATIVE, "akhcfs.r_actions=[1.0]"],
    "MCTS reward: jerk only": ["akhcfs.mcts_reward=jerk"],
    "MCTS depth M": ["akhcfs.mcts_depth=M"],
    "Kalman: literal loop": ["akhcfs.kalman_iterations=loop_literal"],
    "head prediction: constant acceleration": ["sim.head_prediction=constant_accel"],
    "head prediction: oracle (reads the recording)": ["sim.head_prediction=oracle"],
}
VARIANTS: dict[str, list[str]] = {
    label: ov if any(o.startswith("akhcfs.mcts_depth=") for o in ov) else [*PAPER_READING, *ov]
    for label, ov in _VARIANTS.items()}
"""variant label -> configuration overrides (each one change from the paper reading, which is set explicitly)"""


def main(argv: Sequence[str] | None = None) -> int:
    """Run every variant on the held-back train events and write the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default=str(EXPERIMENTS_DIR / "results" / "akhcfs_ablation"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--events", type=int, default=None,
                    help="only the first N held-back train events (a smoke test)")
    ap.add_argument("--allow-dirty", action="store_true", help="run although the code differs from its commit")
    a = ap.parse_args(argv)
    version = code_version()
    if version.endswith("-dirty") and not a.allow_dirty:
        print(f"code version {version}: commit first, or --allow-dirty", file=sys.stderr)
        return 2
    out = Path(a.out)
    cat = load_catalogue(DEFAULT_CATALOGUE)
    events = heldback_events(cat)[: a.events]
    check_not_test(events, cat)
    ids = [e.event_id for e in events]
    sets = [RunSet(f"v{i:02d}", "shipped", "akhcfs", tuple(ov)) for i, ov in enumerate(VARIANTS.values())]
    t0, started = time.perf_counter(), now_iso()
    wall = run_sets(sets, {"heldback": ids}, out, a.workers)
    rows = load_rows(sets, out)
    runs = per_run(rows)
    boot = EventBootstrap(ids, N_BOOT, BOOT_SEED)
    table = []
    for rs, label in zip(sets, VARIANTS, strict=True):
        g = runs[runs["set"] == rs.name]
        av = rows[(rows["set"] == rs.name) & (rows["kind"] == "A")]
        coll = boot.count(boot.per_event(g.assign(c=g["run_collision"].astype(float)), "c"))
        n = float(g["n_decisions"].sum())
        searched = float(g["n_N1"].sum() + g["n_N2plus"].sum())
        table.append({
            "variant": label, "runs": len(g), "collisions": int(coll.value),
            "collisions_95": f"[{coll.lo:.0f}, {coll.hi:.0f}]",
            "mean_reward_av": av["episode_reward"].mean(), "mean_ttc_av": av["mean_ttc"].mean(),
            "mean_abs_jerk_av": av["mean_abs_jerk"].mean(), "mean_speed_av": av["mean_speed"].mean(),
            "min_gap_av": av["min_gap"].min(), "median_run_min_ttc_av": float(np.median(g["av_min_ttc"])),
            "share_N0": g["n_N0"].sum() / n, "share_N1": g["n_N1"].sum() / n, "share_N2plus": g["n_N2plus"].sum() / n,
            "share_H_below_half": g["n_H_below_half"].sum() / searched if searched else 0.0,
            "wall_core_s": wall[rs.label],
        })
    tab = pd.DataFrame(table)
    head = git("rev-parse", "HEAD")
    info = {"command": " ".join(["experiments/akhcfs_ablation.py", *(argv or sys.argv[1:])]),
            "code_version": version, "git_head": head, "started": started, "finished": now_iso(),
            "elapsed_s": round(time.perf_counter() - t0, 1), "workers": a.workers, "seed": 0,
            "data_version": cat.data_version, "events": ids, "policy": "controllers/td3_policy.pt",
            "variants": {rs.name: {"label": label, "overrides": list(rs.overrides), "config": run_config(rs).to_dict()}
                         for rs, label in zip(sets, VARIANTS, strict=True)},
            "wall_core_s": wall, "versions": versions()}
    atomic_write_text(out / "ablation.csv", tab.to_csv(index=False))
    atomic_write_json(out / "ablation.json", info)
    atomic_write_text(out / "ablation.md", (
        f"# AK-HCFS sensitivity ({len(ids)} held-back train events x 15 four-follower scenarios per variant)\n\n"
        f"Generated by experiments/akhcfs_ablation.py from code `{version}` (git HEAD `{head}`), shipped policy, "
        "seed 0, batched. The events are the train events the shipped policy's training held back (never the test "
        "split). This table informs and chooses nothing: readings are chosen by the pre-registered rule of "
        "docs/akhcfs_selection.md (experiments/results/akhcfs_selection/).\n\n"
        "collisions: runs with any collision, with the event-bootstrap 95 % interval. AV means over every AV of "
        "every run (mean_ttc_av: the paper's TTC in 0-2.7 s, over AVs with such steps); median_run_min_ttc_av: "
        "median over runs of the AVs' smallest TTC (capped at 100 s); share_N*: AK-HCFS decisions by N (N = 0: TD3 "
        "alone); share_H_below_half: of the decisions that searched (N > 0), those with H < 0.5 (a blend nearer "
        "TD3 than HCFS's 0.5); wall_core_s: run time summed over the worker tasks (core-seconds).\n\n"
        + format_table(tab) + "\n"))
    print(format_table(tab))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
