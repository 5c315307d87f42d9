"""`.otb+` archives (tar: raw .sig + XML description), written synthetically to the format."""
from __future__ import annotations

import io
import tarfile

import numpy as np
import pytest

from nmsctl.errors import DataFileError
from nmsctl.io.emg import GridLayout, read_emg


def _xml(n_total, grids, aux_start=None, fs=2048, bits=16):
    parts = [f'<Device Name="QUATTROCENTO" SampleFrequency="{fs}" DeviceTotalChannels="{n_total}" ad_bits="{bits}">',
             "<Channels>"]
    for k, (start, code, muscle, gain) in enumerate(grids):
        parts.append(f'<Adapter ID="AdapterQuattrocento{k}" Gain="{gain}" ChannelStartIndex="{start}" '
                     'HighPassFilter="10" LowPassFilter="500">')
        parts += [f'<Channel Index="{i}" ID="{code}" Gain="1" Muscle="{muscle}" Description="Array 8mm"/>' for i in range(64)]
        parts.append("</Adapter>")
    if aux_start is not None:
        parts.append(f'<Adapter ID="AdapterAux" Gain="0.5" ChannelStartIndex="{aux_start}">'
                     '<Channel Index="0" ID="AUX  Acquired Data" Gain="1" Description="Force"/></Adapter>')
    parts.append("</Channels></Device>")
    return "\n".join(parts).encode()


def _archive(path, raw, xml, extra_sig=False):
    with tarfile.open(path, "w") as tar:
        for name, data in (("rec.sig", raw), ("rec.xml", xml), ("patient.xml", b"<patient/>")) + (
                (("other.sig", raw),) if extra_sig else ()):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return path


def test_reads_grids_aux_and_scaling(tmp_path, rng):
    n, total = 500, 64 * 2 + 8
    raw = rng.integers(-3000, 3000, (n, total)).astype("<i2")
    p = _archive(tmp_path / "r.otb+", raw.tobytes(), _xml(total, [(0, "GR08MM1305", "Tibialis Anterior", 150),
                                                                   (64, "GR04MM1305", "Soleus", 500)], aux_start=128))
    with pytest.raises(DataFileError, match="2 grids"):
        read_emg(p)
    rec = read_emg(p, grid="soleus")
    assert rec.format == "otb+" and rec.fs == 2048 and rec.emg.shape == (n, 64) and rec.muscle == "Soleus"
    np.testing.assert_allclose(rec.emg[:, 5], raw[:, 64 + 5] * 3.3 / 2 ** 16 / 500 * 1e6)
    assert rec.grid.ied_mm == 4.0 and (rec.grid.layout == GridLayout.from_code("GR04MM1305").layout).all()
    assert rec.force is not None and np.allclose(rec.force, raw[:, 128] * 3.3 / 2 ** 16 / 0.5)
    assert read_emg(p, grid="1").muscle == "Tibialis Anterior"
    with pytest.raises(DataFileError, match="fs"):
        read_emg(p, grid="1", fs=1000)


def test_24_bit_samples(tmp_path):
    vals = np.array([[1, -1] + [0] * 62, [2 ** 23 - 1, -(2 ** 23)] + [0] * 62], dtype=np.int64)
    u = np.where(vals < 0, vals + (1 << 24), vals).astype(np.uint32)
    raw = np.stack([u & 0xFF, (u >> 8) & 0xFF, (u >> 16) & 0xFF], axis=-1).astype(np.uint8).tobytes()
    rec = read_emg(_archive(tmp_path / "b.otb+", raw, _xml(64, [(0, "GR08MM1305", "TA", 1)], bits=24)))
    np.testing.assert_allclose(rec.emg[:, :2] / (3.3 / 2 ** 24 * 1e6), [[1, -1], [2 ** 23 - 1, -(2 ** 23)]])


def test_damaged_archives(tmp_path):
    xml = _xml(64, [(0, "GR08MM1305", "TA", 150)])
    with pytest.raises(DataFileError, match="truncated"):
        read_emg(_archive(tmp_path / "t.otb+", b"\x00" * (64 * 2 * 10 + 3), xml))
    with pytest.raises(DataFileError, match="one .sig"):
        read_emg(_archive(tmp_path / "s.otb+", b"\x00" * 128, xml, extra_sig=True))
    with pytest.raises(DataFileError, match="not valid XML"):
        read_emg(_archive(tmp_path / "x.otb+", b"\x00" * 128, b"<Device"))
    with pytest.raises(DataFileError, match="no electrode grid"):
        read_emg(_archive(tmp_path / "g.otb+", b"\x00" * 128, xml.replace(b"GR08MM1305", b"EMG")))


def test_simulated_recording_round_trip(tmp_path):
    """Simulated HD-EMG stored as 16-bit .otb+ comes back in µV within the quantisation step."""
    from nmsctl.simulate.hdemg import simulate_hdemg

    sim = simulate_hdemg(duration_s=3.0, n_units=10, seed=4, ramp_s=0.5)
    gain = 150.0
    step_uv = 3.3 / 2 ** 16 / gain * 1e6
    raw = np.clip(np.rint(sim.emg / step_uv), -32768, 32767).astype("<i2")
    p = _archive(tmp_path / "sim.otb+", raw.tobytes(), _xml(64, [(0, "GR08MM1305", "TA", gain)]))
    rec = read_emg(p)
    # the simulator numbers channels as the layout does; electrode k is Index k - 1
    assert np.max(np.abs(rec.emg - sim.emg)) <= 0.5 * step_uv + 1e-6
    assert (rec.grid.layout == sim.grid.layout).all()
