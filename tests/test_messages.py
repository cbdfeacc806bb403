"""Confusing inputs get one clear line (issue 12's list): where a YAML file is broken and why, screenshot formats."""

from __future__ import annotations

from pathlib import Path

import pytest

from akhcfs_sumo.cli import main


def one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = main(argv)
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("akhcfs: error:"), (code, lines)
    return lines[0]


def test_yaml_with_a_tab_names_line_column_and_the_rule(tmp_path: Path, capsys):
    cfg = tmp_path / "tab.yaml"
    cfg.write_text("sim:\n\tdt: 0.1\n")
    line = one_error_line(capsys, ["experiment", "--config", str(cfg), "--events", "1", "--out", str(tmp_path / "o")])
    assert "line 2, column 1" in line and "tabs are not allowed" in line and str(cfg) in line
    assert not (tmp_path / "o").exists()


def test_broken_yaml_names_line_and_column(tmp_path: Path, capsys):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("reward:\n  x_max: [80, 90\n")
    line = one_error_line(capsys, ["experiment", "--config", str(cfg), "--events", "1", "--out", str(tmp_path / "o")])
    assert "not valid YAML at line 3, column 1" in line and "expected ','" in line


@pytest.mark.parametrize("name", ["shot.txt", "shot", "shot.svgz"])
def test_screenshot_needs_an_image_extension_before_sumo_starts(tmp_path: Path, capsys, name):
    line = one_error_line(capsys, ["gui", "--steps", "2", "--screenshot", str(tmp_path / name)])
    assert "--screenshot" in line and ".png" in line
    assert not (tmp_path / name).exists()
