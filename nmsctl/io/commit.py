"""All-or-nothing results directories.

Every command that writes results builds the *complete* new directory in a hidden staging folder
beside the target (same filesystem), then swaps it in with two renames, keeping the previous
directory until the swap has succeeded::

    parent/.NAME.nmsctl-stage-XXXX   <- everything is written here
    parent/NAME                      -> parent/.NAME.nmsctl-old-XXXX   (rename 1)
    parent/.NAME.nmsctl-stage-XXXX   -> parent/NAME                    (rename 2)
    parent/.NAME.nmsctl-old-XXXX     removed

So a reader sees either the previous results or the new ones, never a mixture; files of an earlier
run never linger (the directory is replaced as a whole). An exclusive lock on
``parent/.NAME.nmsctl-lock`` is held from the start of the command to the end of the swap, so two
commands writing the same directory cannot interleave: the second one stops at once with an error.
A directory that exists, is not empty and was not written by nmsctl (no ``.nmsctl-results``
marker) is never replaced. Leftovers of a process killed with SIGKILL (a stage or an old
directory) are cleaned up, or the previous results restored, by the next command under the lock.

No termination signal splits the two renames: they run in :func:`nmsctl.interrupts.deferred`
(a signal received meanwhile, by whichever thread, is raised once the swap is complete, and the
command then says its results are complete). Only SIGKILL or a power loss can stop a process
between them; the previous results are then in ``.NAME.nmsctl-old-XXXX``, which readers point to
(:func:`interrupted_commit`) and the next command under the lock moves back.
"""
from __future__ import annotations

import errno
import json
import os
import secrets
import shutil
from contextlib import contextmanager
from pathlib import Path

from nmsctl import interrupts
from nmsctl.check import path_length_problem, short_text
from nmsctl.errors import InputError, Issue, NmsctlError
from nmsctl.io.atomic import fsync_dir

__all__ = ["MARKER", "OutputError", "results_transaction", "files_transaction", "check_not_inputs", "describe_os_error",
           "interrupted_commit", "read_marker", "manifest_problems"]

MARKER = ".nmsctl-results"
_STAGE = ".nmsctl-stage-"
_OLD = ".nmsctl-old-"

try:  # POSIX advisory locks; on other platforms the lock is a no-op
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None


class OutputError(NmsctlError):
    """Results could not be written (disk full, file-size limit, I/O error). Exit code 3.

    The previous results directory, if any, is untouched when this is raised.
    """

    exit_code = 3


_SPACE_ERRNOS = {errno.ENOSPC, errno.EFBIG, getattr(errno, "EDQUOT", errno.ENOSPC)}


def describe_os_error(exc: BaseException) -> str | None:
    """A one-line reason when ``exc`` is (or wraps) a no-space / file-too-large / I/O failure."""
    code = getattr(exc, "errno", None)
    text = str(exc)
    if code == errno.ENOSPC or "No space left" in text or "errno = 28" in text:
        return "no space left on the device"
    if code == errno.EFBIG or "File too large" in text or "errno = 27" in text:
        return "file too large (a file-size limit, e.g. ulimit -f, was reached)"
    if code == getattr(errno, "EDQUOT", -1) or "Disk quota" in text:
        return "disk quota exceeded"
    if code == errno.EIO:
        return "input/output error"
    if code == errno.EROFS or "Read-only file system" in text:
        return "read-only file system"
    if code in (errno.EACCES, errno.EPERM):
        return "permission denied"
    return None


def check_not_inputs(outputs, inputs, *, what="output"):
    """Refuse outputs that are one of the input files (or inside an input folder).

    Parameters
    ----------
    outputs : iterable of (Path, str)
        Each output path and where it was named (e.g. ``"setup.xml:12: <calibratedModel>"``).
    inputs : iterable of Path
        Every file the command reads.

    Raises
    ------
    InputError
        Listing every output that would overwrite an input.
    """
    resolved = {}
    for p in inputs:
        try:
            resolved[Path(p).resolve()] = Path(p)
        except OSError:
            continue
    issues = []
    for out, where in outputs:
        o = Path(out).resolve()
        if o in resolved:
            issues.append(Issue(None, None, None, f"{where}: {what} {o} is also an input of this command; "
                                "nmsctl never writes a file it reads: choose another path"))
    if issues:
        raise InputError(issues)


def _lock(lock_path: Path):
    """Take the exclusive lock of a results directory, or raise InputError naming its holder.

    The lock file is removed again on release (so nothing is left beside the results); a process
    that opened the file just before it was removed would lock a dead inode, so after locking we
    check that the path still names the inode we hold, and start over if not.
    """
    for _ in range(20):
        try:
            fh = open(lock_path, "a+")
        except FileNotFoundError:  # the folder was just removed by a failed command that had made it
            lock_path.parent.mkdir(parents=True, exist_ok=True)
            continue
        if fcntl is None:  # pragma: no cover
            return fh
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.seek(0)
            holder = fh.read().strip() or "another process"
            fh.close()
            raise InputError.at(None, None, None,
                                f"results directory {lock_path.parent / lock_path.name[1:-len('.nmsctl-lock')]} is "
                                f"being written by {holder}; wait for it to finish or choose another results "
                                "directory (-o)") from None
        try:
            same = os.fstat(fh.fileno()).st_ino == os.stat(lock_path).st_ino
        except FileNotFoundError:
            same = False
        if same:
            fh.seek(0)
            fh.truncate()
            fh.write(f"nmsctl pid {os.getpid()}\n")
            fh.flush()
            return fh
        fh.close()
    raise InputError.at(None, None, None, f"could not lock {lock_path}; try again")


def _unlock(fh, lock_path: Path) -> None:
    try:
        os.unlink(lock_path)  # while still holding it: see _lock
    except OSError:
        pass
    try:
        fh.close()
    except OSError:  # pragma: no cover
        pass


def _recover(results_dir: Path) -> None:
    """Restore or clean up what a killed (SIGKILL, power loss) earlier command left beside the target."""
    parent, name = results_dir.parent, results_dir.name
    olds = sorted(parent.glob(f".{name}{_OLD}*"))
    if olds and not results_dir.exists():
        os.replace(olds[0], results_dir)  # killed between the two renames: the previous results come back
        olds = olds[1:]
    for leftover in [*olds, *parent.glob(f".{name}{_STAGE}*")]:
        shutil.rmtree(leftover, ignore_errors=True)


def _fsync_tree(root: Path) -> dict:
    """Flush every file below ``root`` to disk; return its manifest (see :func:`manifest_problems`)."""
    import hashlib

    files = {}
    for dirpath, _dirs, names in os.walk(root):
        for f in names:
            path = os.path.join(dirpath, f)
            h, size = hashlib.sha256(), 0
            fd = os.open(path, os.O_RDONLY)
            try:
                while block := os.read(fd, 1 << 20):
                    h.update(block)
                    size += len(block)
                os.fsync(fd)
            finally:
                os.close(fd)
            files[Path(path).relative_to(root).as_posix()] = {"size": size, "sha256": h.hexdigest()}
        fsync_dir(Path(dirpath))
    return files


def read_marker(results_dir) -> dict | None:
    """The marker of a results directory (command, commit id, manifest of its files), or None
    when it has none or it cannot be read (results of an older nmsctl, or not nmsctl's).
    """
    try:
        out = json.loads((Path(results_dir) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    return out if isinstance(out, dict) else None


def manifest_problems(results_dir, marker: dict | None = None, *, only=None) -> list[str] | None:
    """How the files of ``results_dir`` differ from the manifest its commit wrote.

    Parameters
    ----------
    results_dir : path-like
    marker : dict, optional
        :func:`read_marker` of it (read here when not given).
    only : iterable of str, optional
        Check only these files (relative names, e.g. ``results.h5``): each must be in the manifest.

    Returns
    -------
    list of str or None
        None when there is no manifest (results of an older nmsctl); else one line per file that
        is missing or whose size or SHA-256 differs, e.g. ``"results.h5 is 1000 bytes, its run
        wrote 182345"`` (empty: the files are what the commit wrote). Files added since (a
        report inside the results) are not looked at.
    """
    import hashlib

    rd = Path(results_dir)
    marker = read_marker(rd) if marker is None else marker
    files = marker.get("files") if isinstance(marker, dict) else None
    if not isinstance(files, dict):
        return None
    names = sorted(files) if only is None else list(only)
    out = []
    for name in names:
        rec = files.get(name)
        if not isinstance(rec, dict):
            out.append(f"{name} is not in the manifest of its commit")
            continue
        path = rd / name
        try:
            size = path.stat().st_size
        except OSError:
            out.append(f"{name} is missing")
            continue
        if size != rec.get("size"):
            out.append(f"{name} is {size} bytes, its commit wrote {rec.get('size')}")
            continue
        h = hashlib.sha256()
        try:
            with open(path, "rb") as fh:
                while block := fh.read(1 << 20):
                    h.update(block)
        except OSError as e:
            out.append(f"{name} cannot be read ({e.strerror})")
            continue
        if h.hexdigest() != rec.get("sha256"):
            out.append(f"{name} differs from what its commit wrote (SHA-256)")
    return out


def _marker_command(folder: Path) -> str | None:
    """The command named by ``folder``'s marker file (``"?"`` when unreadable), or None without one."""
    marker = folder / MARKER
    if not marker.is_file():
        return None
    try:
        return str(json.loads(marker.read_text()).get("command", "?"))
    except (OSError, ValueError, AttributeError):
        return "?"


def prepare_results_dir(results_dir, *, where: str = "results directory", inside=()) -> Path:
    """Resolve and check a results directory before any work is done (exit 2 on problems).

    ``inside``: results directories this one may lie in (a report inside the run it shows). Any
    other nesting is refused both ways, since a results directory is replaced as a whole: one
    inside another command's results would be deleted when that command runs again, and
    replacing one that holds another command's results would delete those.
    """
    # realpath: a symlink anywhere in the path (or the directory itself being one) must not let
    # the containment and input checks compare different spellings of the same place
    given = os.path.abspath(os.path.expanduser(str(results_dir)))
    reason = path_length_problem(given)
    if reason:
        raise InputError.at(None, None, None, f"{where} {short_text(given, 60)}: {reason}")
    rd = Path(os.path.realpath(given))
    shown = given if given == str(rd) else f"{given} (= {rd})"
    if rd == Path(rd.anchor) or str(rd) in ("/dev", "/proc", "/sys") or rd.is_relative_to("/dev") \
            or rd.is_relative_to("/proc") or rd.is_relative_to("/sys"):
        raise InputError.at(None, None, None, f"{where} {shown} is not a place for results; name a new or "
                            "earlier nmsctl results directory")
    if rd.exists() and not rd.is_dir():
        raise InputError.at(None, None, None, f"{where} {shown} exists and is not a directory; choose another path")
    for anc in rd.parents:
        if anc.exists():
            if not anc.is_dir():
                raise InputError.at(None, None, None, f"{where} {shown}: {anc} is a file, not a directory; "
                                    "choose another path")
            if not os.access(anc, os.W_OK | os.X_OK) and not (rd.parent.exists() and rd.parent != anc):
                raise InputError.at(None, None, None, f"{where} {shown}: cannot create it in {anc} (not writable); "
                                    "choose a writable place")
            break
    if rd.is_dir() and any(rd.iterdir()) and not (rd / MARKER).exists():
        raise InputError.at(None, None, None,
                            f"{where} {shown} exists, is not empty and was not written by nmsctl (no {MARKER} "
                            "file); nmsctl replaces a results directory as a whole, so name a new or empty "
                            "directory, or an earlier nmsctl results directory")
    allowed = {Path(os.path.realpath(d)) for d in inside}
    for anc in rd.parents:
        cmd = _marker_command(anc)
        if cmd is not None and anc not in allowed:
            raise InputError.at(None, None, None,
                                f"{where} {shown} lies inside {anc}, the results of an earlier `nmsctl {cmd}`, "
                                "which replaces that directory as a whole (and would delete these results); "
                                "choose a directory outside it")
    if rd.is_dir() and (rd / MARKER).exists():
        for sub in sorted(rd.iterdir()):
            cmd = _marker_command(sub) if sub.is_dir() and not sub.is_symlink() else None
            if cmd is not None and cmd != "report":  # a report of these results goes with them
                raise InputError.at(None, None, None,
                                    f"{where} {shown} holds {sub}, the results of an `nmsctl {cmd}`, which "
                                    "replacing it would delete; move them out first or choose another directory")
    return rd


@contextmanager
def results_transaction(results_dir, *, command: str, inputs=(), where: str = "results directory", hold=()):
    """Build a results directory completely, then swap it in atomically.

    Parameters
    ----------
    results_dir : str or Path
        The directory to (re)place.
    command : str
        The nmsctl command, recorded in the marker file.
    inputs : iterable of Path
        Files the command reads: none may lie inside ``results_dir`` (the directory is replaced).
    where : str
        How the directory was named (for messages), e.g. ``"setup.xml:5: <resultsDirectory>"``.
    hold : iterable of Path
        Other results directories whose lock is held too, for the whole block: those that contain
        ``results_dir`` (a report written inside the run it shows), so that they cannot be
        replaced, taking the new directory with them, while it is being built.

    Yields
    ------
    Path
        An empty staging directory: write every output below it. When the block ends without an
        exception the staging directory becomes ``results_dir``; on any exception (including
        KeyboardInterrupt and SIGTERM) it is deleted and ``results_dir`` is left as it was.

    Raises
    ------
    InputError
        The results directory cannot be used (see :func:`prepare_results_dir`), is locked by
        another command, or contains one of the inputs.
    OutputError
        Writing failed for lack of space, a file-size limit or an I/O error.
    """
    rd = prepare_results_dir(results_dir, where=where, inside=hold)
    bad = [p for p in inputs if p is not None and Path(p).exists()
           and (rd == Path(p).resolve() or rd in Path(p).resolve().parents)]
    if bad:
        raise InputError([Issue(None, None, None, f"input {Path(p).resolve()} lies inside the results directory "
                                f"{rd}, which this command replaces; move it or choose another results "
                                "directory (-o)") for p in bad])
    # folders this command creates for the results: removed again (when empty) if it fails, so
    # that a refused or interrupted command leaves nothing behind
    created = [a for a in [rd.parent, *rd.parent.parents] if not os.path.lexists(a)]
    try:
        rd.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        _remove_empty(created)
        raise InputError.at(None, None, None, f"{where} {rd}: cannot create {rd.parent} ({e.strerror}); "
                            "choose a writable place") from None
    done = False
    try:
        with _transaction(rd, command, where, hold) as stage:
            yield stage
        done = True
    finally:
        if not done:
            _remove_empty(created)


def _remove_empty(folders) -> None:
    """Remove ``folders`` (deepest first) while they are empty; stop at the first that is not."""
    for f in folders:
        try:
            os.rmdir(f)
        except OSError:
            return


@contextmanager
def _transaction(rd: Path, command: str, where: str, hold):
    """:func:`results_transaction` once ``rd``'s parent exists: the locks, the stage, the swap."""
    held = []
    try:
        for h in dict.fromkeys(Path(os.path.realpath(h)) for h in hold):
            held.append((_lock(h.parent / f".{h.name}.nmsctl-lock"), h.parent / f".{h.name}.nmsctl-lock"))
    except BaseException:
        for fh, lp in held:
            _unlock(fh, lp)
        raise
    lock_path = rd.parent / f".{rd.name}.nmsctl-lock"
    try:
        lock = _lock(lock_path)
    except BaseException as e:
        for fh, lp in held:
            _unlock(fh, lp)
        if isinstance(e, OSError):
            raise InputError.at(None, None, None, f"{where} {rd}: cannot write in {rd.parent} ({e.strerror}); "
                                "choose a writable place") from None
        raise
    stage = None
    try:
        _recover(rd)
        stage = rd.parent / f".{rd.name}{_STAGE}{secrets.token_hex(4)}"
        stage.mkdir()
        try:
            yield stage
            files = _fsync_tree(stage)
            with open(stage / MARKER, "w") as fh:
                # every file with its size and SHA-256: what "up to date" and the report check
                json.dump({"command": command, "pid": os.getpid(), "commit_id": secrets.token_hex(8),
                           "files": files}, fh, indent=1, sort_keys=True)
                fh.write("\n")
                fh.flush()
                os.fsync(fh.fileno())
            fsync_dir(stage)
        except OSError as e:
            reason = describe_os_error(e)
            if reason is None:
                raise
            raise OutputError(f"{reason} while writing {getattr(e, 'filename', None) or rd}; the previous "
                              f"results in {rd} are untouched") from None
        interrupts.raise_if_signalled()  # a signal whose exception was lost (see nmsctl.interrupts)
        try:
            _swap(stage, rd)  # a signal during it is raised once it is complete
        finally:
            if not stage.exists():  # swapped in: nothing to clean up
                stage = None
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        _unlock(lock, lock_path)
        for fh, lp in held:
            _unlock(fh, lp)


@contextmanager
def files_transaction(target):
    """A set of files written next to ``target`` that appear together or not at all.

    For commands whose output is a file plus companions (``simulate hdemg -o sim.h5`` also writes
    ``sim_truth.csv``): yields a hidden staging folder beside ``target``; every file written there
    is moved next to ``target`` when the block succeeds, with SIGINT/SIGTERM/SIGHUP deferred during
    the renames (:func:`nmsctl.interrupts.deferred`), and the folder is removed in every case.
    """
    target = Path(os.path.realpath(os.path.expanduser(str(target))))
    stage = target.parent / f".{target.name}{_STAGE}{secrets.token_hex(4)}"
    stage.mkdir()
    try:
        try:
            yield stage
        except OSError as e:
            reason = describe_os_error(e)
            if reason is None:
                raise
            raise OutputError(f"{reason} while writing {getattr(e, 'filename', None) or target}; files written "
                              "before are untouched") from None
        names = sorted(p.name for p in stage.iterdir())
        interrupts.raise_if_signalled()
        with interrupts.deferred():  # the files appear together, whichever thread takes a signal
            for name in names:
                os.replace(stage / name, target.parent / name)
            interrupts.mark_committed(target)
            fsync_dir(target.parent)
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _swap(stage: Path, rd: Path) -> None:
    """The two renames and the removal of the previous results, as one step that no termination
    signal interrupts (:func:`nmsctl.interrupts.deferred`: whichever thread takes a SIGINT,
    SIGTERM or SIGHUP, it is raised once everything is done, and the command is then known to
    have committed ``rd``).
    """
    with interrupts.deferred():
        old = None
        if rd.exists():
            old = rd.parent / f".{rd.name}{_OLD}{secrets.token_hex(4)}"
            os.replace(rd, old)
        try:
            os.replace(stage, rd)
        except OSError:
            if old is not None:
                os.replace(old, rd)
            raise
        interrupts.mark_committed(rd)
        fsync_dir(rd.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def interrupted_commit(results_dir) -> Path | None:
    """The previous results of ``results_dir`` left aside by a commit killed between its two
    renames (SIGKILL, power loss) while ``results_dir`` is missing, or None.

    For readers: the next command writing ``results_dir`` moves them back under its lock.
    """
    rd = Path(os.path.abspath(os.path.expanduser(str(results_dir))))
    if rd.exists() or not rd.parent.is_dir():
        return None
    olds = sorted(rd.parent.glob(f".{rd.name}{_OLD}*"))
    return olds[0] if olds else None
