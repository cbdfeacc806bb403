"""The agent tests ask for what ``akhcfs train`` asks for (one torch thread, subnormals flushed), test by test.

The agent itself changes no process-wide setting; without this its tests run several times slower. The settings
are restored after each test: flushing subnormals changes the floating-point mode of the whole thread (numpy,
numba and SUMO too), and the physics tests must run in the mode production runs use.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True)
def _torch_for_small_networks() -> Iterator[None]:
    from akhcfs_sumo.agents import configure_torch

    threads = configure_torch(threads=1, flush_denormal=True)
    yield
    configure_torch(threads=threads, flush_denormal=False)
