"""numba where it is installed: a core function compiled, or the function itself.

The core writes each hot loop once, in plain Python on numbers and numpy arrays, and asks for
:func:`compiled` where speed matters (the cycle evaluation and the policy it steps).  Without
numba, or with ``RBLA_NO_JIT=1`` in the environment, the same function runs interpreted and
gives the same numbers; ``bench/bench_design.py`` measures both.  Compiled code is cached
beside the module (numba's ``cache=True``), so only the first process on a machine pays the
compile time.
"""

from __future__ import annotations

from collections.abc import Callable
import functools
import os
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


@functools.cache
def _compile(func: Callable[..., Any]) -> Callable[..., Any]:
    import numba

    return numba.njit(cache=True, nogil=True)(func)


def compiled(func: F) -> F:
    """``func`` compiled with numba (nopython, cached), or ``func`` itself if not enabled."""
    return cast(F, _compile(func)) if enabled() else func
