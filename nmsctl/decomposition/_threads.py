"""Best-effort control of the BLAS thread count (OpenBLAS as bundled with numpy/scipy wheels).

On a machine whose cores are busy with other work, multi-threaded OpenBLAS can be several
times slower than one thread (its threads spin waiting for each other). ``Decomposer`` takes
``n_threads`` and runs inside :func:`blas_threads`; where the library cannot be found (other
BLAS builds, other platforms) this does nothing.
"""
from __future__ import annotations

import ctypes
import os
from contextlib import contextmanager
from functools import lru_cache

_SYMBOLS = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads"),
)


@lru_cache(maxsize=1)
def _controls():
    try:
        with open("/proc/self/maps") as fh:
            maps = fh.read()
    except OSError:
        return ()
    paths = sorted({ln.split()[-1] for ln in maps.splitlines()
                    if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    out = []
    for p in paths:
        try:
            lib = ctypes.CDLL(p)
        except OSError:
            continue
        for get, set_ in _SYMBOLS:
            if hasattr(lib, get) and hasattr(lib, set_):
                g, s = getattr(lib, get), getattr(lib, set_)
                g.restype = ctypes.c_int
                s.argtypes = [ctypes.c_int]
                out.append((g, s))
                break
    return tuple(out)


def blas_thread_count() -> int | None:
    """Current OpenBLAS thread count (None when unknown)."""
    c = _controls()
    return int(c[0][0]()) if c else None


@contextmanager
def blas_threads(n: int | None):
    """Run a block with ``n`` BLAS threads (None: leave unchanged); restores the count after."""
    if n is None:
        yield
        return
    import numpy  # noqa: F401  (make sure numpy's BLAS is loaded before looking for it)

    ctl = _controls()
    before = [g() for g, _ in ctl]
    try:
        for _, s in ctl:
            s(max(1, int(n)))
        yield
    finally:
        for (_, s), b in zip(ctl, before):
            s(b)


def available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def resolve_threads(n):
    """``"auto"`` -> the cores not already busy (cores - 1-min load average, >= 1); else ``n``."""
    if n != "auto":
        return None if n is None else max(1, int(n))
    cores = available_cores()
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return cores
    return max(1, min(cores, int(round(cores - load))))
