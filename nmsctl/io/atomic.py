"""Atomic file writing: a result file is either complete or absent, never half-written.

Outputs are first written to a hidden temporary file in the destination folder (same filesystem,
so the final :func:`os.replace` is atomic), flushed to disk, then renamed over the destination.
If anything goes wrong -- an exception, Ctrl-C -- the temporary file is removed and an existing
destination file is left untouched.
"""
from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path

from nmsctl import interrupts

__all__ = ["atomic_write", "atomic_path", "fsync_dir"]

_MAX_NAME_TRIES = 100


def _temp_name(path: Path, suffix: str) -> Path:
    # Hidden, next to the target, and recognisably tied to it for anyone listing the folder.
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}{suffix}")


def _open_temp(path: Path, binary: bool, newline, encoding):
    """Create and open a new temporary file next to ``path``; return the handle and its path."""
    for _ in range(_MAX_NAME_TRIES):
        tmp = _temp_name(path, ".tmp")
        try:
            # Exclusive creation ('x'), with the permissions a normally created file would get
            # from the umask (tempfile.mkstemp would leave the result readable by its owner only).
            if binary:
                return open(tmp, "xb"), tmp
            return open(tmp, "x", newline=newline, encoding=encoding or "utf-8"), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a unique temporary file next to {path}")


def fsync_dir(folder: Path) -> None:
    """Flush the directory entry of a rename to disk where the platform allows it."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return  # e.g. Windows cannot open directories; the rename is still atomic there
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _remove_quietly(path: Path) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


@contextmanager
def atomic_write(path, mode: str = "w", newline: str | None = None, encoding: str | None = None, *,
                 after_signal: bool = False):
    r"""Open a file for writing so that it appears at ``path`` only once fully written.

    Parameters
    ----------
    path : str or Path
        Destination file. Its folder must exist.
    mode : str, optional
        ``"w"`` (text, default) or ``"wb"`` (binary); ``"wt"`` is accepted as ``"w"``.
    newline : str or None, optional
        Passed to :func:`open` in text mode (use ``""`` to write ``\n`` untranslated).
    encoding : str or None, optional
        Text encoding; UTF-8 when None (independent of the platform's locale).
    after_signal : bool, optional
        Complete the write even after a termination signal was received (a record of what an
        interrupted command did, written on purpose); by default such a write is refused.

    Yields
    ------
    file object
        The open temporary file. On normal exit it is flushed, fsync'ed and renamed to ``path``;
        on any exception (including KeyboardInterrupt) it is deleted and ``path`` is untouched.

    Raises
    ------
    ValueError
        If ``mode`` is not a write mode, or text options are given for a binary mode.
    """
    if mode not in ("w", "wt", "wb"):
        raise ValueError(f"atomic_write mode must be 'w', 'wt' or 'wb', not {mode!r}")
    binary = "b" in mode
    if binary and (newline is not None or encoding is not None):
        raise ValueError("newline and encoding apply to text mode only")
    path = Path(path)
    handle, tmp = _open_temp(path, binary, newline, encoding)
    try:
        with handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        if not after_signal:
            interrupts.raise_if_signalled()
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise
    fsync_dir(path.parent)


@contextmanager
def atomic_path(path):
    """Give a temporary file name to write to; move it to ``path`` only on success.

    For writers that need a file name rather than a file object (h5py, matplotlib, ...).

    Parameters
    ----------
    path : str or Path
        Destination file. Its folder must exist.

    Yields
    ------
    Path
        A not-yet-existing hidden path in the same folder, ending with the same suffix as
        ``path`` (so writers that pick a format from the extension still work). The caller
        must create it. On normal exit it is fsync'ed and renamed to ``path``; on any exception
        (including KeyboardInterrupt) it is deleted and ``path`` is untouched.

    Raises
    ------
    FileNotFoundError
        If the block finished without creating the temporary file.
    """
    path = Path(path)
    tmp = _temp_name(path, path.suffix)
    while tmp.exists():  # practically never; 32 random bits
        tmp = _temp_name(path, path.suffix)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(
                f"nothing was written to the temporary file {tmp} for {path}")
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_BINARY", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        interrupts.raise_if_signalled()
        os.replace(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise
    fsync_dir(path.parent)


@contextmanager
def h5_file(path, *, atomic: bool = True):
    """Create an HDF5 file that is built in memory and written to disk in one ordinary write.

    HDF5 reacts badly to a write that fails half-way (a full disk, a file-size limit): h5py raises
    from deep inside the library and the process may crash at exit. Building the file image in
    memory first turns any disk failure into a plain :class:`OSError` (ENOSPC, EFBIG) of a Python
    write, which the commands report in one line.

    Parameters
    ----------
    path : str or Path
        Destination file; its folder must exist.
    atomic : bool, optional
        Write through :func:`atomic_write` (default) so the file is complete or absent.

    Yields
    ------
    h5py.File
        Open for writing; closed and written to ``path`` when the block ends without an exception.
    """
    import io

    import h5py

    buffer = io.BytesIO()
    h5 = h5py.File(buffer, "w")
    try:
        yield h5
    finally:
        h5.close()
    data = buffer.getbuffer()
    if atomic:
        with atomic_write(path, "wb") as fh:
            fh.write(data)
    else:
        with open(path, "wb") as fh:
            fh.write(data)
