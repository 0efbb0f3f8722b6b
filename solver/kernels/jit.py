"""The one place that sets numba's compilation flags.

Every kernel of the package is compiled with :func:`jit`, and every pointwise law of
``solver/laws`` (plain Python) is compiled for the kernels with :func:`law`, so a change
of policy (caching, the fast-math flag set, the error model) is made here and nowhere
else. ``NUMBA_DISABLE_JIT=1`` runs all of it as plain Python (the slow readable
reference that ``tests/test_no_jit.py`` compares with the compiled run).

* ``cache=True``: compiled machine code is stored next to the sources (or under
  ``NUMBA_CACHE_DIR``) so a second process, e.g. an MPI rank, compiles nothing.
  Kernels are plain top-level functions, never closures, because closures that
  capture other jitted functions miss the on-disk cache (numba issue 6264).
* ``error_model="numpy"``: a division by zero gives inf/nan instead of raising,
  which removes the zero test that otherwise blocks vectorisation.
* ``fastmath``: the LLVM flag set *without* ``nnan`` and ``ninf`` so that NaN
  checks inside kernels survive (numba issues 2919 and 9383); reassociation and
  contraction are what let the pair loops vectorise.
"""

from __future__ import annotations

import inspect
import os
import types

import numba

FASTMATH_FLAGS: frozenset[str] = frozenset({"contract", "arcp", "nsz", "afn", "reassoc"})

JIT_OPTIONS: dict = {
    "cache": os.environ.get("SOLVER_NO_JIT_CACHE", "") == "",
    "nogil": True,
    "error_model": "numpy",
    "fastmath": set(FASTMATH_FLAGS),
}


def jit(function=None, **overrides):
    """``numba.njit`` with the project's flags; usable bare or with overrides."""
    options = {**JIT_OPTIONS, **overrides}
    if function is None:
        return lambda f: numba.njit(**options)(f)
    return numba.njit(**options)(function)


_LAWS: dict[tuple[str, str], object] = {}


def law(function):
    """The compiled form of a pure law of ``solver/laws`` for kernels to call.

    One dispatcher per law (so every kernel calls the same compiled function), cached
    on disk like the kernels: the laws are top-level functions, not closures. A law may
    call other laws of its module (plain Python there): the compiled copy sees their
    compiled forms instead.
    """
    key = (function.__module__, function.__qualname__)
    if key not in _LAWS:
        names = set(function.__code__.co_names)
        calls = {
            name: value
            for name, value in function.__globals__.items()
            if name in names
            and inspect.isfunction(value)
            and value is not function
            and value.__module__ == function.__module__
        }
        if calls:
            scope = dict(function.__globals__)
            scope.update({name: law(value) for name, value in calls.items()})
            copy = types.FunctionType(
                function.__code__, scope, function.__name__, function.__defaults__, function.__closure__
            )
            copy.__module__ = function.__module__
            copy.__qualname__ = function.__qualname__
            copy.__doc__ = function.__doc__
            function = copy
        _LAWS[key] = jit(function)
    return _LAWS[key]


def set_threads(count: int | None = None) -> None:
    """Limit numba to ``count`` threads (default 1: one thread per MPI rank)."""
    numba.set_num_threads(1 if count is None else count)
