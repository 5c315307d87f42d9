"""Termination signals: raised as exceptions where they arrive, *and* remembered.

Python runs a signal handler between two bytecodes of the main thread, wherever that is. If it
is inside a weakref callback or a ``__del__`` (numba and h5py create and drop many), the
exception the handler raises is printed as "Exception ignored in ..." and lost, and the command
would go on to write complete results and exit 0 (observed on a SIGTERM during ``decompose``).
So the handler also records the signal, and :func:`raise_if_signalled` (called by the results
commit, before anything is swapped in) raises it again at a point where it cannot be lost.

A child started by ``nmsctl batch`` could be signalled before its Python had installed these
handlers (while importing), and die of the signal's default action (exit -15, not 143). So the
batch starts its children with the termination signals blocked (:func:`held_for_children`); a
signal sent meanwhile stays pending, and :func:`install` unblocks them once the handlers are in
place, so it is handled like any other.

The two renames of a results commit must not be split by a signal. Blocking the signals in the
main thread is not enough: numba and BLAS worker threads can take a process-directed signal,
and Python then runs the handler in the main thread anyway. So the commit runs :func:`deferred`:
the handler only records a signal that arrives inside, and it is raised when the section ends,
with the commit complete (:func:`mark_committed`), so that the command says its results are
complete instead of "no partial results were written".
"""
from __future__ import annotations

import signal
import sys
import threading
from contextlib import contextmanager

__all__ = ["TERMINATION_SIGNALS", "Terminated", "committed", "deferred", "handle", "held_for_children", "install",
           "mark_committed", "raise_if_signalled", "received", "reset"]

#: the signals that stop a command cleanly (SIGHUP where the platform has it)
TERMINATION_SIGNALS = frozenset(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))

_received: list[int] = []
_deferring = [0]  # depth of deferred() sections: the handler records, and does not raise
_committed: list[str] = []  # results directories committed by this command


class Terminated(BaseException):
    """Raised in the main thread when SIGTERM (or SIGHUP) arrives, so clean-up runs as for Ctrl-C.

    SLURM and other schedulers send SIGTERM at a time limit; like KeyboardInterrupt it is a
    BaseException, so no ``except Exception`` swallows it.
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


def _exception(signum: int) -> BaseException:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def handle(signum, frame=None):
    """Signal handler: remember the signal, then raise KeyboardInterrupt (SIGINT) or Terminated
    (inside a :func:`deferred` section: only remember it; it is raised when the section ends).
    """
    if not _received:
        _received.append(int(signum))
    if _deferring[0]:
        return
    raise _exception(signum)


@contextmanager
def deferred():
    """A critical section that no termination signal interrupts, whichever thread receives it.

    Inside, :func:`handle` records the signal and returns. When the section ends normally, a
    signal received (inside or before) is raised there; when it ends with an exception, that
    exception goes on (the recorded signal is still :func:`received`). In the main thread,
    Python's default SIGINT handler (library use, without :func:`install`) is replaced by
    :func:`handle` for the section, so that it defers too.
    """
    replaced = {}
    if threading.current_thread() is threading.main_thread():
        for s in TERMINATION_SIGNALS:
            if signal.getsignal(s) is signal.default_int_handler:
                replaced[s] = signal.signal(s, handle)
    _deferring[0] += 1
    try:
        yield
    finally:
        _deferring[0] -= 1
        for s, h in replaced.items():
            signal.signal(s, h)
    if not _deferring[0]:
        raise_if_signalled()


def mark_committed(where) -> None:
    """Record that this command's results in ``where`` are complete (a signal after it says so)."""
    _committed.append(str(where))


def committed() -> list[str]:
    """The results directories this command has committed (since :func:`reset`)."""
    return list(_committed)


_previous_hook = [sys.unraisablehook]


def _quiet_after_signal(unraisable) -> None:
    """``sys.unraisablehook``: once a termination signal was received, exceptions that cannot be
    raised (a signal landing in a destructor or a compiler callback, llvmlite objects torn down
    mid-compilation at exit) are not printed: the command's last line stays the one that says
    what happened. Before any signal, the previous hook reports them as usual.
    """
    if _received:
        return
    _previous_hook[0](unraisable)


def install() -> None:
    """Handle SIGTERM and SIGHUP, and SIGINT unless it was inherited ignored (a background job).

    Then unblock the handled signals (a child of ``nmsctl batch`` starts with them blocked, see
    :func:`held_for_children`): one that arrived before is delivered now, and raised here as
    KeyboardInterrupt or :class:`Terminated`.
    """
    if sys.unraisablehook is not _quiet_after_signal:
        _previous_hook[0] = sys.unraisablehook
        sys.unraisablehook = _quiet_after_signal
    handled = set()
    for name in ("SIGTERM", "SIGHUP"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), handle)
            handled.add(getattr(signal, name))
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, handle)
        handled.add(signal.SIGINT)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, handled)


@contextmanager
def held_for_children():
    """Block the termination signals in this thread while it starts child processes.

    A child inherits the blocked mask across ``fork``/``exec``: a signal sent to it before it has
    installed its handlers (an ``nmsctl`` child: :func:`install`) stays pending instead of killing
    it by its default action, and is handled once it is ready. Use it in a thread that is not the
    main thread (the main thread's own signals would wait until the block ends).
    """
    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover (Windows: no such signals)
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, TERMINATION_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def received() -> int | None:
    """The first termination signal received since :func:`reset` (None if none)."""
    return _received[0] if _received else None


def raise_if_signalled() -> None:
    """Raise the first termination signal received, if any (it may have been lost where it arrived)."""
    if _received:
        raise _exception(_received[0])


def reset() -> None:
    """Forget received signals and commits (a new command in the same process, e.g. in tests)."""
    _received.clear()
    _committed.clear()
    _deferring[0] = 0
