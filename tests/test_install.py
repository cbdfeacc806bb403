"""The built wheel, installed into a fresh virtual environment outside the checkout, runs an experiment.

Approach (offline, and nothing written outside temporary folders):

1. The source is a ``git clone`` of the checkout into a temporary folder, overlaid with the working tree (tracked and
   untracked, not ignored files), so the wheel is built from what is being tested, and the build hook's ``git
   describe`` sees the same commit and dirtiness; the build's ``build/`` and ``*.egg-info`` land in that folder.
2. ``pip wheel --no-deps --no-build-isolation --no-index`` builds the wheel with this venv's setuptools (the
   ``setup.py`` hook copies the resources listed in ``akhcfs_sumo/resources.py`` and writes ``_build_info.json``,
   and compiles the batch driver's C++ fast step where this venv has nanobind: the wheel holds it exactly then, the
   sdist its sources only).
3. ``python -m venv --without-pip`` makes an empty environment; this venv's pip installs the wheel into it
   (``pip --python <new> install --no-deps``). The dependencies (torch, SUMO, numba, ...) are reused, not
   downloaded: a ``.pth`` file in the new site-packages appends this venv's site-packages to ``sys.path``. A path
   line of a ``.pth`` only extends ``sys.path``: the ``.pth`` files *inside* the appended folder are not processed,
   so the editable install of the checkout (``__editable__.akhcfs_sumo-*.pth``, which adds ``<repo>/src``) has no
   effect, and the new site-packages comes first anyway. The test checks that ``akhcfs_sumo`` is imported from the
   new site-packages and that ``<repo>/src`` is not on ``sys.path``.
4. ``akhcfs experiment --scenario HAAA --controller cacc --events 2`` runs from a working folder outside the
   checkout, with HOME, TMPDIR, caches, numba's cache and Python's bytecode prefix pointed into the temporary
   folder; the results must appear under that folder, and the checkout's resource folders and results stay as
   they were. Its batched runs go through the installed fast step, or, without one, say in one stderr line that
   they run on the Python path.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from akhcfs_sumo.paths import REPO_ROOT

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

PKG = "akhcfs_sumo"
REQUIRED = {  # what a run needs, under akhcfs_sumo/_resources/
    "sumo_net/road.net.xml", "sumo_net/routes.rou.xml", "sumo_net/vtypes.add.xml", "sumo_net/platoon.sumocfg",
    "sumo_net/gui-settings.xml", "sumo_net/road.nod.xml", "sumo_net/road.edg.xml", "sumo_net/netconvert.netccfg",
    "sumo_net/roads.net.xml", "sumo_net/roads.rou.xml",
    "controllers/cacc.yaml", "controllers/td3.yaml", "controllers/akhcfs.yaml", "controllers/td3_policy.pt",
    "experiments/default.yaml",
    "data/catalogue/events.csv", "data/catalogue/leader.npz", "data/catalogue/split.csv",
    "data/catalogue/MANIFEST.json",
    "data/openacc/events.csv", "data/openacc/leader.npz", "data/openacc/split.csv", "data/openacc/MANIFEST.json",
    "data/openacc/reference.npz", "data/openacc/followers.csv",
}
FORBIDDEN = ("experiments/results", "td3_train_log.csv", "td3_train.json", "td3_learning_curve.png",
             "akhcfs_ablation.py", "sumo_net/probe.py", "__pycache__", ".pyc")
"""committed results, training logs and local files: in neither the wheel nor the sdist"""
WATCHED = ("sumo_net", "controllers", "experiments", "data/catalogue")
"""checkout folders whose files must not change while the installed package runs (src/ is checked for build
outputs only: other work may edit it meanwhile)"""


def _git(*args: str, cwd: Path = REPO_ROOT) -> str:
    """Output of a read-only git command (no optional locks: the checkout's index is not touched)."""
    return subprocess.run(["git", "--no-optional-locks", *args], cwd=cwd, capture_output=True, text=True,
                          check=True, timeout=120).stdout


def _snapshot(root: Path) -> dict[str, tuple[int, int]]:
    out = {}
    for folder in WATCHED:
        for p in (root / folder).rglob("*"):
            if p.is_file() and "__pycache__" not in p.parts:
                st = p.stat()
                out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def _sandbox_env(tmp: Path, venv: Path | None = None) -> dict[str, str]:
    """The environment of every Python subprocess: caches, HOME and bytecode inside ``tmp``, no AKHCFS_* override."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("AKHCFS_", "PIP_", "PYTHON", "VIRTUAL_ENV", "CONDA"))}
    for name in ("home", "tmp", "cache", "config", "mpl", "numba", "pycache"):
        (tmp / name).mkdir(exist_ok=True)
    env.update(HOME=str(tmp / "home"), TMPDIR=str(tmp / "tmp"), XDG_CACHE_HOME=str(tmp / "cache"),
               XDG_CONFIG_HOME=str(tmp / "config"), MPLCONFIGDIR=str(tmp / "mpl"),
               NUMBA_CACHE_DIR=str(tmp / "numba"), PYTHONPYCACHEPREFIX=str(tmp / "pycache"),
               PIP_DISABLE_PIP_VERSION_CHECK="1", PIP_NO_INPUT="1")
    if venv is not None:
        env["VIRTUAL_ENV"] = str(venv)
        env["PATH"] = f"{venv / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return env


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 600) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, check=False)
    assert proc.returncode == 0, f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stdout[-3000:]}\n" \
                                 f"{proc.stderr[-6000:]}"
    return proc


def _build_wheel(source: Path, dist: Path, tmp: Path) -> Path:
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index", "--no-cache-dir",
          "-q", "-w", str(dist), str(source)], cwd=tmp, env=_sandbox_env(tmp))
    wheels = sorted(dist.glob("akhcfs_sumo-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def build(tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    tmp = tmp_path_factory.mktemp("install")
    before = _snapshot(REPO_ROOT)
    src = tmp / "source"
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(REPO_ROOT), str(src)], check=True, timeout=300,
                   capture_output=True)
    for rel in filter(None, _git("ls-files", "-z", cwd=src).split("\0")):
        if not (REPO_ROOT / rel).is_file():  # deleted in the working tree (staged or not)
            (src / rel).unlink()
    for rel in filter(None, _git("ls-files", "-z", "--cached", "--others", "--exclude-standard").split("\0")):
        if (REPO_ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO_ROOT / rel, src / rel)
    wheel = _build_wheel(src, tmp / "dist", tmp)
    # the C++ fast step is built into the wheel where the building environment has nanobind (setup.py)
    probe = "import importlib.util as u; print(u.find_spec('nanobind') is not None)"
    fast = _run([sys.executable, "-c", probe], cwd=tmp, env=_sandbox_env(tmp)).stdout.strip() == "True"
    return {"tmp": tmp, "source": src, "wheel": wheel, "head": _git("rev-parse", "HEAD", cwd=src).strip(),
            "before": before, "fast_step": fast}


def _fast_step_in(names: list[str]) -> list[str]:
    return [n for n in names if n.startswith(f"{PKG}/sim/_fast_step") and n.endswith(".so")]


def _resources_in(names: list[str], prefix: str) -> dict[str, str]:
    return {n[len(prefix):]: n for n in names if n.startswith(prefix) and not n.endswith("/")}


def test_wheel_carries_the_resources_and_no_results(build):
    with zipfile.ZipFile(build["wheel"]) as z:
        names = z.namelist()
        res = _resources_in(names, f"{PKG}/_resources/")
        assert set(res) >= REQUIRED, sorted(REQUIRED - set(res))
        bad = [n for n in names if any(f in n for f in FORBIDDEN)]
        assert not bad, bad
        for rel, name in res.items():  # byte-identical copies of the repository folders
            assert z.read(name) == (build["source"] / rel).read_bytes(), rel
        suites = _resources_in(names, f"{PKG}/suite/")
        assert {n for n in suites if n.endswith(".json")} >= {"cf-v1.json"}, suites
        assert z.read(suites["cf-v1.json"]) == (build["source"] / "src" / PKG / "suite" / "cf-v1.json").read_bytes()
        info = json.loads(z.read(f"{PKG}/_build_info.json"))
        assert f"{PKG}/py.typed" in names and f"{PKG}/cli/__init__.py" in names
        assert len(_fast_step_in(names)) == int(build["fast_step"]), _fast_step_in(names)
    assert info["version"] == "0.1.0"
    assert info["git_commit"] == build["head"]
    assert info["git_describe"].startswith(build["head"][:12])


def test_sdist_hands_the_resources_and_the_version_to_its_wheel(build):
    tmp, src = build["tmp"], build["source"]
    _run([sys.executable, "setup.py", "-q", "sdist", "-d", str(tmp / "sdist")], cwd=src, env=_sandbox_env(tmp))
    (tarball,) = (tmp / "sdist").glob("akhcfs_sumo-*.tar.gz")
    with tarfile.open(tarball) as t:
        members = [m.name for m in t.getmembers()]
        assert not [n for n in members if any(f in n for f in FORBIDDEN)]
        inside = {n.split("/", 1)[-1] for n in members}
        assert {"csrc/fast_step.cpp", "csrc/nanobind_core.cpp", f"src/{PKG}/suite/cf-v1.json",
                "sumo_net/platoon.sumocfg", "controllers/td3_policy.pt", "experiments/default.yaml"} <= inside
        assert not [n for n in members if n.endswith(".so")]
        t.extractall(tmp / "unpacked", filter="data")
    (root,) = (tmp / "unpacked").iterdir()
    assert (root / "akhcfs_build_info.json").is_file() and not (root / ".git").exists()
    wheel = _build_wheel(root, tmp / "dist_from_sdist", tmp)
    with zipfile.ZipFile(wheel) as a, zipfile.ZipFile(build["wheel"]) as b:
        for prefix in (f"{PKG}/_resources/", f"{PKG}/suite/"):
            assert _resources_in(a.namelist(), prefix) == _resources_in(b.namelist(), prefix), prefix
        info_a, info_b = (json.loads(z.read(f"{PKG}/_build_info.json")) for z in (a, b))
        assert len(_fast_step_in(a.namelist())) == int(build["fast_step"])
    assert info_a == info_b and info_a["git_commit"] == build["head"]


PROBE = """
import json, sys, sysconfig
import akhcfs_sumo, akhcfs_sumo.paths as p, akhcfs_sumo.provenance as v
from akhcfs_sumo.suite import available_suites
print(json.dumps({"file": akhcfs_sumo.__file__, "purelib": sysconfig.get_paths()["purelib"], "path": sys.path,
                  "in_checkout": p.IN_CHECKOUT, "results": str(p.RESULTS_DIR), "code_version": v.code_version(),
                  "build": v.build_info(), "editable": [m for m in sys.modules if "editable" in m],
                  "dirs": [str(d) for d in (p.SUMO_NET_DIR, p.DEFAULT_CATALOGUE, p.CONTROLLERS_DIR,
                                            p.EXPERIMENTS_DIR, p.REPO_ROOT)],
                  "suite_dir": str(p.SUITE_DIR), "suites": sorted(available_suites())}))
"""


def test_installed_wheel_runs_an_experiment_outside_the_checkout(build):
    tmp: Path = build["tmp"]
    venv, work = tmp / "venv", tmp / "work"
    work.mkdir()
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp, env=_sandbox_env(tmp))
    py = venv / "bin" / "python"
    env = _sandbox_env(tmp, venv)
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "--no-index", "--no-cache-dir",
          "-q", str(build["wheel"])], cwd=tmp, env=env)
    purelib = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=work,
                        env=env).stdout.strip())
    deps = [p for p in dict.fromkeys(sys.path) if p.endswith(("site-packages", "dist-packages")) and Path(p).is_dir()]
    assert deps and str(REPO_ROOT / "src") not in deps
    (purelib / "zz_akhcfs_test_dependencies.pth").write_text("".join(f"{p}\n" for p in deps))

    got = json.loads(_run([str(py), "-c", PROBE], cwd=work, env=env).stdout)
    installed = purelib / PKG
    assert Path(got["file"]).parent == installed, got["file"]
    assert str(REPO_ROOT / "src") not in got["path"] and not got["editable"]
    assert got["in_checkout"] is False and got["results"] == "experiments/results"
    for d in got["dirs"]:
        assert Path(d).is_relative_to(installed / "_resources"), d
    assert Path(got["suite_dir"]) == installed / "suite" and "cf-v1" in got["suites"]
    assert got["code_version"] == got["build"]["git_describe"] and got["build"]["git_commit"] == build["head"]

    shipped = sorted(p.relative_to(installed) for p in installed.rglob("*") if p.is_file())
    proc = _run([str(venv / "bin" / "akhcfs"), "experiment", "--scenario", "HAAA", "--controller", "cacc",
                 "--events", "2"], cwd=work, env=env)
    out = work / "experiments" / "results" / "cacc_HAAA_2ev"  # --events 2: the scope is in the name
    assert str(purelib) not in proc.stdout, proc.stdout
    # batched runs: through the installed C++ fast step, else on the Python path with its one line saying so
    fallback = [ln for ln in proc.stderr.splitlines() if "batch steps through the Python path" in ln]
    assert len(fallback) == int(not build["fast_step"]), proc.stderr[-2000:]
    df = pd.read_csv(out / "results.csv")
    assert df["event_id"].nunique() == 2 and set(df["scenario"]) == {"HAAA"} and len(df) == 2 * 4
    record = json.loads((out / "run.json").read_text())
    assert record["n_events"] == 2 and record["code_version"] == got["build"]["git_describe"]
    assert (out / "summary.md").is_file()
    # nothing written into the installed package (no results in site-packages), nor into the checkout
    after = sorted(p.relative_to(installed) for p in installed.rglob("*") if p.is_file())
    assert after == shipped
    assert _snapshot(REPO_ROOT) == build["before"]
    assert not (REPO_ROOT / "src" / PKG / "_resources").exists()
    assert not (REPO_ROOT / "src" / PKG / "_build_info.json").exists()
