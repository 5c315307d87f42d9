"""Reading the MUAP templates of decompositions for ``nmsctl analyze track``."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from nmsctl.errors import DataFileError, Issue
from nmsctl.io.analysis_io import read_decomposition_dir

__all__ = ["TemplateSet", "read_template_sets"]


@dataclass(eq=False)
class TemplateSet:
    """The MUAP templates of the units of one grid of one decomposition.

    Attributes
    ----------
    label : str
        ``<results directory>:<grid>`` as the user named the directory.
    path : Path
        The decomposition.h5 read.
    grid, muscle : str
    fs : float
    templates : ndarray, shape (n_units, n_channels, n_samples)
        NaN for channels left out of the decomposition.
    layout : ndarray of int, shape (rows, columns)
    ied_mm : float or None
    n_discharges : ndarray of int
    """

    label: str
    path: Path
    grid: str
    muscle: str
    fs: float
    templates: np.ndarray
    layout: np.ndarray
    ied_mm: float | None
    n_discharges: np.ndarray


def read_template_sets(paths) -> list[TemplateSet]:
    """Every grid of every decomposition in ``paths`` (results directories or decomposition.h5).

    Raises
    ------
    DataFileError
        Every problem of every file at once: a missing or damaged decomposition, a grid without
        MUAP templates or grid layout, templates whose shape disagrees with the units, or
        recordings of different sampling rates or template lengths (which cannot be compared).
    """
    import h5py

    out, issues, seen = [], [], {}
    for p in paths:
        p = Path(p)
        f5 = p / "decomposition.h5" if p.is_dir() else p
        # the same file under two names would match every unit with itself (similarity 1)
        key = f5.resolve()
        if key in seen:
            issues.append(Issue(f5, None, None, f"names the decomposition that '{seen[key]}' names too (given twice): "
                                "name each recording once (its units would all match themselves, similarity 1)"))
            continue
        seen[key] = p
        try:
            sets = read_decomposition_dir(p)
        except DataFileError as exc:
            issues.extend(exc.issues)
            continue
        with h5py.File(f5, "r") as f:
            for s in sets:
                g = f[s.name]
                where = f"'/{s.name}/muap_templates'"
                if "muap_templates" not in g:
                    issues.append(Issue(f5, None, where, "missing: re-run `nmsctl decompose` (it writes the MUAP "
                                                          "templates the tracking compares)"))
                    continue
                t = g["muap_templates"][()]
                n_u = len(s.discharges)
                if t.ndim != 3 or t.shape[0] != n_u or t.dtype.kind != "f":
                    issues.append(Issue(f5, None, where, f"shape {t.shape}, expected ({n_u}, channels, samples) "
                                                          "numbers (one template per unit); re-run `nmsctl decompose`"))
                    continue
                if s.grid_layout is None:
                    issues.append(Issue(f5, None, f"'/{s.name}' attribute grid_layout",
                                        "missing: the tracking needs the electrode positions; decompose with a known "
                                        "grid (<layout code=...> in the setup)"))
                    continue
                lay = np.asarray(s.grid_layout, dtype=np.int64)
                if lay.ndim != 2 or lay.size == 0:
                    issues.append(Issue(f5, None, f"'/{s.name}' attribute grid_layout",
                                        f"shape {lay.shape} is not a grid of rows and columns (channel index per "
                                        "electrode); re-run `nmsctl decompose`"))
                    continue
                if lay.max() >= t.shape[1]:
                    issues.append(Issue(f5, None, f"'/{s.name}' attribute grid_layout",
                                        f"shape {lay.shape} with channel {int(lay.max())} but the templates have "
                                        f"{t.shape[1]} channels; re-run `nmsctl decompose`"))
                    continue
                inf = np.isinf(t)
                if inf.any():  # NaN marks a channel left out; an infinite value is damage
                    u, c = map(int, np.argwhere(inf.any(axis=2))[0])
                    issues.append(Issue(f5, None, where, f"{int(inf.sum())} infinite values (first: unit {u}, "
                                                          f"channel {c + 1}); re-run `nmsctl decompose`"))
                    continue
                bad = ~np.isfinite(t).all(axis=2) & np.isfinite(t).any(axis=2)
                if bad.any():
                    u, c = map(int, np.argwhere(bad)[0])
                    issues.append(Issue(f5, None, where, f"{int(bad.sum())} templates partly non-finite (first: unit "
                                                          f"{u}, channel {c + 1}); re-run `nmsctl decompose`"))
                    continue
                out.append(TemplateSet(f"{p}:{s.name}", f5, s.name, s.muscle, float(s.fs), t.astype(np.float64), lay,
                                       s.ied_mm, np.array([len(d) for d in s.discharges], dtype=np.int64)))
    if out and not issues:
        first = out[0]
        for ts in out[1:]:
            if ts.fs != first.fs or ts.templates.shape[2] != first.templates.shape[2]:
                issues.append(Issue(ts.path, None, ts.grid, f"{ts.fs:g} Hz and {ts.templates.shape[2]}-sample templates, "
                                    f"but {first.label} has {first.fs:g} Hz and {first.templates.shape[2]}: track "
                                    "decompositions of the same sampling rate and templateHalfWidth"))
    if issues:
        raise DataFileError(issues)
    return out
