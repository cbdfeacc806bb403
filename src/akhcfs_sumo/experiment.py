"""``akhcfs experiment``: every event of a split in one or more scenarios with one controller.

Everything is validated before anything is written (scenario, controller, config, data, road fit). Each
finished run is written atomically to ``<out>/runs/<key>.json`` (key = controller, scenario, event, seed and
config hash), so an interrupted experiment resumes where it stopped; the results table ``results.csv``,
``run.json`` (config, seed, code and data versions) and ``summary.md`` are written at the end.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from akhcfs_sumo.config import Config, config_hash
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.events import Catalogue, Event
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.metrics import METRIC_COLUMNS, follower_metrics
from akhcfs_sumo.provenance import code_version, now_iso, versions
from akhcfs_sumo.sim.run import RunResult, check_fits, run_event

RUN_COLUMNS = ["controller", "scenario", "event_id", "seed", "steps", "n_steps_event", "run_collision",
               "collision_step_run", "collision_pair", "collision_source", "n_nonfinite_commands",
               "n_clipped_commands", "wall_s"]
"""Per-run columns that precede the per-follower metrics in the results table."""


@dataclass(frozen=True)
class ExperimentSpec:
    """What to run: controller, scenarios, events, seed, and where to write."""

    controller: str
    scenarios: tuple[str, ...]
    events: tuple[Event, ...]
    seed: int
    out_dir: Path
    data_version: str
    data_path: str
    split: str


def write_atomic(path: Path, text: str) -> None:
    """Write text to ``path`` atomically (same-folder temp file, fsync, rename); creates the folder."""
    from akhcfs_sumo.data.events import _atomic_write_bytes

    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(path, text.encode())


def run_key(controller: str, scenario: str, event_id: str, seed: int, cfg_hash: str) -> str:
    """File-name-safe key of one run."""
    raw = f"{controller}|{scenario}|{event_id}|{seed}|{cfg_hash}"
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in f"{controller}_{scenario}_{event_id}")
    return f"{safe[:80]}_{seed}_{hashlib.sha256(raw.encode()).hexdigest()[:10]}"


def result_rows(res: RunResult, cfg: Config) -> list[dict[str, Any]]:
    """Rows of the results table for one run (one per follower)."""
    base = {
        "controller": res.controller, "scenario": res.scenario, "event_id": res.event_id, "seed": res.seed,
        "steps": res.steps, "n_steps_event": res.n_steps_event, "run_collision": res.collision,
        "collision_step_run": res.collision_step,
        "collision_pair": "-".join(res.collision_pair) if res.collision_pair else "",
        "collision_source": res.collision_source, "n_nonfinite_commands": res.n_nonfinite_commands,
        "n_clipped_commands": res.n_clipped_commands, "wall_s": round(res.wall_s, 4),
    }
    return [{**base, **m} for m in follower_metrics(res, cfg)]


def validate_fit(events: Sequence[Event], scenarios: Sequence[str], cfg: Config, road: float) -> None:
    """Check every event fits the road for every scenario length before running anything."""
    n_max = max(len(s) for s in scenarios)
    for ev in events:
        check_fits(ev, n_max, cfg, road)


def run_experiment(spec: ExperimentSpec, cfg: Config, controller_options: dict[str, Any] | None = None,
                   progress: bool = True) -> pd.DataFrame:
    """Run every (scenario, event) of ``spec``; resume from finished runs; write the results. Returns the table."""
    from tqdm import tqdm

    from akhcfs_sumo.sim.cosim import SumoPlatoon, road_length

    road = road_length()
    validate_fit(spec.events, spec.scenarios, cfg, road)
    controller = make_controller(spec.controller, cfg, **(controller_options or {}))
    chash = config_hash({"config": cfg.to_dict(), "controller": controller.describe()})
    runs_dir = spec.out_dir / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    tasks = [(sc, ev) for sc in spec.scenarios for ev in spec.events]
    backend = None
    rows: list[dict[str, Any]] = []
    n_resumed = 0
    bar = tqdm(total=len(tasks), desc=f"{spec.controller} {','.join(spec.scenarios)}", unit="run",
               disable=not progress, dynamic_ncols=True, mininterval=0.5)
    try:
        for sc, ev in tasks:
            key = run_key(spec.controller, sc, ev.event_id, spec.seed, chash)
            path = runs_dir / f"{key}.json"
            if path.is_file():
                try:
                    rows.extend(json.loads(path.read_text())["rows"])
                    n_resumed += 1
                    bar.update(1)
                    continue
                except (json.JSONDecodeError, KeyError):
                    path.unlink()  # a damaged record is re-run
            if backend is None:
                backend = SumoPlatoon(cfg)
            res = run_event(ev, sc, controller, cfg, seed=spec.seed, backend=backend, road=road)
            if res.extras.get("decisions"):  # AK-HCFS decision trace (controller option trace_decisions)
                cols = ["step", "vehicle", "N", "P_N", "R", "H", "a_td3", "a_cacc", "a"]
                write_atomic(spec.out_dir / "traces" / f"{key}.decisions.csv",
                             pd.DataFrame(res.extras["decisions"], columns=cols).to_csv(index=False))
            r = result_rows(res, cfg)
            write_atomic(path, json.dumps({"key": key, "rows": r}, default=_json_default))
            rows.extend(r)
            bar.update(1)
            bar.set_postfix(collisions=sum(1 for x in rows if x["collision"]))
    finally:
        bar.close()
        if backend is not None:
            backend.close()
    df = pd.DataFrame(rows, columns=RUN_COLUMNS + METRIC_COLUMNS)
    df = df.sort_values(["scenario", "event_id", "follower"], kind="stable").reset_index(drop=True)
    write_atomic(spec.out_dir / "results.csv", df.to_csv(index=False, float_format="%.6g"))
    record = {
        "command": "experiment", "controller": controller.describe(), "scenarios": list(spec.scenarios),
        "n_events": len(spec.events), "split": spec.split, "seed": spec.seed, "data": spec.data_path,
        "data_version": spec.data_version, "code_version": code_version(), "config_hash": chash,
        "config": cfg.to_dict(), "versions": versions(), "finished": now_iso(), "n_runs": len(tasks),
        "n_resumed": n_resumed,
    }
    write_atomic(spec.out_dir / "run.json", json.dumps(record, indent=2, default=_json_default) + "\n")
    write_atomic(spec.out_dir / "summary.md", summary_markdown(df, record))
    return df


def _json_default(o: Any) -> Any:
    """JSON encoder for numpy scalars and paths."""
    if hasattr(o, "item"):
        return o.item()
    return str(o)


def summary_table(df: pd.DataFrame) -> pd.DataFrame:
    """Per scenario and follower position: runs, collisions and mean metrics."""
    g = df.groupby(["scenario", "follower", "kind"], sort=True)
    out = g.agg(runs=("event_id", "count"), collisions=("collision", "sum"), mean_ttc=("mean_ttc", "mean"),
                mean_abs_jerk=("mean_abs_jerk", "mean"), mean_speed=("mean_speed", "mean"),
                min_gap=("min_gap", "min"), mean_abs_thw_error=("mean_abs_thw_error", "mean"),
                episode_reward=("episode_reward", "mean"))
    return out.reset_index()


def format_table(df: pd.DataFrame, floatfmt: str = ".3f") -> str:
    """A Markdown table of ``df`` (no extra dependency)."""
    cols = list(df.columns)

    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return "nan" if math.isnan(v) else format(v, floatfmt)
        return str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def summary_markdown(df: pd.DataFrame, record: dict[str, Any]) -> str:
    """The experiment's summary page: provenance and the per-position table."""
    runs = df.drop_duplicates(["scenario", "event_id"])
    n_col = int(runs["run_collision"].sum()) if len(runs) else 0
    head = [
        f"# Experiment: {record['controller']['name']} on {', '.join(record['scenarios'])}",
        "",
        f"- runs: {len(runs)} ({record['n_events']} events, split `{record['split']}`, seed {record['seed']}); "
        f"runs with a collision: {n_col}",
        f"- data: `{record['data']}` (version {record['data_version']}); code {record['code_version']}; "
        f"config hash {record['config_hash']}",
        "",
        "Per scenario and follower position (mean over events; mean_ttc is the mean of per-vehicle means of "
        "TTC in [0, 2.7] s, NaN where a vehicle never entered that range; min_gap is the minimum over events):",
        "",
    ]
    return "\n".join(head) + format_table(summary_table(df)) + "\n"


def select_events(cat: Catalogue, split: str, limit: int | None, ids: Sequence[str] | None) -> list[Event]:
    """The events to run: a split, optionally only the first ``limit`` or the given ids."""
    sub = cat.subset(split) if split != "all" else cat
    if ids:
        evs = [cat[i] for i in ids]
    else:
        evs = list(sub)
    if limit is not None:
        if limit < 1:
            raise UserError(f"--events must be >= 1, got {limit}")
        evs = evs[:limit]
    if not evs:
        raise UserError(f"no events selected (split {split!r} of {len(cat)} events)")
    return evs


def compare_controllers(result_dirs: Sequence[Path]) -> pd.DataFrame:
    """One row per (controller, followers): runs, collisions and AV means, from experiment result folders."""
    rows = []
    for d in result_dirs:
        p = Path(d) / "results.csv"
        if not p.is_file():
            raise UserError(f"{p} does not exist (run the experiment first)")
        df = pd.read_csv(p)
        df["followers"] = df["scenario"].str.len()
        for (ctl, nf), g in df.groupby(["controller", "followers"]):
            runs = g.drop_duplicates(["scenario", "event_id"])
            av = g[g["kind"] == "A"]
            rows.append({
                "controller": ctl, "followers": int(nf), "scenarios": g["scenario"].nunique(),
                "runs": len(runs), "runs_with_collision": int(runs["run_collision"].sum()),
                "av_collisions": int(av["collision"].sum()),
                "mean_reward_av": av["episode_reward"].mean(), "mean_abs_jerk_av": av["mean_abs_jerk"].mean(),
                "mean_speed_av": av["mean_speed"].mean(), "mean_abs_thw_error_av": av["mean_abs_thw_error"].mean(),
                "mean_ttc_av": av["mean_ttc"].mean(), "av_vehicles_ttc_in_range": int(av["mean_ttc"].notna().sum()),
                "min_gap_av": av["min_gap"].min(),
            })
    out = pd.DataFrame(rows)
    return out.sort_values(["followers", "controller"]).reset_index(drop=True) if len(out) else out
