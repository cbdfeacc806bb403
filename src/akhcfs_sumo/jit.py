"""Every formula written once: plain Python functions that numba compiles into twins for the hot kernels.

A formula (SUMO's IDM step, the lag of Eq. 22, CACC, the reward, the actor, ...) is an ordinary Python function
over floats, numpy arrays and typed parameter records (``NamedTuple``), marked with :func:`formula`. Python
callers (the co-simulation loop, the model backend, the controllers' single-AV paths, the tests) call it
directly: no dispatch cost, exact Python floats. The compiled lookahead, Kalman and MCTS kernels call its
compiled twin, obtained with :func:`compiled`; inside a twin every other formula it calls is replaced by that
formula's twin, so a kernel is compiled as a whole while its source exists once.

The twin runs the same source with the same IEEE operations (no ``fastmath``), so both give the same numbers;
``tests/test_jit.py`` checks a formula and its twin agree to the last bit.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])

_MARK = "__akhcfs_formula__"
_TWINS: dict[Callable[..., Any], Any] = {}


def formula(fn: F) -> F:
    """Mark ``fn`` as a formula: a numba-compatible Python function that kernels may call through its twin."""
    setattr(fn, _MARK, True)
    return fn


def is_formula(obj: object) -> bool:
    """True for a function marked with :func:`formula`."""
    return bool(getattr(obj, _MARK, False))


def compiled(fn: Callable[..., Any]) -> Any:
    """The numba-compiled twin of formula ``fn`` (memoised; cached on disk by numba).

    The twin is ``fn``'s code with the formulas it references swapped for their own twins, so that a compiled
    kernel never calls back into Python.
    """
    if not is_formula(fn):
        raise TypeError(f"{getattr(fn, '__qualname__', fn)!r} is not marked with @formula")
    twin = _TWINS.get(fn)
    if twin is None:
        env = dict(fn.__globals__)
        for name in fn.__code__.co_names:
            obj = env.get(name)
            if is_formula(obj):
                env[name] = compiled(obj)  # type: ignore[arg-type]
        clone = types.FunctionType(fn.__code__, env, fn.__name__, fn.__defaults__, fn.__closure__)
        clone.__qualname__, clone.__module__, clone.__doc__ = fn.__qualname__, fn.__module__, fn.__doc__
        twin = njit(cache=True)(clone)
        _TWINS[fn] = twin
    return twin
