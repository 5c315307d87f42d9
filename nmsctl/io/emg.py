"""Reading HD-EMG recordings: OTBiolab+ ``.mat`` exports, HDF5, CSV (and writing HDF5).

Formats (chosen from the extension unless ``fmt`` is given):

* ``otb-mat`` (``.mat``): OTBiolab+ MATLAB export, as in openhdemg's ``otb_testfile.mat``: a
  ``Data`` matrix (samples x columns, possibly wrapped in a 1x1 cell), ``Description`` (one
  text per column), ``SamplingFrequency``. EMG columns are those named
  ``"<muscle> - <adapter> - <grid code> (<n>)[uV]"``; columns ``"... Decomposition of ..."``
  (binary firings) and ``"... Source for decomposition of ..."`` are read as a reference
  decomposition, anything else (force, paths) as auxiliary signals. A file with several
  grids needs ``grid=`` (its number, muscle or code). MATLAB v7.3 (HDF5) files are read too.
* ``hdf5`` (``.h5``, ``.hdf5``): dataset ``/emg`` (samples x channels) with attribute ``fs``
  (Hz); optional attributes ``channel_names``, ``muscle``, ``unit``, ``grid_layout`` (rows x
  columns array of channel indices, -1 for no electrode), ``ied_mm``, ``grid_code``; optional
  group ``/aux`` of 1-D signals. This is also what :func:`write_emg_hdf5` and
  ``nmsctl simulate hdemg`` write.
* ``csv`` (``.csv``, ``.txt``): one column per channel, an optional header row, an optional
  time column (``time``, ``time_s`` or ``t``, seconds) from which the sampling rate follows.
  Without a time column the sampling rate must be given.

Every problem is a :class:`~nmsctl.errors.DataFileError` naming the file, the row/column or
dataset, and the fix. Non-finite samples are not an error here: the decomposition leaves such
channels out (and says so).
"""
from __future__ import annotations

import io
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import h5py
import numpy as np

from nmsctl.check import plain
from nmsctl.errors import DataFileError, Issue
from nmsctl.io.atomic import h5_file
from nmsctl.io.text import TextProblem, decode_text

__all__ = ["GridLayout", "EmgRecording", "read_emg", "list_grids", "write_emg_hdf5", "select_channels",
           "KNOWN_GRIDS", "FORMATS"]

FORMATS = ("otb-mat", "hdf5", "csv", "otb+")
_EXT = {".mat": "otb-mat", ".h5": "hdf5", ".hdf5": "hdf5", ".hdf": "hdf5", ".csv": "csv", ".txt": "csv"}
_TIME_NAMES = ("time", "time_s", "t", "time (s)", "time[s]")


# --------------------------------------------------------------------------------------------
# Grid layouts


def _layout_1305() -> np.ndarray:
    """OT Bioelettronica 13 x 5 grids (GR04MM1305, GR08MM1305): columns wired as a serpentine,
    one corner without an electrode. Entries are 0-based channel numbers, -1 = no electrode."""
    lay = np.full((13, 5), -1, dtype=np.int64)
    r = np.arange(13)
    lay[1:, 0] = np.arange(0, 12)   # channels 1..12 below the empty corner
    lay[:, 1] = 24 - r              # 25..13
    lay[:, 2] = 25 + r              # 26..38
    lay[:, 3] = 50 - r              # 51..39
    lay[:, 4] = 51 + r              # 52..64
    return lay


def _layout_0808() -> np.ndarray:
    """OT Bioelettronica 8 x 8 grid (GR10MM0808), 0-based channel numbers."""
    r = np.arange(8)[:, None]
    c = np.arange(8)[None, :]
    return (56 - 8 * c + r).astype(np.int64)


#: grid code -> (layout factory, inter-electrode distance in mm)
KNOWN_GRIDS = {
    "GR08MM1305": (_layout_1305, 8.0),
    "GR04MM1305": (_layout_1305, 4.0),
    "GR10MM0808": (_layout_0808, 10.0),
}


@dataclass(eq=False)
class GridLayout:
    """Geometry of an electrode grid.

    Attributes
    ----------
    layout : ndarray of int, shape (rows, columns)
        Channel index (column of the recording's EMG) at each electrode position, -1 where
        there is no electrode.
    ied_mm : float or None
        Inter-electrode distance.
    code : str or None
        Manufacturer code, e.g. ``"GR08MM1305"``.
    """

    layout: np.ndarray
    ied_mm: float | None = None
    code: str | None = None

    @property
    def rows(self) -> int:
        return int(self.layout.shape[0])

    @property
    def columns(self) -> int:
        return int(self.layout.shape[1])

    @classmethod
    def from_code(cls, code: str) -> "GridLayout | None":
        """The layout of a known grid code (None when unknown)."""
        key = code.upper().strip()
        if key not in KNOWN_GRIDS:
            return None
        factory, ied = KNOWN_GRIDS[key]
        return cls(factory(), ied, key)

    @classmethod
    def row_major(cls, rows: int, columns: int, n_channels: int, ied_mm: float | None = None,
                  code: str | None = None) -> "GridLayout":
        """Channels filling the grid row by row (positions past ``n_channels`` are empty)."""
        lay = np.arange(rows * columns, dtype=np.int64).reshape(rows, columns)
        lay[lay >= n_channels] = -1
        return cls(lay, ied_mm, code)

    def positions_mm(self, n_channels: int) -> np.ndarray:
        """(row, column) position of every channel in mm (in electrode units when the IED is
        unknown); NaN for channels not on the grid."""
        pos = np.full((n_channels, 2), np.nan)
        step = self.ied_mm or 1.0
        for r in range(self.rows):
            for c in range(self.columns):
                ch = int(self.layout[r, c])
                if 0 <= ch < n_channels:
                    pos[ch] = (r * step, c * step)
        return pos

    def to_attrs(self) -> dict:
        out = {"grid_layout": self.layout.astype(np.int64)}
        if self.ied_mm is not None:
            out["ied_mm"] = float(self.ied_mm)
        if self.code:
            out["grid_code"] = self.code
        return out


# --------------------------------------------------------------------------------------------
# Recording


@dataclass(eq=False)
class EmgRecording:
    """One grid's EMG as read from a file.

    Attributes
    ----------
    emg : ndarray, shape (n_samples, n_channels)
        Samples x channels (float32 or float64), as stored (µV for OTBiolab+ files).
    fs : float
        Sampling rate in Hz.
    channel_names : list of str
    path : Path or None
    format : str
        ``"otb-mat"``, ``"hdf5"`` or ``"csv"``.
    muscle : str or None
    grid : GridLayout or None
    aux : dict of str to ndarray
        Auxiliary signals (force, target paths), same length as ``emg``.
    reference : list of ndarray or None
        A reference decomposition stored in the file (discharge sample indices per unit).
    reference_sources : ndarray or None, shape (n_samples, n_units)
    start_sample : int
        Index in the file of the first sample (non-zero after :meth:`crop`).
    """

    emg: np.ndarray
    fs: float
    channel_names: list
    path: Path | None = None
    format: str = ""
    muscle: str | None = None
    grid: GridLayout | None = None
    aux: dict = field(default_factory=dict)
    reference: list | None = None
    reference_sources: np.ndarray | None = None
    start_sample: int = 0

    @property
    def n_samples(self) -> int:
        return int(self.emg.shape[0])

    @property
    def n_channels(self) -> int:
        return int(self.emg.shape[1])

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.fs

    @property
    def force(self):
        """The first auxiliary signal that looks like a force/torque (None when absent)."""
        for k, v in self.aux.items():
            if re.search(r"force|torque|acquired data|mvc", k, re.I):
                return v
        return None

    def crop(self, start_s: float | None = None, end_s: float | None = None) -> "EmgRecording":
        """The part between ``start_s`` and ``end_s`` (seconds from the first sample)."""
        a = 0 if start_s is None else int(round(start_s * self.fs))
        b = self.n_samples if end_s is None else int(round(end_s * self.fs))
        if not 0 <= a < b <= self.n_samples:
            raise DataFileError([Issue(self.path, None, "timeRange",
                                       f"time range {start_s}-{end_s} s is outside the recording "
                                       f"(0-{self.duration_s:.3f} s)")])
        ref = None
        if self.reference is not None:
            ref = [r[(r >= a) & (r < b)] - a for r in self.reference]
        return replace(self, emg=self.emg[a:b], aux={k: v[a:b] for k, v in self.aux.items()},
                       reference=ref,
                       reference_sources=None if self.reference_sources is None else self.reference_sources[a:b],
                       start_sample=self.start_sample + a)


def _err(path, element, message):
    return DataFileError([Issue(path, None, element, message)])


def _check_fs(path, value, where: str, given=None) -> float:
    """A sampling rate from a file, validated (and compared with the one given)."""
    if np.iscomplexobj(value):
        raise _err(path, where, f"sampling rate {complex(np.asarray(value).ravel()[0])} is not a real number; store fs "
                   "in Hz as a real number")
    try:
        arr = np.asarray(value, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise _err(path, where, f"sampling rate {plain(value)} is not a number; store fs in Hz") from None
    if arr.size != 1:
        raise _err(path, where, f"sampling rate must be one number, got {arr.size} values")
    fs = float(arr[0])
    if not np.isfinite(fs) or fs <= 0:
        raise _err(path, where, f"sampling rate {fs:g} is not a positive number; store fs in Hz (e.g. 2048)")
    if given is not None and abs(float(given) - fs) > 1e-6 * fs:
        raise _err(path, where, f"the file says fs = {fs:g} Hz but {float(given):g} Hz was given; "
                   "drop --fs/fs= to use the file's value, or fix the file")
    return fs


def _given_fs(path, fs):
    if fs is None:
        return None
    try:
        v = float(fs)
    except (TypeError, ValueError):
        raise _err(path, "'fs'", f"sampling rate {plain(fs)} is not a number") from None
    if not np.isfinite(v) or v <= 0:
        raise _err(path, "'fs'", f"sampling rate {v:g} must be a positive number of Hz")
    return v


def detect_format(path, fmt=None) -> str:
    """The format of ``path``: ``fmt`` when given, else from the extension."""
    path = Path(path)
    if fmt:
        f = fmt.lower()
        aliases = {"mat": "otb-mat", "otb": "otb-mat", "h5": "hdf5", "hdf": "hdf5"}
        f = aliases.get(f, f)
        if f not in FORMATS:
            raise _err(path, "format", f"unknown EMG format '{fmt}' (known: {', '.join(FORMATS)})")
        return f
    ext = path.suffix.lower()
    if path.name.lower().endswith(".otb+"):
        return "otb+"  # tar of raw samples + XML description (nmsctl.io.otb_plus)
    if ext == ".otb":
        raise _err(path, None, "old OTBiolab .otb files are not read; open the recording in OTBiolab+ and "
                   "save it as .otb+, or export it as MATLAB (.mat)")
    if ext not in _EXT:
        raise _err(path, None, f"cannot tell the EMG format from the extension '{ext}'; use .mat "
                   "(OTBiolab+), .h5/.hdf5 or .csv, or give the format explicitly")
    return _EXT[ext]


def read_emg(path, *, fmt: str | None = None, fs: float | None = None, grid: str | None = None,
             channels=None) -> EmgRecording:
    """Read one grid's HD-EMG.

    Parameters
    ----------
    path : str or Path
    fmt : str, optional
        ``"otb-mat"``, ``"hdf5"`` or ``"csv"``; default from the extension.
    fs : float, optional
        Sampling rate in Hz. Required for CSV files without a time column; for the other
        formats it must agree with the file's value when given.
    grid : str, optional
        Which grid of a multi-grid OTBiolab+ file: its number (1-based), muscle or grid code.
    channels : sequence of int, optional
        0-based columns to use as EMG (CSV and HDF5; for OTB files: indices into the grid's
        channels).

    Returns
    -------
    EmgRecording

    Raises
    ------
    DataFileError
        Missing or truncated file, unknown layout, bad sampling rate, unparsable values.
    """
    path = Path(path)
    if not path.is_file():
        raise _err(path, None, "file not found; check the path (relative paths in a setup "
                   "resolve against the setup's folder)")
    kind = detect_format(path, fmt)
    given = _given_fs(path, fs)
    if kind == "otb-mat":
        rec = _read_otb_mat(path, given, grid)
    elif kind == "otb+":
        from nmsctl.io.otb_plus import read_otb_plus

        rec = read_otb_plus(path, given, grid)
    elif kind == "hdf5":
        rec = _read_hdf5(path, given)
    else:
        rec = _read_csv(path, given)
    if channels is not None:
        rec = select_channels(rec, channels)
    if rec.n_samples < 2 or rec.n_channels < 1:
        raise _err(path, None, f"no EMG samples found (shape {rec.emg.shape})")
    return rec


def select_channels(rec: EmgRecording, channels) -> EmgRecording:
    """The recording restricted to the 0-based EMG columns ``channels`` (layout remapped)."""
    idx = [int(c) for c in channels]
    bad = [c for c in idx if not 0 <= c < rec.n_channels]
    if bad:
        raise _err(rec.path, "channels", f"channel index {bad[0]} is out of range (the file has "
                   f"{rec.n_channels} EMG channels, 0..{rec.n_channels - 1})")
    grid = rec.grid
    if grid is not None:
        remap = {old: new for new, old in enumerate(idx)}
        lay = np.vectorize(lambda c: remap.get(int(c), -1))(grid.layout)
        grid = GridLayout(lay.astype(np.int64), grid.ied_mm, grid.code)
    return replace(rec, emg=rec.emg[:, idx], channel_names=[rec.channel_names[i] for i in idx], grid=grid)


# --------------------------------------------------------------------------------------------
# OTBiolab+ .mat

_OTB_EMG = re.compile(r"^(?P<muscle>.*?)\s+-\s+(?P<adapter>.*?)\s+-\s+(?P<code>[A-Z]{2}\d{2}[A-Z]{2}\d{4})\s*\((?P<n>\d+)\)\s*(?:\[(?P<unit>[^\]]*)\])?\s*$")
_OTB_FIRINGS = re.compile(r"Decomposition of", re.I)
_OTB_SOURCE = re.compile(r"Source for decomposition", re.I)


def _mat_strings(desc) -> list[str]:
    out = []
    for item in np.asarray(desc, dtype=object).ravel():
        while isinstance(item, np.ndarray) and item.dtype == object and item.size == 1:
            item = item.ravel()[0]
        if isinstance(item, np.ndarray):
            item = "".join(str(c) for c in item.ravel()) if item.dtype.kind in "US" else str(item.ravel()[0] if item.size else "")
        out.append(str(item).strip())
    return out


def _load_mat(path):
    from scipy import io as sio

    try:
        return sio.loadmat(str(path), squeeze_me=False)
    except NotImplementedError:
        return _load_mat73(path)
    except (ValueError, TypeError, OSError, EOFError) as exc:
        raise _err(path, None, f"not a readable MATLAB file ({exc}); the file may be truncated "
                   "or not a .mat export; export it again from OTBiolab+") from None


def _load_mat73(path):
    """Minimal MATLAB v7.3 reader for Data / Description / SamplingFrequency."""
    out = {}
    try:
        with h5py.File(path, "r") as f:
            for key in f:
                obj = f[key]
                if not isinstance(obj, h5py.Dataset):
                    continue
                if key == "Description" and obj.dtype == h5py.ref_dtype:
                    names = []
                    for ref in obj[()].ravel():
                        chars = f[ref][()].ravel()
                        names.append("".join(chr(int(c)) for c in chars))
                    out[key] = np.array(names, dtype=object)
                elif obj.dtype != h5py.ref_dtype:
                    out[key] = obj[()].T  # MATLAB stores column-major
    except OSError as exc:
        raise _err(path, None, f"not a readable MATLAB file ({exc}); it may be truncated") from None
    return out


def _otb_groups(desc):
    groups: dict = {}
    for i, d in enumerate(desc):
        if _OTB_FIRINGS.search(d) or _OTB_SOURCE.search(d):
            continue
        m = _OTB_EMG.match(d)
        if m:
            key = (m.group("muscle"), m.group("adapter"), m.group("code"))
            groups.setdefault(key, []).append((int(m.group("n")), i))
    return groups


def list_grids(path) -> list[str]:
    """Descriptions of the grids in an OTBiolab+ .mat file (``"<n>: <muscle> (<code>, k channels)"``)."""
    path = Path(path)
    mat = _load_mat(path)
    if "Description" not in mat:
        return []
    groups = _otb_groups(_mat_strings(mat["Description"]))
    return [f"{k + 1}: {m} ({code}, {len(v)} channels)" for k, ((m, _, code), v) in enumerate(groups.items())]


def _read_otb_mat(path, given_fs, grid_sel) -> EmgRecording:
    mat = _load_mat(path)
    missing = [k for k in ("Data", "Description", "SamplingFrequency") if k not in mat]
    if missing:
        present = sorted(k for k in mat if not k.startswith("__"))
        raise _err(path, missing[0], f"not an OTBiolab+ export: variable '{missing[0]}' is missing "
                   f"(the file has: {', '.join(present) or 'nothing'}); export the recording from "
                   "OTBiolab+ as .mat, or store it as HDF5 /emg with attribute fs")
    data = mat["Data"]
    while isinstance(data, np.ndarray) and data.dtype == object and data.size == 1:
        data = data.ravel()[0]
    data = np.asarray(data)
    if data.ndim != 2 or not np.issubdtype(data.dtype, np.number):
        raise _err(path, "Data", f"'Data' must be a numeric samples x columns matrix, got shape {data.shape} ({data.dtype})")
    desc = _mat_strings(mat["Description"])
    if len(desc) != data.shape[1]:
        if len(desc) == data.shape[0] and data.shape[0] < data.shape[1]:
            data = data.T
        else:
            raise _err(path, "Description", f"{len(desc)} descriptions for {data.shape[1]} data columns; "
                       "the export is inconsistent or truncated")
    fs = _check_fs(path, mat["SamplingFrequency"], "SamplingFrequency", given_fs)
    groups = _otb_groups(desc)
    if not groups:
        raise _err(path, "Description", "no EMG channel found: expected descriptions like "
                   "'Vastus Lateralis - AUX 3 (Channel 1->1) - GR08MM1305 (1)[uV]'")
    keys = list(groups)
    if grid_sel is None:
        if len(keys) > 1:
            listing = "; ".join(f"{k + 1}: {m} ({c})" for k, (m, _, c) in enumerate(keys))
            raise _err(path, "grid", f"the file has {len(keys)} grids ({listing}); choose one with grid=")
        key = keys[0]
    else:
        sel = str(grid_sel).strip()
        cand = [k for i, k in enumerate(keys) if sel == str(i + 1) or sel.lower() in (k[0].lower(), k[2].lower())]
        if len(cand) != 1:
            listing = "; ".join(f"{k + 1}: {m} ({c})" for k, (m, _, c) in enumerate(keys))
            raise _err(path, "grid", f"grid '{sel}' {'is ambiguous' if cand else 'not found'} (grids: {listing})")
        key = cand[0]
    members = sorted(groups[key])  # by electrode number
    cols = [i for _, i in members]
    emg = np.ascontiguousarray(data[:, cols])
    names = [desc[i] for i in cols]
    muscle, _, code = key
    layout = GridLayout.from_code(code)
    if layout is not None:
        numbers = [n - 1 for n, _ in members]  # electrode number -> our column
        remap = {num: k for k, num in enumerate(numbers)}
        lay = np.vectorize(lambda c: remap.get(int(c), -1))(layout.layout).astype(np.int64)
        layout = GridLayout(lay, layout.ied_mm, code)
    else:
        m = re.match(r"[A-Z]{2}(\d{2})MM(\d{2})(\d{2})", code)
        if m:
            rows, cols_ = int(m.group(2)), int(m.group(3))
            layout = GridLayout.row_major(rows, cols_, len(cols), float(m.group(1)), code)
    firings = [i for i, d in enumerate(desc) if _OTB_FIRINGS.search(d) and not _OTB_SOURCE.search(d)]
    sources = [i for i, d in enumerate(desc) if _OTB_SOURCE.search(d)]
    reference = [np.flatnonzero(data[:, i] > 0.5).astype(np.int64) for i in firings] if firings else None
    ref_src = np.ascontiguousarray(data[:, sources]) if sources else None
    used = set(cols) | set(firings) | set(sources)
    emg_all = {i for v in groups.values() for _, i in v}
    aux = {}
    for i, d in enumerate(desc):
        if i not in used and i not in emg_all:
            aux[d or f"column {i}"] = np.asarray(data[:, i], dtype=np.float64)
    return EmgRecording(emg=emg, fs=fs, channel_names=names, path=path, format="otb-mat",
                        muscle=muscle or None, grid=layout, aux=aux, reference=reference,
                        reference_sources=ref_src)


# --------------------------------------------------------------------------------------------
# HDF5


def _attr_str(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray) and v.shape == ():
        return _attr_str(v[()])
    return str(v)


def _read_hdf5(path, given_fs) -> EmgRecording:
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        msg = str(exc)
        hint = "the file is truncated (an interrupted copy or write?)" if "truncat" in msg.lower() else "not a readable HDF5 file"
        raise _err(path, None, f"{hint} ({msg.split('(')[0].strip()}); write or copy it again") from None
    with f:
        try:
            emg_obj = f["emg"] if "emg" in f else None
        except KeyError as exc:  # a soft or external link to nothing
            link = f.get("emg", getlink=True)
            target = getattr(link, "path", "?")
            if isinstance(link, h5py.ExternalLink):
                target = f"{link.filename}:{link.path}"
            raise _err(path, "'/emg'", f"/emg is a link that cannot be opened (to {target}: "
                       f"{str(exc).strip(chr(39) + chr(34))}); store the data itself in the file") from None
        if emg_obj is None or not isinstance(emg_obj, h5py.Dataset):
            names = sorted(f.keys())
            from nmsctl.check import suggestion

            guess = suggestion("emg", names)
            raise _err(path, "'/emg'", f"no dataset /emg (samples x channels){guess} (the file has: "
                       f"{', '.join(names) or 'nothing'})")
        ds = emg_obj
        if ds.ndim != 2:
            raise _err(path, "'/emg'", f"/emg must be 2-D (samples x channels), got shape {ds.shape}")
        if not np.issubdtype(ds.dtype, np.number):
            raise _err(path, "'/emg'", f"/emg must be numeric, got {ds.dtype}")
        if np.issubdtype(ds.dtype, np.complexfloating):
            raise _err(path, "'/emg'", f"/emg is complex ({ds.dtype}); EMG is real: store the real signal")
        if ds.shape[0] < ds.shape[1]:
            raise _err(path, "'/emg'", f"/emg has shape {ds.shape}: fewer samples than channels; "
                       "it must be samples x channels (transpose it)")
        try:
            emg = ds[()]
        except OSError as exc:
            raise _err(path, "'/emg'", f"cannot read the data ({exc}); the file is probably truncated") from None
        fs_raw = ds.attrs.get("fs", f.attrs.get("fs"))
        if fs_raw is None and "fs" in f and isinstance(f["fs"], h5py.Dataset):
            fs_raw = f["fs"][()]
        if fs_raw is None:
            if given_fs is None:
                raise _err(path, "'/emg'", "no sampling rate: add attribute fs (Hz) to /emg, or give fs")
            fs = given_fs
        else:
            fs = _check_fs(path, fs_raw, "'/emg' attribute fs", given_fs)
        a = ds.attrs
        n_ch = emg.shape[1]
        names = [_attr_str(n) for n in a["channel_names"]] if "channel_names" in a else [f"ch{i + 1}" for i in range(n_ch)]
        if len(names) != n_ch:
            raise _err(path, "'/emg' attribute channel_names", f"{len(names)} names for {n_ch} channels")
        grid = None
        code = _attr_str(a["grid_code"]).strip() if "grid_code" in a else None
        if "grid_layout" in a:
            try:
                raw = np.asarray(a["grid_layout"], dtype=np.float64)
            except (TypeError, ValueError):
                raw = None
            if raw is None or not np.all(np.isfinite(raw)) or not np.all(raw == np.round(raw)):
                raise _err(path, "'/emg' attribute grid_layout", "grid_layout must hold whole channel indices "
                           f"0..{n_ch - 1} (or -1), got {np.asarray(a['grid_layout']).dtype} values; store it as "
                           "an integer rows x columns array")
            if raw.size == 0:
                raise _err(path, "'/emg' attribute grid_layout", f"grid_layout is empty (shape {raw.shape}); store "
                           "a rows x columns array of channel indices, or remove the attribute")
            lay = raw.astype(np.int64)
            if lay.ndim != 2 or lay.max() >= n_ch or lay.min() < -1:
                raise _err(path, "'/emg' attribute grid_layout", f"grid_layout must be a rows x columns array of "
                           f"channel indices 0..{n_ch - 1} (or -1), got shape {lay.shape}, values {lay.min()}..{lay.max()}")
            placed = lay[lay >= 0]
            if placed.size != np.unique(placed).size or placed.size != n_ch:
                dup = placed.size != np.unique(placed).size
                raise _err(path, "'/emg' attribute grid_layout",
                           ("grid_layout lists a channel twice" if dup else
                            f"grid_layout places {placed.size} electrodes but /emg has {n_ch} channels")
                           + "; every channel must appear exactly once (-1 marks positions without an electrode)")
            ied = None
            if "ied_mm" in a:
                try:
                    ieds = np.asarray(a["ied_mm"], dtype=np.float64).ravel()
                except (TypeError, ValueError):
                    raise _err(path, "'/emg' attribute ied_mm", f"ied_mm {_attr_str(a['ied_mm'])!r} is not a "
                               "number; store the inter-electrode distance in mm as a number") from None
                if ieds.size != 1:
                    raise _err(path, "'/emg' attribute ied_mm", f"ied_mm must be one number, got {ieds.size} values")
                ied = float(ieds[0])
                if not (np.isfinite(ied) and ied > 0):
                    raise _err(path, "'/emg' attribute ied_mm", f"ied_mm = {ied:g} must be a positive distance in mm")
            grid = GridLayout(lay, ied, code)
        elif code is not None:
            grid = GridLayout.from_code(code)
            if grid is None:
                raise _err(path, "'/emg' attribute grid_code",
                           f"unknown grid_code '{code}' (known: {', '.join(KNOWN_GRIDS)}); add a grid_layout "
                           "attribute (rows x columns of channel indices) or fix the code")
            n_el = int((grid.layout >= 0).sum())
            if n_el != n_ch:
                raise _err(path, "'/emg' attribute grid_code",
                           f"grid {code} has {n_el} electrodes but /emg has {n_ch} channels; store the matching "
                           "channels, or give a grid_layout attribute for the channels recorded")
        muscle = _attr_str(a["muscle"]) if "muscle" in a else None
        aux = {}
        if "aux" in f and isinstance(f["aux"], h5py.Group):
            for k, v in f["aux"].items():
                if isinstance(v, h5py.Dataset) and v.ndim == 1 and v.shape[0] == emg.shape[0] \
                        and np.issubdtype(v.dtype, np.number) and not np.issubdtype(v.dtype, np.complexfloating):
                    aux[k] = v[()].astype(np.float64)
    return EmgRecording(emg=emg, fs=fs, channel_names=names, path=path, format="hdf5", muscle=muscle,
                        grid=grid, aux=aux)


def write_emg_hdf5(path, emg, fs: float, *, channel_names=None, grid: GridLayout | None = None,
                   muscle: str | None = None, unit: str = "uV", aux=None, provenance=None,
                   extra=None) -> Path:
    """Write EMG in the HDF5 layout :func:`read_emg` reads, atomically.

    Parameters
    ----------
    path : str or Path
    emg : array_like, shape (n_samples, n_channels)
        Stored as float32.
    fs : float
    channel_names : sequence of str, optional
    grid : GridLayout, optional
    muscle, unit : str, optional
    aux : dict of str to 1-D array, optional
        Written to ``/aux``.
    provenance : dict, optional
        Root attributes ``provenance:<key>``.
    extra : callable, optional
        ``extra(h5file)`` adds more groups (e.g. ground truth) before the file is closed.

    Returns
    -------
    Path
    """
    path = Path(path)
    emg = np.asarray(emg, dtype=np.float32)
    with h5_file(path) as f:
        ds = f.create_dataset("emg", data=emg, chunks=(min(len(emg), 8192), emg.shape[1]),
                              compression="gzip", compression_opts=4, shuffle=True)
        ds.attrs["fs"] = float(fs)
        ds.attrs["unit"] = unit
        ds.attrs["layout"] = "samples x channels"
        if channel_names is not None:
            ds.attrs["channel_names"] = np.array([str(n) for n in channel_names], dtype=h5py.string_dtype())
        if muscle:
            ds.attrs["muscle"] = muscle
        if grid is not None:
            for k, v in grid.to_attrs().items():
                ds.attrs[k] = v
        if aux:
            g = f.create_group("aux")
            for k, v in aux.items():
                g.create_dataset(k, data=np.asarray(v, dtype=np.float64))
        for k, v in (provenance or {}).items():
            f.attrs[f"provenance:{k}"] = str(v)
        if extra is not None:
            extra(f)
    return path


# --------------------------------------------------------------------------------------------
# CSV


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return False


def _read_csv(path, given_fs) -> EmgRecording:
    try:
        text = decode_text(path.read_bytes())
    except TextProblem as p:
        raise DataFileError([Issue(path, p.line, None, f"{p.reason}: CSV EMG must be plain text (one column per "
                                   "channel); save it as UTF-8")]) from None
    lines = text.splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None:
        raise _err(path, None, "the file is empty")
    sample = lines[first]
    delim = max([",", ";", "\t"], key=sample.count)
    if sample.count(delim) == 0:
        delim = None  # whitespace
    tokens = sample.split(delim) if delim else sample.split()
    tokens = [t.strip().strip('"') for t in tokens]
    numeric = [t for t in tokens if t and _is_number(t)]
    has_header = len(numeric) < len([t for t in tokens if t])
    if has_header and numeric and not all(re.fullmatch(r"[+-]?\d+", t) for t in numeric):
        # A labels row may hold channel numbers (1, 2, ...) but not measured values: a first row
        # of decimals with one bad token is data with a typo, not a header.
        j, tok = next((j, t) for j, t in enumerate(tokens) if t and not _is_number(t))
        raise DataFileError([Issue(path, first + 1, f"column {j + 1}",
                                   f"the first row mixes numbers ({numeric[0]!r}, ...) with '{tok}', so it is "
                                   "neither a header nor data; fix the value, or make every label of the header "
                                   "row a name (e.g. time, ch1, ch2)")])
    header = tokens if has_header else [f"ch{i + 1}" for i in range(len(tokens))]
    n_cols = len(header)
    if has_header:
        label_issues, seen, time_col = [], {}, None
        for j, label in enumerate(header):
            if not label:
                if j == n_cols - 1 and j > 0:
                    continue  # a trailing separator: the rows then end in one too (checked below)
                label_issues.append(Issue(path, first + 1, f"column {j + 1}", "empty column label; name the "
                                          "column or remove the extra separator"))
            elif label.lower() in _TIME_NAMES:
                if time_col is not None:
                    label_issues.append(Issue(path, first + 1, f"column {j + 1} '{label}'", "a second time column "
                                              f"(the first is column {time_col + 1}); keep one time column"))
                time_col = j if time_col is None else time_col
            elif label in seen:
                label_issues.append(Issue(path, first + 1, f"column {j + 1} '{label}'", "duplicate column label "
                                          f"(same as column {seen[label] + 1}); rename one of them"))
            else:
                seen[label] = j
        if label_issues:
            raise DataFileError(label_issues)
    start = first + 1 if has_header else first
    body = [(i, ln) for i, ln in enumerate(lines[start:], start=start + 1) if ln.strip()]
    if not body:
        raise _err(path, None, "no data rows after the header")
    # Field counts first (cheap), so that a short row is reported by its line number.
    for r, (lineno, ln) in enumerate(body):
        n = (ln.count(delim) + 1) if delim else len(ln.split())
        if n != n_cols:
            last = r == len(body) - 1
            raise DataFileError([Issue(path, lineno, f"row {lineno}",
                                       f"{n} values, expected {n_cols}" +
                                       ("; the file looks truncated (an interrupted export?): export it again "
                                        "or delete the incomplete last row" if last else "; every row needs one value per column"))])
    import pandas as pd

    frame = pd.read_csv(io.StringIO("\n".join(ln for _, ln in body)), sep=delim if delim else r"\s+",
                        header=None, engine="c" if delim else "python", keep_default_na=False,
                        dtype=str)
    rows = np.empty((len(body), n_cols), dtype=np.float64)
    for c in range(n_cols):
        col = frame.iloc[:, c].str.strip().str.strip('"')
        vals = pd.to_numeric(col, errors="coerce").to_numpy(dtype=np.float64)
        bad = np.isnan(vals) & ~col.str.lower().isin(["nan", "-nan", "+nan"]).to_numpy()
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            tok = col.iloc[r]
            what = "empty" if tok == "" else f"'{tok}' is not a number"
            raise DataFileError([Issue(path, body[r][0], f"column '{header[c]}'", f"{what}; use a plain number "
                                       "(NaN is accepted and makes the decomposition leave the channel out)")])
        rows[:, c] = vals
    lower = [h.lower() for h in header]
    tcol = next((i for i, h in enumerate(lower) if h in _TIME_NAMES), None)
    if len(body) == 1:  # with a time column or without
        raise DataFileError([Issue(path, body[0][0], f"column '{header[tcol]}'" if tcol is not None else None,
                                   "only one row of samples; a recording needs many (at least 1 s of EMG)")])
    fs = given_fs
    if tcol is not None:
        t = rows[:, tcol]
        dt = np.diff(t)
        if not np.all(np.isfinite(dt)) or np.any(dt <= 0):
            bad = int(np.flatnonzero(~(dt > 0))[0]) + 1
            raise DataFileError([Issue(path, body[bad][0], f"column '{header[tcol]}'",
                                       "time must increase from row to row")])
        fs_t = 1.0 / float(np.median(dt))
        if np.max(np.abs(dt - np.median(dt))) > 0.01 * np.median(dt):
            raise DataFileError([Issue(path, None, f"column '{header[tcol]}'",
                                       "time steps are not uniform (>1 % jitter); resample to a constant rate")])
        if given_fs is not None and abs(fs_t - given_fs) > 0.005 * given_fs:
            raise _err(path, f"column '{header[tcol]}'", f"the time column gives fs = {fs_t:.6g} Hz but "
                       f"{given_fs:g} Hz was given; drop --fs or fix the time column")
        fs = given_fs if given_fs is not None else fs_t
        keep = [i for i in range(n_cols) if i != tcol]
    else:
        keep = list(range(n_cols))
        if fs is None:
            raise _err(path, None, "no time column and no sampling rate: give fs (e.g. --fs 2048) "
                       "or add a 'time' column in seconds")
    emg = np.ascontiguousarray(rows[:, keep])
    return EmgRecording(emg=emg, fs=float(fs), channel_names=[header[i] for i in keep], path=path, format="csv")
