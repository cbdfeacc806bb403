"""Every Python example in docs/ runs as printed (each in a fresh interpreter, in a scratch folder)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from akhcfs_sumo.paths import REPO_ROOT
from test_cli import ngsim_frame

BLOCKS = [(md.name, i, code) for md in sorted((REPO_ROOT / "docs").glob("*.md"))
          for i, code in enumerate(re.findall(r"```python\n(.*?)```", md.read_text(), re.S))]

AFTER = {  # checks appended to an example
    "adding_a_controller.md": """
from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers import make_controller
from akhcfs_sumo.data.events import load_catalogue
from akhcfs_sumo.paths import DEFAULT_CATALOGUE
from akhcfs_sumo.controllers import available
from akhcfs_sumo.sim.backend import make_backend
from akhcfs_sumo.sim.run import run_event
cfg = Config()
assert "my_acc" in available()
res = run_event(load_catalogue(DEFAULT_CATALOGUE).subset("test")[0], "HAAA", make_controller("my_acc", cfg), cfg,
                backend=make_backend("model", cfg))
assert res.steps > 100
print("my_acc ran", res.steps, "steps")
# its batched form: the example's own decider, and whole runs batched are the runs alone, bit for bit
import numpy as np
from akhcfs_sumo.sim.batch import Job, run_batch
assert type(make_controller("my_acc", cfg).batch_decider(3, 5, 5.0, 0.1)).__name__ == "MyACCDecider"
ev = load_catalogue(DEFAULT_CATALOGUE).subset("test")[0]
batched = list(run_batch([Job(ev, sc, 0, 150) for sc in ("HAAA", "AAAA", "AHAH")],
                         lambda j: make_controller("my_acc", cfg), cfg, slots=3))
sumo = make_backend("sumo", cfg)  # one SUMO per process: after the batch
for job, r in batched:
    alone = run_event(ev, job.scenario, make_controller("my_acc", cfg), cfg, backend=sumo, max_steps=150)
    assert r.steps == alone.steps == 150
    assert all(np.array_equal(getattr(alone.trace, f), getattr(r.trace, f), equal_nan=True) for f in "xvau")
""",
}


def test_docs_have_python_examples():
    assert {name for name, _, _ in BLOCKS} >= {"adding_a_controller.md", "gymnasium.md", "td3.md", "us101.md"}


@pytest.mark.slow
@pytest.mark.parametrize("name,i,code", BLOCKS, ids=[f"{n}:{i}" for n, i, _ in BLOCKS])
def test_docs_python_example_runs(name, i, code, tmp_path: Path):
    if name == "us101.md":  # a small file in the original NGSIM format stands in for the US-101 file
        ngsim_frame(seconds=45.0).to_csv(tmp_path / "trajectories-0750am-0805am.txt", index=False)
    script = tmp_path / "example.py"
    script.write_text(code + AFTER.get(name, ""))
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (name, proc.stderr[-2000:])
