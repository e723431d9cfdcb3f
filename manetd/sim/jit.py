"""Optional compilation of numeric loop kernels with numba (the ``sim`` extra).

:func:`compiled` returns a function compiled by ``numba.njit`` when numba is
installed and the plain Python function itself otherwise: the same code either way,
compiled about two orders of magnitude faster. A kernel written as plain loops over
a handful of items (a laser beam against the few walls and bodies in its range) does
not fit numpy, whose cost per call is a few microseconds however small the arrays;
compiled, the simulator's ray casting takes ~10 us a tick instead of ~200 us.

A kernel is split into compiled steps like the numpy code it mirrors: a call from
one compiled function to another is a native call, and where the calls show in a
kernel's timing (the line extraction's, a few for every piece of a scan) its steps
are :func:`inlined`.

Compiled code is cached next to the module (``cache=True``), so only the first run
on a machine compiles (about a second). ``NUMBA_DISABLE_JIT=1`` runs the plain
Python code (for debugging; the tests run both and compare them).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

F = TypeVar("F", bound=Callable[..., Any])


def compiled(fn: F) -> F:
    """``fn`` compiled by numba (nopython mode, cached, releases the GIL), or ``fn``
    itself when numba is not installed."""
    try:
        import numba
    except ImportError:
        return fn
    return cast(F, numba.njit(cache=True, nogil=True)(fn))


def inlined(fn: F) -> F:
    """:func:`compiled`, and copied into every compiled function that calls it
    (numba's ``inline="always"``): a loop kernel's step with many array arguments,
    called in its loops, costs no call (each array argument is several machine words)."""
    try:
        import numba
    except ImportError:
        return fn
    return cast(F, numba.njit(cache=True, nogil=True, inline="always")(fn))


def plain(fn: F) -> F:
    """The plain Python function behind a :func:`compiled` one (itself if it was not
    compiled)."""
    return cast(F, getattr(fn, "py_func", fn))


def is_compiled(fn: Callable[..., Any]) -> bool:
    """Whether ``fn`` (a :func:`compiled` function) runs compiled (numba is installed)."""
    return plain(fn) is not fn
