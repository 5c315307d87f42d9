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

