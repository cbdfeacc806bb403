"""The one list of shipped resources: what it names exists, paths.py finds it there, and no build file lists it again.

The installed side (the wheel's copies, the sdist's files, an installed package finding them) is checked by
``tests/test_install.py``; here the checkout's side, without building anything.
"""

from __future__ import annotations

import fnmatch
import os
import re
from pathlib import Path

import pytest

from akhcfs_sumo import paths
from akhcfs_sumo.resources import COPIES_DIR, PACKAGE_DIR, RESOURCES, shipped_files
from akhcfs_sumo.suite.definition import available_suites

ROOT = Path(__file__).resolve().parents[1]


def test_every_pattern_matches_files_and_only_shipped_ones():
    files = shipped_files(ROOT)
    rels = [f.source for f in files]
    assert len(rels) == len(set(rels))  # no file matched by two patterns
    for f in files:
        assert f.path == ROOT / f.source and f.path.is_file()
    # what a run needs is there; training logs, scripts and committed results are not
    assert {"sumo_net/platoon.sumocfg", "controllers/td3_policy.pt", "experiments/default.yaml",
            "data/catalogue/events.csv", f"{PACKAGE_DIR}/suite/cf-v1.json"} <= set(rels)
    for bad in ("controllers/td3_train_log.csv", "controllers/td3_train.json", "experiments/akhcfs_selection.py",
                "sumo_net/make_roads.py"):
        assert bad not in rels
    assert not [r for r in rels if r.startswith("experiments/results") or r.endswith(".py")]


def test_a_missing_resource_file_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="sumo_net"):
        shipped_files(tmp_path)


def test_installed_layout_mirrors_the_checkout():
    """The copies keep the checkout's layout below ``_resources`` (REPO_ROOT and recorded paths rely on it), and a
    resource already inside the package stays where it is."""
    for name, res in RESOURCES.items():
        if res.source.startswith(f"{PACKAGE_DIR}/"):
            assert res.installed == res.source.removeprefix(f"{PACKAGE_DIR}/"), name
        else:
            assert res.installed == f"{COPIES_DIR}/{res.source}", name


@pytest.mark.skipif(not paths.IN_CHECKOUT, reason="the checkout's layout")
def test_paths_find_each_resource_in_the_checkout():
    for name, res in RESOURCES.items():
        assert paths.resource_dir(name) == ROOT / res.source
    assert paths.DEFAULT_CATALOGUE == ROOT / "data" / "catalogue"
    assert paths.CATALOGUES == {"i80": ROOT / "data/catalogue", "us101": ROOT / "data/us101",
                                "openacc": ROOT / "data/openacc"}
    assert paths.CONTROLLERS_DIR == ROOT / "controllers" and paths.EXPERIMENTS_DIR == ROOT / "experiments"
    assert available_suites()["cf-v1"] == paths.SUITE_DIR / "cf-v1.json"  # the suites are found there
    assert paths.REPO_ROOT == ROOT and paths.installed_copies() is None
    if "AKHCFS_SUMO_NET" not in os.environ:
        assert paths.SUMO_NET_DIR == ROOT / "sumo_net"


def _manifest_patterns() -> list[str]:
    out = []
    for line in (ROOT / "MANIFEST.in").read_text().splitlines():
        words = line.split()
        if words and words[0] in ("include", "recursive-include", "graft"):
            out += words[1:]
    return out


def test_no_build_file_lists_a_resource_again():
    """MANIFEST.in and pyproject.toml's package data name no resource: setup.py ships them from the list."""
    files = [f.source for f in shipped_files(ROOT)]
    for pattern in _manifest_patterns():
        assert not fnmatch.filter(files, pattern), f"MANIFEST.in includes a resource again: {pattern}"
        assert not any(pattern.startswith(f"{r.source}/") or pattern == r.source for r in RESOURCES.values())
    pyproject = (ROOT / "pyproject.toml").read_text()
    package_data = pyproject.split("[tool.setuptools.package-data]", 1)[1].split("\n[", 1)[0]
    assert [ln for ln in package_data.splitlines() if ln and not ln.startswith("#")] == ['akhcfs_sumo = ["py.typed"]']
    # setup.py reads the list (by its path) and names no resource folder itself
    setup_py = (ROOT / "setup.py").read_text()
    assert '"resources.py"' in setup_py
    for res in RESOURCES.values():
        assert not re.search(rf"[\"']{re.escape(res.source)}[/\"']", setup_py), res.source
