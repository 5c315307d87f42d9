"""nmsctl: neural-data-driven neuromusculoskeletal modelling."""
import os as _os

from nmsctl._version import __version__

__all__ = ["__version__"]


def _default_numba_cache_dir() -> str:
    """A per-user cache directory for compiled kernels (never inside the installed package).

    Caching next to the sources (numba's default) writes files into ``site-packages/nmsctl`` that
    pip does not know about; a later reinstall then leaves a folder of cache files behind that
    shadows the new install. ``NUMBA_CACHE_DIR`` set by the user wins.
    """
    base = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    path = _os.path.join(base, "nmsctl", "numba")
    try:
        _os.makedirs(path, exist_ok=True)
        if _os.access(path, _os.W_OK):
            return path
    except OSError:
        pass
    import tempfile

    return _os.path.join(tempfile.gettempdir(), f"nmsctl-numba-{_os.getuid() if hasattr(_os, 'getuid') else 'user'}")


# must happen before numba is first imported (it reads the variable once, at import)
_os.environ.setdefault("NUMBA_CACHE_DIR", _default_numba_cache_dir())
