"""AK-HCFS sensitivity: the horizon M, the MCTS action set (R values) and the other open choices.

Runs AK-HCFS on the first N test events in all 15 four-follower scenarios for each variant and writes
``experiments/results/akhcfs_ablation/ablation.md`` (and ``ablation.csv``). Reproduce:
``.venv/bin/python experiments/akhcfs_ablation.py --events 20``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from akhcfs_sumo.config import build_config
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.experiment import ExperimentSpec, run_experiment
from akhcfs_sumo.io import atomic_write_text as write_atomic
from akhcfs_sumo.paths import DEFAULT_CATALOGUE, EXPERIMENTS_DIR
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sweep.summary import format_table

VARIANTS: dict[str, tuple[dict, list[str]]] = {
    "default (M=10, R 1e-4..1, full reward, depth N)": ({}, []),
    "M=1": ({"horizon": 1}, []),
    "M=5": ({"horizon": 5}, []),
    "M=20": ({"horizon": 20}, []),
    "R narrow {1e-3, 1e-2, 1e-1}": ({"r_actions": (1e-3, 1e-2, 1e-1)}, []),
    "R wide {1e-5 .. 1e3, 9 values}": ({"r_actions": tuple(10.0 ** k for k in range(-5, 4))}, []),
    "R single {1e-2} (fixed H)": ({"r_actions": (1e-2,)}, []),
    "MCTS reward: jerk only": ({"mcts_reward": "jerk"}, []),
    "MCTS depth M": ({"mcts_depth": "M"}, []),
    "Kalman: literal loop": ({"kalman_iterations": "loop_literal"}, []),
    "head prediction: oracle": ({}, ["sim.head_prediction=oracle"]),
}


def main() -> int:
    """Run every variant and write the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--events", type=int, default=20)
    ap.add_argument("--out", default=str(EXPERIMENTS_DIR / "results" / "akhcfs_ablation"))
    a = ap.parse_args()
    cat = load_catalogue(DEFAULT_CATALOGUE)
    events = tuple(list(cat.subset("test"))[: a.events])
    out = Path(a.out)
    rows = []
    for i, (name, (opts, overrides)) in enumerate(VARIANTS.items()):
        cfg = build_config("akhcfs", None, overrides)
        spec = ExperimentSpec("akhcfs", tuple(mixed_scenarios(4)), events, 0, out / f"v{i:02d}", cat.data_version,
                              "data/catalogue", "test")
        df = run_experiment(spec, cfg, controller_options=opts, progress=False)
        av = df[df["kind"] == "A"]
        runs = df.drop_duplicates(["scenario", "event_id"])
        rows.append({"variant": name, "runs": len(runs), "collisions": int(runs["run_collision"].sum()),
                     "mean_reward_av": av["episode_reward"].mean(), "mean_ttc_av": av["mean_ttc"].mean(),
                     "mean_abs_jerk_av": av["mean_abs_jerk"].mean(), "mean_speed_av": av["mean_speed"].mean(),
                     "min_gap_av": av["min_gap"].min(), "wall_s": df.drop_duplicates(["scenario", "event_id"])[
                         "wall_s"].sum()})
        print(name, rows[-1])
    tab = pd.DataFrame(rows)
    write_atomic(out / "ablation.csv", tab.to_csv(index=False))
    write_atomic(out / "ablation.md", f"# AK-HCFS sensitivity ({a.events} test events x 15 four-follower "
                 "scenarios per variant)\n\nAV means over every AV of every run; wall_s is the sum of run times "
                 "(one core).\n\n" + format_table(tab) + "\n")
    print(format_table(tab))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
