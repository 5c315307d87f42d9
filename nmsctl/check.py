"""The one home of value checks shared by every reader, setup parser and command.

Each check either returns the (normalised) value or records/raises an :class:`~nmsctl.errors.Issue`
that names the file, the line and the element and says how to fix the value -- so that every path
through the code (setup XML, model XML, data files, command-line options) gives the same message
for the same mistake. Checks that take an ``issues`` list append to it and return ``None`` on
failure (so a parser can report all problems at once); without a list they raise
:class:`~nmsctl.errors.InputError`.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from nmsctl.errors import InputError, Issue

__all__ = [
    "NAME_PATTERN", "MAX_NAME_LENGTH", "RESERVED_NAMES", "check_name", "safe_name", "check_finite", "check_range",
    "check_finite_array", "parse_number", "inside",
]

#: Names that become file, folder or HDF5 group names (trials, muscles, grids, DOFs in file names):
#: letters, digits, '_', '-', '.', '+', starting with a letter or digit. No path separators, no
#: '..', no white space; checked before anything is written.
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+\-]*$")
MAX_NAME_LENGTH = 100
#: Names of files nmsctl writes at the top of a results directory, and names that Windows reserves.
RESERVED_NAMES = frozenset({
    "results.h5", "metrics.json", "calibration.json", "units.csv", "discharges.csv", "cst.sto",
    "decomposition.h5", "report.html", "summary.json", ".nmsctl-results",
    "con", "prn", "aux", "nul", *(f"com{i}" for i in range(1, 10)), *(f"lpt{i}" for i in range(1, 10)),
})


def _fail(issue: Issue, issues):
    if issues is None:
        raise InputError(issue)
    issues.append(issue)
    return None


def check_name(name, what: str, *, path=None, line=None, element=None, issues=None):
    """Check that ``name`` can safely become a file, folder or HDF5 group name.

    Parameters
    ----------
    name : str
        The name (a trial, muscle, grid...).
    what : str
        What it names, for the message (e.g. ``"trial name"``).
    path, line, element : optional
        Where it came from (setup file, line, element), or ``element="--muscle"`` for an option.
    issues : list of Issue, optional
        Collect the problem here instead of raising.

    Returns
    -------
    str or None
        ``name`` when it is safe; None (problem appended to ``issues``) otherwise.
    """
    def bad(reason):
        return _fail(Issue(path, line, element,
                           f"{what} {name!r} {reason}; use letters, digits, '_', '-', '.' or '+', starting "
                           f"with a letter or digit, at most {MAX_NAME_LENGTH} characters (names become file "
                           "and folder names in the results directory)"), issues)

    if not isinstance(name, str) or name == "":
        return bad("is empty")
    if len(name) > MAX_NAME_LENGTH:
        return _fail(Issue(path, line, element, f"{what} {name[:20]!r}... is {len(name)} characters long; "
                           f"shorten it to at most {MAX_NAME_LENGTH}"), issues)
    if "/" in name or "\\" in name:
        return bad("contains a path separator")
    if ".." in name:
        return bad("contains '..'")
    if not NAME_PATTERN.match(name):
        return bad("contains characters that are not allowed")
    stem = name.lower()
    if stem in RESERVED_NAMES or stem.split(".")[0] in RESERVED_NAMES:
        return bad("is reserved (nmsctl or the operating system uses it)")
    return name


def safe_name(text: str, default: str = "data") -> str:
    """Map arbitrary text (e.g. a file's stem) to a name that passes :func:`check_name`.

    Characters outside the safe set become '_'; a leading non-alphanumeric gets a prefix; the
    result is cut to :data:`MAX_NAME_LENGTH`. Used for *default* names only: names a user gives
    are checked, not silently changed.
    """
    s = re.sub(r"[^A-Za-z0-9_.+\-]", "_", str(text)).replace("..", "_")
    if not s or not s[0].isalnum():
        s = f"{default}_{s}" if s else default
    s = s[:MAX_NAME_LENGTH]
    if s.lower() in RESERVED_NAMES or s.lower().split(".")[0] in RESERVED_NAMES:
        s = f"{default}_{s}"[:MAX_NAME_LENGTH]
    return s


def parse_number(text, what: str, *, path=None, line=None, element=None, issues=None):
    """Parse a finite decimal number from text; a comma decimal separator gets its own advice."""
    s = "" if text is None else str(text).strip()
    try:
        value = float(s)
    except ValueError:
        hint = (f"use a point as the decimal separator ({s.replace(',', '.')!r})" if re.fullmatch(r"[+-]?\d+,\d*", s)
                else "write a decimal number such as 0.015 or 1e-3")
        return _fail(Issue(path, line, element, f"{what} {s!r} is not a number; {hint}"), issues)
    if not math.isfinite(value):
        return _fail(Issue(path, line, element, f"{what} is {s!r}; give a finite number"), issues)
    return value


def check_finite(value, what: str, *, path=None, line=None, element=None, issues=None):
    """A single finite float (NaN and +-inf rejected)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return _fail(Issue(path, line, element, f"{what} {value!r} is not a number"), issues)
    if not math.isfinite(v):
        return _fail(Issue(path, line, element, f"{what} is {v!r}; give a finite number"), issues)
    return v


def check_range(value, what: str, low=None, high=None, *, low_open=False, high_open=False, unit="",
                path=None, line=None, element=None, issues=None):
    """A finite float inside [low, high] (open ends when ``low_open``/``high_open``)."""
    v = check_finite(value, what, path=path, line=line, element=element, issues=issues)
    if v is None:
        return None
    below = low is not None and (v <= low if low_open else v < low)
    above = high is not None and (v >= high if high_open else v > high)
    if below or above:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        interval = f"{'(' if low_open or low is None else '['}{lo}, {hi}{')' if high_open or high is None else ']'}"
        u = f" {unit}" if unit else ""
        return _fail(Issue(path, line, element, f"{what} = {v:g}{u} is outside {interval}{u}; give a value inside it"),
                     issues)
    return v


def check_finite_array(values, what: str, *, path=None, line=None, element=None, issues=None):
    """An array without NaN or infinite entries; the message counts the bad entries and names the first."""
    a = np.asarray(values, dtype=float)
    bad = ~np.isfinite(a)
    if bad.any():
        first = np.unravel_index(int(np.argmax(bad)), a.shape) if a.ndim else ()
        return _fail(Issue(path, line, element, f"{what} has {int(bad.sum())} non-finite values (first at index "
                           f"{tuple(int(i) for i in first)}: {a[first]!r}); replace them with finite numbers"), issues)
    return a


def inside(path, folder) -> bool:
    """True when ``path`` resolves to ``folder`` or to something below it (symlinks followed)."""
    p, f = Path(path).resolve(), Path(folder).resolve()
    return p == f or f in p.parents
