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

from nmsctl.errors import DataFileError, Issue

__all__ = ["UnitSet", "read_decomposition_dir", "write_csv"]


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

    def local(self) -> list:
        """Discharges counted from the record's first sample."""
        return [d - self.start_sample for d in self.discharges]


def read_decomposition_dir(path) -> list[UnitSet]:
    """The grids of ``path/decomposition.h5`` (or of that file given directly)."""
    import h5py

    p = Path(path)
    f5 = p / "decomposition.h5" if p.is_dir() else p
    if not f5.is_file():
        raise DataFileError([Issue(f5, None, None, "no decomposition.h5 here; give the results directory "
                                                   "of `nmsctl decompose`")])
    out = []
    try:
        with h5py.File(f5, "r") as f:
            for name, g in f.items():
                if not isinstance(g, h5py.Group) or "discharge_unit" not in g:
                    continue
                u = g["discharge_unit"][()]
                s = g["discharge_sample"][()]
                n_u = len(g["n_discharges"]) if "n_discharges" in g else (int(u.max()) + 1 if len(u) else 0)
                out.append(UnitSet(
                    name=name, muscle=str(g.attrs.get("muscle", name)), fs=float(g.attrs["fs"]),
                    n_samples=int(g.attrs["n_samples"]), start_sample=int(g.attrs.get("start_sample", 0)),
                    discharges=[np.sort(s[u == k]).astype(np.int64) for k in range(n_u)],
                    sources=g["sources"][()] if "sources" in g else None,
                    grid_layout=g.attrs["grid_layout"] if "grid_layout" in g.attrs else None,
                    ied_mm=float(g.attrs["ied_mm"]) if "ied_mm" in g.attrs else None,
                    source_file=str(g.attrs.get("source_file", "")),
                    extra={"parameters": json.loads(g.attrs.get("parameters", "{}"))}))
    except (OSError, KeyError) as exc:
        raise DataFileError([Issue(f5, None, None, f"cannot read the decomposition ({exc}); "
                                                   "re-run `nmsctl decompose`")]) from None
    if not out:
        raise DataFileError([Issue(f5, None, None, "holds no decomposed grid; re-run `nmsctl decompose`")])
    return out


def write_csv(path, frame, provenance=None) -> Path:
    """A DataFrame as CSV with ``#`` provenance lines first (read with ``comment="#"``)."""
    from nmsctl.io.atomic import atomic_write

    with atomic_write(path, newline="") as fh:
        for k, v in (provenance or {}).items():
            fh.write(f"# {k}: {v}\n")
        frame.to_csv(fh, index=False, float_format="%.10g", lineterminator="\n")
    return Path(path)
