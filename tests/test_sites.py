"""The two-site comparison page: its numbers are the sweeps' own, with intervals around them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from akhcfs_sumo.paths import REPO_ROOT
from akhcfs_sumo.report.sites import compare_sites, site_rows

CONTROLLERS = ["td3", "hcfs", "akhcfs", "cacc"]


def _small_sweep(tmp: Path, name: str, collide_first: int) -> Path:
    """A sweep folder of 10 events x 15 scenarios x 4 controllers (made-up numbers), ``collide_first`` TD3 runs
    collided."""
    out = tmp / name
    out.mkdir()
    rng = np.random.default_rng(len(name))
    scenarios = [f"S{i}" for i in range(15)]
    runs, res = [], []
    for c in CONTROLLERS:
        for e in range(10):
            for sc in scenarios:
                runs.append({"controller": c, "scenario": sc, "event_id": f"ev{e}", "seed": 0, "collision": False,
                             "leader_mean_speed": 8.0 + e, "leader_max_speed": 12.0 + e, "n_steps_event": 300})
                for f, kind in enumerate("HAAA", start=1):
                    res.append({"controller": c, "scenario": sc, "event_id": f"ev{e}", "seed": 0, "follower": f,
                                "kind": kind, "mean_ttc": rng.uniform(1, 2.7) if rng.random() < 0.5 else np.nan,
                                "mean_abs_jerk": rng.uniform(0.2, 1.0), "mean_speed": rng.uniform(5, 15)})
    runs_df = pd.DataFrame(runs)
    runs_df.loc[runs_df.index[runs_df["controller"] == "td3"][:collide_first], "collision"] = True
    runs_df.to_csv(out / "runs.csv", index=False)
    pd.DataFrame(res).to_csv(out / "results.csv", index=False)
    (out / "sweep.json").write_text(json.dumps({"controllers": CONTROLLERS, "scenarios": scenarios,
                                                "data": {"data": "data/x", "data_version": "abc"},
                                                "code_version": "0123456789ab"}))
    return out


def test_site_numbers_come_from_the_runs(tmp_path: Path) -> None:
    a = _small_sweep(tmp_path, "a", 0)
    b = _small_sweep(tmp_path, "b", 7)
    ra, rb = site_rows(a), site_rows(b)
    assert ra["events"] == rb["events"] == 10
    td3_a = next(r for r in ra["controllers"] if r["controller"] == "td3")
    td3_b = next(r for r in rb["controllers"] if r["controller"] == "td3")
    assert td3_a["runs"] == td3_b["runs"] == 150
    assert (td3_a["collisions"], td3_b["collisions"]) == (0, 7)
    assert td3_b["collisions_lo"] <= 7 <= td3_b["collisions_hi"]
    res = pd.read_csv(a / "results.csv")
    av = res[(res["controller"] == "cacc") & (res["kind"] == "A")]["mean_abs_jerk"]
    cacc = next(r for r in ra["controllers"] if r["controller"] == "cacc")
    assert abs(cacc["mean_abs_jerk"] - av.mean()) < 1e-12
    assert cacc["mean_abs_jerk_lo"] <= cacc["mean_abs_jerk"] <= cacc["mean_abs_jerk_hi"]
    text = compare_sites({"A": a, "B": b}, tmp_path / "out" / "sites.md")
    assert "| TD3 | 0 / 150 [0, 0] | 7 / 150 [" in text
    assert (tmp_path / "out" / "sites.md").read_text() == text


def test_sites_command_writes_the_page(tmp_path: Path, capsys) -> None:
    from akhcfs_sumo.cli import main
    from akhcfs_sumo.paths import RESULTS_DIR

    assert RESULTS_DIR.resolve() != (REPO_ROOT / "experiments" / "results").resolve()  # the suite's temp folder
    _small_sweep(RESULTS_DIR, "sites_a", 0)
    _small_sweep(RESULTS_DIR, "sites_b_us101", 3)
    out = tmp_path / "sites.md"
    assert main(["sites", "--names", "sites_a,sites_b_us101", "--out", str(out)]) == 0
    text = out.read_text()
    assert "| TD3 | 0 / 150 [0, 0] | 3 / 150 [" in text and "US-101" in text
    assert main(["sites", "--names", "sites_a"]) == 2
    assert "at least two sweep names" in capsys.readouterr().err


def test_three_sites_by_default(tmp_path: Path, capsys, monkeypatch) -> None:
    import akhcfs_sumo.cli.report as cli_report
    from akhcfs_sumo.cli import SITE_SWEEPS, main
    from akhcfs_sumo.report.sites import site_labels

    assert site_labels(SITE_SWEEPS) == dict(zip(SITE_SWEEPS, ("I-80", "US-101", "OpenACC"), strict=True))
    monkeypatch.setattr(cli_report, "RESULTS_DIR", tmp_path)
    _small_sweep(tmp_path, "evaluation", 0)
    _small_sweep(tmp_path, "evaluation_us101", 2)
    assert main(["sites"]) == 0  # the OpenACC evaluation not run yet: left out with a note
    assert "evaluation_openacc has no sweep yet (make evaluate DATA=openacc STRESS=0)" in capsys.readouterr().err
    assert (tmp_path / "sites.md").read_text().startswith("# Two sites: I-80 and US-101\n")
    _small_sweep(tmp_path, "evaluation_openacc", 5)
    assert main(["sites"]) == 0
    text = (tmp_path / "sites.md").read_text()
    assert text.startswith("# Three sites: I-80, US-101 and OpenACC\n")
    assert "| TD3 | 0 / 150 [0, 0] | 2 / 150 [" in text and "| 5 / 150 [" in text
    shutil.rmtree(tmp_path / "evaluation_us101")
    shutil.rmtree(tmp_path / "evaluation_openacc")
    assert main(["sites"]) == 2
    assert "only 1 of the site evaluations" in capsys.readouterr().err
