"""Atomic writes: the folder is created, a failed write leaves the old file and no temporary file, numpy in JSON."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from akhcfs_sumo.io import atomic_write_bytes, atomic_write_json, atomic_write_text, json_text


def test_writes_create_the_folder_and_replace_the_file(tmp_path: Path):
    p = tmp_path / "a" / "b" / "x.txt"
    atomic_write_text(p, "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two" and [q.name for q in p.parent.iterdir()] == ["x.txt"]


def test_a_failed_write_keeps_the_old_file_and_no_temp(tmp_path: Path, monkeypatch):
    p = tmp_path / "x.bin"
    atomic_write_bytes(p, b"old")

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("akhcfs_sumo.io.os.replace", boom)
    with pytest.raises(OSError, match="No space"):
        atomic_write_bytes(p, b"new")
    assert p.read_bytes() == b"old" and [q.name for q in tmp_path.iterdir()] == ["x.bin"]


def test_json_of_numpy_and_paths(tmp_path: Path):
    data = {"a": np.float64(1.5), "b": np.arange(3), "c": np.int32(7), "d": Path("/x"), "e": float("nan")}
    text = json_text(data)
    assert text.endswith("}\n") and json_text(data, pretty=False).count("\n") == 0
    atomic_write_json(tmp_path / "d.json", data)
    back = json.loads((tmp_path / "d.json").read_text())
    assert back["a"] == 1.5 and back["b"] == [0, 1, 2] and back["c"] == 7 and back["d"] == "/x"
