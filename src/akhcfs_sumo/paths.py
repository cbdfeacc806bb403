"""Locations of the files that ship with the repository (network, catalogue, configs)."""

from __future__ import annotations

import os
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
"""The repository root (the package is installed in editable mode from ``src/``)."""

SUMO_NET_DIR = Path(os.environ.get("AKHCFS_SUMO_NET", REPO_ROOT / "sumo_net"))
"""Folder with the SUMO network, vehicle types, sumocfg and GUI settings (override: ``AKHCFS_SUMO_NET``)."""

DEFAULT_CATALOGUE = REPO_ROOT / "data" / "catalogue"
"""The shipped event catalogue built from the dev sources (see ``data/catalogue/MANIFEST.json``)."""

EXPERIMENTS_DIR = REPO_ROOT / "experiments"
"""Experiment configs, and results under ``experiments/results/<name>/``."""

CONTROLLERS_DIR = REPO_ROOT / "controllers"
"""Controller configs and trained policies."""

DEFAULT_SHARED = REPO_ROOT.parent / "shared"
"""Where the dev sources live on a development machine (``../shared``); absent elsewhere."""
