"""Shared fixtures: synthetic events, the default config, the shipped catalogue."""

from __future__ import annotations

import numpy as np
import pytest

from akhcfs_sumo.config import Config
from akhcfs_sumo.data.events import Event
from akhcfs_sumo.paths import DEFAULT_CATALOGUE


def make_event(v: np.ndarray, event_id: str = "syn:test", dt: float = 0.1) -> Event:
    """An event whose leader drives the speed profile ``v`` (positions by Euler integration)."""
    v = np.asarray(v, dtype=float)
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * dt)])
    return Event(event_id, "synthetic", dt, x, v, np.gradient(v, dt))


@pytest.fixture
def cfg() -> Config:
    return Config()


@pytest.fixture
def sine_event() -> Event:
    t = np.arange(0.0, 40.0, 0.1)
    return make_event(12.0 + 3.0 * np.sin(t / 4.0), "syn:sine")


@pytest.fixture(scope="session")
def catalogue():
    from akhcfs_sumo.data.events import load_catalogue

    return load_catalogue(DEFAULT_CATALOGUE)
