"""How AK-HCFS blends across the TD3 spectrum: histograms of N (Pseudo-code 2) and H (Eq. 17), per policy.

For each policy of the study's spectrum (``experiments/results/study/policies/``: every project training's best,
middle and last policy; the shipped policy too), AK-HCFS as shipped (``controllers/akhcfs.yaml``: depth M, the
paper's R set) runs the first ``--events`` test events (default 10, fixed before running: a description of the
evaluated controller, not a choice) in all 15 four-follower scenarios with its decision trace on, batched
(:func:`akhcfs_sumo.sim.batch.run_batch`, the same bits as alone) in 2 worker processes. Every decision adds to the
policy's N histogram (N = 0: no t <= M with R_CACC(t) > R_TD3(t), TD3 alone; Eq. 17's else branch) and, where
N > 0, to its H histogram (:data:`H_EDGES`). ``experiments/results/akhcfs_decisions/`` gets ``decisions.md``
(generated tables), ``decisions.csv`` (one row per policy: counts per N and per H bin), ``decisions.json`` (code
version, git HEAD, configuration, events, policies with sha256, timings) and ``decisions.png``.

Reproduce (about 20 min on 2 cores), from a clean checkout of a committed version, after ``akhcfs study``::

    .venv/bin/python experiments/akhcfs_decisions.py

Counts are kept per policy in ``<out>/runs/`` (git-ignored): an interrupted run resumes.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from akhcfs_selection import (  # the sibling script, on the path set just above
    clean_code_version,
    git,
    sha256,
)

from akhcfs_sumo.config import Config, build_config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.event import Event
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.io import atomic_write_json, atomic_write_text
from akhcfs_sumo.paths import CONTROLLERS_DIR, DEFAULT_CATALOGUE, EXPERIMENTS_DIR, repo_relative
from akhcfs_sumo.provenance import now_iso, versions
from akhcfs_sumo.scenarios import mixed_scenarios
from akhcfs_sumo.sim.batch import Job, run_batch

OUT = EXPERIMENTS_DIR / "results" / "akhcfs_decisions"
STUDY_POLICIES = EXPERIMENTS_DIR / "results" / "study" / "policies"
H_EDGES = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99, 0.999, 1.0)
"""H bins of the searched decisions (N > 0): [e_i, e_{i+1}), the last one closed"""
SLOTS = 32
CHUNK = 75
"""runs per worker task"""


def policy_files(study_policies: Path) -> dict[str, Path]:
    """The project's policies of the spectrum (not the peer's: its hybrids are not run), then the shipped one."""
    files = {p.stem: p for p in sorted(study_policies.glob("*.pt")) if not p.stem.startswith("sb3_")}
    files["shipped"] = CONTROLLERS_DIR / "td3_policy.pt"
    return files


def run_config(policy: Path) -> Config:
    """AK-HCFS as shipped with the policy file ``policy``."""
    return build_config("akhcfs", None, ["policy=" + json.dumps({"path": str(policy.resolve())})])


def test_events(n: int) -> list[Event]:
    """The first ``n`` test events of the shipped catalogue."""
    return list(load_catalogue(DEFAULT_CATALOGUE).subset("test"))[:n]


def _init_worker() -> None:
    from akhcfs_sumo.sweep.worker import WorkerSettings, init_worker

    init_worker(WorkerSettings(watch_parent=True))


def histograms(decisions: Sequence[Sequence[float]], horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """N counts (0..horizon) and H counts (:data:`H_EDGES` bins; N > 0 only) of rows (k, ego, N, P_N, R, H, ...)."""
    d = np.asarray(decisions, dtype=float).reshape(-1, 9)
    n, h = d[:, 2].astype(int), d[:, 5]
    n_hist = np.bincount(n, minlength=horizon + 1)[: horizon + 1]
    h_hist, _ = np.histogram(h[n > 0], bins=np.asarray(H_EDGES))
    return n_hist, h_hist


def run_chunk(task: tuple[str, str, list[tuple[int, str]], int]) -> tuple[str, dict[str, Any]]:
    """Worker: one chunk of (test event index, scenario) runs of one policy; (policy, summed counts)."""
    name, path, pairs, n_events = task
    cfg = run_config(Path(path))
    events = test_events(n_events)
    jobs = [Job(events[i], sc, 0, None) for i, sc in pairs]
    horizon = cfg.akhcfs.horizon
    n_tot, h_tot = np.zeros(horizon + 1, np.int64), np.zeros(len(H_EDGES) - 1, np.int64)
    runs = collisions = 0
    t0 = time.perf_counter()
    for _, res in run_batch(jobs, lambda j: make_controller("akhcfs", cfg, trace_decisions=True), cfg, slots=SLOTS):
        n_h, h_h = histograms(res.extras.get("decisions") or [], horizon)
        n_tot += n_h
        h_tot += h_h
        runs += 1
        collisions += int(res.collision)
    return name, {"N": n_tot.tolist(), "H": h_tot.tolist(), "runs": runs, "collisions": collisions,
                  "wall_core_s": time.perf_counter() - t0}


def run_policies(files: dict[str, Path], n_events: int, out: Path, workers: int) -> dict[str, dict[str, Any]]:
    """Every policy not yet in ``out/runs/``; the counts of all of them.

    A policy's counts are kept as ``<name>__<first 12 hex digits of the file's sha256>.json``: a policy file that
    changes under the same name (a new shipped policy) is run again, never read from the old counts.
    """
    parts = out / "runs"
    parts.mkdir(parents=True, exist_ok=True)
    pairs = [(i, sc) for i in range(n_events) for sc in mixed_scenarios(4)]
    stem = {n: f"{n}__{sha256(files[n])[:12]}" for n in files}
    todo = [n for n in files if not (parts / f"{stem[n]}.json").is_file()]
    tasks = [(n, str(files[n]), pairs[i: i + CHUNK], n_events) for n in todo for i in range(0, len(pairs), CHUNK)]
    left = {n: sum(1 for t in tasks if t[0] == n) for n in todo}
    acc: dict[str, dict[str, Any]] = {}
    t0 = time.perf_counter()
    if tasks:
        with mp.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
            for name, c in pool.imap_unordered(run_chunk, tasks):
                a = acc.setdefault(name, {"N": np.zeros(len(c["N"]), np.int64), "H": np.zeros(len(c["H"]), np.int64),
                                          "runs": 0, "collisions": 0, "wall_core_s": 0.0})
                a["N"] += c["N"]
                a["H"] += c["H"]
                for k in ("runs", "collisions", "wall_core_s"):
                    a[k] += c[k]
                left[name] -= 1
                if left[name] == 0:
                    done = {**a, "N": a["N"].tolist(), "H": a["H"].tolist(), "wall_core_s": round(a["wall_core_s"], 1)}
                    atomic_write_json(parts / f"{stem[name]}.json", done)
                    print(f"{name}: {done['runs']} runs, {sum(done['N'])} decisions, {done['collisions']} with a "
                          f"collision, {done['wall_core_s']:.0f} core-s ({time.perf_counter() - t0:.0f} s elapsed)",
                          flush=True)
    return {n: json.loads((parts / f"{stem[n]}.json").read_text()) for n in files}


def table(counts: dict[str, dict[str, Any]]) -> pd.DataFrame:
    """One row per policy: runs, collisions, decisions, shares of N = 0, N = 1, N >= 2, H < 0.5, H >= 0.99."""
    rows = []
    for name, c in counts.items():
        n, h = np.asarray(c["N"]), np.asarray(c["H"])
        tot, searched = int(n.sum()), int(h.sum())
        lo_half = int(h[: H_EDGES.index(0.5)].sum())
        mid = int(h[H_EDGES.index(0.5): H_EDGES.index(0.9)].sum())
        hi = int(h[H_EDGES.index(0.9):].sum())
        top = int(h[H_EDGES.index(0.99):].sum())
        rows.append({"policy": name, "runs": c["runs"], "runs_with_collision": c["collisions"], "decisions": tot,
                     "share_N0": n[0] / tot, "share_N1": n[1] / tot, "share_N2plus": n[2:].sum() / tot,
                     "share_searched_H_below_0.5": lo_half / searched if searched else np.nan,
                     "share_searched_H_0.5_to_0.9": mid / searched if searched else np.nan,
                     "share_searched_H_0.9_or_more": hi / searched if searched else np.nan,
                     "share_searched_H_0.99_or_more": top / searched if searched else np.nan,
                     **{f"N{i}": int(v) for i, v in enumerate(n)},
                     **{f"H[{H_EDGES[i]},{H_EDGES[i + 1]}{']' if i == len(h) - 1 else ')'}": int(v)
                        for i, v in enumerate(h)}})
    return pd.DataFrame(rows)


def figure(counts: dict[str, dict[str, Any]], path: Path) -> None:
    """N and H histograms (shares of decisions) of every policy, one line each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, c in counts.items():
        n, h = np.asarray(c["N"], float), np.asarray(c["H"], float)
        style = {"color": "k", "lw": 2.5} if name == "shipped" else {"lw": 1, "alpha": 0.7}
        ax1.plot(np.arange(len(n)), np.where(n > 0, n / n.sum(), np.nan), marker="o", ms=3, label=name, **style)
        ax2.plot(np.arange(len(h)), h / max(h.sum(), 1.0), marker="o", ms=3, label=name, **style)
    ax1.set(xlabel="N (0: TD3 alone)", ylabel="share of decisions", yscale="log", title="N per decision")
    ax2.set_xticks(np.arange(len(H_EDGES) - 1), [f"{e:g}" for e in H_EDGES[:-1]], rotation=45)
    ax2.set(xlabel="H bin (lower edge)", ylabel="share of searched decisions",
            title="H = P_N / (P_N + R) where N > 0")
    ax2.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render(tab: pd.DataFrame, info: dict[str, Any]) -> str:
    """decisions.md: generated from the counts."""
    def pct(x: float) -> str:
        return "" if pd.isna(x) else f"{100 * x:.1f} %"

    lines = ["# AK-HCFS decisions across the TD3 spectrum: N and H", "",
             f"Generated by `{info['command']}` from code `{info['code_version']}` (git HEAD `{info['git_head']}`), "
             f"{info['finished']}. AK-HCFS as shipped (depth {info['mcts_depth']}, R set {info['r_actions']}, "
             f"horizon M = {info['horizon']}) on the first {len(info['events'])} test events x 15 four-follower "
             f"scenarios per policy, decision traces on. N = 0: no t <= M with R_CACC(t) > R_TD3(t), TD3 alone "
             "(Eq. 17's else branch, H = 0). The H columns are shares of the searched decisions (N > 0).", "",
             "| policy | runs | runs with a collision | decisions | N = 0 | N = 1 | N >= 2 | H < 0.5 | "
             "0.5 <= H < 0.9 | H >= 0.9 | H >= 0.99 |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in tab.to_dict("records"):
        lines.append(f"| {d['policy']} | {d['runs']} | {d['runs_with_collision']} | {d['decisions']} | "
                     f"{pct(d['share_N0'])} | {pct(d['share_N1'])} | {pct(d['share_N2plus'])} | "
                     f"{pct(d['share_searched_H_below_0.5'])} | {pct(d['share_searched_H_0.5_to_0.9'])} | "
                     f"{pct(d['share_searched_H_0.9_or_more'])} | {pct(d['share_searched_H_0.99_or_more'])} |")
    n_cols = [c for c in tab.columns if c.startswith("N") and c[1:].isdigit()]
    h_cols = [c for c in tab.columns if c.startswith("H[")]
    for title, cols in (("N histogram (decisions)", n_cols), ("H histogram (searched decisions)", h_cols)):
        lines += ["", f"## {title}", "", "| policy | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
        lines += [f"| {p} | " + " | ".join(str(int(v)) for v in row) + " |"
                  for p, row in zip(tab["policy"], tab[cols].to_numpy(), strict=True)]
    return "\n".join([*lines, "", "![N and H histograms](decisions.png)", ""])


def main(argv: Sequence[str] | None = None) -> int:
    """Run AK-HCFS with each policy, count N and H, write the results."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--events", type=int, default=10, help="the first N test events (default 10)")
    ap.add_argument("--policies", default=str(STUDY_POLICIES), help="folder of the spectrum's policy files")
    ap.add_argument("--allow-dirty", action="store_true", help="run although the code differs from its commit")
    a = ap.parse_args(argv)
    out = Path(a.out)
    version = clean_code_version(a.allow_dirty)
    if version is None:
        return 2
    files = policy_files(Path(a.policies))
    if len(files) < 2:
        print(f"no policies in {a.policies}: run `akhcfs study` first", file=sys.stderr)
        return 2
    events = test_events(a.events)
    started, t0 = now_iso(), time.perf_counter()
    counts = run_policies(files, len(events), out, a.workers)
    cfg = run_config(files["shipped"])
    args = argv if argv is not None else sys.argv[1:]
    info = {"command": " ".join(["experiments/akhcfs_decisions.py", *(repo_relative(x) for x in args)]),
            "code_version": version, "git_head": git("rev-parse", "HEAD"), "started": started,
            "finished": now_iso(), "elapsed_s": round(time.perf_counter() - t0, 1), "workers": a.workers,
            "batch_slots": SLOTS, "seed": 0, "events": [e.event_id for e in events],
            "data_version": load_catalogue(DEFAULT_CATALOGUE).data_version, "scenarios": mixed_scenarios(4),
            "mcts_depth": cfg.akhcfs.mcts_depth, "r_actions": list(cfg.akhcfs.r_actions),
            "horizon": cfg.akhcfs.horizon, "h_edges": list(H_EDGES), "akhcfs": cfg.to_dict()["akhcfs"],
            "policies": {n: {"path": repo_relative(str(p.resolve())), "sha256": sha256(p)} for n, p in files.items()},
            "counts": counts, "versions": versions(),
            "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()}}
    tab = table(counts)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "decisions.csv", tab.to_csv(index=False, float_format="%.6g"))
    figure(counts, out / "decisions.png")
    atomic_write_json(out / "decisions.json", info)
    atomic_write_text(out / "decisions.md", render(tab, info))
    print(f"wrote {out / 'decisions.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
