"""Error types for user mistakes.

Every error a user can cause (a bad setup, a bad data file, an impossible parameter) is an
:class:`NmsctlError`. The CLI prints ``str(error)`` as one line and exits with code 2; library
callers can catch the specific subclass. Messages name the file, the line (or row/column) and the
element, and say how to fix it.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


def _where(path, line=None, element=None) -> str:
    parts = []
    if path is not None:
        loc = str(path)
        if line is not None:
            loc += f":{line}"
        parts.append(loc)
    if element:
        parts.append(f"<{element}>" if not str(element).startswith(("column", "row", "'")) else str(element))
    return ": ".join(parts)


class NmsctlError(Exception):
    """Base class of all errors caused by user input. Exit code 2 in the CLI."""

    exit_code = 2


@dataclass
class Issue:
    """One problem found in an input file.

    Parameters
    ----------
    path : str or Path or None
        File in which the problem was found.
    line : int or None
        1-based line number in that file.
    element : str or None
        XML element, or ``"column 'x'"`` / ``"row 12"`` for tabular files.
    message : str
        What is wrong and how to fix it.
    """

    path: str | Path | None
    line: int | None
    element: str | None
    message: str

    def __str__(self) -> str:
        where = _where(self.path, self.line, self.element)
        return f"{where}: {self.message}" if where else self.message


class InputError(NmsctlError):
    """One or more problems in user input (setup XML, model XML, data file).

    ``str(error)`` is one line when there is a single issue; with several issues the first line
    says how many and each issue follows on its own line (all problems are reported at once).
    """

    def __init__(self, issues):
        if isinstance(issues, Issue):
            issues = [issues]
        self.issues = list(issues)
        super().__init__(self._format())

    @classmethod
    def at(cls, path, line, element, message):
        """Shortcut for a single issue."""
        return cls([Issue(path, line, element, message)])

    def _format(self) -> str:
        if len(self.issues) == 1:
            return str(self.issues[0])
        lines = [f"{len(self.issues)} problems found:"]
        lines += [f"  {issue}" for issue in self.issues]
        return "\n".join(lines)


class SetupError(InputError):
    """A setup or model XML file is malformed or inconsistent."""


class DataFileError(InputError):
    """A data file (.sto/.mot, CEINMS .txt, HDF5, CSV) is malformed or inconsistent."""
