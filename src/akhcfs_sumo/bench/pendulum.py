"""TD3 calibration on gymnasium Pendulum-v1 and throughput against Stable-Baselines3's TD3.

``benchmarks/td3_pendulum.py`` runs it: every run is a fresh subprocess with one torch thread, results are merged
into ``--out`` (default benchmarks/td3_pendulum.json), and the workers are :mod:`akhcfs_sumo.bench.pendulum_worker`
and :mod:`akhcfs_sumo.bench.sb3_worker`. The command lines: docs/td3.md, section "The calibration runner
(`akhcfs_sumo.bench.pendulum`)".
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

from akhcfs_sumo.agents import TD3Config
from akhcfs_sumo.bench.pendulum_worker import worker_learn
from akhcfs_sumo.io import atomic_write_text
from akhcfs_sumo.provenance import code_version, machine, now_iso, versions

DEFAULT_OUT = Path("benchmarks") / "td3_pendulum.json"
"""Results file when none is given (``benchmarks/td3_pendulum.py`` passes the one beside itself)."""

# Fujimoto's TD3 (sfujim/TD3 main.py) with the 1k warm-up it uses on small tasks.
REFERENCE: dict[str, Any] = dict(actor_hidden=[256, 256], actor_activation="relu", critic_hidden=[256, 256],
                 critic_activation="relu", buffer_size=1_000_000, actor_lr=3e-4, critic_lr=3e-4, batch_size=256,
                 gamma=0.99, tau=0.005, act_noise=0.1, target_noise=0.2, noise_clip=0.5, policy_delay=2,
                 start_steps=1000, update_after=1000, update_every=1)
# The package defaults (paper Table 2 + SpinningUp defaults), warm-up shortened to 1k for a 15k-step task.
PAPER: dict[str, Any] = dict(start_steps=1000, update_after=1000)
PRESETS: dict[str, dict[str, Any]] = {"reference": REFERENCE, "paper": PAPER}

# Throughput comparisons, in settings SB3 expresses exactly (one activation and one learning rate for actor and
# critic; learning_starts is both the random warm-up and the first update): the package defaults (Table 2
# actor and values, 64-64 critic, SpinningUp's batch 100 and update_every 50) with tanh critics, 1k warm-up.
PAPER_SB3: dict[str, Any] = {**PAPER, "critic_activation": "tanh"}
COMPARE: dict[str, dict[str, Any]] = {
    "paper_sizes_update_every_50": PAPER_SB3,
    "paper_sizes_update_every_1": {**PAPER_SB3, "update_every": 1},
    "reference_256x256": REFERENCE,
}


WORKER_MODULES = {"learn": "akhcfs_sumo.bench.pendulum_worker", "speed_ours": "akhcfs_sumo.bench.pendulum_worker",
                  "speed_sb3": "akhcfs_sumo.bench.sb3_worker"}
"""The module that runs each kind of worker (``python -m MODULE SPEC``)."""


def run_worker(kind: str, **kwargs: Any) -> dict[str, Any]:
    """Run one worker in a fresh single-threaded subprocess; its JSON result."""
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-m", WORKER_MODULES[kind], json.dumps({"kind": kind, "kwargs": kwargs})],
                         capture_output=True, text=True, env=env, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"worker {kind} failed:\n{out.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def full_config(overrides: dict[str, Any], seed: int) -> dict[str, Any]:
    """Package defaults updated with ``overrides`` and the seed (validated)."""
    cfg = TD3Config.from_dict({**overrides, "seed": seed})
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(cfg).items()}


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings (YAML values) -> dict."""
    out = {}
    for item in items:
        key, _, value = item.partition("=")
        out[key.strip()] = yaml.safe_load(value)
    return out


def learning(preset: str, steps: int, seeds: list[int], jobs: int, eval_every: int, eval_episodes: int,
             overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Seeded learning runs of one preset (``jobs`` subprocesses at a time)."""
    cfgs = [full_config({**PRESETS[preset], **(overrides or {})}, s) for s in seeds]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        runs = list(pool.map(lambda c: run_worker("learn", cfg_dict=c, steps=steps, eval_every=eval_every,
                                                   eval_episodes=eval_episodes), cfgs))
    finals = [r["final_eval_mean"] for r in runs]
    for r in runs:
        print(f"  [{preset}] seed {r['seed']}: final mean return {r['final_eval_mean']:.1f} "
              f"(best {r['best_eval_mean']:.1f}) in {r['wall_time_s']:.1f} s, {r['steps_per_second']:.0f} steps/s")
    return {"settings": {k: v for k, v in cfgs[0].items() if k != "seed"}, "steps": steps, "seeds": seeds,
            "parallel_jobs": jobs, "eval_every": eval_every, "eval_episodes": eval_episodes,
            "eval": "noise-free actor, 10 episodes reset with seeds 10000 + 1000 * seed + i",
            "final_eval_mean_per_seed": finals, "final_eval_mean_mean": statistics.fmean(finals),
            "wall_time_s_per_seed": [r["wall_time_s"] for r in runs],
            "total_wall_time_s": time.perf_counter() - t0, "runs": runs}


def compare(steps: int, repeats: int, names: list[str], env_id: str = "Pendulum-v1") -> dict[str, Any]:
    """Ours vs SB3 steps/s, alternating runs, ``repeats`` each; medians and their ratio."""
    out: dict[str, Any] = {}
    for name in names:
        cfg = full_config(COMPARE[name], 0)
        ours, sb3, sb3_nofd = [], [], []
        grad_steps = {}
        for _ in range(repeats):
            r = run_worker("speed_ours", cfg_dict=cfg, steps=steps, env_id=env_id)
            ours.append(r["steps_per_second"])
            grad_steps["ours"] = r["gradient_steps"]
            r = run_worker("speed_sb3", cfg_dict=cfg, steps=steps, flush_denormal=True, env_id=env_id)
            sb3.append(r["steps_per_second"])
            grad_steps["sb3"] = r["gradient_steps"]
            sb3_nofd.append(run_worker("speed_sb3", cfg_dict=cfg, steps=steps, flush_denormal=False,
                                       env_id=env_id)["steps_per_second"])
        m_ours, m_sb3, m_nofd = statistics.median(ours), statistics.median(sb3), statistics.median(sb3_nofd)
        out[name] = {"env": env_id, "settings": {k: v for k, v in cfg.items() if k != "seed"}, "steps": steps,
                     "repeats": repeats, "gradient_steps": grad_steps, "ours_steps_per_second": ours,
                     "sb3_steps_per_second": sb3,
                     "sb3_default_denormals_steps_per_second": sb3_nofd, "ours_median": m_ours,
                     "sb3_median": m_sb3, "sb3_default_denormals_median": m_nofd,
                     "ratio_vs_sb3": m_ours / m_sb3, "ratio_vs_sb3_default_denormals": m_ours / m_nofd}
        print(f"  [{name}] ours {m_ours:.0f} steps/s, SB3 {m_sb3:.0f} (flush-denormal) / {m_nofd:.0f} "
              f"(default): {m_ours / m_sb3:.2f}x / {m_ours / m_nofd:.2f}x")
    return out


def write(out: Path, sections: dict[str, Any]) -> None:
    """Merge ``sections`` into the JSON at ``out`` (with provenance)."""
    data: dict[str, Any] = {}
    if out.is_file():
        try:
            data = json.loads(out.read_text())
        except json.JSONDecodeError:
            data = {}
    data.update(sections)
    vers = versions()
    for pkg in ("gymnasium", "stable-baselines3"):
        try:
            vers[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            vers[pkg] = "absent"
    data["provenance"] = {"machine": machine(), "versions": vers, "code_version": code_version(),
                          "time": now_iso(), "threads_per_run": 1, "command": " ".join(sys.argv)}
    atomic_write_text(out, json.dumps(data, indent=1) + "\n")
    print(f"wrote {out}")


def main(argv: list[str] | None = None, default_out: Path | None = None) -> int:
    """The command line of ``benchmarks/td3_pendulum.py``: learning runs or the SB3 comparison; results to JSON."""
    default_out = default_out or DEFAULT_OUT
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=15000, help="env steps per learning run")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated seeds")
    p.add_argument("--preset", choices=[*PRESETS, "both"], default="reference")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a TD3Config field of the preset (YAML value), e.g. --set policy_delay=500")
    p.add_argument("--tag", default="", help="suffix of the results section name (for --set variants)")
    p.add_argument("--jobs", type=int, default=1, help="learning runs in parallel (one core each)")
    p.add_argument("--eval-every", type=int, default=1000)
    p.add_argument("--eval-episodes", type=int, default=10)
    p.add_argument("--out", type=Path, default=None, help=f"results JSON (default {default_out})")
    p.add_argument("--smoke", action="store_true", help="one ~1500-step run of the paper preset, seconds")
    p.add_argument("--compare-sb3", action="store_true", help="throughput against SB3 instead of learning")
    p.add_argument("--compare-steps", type=int, default=5000)
    p.add_argument("--env", default="Pendulum-v1",
                   help="gymnasium env of the SB3 comparison (e.g. akhcfs/CarFollowing-v0)")
    p.add_argument("--compare-repeats", type=int, default=2)
    p.add_argument("--compare-configs", default=",".join(COMPARE), help=f"subset of {list(COMPARE)}")
    a = p.parse_args(argv)
    sections: dict[str, Any] = {}
    if a.smoke:
        cfg = full_config({**PAPER, "start_steps": 500, "update_after": 500}, 0)
        r = worker_learn(cfg, steps=1500, eval_every=750, eval_episodes=2)  # in-process: fast
        print(f"smoke: eval means {r['eval_mean']} in {r['wall_time_s']:.1f} s")
        if a.out is not None:
            write(a.out, {"smoke": r})
        return 0
    if a.compare_sb3:
        print(f"throughput vs Stable-Baselines3 TD3 ({a.env}, one thread each):")
        key = "sb3_comparison" if a.env == "Pendulum-v1" else f"sb3_comparison_{a.env.replace('/', '_')}"
        sections[key] = compare(a.compare_steps, a.compare_repeats,
                                [c for c in a.compare_configs.split(",") if c], a.env)
    else:
        seeds = [int(s) for s in a.seeds.split(",") if s.strip()]
        for preset in (list(PRESETS) if a.preset == "both" else [a.preset]):
            print(f"learning runs, preset {preset}, {a.steps} steps, seeds {seeds}:")
            name = f"pendulum_{preset}" + (f"_{a.tag}" if a.tag else "")
            sections[name] = learning(preset, a.steps, seeds, a.jobs, a.eval_every, a.eval_episodes,
                                      parse_sets(a.set))
    write(a.out or default_out, sections)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
