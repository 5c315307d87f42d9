"""Provenance carried by every output: version, command line, hashes of the setup and inputs."""
from __future__ import annotations

import hashlib
import json
import platform
import shlex
import sys
from datetime import datetime, timezone
from pathlib import Path

from nmsctl._version import __version__


def file_sha256(path) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


_SOURCES_SHA256: str | None = None


def sources_sha256() -> str:
    """SHA-256 of this installation's Python sources (relative paths and contents, sorted).

    The version number stays the same between development commits and local edits; the up-to-date
    check of ``nmsctl batch``/``slurm`` compares this instead, so results made by other code are
    made again. Computed once per process (about 1 MB of files).
    """
    global _SOURCES_SHA256
    if _SOURCES_SHA256 is None:
        root = Path(__file__).resolve().parent
        h = hashlib.sha256()
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode() + b"\0")
            h.update(f.read_bytes())
            h.update(b"\0")
        _SOURCES_SHA256 = h.hexdigest()
    return _SOURCES_SHA256


def command_line() -> str:
    """The command line of this process, shell-quoted."""
    argv = list(sys.argv)
    if argv:
        # `python -m nmsctl` runs nmsctl/__main__.py: record it as the command people type
        argv[0] = "nmsctl" if Path(argv[0]).name == "__main__.py" else Path(argv[0]).name
    return " ".join(shlex.quote(a) for a in argv)


def provenance(setup_path, input_files=(), extra=None) -> dict[str, str]:
    """A flat provenance record.

    Parameters
    ----------
    setup_path : path-like
        The setup XML; its hash is ``setup_sha256``.
    input_files : iterable of path-like
        Every other file read (model, data); hashed individually as ``input:<path>``.
    extra : dict, optional
        Added as is.

    The record ends with ``run_id``: the first 16 hex digits of the SHA-256 of the rest (as sorted
    JSON). Every file of one command carries the same record, so a reader can tell files of
    two runs apart (``nmsctl report``); two runs with the same record (same setup, inputs, code,
    command and second) compute the same numbers, so telling them apart does not matter.
    """
    rec = {
        "nmsctl_version": __version__,
        "command": command_line(),
        "created_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "python": platform.python_version(),
        "nmsctl_sources_sha256": sources_sha256(),
    }
    if setup_path is not None:
        rec["setup"] = str(Path(setup_path).resolve())
        rec["setup_sha256"] = file_sha256(setup_path)
    seen = set()
    for f in input_files:
        f = Path(f).resolve()
        if f in seen or not f.is_file():
            continue
        seen.add(f)
        rec[f"input:{f}"] = file_sha256(f)
    rec.update(extra or {})
    rec["run_id"] = hashlib.sha256(json.dumps(rec, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return rec
