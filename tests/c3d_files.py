"""Small C3D files for the tests, written byte by byte (Intel processor type).

ezc3d writes float files only; the readers must also be checked on integer files, with scale
factors and offsets, against values computed here from the stored integers (independently of
ezc3d). The layout follows the C3D standard (c3d.org): a 512-byte header, the parameter section
(groups and parameters as linked records) from block 2, then the frames, each the points
(x, y, z, residual) and ``samples_per_frame`` analog sub-frames of every channel.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

_TYPES = {"char": -1, "byte": 1, "int": 2, "float": 4}


def _param(name: str, group_id: int, kind: str, values, dims=None) -> bytes:
    """One parameter record (without its final next-offset fix-up: the caller links them)."""
    if kind == "char":
        strings = [values] if isinstance(values, str) else list(values)
        width = max([len(s) for s in strings] + [1])
        data = b"".join(s.ljust(width).encode("latin-1") for s in strings)
        dims = [width] if isinstance(values, str) else [width, len(strings)]
    else:
        arr = np.asarray(values)
        fmt = {"byte": "<b", "int": "<h", "float": "<f"}[kind]
        data = b"".join(struct.pack(fmt, v) for v in arr.ravel(order="F"))
        dims = list(arr.shape) if dims is None else dims
        if arr.ndim == 0:
            dims = []
    body = struct.pack("<bB", _TYPES[kind], len(dims)) + bytes(dims) + data + b"\x00"  # no description
    nm = name.encode()
    return struct.pack("<bb", len(nm), group_id) + nm, body


def _group(name: str, group_id: int):
    nm = name.encode()
    return struct.pack("<bb", len(nm), -group_id) + nm, b"\x00"


def write_c3d(path, analogs, labels, *, analog_rate=1000.0, point_rate=100.0, integer=True, scale=None,
              offset=None, gen_scale=1.0, units=None, first_frame=1, events=(), unsigned=False,
              extra=None, omit=(), n_points=0) -> Path:
    """Write a C3D file with ``analogs`` (channels x samples) stored as given (ints for integer files).

    ``events`` are ``(context, label, time_s)``; ``extra`` maps ``"GROUP:NAME"`` to ``(kind, values)``
    to add or replace parameters; ``omit`` lists ``"GROUP"`` or ``"GROUP:NAME"`` to leave out.
    """
    path = Path(path)
    stored = np.asarray(analogs)
    n_ch, n_samples = stored.shape
    spf = int(round(analog_rate / point_rate))
    assert n_samples % spf == 0
    n_frames = n_samples // spf
    scale = np.ones(n_ch) if scale is None else np.asarray(scale, float)
    offset = np.zeros(n_ch, int) if offset is None else np.asarray(offset, int)
    units = ["V"] * n_ch if units is None else units
    last = first_frame + n_frames - 1
    groups = {
        "POINT": {"USED": ("int", n_points), "RATE": ("float", point_rate),
                  "SCALE": ("float", 0.1 if integer else -1.0), "FRAMES": ("int", n_frames), "DATA_START": ("int", 0),
                  "LABELS": ("char", [f"M{i}" for i in range(n_points)] or [""]),
                  "UNITS": ("char", "mm")},
        "ANALOG": {"USED": ("int", n_ch), "LABELS": ("char", list(labels)), "SCALE": ("float", scale),
                   "OFFSET": ("int", offset), "GEN_SCALE": ("float", gen_scale), "UNITS": ("char", list(units)),
                   "RATE": ("float", analog_rate), "DESCRIPTIONS": ("char", [f"Amp::Ch {i + 1}" for i in range(n_ch)])},
        "TRIAL": {"ACTUAL_START_FIELD": ("int", np.array([first_frame & 0xFFFF, first_frame >> 16])),
                  "ACTUAL_END_FIELD": ("int", np.array([last & 0xFFFF, last >> 16]))},
    }
    if unsigned:
        groups["ANALOG"]["FORMAT"] = ("char", "UNSIGNED")
    if events:
        groups["EVENT"] = {"USED": ("int", len(events)), "CONTEXTS": ("char", [e[0] for e in events]),
                           "LABELS": ("char", [e[1] for e in events]),
                           "TIMES": ("float", np.array([[e[2] // 60, e[2] % 60] for e in events]).T)}
    for key, val in (extra or {}).items():
        g, _, p = key.partition(":")
        groups.setdefault(g, {})[p] = val
    for key in omit:
        g, _, p = key.partition(":")
        if p:
            groups.get(g, {}).pop(p, None)
        else:
            groups.pop(g, None)

    def section(data_start):
        records = []
        for gid, (g, ps) in enumerate(groups.items(), start=1):
            records.append(_group(g, gid))
            for p, (kind, values) in ps.items():
                if g == "POINT" and p == "DATA_START":
                    values = data_start
                records.append(_param(p, gid, kind, values))
        out = bytearray(struct.pack("<BBBB", 1, 0x50, 0, 84))
        for k, (head, body) in enumerate(records):
            nxt = 0 if k == len(records) - 1 else 2 + len(body)
            out += head + struct.pack("<h", nxt) + body
        n_blocks = -(-len(out) // 512)
        out[2] = n_blocks
        return bytes(out.ljust(n_blocks * 512, b"\x00")), n_blocks

    params, n_blocks = section(0)
    data_start = 2 + n_blocks
    params, n_blocks = section(data_start)
    header = bytearray(512)
    header[0], header[1] = 2, 0x50
    struct.pack_into("<5H", header, 2, n_points, n_ch * spf, first_frame & 0xFFFF, min(last, 65535), 10)
    struct.pack_into("<f", header, 12, 0.1 if integer else -1.0)
    struct.pack_into("<2H", header, 16, data_start, spf)
    struct.pack_into("<f", header, 20, point_rate)
    frames = bytearray()
    fmt = ("<H" if unsigned else "<h") if integer else "<f"
    for f in range(n_frames):
        for _ in range(n_points):
            frames += struct.pack("<4h" if integer else "<4f", 0, 0, 0, 0)
        for s in range(spf):
            for c in range(n_ch):
                v = stored[c, f * spf + s]
                frames += struct.pack(fmt, int(v) if integer else float(v))
    path.write_bytes(bytes(header) + params + bytes(frames))
    return path
