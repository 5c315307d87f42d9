"""Shared click options and the error boundary of every subcommand."""
from __future__ import annotations

import functools
import logging
import sys

import click

from nmsctl.errors import NmsctlError

log = logging.getLogger("nmsctl")


def configure_logging(verbosity: int) -> None:
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("nmsctl: %(levelname)s: %(message)s" if verbosity > 1 else "nmsctl: %(message)s"))
    root = logging.getLogger("nmsctl")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def error_boundary(func):
    """Map our own exceptions to a clear message and exit code 2, without a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except NmsctlError as exc:
            click.echo(f"nmsctl: error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            click.echo("nmsctl: interrupted; no partial results were written", err=True)
            sys.exit(130)
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except Exception as exc:  # a bug of ours, not the user's: say so, traceback on -vv
            if logging.getLogger("nmsctl").level <= logging.DEBUG:
                raise
            click.echo(f"nmsctl: internal error: {type(exc).__name__}: {exc} (please report it; "
                       "run with -vv for the traceback)", err=True)
            sys.exit(1)

    return wrapper


def info(ctx: click.Context, message: str) -> None:
    """A progress/summary line on stderr unless -q."""
    if ctx.find_root().obj.get("verbosity", 0) >= 0:
        click.echo(message, err=True)


output_option = click.option(
    "-o", "--output", "output", type=click.Path(file_okay=False, writable=True), default=None,
    help="Results directory (overrides <resultsDirectory> in the setup).",
)
