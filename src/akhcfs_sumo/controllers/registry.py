"""The controller registry: names (``cacc``, ``td3``, ``hcfs``, ``akhcfs``, ``akhcfs_sf``, users' own) -> factories.

A factory is called as ``factory(cfg, **options)`` and returns a :class:`~akhcfs_sumo.controllers.base.Controller`;
names are looked up among the built-ins, then :func:`register` calls, then entry points of group
:data:`ENTRY_POINT_GROUP`. The lookup order, the entry-point declaration and its errors: docs/adding_a_controller.md,
section "The registry (`akhcfs_sumo.controllers.registry`)".
"""

from __future__ import annotations

import importlib.metadata
import inspect
from collections.abc import Callable
from typing import Any

from akhcfs_sumo.config import Config
from akhcfs_sumo.controllers.akhcfs import AKHCFSController
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.controllers.cacc import CACCController
from akhcfs_sumo.controllers.hcfs import HCFSController
from akhcfs_sumo.controllers.safety import AKHCFSSafetyFiltered
from akhcfs_sumo.controllers.td3 import TD3Controller
from akhcfs_sumo.errors import ConfigError, UserError

Factory = Callable[..., Controller]
"""``factory(cfg, **options) -> Controller``"""

ENTRY_POINT_GROUP = "akhcfs_sumo.controllers"
"""the entry-point group of controller plugins (name = controller name, object = factory)"""

_REGISTRY: dict[str, Factory] = {
    "cacc": CACCController,
    "td3": TD3Controller,
    "hcfs": HCFSController,
    "akhcfs": AKHCFSController,
    "akhcfs_sf": AKHCFSSafetyFiltered,  # beyond the paper: AK-HCFS with a safety filter (controllers/safety.py)
}

_PLUGINS: dict[str, tuple[Factory, str]] = {}
"""entry points loaded in this process: name -> (factory, description of the plugin for messages)"""


def register(name: str, factory: Factory | None = None) -> Any:
    """Make a controller available under ``name`` (e.g. ``CONTROLLER=name``); usable as a class decorator."""

    def deco(f: Factory) -> Factory:
        _REGISTRY[name.strip().lower()] = f
        return f

    return deco(factory) if factory is not None else deco


def plugin_entry_points() -> dict[str, list[importlib.metadata.EntryPoint]]:
    """The controller entry points of the installed distributions, by (lower-case) name; nothing is loaded."""
    out: dict[str, list[importlib.metadata.EntryPoint]] = {}
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name.strip().lower(), []).append(ep)
    return out


def _describe(ep: importlib.metadata.EntryPoint) -> str:
    """``plugin 'name' (module:object from distribution X)`` for messages."""
    dist = getattr(ep, "dist", None)
    where = f" from distribution {dist.name} {dist.version}" if dist is not None else ""
    return f"controller plugin {ep.name!r} ({ep.value}{where}, entry-point group {ENTRY_POINT_GROUP})"


def _load_plugin(key: str, eps: list[importlib.metadata.EntryPoint]) -> tuple[Factory, str]:
    """Load (once per process) the entry point named ``key``; ConfigError naming the plugin if that fails."""
    if key in _PLUGINS:
        return _PLUGINS[key]
    distinct = {ep.value for ep in eps}
    if len(distinct) > 1:
        raise ConfigError(f"controller {key!r} is declared by {len(distinct)} plugins: "
                          + "; ".join(_describe(ep) for ep in eps) + " (uninstall one)")
    ep = eps[0]
    what = _describe(ep)
    try:
        factory = ep.load()
    except Exception as exc:  # whatever the plugin's import raises
        raise ConfigError(f"{what} could not be loaded: {type(exc).__name__}: {_first_line(exc)}") from None
    if not callable(factory):
        raise ConfigError(f"{what} is an object of type {type(factory).__name__}, not a controller factory (a "
                          "Controller class or a function cfg, **options -> Controller)")
    _PLUGINS[key] = (factory, what)
    return factory, what


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0][:200] if text else "(no message)"


def available() -> list[str]:
    """Names of the registered controllers: built-in, registered in this process, and installed plugins."""
    return sorted(set(_REGISTRY) | set(plugin_entry_points()))


def _factory(key: str, name: str) -> tuple[Factory, str | None]:
    """The factory of ``key`` and, for an entry point, the plugin's description; ConfigError if unknown."""
    if key in _REGISTRY:
        return _REGISTRY[key], None
    eps = plugin_entry_points().get(key)
    if not eps:
        raise ConfigError(f"unknown controller {name!r}; available: {', '.join(available())}")
    return _load_plugin(key, eps)


def make_controller(name: str, cfg: Config, **options: Any) -> Controller:
    """Instantiate a registered controller by name; ConfigError naming the allowed names otherwise."""
    key = name.strip().lower()
    factory, plugin = _factory(key, name)
    accepted, any_key = controller_options(factory)
    unknown = sorted(set(options) - set(accepted)) if not any_key else []
    if unknown:
        section = getattr(cfg, key, None)
        in_config = [o for o in unknown if section is not None and hasattr(section, o)]
        hint = (f"; {', '.join(in_config)} {'is a config key' if len(in_config) == 1 else 'are config keys'}: "
                + " ".join(f"--set {key}.{o}=..." for o in in_config)) if in_config else ""
        takes = ", ".join(accepted) if accepted else "no options"
        raise ConfigError(f"controller {key!r}: unknown option(s) {', '.join(unknown)} (it takes {takes}){hint}")
    if plugin is None:
        return factory(cfg, **options)
    try:
        ctl = factory(cfg, **options)
    except UserError:
        raise
    except Exception as exc:  # a plugin's own bug: name the plugin
        raise ConfigError(f"{plugin} failed to build the controller: {type(exc).__name__}: "
                          f"{_first_line(exc)}") from None
    if not isinstance(ctl, Controller):
        raise ConfigError(f"{plugin} returned an object of type {type(ctl).__name__}, not an "
                          "akhcfs_sumo.controllers.Controller "
                          "(subclass it and implement act(state, ego))")
    return ctl


def controller_options(factory: Factory) -> tuple[list[str], bool]:
    """The keyword options a controller factory takes besides the configuration, and whether it takes any key."""
    try:
        params = list(inspect.signature(factory).parameters.values())[1:]  # the first one is the configuration
    except (TypeError, ValueError):  # no signature (a builtin or C callable): let the factory decide
        return [], True
    names = [p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    return names, any(p.kind is p.VAR_KEYWORD for p in params)
