"""The controller registry: names (``cacc``, ``td3``, ``hcfs``, ``akhcfs``, users' own) -> factories.

The built-in controllers are listed explicitly below; a user's controller joins with :func:`register` (a
decorator or a call). A factory is called as ``factory(cfg, **options)``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.akhcfs import AKHCFSController
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.errors import ConfigError

Factory = Callable[..., Controller]
"""``factory(cfg, **options) -> Controller``"""

_REGISTRY: dict[str, Factory] = {
    "cacc": CACCController,
    "td3": TD3Controller,
    "hcfs": HCFSController,
    "akhcfs": AKHCFSController,
}


def register(name: str, factory: Factory | None = None) -> Any:
    """Make a controller available under ``name`` (e.g. ``CONTROLLER=name``); usable as a class decorator."""

    def deco(f: Factory) -> Factory:
        _REGISTRY[name.strip().lower()] = f
        return f

    return deco(factory) if factory is not None else deco


def available() -> list[str]:
    """Names of the registered controllers."""
    return sorted(_REGISTRY)


def make_controller(name: str, cfg: Config, **options: Any) -> Controller:
    """Instantiate a registered controller by name; ConfigError naming the allowed names otherwise."""
    key = name.strip().lower()
    if key not in _REGISTRY:
        raise ConfigError(f"unknown controller {name!r}; available: {', '.join(sorted(_REGISTRY))}")
    try:
        return _REGISTRY[key](cfg, **options)
    except TypeError as exc:
        if not options:
            raise
        raise ConfigError(f"controller {key!r}: unsupported option(s) {sorted(options)} ({exc})") from None
