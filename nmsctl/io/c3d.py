"""Analog channels (EMG) and events of C3D files, read with ezc3d.

A C3D file (Vicon Nexus, Qualisys, Motion Analysis...) stores the analog channels of every
device (EMG amplifiers, force plates) in its ``ANALOG`` group at one analog rate. ezc3d (pyomeca's
reader) decodes the samples and already applies the scale factors: every value it returns is
``(stored - |OFFSET|) * SCALE * GEN_SCALE``, for integer and float files alike (its
``Channel.cpp``). This module does not apply them again; it only corrects the two cases where
ezc3d's rule differs from the C3D standard's ``(stored - OFFSET) * SCALE * GEN_SCALE``:

* a negative ``OFFSET`` of a signed file (ezc3d uses its absolute value);
* an integer file with ``ANALOG:FORMAT = UNSIGNED``: samples and offsets are unsigned 16-bit
  numbers (ezc3d reads them as signed).

ezc3d computes in single precision; for integer files the stored integers are recovered from its
values (exactly: its error is far below one step) and scaled again in double precision.

Then every channel whose ``ANALOG:UNITS`` is a voltage (``V``, ``mV``, ``µV``/``uV``) is converted
to **volts**, the one unit nmsctl keeps raw EMG in; other units (``N``, ``Nmm``) are kept as
stored and reported by the pipeline if such a channel is used as EMG.

Time of analog sample ``i``: ``(first_frame - 1) / POINT:RATE + i / ANALOG:RATE`` s, where
``first_frame`` is the 1-based number of the first video frame (``TRIAL:ACTUAL_START_FIELD``
when present, which holds frame numbers beyond the header's 16 bits, else the header's). This is
the time base of Vicon's and OpenSim's exports of the same trial (frame 1 at 0 s), so an IK
``.mot`` made from the trial lines up with the EMG.

Checked, each an exit-2 problem naming the file and the C3D parameter: not a C3D file, a
parameter section cut or damaged (its linked records are walked here before ezc3d reads them:
ezc3d crashes or loops on such a section), ``ANALOG:SCALE`` / ``ANALOG:OFFSET`` shorter than
``ANALOG:USED`` (ezc3d crashes), ``POINT:USED`` against the header, no ``ANALOG`` group or no
channel, more than 255 channels (``LABELS2``: ezc3d applies
``ANALOG:SCALE`` to the first 255 only), labels missing, empty or used twice, ``ANALOG:RATE``
that disagrees with the header (samples per frame x frame rate), scale factors missing or not
finite, ``TRIAL:ACTUAL_START_FIELD`` against the header, and a truncated data section. NaN
samples are kept here (an unused force-plate channel may hold them) and are an error for the
channels a trial uses (:mod:`nmsctl.pipeline`).

Events (``EVENT`` group: ``LABELS``, ``CONTEXTS``, ``TIMES`` as minutes and seconds) are read by
:func:`read_c3d_events`; :func:`c3d_event_times` picks one kind (e.g. ``"Foot Strike"`` of the
``"Right"`` side), the cycle starts of ``<cycleStarts event="Foot Strike" context="Right"/>``.
"""
from __future__ import annotations

import json
import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from nmsctl.check import suggestion
from nmsctl.errors import DataFileError, Issue
from nmsctl.io.sto import Table

__all__ = ["C3DAnalogs", "C3DEvent", "read_c3d_analogs", "read_c3d_table", "read_c3d_events", "c3d_event_times",
           "VOLTS_PER_UNIT", "MAX_ANALOG_CHANNELS"]

#: ANALOG:UNITS of a voltage (lower case, stripped) -> volts per unit
VOLTS_PER_UNIT = {"v": 1.0, "volt": 1.0, "volts": 1.0, "mv": 1e-3, "uv": 1e-6, "\u00b5v": 1e-6, "\u03bcv": 1e-6}
#: ezc3d applies ANALOG:SCALE (255 values at most) to the first 255 channels only
MAX_ANALOG_CHANNELS = 255
_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
#: the parameter section has at most 255 blocks of 512 bytes (its block count is one byte)
_MAX_PARAMETER_BYTES = 255 * 512


def _err(path, parameter, message):
    return DataFileError([Issue(path, None, parameter, message)])


@dataclass(eq=False)
class C3DAnalogs:
    """The analog channels of a C3D file, as nmsctl uses them.

    Attributes
    ----------
    table : Table
        Time (s) and one column per channel, labelled with its ``ANALOG:LABELS`` entry; voltages
        in V.
    stored_units : list of str
        ``ANALOG:UNITS`` per channel, as stored (``""`` when absent).
    volts_per_unit : list of float or None
        The factor applied to each channel to make volts (None: not a voltage, kept as stored).
    scale, offset : ndarray
        ``ANALOG:SCALE`` and ``ANALOG:OFFSET`` per channel; ``gen_scale`` is ``ANALOG:GEN_SCALE``.
    integer : bool
        Integer (16-bit) file, else float.
    unsigned : bool
        ``ANALOG:FORMAT`` is ``UNSIGNED`` (integer files).
    first_frame : int
        1-based number of the first video frame.
    point_rate, analog_rate : float
        Video frame rate and analog rate (Hz).
    descriptions : list of str
        ``ANALOG:DESCRIPTIONS`` (device and channel, e.g. ``"Delsys Trigno EMG 2.0::Sensor 1"``).
    corrected : list of str
        What was corrected from ezc3d's values (negative offsets, unsigned samples).
    """

    table: Table
    stored_units: list
    volts_per_unit: list
    scale: np.ndarray
    offset: np.ndarray
    gen_scale: float
    integer: bool
    unsigned: bool
    first_frame: int
    point_rate: float
    analog_rate: float
    processor: str
    descriptions: list = field(default_factory=list)
    corrected: list = field(default_factory=list)

    def info(self) -> dict:
        """What was read and applied, for provenance (JSON-serialisable)."""
        return {
            "format": "C3D " + ("integer" if self.integer else "float") + (" unsigned" if self.unsigned else "")
                      + f", {self.processor}",
            "analog_rate_hz": self.analog_rate, "point_rate_hz": self.point_rate, "first_frame": self.first_frame,
            "first_sample_time_s": float(self.table.time[0]), "n_samples": int(self.table.time.size),
            "gen_scale": self.gen_scale, "value": "(stored - OFFSET) * SCALE * GEN_SCALE * volts_per_unit",
            "corrected_from_ezc3d": list(self.corrected),
            "channels": {lab: {"stored_unit": u, "volts_per_unit": f, "scale": float(s), "offset": int(o),
                               "description": d}
                         for lab, u, f, s, o, d in zip(self.table.labels, self.stored_units, self.volts_per_unit,
                                                       self.scale, self.offset, self.descriptions, strict=True)},
        }


@dataclass(frozen=True)
class C3DEvent:
    """One event of a C3D file's ``EVENT`` group."""

    context: str
    label: str
    time_s: float


def _header(path: Path) -> dict:
    """The fields of the 512-byte header that the size check needs (read here, not by ezc3d)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
            size = fh.seek(0, 2)
            if len(head) < 512:
                raise _err(path, "header", f"the file has {len(head)} bytes, fewer than a C3D header's 512; it is "
                           "truncated or not a C3D file")
            if head[1] != 0x50:
                raise _err(path, "header", f"not a C3D file (byte 2 is {head[1]}, a C3D file has 80 there); export "
                           "the trial as C3D from the acquisition software")
            param_block = head[0]
            fh.seek(max(param_block - 1, 0) * 512)
            section = fh.read(_MAX_PARAMETER_BYTES)
    except OSError as exc:
        raise _err(path, None, f"cannot be read ({exc.strerror or exc})") from None
    if param_block < 1 or len(section) < 4 or section[3] not in _PROCESSORS:
        raise _err(path, "header", f"the parameter section (block {param_block}) is missing or has no processor "
                   "type (84-86); the file is truncated or damaged")
    proc = _PROCESSORS[section[3]]
    e = ">" if proc == "MIPS" else "<"
    records = _check_parameter_records(path, section, e, (param_block - 1) * 512)
    n_points, per_frame, first, last = struct.unpack(e + "4H", head[2:10])
    _check_counts(path, records, e, n_points)
    data_start, samples = struct.unpack(e + "2H", head[16:20])
    # the sign of the scale factor (a float: IEEE, or VAX F whose sign is bit 15 of its first word)
    sign_byte = {"Intel": 15, "DEC": 13, "MIPS": 12}[proc]
    integer = not head[sign_byte] & 0x80
    return {"size": size, "processor": proc, "n_points": n_points, "analog_per_frame": per_frame, "first": first,
            "last": last, "data_start": data_start, "samples_per_frame": samples, "integer": integer}


def _check_parameter_records(path: Path, section: bytes, endian: str, at: int) -> dict:
    """Walk the parameter section's linked records as ezc3d will, refusing what would crash it.

    ezc3d follows each record's offset to the next one and reads what it finds there; on a cut or
    corrupted section it reads past the end of the file or in circles (a segmentation fault, or
    no return), so every record is checked here first: inside the file, of a known type, and
    ending exactly where its offset says the next one starts (ezc3d's own rule). ``at`` is the
    section's position in the file, for the message.

    Returns ``{"GROUP:NAME": (type, dims, value bytes)}`` of the parameters.
    """
    def damaged(pos, what):
        return _err(path, "parameter section", f"{what} (parameter record at byte {at + pos}); the file is "
                    "truncated or damaged: copy or export it again")

    names, records = {}, []
    pos = 4
    for _ in range(_MAX_PARAMETER_BYTES // 4):  # a record has at least 4 bytes: no endless walk
        if pos + 1 > len(section):
            raise damaged(pos, "the file ends inside the parameter section")
        n_name = abs(struct.unpack_from("b", section, pos)[0])
        if n_name == 0:
            break
        if pos + 2 + n_name + 2 > len(section):
            raise damaged(pos, "the file ends inside a parameter record")
        group_id = struct.unpack_from("b", section, pos + 1)[0]
        if group_id == 0:
            raise damaged(pos, "a record with group number 0")
        name = section[pos + 2:pos + 2 + n_name].decode("latin-1")  # ezc3d matches names exactly
        q = pos + 2 + n_name  # the offset to the next record counts from here
        link = struct.unpack_from(endian + "h", section, q)[0]
        end = q + 2
        if group_id > 0:  # a parameter: type, dimensions, values
            if end + 2 > len(section):
                raise damaged(pos, "the file ends inside a parameter record")
            kind, n_dims = struct.unpack_from("bB", section, end)
            if kind not in (-1, 1, 2, 4):
                raise damaged(pos, f"a parameter of unknown type {kind} (C3D has -1, 1, 2 and 4)")
            if n_dims > 7 or end + 2 + n_dims > len(section):
                raise damaged(pos, f"a parameter with {n_dims} dimensions")
            dims = tuple(section[end + 2:end + 2 + n_dims])
            start = end + 2 + n_dims
            end = start + abs(kind) * math.prod(dims)
            records.append((group_id, name, kind, dims, section[start:end]))
        else:
            names[-group_id] = name
        if end + 1 > len(section):
            raise damaged(pos, "the file ends inside a parameter record")
        if section[end] > 127:  # ezc3d reads the length as a signed byte (255: a crash)
            raise damaged(pos, f"a description of {section[end]} characters (at most 127)")
        end += 1 + section[end]  # the description
        if end > len(section):
            raise damaged(pos, "the file ends inside a parameter record")
        if link == 0:
            break
        if q + link != end:
            raise damaged(pos, f"the record's link to the next one points to byte {at + q + link}, but the record "
                          f"ends at byte {at + end}")
        pos = end
    else:
        raise damaged(pos, "more parameter records than the section can hold")
    return {f"{names.get(g, g)}:{n}": (kind, dims, raw) for g, n, kind, dims, raw in records}


def _check_counts(path: Path, records: dict, endian: str, header_points: int) -> None:
    """Check the counts that ezc3d relies on without checking them.

    ezc3d crashes on an ``ANALOG:SCALE`` or ``ANALOG:OFFSET`` shorter than ``ANALOG:USED``, and
    lays the frames out by ``POINT:USED`` (a count against the header is not a truncated file).
    """
    def used(key):
        kind, _, raw = records.get(key, (None, (), b""))
        return struct.unpack(endian + "h", raw[:2])[0] if kind == 2 and len(raw) >= 2 else None

    n_points = used("POINT:USED")
    if n_points is not None and n_points != header_points:
        raise _err(path, "POINT:USED", f"{n_points} points, but the header says {header_points}; the file is damaged")
    n = used("ANALOG:USED") or 0
    if n < 0:
        raise _err(path, "ANALOG:USED", f"is {n}, not a number of channels; the file is damaged")
    for key in ("ANALOG:SCALE", "ANALOG:OFFSET"):
        count = math.prod(records[key][1]) if key in records else 0
        if 0 < n and count < min(n, MAX_ANALOG_CHANNELS):
            raise _err(path, key, f"has {count} values for {n} analog channels (ANALOG:USED = {n}); the file is "
                       "damaged or was edited by hand: give one value per channel")


def _value(params, group, name, default=None):
    g = params.get(group)
    if not isinstance(g, dict) or name not in g:
        return default
    v = g[name]
    return v.get("value", default) if isinstance(v, dict) else default


def _text(s) -> str:
    """A C3D string as text: ezc3d hands bytes that are not UTF-8 over as surrogate escapes; C3D
    files of Windows software write ``µ`` as the single byte 0xB5 (Latin-1).
    """
    raw = str(s).encode("utf-8", "surrogateescape")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _strings(v) -> list[str]:
    if v is None:
        return []
    if isinstance(v, str):
        return [_text(v)]
    return [_text(s) for s in v]


def _numbers(path, v, parameter, n=None) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise _err(path, parameter, f"is not numeric ({v!r}); the file is damaged") from None
    if n is not None and a.size != n:
        raise _err(path, parameter, f"has {a.size} values for {n} analog channels (ANALOG:USED = {n}); the file is "
                   "damaged or was edited by hand: give one value per channel")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise _err(path, parameter, f"value {bad[0] + 1} is {float(a[bad[0]])}, not a finite number; the file is "
                   "damaged")
    return a


def _load(path: Path):
    try:
        import ezc3d
    except ImportError:  # a dependency of nmsctl: only a broken installation lands here
        raise _err(path, None, "reading C3D files needs the ezc3d package (a dependency of nmsctl); reinstall nmsctl "
                   "with `pip install nmsctl`, or `pip install ezc3d`") from None
    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=False)
    except Exception as exc:  # noqa: BLE001 -- ezc3d raises bare RuntimeError/OSError for every damage
        raise _err(path, None, f"not a readable C3D file (ezc3d: {str(exc).strip() or type(exc).__name__}); the file "
                   "is damaged or truncated: export it again") from None


def _first_frame(path, params, header_first: int) -> int:
    """1-based first frame: TRIAL:ACTUAL_START_FIELD (two 16-bit words, low first) when present."""
    field_ = _value(params, "TRIAL", "ACTUAL_START_FIELD")
    if field_ is None or len(np.ravel(field_)) == 0:
        return header_first
    words = np.ravel(np.asarray(field_, dtype=np.int64))
    if words.size != 2:
        raise _err(path, "TRIAL:ACTUAL_START_FIELD", f"has {words.size} values; it holds the first frame as two 16-bit "
                   "words (low, high)")
    actual = int(words[0] & 0xFFFF) + 65536 * int(words[1] & 0xFFFF)
    if actual < 1:
        raise _err(path, "TRIAL:ACTUAL_START_FIELD", f"first frame {actual} is not a frame number (they start at 1)")
    if header_first != min(actual, 65535):
        raise _err(path, "TRIAL:ACTUAL_START_FIELD", f"says the first frame is {actual}, the header says "
                   f"{header_first}; they must agree (export the trial again)")
    return actual


def read_c3d_analogs(path) -> C3DAnalogs:
    """Read every analog channel of a C3D file (see the module docstring for what is applied).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    C3DAnalogs

    Raises
    ------
    DataFileError
        Naming the file and the C3D parameter (``ANALOG:LABELS``, ``ANALOG:RATE``...) at fault.
    """
    path = Path(path)
    head = _header(path)
    c = _load(path)
    params = c["parameters"]
    used = _value(params, "ANALOG", "USED")  # ezc3d adds an empty ANALOG group to a file without one
    n = int(np.ravel(used)[0]) if used is not None and len(np.ravel(used)) else 0
    if n < 1:
        raise _err(path, "ANALOG:USED", "the file holds no analog channel (no ANALOG group, or ANALOG:USED = 0), so no "
                   "EMG; export the trial with its EMG device, or give the EMG as a .sto table")
    if n > MAX_ANALOG_CHANNELS or _value(params, "ANALOG", "LABELS2") is not None:
        raise _err(path, "ANALOG:LABELS2", f"{n} analog channels, more than {MAX_ANALOG_CHANNELS} (labels continued in "
                   "ANALOG:LABELS2): not read, because ezc3d applies ANALOG:SCALE to the first 255 channels only; "
                   "export the trial with the EMG device alone (or fewer devices)")
    if head["analog_per_frame"] != n * head["samples_per_frame"]:
        raise _err(path, "ANALOG:USED", f"{n} channels x {head['samples_per_frame']} samples per frame disagree with "
                   f"the header's {head['analog_per_frame']} analog values per frame; the file is damaged")
    labels = [s.strip() for s in _strings(_value(params, "ANALOG", "LABELS"))]
    if len(labels) != n:
        raise _err(path, "ANALOG:LABELS", f"{len(labels)} labels for {n} channels (ANALOG:USED); the file is damaged "
                   "or was edited by hand: give one label per channel")
    empty = [i + 1 for i, s in enumerate(labels) if not s]
    if empty:
        raise _err(path, "ANALOG:LABELS", f"channel {empty[0]} has an empty label ({len(empty)} of {n} channels); "
                   "name every channel in the acquisition software, they map EMG channels to muscles")
    seen, twice = {}, []
    for i, s in enumerate(labels):
        if s in seen:
            twice.append(f"'{s}' (channels {seen[s] + 1} and {i + 1})")
        seen.setdefault(s, i)
    if twice:
        more = " (and more)" if len(twice) > 4 else ""
        raise _err(path, "ANALOG:LABELS", f"label {', '.join(twice[:4])} used twice{more}; "
                   "channels are mapped by label: rename the channels in the acquisition software so that each "
                   "label is unique")
    point_rate = float(c["header"]["points"]["frame_rate"])
    prate = _value(params, "POINT", "RATE")
    if prate is not None and len(np.ravel(prate)):
        p = float(_numbers(path, prate, "POINT:RATE")[0])
        if not abs(p - point_rate) <= 1e-6 * max(abs(p), 1.0):
            raise _err(path, "POINT:RATE", f"{p:g} Hz disagrees with the header's frame rate {point_rate:g} Hz; the "
                       "file is damaged")
    if not (math.isfinite(point_rate) and point_rate > 0):
        raise _err(path, "POINT:RATE", f"frame rate {point_rate!r} is not a positive number; the file is damaged")
    rate_v = _value(params, "ANALOG", "RATE")
    if rate_v is None or not len(np.ravel(rate_v)):
        raise _err(path, "ANALOG:RATE", "is missing; the analog rate is needed for the EMG's time")
    analog_rate = float(_numbers(path, rate_v, "ANALOG:RATE")[0])
    expected = head["samples_per_frame"] * point_rate
    if not (analog_rate > 0 and abs(analog_rate - expected) <= 1e-6 * expected):
        raise _err(path, "ANALOG:RATE", f"{analog_rate:g} Hz disagrees with the header: {head['samples_per_frame']} "
                   f"analog samples per frame at {point_rate:g} frames/s make {expected:g} Hz; the file is damaged")
    scale = _numbers(path, _value(params, "ANALOG", "SCALE"), "ANALOG:SCALE", n)
    offset = _numbers(path, _value(params, "ANALOG", "OFFSET"), "ANALOG:OFFSET", n).astype(np.int64)
    gen = _numbers(path, _value(params, "ANALOG", "GEN_SCALE"), "ANALOG:GEN_SCALE")
    if gen.size != 1 or gen[0] == 0:
        raise _err(path, "ANALOG:GEN_SCALE", f"must be one non-zero number (got {gen.tolist()}); the file is damaged")
    gen_scale = float(gen[0])
    units = [s.strip() for s in _strings(_value(params, "ANALOG", "UNITS"))]
    if len(units) not in (0, n):
        raise _err(path, "ANALOG:UNITS", f"{len(units)} units for {n} channels; give one unit per channel")
    units = units or [""] * n
    fmt = " ".join(_strings(_value(params, "ANALOG", "FORMAT"))).strip().upper()
    unsigned = head["integer"] and fmt == "UNSIGNED"
    descriptions = [s.strip() for s in _strings(_value(params, "ANALOG", "DESCRIPTIONS"))]
    descriptions = descriptions if len(descriptions) == n else [""] * n

    first = _first_frame(path, params, head["first"])
    n_frames = head["last"] - head["first"] + 1
    end_field = _value(params, "TRIAL", "ACTUAL_END_FIELD")
    if end_field is not None and np.ravel(end_field).size == 2:
        w = np.ravel(np.asarray(end_field, dtype=np.int64))
        n_frames = int(w[0] & 0xFFFF) + 65536 * int(w[1] & 0xFFFF) - first + 1
    if n_frames < 1:
        raise _err(path, "header", f"first frame {head['first']} is after the last, {head['last']}; the file is "
                   "damaged")
    width = 2 if head["integer"] else 4
    need = (head["data_start"] - 1) * 512 + n_frames * (4 * head["n_points"] + head["analog_per_frame"]) * width
    analogs = np.asarray(c["data"]["analogs"], dtype=np.float64)
    n_samples = n_frames * head["samples_per_frame"]
    if head["size"] < need or analogs.ndim != 3 or analogs.shape[1] != n or analogs.shape[2] < n_samples:
        got = analogs.shape[2] if analogs.ndim == 3 else 0
        raise _err(path, "POINT:DATA_START", f"truncated: the header says {n_frames} frames ({n_samples} analog "
                   f"samples per channel) from block {head['data_start']}, which needs {need} bytes, but the file has "
                   f"{head['size']} bytes ({got} samples read); copy or export the file again")
    x = analogs[0, :, :n_samples].T.copy()  # (samples, channels)

    corrected = []
    gain = scale * gen_scale
    # ezc3d returns (stored - |offset|) * scale * gen in single precision; the standard's value is
    # (stored - offset) * scale * gen, with samples and offsets unsigned 16-bit numbers in an
    # UNSIGNED integer file. Integer files: the stored integers are recovered exactly (|error| of
    # ezc3d's value < 0.01 of a step) and scaled in double precision; float files: only a negative
    # offset is corrected
    wrong_offset = offset < 0
    cols = np.arange(n) if head["integer"] else np.flatnonzero(wrong_offset)
    for j in cols[gain[cols] != 0]:  # scale 0: zero whatever was stored (a flat channel if used)
        stored = x[:, j] / gain[j] + abs(offset[j])
        off = offset[j]
        if head["integer"]:
            stored = np.round(stored)
            if unsigned:
                stored = np.where(stored < 0, stored + 65536, stored)
                off = off & 0xFFFF
        x[:, j] = (stored - off) * gain[j]
    if unsigned:
        corrected.append("ANALOG:FORMAT UNSIGNED: samples and offsets read as unsigned 16-bit numbers")
    if wrong_offset.any() and not unsigned:
        corrected.append(f"negative ANALOG:OFFSET of {int(wrong_offset.sum())} channel(s) subtracted with its sign")
    factors = [VOLTS_PER_UNIT.get(u.lower()) for u in units]
    for j, f in enumerate(factors):
        if f is not None and f != 1.0:
            x[:, j] *= f
    time = (first - 1) / point_rate + np.arange(x.shape[0]) / analog_rate
    meta = {"format": "c3d"}
    for lab, u, f in zip(labels, units, factors, strict=True):
        meta[f"unit:{lab}"] = "V" if f is not None else u
    out = C3DAnalogs(table=None, stored_units=units, volts_per_unit=factors, scale=scale, offset=offset,
                     gen_scale=gen_scale, integer=head["integer"], unsigned=unsigned, first_frame=first,
                     point_rate=point_rate, analog_rate=analog_rate, processor=head["processor"],
                     descriptions=descriptions, corrected=corrected)
    table = Table(time=time, data=x, labels=labels, metadata=meta, name="C3D analog channels", path=path,
                  format="c3d")
    out.table = table
    meta["c3d"] = json.dumps(out.info(), sort_keys=True)
    return out


def read_c3d_table(path) -> Table:
    """The analog channels of a C3D file as a :class:`~nmsctl.io.sto.Table` (:func:`read_c3d_analogs`)."""
    return read_c3d_analogs(path).table


def read_c3d_events(path) -> list[C3DEvent]:
    """The events of a C3D file's ``EVENT`` group, in time order.

    Raises
    ------
    DataFileError
        When ``EVENT:LABELS``, ``CONTEXTS`` and ``TIMES`` disagree in length, or a time is not finite.
    """
    path = Path(path)
    _header(path)
    params = _load(path)["parameters"]
    used = _value(params, "EVENT", "USED")
    n = int(np.ravel(used)[0]) if used is not None and len(np.ravel(used)) else 0
    if n == 0:
        return []
    labels = [s.strip() for s in _strings(_value(params, "EVENT", "LABELS"))]
    contexts = [s.strip() for s in _strings(_value(params, "EVENT", "CONTEXTS"))]
    times = _value(params, "EVENT", "TIMES")
    try:
        t = np.asarray(times if times is not None else [], dtype=np.float64)
    except (TypeError, ValueError):
        raise _err(path, "EVENT:TIMES", "is not numeric (minutes and seconds of each event); the file is "
                   "damaged") from None
    if t.ndim != 2 or t.shape[0] != 2 or t.shape[1] < n:
        raise _err(path, "EVENT:TIMES", f"has shape {t.shape}, not (2, {n}) (minutes and seconds of each of the "
                   f"EVENT:USED = {n} events); the file is damaged")
    if len(labels) < n or len(contexts) < n:
        which = "EVENT:LABELS" if len(labels) < n else "EVENT:CONTEXTS"
        raise _err(path, which, f"{min(len(labels), len(contexts))} entries for EVENT:USED = {n} events; the file is "
                   "damaged")
    secs = 60.0 * t[0, :n] + t[1, :n]
    bad = np.flatnonzero(~np.isfinite(secs))
    if bad.size:
        raise _err(path, "EVENT:TIMES", f"event {bad[0] + 1} ('{labels[bad[0]]}') has time {secs[bad[0]]!r}; the file "
                   "is damaged")
    events = [C3DEvent(contexts[i], labels[i], float(secs[i])) for i in range(n)]
    return sorted(events, key=lambda e: (e.time_s, e.context, e.label))


def c3d_event_times(path, label: str, context: str | None = None, *, where: tuple = (None, None)) -> list[float]:
    """Times (s, increasing) of the events called ``label`` (and of ``context``, e.g. ``"Right"``).

    ``where`` is the (setup file, line) that asked, for the message when none matches.

    Raises
    ------
    DataFileError
        No such event (the message lists the file's kinds of event and suggests the closest).
    """
    events = read_c3d_events(path)
    hits = [e.time_s for e in events if e.label.lower() == label.lower()
            and (context is None or e.context.lower() == context.lower())]
    if hits:
        return sorted(set(hits))
    kinds = sorted({(e.context, e.label) for e in events})
    have = ", ".join(f"{lab!r} ({ctx})" for ctx, lab in kinds) or "none"
    wanted = f"'{label}'" + (f" of context '{context}'" if context else "")
    hint = suggestion(label, [lab for _, lab in kinds])
    if not hint and context:
        hint = suggestion(context, [ctx for ctx, _ in kinds])
    setup, line = where
    at = f" (asked for in {Path(setup).name} line {line})" if setup is not None else ""
    raise _err(path, "EVENT:LABELS", f"no event {wanted}{at}; the file's events: {have}{hint}")
