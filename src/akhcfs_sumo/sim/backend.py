"""The backend interface: what moves the platoon for one step, SUMO or the platoon model, behind one protocol.

:class:`~akhcfs_sumo.sim.run.PlatoonRun` requires a backend; :func:`make_backend` builds one by name, the single
place where "SUMO or model" is decided.
"""

from __future__ import annotations

from typing import Any, Literal, Protocol

from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.sim.cosim import SumoPlatoon
from akhcfs_sumo.sim.model import ModelBackend
from akhcfs_sumo.vehicles.platoon import PlatoonState

BackendKind = Literal["sumo", "model"]
"""the backends :func:`make_backend` knows"""
BACKENDS: tuple[str, ...] = ("sumo", "model")


class Backend(Protocol):
    """Moves a platoon by one step: the head and the AVs at given next speeds, the humans by their model."""

    @property
    def road_length(self) -> float:
        """Length of the road the platoon must fit on [m] (inf for the model)."""

    def reset(self, state: PlatoonState, scenario: str) -> None:
        """Put the platoon at ``state`` (the backend may correct it to what it holds, e.g. SUMO's rounding)."""

    def step(self, state: PlatoonState, head_v_next: float, v_next: list[float]) -> bool:
        """Apply the head's and AVs' next speeds, move everybody, read back; True on a collision it detected."""

    def place_head(self, state: PlatoonState, x: float) -> None:
        """Move the head's front bumper to ``x`` at once (a synthetic cut-out or cut-in); ``state.x[0]`` is updated."""

    def colliding_followers(self) -> list[int]:
        """Platoon indices of the rear vehicles of the collisions the backend detected in the last step."""

    def energy(self) -> dict[str, Any] | None:
        """Fuel and CO2 per vehicle since reset, where the backend models them (else None)."""

    def close(self) -> None:
        """Release the backend's resources."""


def make_backend(kind: str, cfg: Config, **options: Any) -> Backend:
    """A backend by name: ``sumo`` or ``model``.

    ``sumo`` is a :class:`SumoPlatoon` (options ``gui``, ``emissions``, ``extra_args``), ``model`` a
    :class:`ModelBackend` (options ``head_x``, ``head_v``).
    """
    if kind == "sumo":
        return SumoPlatoon(cfg, **options)
    if kind == "model":
        return ModelBackend(cfg, **options)
    raise ConfigError(f"unknown backend {kind!r}; available: {', '.join(BACKENDS)}")
