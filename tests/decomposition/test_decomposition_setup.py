"""Decomposition setup XML: defaults, overrides, and every problem reported at once with file:line."""
from __future__ import annotations

import re

import pytest
from conftest import REPO
from lxml import etree

from nmsctl.decomposition.estimator import DEFAULTS
from nmsctl.errors import SetupError
from nmsctl.setup.decompose_xml import (
    PARAMETERS,
    TEMPLATE,
    parameters_from_options,
    parse_channel_list,
    read_decompose_setup,
)


def write(tmp_path, body, name="d.xml"):
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?>\n<nmsctlDecompose version="1">\n{body}\n</nmsctlDecompose>\n')
    return p


@pytest.fixture
def emg_file(tmp_path):
    f = tmp_path / "data" / "rec.h5"
    f.parent.mkdir()
    f.write_bytes(b"")  # existence is all the reader of the setup checks
    return f


def test_minimal_setup_defaults(tmp_path, emg_file):
    p = write(tmp_path, '<grid name="vl"><file>data/rec.h5</file></grid>')
    s = read_decompose_setup(p)
    assert s.results_dir == tmp_path / "results" and s.write_openhdemg and s.write_sources
    g = s.grids[0]
    assert g.name == "vl" and g.muscle == "vl" and g.file == emg_file and g.parameters == {}
    assert s.input_files == [emg_file]
    assert read_decompose_setup(p, results_dir=tmp_path / "o").results_dir == tmp_path / "o"


def test_global_parameters_and_grid_overrides(tmp_path, emg_file):
    p = write(tmp_path, """
  <resultsDirectory>out/dec</resultsDirectory>
  <writeOpenhdemg>false</writeOpenhdemg>
  <parameters><silThreshold>0.88</silThreshold><contrast>logcosh</contrast><extensionFactor>auto</extensionFactor>
    <powerLine>50</powerLine><badChannelDetection>false</badChannelDetection><threads>1</threads></parameters>
  <grid name="a" muscle="vastus_lateralis">
    <file format="hdf5" fs="2048">data/rec.h5</file>
    <layout code="GR08MM1305"/>
    <channels>1-32, 40</channels>
    <badChannels>3 40</badChannels>
    <timeRange start="1" end="9.5"/>
    <parameters><silThreshold>0.92</silThreshold><extensionFactor>12</extensionFactor></parameters>
  </grid>
  <grid name="b"><file>data/rec.h5</file></grid>""")
    s = read_decompose_setup(p)
    assert s.results_dir == tmp_path / "out" / "dec" and not s.write_openhdemg
    a, b = s.grids
    assert a.parameters == {"sil_threshold": 0.92, "contrast": "logcosh", "extension_factor": 12, "powerline": 50.0,
                            "bad_channels": "none", "n_threads": 1}
    assert b.parameters["sil_threshold"] == 0.88 and b.parameters["extension_factor"] is None
    assert a.fmt == "hdf5" and a.fs == 2048.0 and a.layout == {"code": "GR08MM1305"}
    assert a.channels == list(range(32)) + [39] and a.bad_channels == [2, 39] and a.time_range == (1.0, 9.5)
    assert a.muscle == "vastus_lateralis" and b.muscle == "b"


def test_every_problem_at_once_with_lines(tmp_path):
    p = write(tmp_path, """
  <parameters><silThreshold>1.5</silThreshold><minDistance>0.5</minDistance></parameters>
  <grid name="a"><file>missing.h5</file><timeRange start="5" end="2"/><channels>0-3</channels></grid>
  <grid name="a"><file>missing.h5</file><layout code="GR08MM1350"/><badChannels>x</badChannels></grid>
  <grid name="c"><layout rows="4"/></grid>""")
    with pytest.raises(SetupError) as info:
        read_decompose_setup(p)
    msg = str(info.value)
    lines = msg.splitlines()
    assert re.match(r"\d+ problems found:", lines[0])
    for needle in ["d.xml:4: <silThreshold>: 1.5 is out of range: must be in (0, 1)",
                   "d.xml:4: <minDistance>: 0.5 is out of range",
                   "d.xml:5: <file>: EMG file 'missing.h5' not found",
                   "d.xml:5: <timeRange>: start=5 s must be >= 0 and before end=2 s",
                   "d.xml:5: <channels>: '0-3': channels count from 1",
                   "d.xml:6: <grid>: grid name 'a' used twice (also line 5)",
                   "d.xml:6: <layout>: unknown grid code 'GR08MM1350'; did you mean 'GR08MM1305'?",
                   "d.xml:6: <badChannels>: 'x' is not a channel number",
                   "d.xml:7: <grid>: missing required child <file>",
                   "d.xml:7: <layout>: give both rows and columns"]:
        assert any(needle in ln for ln in lines), (needle, msg)


def test_schema_errors_suggest_names(tmp_path):
    p = write(tmp_path, '<parameters><silThreshhold>0.9</silThreshhold></parameters><grid name="a"><fiel>x.h5</fiel></grid>')
    with pytest.raises(SetupError) as info:
        read_decompose_setup(p)
    msg = str(info.value)
    assert "did you mean 'silThreshold'?" in msg and "did you mean 'file'?" in msg and "d.xml:3" in msg


def test_bad_values_and_roots(tmp_path):
    p = write(tmp_path, '<parameters><contrast>cosh</contrast><maxSources>-3</maxSources></parameters>')
    with pytest.raises(SetupError) as info:
        read_decompose_setup(p)
    msg = str(info.value)
    assert "'cosh' is not allowed; did you mean 'logcosh'?" in msg and "'-3' is not a positive whole number" in msg
    q = tmp_path / "run.xml"
    q.write_text('<?xml version="1.0"?><nmsctlRun/>')
    with pytest.raises(SetupError, match="not a decomposition setup.*use 'nmsctl run'"):
        read_decompose_setup(q)
    with pytest.raises(SetupError, match="no <grid> given"):
        read_decompose_setup(write(tmp_path, "<description>x</description>", "e.xml"))


def test_band_must_be_ordered(tmp_path, emg_file):
    p = write(tmp_path, '<grid name="a"><file>data/rec.h5</file><parameters><bandLow>600</bandLow></parameters></grid>')
    with pytest.raises(SetupError, match="bandLow 600 Hz must be below bandHigh 500 Hz"):
        read_decompose_setup(p)


def test_channel_lists():
    assert parse_channel_list("1-3 7,9;10") == [0, 1, 2, 6, 8, 9]
    with pytest.raises(SetupError, match="channels count from 1"):
        parse_channel_list("0")
    with pytest.raises(SetupError, match="'a' is not a channel number"):
        parse_channel_list("1 a")


def test_cli_parameter_names():
    assert parameters_from_options({"silThreshold": "0.85", "deflation": "vector"}) == {"sil_threshold": 0.85, "deflation": "vector"}
    with pytest.raises(SetupError, match="did you mean 'silThreshold'"):
        parameters_from_options({"silthreshold": "0.8"})
    with pytest.raises(SetupError, match="out of range"):
        parameters_from_options({"batchSize": "0"})


def test_template_is_valid_and_states_the_defaults(tmp_path):
    (tmp_path / "recording.mat").write_bytes(b"")
    p = tmp_path / "t.xml"
    p.write_text(TEMPLATE)
    s = read_decompose_setup(p)
    root = etree.fromstring(TEMPLATE.encode())
    for el in root.find("parameters"):
        if not isinstance(el.tag, str):
            continue
        name, conv, _, _ = PARAMETERS[el.tag]
        value = conv(el.text.strip())
        expected = DEFAULTS[name]
        if el.tag == "badChannelDetection":
            expected = "auto"
        assert value == expected, (el.tag, value, expected)
    assert set(s.parameters) == {PARAMETERS[t][0] for t in PARAMETERS}  # the template lists every parameter


def test_shipped_setups_are_valid():
    for p in sorted((REPO / "setups").glob("decompose_*.xml")):
        s = read_decompose_setup(p)
        assert s.grids and all(g.file.is_file() for g in s.grids), p


@pytest.mark.parametrize("file, fmt, bad", [("data/rec.h5", "", True), ("data/rec.h5", ' format="hdf5"', True),
                                            ("data/rec.mat", "", False), ("data/rec.h5", ' format="otb-mat"', False)])
def test_select_is_for_multi_grid_otb_files_only(tmp_path, file, fmt, bad):
    """select= was silently ignored for an HDF5 or CSV file (one grid)."""
    (tmp_path / "data").mkdir()
    (tmp_path / file).write_bytes(b"")
    p = write(tmp_path, f'<grid name="vl"><file{fmt} select="2">{file}</file></grid>')
    if bad:
        with pytest.raises(SetupError, match=r'd.xml:3: <file>: select="2" picks a grid of a multi-grid OTBiolab\+'):
            read_decompose_setup(p)
    else:
        assert read_decompose_setup(p).grids[0].select == "2"


@pytest.mark.parametrize("name", ["rec.otb+", "REC.OTB+"])
def test_an_otb_plus_file_needs_no_format(tmp_path, name):
    """read_emg tells an OTBiolab+ .otb+ file from its name, but the setup reader refused it: 'cannot
    tell the format of 'rec.otb+' from its extension; add format="otb-mat", "hdf5" or "csv"'."""
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / name).write_bytes(b"")
    p = write(tmp_path, f'<grid name="vl"><file select="2">data/{name}</file></grid>')
    s = read_decompose_setup(p)
    assert s.grids[0].select == "2" and s.grids[0].file.name == name
