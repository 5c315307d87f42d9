"""Reading and writing time-series tables: OpenSim ``.sto``/``.mot`` and CEINMS trial ``.txt``.

Formats read by :func:`read_table` (detected from the header, not the file extension):

* OpenSim legacy storage/motion (``version=1``): name line, ``nRows=``, ``nColumns=``,
  ``inDegrees=``, free text, ``endheader``, then a labels row and the data.
* OpenSim STOFileAdapter (``version=3``): ``key=value`` metadata lines, ``endheader``, ...
* Headers without a version line that still end in ``endheader`` (e.g. CEINMS-RT EMG files).
* CEINMS trial files: ``datacolumns N`` / ``datarows M``, then the labels row (no endheader).
* Motion Analysis analog ASCII (``.anc``, Cortex/EVaRT): ``File_Type:`` header lines, a ``Name``
  row (the labels; its first column is time), ``Rate`` and ``Range`` rows, then time and the
  channels in ADC counts (values are kept as counts: per-channel ranges are in the metadata).
  ``#Channels:`` must agree with the Name row, and the Rate row (one positive rate per channel,
  all equal) with the time column.

The first column is always time. Problems are reported as :class:`~nmsctl.errors.DataFileError`
with the file, the 1-based line, the column and a suggested fix.

:func:`write_sto` writes the legacy ``version=1`` format, which every OpenSim version, CEINMS and
this module read, with values in shortest round-trip form (reading them back is exact).
"""
from __future__ import annotations

import difflib
import io
import re
import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from nmsctl.errors import DataFileError, Issue
from nmsctl.io.atomic import atomic_write
from nmsctl.io.text import TextProblem, decode_text, is_number

__all__ = ["Table", "read_table", "write_sto", "DataFileWarning"]

# Formats recorded in Table.format.
FORMAT_OPENSIM_V1 = "opensim-v1"
FORMAT_OPENSIM_V3 = "opensim-v3"
FORMAT_OPENSIM = "opensim"  # endheader but no version line
FORMAT_CEINMS = "ceinms"
FORMAT_ANC = "motion-analysis-anc"
FORMAT_PLAIN = "plain"  # labels row on the first line, no header

_CEINMS_KEYS = ("datacolumns", "datarows")
# Header keys whose presence marks an OpenSim-style header (lower case).
_OPENSIM_KEYS = ("version", "nrows", "ncolumns", "indegrees", "datatype")
_RESERVED_PROVENANCE = {"version", "nrows", "ncolumns", "indegrees", "endheader"}
_TRUE = {"yes", "true", "1", "y"}
_FALSE = {"no", "false", "0", "n"}
_MAX_LISTED_LABELS = 8
_MAX_NONFINITE_ISSUES = 10
_WRITE_CHUNK_ROWS = 20_000


class DataFileWarning(UserWarning):
    """A data file is readable but inconsistent (e.g. a version=3 header count is stale)."""


# --------------------------------------------------------------------------------------------
# Table


@dataclass(eq=False)
class Table:
    """A time series read from (or destined for) a tabular data file.

    Parameters
    ----------
    time : ndarray, shape (n,)
        Time in seconds, strictly increasing.
    data : ndarray, shape (n, m), float64
        Data columns (time excluded), in file order.
    labels : list of str
        Labels of the data columns (time excluded).
    in_degrees : bool
        The header's ``inDegrees`` flag as given (False when absent). Values are never converted
        on reading; see :meth:`to_radians`.
    metadata : dict of str to str
        Header ``key=value`` pairs (``key value`` for CEINMS headers), as written.
    name : str
        First header line of an OpenSim file (e.g. ``"Coordinates"``), else ``""``.
    path : Path or None
        File the table was read from.
    label_line : int
        1-based line number of the labels row (0 when not read from a file).
    first_data_line : int
        1-based line number of the first data row (0 when not read from a file).
    comments : list of str
        Free-text header lines (neither the name nor ``key=value``).
    format : str
        Detected format: ``"opensim-v1"``, ``"opensim-v3"``, ``"opensim"``, ``"ceinms"``,
        ``"plain"``, or ``""`` for tables built in memory.
    row_lines : ndarray of int or None
        Line number of every row when the data section has blank lines in it; None when rows
        are on consecutive lines (then row ``i`` is on line ``first_data_line + i``).
    """

    time: np.ndarray
    data: np.ndarray
    labels: list[str]
    in_degrees: bool = False
    metadata: dict[str, str] = field(default_factory=dict)
    name: str = ""
    path: Path | None = None
    label_line: int = 0
    first_data_line: int = 0
    comments: list[str] = field(default_factory=list)
    format: str = ""
    row_lines: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        self.time = np.asarray(self.time, dtype=np.float64)
        self.data = np.asarray(self.data, dtype=np.float64)
        if self.data.ndim == 1:
            self.data = self.data[:, None]
        self.labels = list(self.labels)
        if self.time.ndim != 1 or self.data.ndim != 2 or self.data.shape[0] != self.time.size:
            raise ValueError(
                f"time must be (n,) and data (n, m); got {self.time.shape} and {self.data.shape}")
        if self.data.shape[1] != len(self.labels):
            raise ValueError(
                f"{len(self.labels)} labels for {self.data.shape[1]} data columns")

    def __len__(self) -> int:
        return self.time.size

    @property
    def n_rows(self) -> int:
        """Number of rows (time samples)."""
        return self.time.size

    def line_of(self, row: int) -> int | None:
        """1-based file line of data row ``row`` (0-based), or None for in-memory tables.

        Parameters
        ----------
        row : int
            0-based row index.

        Returns
        -------
        int or None
        """
        if not self.first_data_line:
            return None
        if self.row_lines is not None:
            return int(self.row_lines[row])
        return self.first_data_line + int(row)

    def index(self, name: str) -> int:
        """Index of data column ``name`` in :attr:`labels` / :attr:`data`.

        Parameters
        ----------
        name : str
            Column label.

        Returns
        -------
        int

        Raises
        ------
        DataFileError
            If there is no such column; the message suggests the closest label.
        """
        try:
            return self.labels.index(name)
        except ValueError:
            raise DataFileError([self._missing_column_issue(name)]) from None

    def column(self, name: str) -> np.ndarray:
        """Values of one column (``"time"`` gives the time column).

        Parameters
        ----------
        name : str
            Column label.

        Returns
        -------
        ndarray, shape (n,)
            A view into :attr:`data`.

        Raises
        ------
        DataFileError
            If there is no such column; the message names the file, suggests the closest label
            ("did you mean ...?") and lists the available ones.
        """
        if name not in self.labels and name.lower() == "time":
            return self.time
        return self.data[:, self.index(name)]

    def columns(self, names: Iterable[str]) -> np.ndarray:
        """Values of several columns, in the order asked for.

        Parameters
        ----------
        names : iterable of str
            Column labels.

        Returns
        -------
        ndarray, shape (n, k)

        Raises
        ------
        DataFileError
            Listing every missing column at once.
        """
        names = list(names)
        missing = [name for name in names if name not in self.labels]
        if missing:
            raise DataFileError([self._missing_column_issue(name) for name in missing])
        return self.data[:, [self.labels.index(name) for name in names]]

    def _missing_column_issue(self, name: str) -> Issue:
        message = f"no column '{name}'"
        lowered = {label.lower(): label for label in self.labels}
        if name.lower() in lowered:  # most often a case slip
            best = [lowered[name.lower()]]
        else:
            best = difflib.get_close_matches(name, self.labels, n=1, cutoff=0.5)
        if best:
            message += f"; did you mean '{best[0]}'?"
        shown = ", ".join(self.labels[:_MAX_LISTED_LABELS])
        if len(self.labels) > _MAX_LISTED_LABELS:
            shown += f", ... ({len(self.labels)} in all)"
        message += f" Available columns: {shown}"
        return Issue(self.path, self.label_line or None, f"column '{name}'", message)

    @property
    def sampling_rate(self) -> float:
        """Sampling rate in Hz: the reciprocal of the median time step.

        Raises
        ------
        DataFileError
            If the table has fewer than two rows.
        """
        if self.time.size < 2:
            raise DataFileError.at(
                self.path, self.first_data_line or None, None,
                f"only {self.time.size} row(s): at least two rows are needed to know the "
                "sampling rate; use a longer trial")
        return float(1.0 / np.median(np.diff(self.time)))

    def select_time(self, start: float | None = None, end: float | None = None) -> Table:
        """Rows with ``start <= time <= end`` (within rounding), as a new table.

        Parameters
        ----------
        start, end : float or None
            Time window in seconds; None means the first or last sample.

        Returns
        -------
        Table
            A copy holding only the selected rows.

        Raises
        ------
        DataFileError
            If the window is empty, reversed or reaches outside the data; the message names the
            file and the time span that the file actually covers.
        """
        t0, t1 = float(self.time[0]), float(self.time[-1])
        lo = t0 if start is None else float(start)
        hi = t1 if end is None else float(end)
        # Tolerate the rounding of times written with few decimals (e.g. 0.1 + 0.2 vs 0.3).
        tol = 1e-9 * max(1.0, abs(t0), abs(t1))
        span = f"the data cover {t0:g}-{t1:g} s ({self.time.size} rows)"
        if not (lo <= hi):
            problem = f"time window {lo:g}-{hi:g} s is reversed or empty; {span}"
        elif lo < t0 - tol or hi > t1 + tol:
            problem = f"time window {lo:g}-{hi:g} s is outside the data: {span}"
        else:
            problem = None
        if problem is None:
            i0 = int(np.searchsorted(self.time, lo - tol, side="left"))
            i1 = int(np.searchsorted(self.time, hi + tol, side="right"))
            if i1 <= i0:
                problem = f"time window {lo:g}-{hi:g} s contains no sample; {span}"
        if problem is not None:
            raise DataFileError.at(self.path, None, None,
                                   f"{problem}; choose start and end times within that span")
        rows = None if self.row_lines is None else self.row_lines[i0:i1].copy()
        first = self.line_of(i0) or 0
        return replace(self, time=self.time[i0:i1].copy(), data=self.data[i0:i1].copy(),
                       metadata=dict(self.metadata), labels=list(self.labels),
                       comments=list(self.comments), first_data_line=first, row_lines=rows)

    def to_radians(self, labels: Iterable[str] | None = None) -> Table:
        """A copy with angles converted from degrees to radians (when :attr:`in_degrees`).

        Parameters
        ----------
        labels : iterable of str or None
            The angular columns to convert; None converts every data column. Pass the
            rotational coordinates explicitly when the file also holds translations (e.g.
            ``pelvis_tx`` in an IK file), which must not be converted.

        Returns
        -------
        Table
            A copy with ``in_degrees=False`` (and ``inDegrees=no`` in its metadata). If the table
            is not in degrees, an unchanged copy.

        Raises
        ------
        DataFileError
            If a label is not a column of the table.
        """
        data = self.data.copy()
        metadata = dict(self.metadata)
        if self.in_degrees:
            if labels is None:
                data = np.deg2rad(data)
            else:
                labels = list(labels)
                missing = [name for name in labels if name not in self.labels]
                if missing:
                    raise DataFileError([self._missing_column_issue(name) for name in missing])
                idx = [self.labels.index(name) for name in labels]
                data[:, idx] = np.deg2rad(data[:, idx])
            for key in metadata:
                if key.lower() == "indegrees":
                    metadata[key] = "no"
        return replace(self, time=self.time.copy(), data=data, labels=list(self.labels),
                       metadata=metadata, comments=list(self.comments), in_degrees=False)


# --------------------------------------------------------------------------------------------
# Reading


def _read_text(path: Path) -> str:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DataFileError.at(path, None, None, "file not found; check the path") from None
    except IsADirectoryError:
        raise DataFileError.at(path, None, None,
                               "is a folder, not a data file; give the file's path") from None
    except PermissionError:
        raise DataFileError.at(path, None, None, "cannot be read (permission denied); "
                               "check its permissions") from None
    try:
        text = decode_text(raw, latin1_fallback=True)
    except TextProblem as p:
        raise DataFileError.at(path, p.line, None, f"{p.reason}; save it as UTF-8 (or UTF-16 with a byte-order "
                               "mark)") from None
    if "\r" in text and _LONE_CR.search(text):  # classic Mac line ends, also mixed with LF/CRLF ones
        text = _LINE_END.sub("\n", text)  # one line per CR, LF or CRLF, as an editor shows them
    return text


_LONE_CR = re.compile(r"\r(?!\n)")
_LINE_END = re.compile(r"\r\n?")


def _lines(text: str, pos: int = 0, lineno: int = 1):
    """Yield ``(lineno, line, next_pos)`` from ``pos`` on, without splitting the whole text."""
    n = len(text)
    while pos < n:
        end = text.find("\n", pos)
        if end < 0:
            end = n
        yield lineno, text[pos:end].rstrip("\r"), end + 1
        pos = end + 1
        lineno += 1


def _split_labels(line: str) -> list[str]:
    """Labels of a labels row: tab-separated when there are tabs, else whitespace-separated."""
    if "\t" not in line:
        return line.split()
    labels = [label.strip() for label in line.split("\t")]
    while labels and not labels[-1]:  # trailing tab(s), as in CEINMS-RT emgFilt.sto
        labels.pop()
    while labels and not labels[0]:
        labels.pop(0)
    return labels


@dataclass
class _Header:
    format: str
    name: str = ""
    metadata: dict = field(default_factory=dict)
    key_lines: dict = field(default_factory=dict)  # lower-case key -> (key, line)
    comments: list = field(default_factory=list)
    label_line: int = 0
    labels_text: str = ""
    data_pos: int = 0  # text offset just after the labels row
    data_line: int = 0  # line number at data_pos (0: the line after the labels row)


def _parse_header(text: str, path: Path) -> _Header:
    lines = _lines(text)
    first = None
    for lineno, line, nxt in lines:
        if line.strip():
            first = (lineno, line, nxt)
            break
    if first is None:
        raise DataFileError.at(path, None, None,
                               "file is empty; expected an OpenSim .sto/.mot or CEINMS table")
    tokens = first[1].split()
    if tokens[0].lower() in _CEINMS_KEYS:
        return _parse_ceinms_header(text, path, first)
    if tokens[0].lower() == "file_type:":
        return _parse_anc_header(text, path, first)
    return _parse_opensim_header(text, path)


def _parse_anc_header(text: str, path: Path, first) -> _Header:
    """Motion Analysis ``.anc``: ``Key:<tab>value`` header lines, then the ``Name``, ``Rate`` and
    ``Range`` rows (in any order); the channels must share one rate (the file has one time column),
    and ``#Channels:`` must agree with the Name row. The rate is checked against the time column
    by :func:`_anc_rate_issues` once the data are read.
    """
    header = _Header(FORMAT_ANC)
    rows: dict = {}
    lineno, line, pos = first
    for lineno, line, pos in _lines(text):
        cells = [c.strip() for c in line.split("\t")]
        key = cells[0].lower()
        if key in ("name", "rate", "range"):
            rows[key] = (lineno, cells, pos)
            if len(rows) == 3:
                break
            continue
        if rows:  # a data or other line before the three rows are complete
            break
        for k in range(0, len(cells) - 1, 2):  # Key:, value pairs
            if cells[k].endswith(":") and cells[k + 1]:
                header.metadata[cells[k][:-1]] = cells[k + 1]
                header.key_lines[cells[k][:-1].lower()] = (cells[k][:-1], lineno)
    missing = [k.capitalize() for k in ("name", "rate", "range") if k not in rows]
    if missing:
        raise DataFileError.at(path, lineno, None, f"Motion Analysis .anc header without its {', '.join(missing)} "
                               "row(s) (Name, Rate and Range follow the File_Type lines); export the complete file")
    name_line, names, _ = rows["name"]
    rate_line, rates, _ = rows["rate"]
    last = max(rows.values(), key=lambda r: r[0])
    header.label_line, header.data_pos, header.data_line = name_line, last[2], last[0] + 1
    header.labels_text = "\t".join(["time", *names[1:]])
    n_channels = len(names[1:]) - next((i for i, c in enumerate(reversed(names[1:])) if c), len(names) - 1)
    if "#channels" in header.key_lines:
        key, key_line = header.key_lines["#channels"]
        declared = header.metadata[key]
        if declared != str(n_channels):
            raise DataFileError.at(path, key_line, None, f"{key}: {declared} disagrees with the Name row (line "
                                   f"{name_line}), which names {n_channels} channels; fix the Name row or set "
                                   f"{key}: {n_channels}")
    values = [c for c in rates[1:] if c]
    try:
        numbers = sorted({float(c) for c in values})
    except ValueError:
        raise DataFileError.at(path, rate_line, "Rate", "rates must be numbers (Hz), one per channel") from None
    if len(values) != n_channels:
        raise DataFileError.at(path, rate_line, "Rate", f"{len(values)} rate(s) for {n_channels} channels (Name row, "
                               f"line {name_line}); give one rate (Hz) per channel")
    if not all(np.isfinite(r) and r > 0 for r in numbers):
        raise DataFileError.at(path, rate_line, "Rate", f"rates must be positive numbers (Hz), found "
                               f"{', '.join(f'{r:g}' for r in numbers)}")
    if len(numbers) > 1:
        raise DataFileError.at(path, rate_line, "Rate", f"channels at different rates ({', '.join(f'{r:g}' for r in numbers)} "
                               "Hz) in one table with one time column; export them at one rate")
    if numbers:
        header.metadata["Rate"] = f"{numbers[0]:g}"
        header.key_lines["rate"] = ("Rate", rate_line)
    header.metadata["Range"] = "\t".join(c for c in rows["range"][1][1:] if c)
    header.metadata["unit"] = "ADC counts"
    return header


def _anc_rate_issues(header: _Header, path: Path, time: np.ndarray) -> list[Issue]:
    """The ``.anc`` Rate row against the time column (mean step over the file; 1 % tolerance)."""
    if header.format != FORMAT_ANC or "rate" not in header.key_lines or time.size < 2:
        return []
    step = float(time[-1] - time[0]) / (time.size - 1)
    if not step > 0:
        return []  # (time not increasing: reported with the values)
    rate, actual = float(header.metadata["Rate"]), 1.0 / step
    if abs(rate - actual) <= 0.01 * actual:
        return []
    return [Issue(path, header.key_lines["rate"][1], "Rate",
                  f"the Rate row says {rate:g} Hz, the time column is sampled at {actual:.6g} Hz; fix the Rate row "
                  "or the time column")]


def _parse_ceinms_header(text: str, path: Path, first) -> _Header:
    header = _Header(FORMAT_CEINMS)
    lineno, line, pos = first
    while True:
        tokens = line.split()
        if tokens:
            key = tokens[0].lower()
            if key not in _CEINMS_KEYS:
                break  # the labels row (or whatever stands in its place)
            if len(tokens) != 2 or not tokens[1].isdigit():
                raise DataFileError.at(
                    path, lineno, None,
                    f"'{line.strip()}' should be '{tokens[0]} N' with a whole number N; "
                    "fix this header line")
            header.metadata[tokens[0]] = tokens[1]
            header.key_lines[key] = (tokens[0], lineno)
        try:
            lineno, line, nxt = next(_lines(text, pos, lineno + 1))
        except StopIteration:
            raise DataFileError.at(
                path, lineno, None,
                "no column labels after the 'datacolumns'/'datarows' header; add a "
                "tab-separated labels row starting with 'time'") from None
        pos = nxt
    if is_number(line.split()[0]):
        raise DataFileError.at(
            path, lineno, None,
            "expected the column labels row (starting with 'time') after the "
            "'datacolumns'/'datarows' header, found numbers; add a tab-separated labels row")
    header.label_line, header.labels_text, header.data_pos = lineno, line, pos
    return header


def _parse_opensim_header(text: str, path: Path) -> _Header:
    header_lines: list[tuple[int, str]] = []
    endheader = None
    candidate = None  # first line that looks like a labels row, in case endheader is missing
    stop_line = None  # first line that looks like data
    for lineno, line, nxt in _lines(text):
        stripped = line.strip()
        if stripped.lower() == "endheader":
            endheader = (lineno, nxt)
            break
        tokens = stripped.split()
        if tokens and "=" not in stripped:
            if tokens[0].lower() == "time" and candidate is None:
                candidate = (lineno, line, nxt)
            elif is_number(tokens[0]):
                stop_line = lineno
                break
        header_lines.append((lineno, line))

    if endheader is None:
        keyed = any("=" in line and line.split("=", 1)[0].strip().lower() in _OPENSIM_KEYS
                    for _, line in header_lines)
        before_candidate = [line for n, line in header_lines
                            if line.strip() and (candidate is None or n < candidate[0])]
        if candidate is not None and not before_candidate:
            lineno, line, nxt = candidate
            return _Header(FORMAT_PLAIN, label_line=lineno, labels_text=line, data_pos=nxt)
        if keyed or (candidate is not None and before_candidate):
            where = candidate[0] if candidate else (stop_line or header_lines[-1][0] + 1)
            raise DataFileError.at(
                path, where, None,
                "no 'endheader' line ends the header; add a line 'endheader' before the "
                "column labels")
        raise DataFileError.at(
            path, stop_line or 1, None,
            "unrecognised table: expected an OpenSim header ending in 'endheader' or a CEINMS "
            "header 'datacolumns N'/'datarows M', then a labels row starting with 'time'; add "
            "such a header or re-export the file")

    header = _Header(FORMAT_OPENSIM)
    nonblank = [(n, line) for n, line in header_lines if line.strip()]
    if nonblank and "=" not in nonblank[0][1]:
        header.name = nonblank[0][1].strip()
        nonblank = nonblank[1:]
    for lineno, line in nonblank:
        if "=" in line:
            key, value = (part.strip() for part in line.split("=", 1))
            header.metadata[key] = value
            header.key_lines[key.lower()] = (key, lineno)
        else:
            header.comments.append(line.strip())

    if "version" in header.key_lines:
        key, lineno = header.key_lines["version"]
        version = header.metadata[key]
        if version == "1":
            header.format = FORMAT_OPENSIM_V1
        elif version in ("2", "3"):
            header.format = FORMAT_OPENSIM_V3
        else:
            raise DataFileError.at(
                path, lineno, None,
                f"unsupported version={version}; expected version=1 (legacy storage) or "
                "version=3 (STOFileAdapter); re-export the file from OpenSim")
    if "datatype" in header.key_lines:
        key, lineno = header.key_lines["datatype"]
        if header.metadata[key].lower() != "double":
            raise DataFileError.at(
                path, lineno, None,
                f"DataType={header.metadata[key]} is not supported, only scalar columns "
                "(DataType=double); flatten the table (e.g. TimeSeriesTableVec3.flatten()) "
                "before writing it")

    endline, pos = endheader
    for lineno, line, nxt in _lines(text, pos, endline + 1):
        if line.strip():
            if is_number(line.split()[0]):
                raise DataFileError.at(
                    path, lineno, None,
                    "expected the column labels row (starting with 'time') after 'endheader', "
                    "found numbers; add a tab-separated labels row")
            header.label_line, header.labels_text, header.data_pos = lineno, line, nxt
            return header
    raise DataFileError.at(path, endline, None,
                           "no column labels after 'endheader'; add a tab-separated labels row "
                           "starting with 'time', then the data rows")


def _check_labels(header: _Header, path: Path) -> list[str]:
    line = header.label_line
    labels = _split_labels(header.labels_text)
    if "\t" in header.labels_text:
        for j, label in enumerate(labels):
            if not label:
                raise DataFileError.at(
                    path, line, f"column {j + 1}",
                    "empty column label (two tabs in a row); name the column or remove the "
                    "extra tab")
    if labels[0].lower() != "time":
        raise DataFileError.at(
            path, line, f"column 1 '{labels[0]}'",
            "the first column must be time in seconds, labelled 'time'; rename this label to "
            "'time' (or add a time column)")
    if len(labels) < 2:
        raise DataFileError.at(path, line, None,
                               "only a time column; add at least one data column")
    seen: dict[str, int] = {}
    for j, label in enumerate(labels):
        key = "time" if j == 0 else label
        if key in seen:
            raise DataFileError.at(
                path, line, f"column {j + 1} '{label}'",
                f"duplicate column label (same as column {seen[key] + 1}); rename one of them")
        seen[key] = j
    return labels


def _fast_parse(text: str, pos: int, ncols: int) -> np.ndarray | None:
    """Parse the data block with pandas' C reader; None when anything looks off."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frame = pd.read_csv(io.StringIO(text[pos:]), sep=r"\s+", header=None,
                                dtype=np.float64, engine="c", skip_blank_lines=True)
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError):
        return None
    values = frame.to_numpy(dtype=np.float64)
    # Short rows come back padded with NaN and "NA"-like strings as NaN: let the careful
    # re-scan tell those from genuine NaN values.
    if values.ndim != 2 or values.shape[1] != ncols or np.isnan(values).any():
        return None
    return values


def _careful_parse(text: str, pos: int, first_lineno: int, labels: list[str], label_line: int,
                   path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Line-by-line parse that reports the first malformed row precisely."""
    ncols = len(labels)
    rows: list[list[float]] = []
    lines: list[int] = []
    for lineno, line, _ in _lines(text, pos, first_lineno):
        tokens = line.split()
        if not tokens:
            continue
        row = len(rows) + 1
        if len(tokens) != ncols:
            if "\t" in line:
                fields = _split_labels(line)
                if len(fields) == ncols and "" in fields:
                    j = fields.index("")
                    raise DataFileError.at(
                        path, lineno, f"column '{labels[j]}'",
                        f"empty value in row {row} (column {j + 1}); fill in a number")
            raise DataFileError.at(
                path, lineno, f"row {row}",
                f"expected {ncols} values (one per label on line {label_line}), found "
                f"{len(tokens)}; make every row as long as the labels row")
        values = []
        for j, token in enumerate(tokens):
            if not is_number(token):
                raise DataFileError.at(
                    path, lineno, f"column '{labels[j]}'",
                    f"'{token}' in row {row} (column {j + 1}) is not a number; replace it "
                    "with a numeric value")
            values.append(float(token))
        rows.append(values)
        lines.append(lineno)
    return np.array(rows, dtype=np.float64).reshape(len(rows), ncols), np.array(lines)


def _row_lines(text: str, pos: int, first_lineno: int, n_rows: int) -> np.ndarray | None:
    """Line numbers of the rows, or None when they are consecutive (the common case)."""
    tail = text[pos:].rstrip()
    n_lines = tail.count("\n") + 1 if tail else 0
    if n_lines == n_rows:
        return None
    lines = np.array([n for n, line, _ in _lines(text, pos, first_lineno) if line.strip()])
    if lines.size and lines[-1] - lines[0] + 1 == lines.size:
        return None
    return lines


def _header_int(header: _Header, key: str, path: Path):
    """``(value, key, line)`` of an integer header entry, or None when absent."""
    if key not in header.key_lines:
        return None
    name, line = header.key_lines[key]
    value = header.metadata[name]
    try:
        return int(value), name, line
    except ValueError:
        raise DataFileError.at(path, line, None,
                               f"{name}={value} is not a whole number; fix or remove this "
                               "header line") from None


def _count_issues(header: _Header, path: Path, n_rows: int, n_cols: int) -> list[Issue]:
    if header.format == FORMAT_CEINMS:
        keys, sep = (("datarows", n_rows, "data rows"), ("datacolumns", n_cols, "columns")), " "
    else:
        keys, sep = (("nrows", n_rows, "data rows"), ("ncolumns", n_cols, "columns")), "="
    issues = []
    for key, actual, what in keys:
        entry = _header_int(header, key, path)
        if entry is None or entry[0] == actual:
            continue
        value, name, line = entry
        counted = " (time included)" if what == "columns" else ""
        issues.append(Issue(
            path, line, None,
            f"{name}{sep}{value} disagrees with the file, which has {actual} {what}{counted}; "
            f"set {name}{sep}{actual} or fix the data"))
    return issues


def _in_degrees(header: _Header, path: Path) -> bool:
    if "indegrees" not in header.key_lines:
        return False
    name, line = header.key_lines["indegrees"]
    value = header.metadata[name].strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise DataFileError.at(path, line, None,
                           f"{name}={header.metadata[name]} should be 'yes' or 'no'; fix this "
                           "header line")


def _value_issues(path, time: np.ndarray, data: np.ndarray, labels: list[str],
                  line_of) -> list[Issue]:
    issues: list[Issue] = []
    full_labels = ["time"] + labels
    bad = ~np.isfinite(data)
    time_bad = ~np.isfinite(time)
    if bad.any() or time_bad.any():
        bad = np.column_stack((time_bad, bad))
        cols = np.flatnonzero(bad.any(axis=0))
        for c in cols[:_MAX_NONFINITE_ISSUES]:
            r = int(np.argmax(bad[:, c]))
            value = float(time[r] if c == 0 else data[r, c - 1])
            kind = "NaN" if np.isnan(value) else ("inf" if value > 0 else "-inf")
            count = int(bad[:, c].sum())
            also = f" ({count} NaN/inf values in this column)" if count > 1 else ""
            issues.append(Issue(
                path, line_of(r), f"column '{full_labels[c]}'",
                f"{kind} value in row {r + 1} (column {c + 1}){also}; fill or interpolate the "
                "gap, or crop the trial to exclude it"))
        if cols.size > _MAX_NONFINITE_ISSUES:
            issues.append(Issue(path, None, None,
                                f"... and {cols.size - _MAX_NONFINITE_ISSUES} more columns "
                                "with NaN or inf values"))
        if time_bad.any():
            return issues  # time steps are meaningless with NaN times
    steps = np.diff(time)
    if (steps <= 0).any():
        r = int(np.flatnonzero(steps <= 0)[0]) + 1
        issues.append(Issue(
            path, line_of(r), "column 'time'",
            f"time {float(time[r])!r} in row {r + 1} is not greater than the previous time "
            f"{float(time[r - 1])!r} (line {line_of(r - 1)}); time must increase strictly: remove "
            "duplicated rows or sort the rows by time"))
    return issues


def read_table(path) -> Table:
    """Read an OpenSim ``.sto``/``.mot`` or CEINMS trial ``.txt`` time-series table.

    Parameters
    ----------
    path : str or Path
        The file. Its format is detected from the header (see the module docstring).

    Returns
    -------
    Table
        Time, data columns, labels and header information. Values are as in the file (angles
        stay in degrees when ``inDegrees=yes``; see :meth:`Table.to_radians`).

    Raises
    ------
    DataFileError
        If the file is missing or malformed: no ``endheader``, no labels row, first label not
        ``time``, duplicate labels, ragged rows, non-numeric values, NaN/inf values, time not
        strictly increasing, no data rows, or ``nRows``/``nColumns`` (``datarows``/
        ``datacolumns``, an ``.anc`` file's ``#Channels:`` or Rate row) that disagree with the data.
        Each message names the file, the line
        and the column, and says how to fix it.

    Warns
    -----
    DataFileWarning
        For a ``version=3`` file whose ``nRows``/``nColumns`` disagree with the data: OpenSim's
        own reader ignores those counts, so the file is still read.
    """
    path = Path(path)
    text = _read_text(path)
    header = _parse_header(text, path)
    full_labels = _check_labels(header, path)
    in_degrees = _in_degrees(header, path)

    data_line = header.data_line or header.label_line + 1
    first_data_line = None
    for lineno, line, _ in _lines(text, header.data_pos, data_line):
        if line.strip():
            first_data_line = lineno
            break
    if first_data_line is None:
        raise DataFileError.at(path, header.label_line, None,
                               "no data rows after the column labels; add the data or use the "
                               "complete file")

    values = _fast_parse(text, header.data_pos, len(full_labels))
    if values is None:
        values, lines = _careful_parse(text, header.data_pos, data_line, full_labels, header.label_line, path)
        row_lines = None if lines[-1] - lines[0] + 1 == lines.size else lines
    else:
        row_lines = _row_lines(text, header.data_pos, data_line, values.shape[0])

    time = np.ascontiguousarray(values[:, 0])
    data = np.ascontiguousarray(values[:, 1:])
    table = Table(time=time, data=data, labels=full_labels[1:], in_degrees=in_degrees,
                  metadata=header.metadata, name=header.name, path=path,
                  label_line=header.label_line, first_data_line=first_data_line,
                  comments=header.comments, format=header.format, row_lines=row_lines)

    count_issues = _count_issues(header, path, time.size, len(full_labels))
    issues = []
    if header.format == FORMAT_OPENSIM_V3:
        # OpenSim's STOFileAdapter takes sizes from the labels and rows, not these counts, so
        # files edited after export (columns removed) are still valid for OpenSim.
        for issue in count_issues:
            warnings.warn(str(issue), DataFileWarning, stacklevel=2)
    else:
        issues += count_issues
    issues += _value_issues(path, time, data, table.labels, table.line_of)
    if not issues:
        issues += _anc_rate_issues(header, path, time)
    if issues:
        raise DataFileError(issues)
    return table


# --------------------------------------------------------------------------------------------
# Writing


def _one_line(value) -> str:
    """Header-safe text: newlines and tabs collapsed to single spaces."""
    return re.sub(r"[\r\n\t]+", " ", str(value)).strip()


def write_sto(path, time, data, labels, *, name: str = "nmsctl", in_degrees: bool = False,
              provenance: Mapping[str, object] | None = None,
              comments: str | Iterable[str] | None = None, allow_nonfinite: bool = False) -> Path:
    """Write a time series as an OpenSim legacy (``version=1``) storage file, atomically.

    Parameters
    ----------
    path : str or Path
        Destination (``.sto`` or ``.mot``). Written to a temporary file first and renamed on
        success, so an interrupted write never leaves a partial file.
    time : array_like, shape (n,)
        Time in seconds, strictly increasing, n >= 1.
    data : array_like, shape (n, m) or (n,)
        Data columns, all finite.
    labels : sequence of str, length m
        Column labels (time excluded): unique, non-empty, no tabs, newlines or surrounding
        spaces.
    name : str, optional
        First header line (e.g. ``"Coordinates"``); one line, without ``=``.
    in_degrees : bool, optional
        Value of the ``inDegrees`` flag; the values are written as given.
    provenance : mapping, optional
        Written as ``key=value`` header lines (e.g. tool version, setup file, command). Newlines
        and tabs in values are collapsed to spaces. Keys must not contain ``=`` or whitespace
        and must not be ``version``, ``nRows``, ``nColumns`` or ``inDegrees``.
    comments : str or iterable of str, optional
        Free-text header lines, written after the provenance.
    allow_nonfinite : bool, optional
        Write NaN and +-inf data values as ``nan``/``inf``/``-inf`` (what OpenSim reads) instead of
        refusing them; for quantities that are infinite by definition on some frames (the tendon
        stiffness where the stiff-tendon solution was used). :func:`read_table` reports such
        values as errors naming the row and column. Time must be finite either way.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    ValueError
        If the arrays, labels, name or provenance are inconsistent or not writable (these are
        programming errors, not user input errors).
    """
    path = Path(path)
    time = np.asarray(time, dtype=np.float64)
    data = np.asarray(data, dtype=np.float64)
    if data.ndim == 1:
        data = data[:, None]
    labels = [str(label) for label in labels]
    if time.ndim != 1 or data.ndim != 2 or data.shape[0] != time.size:
        raise ValueError(f"time must be (n,) and data (n, m); got {time.shape} and {data.shape}")
    if time.size == 0:
        raise ValueError("no rows to write")
    if data.shape[1] != len(labels) or not labels:
        raise ValueError(f"{len(labels)} labels for {data.shape[1]} data columns")
    for label in labels:
        if not label or label != label.strip() or re.search(r"[\t\r\n]", label):
            raise ValueError(f"column label {label!r} is empty or has tabs, newlines or "
                             "surrounding spaces")
    dupes = sorted({label for label in labels if labels.count(label) > 1})
    if dupes or any(label.lower() == "time" for label in labels):
        raise ValueError(f"duplicate column labels (or a second 'time'): {dupes or ['time']}")
    if not np.isfinite(time).all() or (not allow_nonfinite and not np.isfinite(data).all()):
        bad = np.flatnonzero(~np.isfinite(np.column_stack((time, data))).all(axis=0))
        names = [(["time"] + labels)[c] for c in bad]
        raise ValueError(f"NaN or inf values in columns {names}; they could not be read back")
    if time.size > 1 and not (np.diff(time) > 0).all():
        raise ValueError("time must increase strictly")
    name = _one_line(name)
    if not name or "=" in name or name.lower() == "endheader":
        raise ValueError(f"name {name!r} must be non-empty text without '='")

    header = [name, "version=1", f"nRows={time.size}", f"nColumns={len(labels) + 1}",
              f"inDegrees={'yes' if in_degrees else 'no'}"]
    for key, value in (provenance or {}).items():
        key = str(key).strip()
        if not key or "=" in key or re.search(r"\s", key) or key.lower() in _RESERVED_PROVENANCE:
            raise ValueError(f"provenance key {key!r} must be a word without '=' and not one of "
                             "version, nRows, nColumns, inDegrees")
        header.append(f"{key}={_one_line(value)}")
    if isinstance(comments, str):
        comments = comments.splitlines()
    for comment in comments or ():
        comment = str(comment).replace("\t", " ").rstrip()
        if "\n" in comment or "\r" in comment:
            header.extend(part.rstrip() for part in comment.splitlines())
        else:
            header.append(comment)
    header = [line for line in header if line.strip().lower() != "endheader"]
    header += ["endheader", "\t".join(["time"] + labels)]

    block = np.column_stack((time, data))
    # One C-level %-format per chunk: '%r' on Python floats is repr, the shortest string that
    # reads back to the same double, and far faster than formatting value by value.
    row_format = "\t".join(["%r"] * block.shape[1]) + "\n"
    with atomic_write(path, "w", newline="\n") as handle:
        handle.write("\n".join(header) + "\n")
        for start in range(0, block.shape[0], _WRITE_CHUNK_ROWS):
            chunk = block[start:start + _WRITE_CHUNK_ROWS]
            handle.write((row_format * chunk.shape[0]) % tuple(chunk.ravel().tolist()))
    return path
