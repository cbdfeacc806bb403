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


def test_data_without_a_split_says_all_events_run(tmp_path: Path, capsys):
    """A per-event CSV has no train/test split: the default --split test runs all events and says so."""
    import json

    rows = ["event_id,t,x,v"] + [f"mine:1,{k * 0.1:.1f},{k * 1.0:.1f},10" for k in range(300)]
    data = tmp_path / "events.csv"
    data.write_text("\n".join(rows) + "\n")
    out = tmp_path / "o"
    assert main(["experiment", "--data", str(data), "--events", "1", "--out", str(out), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert f"note: {data} has no train/test split, so all 1 events run" in err
    assert json.loads((out / "run.json").read_text())["split"] == "all"


@pytest.mark.parametrize(("controller", "option", "expect"), [
    ("cacc", "kp=-3", r"unknown option\(s\) kp \(it takes no options\); kp is a config key: --set cacc\.kp=\.\.\."),
    ("hcfs", "betta=0.3", r"unknown option\(s\) betta \(it takes rl, beta, policy_path\)"),
    ("td3", "polcy_path=x.pt", r"unknown option\(s\) polcy_path \(it takes policy_path\)"),
    ("akhcfs", "horizonx=3", r"unknown config key 'akhcfs\.horizonx' \(allowed in 'akhcfs': \[.*'horizon'"),
])
def test_unknown_controller_option_lists_the_valid_ones(tmp_path: Path, capsys, controller, option, expect):
    import re

    line = one_error_line(capsys, ["experiment", "--controller", controller, "--controller-set", option,
                                   "--events", "1", "--out", str(tmp_path / "o")])
    assert re.search(expect, line), line
    assert "TypeError" not in line and "__init__" not in line


def test_user_event_ids_never_pass_for_built_in_stress_events(tmp_path: Path, capsys):
    rows = ["event_id,t,x,v"] + [f"stress:mine,{k * 0.1:.1f},{k * 1.0:.1f},10" for k in range(300)]
    data = tmp_path / "events.csv"
    data.write_text("\n".join(rows) + "\n")
    line = one_error_line(capsys, ["experiment", "--data", str(data), "--events", "1", "--out", str(tmp_path / "o")])
    assert "'stress:mine'" in line and "reserved for the built-in stress events" in line


def test_terminal_says_how_many_runs_were_reused(tmp_path: Path, capsys):
    out = tmp_path / "o"
    argv = ["experiment", "--events", "2", "--out", str(out), "--no-progress"]
    assert main(argv) == 0
    assert "cacc: 2 runs in HAAA" in capsys.readouterr().out
    assert main(argv) == 0
    assert f"cacc: 2 runs (2 reused from {out}, 0 run now) in HAAA" in capsys.readouterr().out
