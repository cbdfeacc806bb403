"""``akhcfs bench`` runs to its end in every mode (issue 13): the quick mode end to end, RESULTS.md over what was
measured (the quick mode's memory checkpoints included), a missing optional extra stops the run before anything
runs with one line naming the package and the fix, ``skip_sb3`` leaves that comparison out, and a measurement that
fails is recorded and makes the exit status 1. Everything is written under ``tmp_path``.
"""

from __future__ import annotations

import copy
import json
import sys
from pathlib import Path
from typing import Any

import pytest

import akhcfs_sumo.bench.run as bench_run
from akhcfs_sumo.bench import render_markdown
from akhcfs_sumo.bench.first_use import FIRST_USE_TARGETS, timed_child, tree_rss_mb
from akhcfs_sumo.bench.td3 import SB3_MODULE, require_sb3
from akhcfs_sumo.cli import build_parser, main
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import REPO_ROOT

SECTIONS = ("## Co-simulation throughput", "## Controllers in the co-simulation", "## AK-HCFS decision latency",
            "## TD3 training throughput vs Stable-Baselines3", "## Sweep throughput", "Parallel efficiency",
            "Projected paper-scale evaluation", "Memory per worker")
"""What RESULTS.md holds after a full or quick run (headings and the sweep's sentences)."""

MEASURED = ("first_use", "cosim_vs_floor", "controllers", "akhcfs_latency", "td3_vs_sb3", "sweep")
"""The sections of results.json, one per benchmark."""


def saved() -> dict[str, Any]:
    """The committed full benchmark result (benchmarks/results.json), read only."""
    res: dict[str, Any] = json.loads((REPO_ROOT / "benchmarks" / "results.json").read_text())
    return res


def quick_like(int_keys: bool) -> dict[str, Any]:
    """The committed result reshaped to the quick mode's sizes: memory checkpoints at 100 and 150 runs."""
    res = copy.deepcopy(saved())
    res["quick"] = True
    mem = res["sweep"]["memory"]
    mem["runs"] = 150
    at = {100: {"runs": 100, "peak_rss_mb": 730.8, "rss_mb": 341.9},
          150: {"runs": 150, "peak_rss_mb": 730.8, "rss_mb": 342.0}}
    mem["at"] = at if int_keys else {str(k): v for k, v in at.items()}
    return res


def sb3_missing(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``import stable_baselines3`` fail in this process, as without the sb3 extra."""
    monkeypatch.setitem(sys.modules, SB3_MODULE, None)


def canned(monkeypatch: pytest.MonkeyPatch, td3: dict[str, Any] | None = None) -> list[str]:
    """Replace every benchmark by the committed result's section (fast); the names of those called, in order."""
    res, calls = saved(), []

    def fake(name: str, value: Any) -> Any:
        def f(*args: Any, **kwargs: Any) -> Any:
            calls.append(name)
            return copy.deepcopy(value)
        return f

    first_use = {"targets": dict(FIRST_USE_TARGETS), "commands": {"experiment": {
        "command": "akhcfs experiment ...", "cold": {"wall_s": 24.0, "peak_rss_mb": 740.0, "peak_tree_rss_mb": 738.0},
        "warm": {"wall_s": 5.0, "peak_rss_mb": 610.0, "peak_tree_rss_mb": 606.0}, "compile_s": 19.0}}}
    monkeypatch.setattr(bench_run, "bench_first_use", fake("first_use", first_use))
    for attr, key in (("bench_cosim_vs_floor", "cosim_vs_floor"), ("bench_controllers", "controllers"),
                      ("bench_akhcfs_latency", "akhcfs_latency"), ("run_all", "sweep")):
        monkeypatch.setattr(bench_run, attr, fake(key, res[key]))
    monkeypatch.setattr(bench_run, "bench_td3_vs_sb3", fake("td3_vs_sb3", res["td3_vs_sb3"] if td3 is None else td3))
    return calls


@pytest.mark.parametrize("int_keys", [True, False], ids=["live", "reloaded"])
def test_quick_mode_memory_checkpoints_render(int_keys: bool) -> None:
    """The quick mode measures memory at 100 and 150 runs (not 1000): rendered as measured (was KeyError '1000')."""
    text = render_markdown(quick_like(int_keys))
    assert "RSS 341.9 MB at 100 runs, 342.0 MB at 150 runs; peak 730.8 / 730.8 MB" in text
    assert "1000 runs" not in text and "Quick run" in text
    assert all(s in text for s in SECTIONS)
    assert render_markdown(quick_like(not int_keys)) == text


def test_render_shows_only_what_was_measured() -> None:
    res = saved()
    for key in ("controllers", "akhcfs_latency", "td3_vs_sb3"):
        del res[key]
    res["skipped"] = {"td3_vs_sb3": "skipped on request (skip_sb3)"}
    text = render_markdown(res)
    assert "## Controllers" not in text and "## AK-HCFS" not in text and "Memory per worker" in text
    assert "## TD3 training throughput vs Stable-Baselines3\n\nNot measured: skipped on request" in text


def test_missing_sb3_stops_the_bench_before_anything_runs(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    sb3_missing(monkeypatch)
    calls = canned(monkeypatch)
    out = tmp_path / "bench"
    code = main(["bench", "--quick", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, (code, err)
    line = err[0]
    assert line.startswith("akhcfs: error:") and "Traceback" not in line
    assert "stable-baselines3" in line and "sb3 extra" in line
    assert "`make bench`" in line and ".extras" in line and "pip install -e '.[sb3]'" in line
    has_skip = "skip_sb3" in vars(build_parser().parse_args(["bench"]))
    assert ("--skip-sb3" in line) == has_skip  # named only where the parser has the option
    assert calls == [] and not out.exists()


def test_missing_sb3_message_names_the_way_to_skip(monkeypatch: pytest.MonkeyPatch) -> None:
    sb3_missing(monkeypatch)
    with pytest.raises(UserError, match=r"pass --skip-sb3 to run the other benchmarks without it$") as exc:
        require_sb3("--skip-sb3")
    assert "\n" not in str(exc.value) and "nothing was run" in str(exc.value)


def test_skip_sb3_runs_the_other_benchmarks(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    sb3_missing(monkeypatch)
    calls = canned(monkeypatch)
    assert bench_run.main(quick=True, out_dir=tmp_path, skip_sb3=True) == 0
    assert calls == ["first_use", "cosim_vs_floor", "controllers", "akhcfs_latency", "sweep"]
    res = json.loads((tmp_path / "results.json").read_text())
    assert "td3_vs_sb3" not in res and res["skipped"] == {"td3_vs_sb3": "skipped on request (skip_sb3)"}
    md = (tmp_path / "RESULTS.md").read_text()
    assert "Not measured: skipped on request (skip_sb3)." in md and "Memory per worker" in md
    assert capsys.readouterr().err == ""


def test_a_failed_measurement_is_recorded_and_exits_1(monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    canned(monkeypatch, td3={"Pendulum-v1": {"error": "RuntimeError: worker speed_sb3 failed"}})
    monkeypatch.setattr(bench_run, "require_sb3", lambda skip_hint=None: None)
    assert bench_run.main(quick=True, out_dir=tmp_path) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "1 measurement(s) failed" in err[0] and "Pendulum-v1" in err[0]
    assert "| Pendulum-v1 | error: RuntimeError: worker speed_sb3 failed |" in (tmp_path / "RESULTS.md").read_text()
    assert json.loads((tmp_path / "results.json").read_text())["td3_vs_sb3"]["Pendulum-v1"]["error"]


@pytest.mark.slow
def test_quick_bench_runs_to_its_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``akhcfs bench --quick --out DIR``: every benchmark on small task lists (about a minute on two cores)."""
    pytest.importorskip(SB3_MODULE, reason="the TD3 vs SB3 comparison needs the sb3 extra (make test installs it)")
    out = tmp_path / "bench"
    assert main(["bench", "--quick", "--out", str(out)]) == 0
    capsys.readouterr()
    res = json.loads((out / "results.json").read_text())
    assert res["quick"] is True and all(k in res for k in MEASURED)
    assert all("error" not in r for r in res["td3_vs_sb3"].values()), res["td3_vs_sb3"]
    assert sorted(int(k) for k in res["sweep"]["memory"]["at"]) == [100, 150]
    md = (out / "RESULTS.md").read_text()
    assert all(s in md for s in SECTIONS) and "Quick run" in md and "## First use" in md
    cold = res["first_use"]["commands"]["experiment"]["cold"]
    assert cold["wall_s"] > 0 and cold["peak_rss_mb"] > 100  # a real child process: python, numba, libsumo loaded
    assert md == render_markdown(res)
    assert sorted(p.name for p in out.iterdir()) == ["RESULTS.md", "results.json"]


def test_first_use_measures_a_child_and_its_children(tmp_path: Path) -> None:
    """The wall time and peak memory of a child that holds 300 MB in a grandchild while it holds 100 MB itself."""
    code = ("import subprocess, sys, time; a = bytearray(100 * 2**20); a[::4096] = b'x' * len(a[::4096]); "
            "subprocess.run([sys.executable, '-c', \"b = bytearray(300 * 2**20); b[::4096] = b'y' * len(b[::4096]); "
            "import time; time.sleep(1.0)\"], check=True)")
    r = timed_child([sys.executable, "-c", code], {})
    assert r["wall_s"] >= 1.0
    assert 300 <= r["peak_rss_mb"] < 400  # the largest process: the grandchild
    assert r["peak_tree_rss_mb"] is None or r["peak_tree_rss_mb"] >= 400  # both at once


def test_first_use_names_a_failing_command() -> None:
    with pytest.raises(UserError, match=r"exited with 3: boom"):
        timed_child([sys.executable, "-c", "import sys; print('boom', file=sys.stderr); sys.exit(3)"], {})


def test_tree_rss_of_no_process_is_zero() -> None:
    assert tree_rss_mb(2**22 + 12345) in (0.0, None)
