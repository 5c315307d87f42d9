"""EMG readers (OTBiolab+ .mat, HDF5, CSV), the HDF5 writer, and the bad-input corpus."""
from __future__ import annotations

import h5py
import numpy as np
import pytest
import scipy.io as sio
from cases import openhdemg_testfile
from conftest import REPO

from nmsctl.errors import DataFileError
from nmsctl.io.emg import (
    GridLayout,
    list_grids,
    read_emg,
    select_channels,
    write_emg_hdf5,
)

BAD = REPO / "tests" / "data" / "bad_emg"


def _otb_mat(path, n_emg=64, n=300, cell=True, extra_grid=False, fs=2048):
    rng = np.random.default_rng(0)
    cols, desc = [], []
    for i in range(n_emg):
        cols.append(rng.normal(0, 10, n))
        desc.append(f"Tibialis Anterior - AUX 1 (Channel 1->1) - GR08MM1305 ({i + 1})[uV]")
    if extra_grid:
        for i in range(64):
            cols.append(rng.normal(0, 10, n))
            desc.append(f"Soleus - MULTIPLE IN 2 - GR10MM0808 ({i + 1})[uV]")
    firing = np.zeros(n)
    firing[[50, 120, 200]] = 1
    cols.append(firing)
    desc.append("Decomposition of Tibialis Anterior - AUX 1 (Channel 1->1) - GR08MM1305 (1)[a.u]")
    cols.append(rng.normal(0, 1, n))
    desc.append("Source for decomposition of Tibialis Anterior - AUX 1 (Channel 1->1) - GR08MM1305 (1)[a.u]")
    cols.append(np.linspace(0, 20, n))
    desc.append("acquired data[ %(MVC)]")
    data = np.column_stack(cols).astype(np.float32)
    d = np.empty((len(desc), 1), dtype=object)
    for i, s in enumerate(desc):
        d[i, 0] = np.array([s])
    if cell:
        wrapped = np.empty((1, 1), dtype=object)
        wrapped[0, 0] = data
        data = wrapped
    sio.savemat(path, {"Data": data, "Description": d, "SamplingFrequency": np.array([[fs]], dtype=np.uint16)})
    return path


def test_otb_mat_layout_reference_and_force(tmp_path):
    p = _otb_mat(tmp_path / "rec.mat")
    rec = read_emg(p)
    assert rec.format == "otb-mat" and rec.fs == 2048.0
    assert rec.emg.shape == (300, 64) and rec.muscle == "Tibialis Anterior"
    assert rec.grid.code == "GR08MM1305" and rec.grid.ied_mm == 8.0 and rec.grid.layout.shape == (13, 5)
    # 64 electrodes, one empty corner, every channel exactly once
    lay = rec.grid.layout
    assert (lay == -1).sum() == 1 and sorted(lay[lay >= 0]) == list(range(64))
    assert [list(r) for r in rec.reference] == [[50, 120, 200]]
    assert rec.reference_sources.shape == (300, 1)
    assert rec.force is not None and rec.force[-1] == pytest.approx(20.0)


def test_otb_mat_plain_matrix_and_multi_grid_selection(tmp_path):
    p = _otb_mat(tmp_path / "two.mat", cell=False, extra_grid=True)
    assert len(list_grids(p)) == 2
    with pytest.raises(DataFileError, match="2 grids.*choose one with grid="):
        read_emg(p)
    sol = read_emg(p, grid="soleus")
    assert sol.emg.shape == (300, 64) and sol.grid.code == "GR10MM0808" and sol.grid.layout.shape == (8, 8)
    assert read_emg(p, grid="1").muscle == "Tibialis Anterior"
    with pytest.raises(DataFileError, match="grid 'gastro' not found"):
        read_emg(p, grid="gastro")


def test_otb_fs_given_must_agree(tmp_path):
    p = _otb_mat(tmp_path / "rec.mat")
    assert read_emg(p, fs=2048).fs == 2048
    with pytest.raises(DataFileError, match="file says fs = 2048 Hz but 2000 Hz was given"):
        read_emg(p, fs=2000)


def test_openhdemg_testfile_layout():
    rec = read_emg(openhdemg_testfile())
    assert rec.emg.shape == (66560, 64) and rec.emg.dtype == np.float32 and rec.fs == 2048.0
    assert rec.grid.code == "GR08MM1305" and rec.grid.ied_mm == 8.0
    assert [len(r) for r in rec.reference] == [137, 154, 197, 293, 292]
    assert rec.reference_sources.shape == (66560, 5)
    plateau = rec.force[20000:40000]
    assert 20 < np.median(plateau) < 30  # trapezoid, ~25 %MVC


def test_hdf5_roundtrip_with_layout_and_aux(tmp_path, rng):
    emg = rng.normal(size=(1000, 8)).astype(np.float32)
    grid = GridLayout.row_major(2, 4, 8, ied_mm=10.0, code="CUSTOM")
    p = write_emg_hdf5(tmp_path / "x.h5", emg, 2048.0, channel_names=[f"e{i}" for i in range(8)], grid=grid,
                       muscle="vl", aux={"force": np.arange(1000.0)}, provenance={"who": "test"})
    rec = read_emg(p)
    np.testing.assert_array_equal(rec.emg, emg)
    assert rec.fs == 2048.0 and rec.muscle == "vl" and rec.channel_names[3] == "e3"
    np.testing.assert_array_equal(rec.grid.layout, grid.layout)
    assert rec.grid.ied_mm == 10.0 and rec.grid.code == "CUSTOM"
    np.testing.assert_array_equal(rec.aux["force"], np.arange(1000.0))
    with h5py.File(p) as f:
        assert f.attrs["provenance:who"] == "test"
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_hdf5_fs_argument(tmp_path, rng):
    p = tmp_path / "nofs.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("emg", data=rng.normal(size=(100, 4)))
    assert read_emg(p, fs=1000).fs == 1000
    with pytest.raises(DataFileError, match="no sampling rate"):
        read_emg(p)


def test_csv_with_time_column_and_header(tmp_path, rng):
    x = rng.normal(size=(500, 3))
    t = np.arange(500) / 2048.0
    p = tmp_path / "x.csv"
    np.savetxt(p, np.column_stack([t, x]), delimiter=",", header="time,a,b,c", comments="", fmt="%.10g")
    rec = read_emg(p)
    assert rec.fs == pytest.approx(2048.0, rel=1e-6) and rec.channel_names == ["a", "b", "c"]
    np.testing.assert_allclose(rec.emg, x, rtol=1e-9)
    with pytest.raises(DataFileError, match="time column gives fs"):
        read_emg(p, fs=1000)


def test_csv_without_time_needs_fs(tmp_path, rng):
    p = tmp_path / "x.csv"
    np.savetxt(p, rng.normal(size=(50, 4)), delimiter=";")
    with pytest.raises(DataFileError, match="no time column and no sampling rate"):
        read_emg(p)
    rec = read_emg(p, fs=2048)
    assert rec.emg.shape == (50, 4) and rec.channel_names[0] == "ch1"


def test_select_channels_remaps_layout(tmp_path):
    rec = read_emg(_otb_mat(tmp_path / "rec.mat"))
    sub = select_channels(rec, [0, 1, 2, 10])
    assert sub.emg.shape == (300, 4)
    lay = sub.grid.layout
    assert sorted(lay[lay >= 0]) == [0, 1, 2, 3]
    with pytest.raises(DataFileError, match="out of range"):
        select_channels(rec, [64])


def test_crop_moves_reference(tmp_path):
    rec = read_emg(_otb_mat(tmp_path / "rec.mat"))
    c = rec.crop(100 / 2048, 250 / 2048)
    assert c.n_samples == 150 and c.start_sample == 100
    assert list(c.reference[0]) == [20, 100]
    with pytest.raises(DataFileError, match="outside the recording"):
        rec.crop(0, 10)


@pytest.mark.parametrize("name, needles", [
    ("truncated.h5", ["truncated.h5", "truncated"]),
    ("truncated.mat", ["truncated.mat", "truncated"]),
    ("truncated.csv", ["truncated.csv:65", "truncated", "incomplete last row"]),
    ("wrong_fs_negative.h5", ["'/emg' attribute fs", "-2048 is not a positive number"]),
    ("wrong_fs_text.h5", ["'2 kHz' is not a number"]),
    ("wrong_fs_vector.h5", ["one number, got 2 values"]),
    ("missing_fs.h5", ["no sampling rate"]),
    ("transposed.h5", ["fewer samples than channels", "transpose"]),
    ("no_emg_dataset.h5", ["no dataset /emg", "did you mean 'EMG'"]),
    ("text_value.csv", ["text_value.csv:12", "column 'ch3'", "'12.5uV' is not a number"]),
    ("empty_value.csv", ["empty_value.csv:22", "column 'ch4'", "empty"]),
    ("no_data.mat", ["variable 'Data' is missing", "signal"]),
])
def test_bad_files_give_one_clear_error(name, needles):
    with pytest.raises(DataFileError) as info:
        read_emg(BAD / name, fs=2048 if name.endswith(".csv") else None)
    msg = str(info.value)
    assert "\n" not in msg and "Traceback" not in msg
    for n in needles:
        assert n in msg, msg


def test_nan_values_are_read_not_rejected():
    rec = read_emg(BAD / "nan_values.csv", fs=2048)
    assert np.isnan(rec.emg[:, 1]).sum() == 2 and np.isfinite(rec.emg[:, [0, 2, 3]]).all()


def test_unknown_extension_and_missing_file(tmp_path):
    p = tmp_path / "x.dat"
    p.write_text("1,2\n")
    with pytest.raises(DataFileError, match="cannot tell the EMG format"):
        read_emg(p)
    with pytest.raises(DataFileError, match="file not found"):
        read_emg(tmp_path / "nope.h5")
    q = tmp_path / "x.otb+"
    q.write_bytes(b"\x00")
    with pytest.raises(DataFileError, match=r"not a readable \.otb\+ \(tar\) archive"):
        read_emg(q)
