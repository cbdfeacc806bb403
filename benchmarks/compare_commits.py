"""Sweep throughput of two commits side by side, in one run on one machine (issue 9's 5 % check).

    python benchmarks/compare_commits.py OLD_COMMIT NEW_COMMIT [--rounds 2] [--events 10] [--out FILE]

Each commit is checked out into a temporary git worktree and measured by its own sweep benchmark
(``bench_throughput``: 10 test events x 15 four-follower scenarios per controller, one worker) in a fresh
process started from a script that imports the commit's ``akhcfs_sumo.cli`` first, as the ``akhcfs`` console
script does (so spawned workers pay the same start-up as a user's). The commits alternate for ``--rounds``
rounds; the best round per commit and controller is reported (the least disturbed by other load).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = ("cacc", "td3", "hcfs", "akhcfs")
ENTRY = '''
import json, sys
import akhcfs_sumo.cli  # what the akhcfs console script imports (spawned workers re-run this file)
if __name__ == "__main__":
    try:
        from akhcfs_sumo.bench.sweep import bench_throughput
    except ImportError:  # before the bench package existed
        from akhcfs_sumo.bench_sweep import bench_throughput
    print("RESULT " + json.dumps(bench_throughput(tuple(sys.argv[2].split(",")), n_events=int(sys.argv[1]))))
'''


def measure(tree: Path, events: int) -> dict[str, dict[str, float]]:
    """One bench_throughput run of the code in ``tree``."""
    entry = tree / "_bench_entry.py"
    entry.write_text(ENTRY)
    env = {**os.environ, "PYTHONPATH": str(tree / "src")}
    out = subprocess.run([sys.executable, str(entry), str(events), ",".join(CONTROLLERS)], cwd=tree, env=env,
                         capture_output=True, text=True, check=True).stdout
    line = next(ln for ln in out.splitlines() if ln.startswith("RESULT "))
    res = json.loads(line[len("RESULT "):])
    return {c: res[c] for c in CONTROLLERS if isinstance(res.get(c), dict) and "runs" in res[c]}


def main() -> int:
    """Measure both commits and print (and optionally write) the comparison table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--events", type=int, default=10)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    best: dict[str, dict[str, dict[str, float]]] = {"old": {}, "new": {}}
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for tag, commit in (("old", a.old), ("new", a.new)):
            trees[tag] = Path(tmp) / tag
            subprocess.run(["git", "worktree", "add", "--detach", str(trees[tag]), commit], cwd=ROOT, check=True,
                           capture_output=True)
        try:
            for r in range(a.rounds):
                for tag in ("old", "new") if r % 2 == 0 else ("new", "old"):
                    for c, v in measure(trees[tag], a.events).items():
                        cur = best[tag].get(c)
                        if cur is None or v["steps_per_s_per_core"] > cur["steps_per_s_per_core"]:
                            best[tag][c] = v
                    print(f"round {r + 1} {tag} done", file=sys.stderr)
        finally:
            for t in trees.values():
                subprocess.run(["git", "worktree", "remove", "--force", str(t)], cwd=ROOT, capture_output=True)
    rows = ["| controller | old sim-steps/s per core | new | new/old | old runs/min (end to end) | new | new/old |",
            "|---|---|---|---|---|---|---|"]
    for c in CONTROLLERS:
        o, n = best["old"].get(c), best["new"].get(c)
        if not (o and n):
            continue
        rows.append(f"| {c} | {o['steps_per_s_per_core']:,.0f} | {n['steps_per_s_per_core']:,.0f} | "
                    f"{n['steps_per_s_per_core'] / o['steps_per_s_per_core']:.3f} | {o['runs_per_min']:,.1f} | "
                    f"{n['runs_per_min']:,.1f} | {n['runs_per_min'] / o['runs_per_min']:.3f} |")
    text = (f"Sweep throughput, old {a.old} vs new {a.new}, best of {a.rounds} alternating rounds, "
            f"{a.events} test events x 15 scenarios per controller, one worker.\n\n" + "\n".join(rows) + "\n")
    print(text)
    if a.out:
        Path(a.out).write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
