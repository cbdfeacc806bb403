"""Every formula written once: plain Python functions that numba compiles into twins for the hot kernels.

A formula is an ordinary Python function marked with :func:`formula`, called directly from Python; the compiled
kernels call its twin (:func:`compiled`), which runs the same source with the same IEEE operations, so both give
the same bits (``tests/test_jit.py``); each twin's cache name carries a digest of every formula it reaches. How the
twins are compiled, inlined and cached: docs/architecture.md, section "Formulas and their compiled twins
(`akhcfs_sumo.jit`)".
"""

from __future__ import annotations

import hashlib
import types
from collections.abc import Callable
from typing import Any, TypeGuard, TypeVar, overload

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])

_MARK = "__akhcfs_formula__"
_TWINS: dict[Callable[..., Any], Any] = {}
_DEPS = "__akhcfs_depends__"
"""attribute of a formula naming formulas it calls other than through its globals (:func:`depends_on`)"""
_PRIMITIVES: dict[Callable[..., Any], Any] = {}
"""Python functions that are not formulas but have a compiled counterpart (an LLVM intrinsic: :func:`primitive`)"""
_FACTORIES: dict[Callable[..., Any], Callable[[], Any]] = {}
"""formulas whose twin a function chooses (:func:`twin_factory`)"""


_INLINE = "__akhcfs_inline__"
"""attribute of a formula whose twin is inlined into its callers at numba's IR level (:func:`formula`)"""


@overload
def formula(fn: F, *, inline: bool = False) -> F: ...


@overload
def formula(fn: None = None, *, inline: bool = False) -> Callable[[F], F]: ...


def formula(fn: F | None = None, *, inline: bool = False) -> F | Callable[[F], F]:
    """Mark ``fn`` as a formula: a numba-compatible Python function that kernels may call through its twin.

    ``@formula(inline=True)`` is for a small elementwise formula that its callers call once per element of a
    loop that must vectorise (the written-out tanh): its twin is inlined into each caller at numba's IR level,
    so that LLVM sees the loop whole. Every other twin is compiled once and linked (module docstring).
    """

    def mark(f: F) -> F:
        setattr(f, _MARK, True)
        if inline:
            setattr(f, _INLINE, True)
        return f

    return mark(fn) if fn is not None else mark


def is_formula(obj: object) -> TypeGuard[Callable[..., Any]]:
    """True for a function marked with :func:`formula`."""
    return bool(getattr(obj, _MARK, False))


def depends_on(fn: F, *formulas: Callable[..., Any]) -> F:
    """Record that formula ``fn``'s twin calls the twins of ``formulas`` by a route other than its globals.

    E.g. a clone whose ``math.tanh`` is bound to a formula's twin (``akhcfs_sumo.policy``): their sources and
    twin names then enter ``fn``'s cache digest like those of the formulas it names.
    """
    setattr(fn, _DEPS, tuple(getattr(fn, _DEPS, ())) + formulas)
    return fn


def primitive(compiled_impl: Any) -> Callable[[F], F]:
    """Mark a Python function (not a formula) whose compiled twins call ``compiled_impl`` instead (an intrinsic).

    For operations Python has no compiled form of, such as a fused multiply-add: the Python function computes the
    same value the intrinsic does (``akhcfs_sumo.libm_tanh.fma``).
    """

    def mark(fn: F) -> F:
        _PRIMITIVES[fn] = compiled_impl
        return fn

    return mark


def twin_factory(fn: Callable[..., Any], factory: Callable[[], Any]) -> None:
    """Let ``factory()`` choose the twin of formula ``fn`` (called once, at the first :func:`compiled` of ``fn``).

    The factory returns :func:`build_twin` of ``fn`` or of a formula computing the same values (e.g. the actor with
    a faster tanh where it is checked to give the same bits, ``akhcfs_sumo.policy``).
    """
    if fn in _TWINS:
        raise RuntimeError(f"the twin of {fn.__qualname__} is already built")
    _FACTORIES[fn] = factory


def compiled(fn: Callable[..., Any]) -> Any:
    """The numba-compiled twin of formula ``fn`` (memoised; cached on disk by numba).

    The twin is ``fn``'s code with the formulas it references swapped for their own twins, so that a compiled
    kernel never calls back into Python (or whatever twin its :func:`twin_factory` chose).
    """
    if not is_formula(fn):
        raise TypeError(f"{getattr(fn, '__qualname__', fn)!r} is not marked with @formula")
    twin = _TWINS.get(fn)
    if twin is None:
        factory = _FACTORIES.get(fn)
        twin = factory() if factory is not None else build_twin(fn)
        _TWINS[fn] = twin
    return twin


def build_twin(fn: Callable[..., Any]) -> Any:
    """Compile formula ``fn``: its code, with the formulas and primitives it references swapped for their twins.

    The cache name carries a digest of the source files ``fn`` reaches and of the names of the twins it calls
    (each with its own digest): a changed source, or another twin chosen for a formula it calls, recompiles it.
    """
    env = dict(fn.__globals__)
    used = [compiled(dep).py_func.__qualname__ for dep in getattr(fn, _DEPS, ())]
    for name in fn.__code__.co_names:
        obj = env.get(name)
        if is_formula(obj):
            env[name] = compiled(obj)
            used.append(env[name].py_func.__qualname__)
        elif callable(obj) and obj in _PRIMITIVES:
            env[name] = _PRIMITIVES[obj]
    clone = types.FunctionType(fn.__code__, env, fn.__name__, fn.__defaults__, fn.__closure__)
    digest = hashlib.sha256((_sources_digest(fn) + "|".join(sorted(used))).encode()).hexdigest()[:8]
    clone.__qualname__ = f"{fn.__qualname__}_{digest}"
    clone.__module__, clone.__doc__ = fn.__module__, fn.__doc__
    if getattr(fn, _INLINE, False):
        return njit(cache=True, inline="always")(clone)
    return njit(cache=True)(clone)  # compiled once; its callers link it (module docstring)


def _formula_closure(fn: Callable[..., Any], seen: set[Callable[..., Any]]) -> None:
    """Collect ``fn`` and every formula it references, transitively."""
    if fn in seen:
        return
    seen.add(fn)
    for dep in getattr(fn, _DEPS, ()):
        _formula_closure(dep, seen)
    for name in fn.__code__.co_names:
        obj = fn.__globals__.get(name)
        if is_formula(obj):
            _formula_closure(obj, seen)


def _sources_digest(fn: Callable[..., Any]) -> str:
    """8 hex digits of the source files defining ``fn`` and the formulas it reaches."""
    seen: set[Callable[..., Any]] = set()
    _formula_closure(fn, seen)
    h = hashlib.sha256()
    for path in sorted({f.__code__.co_filename for f in seen}):
        try:
            with open(path, "rb") as fh:
                h.update(fh.read())
        except OSError:  # no source (frozen / zipped): the digest falls back to the bytecode
            h.update(path.encode())
        for f in sorted((f for f in seen if f.__code__.co_filename == path), key=lambda f: f.__qualname__):
            h.update(f.__code__.co_code)
    return h.hexdigest()[:8]


class Kernel:
    """A formula's twin for one hot call site whose argument types never change (a controller's decision).

    The first call goes through numba's dispatcher (type resolution, compilation or cache load); later calls go
    straight to the compiled entry point of that signature, skipping the per-call type resolution of every
    argument (a few microseconds for records of arrays, which a controller pays at every step for every AV).
    """

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.twin = compiled(fn)
        self._entry: Callable[..., Any] | None = None

    def __call__(self, *args: Any) -> Any:
        """Call the twin (the first call resolves and remembers the signature of ``args``)."""
        entry = self._entry
        if entry is not None:
            return entry(*args)
        out = self.twin(*args)
        sig = tuple(self.twin.typeof_pyval(a) for a in args)
        self._entry = self.twin.overloads[sig].entry_point
        return out



@njit(cache=True)
def _first_kernel(x: float) -> float:  # pragma: no cover - runs compiled
    """The smallest cached kernel: calling it makes numba set up its compiler target (see :func:`warm_up`)."""
    return x + 1.0


def warm_up() -> float:
    """Make numba's one-time set-up of the process now, not in the first kernel a run calls.

    The first compiled call of a process, even one loaded from the disk cache, loads numba's target registries
    (with its linear-algebra support, which imports SciPy): about 0.7 s on this machine, counted otherwise in the
    wall time of whichever run comes first. Pool workers call this from their initializer
    (:func:`akhcfs_sumo.sweep.worker.init_worker`). Returns the kernel's value (2.0).
    """
    return float(_first_kernel(1.0))
