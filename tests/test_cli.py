"""The command line: help on every subcommand, the main job, and bad input -> one line, exit 2, nothing written."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from akhcfs_sumo.cli import COMMANDS, SWEEP_BACKENDS, Command, build_parser, load_command, main
from akhcfs_sumo.sweep import BACKENDS

FT = 0.3048
NGSIM_COLS = ["Vehicle_ID", "Frame_ID", "Total_Frames", "Global_Time", "Local_X", "Local_Y", "Global_X", "Global_Y",
              "v_Length", "v_Width", "v_Class", "v_Vel", "v_Acc", "Lane_ID", "Preceding", "Following",
              "Space_Headway", "Time_Headway"]


def ngsim_frame(seconds: float = 30.0, speed_ms: float = 10.0, unit: float = 1.0 / FT) -> pd.DataFrame:
    """A leader (id 1) and its follower (id 2) in lane 2, in NGSIM units (feet) unless ``unit`` says otherwise."""
    n = round(seconds * 10)
    frames = np.arange(100, 100 + n)
    t = np.arange(n) * 0.1
    v_l = speed_ms + 1.5 * np.sin(t / 3.0)
    y_l = 60.0 + np.concatenate([[0.0], np.cumsum(v_l[:-1] * 0.1)])
    v_f = np.full(n, speed_ms)
    y_f = y_l - 20.0
    rows = []
    for vid, y, v, prec, fol in ((1, y_l, v_l, 0, 2), (2, y_f, v_f, 1, 0)):
        for k in range(n):
            rows.append([vid, frames[k], n, 1113433200000 + 100 * frames[k], 6.0 * unit, y[k] * unit, 0.0, 0.0,
                         4.6 * unit, 1.8 * unit, 2, v[k] * unit, 0.0, 2, prec, fol,
                         (20.0 * unit if prec else 0.0), 2.0 if prec else 0.0])
    return pd.DataFrame(rows, columns=NGSIM_COLS)


def write(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False)
    return path


def run_cli(argv, capsys):
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def test_every_subcommand_has_help(capsys):
    parser = build_parser()
    for cmd in (["experiment"], ["gui"], ["data"], ["data", "build"], ["data", "info"], ["scenarios"], ["bench"]):
        with pytest.raises(SystemExit) as e:
            parser.parse_args([*cmd, "--help"])
        assert e.value.code == 0
        assert "usage: akhcfs" in capsys.readouterr().out


HEAVY = ("torch", "pandas", "matplotlib", "gymnasium", "tensorboard", "numba", "numpy", "scipy", "libsumo")


def test_the_parser_imports_no_command_and_nothing_heavy():
    # `akhcfs --help`, every bad-input error and every spawned sweep worker (which re-runs the console script)
    # import akhcfs_sumo.cli: it loads a command's module only when that command runs (COMMANDS)
    code = ("import sys, akhcfs_sumo.cli as c; c.build_parser().parse_args(['evaluate', '--workers', '3']); "
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules)); "
            "print(sorted(m for m in sys.modules if m.startswith('akhcfs_sumo.cli.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.splitlines() == ["[]", "[]"]


def test_every_command_is_in_the_table_and_loads():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "cmd")
    assert set(sub.choices or ()) == set(COMMANDS)
    for name, target in COMMANDS.items():
        module, _, func = target.partition(":")
        assert callable(load_command(name)) and load_command(name) is getattr(importlib.import_module(module), func)
    assert isinstance(parser.parse_args(["scenarios"]).func, Command)
    assert SWEEP_BACKENDS == BACKENDS  # the parser's copy of the sweep's backends
    from akhcfs_sumo.cli import BATCH_SLOTS
    from akhcfs_sumo.sim.batch import DEFAULT_SLOTS

    assert BATCH_SLOTS == DEFAULT_SLOTS  # the parser's copy of the batch default
    with pytest.raises(KeyError):
        Command("nope")


def test_experiment_on_shipped_data_writes_table_and_provenance(tmp_path, capsys):
    out = tmp_path / "res"
    code, stdout, _ = run_cli(["experiment", "--scenario", "HAAA", "--controller", "cacc", "--events", "3",
                               "--out", str(out), "--no-progress"], capsys)
    assert code == 0
    df = pd.read_csv(out / "results.csv")
    assert len(df) == 3 * 4 and set(df["follower"]) == {1, 2, 3, 4}
    assert list(df["kind"].iloc[:4]) == ["H", "A", "A", "A"]
    rec = json.loads((out / "run.json").read_text())
    assert rec["seed"] == 0 and rec["data_version"] and rec["code_version"] and rec["config"]["cacc"]["kp"] == 0.45
    assert "collisions" in stdout and (out / "summary.md").is_file()
    # a rerun resumes: nothing is simulated again and the table is identical
    code, _, _ = run_cli(["experiment", "--scenario", "HAAA", "--events", "3", "--out", str(out), "--no-progress"],
                         capsys)
    assert code == 0
    assert json.loads((out / "run.json").read_text())["n_resumed"] == 3
    pd.testing.assert_frame_equal(pd.read_csv(out / "results.csv"), df)


def test_same_seed_same_results(tmp_path, capsys):
    tables = []
    for name in ("a", "b"):
        out = tmp_path / name
        assert run_cli(["experiment", "--scenario", "AHAA", "--events", "2", "--out", str(out), "--no-progress"],
                       capsys)[0] == 0
        tables.append(pd.read_csv(out / "results.csv").drop(columns=["wall_s"]))
    pd.testing.assert_frame_equal(*tables)


def _bad_inputs(tmp_path: Path) -> dict[str, tuple[list[str], str]]:
    good = ngsim_frame()
    cases: dict[str, tuple[list[str], str]] = {}
    cases["missing column"] = (["--data", str(write(good.drop(columns=["v_Vel"]), tmp_path / "nocol.csv"))],
                               "v_vel")
    nan = good.copy()
    nan.loc[5:20, "v_Vel"] = np.nan
    cases["NaN speeds"] = (["--data", str(write(nan, tmp_path / "nan.csv"))], "nan")
    nonmono = good.copy()
    nonmono.loc[10, "Frame_ID"] = nonmono.loc[3, "Frame_ID"]
    cases["non-monotone frames"] = (["--data", str(write(nonmono, tmp_path / "nonmono.csv"))], "frame")
    metres = ngsim_frame(unit=1.0)
    cases["metres as feet"] = (["--data", str(write(metres, tmp_path / "metres.csv"))], "feet|metre")
    yml = tmp_path / "bad.yaml"
    yml.write_text("reward:\n  x_maxx: 1\n")
    cases["unknown yaml key"] = (["--config", str(yml)], "reward.x_maxx")
    yml2 = tmp_path / "bad2.yaml"
    yml2.write_text("sim:\n  dt: fast\n")
    cases["wrong type"] = (["--config", str(yml2)], "sim.dt")
    cases["override unknown key"] = (["--set", "cacc.kq=1"], "cacc.kq")
    cases["scenario HXAA"] = (["--scenario", "HXAA"], "HXAA")
    cases["scenario HHHH"] = (["--scenario", "HHHH"], "HHHH")
    cases["unknown controller"] = (["--controller", "pid"], "pid")
    cases["missing data path"] = (["--data", str(tmp_path / "nope.csv")], "nope.csv")
    cases["unknown event id"] = (["--event-id", "no:such:event"], "no:such:event")
    long = pd.DataFrame({"event_id": "long:1", "t": np.arange(2000) * 0.1, "x": np.arange(2000) * 3.0,
                         "v": np.full(2000, 30.0)})
    cases["road too short"] = (["--data", str(write(long, tmp_path / "long.csv")), "--split", "all"], "road")
    return cases


def test_bad_inputs_one_line_exit_2_nothing_written(tmp_path, capsys):
    cases = _bad_inputs(tmp_path)
    assert len(cases) >= 13
    for name, (args, pattern) in cases.items():
        out = tmp_path / f"out_{name.replace(' ', '_')}"
        code, _, err = run_cli(["experiment", "--out", str(out), "--no-progress", *args], capsys)
        assert code == 2, (name, err)
        lines = [ln for ln in err.strip().splitlines() if ln]
        assert len(lines) == 1 and lines[0].startswith("akhcfs: error:"), (name, err)
        import re

        assert re.search(pattern, lines[0], re.I), (name, lines[0])
        assert not out.exists() or not any(out.rglob("*")), (name, list(out.rglob("*")))


def test_bad_policy_file_exit_2_nothing_written(tmp_path, capsys, monkeypatch):
    from akhcfs_sumo.controllers.td3 import DEFAULT_POLICY

    cases = {}
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"\x80\x02garbage" * 10)
    cases["corrupt"] = (corrupt, "not a readable")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(DEFAULT_POLICY.read_bytes()[:300])
    cases["truncated"] = (truncated, "not a readable")
    renamed = tmp_path / "notes.pt"
    renamed.write_text("plain text renamed to .pt")
    cases["text renamed .pt"] = (renamed, "not a readable")
    from akhcfs_sumo.agents.td3 import TD3Agent, TD3Config
    from akhcfs_sumo.policy import save_policy

    actor = TD3Agent(5, 1, -3.0, 3.0, TD3Config(actor_hidden=(64, 64))).export_actor_numpy()
    other = save_policy(tmp_path / "other.pt", list(actor.weights), list(actor.biases), "tanh", -3.0, 3.0, {})
    cases["other network size"] = (other, r"hidden layers \[64, 64\].*expects \[32, 16\]")
    for name, (path, pattern) in cases.items():
        for controller in ("td3", "akhcfs"):
            monkeypatch.setenv("AKHCFS_TD3_POLICY", str(path))
            out = tmp_path / f"o_{controller}_{name.replace(' ', '_')}"
            code, _, err = run_cli(["experiment", "--controller", controller, "--events", "1", "--out", str(out),
                                    "--no-progress"], capsys)
            import re

            assert code == 2, (name, controller, err)
            assert str(path) in err and re.search(pattern, err), (name, err)
            assert not out.exists() or not any(out.rglob("*.csv")), name


def test_scenarios_data_info_and_compare_commands(tmp_path, capsys):
    assert main(["scenarios"]) == 0
    assert capsys.readouterr().out.split() == [
        "HHHA", "HHAH", "HHAA", "HAHH", "HAHA", "HAAH", "HAAA", "AHHH", "AHHA", "AHAH", "AHAA", "AAHH", "AAHA", "AAAH",
        "AAAA"]
    assert main(["data", "info"]) == 0
    out = capsys.readouterr().out
    assert "475 events" in out and "test: 143" in out and "train: 332" in out
    for c in ("cacc", "td3"):
        assert main(["experiment", "--controller", c, "--scenario", "HAAA,AAAA", "--events", "2", "--out",
                     str(tmp_path / c), "--no-progress"]) == 0
    capsys.readouterr()
    md = tmp_path / "cmp.md"
    assert main(["compare", str(tmp_path / "cacc"), str(tmp_path / "td3"), "--out", str(md)]) == 0
    rows = [ln for ln in md.read_text().splitlines() if ln.startswith("| cacc") or ln.startswith("| td3")]
    assert len(rows) == 2 and all("| 4 | 2 | 4 |" in r for r in rows)  # 4 followers, 2 scenarios, 4 runs


def test_bench_report_renders_live_and_reloaded_results():
    """RESULTS.md renders from a live result (int keys) and from results.json (str keys) alike."""
    import json

    from akhcfs_sumo.bench import render_markdown
    from akhcfs_sumo.paths import REPO_ROOT

    saved = json.loads((REPO_ROOT / "benchmarks" / "results.json").read_text())
    text = render_markdown(saved)
    live = json.loads(json.dumps(saved))
    live["sweep"]["memory"]["at"] = {int(k): v for k, v in live["sweep"]["memory"]["at"].items()}
    assert render_markdown(live) == text
    assert "ratio" in text and "Parallel efficiency" in text and "p99" in text
