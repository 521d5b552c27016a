"""numba where it is installed: a core function compiled, or the function itself.

The core writes each hot loop once, in plain Python on numbers and numpy arrays, and asks for
:func:`compiled` where speed matters (the cycle evaluation and the policy it steps).  Without
numba, or with ``RBLA_NO_JIT=1`` in the environment, the same function runs interpreted and
gives the same numbers; ``bench/bench_design.py`` measures both.  Compiled code is cached
beside the module (numba's ``cache=True``), so only the first process on a machine pays the
compile time.

A loop that calls another core function names it as a global and is compiled with
``compiled(loop, name=function)``: the compiled loop calls the compiled function.  The callee
is bound by name, not passed in: numba types a compiled function passed as an argument by the
object's identity, so that a cache written by one process never matches the next one's
call, and every process compiled the loop again.  numba's cache notices a change to the
loop's own file only; the cached loop's name therefore carries a digest of each callee's
source file, and a changed callee is compiled afresh, not read stale from the cache.
"""

from __future__ import annotations

from collections.abc import Callable
import functools
import hashlib
import inspect
import os
import types
from typing import Any, cast, TypeVar

F = TypeVar('F', bound=Callable[..., Any])

#: Set to 1 to run every core loop interpreted.
DISABLE_ENV = 'RBLA_NO_JIT'


def enabled() -> bool:
    """True if :func:`compiled` compiles: numba imports and ``RBLA_NO_JIT`` is not set."""
    if os.environ.get(DISABLE_ENV, '') not in ('', '0'):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def source_digest(*funcs: Callable[..., Any]) -> str:
    """A short digest of the source files that define ``funcs`` (in that order)."""
    digest = hashlib.sha256()
    for func in funcs:
        path = inspect.getsourcefile(func)
        if path is None:
            raise ValueError(f'{func.__qualname__} has no source file to compile it from')
        with open(path, 'rb') as handle:
            digest.update(handle.read())
    return digest.hexdigest()[:12]


def _bound(func: F, callees: dict[str, Callable[..., Any]], suffix: str) -> F:
    """A copy of ``func`` whose globals ``callees`` name other functions, named ``+suffix``.

    The copy shares ``func``'s code, module and file (where numba keeps its cache), and sees
    ``func``'s module globals as they are now, with ``callees`` over them.
    """
    namespace = dict(func.__globals__)
    namespace.update(callees)
    copy = types.FunctionType(func.__code__, namespace, func.__name__, func.__defaults__,
                              func.__closure__)
    copy.__qualname__ = f'{func.__qualname__}_{suffix}'
    copy.__module__ = func.__module__
    copy.__doc__ = func.__doc__
    return cast(F, copy)


@functools.cache
def _compile(func: Callable[..., Any],
             callees: tuple[tuple[str, Callable[..., Any]], ...]) -> Callable[..., Any]:
    import numba

    if callees:
        func = _bound(func, {name: _compile(callee, ()) for name, callee in callees},
                     'with_' + source_digest(*(callee for _, callee in callees)))
    return numba.njit(cache=True, nogil=True)(func)


def compiled(func: F, **callees: Callable[..., Any]) -> F:
    """``func`` compiled with numba (nopython, cached), or ``func`` itself if not enabled.

    ``callees`` name the globals of ``func`` that are core functions it calls; compiled, it
    calls their compiled forms (see the module docstring).  Interpreted, it calls the
    functions its module defines under those names, which must be the same functions.
    """
    missing = sorted(set(callees) - set(func.__code__.co_names))
    if missing:
        raise ValueError(f'{func.__qualname__} does not call {", ".join(missing)}')
    for name, callee in callees.items():
        if func.__globals__.get(name) is not callee:
            raise ValueError(f'{func.__qualname__} calls {name}, which in its module is not '
                             f'{callee.__qualname__}')
    if not enabled():
        return func
    return cast(F, _compile(func, tuple(sorted(callees.items()))))
