"""Write decomposition results: discharges.csv, units.csv, cst.sto, decomposition.h5, openhdemg JSON.

Layout of a results directory::

    discharges.csv              muscle,unit,sample,time_s   (one row per discharge)
    units.csv                   muscle,unit,n_discharges,sil,pnr,mean_rate_hz,cov_isi
    cst.sto                     cumulative spike train per muscle at the EMG rate (OpenSim storage)
    decomposition.h5            per grid: sources, separation vectors and filters, discharges,
                                MUAP templates per channel, quality, parameters; provenance
                                (every name, type and shape: docs/decompose.md, "decomposition.h5
                                format"; a test keeps the two in step)
    <grid>_openhdemg.json       gzip-compressed JSON in openhdemg's layout (open it in openhdemg's
                                GUI or with ``openhdemg.library.emg_from_json``)

Samples and times are counted from the first sample of the file (a time range moves the
start, not the numbering). Units are numbered from 0 per muscle in order of first discharge.
Every file is written atomically (complete or absent) and carries the provenance.
"""
from __future__ import annotations

import csv
import gzip
import json
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from nmsctl.check import check_name
from nmsctl.errors import InputError
from nmsctl.io.atomic import atomic_path, atomic_write, h5_file
from nmsctl.io.sto import write_sto

__all__ = ["GridDecomposition", "write_decomposition_results", "write_discharges_csv",
           "write_units_csv", "write_cst_sto", "write_decomposition_h5", "write_openhdemg_json",
           "openhdemg_dict"]


@dataclass(eq=False)
class GridDecomposition:
    """What the writers need about one decomposed grid.

    Attributes
    ----------
    name : str
        Unique name of the grid in the setup (names the HDF5 group and JSON file).
    muscle : str
    decomposer : Decomposer
        Fitted.
    emg : ndarray, shape (n_samples, n_channels)
        The raw EMG that was decomposed (for openhdemg's RAW_SIGNAL).
    fs : float
    start_sample : int
        Index in the file of the first decomposed sample.
    channel_names : list of str
    ied_mm : float or None
    grid_layout : ndarray or None
    reference_signal : ndarray or None
        Force or target path (openhdemg's REF_SIGNAL), same length as ``emg``.
    source_file : str
    parameters : dict
    duplicate_of : list of (str, int) or None
        Per unit: ``(grid name, unit)`` of the unit of another grid of the same muscle that it
        repeats (left out of the muscle's CST), else None; empty means none marked.
    """

    name: str
    muscle: str
    decomposer: object
    emg: np.ndarray
    fs: float
    start_sample: int = 0
    channel_names: list = field(default_factory=list)
    ied_mm: float | None = None
    grid_layout: np.ndarray | None = None
    reference_signal: np.ndarray | None = None
    source_file: str = ""
    parameters: dict = field(default_factory=dict)
    duplicate_of: list = field(default_factory=list)

    @property
    def units(self):
        """The accepted motor units of the grid (the decomposer's ``units_``)."""
        return self.decomposer.units_

    @property
    def n_samples(self) -> int:
        """Samples per channel of the decomposed record."""
        return int(self.emg.shape[0])


def _fmt(v) -> str:
    if isinstance(v, float):
        return "nan" if not np.isfinite(v) else repr(round(v, 6))
    return str(v)


def _prov_comment_lines(prov) -> list[str]:
    return [f"# {k}: {v}" for k, v in (prov or {}).items()]


def write_discharges_csv(path, grids, provenance=None) -> Path:
    """``muscle,unit,sample,time_s,grid``, one row per discharge (units are numbered per grid),
    provenance as ``#`` comment lines at the top (``pandas.read_csv(path, comment='#')`` reads it).
    """
    path = Path(path)
    with atomic_write(path, newline="") as fh:
        for line in _prov_comment_lines(provenance):
            fh.write(line + "\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["muscle", "unit", "sample", "time_s", "grid"])
        for g in grids:
            for k, u in enumerate(g.units):
                s = u.discharges + g.start_sample
                for v in s:
                    w.writerow([g.muscle, k, int(v), repr(round(float(v) / g.fs, 9)), g.name])
    return path


def write_units_csv(path, grids, provenance=None) -> Path:
    """``muscle,unit,n_discharges,sil,pnr,mean_rate_hz,cov_isi`` (plus ``grid`` and
    ``duplicate_of``, ``grid:unit`` of the unit of another grid of the muscle that this one
    repeats, empty otherwise), one row per unit.
    """
    path = Path(path)
    with atomic_write(path, newline="") as fh:
        for line in _prov_comment_lines(provenance):
            fh.write(line + "\n")
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["muscle", "unit", "n_discharges", "sil", "pnr", "mean_rate_hz", "cov_isi", "grid", "duplicate_of"])
        for g in grids:
            for k, u in enumerate(g.units):
                w.writerow([g.muscle, k, len(u.discharges), _fmt(u.sil), _fmt(u.pnr), _fmt(u.mean_rate_hz),
                            _fmt(u.cov_isi), g.name, _duplicate_label(g, k)])
    return path


def _duplicate_label(g: GridDecomposition, k: int) -> str:
    mark = g.duplicate_of[k] if g.duplicate_of else None
    return "" if mark is None else f"{mark[0]}:{mark[1]}"


def write_cst_sto(path, tables, provenance=None) -> list[Path]:
    """Write the cumulative spike trains per muscle (:func:`nmsctl.decomposition.cst.muscle_csts`).

    One table (grids sharing one sampling rate) is ``path`` itself (``cst.sto``); with several
    (grids that differ in sampling rate) each is ``cst_<muscle>.sto`` beside it. ``time`` counts
    from the start of the EMG file.
    """
    path = Path(path)
    prov = {k: v for k, v in (provenance or {}).items() if not k.startswith("input:")}
    prov = {k.replace(" ", "_").replace("=", "_"): v for k, v in prov.items()}
    prov["unit"] = "discharges per sample"
    note = "cumulative spike train per muscle: number of motor-unit discharges at each EMG sample"
    written = []
    for tab in tables:
        time = (tab.start_sample + np.arange(tab.values.shape[0])) / tab.fs
        target = path if len(tables) == 1 and tab.single_file else path.with_name(f"cst_{_label(tab.muscles[0])}.sto")
        written.append(write_sto(target, time, tab.values, [_label(m) for m in tab.muscles], name="cst",
                                 provenance=prov, comments=note))
    return written


def _label(name: str) -> str:
    return "_".join(str(name).split()) or "muscle"


def _str_array(values):
    return np.array([str(v) for v in values], dtype=h5py.string_dtype())


def write_decomposition_h5(path, grids, provenance=None, *, store_sources: bool = True) -> Path:
    """Everything learned, per grid group ``/<name>`` (see the module docstring)."""
    path = Path(path)
    with h5_file(path) as f:
        for k, v in (provenance or {}).items():
            f.attrs[f"provenance:{k}"] = str(v)
        f.attrs["format"] = "nmsctl decomposition 1"
        for g in grids:
            d = g.decomposer
            grp = f.create_group(g.name)
            grp.attrs["muscle"] = g.muscle
            grp.attrs["fs"] = float(g.fs)
            grp.attrs["n_samples"] = g.n_samples
            grp.attrs["start_sample"] = int(g.start_sample)
            grp.attrs["source_file"] = g.source_file
            grp.attrs["extension_factor"] = int(d.extension_factor_)
            grp.attrs["n_components"] = int(d.n_components_)
            grp.attrs["n_candidates"] = int(d.n_candidates_)
            grp.attrs["powerline_hz"] = float(d.powerline_ or 0.0)
            grp.attrs["parameters"] = json.dumps({**d.get_params(), **g.parameters}, default=str)
            grp.attrs["timings_s"] = json.dumps(d.timings_)
            grp.attrs["blas_threads"] = -1 if getattr(d, "n_threads_", None) is None else int(d.n_threads_)
            grp.attrs["excluded_channels"] = json.dumps({str(k): v for k, v in d.excluded_channels_.items()})
            grp.create_dataset("channels_used", data=np.asarray(d.channels_, dtype=np.int64))
            if g.channel_names:
                grp.attrs["channel_names"] = _str_array(g.channel_names)
            if g.grid_layout is not None:
                grp.attrs["grid_layout"] = np.asarray(g.grid_layout, dtype=np.int64)
            if g.ied_mm is not None:
                grp.attrs["ied_mm"] = float(g.ied_mm)
            units = d.units_
            nu = len(units)
            unit_idx = np.concatenate([np.full(len(u.discharges), k, np.int32) for k, u in enumerate(units)]) if nu else np.zeros(0, np.int32)
            samples = np.concatenate([u.discharges for u in units]) + g.start_sample if nu else np.zeros(0, np.int64)
            grp.create_dataset("discharge_unit", data=unit_idx)
            ds = grp.create_dataset("discharge_sample", data=samples.astype(np.int64))
            ds.attrs["description"] = "sample index in the source file (0 = its first sample)"
            for name in ("sil", "pnr", "cov_isi", "mean_rate_hz"):
                grp.create_dataset(name, data=np.array([getattr(u, name) for u in units], dtype=np.float64))
            grp.create_dataset("n_discharges", data=np.array([len(u.discharges) for u in units], dtype=np.int64))
            ds = grp.create_dataset("duplicate_of", data=_str_array([_duplicate_label(g, k) for k in range(nu)]))
            ds.attrs["description"] = ("per unit, 'grid:unit' of the unit of another grid of the same muscle that it "
                                       "repeats (counted once in the muscle's CST), empty otherwise")
            vec = np.array([u.vector for u in units], dtype=np.float32).T if nu else np.zeros((d.n_components_, 0), np.float32)
            ds = grp.create_dataset("separation_vectors", data=vec)
            ds.attrs["description"] = "unit separation vectors in whitened coordinates (components x units)"
            ds = grp.create_dataset("filters", data=np.asarray(d.filters_, dtype=np.float32), compression="gzip", shuffle=True)
            ds.attrs["description"] = ("filters on the extended filtered EMG (channels_used x extension_factor rows, "
                                       "lag-major: row d*n + i is channel i delayed by d samples) x units")
            ds = grp.create_dataset("muap_templates", data=d.templates_, compression="gzip", shuffle=True)
            ds.attrs["description"] = "spike-triggered average of the filtered EMG (units x channels x samples), centred on the discharge"
            ds.attrs["half_width_s"] = float(d.template_window_s)
            if store_sources:
                ds = grp.create_dataset("sources", data=d.sources_, compression="gzip", shuffle=True,
                                        chunks=(1, min(g.n_samples, 1 << 16)) if nu else None)
                ds.attrs["description"] = "unit sources (units x samples), scaled so the mean at the discharges is 1"
    return path


def openhdemg_dict(g: GridDecomposition) -> dict:
    """The grid's result as openhdemg's ``emgfile`` dictionary, every value JSON-encoded.

    Matches what ``openhdemg.library.save_json_emgfile`` writes for a decomposed file (source
    ``"CUSTOMCSV"``): DataFrames in pandas' ``orient="split"`` layout, MUPULSES as lists.
    """
    import pandas as pd

    d = g.decomposer
    units = d.units_
    n = g.n_samples
    raw = pd.DataFrame(np.asarray(g.emg, dtype=np.float64))
    if g.reference_signal is not None:
        ref = pd.DataFrame({0: np.asarray(g.reference_signal, dtype=np.float64)})
    else:
        ref = pd.DataFrame(columns=[0])
    acc = pd.DataFrame([u.sil for u in units]) if units else pd.DataFrame(columns=[0])
    ipts = pd.DataFrame(np.asarray(d.sources_, dtype=np.float64).T) if units else pd.DataFrame(columns=[0])
    binary = np.zeros((n, len(units)), dtype=np.int8)
    for k, u in enumerate(units):
        binary[u.discharges[(u.discharges >= 0) & (u.discharges < n)], k] = 1
    bmf = pd.DataFrame(binary) if units else pd.DataFrame(columns=[0])
    return {
        "SOURCE": json.dumps("CUSTOMCSV"),
        "FILENAME": json.dumps(Path(g.source_file).name if g.source_file else g.name),
        "RAW_SIGNAL": raw.to_json(orient="split"),
        "REF_SIGNAL": ref.to_json(orient="split"),
        "ACCURACY": acc.to_json(orient="split"),
        "IPTS": ipts.to_json(orient="split"),
        "MUPULSES": json.dumps([u.discharges.astype(int).tolist() for u in units]),
        "FSAMP": json.dumps(float(g.fs)),
        "IED": json.dumps(float(g.ied_mm) if g.ied_mm else 8.0),
        "EMG_LENGTH": json.dumps(int(n)),
        "NUMBER_OF_MUS": json.dumps(len(units)),
        "BINARY_MUS_FIRING": bmf.to_json(orient="split"),
        "EXTRAS": pd.DataFrame(columns=[0]).to_json(orient="split"),
    }


def write_openhdemg_json(path, g: GridDecomposition, compresslevel: int = 4) -> Path:
    """openhdemg-compatible file (gzip-compressed JSON, as openhdemg writes and reads)."""
    path = Path(path)
    payload = openhdemg_dict(g)
    with atomic_path(path) as tmp:
        with gzip.open(tmp, "wt", encoding="utf-8", compresslevel=compresslevel) as fh:
            json.dump(payload, fh)
    return path


def write_decomposition_results(grids, results_dir, provenance=None, *, csts=(), openhdemg: bool = True,
                                store_sources: bool = True) -> list[Path]:
    """Write every output of a decomposition into ``results_dir`` (created if needed).

    ``csts`` are the muscles' cumulative spike trains (:func:`nmsctl.decomposition.cst.muscle_csts`),
    written as ``cst.sto``.

    Returns
    -------
    list of Path
        The files written.
    """
    results_dir = Path(results_dir)
    results_dir.mkdir(parents=True, exist_ok=True)
    grids = list(grids)
    issues = []
    for g in grids:  # grid names name HDF5 groups and JSON files; muscle names name .sto files
        check_name(g.name, "grid name", element="grid", issues=issues)
        check_name(_label(g.muscle), "muscle name", element="grid", issues=issues)
    if issues:
        raise InputError(issues)
    out = [write_discharges_csv(results_dir / "discharges.csv", grids, provenance),
           write_units_csv(results_dir / "units.csv", grids, provenance)]
    out += write_cst_sto(results_dir / "cst.sto", csts, provenance)
    out.append(write_decomposition_h5(results_dir / "decomposition.h5", grids, provenance, store_sources=store_sources))
    if openhdemg:
        for g in grids:
            out.append(write_openhdemg_json(results_dir / f"{_label(g.name)}_openhdemg.json", g))
    return out
