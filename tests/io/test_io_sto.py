"""Tests of nmsctl.io.sto (OpenSim/CEINMS tables) and nmsctl.io.atomic (atomic writes)."""
from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, shared_path

from nmsctl.errors import DataFileError
from nmsctl.io.atomic import atomic_path, atomic_write
from nmsctl.io.sto import DataFileWarning, Table, read_table, write_sto

BAD = REPO / "tests" / "data" / "bad"


def write_text(path: Path, text: str) -> Path:
    path.write_text(text, newline="")
    return path


# --------------------------------------------------------------------------------------------
# Malformed files: each names the file, the line and the column, on one line, with a fix.

BAD_CASES = [
    ("missing_endheader.sto", ":6:", ["add a line 'endheader' before the column labels"]),
    ("ragged_rows.sto", ":10:", ["row 3", "expected 3 values", "found 2"]),
    ("nan_column.sto", ":9:", ["column 'b'", "NaN", "row 2"]),
    ("inf_value.sto", ":10:", ["column 'a'", "-inf", "row 3"]),
    ("non_increasing_time.sto", ":10:", ["column 'time'", "not greater", "line 9"]),
    ("non_numeric.sto", ":9:", ["column 'a'", "'abc'", "not a number"]),
    ("empty_value.sto", ":10:", ["column 'a'", "empty value"]),
    ("duplicate_label.sto", ":7:", ["column 4 'a'", "duplicate", "column 2"]),
    ("first_label_not_time.sto", ":7:", ["column 1 'frame'", "rename", "'time'"]),
    ("no_rows.sto", ":7:", ["no data rows"]),
    ("no_labels.sto", ":7:", ["labels row"]),
    ("nrows_mismatch.sto", ":3:", ["nRows=5", "3 data rows", "set nRows=3"]),
    ("ncolumns_mismatch.mot", ":4:", ["nColumns=4", "3 columns", "set nColumns=3"]),
    ("bad_indegrees.sto", ":5:", ["inDegrees=maybe", "'yes' or 'no'"]),
    ("ceinms_datarows_mismatch.txt", ":2:", ["datarows 5", "4 data rows", "set datarows 4"]),
    ("ceinms_datacolumns_mismatch.txt", ":1:", ["datacolumns 4", "3 columns"]),
    ("ceinms_no_labels.txt", ":3:", ["labels row"]),
    ("vec3_datatype.sto", ":2:", ["DataType=Vec3", "not supported"]),
    ("unrecognised.txt", ":2:", ["unrecognised table", "endheader", "datacolumns"]),
    ("empty.sto", "", ["file is empty"]),
]


@pytest.mark.parametrize("name, line, fragments", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_file_reports_file_line_and_column(name, line, fragments):
    path = BAD / name
    with pytest.raises(DataFileError) as info:
        read_table(path)
    message = str(info.value)
    assert f"{path}{line}" in message
    for fragment in fragments:
        assert fragment in message
    assert "\n" not in message  # one issue, one line
    assert len(info.value.issues) == 1


def test_bad_table_corpus_is_fully_covered():
    tables = {p.name for p in BAD.iterdir() if p.suffix in (".sto", ".mot", ".txt")}
    assert tables == {case[0] for case in BAD_CASES}


def test_missing_file_is_a_data_file_error(tmp_path):
    with pytest.raises(DataFileError, match="not found"):
        read_table(tmp_path / "nope.sto")


def test_several_nan_columns_are_all_reported(tmp_path):
    path = write_text(tmp_path / "nans.sto",
                      "x\nversion=1\nendheader\ntime\ta\tb\n0\tnan\t1\n1\t2\tnan\n")
    with pytest.raises(DataFileError) as info:
        read_table(path)
    message = str(info.value)
    assert message.startswith("2 problems found:")
    assert f"{path}:5: column 'a'" in message and f"{path}:6: column 'b'" in message


def test_line_numbers_account_for_blank_lines(tmp_path):
    path = write_text(tmp_path / "gaps.sto",
                      "x\nversion=1\nendheader\ntime\ta\n\n0\t1\n\n\n1\tinf\n")
    with pytest.raises(DataFileError, match=r"gaps\.sto:9: column 'a': inf value in row 2"):
        read_table(path)


def test_ragged_row_after_blank_line(tmp_path):
    path = write_text(tmp_path / "r.sto", "x\nendheader\ntime a b\n0 1 2\n\n1 2\n")
    with pytest.raises(DataFileError, match=r"r\.sto:6: row 2: expected 3 values"):
        read_table(path)


def test_extra_value_in_a_row(tmp_path):
    path = write_text(tmp_path / "r.sto", "x\nendheader\ntime\ta\n0\t1\n1\t2\t3\n2\t3\n")
    with pytest.raises(DataFileError, match=r"r\.sto:5: row 2: expected 2 values .* found 3"):
        read_table(path)


def test_na_string_is_reported_as_non_numeric(tmp_path):
    path = write_text(tmp_path / "na.sto", "x\nendheader\ntime\ta\n0\t1\n1\tN/A\n")
    with pytest.raises(DataFileError, match=r"na\.sto:5: column 'a': 'N/A' in row 2"):
        read_table(path)


def test_version3_count_mismatch_is_a_warning(tmp_path):
    # OpenSim's STOFileAdapter ignores nColumns/nRows, so stale counts must not block reading.
    path = write_text(tmp_path / "v3.sto",
                      "c\nnColumns=9\nnRows=2\nDataType=double\nversion=3\nendheader\n"
                      "time\ta\n0\t1\n1\t2\n")
    with pytest.warns(DataFileWarning, match=r"v3\.sto:2: nColumns=9"):
        table = read_table(path)
    assert table.data.shape == (2, 1)


# --------------------------------------------------------------------------------------------
# Formats


def test_legacy_header(tmp_path):
    path = write_text(tmp_path / "ik.mot",
                      "Coordinates\nversion=1\nnRows=2\nnColumns=3\ninDegrees=yes\n\n"
                      "Units are S.I. units (second, meters, Newtons, ...)\n\nendheader\n"
                      "time\tknee\tankle\n 0.0\t 10.0\t-5\n 0.5\t 20.0\t-10\n")
    table = read_table(path)
    assert table.format == "opensim-v1"
    assert table.name == "Coordinates"
    assert table.in_degrees is True
    assert table.metadata["nRows"] == "2" and table.metadata["version"] == "1"
    assert table.comments == ["Units are S.I. units (second, meters, Newtons, ...)"]
    assert table.labels == ["knee", "ankle"]
    assert table.label_line == 10 and table.first_data_line == 11
    np.testing.assert_array_equal(table.time, [0.0, 0.5])
    np.testing.assert_array_equal(table.data, [[10, -5], [20, -10]])
    assert table.sampling_rate == 2.0


def test_version3_header(tmp_path):
    path = write_text(tmp_path / "coords.sto",
                      "Coordinates\ninDegrees=no\nnColumns=3\nnRows=2\nDataType=double\n"
                      "version=3\nOpenSimVersion=4.5-2024-03-01-1daf88a4f\nendheader\n"
                      "time\tpelvis_tilt\tknee_angle_r\n0.45\t0.0016\t0.378\n"
                      "0.451\t0.0022\t0.3788\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # consistent counts: no warning
        table = read_table(path)
    assert table.format == "opensim-v3"
    assert table.name == "Coordinates"
    assert table.in_degrees is False
    assert table.metadata["OpenSimVersion"] == "4.5-2024-03-01-1daf88a4f"
    assert table.labels == ["pelvis_tilt", "knee_angle_r"]
    assert table.column("knee_angle_r")[1] == 0.3788


def test_no_version_with_endheader_padded_labels_trailing_tab(tmp_path):
    # As CEINMS-RT's emgFilt.sto: space-padded labels and a tab at the end of every row.
    path = write_text(tmp_path / "emg.sto",
                      "Normalized EMG Linear Envelopes\nnRows=2\nnColumns=3\n\nendheader\n"
                      "time\t  soleus_r\t med_gas_r\t\n"
                      "0\t  0.070021\t  0.195391\t\n0.01\t  0.069328\t  0.174828\t")
    table = read_table(path)
    assert table.format == "opensim"
    assert table.labels == ["soleus_r", "med_gas_r"]
    assert table.in_degrees is False
    np.testing.assert_array_equal(table.data, [[0.070021, 0.195391], [0.069328, 0.174828]])


def test_ceinms_trial_file(tmp_path):
    path = write_text(tmp_path / "emg.txt",
                      "datacolumns 3\ndatarows 2\ntime\taddmag_r\tbicfemlh_r\n"
                      "2.19\t0.004982\t0.003363\n2.1905\t0.004974\t0.00337\n")
    table = read_table(path)
    assert table.format == "ceinms"
    assert table.name == ""
    assert table.metadata == {"datacolumns": "3", "datarows": "2"}
    assert table.labels == ["addmag_r", "bicfemlh_r"]
    assert table.label_line == 3 and table.first_data_line == 4
    assert table.time[0] == 2.19
    assert table.sampling_rate == pytest.approx(2000.0)


def test_plain_labels_on_first_line_whitespace_and_crlf(tmp_path):
    path = write_text(tmp_path / "plain.txt", "Time   a   b\r\n0   1   2\r\n1   3   4\r\n")
    table = read_table(path)
    assert table.format == "plain"
    assert table.labels == ["a", "b"]
    np.testing.assert_array_equal(table.data, [[1, 2], [3, 4]])


def test_endheader_found_after_free_text_starting_with_time(tmp_path):
    path = write_text(tmp_path / "t.sto",
                      "x\nversion=1\ntime is in seconds\nendheader\ntime\ta\n0\t1\n")
    table = read_table(path)
    assert table.comments == ["time is in seconds"]
    assert table.label_line == 5


# --------------------------------------------------------------------------------------------
# Writing


def test_round_trip_is_exact(tmp_path, rng):
    n, m = 500, 7
    time = np.cumsum(rng.uniform(1e-4, 1e-2, n))
    data = rng.standard_normal((n, m)) * 10.0 ** rng.integers(-300, 300, (n, m))
    data[0, 0], data[1, 1], data[2, 2] = -0.0, 5e-324, np.finfo(float).max
    labels = [f"muscle_{i}" for i in range(m)]
    path = write_sto(tmp_path / "out.sto", time, data, labels, name="Muscle forces",
                     in_degrees=True, provenance={"tool": "nmsctl 0.1", "setup": "a\nb\tc"},
                     comments=["first comment", "second comment"])
    table = read_table(path)
    assert table.time.tobytes() == time.tobytes()
    assert table.data.tobytes() == data.tobytes()  # bit-exact, including -0.0
    assert table.labels == labels
    assert table.name == "Muscle forces"
    assert table.in_degrees is True
    assert table.format == "opensim-v1"
    assert table.metadata["tool"] == "nmsctl 0.1"
    assert table.metadata["setup"] == "a b c"
    assert table.metadata["nColumns"] == str(m + 1) and table.metadata["nRows"] == str(n)
    assert table.comments == ["first comment", "second comment"]


def test_written_header_layout(tmp_path):
    path = write_sto(tmp_path / "o.sto", [0.0, 0.01], [[1.0], [2.5]], ["a"])
    assert path.read_text().splitlines() == [
        "nmsctl", "version=1", "nRows=2", "nColumns=2", "inDegrees=no", "endheader",
        "time\ta", "0.0\t1.0", "0.01\t2.5"]


@pytest.mark.parametrize("kwargs, match", [
    ({"labels": ["a", "a"]}, "duplicate"),
    ({"labels": ["a", "time"]}, "duplicate"),
    ({"labels": ["a", "b\tc"]}, "tabs"),
    ({"labels": ["a"]}, "labels for 2"),
    ({"data": [[1.0, np.nan], [1.0, 2.0]]}, "NaN"),
    ({"time": [1.0, 1.0]}, "increase"),
    ({"provenance": {"nRows": 3}}, "provenance key"),
    ({"name": "a=b"}, "name"),
])
def test_write_rejects_unwritable_input(tmp_path, kwargs, match):
    args = {"time": [0.0, 1.0], "data": [[1.0, 2.0], [3.0, 4.0]], "labels": ["a", "b"]}
    args.update(kwargs)
    path = tmp_path / "x.sto"
    with pytest.raises(ValueError, match=match):
        write_sto(path, args.pop("time"), args.pop("data"), args.pop("labels"), **args)
    assert not path.exists()


def test_write_is_atomic_on_interrupt(tmp_path, monkeypatch):
    import nmsctl.io.sto as sto

    path = write_text(tmp_path / "keep.sto", "old contents\n")
    calls = []

    def interrupted_tuple(values):  # the row formatter's input: fail on the second chunk
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return tuple(values)

    monkeypatch.setattr(sto, "_WRITE_CHUNK_ROWS", 2)
    monkeypatch.setattr(sto, "tuple", interrupted_tuple, raising=False)
    with pytest.raises(KeyboardInterrupt):
        write_sto(path, np.arange(5.0), np.ones((5, 1)), ["a"])
    assert len(calls) == 2
    assert path.read_text() == "old contents\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.sto"]


# --------------------------------------------------------------------------------------------
# Table helpers


@pytest.fixture
def table(tmp_path):
    time = np.arange(0.0, 1.0001, 0.01)
    data = np.column_stack([time * 10, time * 20, np.full_like(time, 90.0)])
    path = write_sto(tmp_path / "t.sto", time, data, ["soleus_r", "gaslat_r", "knee_angle_r"],
                     in_degrees=True)
    return read_table(path)


def test_column_suggests_closest_label(table):
    with pytest.raises(DataFileError) as info:
        table.column("soleus_l")
    message = str(info.value)
    assert f"{table.path}:{table.label_line}: column 'soleus_l': no column 'soleus_l'" in message
    assert "did you mean 'soleus_r'?" in message
    assert "Available columns: soleus_r, gaslat_r, knee_angle_r" in message


def test_column_case_slip_and_time(table):
    with pytest.raises(DataFileError, match="did you mean 'gaslat_r'"):
        table.index("GASLAT_R")
    np.testing.assert_array_equal(table.column("time"), table.time)
    assert table.index("gaslat_r") == 1


def test_columns_reports_every_missing_label(table):
    np.testing.assert_array_equal(table.columns(["knee_angle_r", "soleus_r"]),
                                  table.data[:, [2, 0]])
    with pytest.raises(DataFileError) as info:
        table.columns(["soleus_r", "foo", "bar"])
    assert len(info.value.issues) == 2
    assert "column 'foo'" in str(info.value) and "column 'bar'" in str(info.value)


def test_select_time(table):
    part = table.select_time(0.2, 0.3)
    np.testing.assert_allclose(part.time, np.arange(0.2, 0.30001, 0.01))
    assert part.data.shape == (11, 3)
    assert part.first_data_line == table.first_data_line + 20
    assert part.labels == table.labels and part.path == table.path
    assert table.select_time(None, 0.05).time.size == 6


@pytest.mark.parametrize("start, end, match", [
    (0.5, 2.0, "outside the data"),
    (-1.0, 0.5, "outside the data"),
    (0.6, 0.5, "reversed"),
    (0.501, 0.509, "no sample"),
])
def test_select_time_errors_name_file_and_span(table, start, end, match):
    with pytest.raises(DataFileError) as info:
        table.select_time(start, end)
    message = str(info.value)
    assert str(table.path) in message and match in message
    assert "the data cover 0-1 s (101 rows)" in message


def test_to_radians(table):
    all_rad = table.to_radians()
    assert all_rad.in_degrees is False and all_rad.metadata["inDegrees"] == "no"
    np.testing.assert_allclose(all_rad.data, np.deg2rad(table.data))
    some = table.to_radians(["knee_angle_r"])
    np.testing.assert_allclose(some.column("knee_angle_r"), np.pi / 2)
    np.testing.assert_array_equal(some.column("soleus_r"), table.column("soleus_r"))
    assert table.in_degrees is True and table.data[0, 2] == 90.0  # original untouched
    again = some.to_radians()
    np.testing.assert_array_equal(again.data, some.data)  # already radians: no-op
    with pytest.raises(DataFileError, match="did you mean 'knee_angle_r'"):
        table.to_radians(["knee_angle_l"])


def test_sampling_rate_needs_two_rows():
    one = Table(time=[0.0], data=[[1.0]], labels=["a"])
    with pytest.raises(DataFileError, match="at least two rows"):
        _ = one.sampling_rate


def test_table_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        Table(time=[0.0, 1.0], data=[[1.0, 2.0]], labels=["a", "b"])


# --------------------------------------------------------------------------------------------
# Atomic writing


def test_atomic_write_success(tmp_path):
    target = tmp_path / "a.txt"
    with atomic_write(target) as handle:
        handle.write("hello\n")
        temp = Path(handle.name)
        assert temp.parent == tmp_path and temp.name.startswith(".a.txt.")
        assert not target.exists()
    assert target.read_text() == "hello\n"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    assert (target.stat().st_mode & 0o777) == (0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_write_failure_keeps_old_file(tmp_path, exc):
    target = write_text(tmp_path / "a.bin", "old")
    with pytest.raises(exc):
        with atomic_write(target, "wb") as handle:
            handle.write(b"partial")
            raise exc()
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.bin"]


def test_atomic_write_rejects_read_modes(tmp_path):
    with pytest.raises(ValueError):
        with atomic_write(tmp_path / "a", "a"):
            pass


def test_atomic_path(tmp_path):
    target = tmp_path / "r.h5"
    with atomic_path(target) as temp:
        assert temp.parent == tmp_path and temp.name.startswith(".r.h5.")
        assert temp.suffix == ".h5" and not temp.exists()
        temp.write_bytes(b"data")
    assert target.read_bytes() == b"data"
    assert [p.name for p in tmp_path.iterdir()] == ["r.h5"]


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt])
def test_atomic_path_failure(tmp_path, exc):
    target = tmp_path / "r.h5"
    with pytest.raises(exc):
        with atomic_path(target) as temp:
            temp.write_bytes(b"partial")
            raise exc()
    assert list(tmp_path.iterdir()) == []


def test_atomic_path_requires_the_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        with atomic_path(tmp_path / "r.h5"):
            pass
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# Real data (../shared/data)

EMG_RT = ["soleus_r", "med_gas_r", "lat_gas_r", "tib_ant_r", "semimem_r", "bifemlh_r",
          "vas_lat_r", "rect_fem_r", "vas_med_r"]
EMG_RAJAGOPAL = ["soleus", "gastrocnemius", "tibialis_anterior", "medial_hamstrings",
                 "biceps_femoris", "vastus_lateralis", "vastus_medius", "rectus_femoris",
                 "gluteus_maximus", "gluteus_medius"]


@pytest.mark.requires_data
def test_real_ceinms_rt_emg():
    table = read_table(shared_path("gait-ceinms-rt", "walk36", "emgFilt.sto"))
    assert table.format == "opensim"
    assert table.name == "Normalized EMG Linear Envelopes"
    assert table.labels == EMG_RT  # space padding and trailing tab stripped
    assert table.data.shape == (6097, 9)
    assert (table.time[0], table.time[-1]) == (0.0, 60.96)
    assert table.sampling_rate == pytest.approx(100.0)
    np.testing.assert_array_equal(table.data[0, :3], [0.070021, 0.195391, 0.069192])
    np.testing.assert_array_equal(table.data[-1, -2:], [0.003523, 0.006349])


@pytest.mark.requires_data
def test_real_ceinms_rt_ik_and_id():
    ik = read_table(shared_path("gait-ceinms-rt", "walk36", "ik.sto"))
    assert ik.format == "opensim-v1" and ik.in_degrees is True
    assert ik.data.shape == (6097, 23)
    assert ik.labels[:3] == ["pelvis_tilt", "pelvis_list", "pelvis_rotation"]
    assert ik.labels[-1] == "lumbar_rotation"
    assert ik.column("pelvis_tilt")[0] == 1.27387834
    assert ik.column("knee_angle_r")[0] == -9.03192846
    assert ik.comments == ["Units are S.I. units (second, meters, Newtons, ...)",
                           "Angles are in degrees."]
    rad = ik.to_radians(["knee_angle_r"])
    assert rad.column("knee_angle_r")[0] == pytest.approx(np.deg2rad(-9.03192846))

    id_ = read_table(shared_path("gait-ceinms-rt", "walk36", "id.sto"))
    assert id_.in_degrees is False and id_.data.shape == (6097, 23)
    assert id_.column("pelvis_tilt_moment")[0] == 17.20262546
    assert {"knee_angle_r_moment", "ankle_angle_r_moment"} <= set(id_.labels)
    np.testing.assert_array_equal(id_.time, ik.time)


@pytest.mark.requires_data
def test_real_ceinms_testdata():
    folder = ("gait-ceinms-testdata", "FastWalking")
    emg = read_table(shared_path(*folder, "emg.txt"))
    assert emg.format == "ceinms" and emg.data.shape == (1739, 16)
    assert emg.labels[:2] == ["addmag_r", "bicfemlh_r"] and emg.labels[-1] == "vasmed_r"
    assert emg.time[0] == 2.19 and emg.data[0, 0] == 0.004982
    assert emg.sampling_rate == pytest.approx(2000.0)

    lmt = read_table(shared_path(*folder, "lmt.txt"))
    assert lmt.data.shape == (179, 34) and lmt.labels[0] == "addbrev_r"
    assert lmt.data[0, 0] == 0.137607387245 and lmt.time[0] == 2.32
    assert lmt.sampling_rate == pytest.approx(250.0)

    ma = read_table(shared_path(*folder, "R_knee_feMa.txt"))
    assert ma.data.shape == (179, 13)
    assert ma.labels[0] == "bicfemlh_r" and ma.labels[-1] == "vasmed_r"
    assert ma.column("bicfemlh_r")[0] == -0.0151685986562

    torque = read_table(shared_path(*folder, "R_knee_feTorque.txt"))
    assert torque.labels == ["R_knee_fe"] and torque.data.shape == (179, 1)
    assert torque.column("R_knee_fe")[0] == 8.56730199053
    np.testing.assert_array_equal(torque.time, ma.time)


@pytest.mark.requires_data
def test_real_rajagopal_coordinates_version3_stale_ncolumns():
    # The shipped file says nColumns=40 but has 32 columns (subtalar, mtp and wrist
    # coordinates were dropped after export): read, with a warning naming the header line.
    path = shared_path("walk-rajagopal2016", "coordinates.sto")
    with pytest.warns(DataFileWarning, match=r"coordinates\.sto:3: nColumns=40"):
        table = read_table(path)
    assert table.format == "opensim-v3" and table.in_degrees is False
    assert table.data.shape == (1350, 31)
    assert table.labels[0] == "pelvis_tilt" and table.labels[-1] == "knee_angle_l_beta"
    assert table.time[0] == 0.45 and table.time[-1] == 1.799
    assert table.column("pelvis_tilt")[0] == 0.00160659355335
    assert table.sampling_rate == pytest.approx(1000.0)


@pytest.mark.requires_data
def test_real_rajagopal_inverse_dynamics_and_emg():
    id_ = read_table(shared_path("walk-rajagopal2016", "inverse_dynamics.sto"))
    assert id_.format == "opensim-v1" and id_.data.shape == (1350, 33)
    assert id_.column("pelvis_tilt_moment")[0] == -26.65494758
    assert {"knee_angle_r_moment", "ankle_angle_r_moment"} <= set(id_.labels)

    emg = read_table(shared_path("walk-rajagopal2016", "electromyography.sto"))
    assert emg.labels == EMG_RAJAGOPAL and emg.data.shape == (4780, 10)
    assert (emg.time[0], emg.time[-1]) == (0.0, 2.3895)
    assert emg.sampling_rate == pytest.approx(2000.0)
    assert emg.column("soleus")[0] == float("9.669363727051634438e-03")
    np.testing.assert_allclose(emg.data.max(axis=0), 1.0)  # envelopes normalised to max 1


@pytest.mark.requires_data
def test_real_file_rewrite_round_trip(tmp_path):
    source = read_table(shared_path("gait-ceinms-rt", "walk36", "ik.sto"))
    out = write_sto(tmp_path / "ik.sto", source.time, source.data, source.labels,
                    name=source.name, in_degrees=source.in_degrees)
    again = read_table(out)
    assert again.labels == source.labels and again.in_degrees
    np.testing.assert_array_equal(again.data, source.data)
    np.testing.assert_array_equal(again.time, source.time)


ANC_HEAD = ("File_Type:\tAnalog R/C ASCII\tGeneration#:\t2\n"
            "Trial_Name:\ttrial\tTrial#:\t3\tDuration(Sec.):\t0.001500\t#Channels:\t3\n"
            "BitDepth:\t16\tPreciseRate:\t2000.000000\n\n\n"
            "Name\tF1X\tSOL\tTA\t\n"
            "Rate\t2000\t2000\t2000\t\n"
            "Range\t5000\t2500\t2500\t\n")


def _anc(tmp_path, head=ANC_HEAD, rows=("0.000000\t1\t-197\t-350\t", "0.000500\t2\t-252\t-998\t",
                                        "0.001000\t3\t-310\t-1450\t")):
    p = tmp_path / "emg.anc"
    p.write_text(head + "\n".join(rows) + "\n")
    return p


def test_motion_analysis_anc_reads_as_a_table(tmp_path):
    t = read_table(_anc(tmp_path))
    assert t.format == "motion-analysis-anc" and t.labels == ["F1X", "SOL", "TA"]
    np.testing.assert_array_equal(t.data[:, 1], [-197, -252, -310])
    assert t.sampling_rate == pytest.approx(2000.0) and t.label_line == 6 and t.first_data_line == 9
    assert t.metadata["unit"] == "ADC counts" and t.metadata["Range"] == "5000\t2500\t2500"
    assert t.metadata["BitDepth"] == "16" and t.metadata["Trial_Name"] == "trial"


@pytest.mark.parametrize("edit, needles", [
    # a bad value names its line (the header's three extra rows counted)
    (lambda h, r: (h, (r[0], "0.000500\t2\tx\t-998\t", r[2])), ["emg.anc:10", "column 'SOL'"]),
    (lambda h, r: (h, (r[0], "0.000500\t2\tnan\t-998\t", r[2])), ["emg.anc:10", "column 'SOL'"]),
    (lambda h, r: (h, (r[0], r[1], "0.001000\t3\t-310\tinf\t")), ["emg.anc:11", "column 'TA'"]),
    (lambda h, r: (h.replace("Rate\t2000\t2000\t2000", "Rate\t2000\t1000\t2000"), r),
     ["emg.anc:7", "<Rate>", "different rates (1000, 2000 Hz)"]),
    (lambda h, r: (h.replace("Range\t5000\t2500\t2500\t\n", ""), r), ["Range row", "export the complete file"]),
    # the header's channel count against the Name row (fewer labels than the data has columns too)
    (lambda h, r: (h.replace("#Channels:\t3", "#Channels:\t5"), r),
     ["emg.anc:2", "#Channels: 5", "Name row (line 6), which names 3 channels"]),
    (lambda h, r: (h.replace("Name\tF1X\tSOL\tTA\t", "Name\tF1X\tSOL\t"), r),
     ["emg.anc:2", "#Channels: 3", "Name row (line 6), which names 2 channels"]),
    # the Rate row: one positive rate per channel, and the time column's
    (lambda h, r: (h.replace("Rate\t2000\t2000\t2000", "Rate\t1000\t1000\t1000"), r),
     ["emg.anc:7", "<Rate>", "1000 Hz", "time column", "2000 Hz"]),
    (lambda h, r: (h.replace("Rate\t2000\t2000\t2000", "Rate\t0\t0\t0"), r), ["emg.anc:7", "<Rate>", "positive"]),
    (lambda h, r: (h.replace("Rate\t2000\t2000\t2000", "Rate\t2000"), r),
     ["emg.anc:7", "<Rate>", "1 rate(s) for 3 channels"]),
    # Range before Rate is still a complete header: the Rate row is not reported missing
    (lambda h, r: (h.replace("Rate\t2000\t2000\t2000\t\nRange\t5000\t2500\t2500\t\n",
                             "Range\t5000\t2500\t2500\t\nRate\t1000\t1000\t1000\t\n"), r),
     ["emg.anc:8", "<Rate>", "1000 Hz"]),
])
def test_motion_analysis_anc_problems_name_the_line(tmp_path, edit, needles):
    """A bad value, rates that disagree (between channels, with the time column), missing rows or a
    channel count that disagrees with the Name row: an error naming the line."""
    rows = ("0.000000\t1\t-197\t-350\t", "0.000500\t2\t-252\t-998\t", "0.001000\t3\t-310\t-1450\t")
    head, rows = edit(ANC_HEAD, rows)
    with pytest.raises(DataFileError) as exc:
        read_table(_anc(tmp_path, head, rows))
    for n in needles:
        assert n in str(exc.value), str(exc.value)


@pytest.mark.requires_data
def test_real_rajagopal_raw_anc_envelopes_match_opensims_processed_emg():
    """The raw analog recording of OpenSim's Rajagopal walk through nmsctl's default envelope
    (30-300 Hz band-pass, rectification, 6 Hz low-pass, each normalised to its maximum) against the
    processed envelopes the example ships (a peer's processing of the same signals)."""
    from nmsctl.excitation import emg_envelope

    raw = read_table(shared_path("walk-rajagopal2016", "emg_walk_raw.anc"))
    ref = read_table(shared_path("walk-rajagopal2016", "electromyography.sto"))
    assert raw.data.shape == (4780, 28) and np.array_equal(raw.time, ref.time)
    channels = dict(zip(EMG_RAJAGOPAL, ["SOL", "GAS", "TA", "MH", "BF", "VL", "VM", "RF", "GMAX", "GMED"]))
    r = {}
    for name, ch in channels.items():
        env = emg_envelope(raw.column(ch)[:, None], raw.sampling_rate)[:, 0]
        r[name] = float(np.corrcoef(env / env.max(), ref.column(name))[0, 1])
    # measured: 0.988-0.998 for nine channels, gluteus maximus 0.854 (README "Validation")
    assert min(v for k, v in r.items() if k != "gluteus_maximus") > 0.985, r
    assert r["gluteus_maximus"] == pytest.approx(0.854, abs=0.01), r


def test_motion_analysis_anc_header_rows_in_another_order_read_alike(tmp_path):
    head = ANC_HEAD.replace("Rate\t2000\t2000\t2000\t\nRange\t5000\t2500\t2500\t\n",
                            "Range\t5000\t2500\t2500\t\nRate\t2000\t2000\t2000\t\n")
    t = read_table(_anc(tmp_path, head))
    assert t.labels == ["F1X", "SOL", "TA"] and t.first_data_line == 9 and t.metadata["Range"] == "5000\t2500\t2500"
