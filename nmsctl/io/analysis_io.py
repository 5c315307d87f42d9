"""Read decompositions for the motor-unit analyses; write their results (CSV, HDF5, .sto).

Inputs: a results directory of ``nmsctl decompose`` (its ``decomposition.h5``: per grid the
muscle, sampling rate, record length, discharges, sources, grid layout), or an EMG file whose
own reference decomposition is analysed (OTBiolab+ ``.mat`` exported with a decomposition).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmsctl.check import MAX_EMG_RATE_HZ
from nmsctl.errors import DataFileError, Issue

__all__ = ["UnitSet", "read_decomposition_dir", "read_unit_properties", "write_csv",
           "write_muap_templates"]


@dataclass(eq=False)
class UnitSet:
    """The decoded units of one grid.

    Attributes
    ----------
    name, muscle : str
    fs : float
    n_samples : int
        Samples of the decomposed record.
    start_sample : int
        File sample of the record's first sample (discharges are file samples).
    discharges : list of ndarray
        File samples per unit.
    sources : ndarray or None, shape (n_units, n_samples)
    grid_layout : ndarray or None
    ied_mm : float or None
    source_file : str
    sil : ndarray or None
        SIL per unit (None when the file has none).
    """

    name: str
    muscle: str
    fs: float
    n_samples: int
    start_sample: int
    discharges: list
    sources: np.ndarray | None = None
    grid_layout: np.ndarray | None = None
    ied_mm: float | None = None
    source_file: str = ""
    extra: dict = field(default_factory=dict)
    sil: np.ndarray | None = None

    def local(self) -> list:
        """Discharges counted from the record's first sample."""
        return [d - self.start_sample for d in self.discharges]


#: Longest record a decomposition file may describe [s] (n_samples / fs).
MAX_RECORD_SECONDS = 24 * 3600.0


def _one_number(g, key, f5, issues, *, whole=False, low=None, required=True, default=None, unit=""):
    """Attribute ``key`` of group ``g`` as one finite number (whole and >= ``low`` when asked, > 0
    when ``low`` is None and not ``whole``); None after a recorded problem.
    """
    element = f"'/{g.name.strip('/')}' attribute {key}"
    if key not in g.attrs:
        if required:
            issues.append(Issue(f5, None, element, "missing; re-run `nmsctl decompose` to write a complete file"))
        return default
    raw = g.attrs[key]
    if isinstance(raw, (bytes, str)) or np.iscomplexobj(raw):
        raw_s = raw.decode("utf-8", "replace") if isinstance(raw, bytes) else raw
        issues.append(Issue(f5, None, element, f"{key} {raw_s!r} is not a number; store it as a number"))
        return None
    try:
        arr = np.asarray(raw, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        issues.append(Issue(f5, None, element, f"{key} {raw!r} is not a number; store it as a number"))
        return None
    if arr.size != 1:
        issues.append(Issue(f5, None, element, f"{key} must be one number, got {arr.size} values"))
        return None
    v = float(arr[0])
    if whole:
        if not (np.isfinite(v) and v == round(v) and v >= low):
            issues.append(Issue(f5, None, element, f"{key} = {v:g} must be a whole number >= {low}"))
            return None
        return int(v)
    if not (np.isfinite(v) and v > 0):
        issues.append(Issue(f5, None, element, f"{key} = {v:g} must be a positive number{unit}"))
        return None
    return v


def _whole_vector(g, key, f5, issues):
    """Dataset ``key`` of ``g`` as a 1-D int64 array of whole numbers; None after a recorded problem."""
    element = f"'/{g.name.strip('/')}/{key}'"
    ds = g[key]
    if not isinstance(ds, _h5_dataset_type()):
        issues.append(Issue(f5, None, element, "must be a dataset; re-run `nmsctl decompose`"))
        return None
    if ds.ndim != 1:
        issues.append(Issue(f5, None, element, f"must be 1-D, got shape {ds.shape}; re-run `nmsctl decompose`"))
        return None
    a = ds[()]
    if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)) or \
            (np.issubdtype(a.dtype, np.floating) and not np.all(np.isfinite(a) & (a == np.round(a)))):
        issues.append(Issue(f5, None, element, f"must hold whole numbers, got {a.dtype} values; re-run `nmsctl "
                            "decompose`"))
        return None
    return a.astype(np.int64)


def _h5_dataset_type():
    import h5py

    return h5py.Dataset


def read_unit_set(name, g, f5, issues, *, load_sources: bool = True) -> UnitSet | None:
    """One grid (HDF5 group ``g``) of the decomposition.h5 ``f5``, every value checked against
    what ``nmsctl decompose`` writes (problems appended to ``issues``; None after one). The report
    reads its grids through this too; ``load_sources=False`` checks the sources' shape without
    reading them.
    """
    n_before = len(issues)
    fs = _one_number(g, "fs", f5, issues, unit=" of Hz")
    if fs is not None and fs > MAX_EMG_RATE_HZ:  # else a damaged fs defeats the 24 h bound below
        issues.append(Issue(f5, None, f"'/{name}' attribute fs", f"fs = {fs:g} Hz is above {MAX_EMG_RATE_HZ:g} Hz, "
                            "which `nmsctl decompose` refuses; this file is damaged: re-run `nmsctl decompose`"))
        fs = None
    n_samples = _one_number(g, "n_samples", f5, issues, whole=True, low=1)
    if fs is not None and n_samples is not None and n_samples / fs > MAX_RECORD_SECONDS:
        # analyses allocate arrays of n_samples (a damaged or edited value of 10^12 exhausted
        # memory): HD-EMG records last minutes
        issues.append(Issue(f5, None, f"'/{name}' attribute n_samples",
                            f"n_samples = {n_samples} at fs = {fs:g} Hz is {n_samples / fs / 3600:.3g} h of "
                            f"recording (more than {MAX_RECORD_SECONDS / 3600:g} h is not a decomposition of "
                            "one record); re-run `nmsctl decompose`"))
        n_samples = None
    start = _one_number(g, "start_sample", f5, issues, whole=True, low=0, required=False, default=0)
    ied = _one_number(g, "ied_mm", f5, issues, required=False, unit=" of mm")
    params = {}
    if "parameters" in g.attrs:
        raw = g.attrs["parameters"]
        try:
            params = json.loads(raw.decode() if isinstance(raw, bytes) else str(raw))
        except (ValueError, UnicodeDecodeError):
            params = None
        if not isinstance(params, dict):
            issues.append(Issue(f5, None, f"'/{name}' attribute parameters", "not a JSON object "
                                "(the decomposition parameters); re-run `nmsctl decompose` or remove it"))
    u = _whole_vector(g, "discharge_unit", f5, issues)
    s = _whole_vector(g, "discharge_sample", f5, issues) if "discharge_sample" in g else None
    if "discharge_sample" not in g:
        issues.append(Issue(f5, None, f"'/{name}/discharge_sample'", "missing; re-run `nmsctl decompose`"))
    counts = _whole_vector(g, "n_discharges", f5, issues) if "n_discharges" in g else None
    n_u = None
    if u is not None and s is not None:
        if u.size != s.size:
            issues.append(Issue(f5, None, f"'/{name}/discharge_unit'", f"{u.size} values but /{name}/discharge_sample "
                                f"has {s.size}; there is one unit index per discharge"))
        elif u.size and u.min() < 0:
            issues.append(Issue(f5, None, f"'/{name}/discharge_unit'", f"unit index {int(u.min())}: units are "
                                "numbered from 0"))
        elif counts is not None:
            if u.size and u.max() >= counts.size:
                issues.append(Issue(f5, None, f"'/{name}/n_discharges'", f"unit index {int(u.max())} in "
                                    f"/{name}/discharge_unit but n_discharges has {counts.size} units"))
            elif not np.array_equal(np.bincount(u, minlength=counts.size), counts):
                issues.append(Issue(f5, None, f"'/{name}/n_discharges'", "the counts per unit disagree with "
                                    f"/{name}/discharge_unit; re-run `nmsctl decompose`"))
            else:
                n_u = int(counts.size)
        elif u.size and u.max() >= u.size:
            issues.append(Issue(f5, None, f"'/{name}/discharge_unit'", f"unit index {int(u.max())} but only {u.size} "
                                "discharges; units are numbered 0, 1, ... (each with a discharge)"))
        else:
            n_u = int(u.max()) + 1 if u.size else 0
        if n_samples is not None and start is not None and s.size:
            outside = (s < start) | (s >= start + n_samples)
            if outside.any():
                issues.append(Issue(f5, None, f"'/{name}/discharge_sample'", f"{int(outside.sum())} discharges outside "
                                    f"the record (samples {start}..{start + n_samples - 1}, from start_sample and "
                                    f"n_samples; first: {int(s[outside][0])}); re-run `nmsctl decompose`"))
    sil = None
    if "sil" in g:
        ds = g["sil"]
        if not isinstance(ds, _h5_dataset_type()) or ds.ndim != 1 or ds.dtype.kind not in "fiu" or (
                n_u is not None and ds.shape[0] != n_u):
            issues.append(Issue(f5, None, f"'/{name}/sil'", f"shape {getattr(ds, 'shape', None)}, expected "
                                f"({n_u},) numbers (one SIL per unit); re-run `nmsctl decompose`"))
        else:
            sil = np.asarray(ds[()], dtype=np.float64)
    sources = None
    if "sources" in g:
        ds = g["sources"]
        if n_u is not None and n_samples is not None and (not isinstance(ds, _h5_dataset_type()) or ds.ndim != 2 or
                                                          ds.shape != (n_u, n_samples)):
            issues.append(Issue(f5, None, f"'/{name}/sources'", f"shape {getattr(ds, 'shape', None)}, expected "
                                f"({n_u}, {n_samples}) (units x samples)"))
        elif len(issues) == n_before and load_sources:
            sources = ds[()]
    if len(issues) != n_before:
        return None
    muscle = g.attrs.get("muscle", name)
    muscle = muscle.decode("utf-8", "replace") if isinstance(muscle, bytes) else str(muscle)
    source_file = g.attrs.get("source_file", "")
    return UnitSet(name=name, muscle=muscle, fs=fs, n_samples=n_samples, start_sample=start,
                   discharges=[np.sort(s[u == k]) for k in range(n_u)], sources=sources,
                   grid_layout=g.attrs["grid_layout"] if "grid_layout" in g.attrs else None, ied_mm=ied,
                   source_file=source_file.decode("utf-8", "replace") if isinstance(source_file, bytes)
                   else str(source_file),
                   extra={"parameters": params}, sil=sil)


def read_decomposition_dir(path) -> list[UnitSet]:
    """The grids of ``path/decomposition.h5`` (or of that file given directly).

    Raises
    ------
    DataFileError
        If the file is missing, not HDF5, holds no grid, or any value of a grid has the wrong
        type, shape or range (every problem of every grid at once, each naming the attribute or
        dataset).
    """
    import h5py

    p = Path(path)
    f5 = p / "decomposition.h5" if p.is_dir() else p
    if not f5.is_file():
        raise DataFileError([Issue(f5, None, None, "no decomposition.h5 here; give the results directory "
                                                   "of `nmsctl decompose`")])
    out, issues = [], []
    try:
        with h5py.File(f5, "r") as f:
            for name, g in f.items():
                if not isinstance(g, h5py.Group) or "discharge_unit" not in g:
                    continue
                unit_set = read_unit_set(name, g, f5, issues)
                if unit_set is not None:
                    out.append(unit_set)
    except (OSError, KeyError) as exc:
        raise DataFileError([Issue(f5, None, None, f"cannot read the decomposition ({exc}); "
                                                   "re-run `nmsctl decompose`")]) from None
    if issues:
        raise DataFileError(issues)
    if not out:
        raise DataFileError([Issue(f5, None, None, "holds no decomposed grid; re-run `nmsctl decompose`")])
    return out


def read_unit_properties(path):
    """Read a unit_properties.csv (of ``nmsctl analyze units``) as a DataFrame, names kept as text.

    Muscle and grid names may be digits (``1``) or words pandas reads as missing (``NA``,
    ``null``); they are read as the strings they are so that they match the decomposition's
    names. Other columns are parsed as usual.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    pandas.DataFrame
        With ``.attrs["lines"]``: the 1-based file line of every row (for messages).

    Raises
    ------
    DataFileError
        If the file is not UTF-8 text or not a readable CSV table (naming the line).
    """
    import io

    import pandas as pd

    from nmsctl.io.text import TextProblem, decode_text

    p = Path(path)
    try:
        text = decode_text(p.read_bytes())
    except TextProblem as e:
        raise DataFileError([Issue(p, e.line, None, f"{e.reason}: give the unit_properties.csv of "
                                                    "`nmsctl analyze units`")]) from None
    lines = text.splitlines()
    data = [i + 1 for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    try:
        frame = pd.read_csv(io.StringIO(text), comment="#")
        names = [c for c in ("muscle", "grid") if c in frame.columns]
        if names:
            as_text = pd.read_csv(io.StringIO(text), comment="#", usecols=names, dtype=str, keep_default_na=False)
            for c in names:
                frame[c] = as_text[c]
    except (pd.errors.ParserError, pd.errors.EmptyDataError, ValueError) as e:
        raise DataFileError([Issue(p, None, None, f"not a readable CSV table ({str(e).strip().splitlines()[0]}); give "
                                                  "the unit_properties.csv of `nmsctl analyze units`")]) from None
    # rows in file order: the header is the first data line
    frame.attrs["lines"] = data[1:1 + len(frame)] if len(data) > len(frame) else [None] * len(frame)
    return frame


def write_csv(path, frame, provenance=None) -> Path:
    """A DataFrame as CSV with ``#`` provenance lines first (read with ``comment="#"``)."""
    from nmsctl.io.atomic import atomic_write

    with atomic_write(path, newline="") as fh:
        for k, v in (provenance or {}).items():
            fh.write(f"# {k}: {v}\n")
        frame.to_csv(fh, index=False, float_format="%.10g", lineterminator="\n")
    return Path(path)


def write_muap_templates(path, templates, provenance=None) -> Path:
    """Write ``muap_templates.h5``: per grid ``/<grid>`` the MUAP templates of its units.

    Units x channels x samples, float32, uV; provenance as ``provenance:<key>`` root attributes.

    The file is built in memory and written in one ordinary write (:func:`nmsctl.io.atomic.h5_file`):
    a full disk or a file-size limit is a plain ``OSError`` and no partial file is left.

    Parameters
    ----------
    path : str or Path
    templates : dict of str to ndarray or None
        Grid name -> templates; None (no EMG) writes no dataset for that grid.
    provenance : dict, optional
    """
    from nmsctl.io.atomic import h5_file

    with h5_file(path) as f:
        for k, v in (provenance or {}).items():
            f.attrs[f"provenance:{k}"] = str(v)
        for name, t in templates.items():
            if t is not None:
                ds = f.create_dataset(name, data=np.asarray(t, dtype=np.float32), compression="gzip", shuffle=True)
                ds.attrs["description"] = "spike-triggered average of the band-passed EMG (units x channels x samples)"
                ds.attrs["unit"] = "uV"
    return Path(path)
