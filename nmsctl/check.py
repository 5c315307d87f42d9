"""The one home of value checks shared by every reader, setup parser and command.

Each check either returns the (normalised) value or records/raises an :class:`~nmsctl.errors.Issue`
that names the file, the line and the element and says how to fix the value -- so that every path
through the code (setup XML, model XML, data files, command-line options) gives the same message
for the same mistake. Checks that take an ``issues`` list append to it and return ``None`` on
failure (so a parser can report all problems at once); without a list they raise
:class:`~nmsctl.errors.InputError`.
"""
from __future__ import annotations

import difflib
import errno
import math
import os
import re
from pathlib import Path

import numpy as np

from nmsctl.errors import InputError, Issue

__all__ = [
    "NAME_PATTERN", "MAX_NAME_LENGTH", "RESERVED_NAMES", "check_name", "safe_name", "unique_names", "check_finite", "check_range",
    "check_finite_array", "parse_number", "inside", "check_calibration_range", "path_length_problem",
    "short_text", "line_at", "input_file_problem", "interval_text", "plain", "MAX_EMG_CHANNELS", "MAX_SPLINE_NODES",
    "mtu_parameter_problem", "MTU_UNITS",
]

#: Names that become file, folder or HDF5 group names (trials, muscles, grids, DOFs in file names):
#: letters, digits, '_', '-', '.', '+', starting with a letter or digit. No path separators, no
#: '..', no white space; checked before anything is written.
# fullmatch: "$" would also match before a final newline ("t1\n" passed)
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+\-]*")
MAX_NAME_LENGTH = 100
#: Names of files nmsctl writes at the top of a results directory, and names that Windows reserves.
RESERVED_NAMES = frozenset({
    "results.h5", "metrics.json", "calibration.json", "units.csv", "discharges.csv", "cst.sto",
    "decomposition.h5", "report.html", "summary.json", ".nmsctl-results",
    "con", "prn", "aux", "nul", *(f"com{i}" for i in range(1, 10)), *(f"lpt{i}" for i in range(1, 10)),
})


#: Most channels an HD-EMG grid or recording may have (channel numbers and layouts are checked
#: against it before any list or array of that size is built).
MAX_EMG_CHANNELS = 4096
#: Most B-spline nodes along one coordinate of an imported model (5 degree spacing over a full
#: turn is 73).
MAX_SPLINE_NODES = 1000
#: Limits of the file system when it cannot be asked (POSIX NAME_MAX and PATH_MAX on Linux).
_NAME_MAX, _PATH_MAX = 255, 4096


def short_text(text: str, limit: int = 20) -> str:
    """``text`` itself, or its first ``limit`` characters and '...' when longer (for messages)."""
    return text if len(text) <= limit else text[:limit] + "..."


def line_at(raw: bytes, offset: int) -> int:
    """The 1-based line of byte ``offset`` in ``raw``, lines ending in LF, CRLF or a lone CR (as
    ``str.splitlines`` and editors count them), for messages about undecodable bytes.
    """
    before = raw[:offset]
    return before.count(b"\n") + before.count(b"\r") - before.count(b"\r\n") + 1


def input_file_problem(what: str, name: str, path) -> str | None:
    """Why the input file ``name`` (resolved: ``path``) cannot be read, as a message, or None.

    Too long a name (:func:`path_length_problem`; the name shortened), a folder, something that
    is not a regular file (a device, a pipe), a broken symbolic link (its target gone, or a
    loop), or nothing there: e.g. ``"model file 'm.xml' is a
    folder, not a file (looked at /x/m.xml); name the file inside it"``. ``what`` names the
    file's role (``"model file"``).
    """
    reason = path_length_problem(path)
    if reason:
        return f"{what} '{short_text(name)}': {reason}"
    p = Path(path)
    if p.is_file():
        return None
    if p.is_dir():
        return f"{what} '{name}' is a folder, not a file (looked at {p}); name the file inside it"
    if p.exists():
        return f"{what} '{name}' is not a regular file (a device or a pipe: {p}); name a file"
    if p.is_symlink():  # there, but what it points to is not
        try:
            p.resolve(strict=True)
            loop = False
        except RuntimeError:  # Python < 3.13
            loop = True
        except OSError as e:
            loop = e.errno == errno.ELOOP
        if loop:
            return (f"{what} '{name}' is a symbolic link that leads back to itself ({p}); point it at "
                    "the file, or name the file")
        return (f"{what} '{name}' is a symbolic link to {os.readlink(p)}, which does not exist ({p}); "
                "point it at the file, or name the file")
    return f"{what} '{name}' not found (looked for {p})"


def path_length_problem(path) -> str | None:
    """Why the file system cannot hold ``path`` because of its length, or None.

    A component longer than the file system's NAME_MAX bytes (or the whole path longer than
    PATH_MAX) makes every ``stat``/``open`` fail with "File name too long"; checked before such a
    path is looked at, so that it is reported as an input problem.

    Parameters
    ----------
    path : str or Path
        The path, absolute or relative.

    Returns
    -------
    str or None
        E.g. ``"its part 'bbbbbbbbbbbbbbbbbbbb...' is 300 bytes long, more than the 255 the file
        system allows; shorten it"``.
    """
    raw = os.fsencode(str(path))
    name_max, path_max = _NAME_MAX, _PATH_MAX
    try:  # the limits of the file system the path would be on (nearest existing folder)
        probe = Path(os.path.abspath(str(path)))
        while not os.path.isdir(probe) and probe != probe.parent:
            probe = probe.parent
        name_max = os.pathconf(probe, "PC_NAME_MAX")
        path_max = os.pathconf(probe, "PC_PATH_MAX")
    except (OSError, ValueError):
        pass
    for part in raw.split(b"/"):
        if len(part) > name_max:
            shown = short_text(os.fsdecode(part))
            return (f"its part '{shown}' is {len(part)} bytes long, more than the {name_max} the file system "
                    "allows; shorten it")
    if len(raw) >= path_max:
        return f"the path is {len(raw)} bytes long, more than the {path_max - 1} the file system allows; shorten it"
    return None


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
    if not NAME_PATTERN.fullmatch(name):
        return bad("contains characters that are not allowed")
    stem = name.lower()
    if stem in RESERVED_NAMES or stem.split(".")[0] in RESERVED_NAMES:
        return bad("is reserved (nmsctl or the operating system uses it)")
    return name


def unique_names(names, kind: str, *, context: str = "", path=None, line=None, element=None, issues=None) -> list:
    """The one rule for every name list of a setup or model: each name once.

    A name given twice in a list (tracked or predicted MTUs, DOFs, a DOF's MTUs, a calibration
    group, a mapping's channels, decomposition channels) would count twice -- a tracked MTU
    solved twice over, a DOF's moment added twice -- so it is an error: one :class:`Issue` per
    repeated name, e.g. ``"MTU 'soleus_r' listed twice; list each MTU once"``.

    Parameters
    ----------
    names : str or sequence
        White-space separated text, or the items themselves (shown with ``str``, quoted when
        they are text).
    kind : str
        What the items are, for the message (``"MTU"``, ``"DOF"``, ``"channel"``).
    context : str, optional
        Said after "listed twice" (e.g. ``" in this step (its moments would count twice)"``).
    path, line, element, issues : optional
        Where the list is, and the list that collects the problems (raised without it).

    Returns
    -------
    list
        The items in their first order, each once (so that later checks report a name once).
    """
    items = names.split() if isinstance(names, str) else list(names)
    counts: dict = {}
    for item in items:
        counts[item] = counts.get(item, 0) + 1
    problems = []
    for item, n in counts.items():
        if n > 1:
            shown = f"'{item}'" if isinstance(item, str) else str(item)
            times = "twice" if n == 2 else f"{n} times"
            problems.append(Issue(path, line, element, f"{kind} {shown} listed {times}{context}; list each {kind} once"))
    if problems and issues is None:
        raise InputError(problems)
    if issues is not None:
        issues.extend(problems)
    return list(counts)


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


def plain(value) -> str:
    """``value`` as a user reads it: numbers and arrays as plain Python numbers and lists (never
    ``np.float64(0.5)`` or ``array([...])``), text quoted, bytes decoded, long text shortened.
    """
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, float):
        return f"{value:g}"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_finite(value, what: str, *, path=None, line=None, element=None, issues=None):
    """A single finite float (NaN and +-inf rejected)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return _fail(Issue(path, line, element, f"{what} {plain(value)} is not a number"), issues)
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
                           f"{tuple(int(i) for i in first)}: {plain(a[first])}); replace them with finite numbers"), issues)
    return a


#: units of the MTU parameters in messages
MTU_UNITS = {"optimal_fibre_length": " m", "tendon_slack_length": " m", "max_isometric_force": " N",
             "max_contraction_velocity": " optimal fibre lengths/s", "em_delay": " s"}


def mtu_parameter_problem(attr: str, value: float) -> str | None:
    """Why an MTU parameter's value is not admissible (:data:`nmsctl.specs.MTU_RANGES`), or None.

    The one check behind the model reader and the importers, e.g. ``"maxIsometricForce = 1e+308
    is outside its admissible range (0, 100000] N; fix the value"``. ``attr`` is the attribute
    name (``max_isometric_force``); the pennation angle is in radians and shown in degrees; NaN
    is not judged here (parse_number reports it where it is read).
    """
    from nmsctl.specs import MTU_RANGES

    for a, lo, hi, lo_open, hi_open, label in MTU_RANGES:
        if a != attr:
            continue
        v = float(value)
        if math.isnan(v):
            return None
        if (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi):
            rng = interval_text(lo, hi, lo_open, hi_open)
            if attr == "pennation_angle":
                v, rng = math.degrees(v), "[0, 90) degrees"
            return f"{label} = {v:g} is outside its admissible range {rng}{MTU_UNITS.get(attr, '')}; fix the value"
        return None
    return None


def interval_text(lo, hi, lo_open, hi_open) -> str:
    """``[lo, hi]``, ``(lo, hi]``, ... for messages."""
    return f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def _round_in(x: float, up: bool, digits: int = 4) -> float:
    """``x`` to ``digits`` significant digits, rounded up (a lower end) or down (an upper end)."""
    if x == 0 or not math.isfinite(x):
        return x
    scale = 10.0 ** (digits - 1 - math.floor(math.log10(abs(x))))
    return (math.ceil(x * scale) if up else math.floor(x * scale)) / scale


def _within(v, lo, hi, lo_open, hi_open) -> bool:
    return (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)


def is_admissible(value, admissible) -> bool:
    """Whether ``value`` lies in ``admissible`` = ``(low, high, low_open, high_open)``
    (:data:`nmsctl.specs.ADMISSIBLE`); NaN never does.
    """
    return _within(value, *admissible)


def check_calibration_range(name: str, lo: float, hi: float, admissible, *, base=None, mtu_names=None,
                            path=None, line=None, element=None, issues=None):
    """Check that every value a calibrated parameter can take is one the model accepts.

    Parameters
    ----------
    name : str
        The parameter's XML name (``c1``, ``damping`` ...).
    lo, hi : float
        The range of ``<absolute>`` (the values) or ``<relative>`` (factors on each MTU's value);
        ``lo < hi`` already checked.
    admissible : tuple
        ``(low, high, low_open, high_open)``: what the model reader accepts
        (:data:`nmsctl.specs.ADMISSIBLE`).
    base : array_like, optional
        For a relative range: the model values of the MTUs the parameter sets (``mtu_names``
        names them); the values are ``factor * base``.

    Returns
    -------
    tuple or None
        ``(lo, hi)``; None (problem appended to ``issues``) when some value would leave the
        admissible range, since the optimiser may reach either end of the range and a calibrated
        model with such a value could not be read back.
    """
    a_lo, a_hi, lo_open, hi_open = admissible
    adm = interval_text(a_lo, a_hi, lo_open, hi_open)
    if base is None:
        if _within(lo, *admissible) and _within(hi, *admissible):
            return lo, hi
        return _fail(Issue(path, line, element, f"range [{lo:g}, {hi:g}] for {name} leaves its admissible range "
                           f"{adm} (a calibrated model with such a value cannot be read); give a range inside it"),
                     issues)
    base = np.asarray(base, dtype=float)
    names = list(mtu_names) if mtu_names is not None else [str(i) for i in range(base.size)]
    for b, m in zip(base, names):
        for f in (lo, hi):
            if not _within(f * b, *admissible):
                # the factors that keep every MTU inside: the admissible range divided by each
                # MTU's value, intersected (relative factors are > 0)
                (f_lo, fl_open), (f_hi, fh_open) = (0.0, True), (math.inf, True)
                for bb in base[base != 0]:
                    (e_lo, o_lo), (e_hi, o_hi) = sorted([(a_lo / bb, lo_open), (a_hi / bb, hi_open)])
                    f_lo, fl_open = (e_lo, o_lo) if e_lo > f_lo else (f_lo, fl_open or (e_lo == f_lo and o_lo))
                    f_hi, fh_open = (e_hi, o_hi) if e_hi < f_hi else (f_hi, fh_open or (e_hi == f_hi and o_hi))
                # shown with 4 significant digits rounded inward, so that the printed ends are safe
                fix = (f"give factors inside {interval_text(_round_in(f_lo, up=True), _round_in(f_hi, up=False), fl_open, fh_open)}"
                       " for this step's MTUs" if f_lo < f_hi else "use an <absolute> range")
                return _fail(Issue(path, line, element,
                                   f"relative range [{lo:g}, {hi:g}] for {name} gives {name} = {f * b:g} for MTU "
                                   f"'{m}' (model value {b:g}), outside its admissible range {adm}; {fix}"), issues)
    return lo, hi


def check_compounded_range(name: str, reach: dict, admissible, earlier_steps, *, path=None, line=None,
                           element="relative", issues=None):
    """Check the values a parameter can reach over several calibration steps.

    Each step starts from the previous step's result, so a relative range multiplies the earlier
    steps' ranges (and applies to an earlier absolute range's values).

    Parameters
    ----------
    name : str
        The parameter's XML name.
    reach : dict
        ``{mtu: (lowest, highest)}`` value this step's relative range can give, the earlier steps
        included.
    admissible : tuple
        ``(low, high, low_open, high_open)`` (:data:`nmsctl.specs.ADMISSIBLE`).
    earlier_steps : list of str
        The steps whose ranges this one compounds.

    Returns
    -------
    bool
        True when every reachable value is admissible; else False (problem appended to
        ``issues``, or raised).
    """
    out = [(m, a, b) for m, (a, b) in reach.items() if not (_within(a, *admissible) and _within(b, *admissible))]
    if not out:
        return True
    shown = ", ".join(f"{m} [{a:.4g}, {b:.4g}]" for m, a, b in out[:3]) + (f", ... ({len(out) - 3} more)"
                                                                          if len(out) > 3 else "")
    steps = ", ".join(repr(s) for s in earlier_steps)
    _fail(Issue(path, line, element, f"{name}: this step's factors apply to the values calibrated in step {steps}, "
                f"so the ranges multiply and the values can reach {shown}, outside the admissible "
                f"{interval_text(*admissible)}; narrow the ranges or give this step an <absolute> range"), issues)
    return False


def inside(path, folder) -> bool:
    """True when ``path`` resolves to ``folder`` or to something below it (symlinks followed)."""
    p, f = Path(path).resolve(), Path(folder).resolve()
    return p == f or f in p.parents


def results_dir_clashes(targets) -> list[Issue]:
    """Setups of one batch or job array that would write the same results directory, or one
    inside another's (the outer one's commit replaces it as a whole, with the inner results).

    Parameters
    ----------
    targets : iterable of (setup, results directory)
        A results directory may be None (unknown: not checked).

    Returns
    -------
    list of Issue
        One per clashing setup, naming the other.
    """
    seen = []
    issues = []
    for setup, rd in targets:
        if rd is None:
            continue
        real = Path(os.path.realpath(rd))
        for other_setup, other in seen:
            if real == other and Path(os.path.realpath(setup)) == Path(os.path.realpath(other_setup)):
                issues.append(Issue(setup, None, None, f"is given twice (twice the same results directory {rd}): "
                                    "a shell pattern and its name, or two patterns that match it; name each setup once"))
            elif real == other:
                issues.append(Issue(setup, None, None, f"writes the same results directory {rd} as {other_setup}; "
                                    "give the setups distinct names or results directories"))
            elif other in real.parents or real in other.parents:
                outer, inner = (other_setup, setup) if other in real.parents else (setup, other_setup)
                issues.append(Issue(setup, None, None, f"its results directory {rd} and that of {other_setup} "
                                    f"({other}) lie one inside the other: writing {outer}'s would replace "
                                    f"{inner}'s; give them results directories side by side"))
            else:
                continue
            break
        seen.append((setup, real))
    return issues


__all__ += ["results_dir_clashes"]

__all__ += ["MIN_EMG_RATE_HZ", "MAX_EMG_RATE_HZ", "MIN_EMG_DURATION_S", "check_emg_record"]

#: Lowest sampling rate (Hz) and shortest record (s) the HD-EMG decomposition accepts.
MIN_EMG_RATE_HZ = 500.0
MIN_EMG_DURATION_S = 1.0
#: Highest sampling rate (Hz) the HD-EMG decomposition accepts and a decomposition file may give
#: (HD-EMG amplifiers sample at 2-25 kHz; as the upper rate of :func:`check_sampling`). It bounds
#: the record length in samples that the 24 h limit of the decomposition readers allows.
MAX_EMG_RATE_HZ = 2e5


def check_emg_record(n_samples: int, n_channels: int, fs: float, *, source=None):
    """Check that an HD-EMG record of this shape and rate can be decomposed.

    The one check behind both ``nmsctl decompose`` and its ``--check`` (and
    :meth:`~nmsctl.decomposition.Decomposer.fit`), so that both refuse the same records with the
    same message.

    Parameters
    ----------
    n_samples, n_channels : int
        Shape of the (selected, cropped) EMG, samples x channels.
    fs : float
        Sampling rate in Hz.
    source : str or Path, optional
        Where the EMG came from, for the message.

    Raises
    ------
    InputError
        The first problem found: a sampling rate that is not positive, too low for MUAPs or above
        :data:`MAX_EMG_RATE_HZ`, a
        record shorter than :data:`MIN_EMG_DURATION_S`, or fewer samples than channels.
    """
    if not math.isfinite(fs) or fs <= 0:
        raise InputError(Issue(source, None, "fs", f"sampling rate {fs:g} Hz must be a positive number"))
    if fs > MAX_EMG_RATE_HZ:
        raise InputError(Issue(source, None, "fs", f"sampling rate {fs:g} Hz is above {MAX_EMG_RATE_HZ:g} Hz, more "
                               "than any HD-EMG amplifier (2048 Hz is usual); check the value and its unit"))
    if fs < MIN_EMG_RATE_HZ:
        raise InputError(Issue(source, None, "fs", f"sampling rate {fs:g} Hz is too low for HD-EMG "
                               "decomposition (MUAPs need >= 1000 Hz; 2048 Hz is usual); check the value"))
    if n_samples < MIN_EMG_DURATION_S * fs:
        raise InputError(Issue(source, None, None, f"the EMG has {n_samples} samples ({n_samples / fs:.2f} s); "
                               f"at least {MIN_EMG_DURATION_S:g} s is needed (10 s or more for reliable units)"))
    if n_samples < n_channels:
        raise InputError(Issue(source, None, None, f"the EMG has {n_samples} rows and {n_channels} columns; "
                               "expected samples x channels (transpose it?)"))


__all__ += ["check_sampling", "check_covers", "check_duration", "check_unit_interval", "check_outliers",
            "check_angle_units"]


# --------------------------------------------------------------------------------------------
# Time series: sampling, coverage, units, outliers. Each returns a list of Issues (empty when
# fine) so that a reader can report every problem of every file at once.

def _line_of(table, row):
    return table.line_of(row) if hasattr(table, "line_of") else None


def check_sampling(table, what: str, *, min_rate: float, max_rate: float = 2e5, gap_factor: float = 2.5,
                   max_drift: float = 0.5, min_rows: int = 2) -> list[Issue]:
    """Time column of ``table`` (an :class:`nmsctl.io.sto.Table`): enough rows, a plausible
    sampling rate and no gaps.

    Parameters
    ----------
    table : Table
    what : str
        What the file holds, for the message (e.g. ``"EMG"``).
    min_rate, max_rate : float
        Plausible sampling rates in Hz; outside them the time column is probably in another unit
        (milliseconds give a rate 1000 times too low) or the data are too coarse.
    gap_factor : float
        A step longer than ``gap_factor`` times the median step is a gap. Rounded time stamps
        (e.g. 2048 Hz written with 4 decimals) jitter by less than one step, never by 2.5.
    max_drift : float
        Without gaps, every stamp must lie within ``max_drift`` sampling intervals of the
        least-squares constant-rate line through them (variable frame rates, clock drift).
    min_rows : int

    Returns
    -------
    list of Issue
    """
    path, t = table.path, np.asarray(table.time, dtype=float)
    if t.size < min_rows:
        return [Issue(path, table.first_data_line or None, None,
                      f"{what} file has {t.size} data row(s); at least {min_rows} are needed (a time series, "
                      "not one instant); give the complete file")]
    dt = np.diff(t)
    med = float(np.median(dt))
    if not med > 0:
        return []  # non-increasing time is reported by the reader
    rate = 1.0 / med
    issues = []
    if rate < min_rate or rate > max_rate:
        span = f"{t[0]:g}-{t[-1]:g}"
        hint = ""
        if rate < min_rate and rate * 1000 >= min_rate and t[-1] - t[0] > 60:
            hint = (f" The time column looks like milliseconds (it spans {span} for {t.size} rows): "
                    "divide it by 1000 so that time is in seconds.")
        elif rate > max_rate:
            hint = f" The time column looks like it is not in seconds (it spans {span}): convert it to seconds."
        issues.append(Issue(path, table.label_line or None, "column 'time'",
                            f"{what} sampled every {med:g} s ({rate:.4g} Hz), outside the plausible "
                            f"{min_rate:g}-{max_rate:g} Hz.{hint or f' Give {what} sampled at {min_rate:g} Hz or more.'}"))
        return issues
    big = np.flatnonzero(dt > gap_factor * med)
    if big.size:
        r = int(big[0])
        issues.append(Issue(path, _line_of(table, r + 1), "column 'time'",
                            f"{what} time jumps from {t[r]:g} to {t[r + 1]:g} s ({dt[r] / med:.1f} sampling "
                            f"intervals; {big.size} such gap(s) in all): the sampling must be uniform; fill the "
                            "gap (interpolate) or split the trial with <timeRange>"))
        return issues
    # Without gaps, the stamps must follow one constant rate: the least-squares line through them
    # (not the median step, whose rounding error would add up over long records) must be within
    # half a sampling interval of every stamp. Stamps rounded to a tenth of a step pass easily.
    i = np.arange(t.size, dtype=float)
    slope, intercept = np.polyfit(i, t, 1)
    residual = np.abs(t - (intercept + slope * i))
    worst = int(np.argmax(residual))
    if residual[worst] > max_drift * slope:
        issues.append(Issue(path, _line_of(table, worst), "column 'time'",
                            f"{what} time stamps are not uniform: row {worst + 1} ({t[worst]:g} s) is "
                            f"{residual[worst] / slope:.2f} sampling intervals away from a constant rate of "
                            f"{1 / slope:.6g} Hz; resample the file to a constant rate"))
    return issues


def check_duration(table, min_seconds: float, what: str, why: str) -> list[Issue]:
    """``table`` spans at least ``min_seconds`` (e.g. a raw EMG record long enough for its envelope
    filter; a 30-sample record gave a negative "envelope" and an internal message).

    Parameters
    ----------
    table : Table
    min_seconds : float
    what : str
        What the file holds (``"raw EMG"``).
    why : str
        Why that long, for the message (``"an envelope low-passed at 6 Hz (lowPass in run.xml line 8)"``).
    """
    t = np.asarray(table.time, dtype=float)
    if t.size < 2:
        return []  # reported by check_sampling
    duration = float(t[-1] - t[0])
    if duration >= min_seconds:
        return []
    return [Issue(table.path, None, "column 'time'",
                  f"{what} record of {t.size} samples spans {duration:.3g} s, too short for {why}, which needs at "
                  f"least {min_seconds:.3g} s; give a longer record")]


def check_covers(table, start: float, end: float, what: str, *, element=None) -> list[Issue]:
    """``table``'s time covers ``[start, end]`` (to within one of its sampling intervals), so that
    nothing is extrapolated; values held beyond the ends would be silently wrong.
    """
    t = np.asarray(table.time, dtype=float)
    if t.size < 2:
        return []  # reported by check_sampling
    tol = float(np.median(np.diff(t))) + 1e-9
    if t[0] > start + tol or t[-1] < end - tol:
        return [Issue(table.path, None, element,
                      f"{what} cover {t[0]:g}-{t[-1]:g} s but the trial uses {start:g}-{end:g} s; "
                      f"give a file that covers the trial or set <timeRange start=... end=...> within "
                      f"{max(t[0], start):g}-{min(t[-1], end):g} s")]
    return []


#: Highest peak over the channels of an envelope file below which the envelopes do not look
#: normalised to a maximal contraction: MVC-normalised envelopes of a task peak at 0.3-1 in some
#: muscle (the highest channel peaks at 0.59-1 in every file of ../shared/data and
#: example_data/, single channels as low as 0.03).
LOW_ENVELOPE_PEAK = 0.1


def check_unit_interval(table, columns, what: str, *, error_above: float = 1.5,
                        warn_below: float = -0.01, tiny: float = 1e-3,
                        low_peak: float = LOW_ENVELOPE_PEAK) -> tuple[list[Issue], list[str]]:
    """Excitations must lie in [0, 1].

    Values above ``error_above`` (e.g. an envelope in percent, or not normalised) are errors;
    values in (1, error_above] and below ``warn_below`` become a warning with their count (they
    are clipped to [0, 1] by the model), and so does a channel whose maximum is below ``tiny``
    (an envelope in volts), and so does the case where every one of three or more channels peaks
    at exactly 1 (each normalised to its own maximum in this recording), unless one of them stays
    at 1 for more than max(5 samples, 1 % of them): that is an envelope clipped at 1. When the
    highest peak over all the channels is below ``low_peak`` (but not every channel below
    ``tiny``, which has its own warning), one warning names that channel, its peak and its time:
    the envelopes look unnormalised or very low. Returns (issues, warnings).
    """
    issues, warnings = [], []
    for j in columns:
        x = table.data[:, j]
        label = table.labels[j]
        above = x > 1.0 + 1e-6  # rounding of a normalised envelope written with few digits
        n_above = int(above.sum())
        mx = float(x.max())
        if 0 < mx < tiny:
            warnings.append(f"{table.path.name if table.path else what}: column '{label}': maximum {mx:.3g} over "
                            f"the whole file: the envelope does not look normalised (volts?); excitations this "
                            "small give almost no force")
        if not n_above and not (x < warn_below).any():
            continue
        if mx > error_above:
            r = int(np.argmax(x))
            unit = " (it looks like percent: divide by 100)" if 5 < mx <= 150 else ""
            issues.append(Issue(table.path, _line_of(table, r), f"column '{label}'",
                                f"{what} must lie in [0, 1] but {n_above} of {x.size} samples are above 1 "
                                f"(max {mx:g} in row {r + 1}){unit}; normalise the envelope (e.g. to the "
                                "maximum over the session) or give type=\"raw\" to let nmsctl compute it"))
            continue
        if n_above:
            warnings.append(f"{table.path.name if table.path else what}: column '{label}': {n_above} of {x.size} "
                            f"samples above 1 (max {mx:.4g} at {float(table.time[int(np.argmax(x))]):g} s); clipped to 1")
        n_below = int((x < warn_below).sum())
        if n_below:
            warnings.append(f"{table.path.name if table.path else what}: column '{label}': {n_below} of {x.size} "
                            f"samples below {warn_below:g} (min {float(x.min()):.4g} at "
                            f"{float(table.time[int(np.argmin(x))]):g} s); clipped to 0")
    peaks = [float(table.data[:, j].max()) for j in columns]
    if peaks and tiny <= max(peaks) < low_peak:
        k = int(np.argmax(peaks))
        j = columns[k]
        t_peak = float(table.time[int(np.argmax(table.data[:, j]))])
        warnings.append(f"{table.path.name if table.path else what}: the envelopes look unnormalised or very low: the "
                        f"highest peak of the {len(peaks)} channel{'s' if len(peaks) > 1 else ''} used is "
                        f"{peaks[k]:.3g} (column '{table.labels[j]}' at {t_peak:g} s), below {low_peak:g}; "
                        "MVC-normalised envelopes of a task peak at 0.3-1 in some muscle: normalise to a maximal "
                        "contraction or to the session's maximum (or calibrate the strength)")
    # an envelope divided by its own maximum touches 1 at one sample (a few when written with few
    # digits); one that sits at 1 for longer was clipped there (e.g. MVC-normalised and above 1)
    at_one = [int((np.abs(table.data[:, j] - 1.0) <= 1e-6).sum()) for j in columns]
    plateau = max(5, int(0.01 * table.data.shape[0]))
    if len(peaks) >= 3 and all(abs(v - 1.0) <= 1e-6 for v in peaks) and max(at_one) <= plateau:
        # a task's own maximum is not a maximal contraction: every muscle then reaches full
        # activation at its peak (an uncalibrated model's forces several times too large)
        warnings.append(f"{table.path.name if table.path else what}: all {len(peaks)} channels used peak at exactly 1: "
                        "each envelope looks normalised to its own maximum in this recording, not to a maximal "
                        "contraction, so every muscle reaches full activation at its peak; calibrate the strength "
                        "(nmsctl calibrate) or normalise to MVC or to the session's maximum over all trials: give "
                        "the raw EMG (type=\"raw\") with <emgNormalisation method=\"maxOverTrials\"/> (the "
                        "maximum over all the subject's trials of the setup) or <mvc file=\"...\"/>")
    return issues, warnings


def check_outliers(table, columns, what: str, *, factor: float = 100.0, quantile: float = 99.9,
                   part: str = "channel") -> list[Issue]:
    """Isolated samples far beyond a channel's normal range (e.g. one 1e300 from a corrupt export).

    A sample is an outlier when its distance from the channel's median exceeds ``factor`` times the
    ``quantile``-th percentile of those distances: a real burst lasts longer than 0.1 % of a trial,
    so it sets the percentile, while a single corrupt value would otherwise dominate the
    channel's maximum (and a max-normalisation would scale the whole channel down to nothing).
    """
    issues = []
    for j in columns:
        x = table.data[:, j]
        d = np.abs(x - np.median(x))
        ref = float(np.percentile(d, quantile))
        if not ref > 0:
            continue
        bad = d > factor * ref
        if bad.any():
            r = int(np.argmax(d))
            issues.append(Issue(table.path, _line_of(table, r), f"column '{table.labels[j]}'",
                                f"{int(bad.sum())} {what} sample(s) more than {factor:g} times the {part}'s "
                                f"normal range (the largest, {x[r]:g} in row {r + 1}); remove or interpolate "
                                "these artefacts, or crop the trial to exclude them"))
    return issues


#: Joint angles (rotational DOFs spanned by muscles) never exceed 180 degrees in magnitude.
MAX_JOINT_ANGLE_RAD = math.pi


def check_angle_units(table, columns, in_degrees: bool, explicit: bool, *, source: str,
                      declared_at: str = "the setup") -> tuple[list[Issue], list[str]]:
    """Joint angles in degrees read as radians (or the reverse).

    ``in_degrees`` is the unit used; ``explicit`` when the setup's ``unit`` chose it. Read as
    radians, |angle| > pi is impossible for a joint spanned by muscles: the file is in degrees (an
    error, whoever declared the unit). Read as degrees, every angle within +-pi degrees while some
    column moves by more than 0.1 is what radians look like: an error when the file's header (or
    nothing) said degrees; a loud warning with the evidence when the setup's ``unit="deg"`` said so
    (``declared_at`` names where), since the user's word is the only way to run a joint that truly
    moves by less than 3 degrees.

    Returns
    -------
    (list of Issue, list of str)
        Problems and warnings.
    """
    if not columns:
        return [], []
    x = table.data[:, columns]
    labels = [table.labels[j] for j in columns]
    where = "<jointAngles unit=\"deg\">" if not in_degrees else "<jointAngles unit=\"rad\">"
    if not in_degrees:
        mx = np.abs(x).max(axis=0)
        worst = int(np.argmax(mx))
        if mx[worst] > MAX_JOINT_ANGLE_RAD:
            r = int(np.argmax(np.abs(x[:, worst])))
            return [Issue(table.path, _line_of(table, r), f"column '{labels[worst]}'",
                          f"joint angle {x[r, worst]:g} read as radians ({source}) is beyond +-180 degrees: the "
                          f"file is probably in degrees; set inDegrees=yes in its header or {where} in the setup")], []
        return [], []
    ptp = np.ptp(x, axis=0)
    if not (np.abs(x).max() <= MAX_JOINT_ANGLE_RAD and ptp.max() > 0.1):
        return [], []
    if explicit:
        k = int(np.argmax(ptp))
        name = table.path.name if table.path else "joint angles"
        return [], [f"{name}: joint angles read as degrees ({declared_at}) all lie within +-{MAX_JOINT_ANGLE_RAD:.3g} "
                    f"degrees although they move (column '{labels[k]}' spans {x[:, k].min():.3g} to {x[:, k].max():.3g} "
                    f"degrees): they look like radians; if they are, set {where} (a joint that moves by less than "
                    f"{MAX_JOINT_ANGLE_RAD:.3g} degrees over the trial is rare)"]
    return [Issue(table.path, table.label_line or None, f"column '{labels[0]}'",
                  f"joint angles read as degrees ({source}) all lie within +-{MAX_JOINT_ANGLE_RAD:.3g} degrees "
                  f"(a range of motion of {ptp.max():.3g} degrees at most): they look like "
                  f"radians; set inDegrees=no in the file's header or {where} in the setup (if they really are "
                  "degrees, say so with <jointAngles unit=\"deg\">)")], []


# --------------------------------------------------------------------------------------------
# Suggestions for misspelt names (used by every message that names an unknown element, column,
# curve set or parameter).

__all__ += ["closest", "suggestion"]


def closest(name: str, candidates) -> str | None:
    """The closest candidate to a misspelt ``name``, or None when nothing is close."""
    candidates = [c for c in candidates if c]
    match = difflib.get_close_matches(name, candidates, n=1, cutoff=0.6)
    if not match:
        lowered = {c.lower(): c for c in candidates}
        match = [lowered[name.lower()]] if name.lower() in lowered else []
    return match[0] if match else None


def suggestion(name: str, candidates) -> str:
    """``"; did you mean 'x'?"`` or an empty string."""
    best = closest(name, candidates)
    return f"; did you mean '{best}'?" if best and best != name else ""


# --------------------------------------------------------------------------------------------
# The shape of a JSON document another nmsctl command wrote (calibration.json read by the
# report): every member that will be read must have the type it is read as, so that a
# hand-edited or foreign file is exit 2 naming the member, not an internal error.

__all__ += ["check_json_shape"]

_JSON_TYPES = {
    "num": ((int, float), "a number or null"),
    "real": ((int, float), "a number"),
    "int": ((int,), "an integer or null"),
    "count": ((int,), "an integer"),
    "str": ((str,), "a text"),
    "bool": ((bool,), "true or false"),
}


def check_json_shape(value, spec, *, path=None, where: str = "", issues=None) -> list[Issue]:
    """Check ``value`` (parsed JSON) against ``spec``; members absent from ``value`` pass.

    ``spec`` is ``"num"`` (a number, or null), ``"real"`` (a number; an integer beyond a float's range is not),
    ``"int"`` (an integer, or null), ``"count"`` (an integer), ``"str"``,
    ``"bool"``, ``"any"``, a dict ``{member: spec}`` (an object; a member named with a trailing
    ``!`` must be present, members not named are not read and not checked), ``["list", spec]`` (an array of ``spec``) or ``["map", spec]`` (an
    object whose every member is ``spec``). Each problem is one :class:`Issue` with the
    member's path (``steps[0].parameters[2].value``) as its element.
    """
    issues = [] if issues is None else issues

    def bad(what):
        issues.append(Issue(path, None, where or "(top level)", f"is {_json_kind(value)}, expected {what}; re-run "
                            "the command that wrote the file, or restore its original content"))

    if spec == "any":
        return issues
    if isinstance(spec, str):
        types, what = _JSON_TYPES[spec]
        if value is None and spec in ("num", "int"):
            return issues
        if spec in ("num", "real", "int", "count") and isinstance(value, bool) or not isinstance(value, types):
            bad(what)
        elif spec in ("num", "real") and isinstance(value, int) and not _fits_float(value):
            bad(what + " (this integer is too large for one)")
        return issues
    if isinstance(spec, dict):
        if not isinstance(value, dict):
            bad("an object")
            return issues
        for key, sub in spec.items():
            name = key.rstrip("!")
            at = f"{where}.{name}" if where else name
            if name in value:
                check_json_shape(value[name], sub, path=path, where=at, issues=issues)
            elif key.endswith("!"):
                issues.append(Issue(path, None, at, "is missing; re-run the command that wrote the file, or restore "
                                    "its original content"))
        return issues
    kind, sub = spec
    if kind == "list":
        if not isinstance(value, list):
            bad("an array")
            return issues
        for i, v in enumerate(value):
            check_json_shape(v, sub, path=path, where=f"{where}[{i}]", issues=issues)
    else:  # map
        if not isinstance(value, dict):
            bad("an object")
            return issues
        for k, v in value.items():
            check_json_shape(v, sub, path=path, where=f"{where}.{k}" if where else k, issues=issues)
    return issues


def _fits_float(value: int) -> bool:
    try:
        float(value)
    except OverflowError:
        return False
    return True


def _json_kind(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true/false"
    if isinstance(value, (int, float)):
        text = repr(value)
        return f"the number {text if len(text) <= 40 else text[:20] + '...'}"
    if isinstance(value, str):
        return f"the text {value[:40]!r}"
    return "an array" if isinstance(value, list) else "an object"
