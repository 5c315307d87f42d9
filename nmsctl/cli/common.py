"""Shared click options and the error boundary of every subcommand."""
from __future__ import annotations

import errno
import functools
import logging
import signal
import sys

import click

from nmsctl import interrupts
from nmsctl.errors import NmsctlError
from nmsctl.interrupts import Terminated

log = logging.getLogger("nmsctl")


def configure_logging(verbosity: int) -> None:
    """Log to stderr at the level of ``-q`` (-1), default (0), ``-v`` (1) or ``-vv`` (2)."""
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("nmsctl: %(levelname)s: %(message)s" if verbosity > 1 else "nmsctl: %(message)s"))
    root = logging.getLogger("nmsctl")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def install_signal_handlers() -> None:
    """SIGTERM/SIGHUP -> :class:`Terminated`, SIGINT -> KeyboardInterrupt, each also remembered
    (:mod:`nmsctl.interrupts`); SIGXFSZ ignored so a file-size limit is an error, not a crash.

    A signal that was held while this process started (a child of ``nmsctl batch``) is delivered
    when the handlers are installed: the command then stops at once, before doing anything, with
    the same line and exit code as a signal during its work.
    """
    interrupts.reset()
    if hasattr(signal, "SIGXFSZ"):
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        interrupts.install()
    except KeyboardInterrupt:
        _signalled(signal.SIGINT)
    except Terminated as exc:
        _signalled(exc.signum)


def _signalled(signum: int) -> None:
    """Say what a termination signal stopped, and exit 128 + signum.

    Before a commit: nothing was written. After one (the signal arrived during or just after the
    renames that put the results in place): the results are complete, and the line says where.
    """
    name = signal.Signals(signum).name
    done = interrupts.committed()
    if done:
        click.echo(f"nmsctl: {name} received after the results were written; they are complete "
                   f"({', '.join(done)})", err=True)
    elif signum == signal.SIGINT:
        click.echo("nmsctl: interrupted (SIGINT); no partial results were written", err=True)
    else:
        click.echo(f"nmsctl: terminated ({name}); no partial results were written", err=True)
    sys.exit(128 + signum)


def error_boundary(func):
    """Map our own exceptions to a clear message and exit code 2, without a traceback."""
    signalled = _signalled

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            out = func(*args, **kwargs)
        except NmsctlError as exc:
            click.echo(f"nmsctl: error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            signalled(signal.SIGINT)
        except Terminated as exc:
            signalled(exc.signum)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except Exception as exc:
            if interrupts.received() is not None:
                # the signal landed where it could not be raised (inside numba's compiler, a
                # callback) or its exception turned into another on its way out (pybind11 module
                # initialisation makes it 'ImportError: initialization failed'): what failed after
                # it is its consequence, not a bug to report
                signalled(interrupts.received())
            _report_exception(exc)
        signum = interrupts.received()
        if signum is not None:
            # lost where it arrived and received after the commit: the results are complete
            name = signal.Signals(signum).name
            done = interrupts.committed()
            click.echo(f"nmsctl: {name} received after the results were written; they are complete"
                       + (f" ({', '.join(done)})" if done else ""), err=True)
            sys.exit(128 + signum)
        return out

    return wrapper


def _report_exception(exc: Exception) -> None:
    """Print an exception that escaped a command and exit: 3 for a full disk, an exhausted memory
    and the like, else 1 (an internal error; re-raised for the traceback with -vv).
    """
    if isinstance(exc, MemoryError):
        # a resource limit, like a full disk: nothing was committed (results appear whole or not)
        click.echo("nmsctl: error: not enough memory for this work (a recording, trial or grid this large needs "
                   "more; use a machine with more memory, a shorter time range or fewer channels); no partial "
                   "results were written", err=True)
        sys.exit(3)
    if isinstance(exc, OSError):
        from nmsctl.io.commit import describe_os_error

        if exc.errno == errno.ENAMETOOLONG:  # a path given on the command line (setups check theirs)
            from nmsctl.check import path_length_problem, short_text

            reason = path_length_problem(exc.filename) if exc.filename else None
            click.echo(f"nmsctl: error: {short_text(str(exc.filename), 60)}: "
                       f"{reason or 'file name too long; shorten it'}", err=True)
            sys.exit(2)

        reason = describe_os_error(exc)
        if reason is not None:
            target = getattr(exc, "filename", None)
            click.echo(f"nmsctl: error: {reason}" + (f" while writing {target}" if target else "")
                       + "; files written before are untouched", err=True)
            sys.exit(3)
    # a bug of ours (an OSError too, when not a full disk or the like): say so, traceback on -vv
    if logging.getLogger("nmsctl").level <= logging.DEBUG:
        raise
    click.echo(f"nmsctl: internal error: {type(exc).__name__}: {exc} (please report it; "
               "run with -vv for the traceback)", err=True)
    sys.exit(1)


def info(ctx: click.Context, message: str) -> None:
    """A progress/summary line on stderr unless -q."""
    if ctx.find_root().obj.get("verbosity", 0) >= 0:
        click.echo(message, err=True)


output_option = click.option(
    "-o", "--output", "output", type=click.Path(), default=None,
    help="Results directory (overrides <resultsDirectory> in the setup).",
)

#: ``--check`` of the setup commands (run, calibrate): every check made before any work, nothing run
check_option = click.option("--check", is_flag=True, help="Validate the setup and its data files, run nothing.")


def print_template_option(kind: str, what: str):
    """``--print-template`` of a setup command: sets its ``template`` parameter to ``kind``."""
    return click.option("--print-template", "template", flag_value=kind, default=None,
                        help=f"Print a commented {what} template (it runs on the shipped example) and exit.")


def print_template(name: str) -> None:
    """Print the packaged template ``name`` with its example paths made absolute (it runs from any folder)."""
    from importlib import resources

    from nmsctl.examples import localise_template

    text = resources.files("nmsctl.setup").joinpath("templates", name).read_text()
    click.echo(localise_template(text), nl=False)


def kernels_cached() -> bool:
    """True when the compiled MTU kernels of this installation are in numba's cache directory."""
    import glob
    import hashlib
    import os

    import nmsctl.mtu as mtu_pkg

    src_dir = os.path.abspath(os.path.dirname(mtu_pkg.__file__))
    cache = os.environ.get("NUMBA_CACHE_DIR", "")
    if not cache:
        return True  # numba's default location: nothing we can tell
    # numba's layout for a user cache directory: <folder name>_<sha1 of the source folder>
    hashed = f"{os.path.basename(src_dir)}_{hashlib.sha1(src_dir.encode()).hexdigest()}"
    mirrored = os.path.splitdrive(src_dir)[1].lstrip(os.sep)  # older numba versions
    return any(glob.glob(os.path.join(cache, sub, "kernels.*.nbi")) for sub in (hashed, mirrored))


def announce_compilation(ctx: click.Context) -> None:
    """One line before the first run on a machine compiles the numerical kernels (≈ 30 s of silence otherwise)."""
    # on a terminal always (a person is waiting); in logs only with -v, so that scripted output is stable
    verbosity = ctx.find_root().obj.get("verbosity", 0)
    if (verbosity >= 1 or (verbosity >= 0 and sys.stderr.isatty())) and not kernels_cached():
        click.echo("nmsctl: compiling numerical kernels for this installation (first run only, about 30 s)", err=True)


#: Type of every --seed option: numpy takes any non-negative integer, but the seed is stored with
#: the results (HDF5 attributes, JSON), which hold at most a signed 64-bit integer.
SEED = click.IntRange(0, 2**63 - 1)


class FiniteFloat(click.FloatRange):
    """A float option that must be finite (click's FloatRange lets NaN through every bound).

    Used for every float option, so ``--duration nan`` is a usage error (exit 2) on every command
    instead of a crash or a silently NaN result.
    """

    name = "finite float"

    def _describe_range(self) -> str:
        # without bounds click would print "x<=None" in the help
        if self.min is None and self.max is None:
            return "finite"
        return super()._describe_range()

    def convert(self, value, param, ctx):
        """A finite number in the range (NaN and inf are usage errors)."""
        import math

        v = super().convert(value, param, ctx)
        if v is not None and not math.isfinite(v):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return v
