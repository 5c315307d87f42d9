"""nmsctl: neural-data-driven neuromusculoskeletal modelling."""
import os as _os

from nmsctl._version import __version__

__all__ = ["__version__"]


def _sources_stamp() -> str:
    """A short hash of this installation's source files (names, sizes, modification times).

    numba re-validates a cached kernel against its own file only, so a kernel that inlines a
    helper from another module would stay stale after that module changes; one cache folder per
    state of the sources rules that out.
    """
    import hashlib

    root = _os.path.dirname(_os.path.abspath(__file__))
    h = hashlib.sha1(root.encode())
    for folder, dirs, files in sorted(_os.walk(root)):
        dirs.sort()
        for f in sorted(files):
            if f.endswith(".py"):
                st = _os.stat(_os.path.join(folder, f))
                h.update(f"{_os.path.relpath(_os.path.join(folder, f), root)}:{st.st_size}:{st.st_mtime_ns};".encode())
    return h.hexdigest()[:16]


def _default_numba_cache_dir() -> str:
    """The per-user cache directory for compiled kernels (never inside the installed package).

    Caching next to the sources (numba's default) writes files into ``site-packages/nmsctl`` that
    pip does not know about; a later reinstall then leaves a folder of cache files behind that
    shadows the new install. ``NUMBA_CACHE_DIR`` set by the user wins.
    """
    base = _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache")
    return _os.path.join(base, "nmsctl", "numba", _cache_stamp())


def _cache_stamp() -> str:
    return f"{__version__}-{_sources_stamp()}"


def _temporary_numba_cache_dir() -> str:
    """``$TMPDIR/nmsctl-numba-UID`` when it is a folder of this user's that they alone can write
    and that can be written; otherwise a fresh private folder next to it.

    The name is predictable and the temporary directory shared: a folder another user made there
    (or a file) would send numba back to caching inside the package, or let that user plant
    cache files (pickles) that this user's commands then load.
    """
    import stat
    import tempfile

    uid = _os.getuid() if hasattr(_os, "getuid") else None
    base = tempfile.gettempdir()
    path = _os.path.join(base, f"nmsctl-numba-{uid if uid is not None else 'user'}")
    try:
        _os.makedirs(path, mode=0o700, exist_ok=True)
        st = _os.lstat(path)
        usable = stat.S_ISDIR(st.st_mode) and (uid is None or st.st_uid == uid)
        if usable and uid is not None and st.st_mode & 0o022:
            _os.chmod(path, stat.S_IMODE(st.st_mode) & ~0o022)  # ours (an older nmsctl made it)
    except OSError:
        usable = False
    if usable and cache_dir_problem(path) is None:
        return path
    try:
        return tempfile.mkdtemp(prefix=f"nmsctl-numba-{uid if uid is not None else 'user'}-", dir=base)
    except OSError:
        return path


def cache_dir_problem(path: str) -> str | None:
    """Why the folder ``path`` cannot hold numba's cache (None: it can be created and written).

    A real write is tried (``os.access`` says yes to root on a read-only folder); the probe file
    is removed at once.
    """
    try:
        _os.makedirs(path, exist_ok=True)
        # random, not only the pid: another host sharing the folder (a cluster's home) may run a
        # process of the same pid, and a probe left by a killed process must not block its pid
        probe = _os.path.join(path, f".nmsctl-write-test-{_os.getpid()}-{_os.urandom(6).hex()}")
        _os.close(_os.open(probe, _os.O_WRONLY | _os.O_CREAT | _os.O_EXCL, 0o600))
        _os.unlink(probe)
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def _resolve_numba_cache_dir() -> tuple[str, tuple[str, str, str] | None]:
    """The folder numba caches in, and the redirect when the folder wanted cannot be written.

    Wanted: ``NUMBA_CACHE_DIR`` when set and not empty (numba takes an empty value for unset and
    would cache inside the package), else the per-user folder. When it cannot be written, numba
    would silently cache inside the installed package; the kernels go to a private temporary
    folder instead, one subfolder per state of the sources as in the per-user folder.
    """
    wanted = _os.environ.get("NUMBA_CACHE_DIR") or _default_numba_cache_dir()
    problem = cache_dir_problem(wanted)
    if problem is None:
        return wanted, None
    stand_in = _os.path.join(_temporary_numba_cache_dir(), _cache_stamp())
    if stand_in == wanted or cache_dir_problem(stand_in) is not None:
        return wanted, None  # nothing better to offer; numba's own fallback applies
    return stand_in, (wanted, problem, stand_in)


#: ``(folder wanted, reason, folder used instead)`` when the cache folder wanted
#: (``NUMBA_CACHE_DIR`` or the per-user one) cannot be written, else None. The commands say so
#: in a warning; ``nmsctl warmup`` refuses (exit 3), since what it compiles would not be kept.
NUMBA_CACHE_REDIRECT: tuple[str, str, str] | None
# numba reads the variable when it is first imported ...
_os.environ["NUMBA_CACHE_DIR"], NUMBA_CACHE_REDIRECT = _resolve_numba_cache_dir()


def _point_imported_numba_at_cache() -> None:
    """... so when numba came first (``import numba, nmsctl``), set its config too.

    Otherwise numba caches next to the sources and checks a kernel only against its own file:
    after an edit of a helper that a kernel inlines, that kernel would be loaded stale.
    """
    import sys

    if "numba" in sys.modules:
        from numba.core import config

        if not config.CACHE_DIR or NUMBA_CACHE_REDIRECT is not None:
            config.CACHE_DIR = _os.environ["NUMBA_CACHE_DIR"]


_point_imported_numba_at_cache()
