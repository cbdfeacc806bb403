"""Safety of loaded files: safe YAML only, no unpickling of checkpoints, no shell strings, contained outputs."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from akhcfs_sumo.paths import REPO_ROOT

SOURCES = sorted((REPO_ROOT / "src").rglob("*.py")) + sorted((REPO_ROOT / "benchmarks").glob("*.py"))


def code_lines():
    for p in SOURCES:
        for i, line in enumerate(p.read_text().splitlines(), 1):
            stripped = line.split("#", 1)[0]
            if stripped.strip() and not stripped.strip().startswith(('"', "'", "``")):
                yield p, i, stripped


def test_yaml_only_safe_load():
    bad = [(p, i) for p, i, s in code_lines() if re.search(r"yaml\.(load|unsafe_load|full_load)\(", s)]
    assert not bad


def test_torch_load_always_weights_only():
    for p, i, s in code_lines():
        if "torch.load(" in s:
            assert "weights_only=True" in s, f"{p}:{i}"


def test_no_shell_strings_and_no_pickle():
    for p, i, s in code_lines():
        assert "shell=True" not in s and "os.system(" not in s and "os.popen(" not in s, f"{p}:{i}"
        assert not re.search(r"\bpickle\.loads?\(", s), f"{p}:{i}"
        if "allow_pickle=True" in s:  # only the opt-in reader of the GPL TransFollower files
            assert p.name == "sources.py", f"{p}:{i}"


def test_python_object_yaml_tag_is_refused(tmp_path: Path):
    from akhcfs_sumo.config import load_config
    from akhcfs_sumo.errors import ConfigError

    marker = tmp_path / "pwned"
    y = tmp_path / "evil.yaml"
    y.write_text(f"sim: !!python/object/apply:os.system ['touch {marker}']\n")
    with pytest.raises(ConfigError, match="YAML"):
        load_config(y)
    assert not marker.exists()


def test_pickled_checkpoint_is_refused(tmp_path: Path):
    """A .pt that would run code when unpickled is refused by weights_only loading, and the code never runs."""
    import pickle

    from akhcfs_sumo.controllers.td3 import Policy
    from akhcfs_sumo.errors import CheckpointError

    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            import os

            return (os.system, (f"touch {marker}",))

    p = tmp_path / "evil.pt"
    p.write_bytes(pickle.dumps({"format": "akhcfs_sumo.td3_policy", "x": Evil()}))
    with pytest.raises(CheckpointError):
        Policy(p)
    assert not marker.exists()


def test_run_record_names_stay_inside_the_output_folder():
    from akhcfs_sumo.sweep.tasks import run_key

    key = run_key("cacc", "HAAA", "../../../etc/passwd:evil/x", 0, "abc")
    assert "/" not in key and ".." not in key and "\\" not in key
