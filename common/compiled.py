"""Compiling with numba where it can run: `njit` (numba.njit, or a stand-in that raises
`CompiledUnavailable` with a one-line reason where numba cannot be imported or cannot set up its
cache, so that every module using it still imports)."""
from __future__ import annotations

from common import _numba_cache  # noqa: F401  (NUMBA_CACHE_DIR before numba loads)


class CompiledUnavailable(RuntimeError):
    """numba cannot be imported, or cannot compile the kernels on this platform."""


def _stand_in(fn):
    def unavailable(*args, **kwargs):
        raise CompiledUnavailable(unavailable_reason())
    return unavailable


try:
    import numba
except Exception as exc:  # ImportError, or a broken llvmlite
    _IMPORT_ERROR: Exception | None = exc
    prange = range
else:
    _IMPORT_ERROR = None
    prange = numba.prange   # a parallel=True kernel's shared loop (range in a serial one)


def njit(**options):
    """numba.njit, or where numba cannot be imported or cannot set up its cache, a stand-in that
    raises CompiledUnavailable when called (so that this module always imports)."""
    def wrap(fn):
        global _IMPORT_ERROR
        if _IMPORT_ERROR is None:
            try:
                return numba.njit(**options)(fn)
            except Exception as exc:   # e.g. no writable cache folder for cache=True
                _IMPORT_ERROR = exc
        return _stand_in(fn)
    return wrap


def unavailable_reason() -> str:
    first = str(_IMPORT_ERROR).splitlines()[0] if str(_IMPORT_ERROR) else ""
    return (f"the compiled evaluator needs numba, which cannot run here: "
            f"{type(_IMPORT_ERROR).__name__}: {first}")


def unavailable() -> str | None:
    """Why numba cannot run here, as far as its import tells (None: it can)."""
    return unavailable_reason() if _IMPORT_ERROR is not None else None


def import_error() -> Exception | None:
    """Why numba cannot run here (None: it can, as far as is known yet)."""
    return _IMPORT_ERROR
