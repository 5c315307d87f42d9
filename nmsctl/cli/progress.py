"""Progress for long commands: a bar on a terminal, plain lines otherwise; warnings once.

Any command can adopt it::

    from nmsctl.cli.progress import Progress
    with Progress(ctx, total=len(items), desc="batch", unit="setup") as bar:
        for item in items:
            ...
            bar.advance(f"{item}: ok")

On a TTY (stderr) with ``tqdm`` installed a progress bar is drawn and messages are printed above
it; otherwise each ``advance`` writes one plain line ``desc [i/n] message`` (no timestamps, so
logs of two runs compare with diff). ``-q`` silences both; ``-v`` adds :meth:`Progress.detail`
lines. :class:`WarningTally` prints a repeated warning once, with its count.
"""
from __future__ import annotations

import sys
from collections import Counter

import click

__all__ = ["Progress", "WarningTally", "verbosity", "stderr_is_tty"]


def verbosity(ctx: click.Context | None) -> int:
    """-1 for -q, 0 default, 1 for -v, 2 for -vv (0 outside a click context)."""
    if ctx is None:
        return 0
    obj = ctx.find_root().obj or {}
    return int(obj.get("verbosity", 0))


def stderr_is_tty() -> bool:
    """Whether standard error is a terminal (False when it cannot tell)."""
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """Counted progress over ``total`` steps.

    Parameters
    ----------
    ctx : click.Context or None
        For the verbosity (-q / -v).
    total : int or None
        None when the count is not known beforehand (the bar then only counts).
    desc : str
        Short label (the command name).
    unit : str
        What is counted, for the bar.
    bar : bool, optional
        Force the bar on/off (default: stderr is a terminal and tqdm is importable).
    """

    def __init__(self, ctx, total: int | None, desc: str, unit: str = "step", *, bar: bool | None = None):
        self.v = verbosity(ctx)
        self.total, self.desc, self.unit, self.n = (None if total is None else int(total)), desc, unit, 0
        self._bar = None
        want = stderr_is_tty() if bar is None else bar
        if want and self.v >= 0:
            try:
                from tqdm import tqdm
            except ImportError:  # plain lines then
                tqdm = None
            if tqdm is not None:
                self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=sys.stderr, leave=True,
                                 dynamic_ncols=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def write(self, message: str) -> None:
        """A line that is always shown (unless -q), above the bar when there is one."""
        if self.v < 0:
            return
        if self._bar is not None:
            self._bar.write(message, file=sys.stderr)
        else:
            click.echo(message, err=True)

    def detail(self, message: str, level: int = 1) -> None:
        """A line shown only with -v (level 1) or -vv (level 2)."""
        if self.v >= level:
            self.write(message)

    def advance(self, message: str | None = None, n: int = 1) -> None:
        """Count ``n`` steps done; ``message`` says what finished."""
        self.n += n
        if self._bar is not None:
            self._bar.update(n)
            if message:
                self._bar.write(message, file=sys.stderr)
        elif message and self.v >= 0:
            count = f"{self.n}" if self.total is None else f"{self.n}/{self.total}"
            click.echo(f"{self.desc} [{count}] {message}", err=True)

    def close(self) -> None:
        """End the progress bar (if one was drawn)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None


class WarningTally:
    """Collect warnings and print each distinct one once, with how often it occurred."""

    def __init__(self):
        self.counts: Counter = Counter()

    def add(self, message: str) -> None:
        """Count one occurrence of ``message``."""
        self.counts[message] += 1

    def lines(self, prefix: str = "warning: ") -> list[str]:
        """Each distinct message once, with its count when repeated."""
        return [f"{prefix}{m}" + (f" (× {c})" if c > 1 else "") for m, c in self.counts.items()]
