"""HD-EMG recordings in memory: grid layouts (:class:`GridLayout`, :data:`KNOWN_GRIDS`) and one
grid's samples with its metadata (:class:`EmgRecording`), shared by every EMG reader
(:mod:`nmsctl.io.emg`, :mod:`nmsctl.io.otb_plus`) and the decomposition.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from nmsctl.check import plain
from nmsctl.errors import DataFileError, Issue

__all__ = ["GridLayout", "EmgRecording", "KNOWN_GRIDS"]


# --------------------------------------------------------------------------------------------
# Grid layouts


def _layout_1305() -> np.ndarray:
    """OT Bioelettronica 13 x 5 grids (GR04MM1305, GR08MM1305): columns wired as a serpentine,
    one corner without an electrode. Entries are 0-based channel numbers, -1 = no electrode.
    """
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
        """Electrode rows of the grid."""
        return int(self.layout.shape[0])

    @property
    def columns(self) -> int:
        """Electrode columns of the grid."""
        return int(self.layout.shape[1])

    @classmethod
    def from_code(cls, code: str) -> GridLayout | None:
        """The layout of a known grid code (None when unknown)."""
        key = code.upper().strip()
        if key not in KNOWN_GRIDS:
            return None
        factory, ied = KNOWN_GRIDS[key]
        return cls(factory(), ied, key)

    @classmethod
    def row_major(cls, rows: int, columns: int, n_channels: int, ied_mm: float | None = None,
                  code: str | None = None) -> GridLayout:
        """Channels filling the grid row by row (positions past ``n_channels`` are empty)."""
        lay = np.arange(rows * columns, dtype=np.int64).reshape(rows, columns)
        lay[lay >= n_channels] = -1
        return cls(lay, ied_mm, code)

    def positions_mm(self, n_channels: int) -> np.ndarray:
        """(row, column) position of every channel in mm (in electrode units when the IED is
        unknown); NaN for channels not on the grid.
        """
        pos = np.full((n_channels, 2), np.nan)
        step = self.ied_mm or 1.0
        for r in range(self.rows):
            for c in range(self.columns):
                ch = int(self.layout[r, c])
                if 0 <= ch < n_channels:
                    pos[ch] = (r * step, c * step)
        return pos

    def to_attrs(self) -> dict:
        """The layout as HDF5 attributes (``grid_layout`` and, when known, ``ied_mm``, ``grid_code``)."""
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
        """Samples per channel."""
        return int(self.emg.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.emg.shape[1])

    @property
    def duration_s(self) -> float:
        """Length of the record in seconds."""
        return self.n_samples / self.fs

    @property
    def force(self):
        """The first auxiliary signal that looks like a force/torque (None when absent)."""
        for k, v in self.aux.items():
            if re.search(r"force|torque|acquired data|mvc", k, re.I):
                return v
        return None

    def crop(self, start_s: float | None = None, end_s: float | None = None) -> EmgRecording:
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
