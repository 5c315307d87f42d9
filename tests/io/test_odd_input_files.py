"""Faults found reviewing the latest reader and setup changes: each test names what went wrong."""
from __future__ import annotations

import pytest
from badinput import edit, error_text, invoke, setup_in

STO = "emg\nversion=1\nnRows=3\nnColumns=2\ninDegrees=no\nendheader\ntime\ta\n0\t1\n0.1\t2\n0.2\t3\n"


@pytest.mark.parametrize("mix", ["cr-header", "cr-one-data-line", "cr-data"])
def test_sto_with_mixed_cr_and_lf_line_ends_reads(tmp_path, mix):
    """A .sto whose lines end partly in CR, partly in LF (edited with two editors) was 'unrecognised
    table' or 'expected 2 values, found 4': only all-CR files were read."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.sto import read_table

    lines = STO.split("\n")
    joined = {"cr-header": "\r".join(lines[:6]) + "\r" + "\n".join(lines[6:]),
              "cr-one-data-line": "\n".join(lines[:8]) + "\r" + "\n".join(lines[8:]),
              "cr-data": "\r\n".join(lines[:7]) + "\r\n" + "\r".join(lines[7:])}[mix]
    (tmp_path / "plain.sto").write_text(STO)
    (tmp_path / "x.sto").write_bytes(joined.encode())
    a, b = read_table(tmp_path / "plain.sto"), read_table(tmp_path / "x.sto")
    assert a.labels == b.labels and (a.data == b.data).all() and (a.time == b.time).all()
    (tmp_path / "bad.sto").write_bytes(joined.replace("0.1\t2", "0.1\tzz").encode())
    with pytest.raises(DataFileError, match=r"bad.sto:9"):
        read_table(tmp_path / "bad.sto")


@pytest.mark.parametrize("ends", ["\r", "\r\n"], ids=["cr", "crlf"])
def test_csv_emg_non_utf8_byte_names_its_line_with_cr_line_ends(tmp_path, ends):
    """The line of a non-UTF-8 byte was counted by LF only: a CR-only CSV said line 1 for line 3."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    (tmp_path / "x.csv").write_bytes(ends.join(["time,a,b", "0,1,2", "0.001,2,3 # caf\xe9", ""]).encode("latin-1"))
    with pytest.raises(DataFileError) as e:
        read_emg(tmp_path / "x.csv")
    assert "x.csv:3: byte b'\\xe9'" in str(e.value), str(e.value)


@pytest.mark.parametrize("kind", ["dangling", "loop"])
def test_a_broken_symbolic_link_named_as_a_file_is_said_so(tmp_path, kind):
    """A symbolic link whose target is gone (or a loop of links) was reported 'not found', while
    `ls` shows the name there."""
    run_xml = setup_in(tmp_path)
    if kind == "dangling":
        (tmp_path / "gone.sto").symlink_to(tmp_path / "moved" / "emg.sto")
        needle = f"is a symbolic link to {tmp_path / 'moved' / 'emg.sto'}, which does not exist"
    else:
        (tmp_path / "gone.sto").symlink_to(tmp_path / "other.sto")
        (tmp_path / "other.sto").symlink_to(tmp_path / "gone.sto")
        needle = "is a symbolic link that leads back to itself"
    edit(run_xml, 'file="emg.sto"', 'file="gone.sto"')
    out = error_text(*invoke("run", run_xml, "--check"), "<excitations>: excitation file 'gone.sto' " + needle)
    assert "not found" not in out, out


@pytest.mark.parametrize("band_low", [980.0, 1023.0])
def test_band_low_above_the_filters_highest_edge_is_an_input_error(band_low):
    """bandLow between 0.95 of Nyquist (the highest edge the filter applies) and Nyquist passed the
    check, then scipy raised 'Wn[0] must be less than Wn[1]' (an internal error)."""
    import numpy as np

    from nmsctl.decomposition import Decomposer
    from nmsctl.errors import InputError

    emg = np.random.default_rng(0).standard_normal((4096, 8))
    with pytest.raises(InputError, match=r"band_low .* Hz is not below 972.8 Hz, the highest band edge"):
        Decomposer(max_sources=2, band_low=band_low, band_high=2000.0).fit(emg, 2048.0)


def test_report_reads_a_run_setup_before_its_cycle_starts(tmp_path):
    """report read <cycleStarts> of a run setup before the run-setup reader had validated it: a setup
    for a newer nmsctl (or with a misspelled element) was refused for its cycle start times, the
    reason itself unsaid."""
    run_xml = setup_in(tmp_path)
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>', '<timeRange start="0.1" end="0.9"/><cycleStarts>0.2, 0.5</cycleStarts>')
    edit(run_xml, '<nmsctlRun version="1">', '<nmsctlRun version="2">')
    out = error_text(*invoke("report", run_xml, "-o", tmp_path / "rep"), "format version 2 is newer than this nmsctl")
    assert "cycle start time" not in out, out


def test_a_device_given_with_model_is_said_so(tmp_path):
    """--model /dev/null was 'model file not found', the one input file not told apart from a
    device or a broken link since input files are."""
    run_xml = setup_in(tmp_path)
    out = error_text(*invoke("run", run_xml, "--check", "--model", "/dev/null"),
                     "<--model>: model file '/dev/null' is not a regular file (a device or a pipe")
    assert "not found" not in out, out
    (tmp_path / "gone.xml").symlink_to(tmp_path / "moved.xml")
    error_text(*invoke("run", run_xml, "--check", "--model", tmp_path / "gone.xml"),
               "<--model>: model file", "is a symbolic link to", "which does not exist")


@pytest.mark.parametrize("encoding", ["utf-16-le", "utf-16-be"])
def test_sto_in_utf16_without_a_byte_order_mark_is_said_so(tmp_path, encoding):
    """UTF-16 without a byte-order mark (some exporters) was read as Latin-1, every other character a
    NUL: 'unrecognised table', which sends the user to the header."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.sto import read_table

    (tmp_path / "x.sto").write_bytes(STO.encode(encoding))
    with pytest.raises(DataFileError, match=r"x.sto:1: .*NUL bytes.*UTF-16 without a byte-order mark.*save it as UTF-8"):
        read_table(tmp_path / "x.sto")


@pytest.mark.parametrize("content, line", [(b"a,b\n1,2\n", 2), (b"1,2\n", 1)], ids=["header", "no-header"])
def test_csv_emg_of_one_row_without_time_column_says_one_row(tmp_path, content, line):
    """With fs given (no time column) a one-row CSV said 'no EMG samples found (shape (1, 2))', while
    the same file with a time column says 'only one row of samples' at its line."""
    from nmsctl.errors import DataFileError
    from nmsctl.io.emg import read_emg

    (tmp_path / "x.csv").write_bytes(content)
    with pytest.raises(DataFileError, match=rf"x.csv:{line}: only one row of samples"):
        read_emg(tmp_path / "x.csv", fs=2048)


def test_report_events_non_utf8_byte_names_its_line_with_cr_line_ends(tmp_path):
    """--events counted lines by LF only for a non-UTF-8 byte (the times themselves by every line
    end): a CR-only file said line 1 for line 3."""
    run_xml = setup_in(tmp_path)
    (tmp_path / "ev.txt").write_bytes(b"0.1\r0.4\r0.7 # caf\xe9\r")
    error_text(*invoke("report", run_xml, "--events", tmp_path / "ev.txt", "-o", tmp_path / "rep"),
               "ev.txt:3: <--events>: byte b'\\xe9'")


@pytest.mark.parametrize("ends", ["\r", "\r\n"], ids=["cr", "crlf"])
def test_model_xml_with_cr_line_ends_names_the_line_of_a_bad_value(tmp_path, ends):
    """The CR-only line-end fix applies to every XML nmsctl reads (one parser): a model file saved
    with CR or CR LF line ends names the line of a bad value, and the run setup is not touched."""
    from minimal import write_minimal

    from nmsctl.errors import SetupError
    from nmsctl.setup.run_xml import read_run_setup

    write_minimal(tmp_path)
    model = tmp_path / "model.xml"
    lines = model.read_text().splitlines()
    line = next(i for i, text in enumerate(lines, 1) if "<c1>-0.5</c1>" in text)
    model.write_bytes(ends.join(lines).replace("<c1>-0.5</c1>", "<c1>-0.5x</c1>", 1).encode() + ends.encode())
    before = (tmp_path / "run.xml").read_bytes(), model.read_bytes()
    with pytest.raises(SetupError, match=rf"model.xml:{line}: <c1>: content '-0.5x' is not a number"):
        read_run_setup(tmp_path / "run.xml")
    assert ((tmp_path / "run.xml").read_bytes(), model.read_bytes()) == before
