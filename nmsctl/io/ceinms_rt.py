"""CEINMS-RT B-spline coefficient files and OpenSim MuscleAnalysis outputs.

CEINMS-RT spline coefficient files
----------------------------------
Text files (named ``*.bin`` by CEINMS-RT, but plain text), tab-separated. Their layout, worked
out from the numbers of CEINMS-RT's own files and checked against OpenSim's path lengths of the
model they were made from (``tests/opensim/test_import_ceinms_rt.py``)::

    Name of the subject<TAB>Number of DOF<TAB>Numbers of Muscle      <- title line
    LowerLimbModel<TAB>2<TAB>3                                        <- subject, nDoF, nMuscles
    <blank>
    hip_flexion_r -2.094395 2.094395 9                               <- per DOF: name min max nIntervals
    knee_angle_r -2.094395 0.174533 9
    <blank>
    semimem_r<TAB>bifemlh_r<TAB>rect_fem_r<TAB>                        <- the muscles
    Muscle number<TAB>Coefficients<TAB>First Phase Coefficients ...  <- title line
    0<TAB>c ...                                                       <- per muscle: index, values

* ``min``/``max`` are radians; ``nIntervals`` uniform intervals per DOF (CEINMS-RT's
  "numberOfNode", default 9), i.e. ``nIntervals + 3`` coefficients per DOF.
* Each muscle row starts with the ``prod(nIntervals + 3)`` coefficients of the tensor-product
  cubic B-spline, **first DOF fastest** (Fortran order), for the *unnormalised* uniform cubic
  basis (its weights at a point sum to 6 per dimension): nmsctl's coefficients are the file's
  times ``6 ** nDoF``. The knots and the coefficient-to-node assignment are nmsctl's own (node
  ``k`` at ``min + k h``, coefficient ``i`` centred on node ``i - 1``), so with
  ``n_nodes = nIntervals + 1`` the spline is the same function.
* The rest of the row (``(nIntervals + 4)(nIntervals + 3)`` values in CEINMS-RT's files) holds
  intermediate arrays of CEINMS-RT's dimension-by-dimension fit ("phase coefficients"); they are
  not needed to evaluate the spline and are ignored.

MuscleAnalysis outputs
----------------------
OpenSim's MuscleAnalysis writes ``<prefix>_MuscleAnalysis_Length.sto`` (MTU lengths, m) and one
``<prefix>_MuscleAnalysis_MomentArm_<coordinate>.sto`` per coordinate (moment arms, m, OpenSim's
sign: positive when the muscle's tension would increase the coordinate, i.e. ``-dL/dq``, the
sign nmsctl uses). :func:`read_muscle_analysis` finds and reads them; in a run setup they are
used as ``<mtuLengths file=.../>`` and ``<momentArms dof=... file=.../>``.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmsctl.errors import DataFileError, Issue
from nmsctl.model import SplineGroup

__all__ = ["CeinmsRtSplines", "read_spline_coefficients", "read_spline_directory",
           "MuscleAnalysis", "find_muscle_analysis", "read_muscle_analysis"]

#: CEINMS-RT's basis is the uniform cubic B-spline without the 1/6 normalisation.
_BASIS_SCALE = 6.0


@dataclass
class CeinmsRtSplines:
    """One CEINMS-RT coefficient file.

    Attributes
    ----------
    path : Path
    subject : str
    dofs : list of str
    lower, upper : ndarray
        Radians.
    n_intervals : ndarray of int
    muscles : list of str
    coefficients : ndarray, shape (n_muscles, *(n_intervals + 3))
        In nmsctl's convention (C order over ``dofs``, normalised basis).
    extra_values : int
        Trailing values per muscle row that were ignored.
    """

    path: Path
    subject: str
    dofs: list[str]
    lower: np.ndarray
    upper: np.ndarray
    n_intervals: np.ndarray
    muscles: list[str]
    coefficients: np.ndarray
    extra_values: int = 0

    def spline_group(self) -> SplineGroup:
        """The file as an nmsctl :class:`~nmsctl.model.SplineGroup` (no fit error known)."""
        return SplineGroup(dofs=tuple(self.dofs), lower=self.lower.copy(), upper=self.upper.copy(),
                           n_nodes=self.n_intervals + 1, mtus=list(self.muscles),
                           coefficients=self.coefficients.copy(),
                           fit_rms_error=np.full(len(self.muscles), np.nan))


def _fields(line: str) -> list[str]:
    return [f for f in re.split(r"[\t ]+", line.strip()) if f]


def read_spline_coefficients(path) -> CeinmsRtSplines:
    """Read one CEINMS-RT spline coefficient file (layout in the module docstring).

    Raises
    ------
    DataFileError
        With the file, the line and what is wrong (e.g. too few coefficients for the grid).
    """
    path = Path(path)
    if not path.is_file():
        raise DataFileError.at(path, None, None, "file not found")
    try:
        lines = path.read_text(encoding="utf-8-sig", errors="strict").splitlines()
    except UnicodeDecodeError:
        raise DataFileError.at(path, None, None, "not a text file; CEINMS-RT coefficient files are text "
                               "(despite a .bin name)") from None

    def err(lineno, message, element=None):
        return DataFileError.at(path, lineno, element, message)

    # line 2: subject nDoF nMuscles (line 1 is a title)
    idx = [i for i, ln in enumerate(lines) if ln.strip()]
    if len(idx) < 2:
        raise err(1, "too short for a CEINMS-RT spline coefficient file")
    head = _fields(lines[idx[1]])
    try:
        subject, n_dof, n_mus = head[0], int(head[1]), int(head[2])
    except (IndexError, ValueError):
        raise err(idx[1] + 1, f"expected 'subject nDoF nMuscles', got {lines[idx[1]].strip()!r}") from None
    if not 1 <= n_dof <= 4 or n_mus < 1:
        raise err(idx[1] + 1, f"nDoF = {n_dof} must be 1..4 and nMuscles = {n_mus} >= 1")
    pos = 2
    dofs, lower, upper, nint = [], [], [], []
    for k in range(n_dof):
        if pos >= len(idx):
            raise err(len(lines), f"file ends before DOF {k + 1} of {n_dof}")
        f = _fields(lines[idx[pos]])
        try:
            name, lo, hi, n = f[0], float(f[1]), float(f[2]), int(f[3])
        except (IndexError, ValueError):
            raise err(idx[pos] + 1, f"expected 'dofName min max nIntervals', got {lines[idx[pos]].strip()!r}") from None
        if not (hi > lo and n >= 1 and math.isfinite(lo) and math.isfinite(hi)):
            raise err(idx[pos] + 1, f"DOF '{name}': need min < max and nIntervals >= 1")
        dofs.append(name)
        lower.append(lo)
        upper.append(hi)
        nint.append(n)
        pos += 1
    if pos >= len(idx):
        raise err(len(lines), "file ends before the muscle names")
    names_line = idx[pos]
    muscles = _fields(lines[names_line])
    if len(muscles) != n_mus:
        raise err(names_line + 1, f"{len(muscles)} muscle names but the header says {n_mus}")
    pos += 1
    if pos < len(idx) and not _fields(lines[idx[pos]])[0].lstrip("-").isdigit():
        pos += 1  # the "Muscle number  Coefficients ..." title line
    shape = tuple(n + 3 for n in nint)
    size = int(np.prod(shape))
    coefs, extra = [], None
    for k in range(n_mus):
        if pos >= len(idx):
            raise err(len(lines), f"file ends before the coefficients of muscle '{muscles[k]}' ({k + 1} of {n_mus})")
        lineno = idx[pos] + 1
        f = _fields(lines[idx[pos]])
        try:
            number = int(f[0])
            values = np.array([float(v) for v in f[1:]])
        except (IndexError, ValueError):
            raise err(lineno, f"coefficients of muscle '{muscles[k]}' are not numbers") from None
        if number != k:
            raise err(lineno, f"muscle number {number}, expected {k} ('{muscles[k]}')")
        if values.size < size:
            raise err(lineno, f"muscle '{muscles[k]}' has {values.size} values; the grid "
                      f"{'x'.join(str(n) for n in nint)} intervals needs {'x'.join(map(str, shape))} = {size}")
        if not np.all(np.isfinite(values[:size])):
            raise err(lineno, f"muscle '{muscles[k]}' has non-finite coefficients")
        extra = values.size - size if extra is None else extra
        c = values[:size].reshape(shape, order="F") * _BASIS_SCALE ** n_dof
        coefs.append(c)
        pos += 1
    return CeinmsRtSplines(path=path, subject=subject, dofs=dofs, lower=np.array(lower), upper=np.array(upper),
                           n_intervals=np.array(nint, dtype=np.int64), muscles=muscles,
                           coefficients=np.array(coefs), extra_values=int(extra or 0))


def read_spline_directory(path) -> list[CeinmsRtSplines]:
    """Every coefficient file (``*.txt``, ``*.bin``) of a directory, or one file, sorted by name.

    Raises
    ------
    DataFileError
        When the directory holds no coefficient file, a file is malformed, or a muscle has two
        splines.
    """
    path = Path(path)
    if path.is_file():
        files = [path]
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".txt", ".bin") and p.is_file())
    else:
        raise DataFileError.at(path, None, None, "spline coefficient file or directory not found")
    if not files:
        raise DataFileError.at(path, None, None, "no CEINMS-RT spline coefficient files (*.txt, *.bin) here")
    out, seen = [], {}
    for f in files:
        s = read_spline_coefficients(f)
        for m in s.muscles:
            if m in seen:
                raise DataFileError.at(f, None, None, f"muscle '{m}' also has a spline in {seen[m].name}; keep one")
            seen[m] = f
        out.append(s)
    return out


# --------------------------------------------------------------------------------------------
# MuscleAnalysis
# --------------------------------------------------------------------------------------------
_MA_LENGTH = "_MuscleAnalysis_Length.sto"
_MA_ARM = re.compile(r"^(?P<prefix>.*)_MuscleAnalysis_MomentArm_(?P<coord>.+)\.sto$")


@dataclass
class MuscleAnalysis:
    """MTU lengths and moment arms from OpenSim's MuscleAnalysis.

    Attributes
    ----------
    time : ndarray, shape (n,)
    muscles : list of str
    lengths : ndarray, shape (n, m)
        Metres.
    moment_arms : dict of str to ndarray (n, m)
        Per coordinate, metres (``-dL/dq`` sign), resampled to ``time`` when needed.
    files : dict of str to Path
        ``"length"`` and ``"moment_arm:<coordinate>"``.
    """

    time: np.ndarray
    muscles: list[str]
    lengths: np.ndarray
    moment_arms: dict[str, np.ndarray] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)


def find_muscle_analysis(directory, prefix: str | None = None) -> dict[str, Path]:
    """The MuscleAnalysis files of ``directory``: ``{"length": path, "<coordinate>": path, ...}``.

    Parameters
    ----------
    directory : path-like
        The AnalyzeTool results directory.
    prefix : str, optional
        The AnalyzeTool name (file prefix); needed when the folder holds several analyses.

    Raises
    ------
    DataFileError
        When no length file is found, or several prefixes are present and none was chosen.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise DataFileError.at(directory, None, None, "MuscleAnalysis results directory not found")
    lengths = sorted(p for p in directory.iterdir() if p.name.endswith(_MA_LENGTH))
    prefixes = [p.name[: -len(_MA_LENGTH)] for p in lengths]
    if prefix is None:
        if not prefixes:
            raise DataFileError.at(directory, None, None, f"no '*{_MA_LENGTH}' file here; run OpenSim's "
                                   "MuscleAnalysis (AnalyzeTool) with this results directory")
        if len(prefixes) > 1:
            raise DataFileError.at(directory, None, None, f"several MuscleAnalysis outputs ({', '.join(prefixes)}); "
                                   "choose one with prefix=")
        prefix = prefixes[0]
    elif prefix not in prefixes:
        from nmsctl.check import suggestion

        raise DataFileError.at(directory, None, None, f"no '{prefix}{_MA_LENGTH}'{suggestion(prefix, prefixes)}")
    out = {"length": directory / f"{prefix}{_MA_LENGTH}"}
    for p in sorted(directory.iterdir()):
        m = _MA_ARM.match(p.name)
        if m and m.group("prefix") == prefix:
            out[m.group("coord")] = p
    return out


def read_muscle_analysis(directory, prefix: str | None = None, coordinates=None, muscles=None) -> MuscleAnalysis:
    """Read MuscleAnalysis lengths and moment arms.

    Parameters
    ----------
    directory : path-like
        Results directory of the AnalyzeTool run (or the ``*_MuscleAnalysis_Length.sto`` file).
    prefix : str, optional
        File prefix (AnalyzeTool name) when the folder holds several.
    coordinates : sequence of str, optional
        Moment-arm files to read (default: all found).
    muscles : sequence of str, optional
        Columns to keep (default: all of the length file).

    Returns
    -------
    MuscleAnalysis

    Raises
    ------
    DataFileError
        For a missing file, muscle or coordinate (file, column and a suggestion).
    """
    from nmsctl.check import suggestion
    from nmsctl.io.sto import read_table

    directory = Path(directory)
    if directory.is_file() and directory.name.endswith(_MA_LENGTH):
        prefix = directory.name[: -len(_MA_LENGTH)]
        directory = directory.parent
    files = find_muscle_analysis(directory, prefix)
    lt = read_table(files["length"])
    names = list(muscles) if muscles is not None else list(lt.labels)
    lengths = lt.columns(names)
    available = [k for k in files if k != "length"]
    wanted = list(coordinates) if coordinates is not None else available
    arms, used = {}, {"length": files["length"]}
    issues = []
    for c in wanted:
        if c not in files:
            issues.append(Issue(directory, None, None, f"no moment-arm file for coordinate '{c}'"
                                f"{suggestion(c, available)} (MuscleAnalysis writes one per coordinate "
                                "of its moment_arm_coordinate_list, with compute_moments on)"))
            continue
        t = read_table(files[c])
        vals = t.columns(names)
        if vals.shape[0] != lt.time.shape[0] or not np.allclose(t.time, lt.time):
            vals = np.column_stack([np.interp(lt.time, t.time, vals[:, j]) for j in range(vals.shape[1])])
        arms[c] = vals
        used[f"moment_arm:{c}"] = files[c]
    if issues:
        raise DataFileError(issues)
    return MuscleAnalysis(time=lt.time, muscles=names, lengths=lengths, moment_arms=arms, files=used)
