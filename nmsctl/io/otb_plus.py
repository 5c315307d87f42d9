"""OTBiolab+ ``.otb+`` archives read directly (no export to .mat needed).

An ``.otb+`` file is a tar archive holding the raw samples (``<name>.sig``: little-endian signed
integers of ``ad_bits`` bits, samples interleaved over ``DeviceTotalChannels`` channels) and
their description (``<name>.xml``, root ``<Device SampleFrequency=… DeviceTotalChannels=…
ad_bits=…>`` with ``<Adapter ID Gain ChannelStartIndex>`` elements holding ``<Channel Index ID
Gain Muscle Description>``), plus ``patient.xml`` and other files we do not need. A grid is the
channels of one adapter whose ``ID`` is a grid code (``GR08MM1305``…); the electrode number is
the channel's ``Index`` + 1. Auxiliary adapters (``ID`` starting ``AUX`` or adapter IDs with
``Aux``) become auxiliary signals (force). Values are converted as OT Bioelettronica's reference
reader does: ``raw * 3.3 / 2**ad_bits / (adapter gain * channel gain)`` volts (µV for EMG).
Not yet verified on a real OTBiolab+ recording (none is available here): the tests use
synthetic archives written to this description.
"""
from __future__ import annotations

import re
import tarfile
from pathlib import Path

import numpy as np

from nmsctl.errors import DataFileError, Issue
from nmsctl.io.recording import EmgRecording, GridLayout, _check_fs

__all__ = ["read_otb_plus", "POWER_SUPPLY_V"]

POWER_SUPPLY_V = 3.3
_GRID_CODE = re.compile(r"^[A-Z]{2}\d{2}MM\d{4}$")


def _err(path, element, message):
    return DataFileError([Issue(path, None, element, message)])


def _parse(path, name, data):
    from lxml import etree

    parser = etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False)
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise _err(path, name, f"the archive's {name} is not valid XML ({exc}); the file is damaged") from None


def _samples(raw: bytes, bits: int, n_ch: int, path, sig_name):
    width = bits // 8
    if bits not in (16, 24, 32):
        raise _err(path, "ad_bits", f"ad_bits={bits} is not supported (16, 24 or 32)")
    n, extra = divmod(len(raw), width * n_ch)
    if extra:
        raise _err(path, sig_name, f"{len(raw)} bytes is not a whole number of {n_ch}-channel samples of "
                   f"{bits} bits; the archive is truncated")
    if bits == 16:
        x = np.frombuffer(raw, dtype="<i2").astype(np.float64)
    elif bits == 32:
        x = np.frombuffer(raw, dtype="<i4").astype(np.float64)
    else:  # 24-bit: three bytes, little endian, sign-extended
        b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        x = np.where(v >= 1 << 23, v - (1 << 24), v).astype(np.float64)
    return x.reshape(n, n_ch)


def read_otb_plus(path, given_fs=None, grid_sel=None):
    """One grid of an ``.otb+`` archive as an :class:`~nmsctl.io.emg.EmgRecording`.

    Parameters
    ----------
    path : Path
    given_fs : float, optional
        Must agree with the archive's ``SampleFrequency``.
    grid_sel : str, optional
        Grid number (1-based), muscle or grid code when the archive holds several grids.
    """
    path = Path(path)
    try:
        with tarfile.open(path, "r") as tar:
            names = tar.getnames()
            sigs = [n for n in names if n.lower().endswith(".sig")]
            if len(sigs) != 1:
                raise _err(path, None, f"expected one .sig data file in the archive, found {len(sigs)} "
                           f"({', '.join(sigs) or 'none'}); is this an OTBiolab+ .otb+ recording?")
            xml_name = sigs[0][:-4] + ".xml"
            if xml_name not in names:
                raise _err(path, None, f"the archive has {sigs[0]} but not its description {xml_name}")
            root = _parse(path, xml_name, tar.extractfile(xml_name).read())
            raw = tar.extractfile(sigs[0]).read()
    except tarfile.TarError as exc:
        raise _err(path, None, f"not a readable .otb+ (tar) archive ({exc}); the file is damaged or not OTBiolab+") from None
    if root.tag != "Device":
        raise _err(path, xml_name, f"root element <{root.tag}>, expected <Device>")
    try:
        n_ch = int(root.get("DeviceTotalChannels"))
        bits = int(root.get("ad_bits"))
    except (TypeError, ValueError):
        raise _err(path, xml_name, "<Device> needs integer DeviceTotalChannels and ad_bits attributes") from None
    fs = _check_fs(path, root.get("SampleFrequency"), "SampleFrequency", given_fs)
    data = _samples(raw, bits, n_ch, path, sigs[0])
    grids, aux = [], {}
    for a_i, ad in enumerate(root.iter("Adapter")):
        try:
            a_gain = float(ad.get("Gain", "1"))
            start = int(ad.get("ChannelStartIndex", "0"))
        except ValueError:
            raise _err(path, xml_name, f"adapter {ad.get('ID')!r} line {ad.sourceline}: non-numeric Gain or "
                       "ChannelStartIndex") from None
        chans = list(ad.iter("Channel"))
        rows = []
        for ch in chans:
            idx = start + int(ch.get("Index"))
            if not 0 <= idx < n_ch:
                raise _err(path, xml_name, f"channel {ch.get('ID')} (line {ch.sourceline}) is column {idx}, "
                           f"outside the {n_ch} channels")
            gain = a_gain * float(ch.get("Gain", "1"))
            rows.append((ch, idx, POWER_SUPPLY_V / 2 ** bits / gain))
        ids = {ch.get("ID", "") for ch, _, _ in rows}
        codes = [c for c in ids if _GRID_CODE.match(c)]
        if len(codes) == 1 and len(ids) == 1:
            muscle = rows[0][0].get("Muscle") or None
            grids.append((muscle, ad.get("ID", f"adapter {a_i + 1}"), codes[0], rows))
        elif any(c.upper().startswith("AUX") for c in ids) or "aux" in (ad.get("ID") or "").lower():
            for ch, idx, scale in rows:
                name = ch.get("Description") or f"{ch.get('ID')} {int(ch.get('Index')) + 1}"
                aux[name] = data[:, idx] * scale
    if not grids:
        raise _err(path, xml_name, "no electrode grid found (no adapter whose channels have a grid-code ID "
                   "such as GR08MM1305)")
    if grid_sel is None:
        if len(grids) > 1:
            listing = "; ".join(f"{k + 1}: {g[0]} ({g[2]})" for k, g in enumerate(grids))
            raise _err(path, "grid", f"the archive has {len(grids)} grids ({listing}); choose one with grid=")
        g = grids[0]
    else:
        sel = str(grid_sel).strip().lower()
        cand = [g for k, g in enumerate(grids) if sel in (str(k + 1), (g[0] or "").lower(), g[2].lower())]
        if len(cand) != 1:
            listing = "; ".join(f"{k + 1}: {g[0]} ({g[2]})" for k, g in enumerate(grids))
            raise _err(path, "grid", f"grid '{grid_sel}' {'is ambiguous' if cand else 'not found'} (grids: {listing})")
        g = cand[0]
    muscle, adapter, code, rows = g
    rows = sorted(rows, key=lambda r: int(r[0].get("Index")))
    emg = np.column_stack([data[:, idx] * scale * 1e6 for _, idx, scale in rows]).astype(np.float64)
    names = [f"{muscle or code} - {adapter} - {code} ({int(ch.get('Index')) + 1})[uV]" for ch, _, _ in rows]
    layout = GridLayout.from_code(code)
    if layout is not None:
        numbers = [int(ch.get("Index")) for ch, _, _ in rows]
        remap = {num: k for k, num in enumerate(numbers)}
        lay = np.vectorize(lambda c: remap.get(int(c), -1))(layout.layout).astype(np.int64)
        layout = GridLayout(lay, layout.ied_mm, code)
    return EmgRecording(emg=emg, fs=fs, channel_names=names, path=path, format="otb+", muscle=muscle, grid=layout,
                        aux=aux)
