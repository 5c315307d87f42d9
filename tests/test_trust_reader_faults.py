"""Input-reader faults found by a systematic hunt over the readers (setups, models, tables, HDF5).

Each case used to end in an internal error, a silently wrong value or a message without the file;
every input problem must be exit 2 with file:line and element, and nothing may be written.
"""
from __future__ import annotations

import pytest

from badinput import edit, error_text, invoke, setup_in
from nmsctl.setup.model_xml import read_model


def test_comment_inside_a_number_does_not_cut_it(tmp_path):
    """``<maxIsometricForce>10<!-- -->00</...>`` is 1000 N (XML comments are not content), not 10 N."""
    setup_in(tmp_path)
    edit(tmp_path / "model.xml", "<maxIsometricForce>1000<", "<maxIsometricForce>10<!-- was 1500 -->00<")
    edit(tmp_path / "model.xml", "<mtus>flexor extensor</mtus>", "<mtus>flexor <!-- x --> extensor</mtus>")
    edit(tmp_path / "model.xml", "<c2>-0.4</c2>", "<c2><?editor note?>-0.4</c2>")
    model = read_model(tmp_path / "model.xml")
    flexor = next(m for m in model.mtus if m.name == "flexor")
    assert flexor.max_isometric_force == 1000.0
    assert flexor.c2 == -0.4
    assert list(model.dofs[0].mtus) == ["flexor", "extensor"]


def test_comment_inside_a_setup_value_does_not_cut_it(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(run_xml, "<resultsDirectory>out<", "<resultsDirectory>o<!-- renamed -->ut<")
    code, out = invoke("run", run_xml)
    assert code == 0, out
    assert (tmp_path / "out" / "results.h5").is_file()
    assert not (tmp_path / "o").exists()


LONG = "b" * 300  # longer than the 255 bytes a file name may have on common file systems


@pytest.mark.parametrize("old, new, needle", [
    ("<model>model.xml<", f"<model>{LONG}.xml<", "run.xml:3: <model>: model file 'bbbbbbbbbbbbbbbbbbbb..."),
    ('file="emg.sto"', f'file="{LONG}.sto"', "run.xml:8: <excitations>: excitation file 'bbbbbbbbbbbbbbbbbbbb..."),
    ('file="id.sto"', f'file="{LONG}/x.sto"', "run.xml:12: <jointMoments>: joint-moment file 'bbbbbbbbbbbbbbbbbbbb..."),
    ("<resultsDirectory>out<", f"<resultsDirectory>{LONG}<", "<resultsDirectory> "),
], ids=["model", "excitations", "moments-folder", "results-directory"])
def test_too_long_file_name_in_a_setup_is_exit_2(tmp_path, old, new, needle):
    run_xml = setup_in(tmp_path)
    edit(run_xml, old, new)
    out = error_text(*invoke("run", run_xml, "--check"), needle, "is 304 bytes long" if "304" in new else "bytes long",
                     "shorten it")
    assert LONG not in out  # the name is shortened in the message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["emg.sto", "id.sto", "ik.mot", "model.xml", "run.xml"]


def test_too_long_path_on_the_command_line_is_exit_2(tmp_path):
    run_xml = setup_in(tmp_path)
    error_text(*invoke("run", tmp_path / f"{LONG}.xml"), "bytes long", "shorten it")
    error_text(*invoke("run", run_xml, "-o", tmp_path / LONG), "bytes long", "shorten it")
    assert not any(p.name.startswith("bbb") for p in tmp_path.iterdir())


@pytest.mark.parametrize("content, needle", [
    (b"0.5\n1.5 # caf\xe9\n", "ev.txt:2: <--events>: byte b'\\xe9' at offset 13 is not valid UTF-8"),
    ("0.5\n1.5\n".encode("utf-16"), "ev.txt:1: <--events>: byte b'\\xff' at offset 0 is not valid UTF-8"),
], ids=["latin1-comment", "utf16"])
def test_report_events_file_that_is_not_utf8_is_exit_2(tmp_path, content, needle):
    """An events file with a Latin-1 comment or saved as UTF-16 was an internal UnicodeDecodeError."""
    run_xml = setup_in(tmp_path)
    (tmp_path / "ev.txt").write_bytes(content)
    error_text(*invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep"), needle, "save it as")
    assert not (tmp_path / "rep").exists()


def test_report_events_file_with_a_byte_order_mark_reads(tmp_path):
    """A UTF-8 byte-order mark (Windows editors) is not part of the first time."""
    from nmsctl.cli.report import _read_events

    (tmp_path / "ev.txt").write_bytes(b"\xef\xbb\xbf0.5\r\n1.5\r\n")
    assert _read_events(tmp_path / "ev.txt") == [0.5, 1.5]


def _hdemg(path, n_ch=4, **attrs):
    import h5py
    import numpy as np

    from nmsctl.io.emg import write_emg_hdf5

    write_emg_hdf5(path, np.random.default_rng(0).normal(size=(4096, n_ch)), 2048.0)
    with h5py.File(path, "a") as f:
        for k, v in attrs.items():
            f["emg"].attrs[k] = v
    return path


def _h5_cases():
    import h5py
    import numpy as np

    s = h5py.string_dtype()
    return [
        ("layout-empty", {"grid_layout": np.zeros((0, 0), dtype=np.int64)}, "attribute grid_layout",
         "grid_layout is empty"),
        ("layout-text", {"grid_layout": np.array([["a", "b"], ["c", "d"]], dtype=s)}, "attribute grid_layout",
         "grid_layout must hold whole channel indices"),
        ("layout-fractional", {"grid_layout": np.array([[0.5, 1], [2, 3]])}, "attribute grid_layout",
         "grid_layout must hold whole channel indices"),
        ("ied-text", {"grid_layout": np.array([[0, 1], [2, 3]]), "ied_mm": "8 mm"}, "attribute ied_mm",
         "ied_mm '8 mm' is not a number"),
        ("ied-empty", {"grid_layout": np.array([[0, 1], [2, 3]]), "ied_mm": np.zeros(0)}, "attribute ied_mm",
         "ied_mm must be one number, got 0 values"),
        ("fs-complex", {"fs": 2048 + 1j}, "attribute fs", "sampling rate (2048+1j) is not a real number"),
    ]


@pytest.mark.parametrize("case", range(6), ids=["layout-empty", "layout-text", "layout-fractional", "ied-text",
                                                 "ied-empty", "fs-complex"])
def test_hdemg_attribute_of_wrong_type_or_shape_is_a_data_file_error(tmp_path, case):
    """An empty or text grid_layout and a text or empty ied_mm were internal ValueError/IndexError;
    a fractional grid_layout was truncated and a complex fs lost its imaginary part silently."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    _, attrs, element, needle = _h5_cases()[case]
    path = _hdemg(tmp_path / "rec.h5", **attrs)
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: '/emg' {element}: "), msg
    assert needle in msg, msg


@pytest.mark.parametrize("how", ["dangling-soft-link", "missing-external-file", "complex", "text-aux"])
def test_hdemg_dataset_that_cannot_be_used_is_a_data_file_error(tmp_path, how):
    """/emg as a dangling link was an internal KeyError, complex /emg was accepted, a text aux
    dataset was an internal ValueError (other unusable aux datasets are skipped)."""
    import h5py
    import numpy as np

    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    path = _hdemg(tmp_path / "rec.h5")
    with h5py.File(path, "a") as f:
        if how == "text-aux":
            f.create_dataset("aux/label", data=np.array(["a"] * 4096, dtype=h5py.string_dtype()))
        else:
            data = f["emg"][()]
            del f["emg"]
            if how == "complex":
                f.create_dataset("emg", data=data.astype(complex)).attrs["fs"] = 2048.0
            else:
                f["emg"] = h5py.SoftLink("/nothing") if how == "dangling-soft-link" else \
                    h5py.ExternalLink(str(tmp_path / "gone.h5"), "/emg")
    if how == "text-aux":
        assert "label" not in read_emg(path).aux
        return
    with pytest.raises(DataFileError) as e:
        read_emg(path)
    msg = str(e.value)
    assert msg.startswith(f"{path}: '/emg': "), msg
    assert ("complex" in msg) if how == "complex" else ("a link that cannot be opened" in msg), msg
