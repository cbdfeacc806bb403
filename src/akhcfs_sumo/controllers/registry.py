"""The controller registry: names (``cacc``, ``td3``, ``hcfs``, ``akhcfs``, users' own) -> factories.

The built-in controllers are listed explicitly below; a user's controller joins with :func:`register` (a
decorator or a call). A factory is called as ``factory(cfg, **options)``.
"""

from __future__ import annotations

import inspect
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
    factory = _REGISTRY[key]
    accepted, any_key = controller_options(factory)
    unknown = sorted(set(options) - set(accepted)) if not any_key else []
    if unknown:
        section = getattr(cfg, key, None)
        in_config = [o for o in unknown if section is not None and hasattr(section, o)]
        hint = (f"; {', '.join(in_config)} {'is a config key' if len(in_config) == 1 else 'are config keys'}: "
                + " ".join(f"--set {key}.{o}=..." for o in in_config)) if in_config else ""
        takes = ", ".join(accepted) if accepted else "no options"
        raise ConfigError(f"controller {key!r}: unknown option(s) {', '.join(unknown)} (it takes {takes}){hint}")
    return factory(cfg, **options)


def controller_options(factory: Factory) -> tuple[list[str], bool]:
    """The keyword options a controller factory takes besides the configuration, and whether it takes any key."""
    try:
        params = list(inspect.signature(factory).parameters.values())[1:]  # the first one is the configuration
    except (TypeError, ValueError):  # no signature (a builtin or C callable): let the factory decide
        return [], True
    names = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    return names, any(p.kind is p.VAR_KEYWORD for p in params)
