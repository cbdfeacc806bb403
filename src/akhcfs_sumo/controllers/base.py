"""The controller interface and the registry that maps names (``cacc``, ``td3``, ...) to implementations."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.errors import ConfigError
from akhcfs_sumo.vehicles.platoon import PlatoonState


class Controller(ABC):
    """An AV controller: observes the platoon state, returns the commanded acceleration of one AV.

    Subclasses implement :meth:`act`; :meth:`reset` is called once per run before the first step with the
    run's scenario, configuration and seed. A controller may keep per-AV memory between steps (reset clears
    it); a hybrid composes other controllers and asks them what they would do from a cloned state.
    """

    name: str = "controller"

    def reset(self, scenario: str, cfg: Config, seed: int = 0) -> None:  # noqa: B027 (optional hook)
        """Prepare for a new run (clear per-run memory)."""

    @abstractmethod
    def act(self, state: PlatoonState, ego: int) -> float:
        """Commanded acceleration of vehicle ``ego`` at step ``state.k`` [m/s^2] (clipped to +-a_bound later)."""

    def bind_event(self, head_v_next: list[float]) -> None:  # noqa: B027 (optional hook)
        """Told the recorded head speeds of the run (used only by lookahead with ``head_prediction: oracle``)."""

    def observe(self, state: PlatoonState, ego: int, applied: float) -> None:  # noqa: B027 (optional hook)
        """Told, after the step, which command was actually applied to ``ego`` (e.g. after a safety fallback)."""

    def describe(self) -> dict[str, Any]:
        """Parameters worth recording next to the results."""
        return {"name": self.name}


_REGISTRY: dict[str, Callable[..., Controller]] = {}


def register(name: str) -> Callable[[Callable[..., Controller]], Callable[..., Controller]]:
    """Class decorator: make a controller available under ``name`` (e.g. ``CONTROLLER=name``)."""

    def deco(factory: Callable[..., Controller]) -> Callable[..., Controller]:
        _REGISTRY[name] = factory
        return factory

    return deco


def available() -> list[str]:
    """Names of the registered controllers."""
    _load_builtin()
    return sorted(_REGISTRY)


def make_controller(name: str, cfg: Config, **options: Any) -> Controller:
    """Instantiate a registered controller by name; ConfigError naming the allowed names otherwise."""
    _load_builtin()
    key = name.strip().lower()
    if key not in _REGISTRY:
        raise ConfigError(f"unknown controller {name!r}; available: {', '.join(sorted(_REGISTRY))}")
    try:
        return _REGISTRY[key](cfg, **options)
    except TypeError as exc:
        if not options:
            raise
        raise ConfigError(f"controller {key!r}: unsupported option(s) {sorted(options)} ({exc})") from None


def _load_builtin() -> None:
    """Import the built-in controllers so they register themselves."""
    from akhcfs_sumo.controllers import akhcfs, cacc, hcfs, td3  # noqa: F401
