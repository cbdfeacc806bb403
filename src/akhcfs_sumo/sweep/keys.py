"""Run keys by content: the files a controller reads, their digests, and the hashes a run's key is made of.

:func:`controller_inputs` finds the files an instantiated controller reads (policy, plugin source, an
``input_files()`` method's paths); :func:`content_hash` (what a key is made of, key version :data:`KEY_VERSION`),
:func:`setup_hash` (what the user chose) and :func:`legacy_hash` (key version 1) are the three hashes per
controller. What enters a key and what does not: docs/sweep.md, section "Run keys by content
(`akhcfs_sumo.sweep.keys`)".
"""

from __future__ import annotations

import hashlib
import importlib.util
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from akhcfs_sumo.config import Config, config_hash, digest_dict
from akhcfs_sumo.controllers import available
from akhcfs_sumo.controllers.base import Controller
from akhcfs_sumo.errors import UserError
from akhcfs_sumo.paths import repo_relative
from akhcfs_sumo.policy import Policy

KEY_VERSION = 2
"""Version of the key's content: 2 digests the files a run reads; 1 (before) named the policy by path."""

PACKAGE_DIR = Path(__file__).resolve().parents[1]
"""This package's source folder (its own code does not enter a key)."""

PLUGIN_NAMES: dict[str, list[str]] = {}
"""per ``--plugin`` module imported in this process, the controller names its import made available"""

@dataclass(frozen=True)
class Input:
    """A file a controller reads: its role (``policy``, ``code``, ``file``), where it is, and its content digest."""

    role: str
    path: Path
    digest: str


def file_digest(path: Path) -> str:
    """The sha256 of the file's bytes (16 hex digits), read now (no cache: a rewrite within a clock tick counts)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def module_files(name: str) -> list[Path]:
    """The source files of a module: its file, or every ``.py`` file of a package (sorted); [] if none is known."""
    mod = sys.modules.get(name)
    origin = getattr(mod, "__file__", None) if mod is not None else None
    if origin is None:
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            return []
        origin = spec.origin if spec is not None else None
    if not origin or not Path(origin).is_file():
        return []
    path = Path(origin).resolve()
    if path.name == "__init__.py":
        return sorted(p for p in path.parent.rglob("*.py") if "__pycache__" not in p.parts)
    return [path]


def note_plugin(module: str, before: Iterable[str]) -> None:
    """Record which controller names importing ``module`` made available (``before``: the names before)."""
    PLUGIN_NAMES.setdefault(module, sorted(set(available()) - set(before)))


def _own_code(path: Path) -> bool:
    """Whether a source file is this package's own."""
    return path.is_relative_to(PACKAGE_DIR)


def _class_files(ctl: Controller) -> list[Path]:
    """The source files of the controller's classes that are not this package's (a plugin's, a subclass's)."""
    out = []
    for cls in type(ctl).__mro__:
        if not (isinstance(cls, type) and issubclass(cls, Controller)):
            continue
        mod = sys.modules.get(cls.__module__)
        f = getattr(mod, "__file__", None)
        if f and Path(f).is_file() and not _own_code(Path(f).resolve()):
            out.append(Path(f).resolve())
    return out


def _walk(obj: Any, found: dict[tuple[str, Path], None], seen: set[int], depth: int = 0) -> None:
    """Collect the files of the policies, hooks and classes reachable from ``obj`` (controllers and containers)."""
    if id(obj) in seen or depth > 4:
        return
    seen.add(id(obj))
    if isinstance(obj, Policy):
        found[("policy", Path(obj.path).resolve())] = None
        return
    if isinstance(obj, (list, tuple)) and len(obj) <= 64:
        for x in obj:
            _walk(x, found, seen, depth + 1)
        return
    if isinstance(obj, dict) and len(obj) <= 64:
        for x in obj.values():
            _walk(x, found, seen, depth + 1)
        return
    if not isinstance(obj, Controller):
        return
    for f in _class_files(obj):
        found[("code", f)] = None
    hook = getattr(obj, "input_files", None)
    if callable(hook):
        for f in hook() or ():
            found[("file", Path(f).resolve())] = None
    for x in vars(obj).values():
        _walk(x, found, seen, depth + 1)


def controller_inputs(ctl: Controller, name: str, plugins: Sequence[str] = ()) -> list[Input]:
    """Every file the controller ``name`` reads, with its digest, in a fixed order.

    The policy files of the controller and of the controllers inside it (a hybrid's TD3), what an
    ``input_files()`` method names, the source of its classes that are not this package's, and the source of
    every plugin module whose import registered ``name``.
    """
    found: dict[tuple[str, Path], None] = {}
    _walk(ctl, found, set())
    for m in plugins:
        if name in PLUGIN_NAMES.get(m, []):
            for f in module_files(m):
                found[("code", f)] = None
    out = []
    for role, path in sorted(found, key=lambda rp: (rp[0], str(rp[1]))):
        try:
            out.append(Input(role, path, file_digest(path)))
        except OSError as exc:
            raise UserError(f"controller {name!r}: its input file {path} cannot be read "
                            f"({exc.strerror or exc})") from None
    return out


def recorded_inputs(inputs: Sequence[Input]) -> dict[str, str]:
    """Inputs as a manifest records them: path (inside the repository relative to its root) -> digest."""
    return {repo_relative(str(i.path)): i.digest for i in inputs}


def _replace_names(obj: Any, names: dict[str, str]) -> Any:
    """``obj`` with every string that names an input file (its path or file name) replaced by its digest."""
    if isinstance(obj, dict):
        return {k: _replace_names(v, names) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_replace_names(v, names) for v in obj]
    if isinstance(obj, str) and obj in names:
        return names[obj]
    if isinstance(obj, Path) and str(obj) in names:
        return names[str(obj)]
    return obj


def _names(inputs: Sequence[Input]) -> dict[str, str]:
    """Path spellings and file names of the inputs -> ``sha256:<digest>``."""
    out: dict[str, str] = {}
    for i in inputs:
        tag = f"sha256:{i.digest}"
        for spelling in (str(i.path), i.path.name):
            out.setdefault(spelling, tag)
    return out


def _config_without_path(cfg: Config) -> dict[str, Any]:
    """The configuration as a dict, the policy path left out (the policy enters by content, or not at all)."""
    d = digest_dict(cfg)
    if isinstance(d.get("policy"), dict):
        d["policy"] = {**d["policy"], "path": ""}
    return d


def content_hash(cfg: Config, describe: dict[str, Any], options: dict[str, Any], inputs: Sequence[Input]) -> str:
    """The key's hash of a controller: configuration, description and options, every file by its digest.

    Options (if any) and the inputs' digests by role; a file name or path in the description or an option is
    replaced by the file's digest, and the configuration's policy path is left out.
    """
    names = _names(inputs)
    hashed: dict[str, Any] = {"keys": KEY_VERSION, "config": _config_without_path(cfg),
                              "controller": _replace_names(describe, names),
                              "inputs": sorted([i.role, i.digest] for i in inputs)}
    if options:
        hashed["options"] = _replace_names(dict(sorted(options.items())), names)
    return config_hash(hashed)


def setup_hash(cfg: Config, options: dict[str, Any]) -> str:
    """What the user chose for a controller: its configuration (without the policy path) and options."""
    return config_hash({"config": _config_without_path(cfg), "options": dict(sorted(options.items()))})


def legacy_hash(cfg: Config, describe: dict[str, Any], options: dict[str, Any]) -> str:
    """The hash of the keys before :data:`KEY_VERSION` 2: configuration (with the policy path) and description."""
    hashed: dict[str, Any] = {"config": digest_dict(cfg), "controller": describe}
    if options:
        hashed["options"] = dict(sorted(options.items()))
    return config_hash(hashed)
