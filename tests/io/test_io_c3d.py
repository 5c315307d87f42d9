"""C3D files as EMG input (nmsctl/io/c3d.py): values, time base, events, and damaged files.

The integer files are written byte by byte here (tests/c3d_files.py), so the expected values are
computed from the stored integers independently of ezc3d; float files are written with the same
writer and with ezc3d itself. The real-data test compares a Vicon Nexus C3D with Nexus' own CSV
export (studies/c3d_crosscheck.py), and pins the table in docs/lab-data.md.
"""
from __future__ import annotations

import importlib.util
import re

import numpy as np
import pytest
from badinput import edit, error_text, invoke, setup_in
from c3d_files import write_c3d
from conftest import REPO, shared_path

from nmsctl.errors import DataFileError
from nmsctl.io.c3d import c3d_event_times, read_c3d_analogs, read_c3d_events


def _raw_emg(rng, t, *envelopes):
    """Noise carriers amplitude-modulated by ``envelopes`` (channels x samples)."""
    return np.vstack([e * rng.standard_normal(t.size) for e in envelopes])


def test_integer_file_values_are_the_standard_formula(tmp_path, rng):
    """(stored - OFFSET) * SCALE * GEN_SCALE, then mV and µV to V, from the stored integers."""
    stored = rng.integers(-3000, 3000, size=(4, 300))
    scale = np.array([0.5, 2e-3, 1.0, 0.25], dtype=np.float32)  # stored as 32-bit floats in the file
    offset = np.array([10, 0, 5, 0])
    units = ["mV", "V", "uV", "µV"]
    path = write_c3d(tmp_path / "i.c3d", stored, ["a", "b", "c", "d"], scale=scale, offset=offset, gen_scale=2.0,
                     units=units, analog_rate=1000, point_rate=100, first_frame=51)
    a = read_c3d_analogs(path)
    to_v = np.array([1e-3, 1.0, 1e-6, 1e-6])
    expected = ((stored - offset[:, None]) * scale.astype(float)[:, None] * 2.0 * to_v[:, None]).T
    np.testing.assert_allclose(a.table.data, expected, rtol=1e-12, atol=0)
    assert a.integer and not a.unsigned
    assert a.volts_per_unit == [1e-3, 1.0, 1e-6, 1e-6]
    assert a.stored_units == units
    assert a.first_frame == 51
    # frame 51 at 100 Hz starts at 0.5 s; analog samples every ms
    np.testing.assert_allclose(a.table.time[:3], [0.5, 0.501, 0.502])
    assert a.table.metadata["unit:a"] == "V"
    info = a.info()
    assert info["channels"]["a"]["stored_unit"] == "mV" and info["channels"]["a"]["scale"] == pytest.approx(0.5)


def test_float_file_and_ezc3d_written_file(tmp_path, rng):
    stored = rng.standard_normal((2, 200)).astype(np.float32)
    path = write_c3d(tmp_path / "f.c3d", stored, ["x", "y"], integer=False, scale=[0.5, 2.0], offset=[3, 0],
                     gen_scale=1.5)
    a = read_c3d_analogs(path)
    expected = ((stored.astype(float) - np.array([3, 0])[:, None]) * np.array([0.5, 2.0])[:, None] * 1.5).T
    np.testing.assert_allclose(a.table.data, expected, rtol=1e-6, atol=1e-7)  # ezc3d: single precision
    assert not a.integer

    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [2000]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = ["Soleus", "TA"]
    c["parameters"]["ANALOG"]["UNITS"]["value"] = ["mV", "V"]
    x = rng.standard_normal((1, 2, 400))
    c["data"]["points"] = np.zeros((4, 0, 20))
    c["data"]["analogs"] = x
    c.write(str(tmp_path / "ez.c3d"))
    b = read_c3d_analogs(tmp_path / "ez.c3d")
    np.testing.assert_allclose(b.table.data, (x[0] * np.array([[1e-3], [1.0]])).T, rtol=1e-6, atol=1e-9)
    assert b.analog_rate == 2000 and b.table.labels == ["Soleus", "TA"]


def test_unsigned_samples_and_negative_offsets(tmp_path, rng):
    """ezc3d reads unsigned samples as signed and subtracts |OFFSET|: both corrected."""
    stored = rng.integers(0, 65535, size=(2, 200))
    scale = np.float32(1e-3)
    path = write_c3d(tmp_path / "u.c3d", stored, ["a", "b"], offset=[32768 - 65536, 2048], unsigned=True,
                     scale=[scale, scale])
    a = read_c3d_analogs(path)
    np.testing.assert_allclose(a.table.data, ((stored - np.array([32768, 2048])[:, None]) * float(scale)).T,
                               rtol=1e-12)
    assert a.unsigned and a.corrected
    signed = rng.integers(-3000, 3000, size=(2, 200))
    path = write_c3d(tmp_path / "n.c3d", signed, ["a", "b"], offset=[-100, 7], scale=[scale, scale])
    b = read_c3d_analogs(path)
    np.testing.assert_allclose(b.table.data, ((signed - np.array([-100, 7])[:, None]) * float(scale)).T, rtol=1e-12)
    assert any("negative ANALOG:OFFSET" in c for c in b.corrected)


def test_events_and_cycle_starts(tmp_path, rng):
    events = [("Right", "Foot Strike", 0.7), ("Left", "Foot Strike", 1.2), ("Right", "Foot Strike", 1.5),
              ("Right", "Foot Off", 1.1)]
    path = write_c3d(tmp_path / "e.c3d", rng.integers(-10, 10, (1, 200)), ["a"], events=events)
    got = read_c3d_events(path)
    assert [(e.context, e.label) for e in got] == [("Right", "Foot Strike"), ("Right", "Foot Off"),
                                                   ("Left", "Foot Strike"), ("Right", "Foot Strike")]
    np.testing.assert_allclose([e.time_s for e in got], [0.7, 1.1, 1.2, 1.5], atol=1e-6)
    np.testing.assert_allclose(c3d_event_times(path, "Foot Strike", "Right"), [0.7, 1.5], atol=1e-6)
    np.testing.assert_allclose(c3d_event_times(path, "foot strike"), [0.7, 1.2, 1.5], atol=1e-6)
    with pytest.raises(DataFileError, match=r"EVENT:LABELS.*no event 'Foot Strik' of context 'Right'.*"
                                            r"did you mean 'Foot Strike'"):
        c3d_event_times(path, "Foot Strik", "Right")


def _damaged(tmp_path, rng, case):
    st = rng.integers(-100, 100, size=(2, 100))
    p = tmp_path / f"{case}.c3d"
    if case == "no-analog-group":
        write_c3d(p, st, ["a", "b"], omit=["ANALOG"])
    elif case == "duplicate-labels":
        write_c3d(p, st, ["EMG1", "EMG1"])
    elif case == "empty-label":
        write_c3d(p, st, ["a", " "])
    elif case == "labels-count":
        write_c3d(p, st, ["a", "b"], extra={"ANALOG:LABELS": ("char", ["a"])})
    elif case == "rate-disagrees":
        write_c3d(p, st, ["a", "b"], extra={"ANALOG:RATE": ("float", 1200.0)})
    elif case == "scale-nan":
        write_c3d(p, st, ["a", "b"], integer=False, scale=[1.0, float("nan")])
    elif case == "start-field":
        write_c3d(p, st, ["a", "b"], first_frame=3, extra={"TRIAL:ACTUAL_START_FIELD": ("int", np.array([9, 0]))})
    elif case == "labels2":
        write_c3d(p, st, ["a", "b"], extra={"ANALOG:LABELS2": ("char", ["c"])})
    elif case == "truncated":
        write_c3d(p, st, ["a", "b"])
        p.write_bytes(p.read_bytes()[:-40])
    elif case == "not-c3d":
        p.write_bytes(b"time\tEMG1\n" * 100)
    elif case == "header-only":
        write_c3d(p, st, ["a", "b"])
        p.write_bytes(p.read_bytes()[:512])
    elif case == "parameters-cut":
        write_c3d(p, st, ["a", "b"])
        p.write_bytes(p.read_bytes()[:600])
    return p


DAMAGED = [
    ("no-analog-group", "<ANALOG:USED>: the file holds no analog channel (no ANALOG group, or ANALOG:USED = 0)"),
    ("duplicate-labels", "<ANALOG:LABELS>: label 'EMG1' (channels 1 and 2) used twice"),
    ("empty-label", "<ANALOG:LABELS>: channel 2 has an empty label"),
    ("labels-count", "<ANALOG:LABELS>: 1 labels for 2 channels"),
    ("rate-disagrees", "<ANALOG:RATE>: 1200 Hz disagrees with the header: 10 analog samples per frame at 100 "
                       "frames/s make 1000 Hz"),
    ("scale-nan", "<ANALOG:SCALE>: value 2 is nan"),
    ("start-field", "<TRIAL:ACTUAL_START_FIELD>: says the first frame is 9, the header says 3"),
    ("labels2", "<ANALOG:LABELS2>: 2 analog channels, more than 255"),
    ("truncated", "<POINT:DATA_START>: truncated: the header says 10 frames"),
    ("not-c3d", "<header>: not a C3D file"),
    ("header-only", "<header>: the parameter section (block 2) is missing"),
    ("parameters-cut", "<parameter section>: the file ends inside a parameter record"),
]


@pytest.mark.parametrize("case, needle", DAMAGED, ids=[c for c, _ in DAMAGED])
def test_damaged_files_name_the_parameter(tmp_path, rng, case, needle):
    path = _damaged(tmp_path, rng, case)
    with pytest.raises(DataFileError) as e:
        read_c3d_analogs(path)
    assert needle in str(e.value), str(e.value)
    assert str(path) in str(e.value)


def test_more_than_255_channels_written_by_ezc3d(tmp_path, rng):
    import ezc3d

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = [f"ch{i}" for i in range(300)]
    c["data"]["points"] = np.zeros((4, 0, 10))
    c["data"]["analogs"] = rng.standard_normal((1, 300, 100))
    c.write(str(tmp_path / "big.c3d"))
    with pytest.raises(DataFileError, match=r"ANALOG:LABELS2>: 300 analog channels, more than 255"):
        read_c3d_analogs(tmp_path / "big.c3d")


# ---------------------------------------------------------------------------------------------
# through `nmsctl run`


def _c3d_setup(tmp_path, rng, labels=("flexor", "ext"), **kw):
    """The minimal set-up with its envelopes replaced by raw EMG in a C3D file."""
    run_xml = setup_in(tmp_path)
    t = np.arange(0, 1.0, 0.001)
    raw = _raw_emg(rng, t, 0.2 + 0.2 * np.sin(2 * np.pi * t) ** 2, 0.1 + 0.3 * np.cos(2 * np.pi * t) ** 2)
    write_c3d(tmp_path / "trial.c3d", np.round(raw * 1000).astype(int), list(labels), scale=[1e-3, 1e-3],
              units=["mV", "mV"], **kw)
    edit(run_xml, '<excitations file="emg.sto" type="envelope">', '<excitations file="trial.c3d" type="raw">')
    return run_xml


def test_run_reads_c3d_emg_and_records_what_it_applied(tmp_path, rng):
    import json

    run_xml = _c3d_setup(tmp_path, rng)
    code, out = invoke("run", run_xml)
    assert code == 0, out
    trial = json.loads((tmp_path / "out" / "metrics.json").read_text())["trials"]["t1"]
    exc = trial["excitations"]
    assert exc["type"] == "raw" and exc["c3d"]["channels"]["flexor"]["stored_unit"] == "mV"
    assert exc["c3d"]["channels"]["flexor"]["volts_per_unit"] == 1e-3
    assert exc["envelope"] == {"band_pass_hz": [30.0, 300.0], "rectification": "full", "low_pass_hz": 6.0,
                               "order": 2, "zero_phase": True}
    assert exc["normalisation"]["method"] == "trial"
    assert set(exc["normalisation"]["channels"]) == {"flexor", "ext"}
    # each channel's own maximum, and the warning that offers the cross-trial option
    assert "normalised to each channel's own maximum in this trial" in out
    assert '<emgNormalisation method="maxOverTrials"/>' in out


def test_several_devices_and_units(tmp_path, rng):
    """EMG in mV beside a force plate in N (one ANALOG group): only a used channel's unit matters."""
    run_xml = setup_in(tmp_path)
    t = np.arange(0, 1.0, 0.001)
    raw = _raw_emg(rng, t, 0.2 + 0.2 * np.sin(2 * np.pi * t) ** 2, 0.1 + 0.3 * np.cos(2 * np.pi * t) ** 2)
    force = 700 + 50 * rng.standard_normal((1, t.size))
    write_c3d(tmp_path / "trial.c3d", np.vstack([raw * 1000, force]), ["Amp.flexor", "Amp.ext", "FP1.Fz"],
              integer=False, units=["mV", "mV", "N"])
    edit(run_xml, '<excitations file="emg.sto" type="envelope">', '<excitations file="trial.c3d" type="raw">'
         '<mtu name="flexor"><channel>Amp.flexor</channel></mtu>')
    edit(run_xml, '<channel weight="1">ext</channel>', '<channel weight="1">Amp.ext</channel>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0 and "not a voltage" not in out, out
    edit(run_xml, '<channel weight="1">Amp.ext</channel>', '<channel weight="1">FP1.Fz</channel>')
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out
    assert "channel(s) 'FP1.Fz' of trial.c3d have ANALOG:UNITS 'N', not a voltage" in out


def test_run_c3d_label_typo_gets_did_you_mean(tmp_path, rng):
    run_xml = _c3d_setup(tmp_path, rng, labels=("flexor", "Ext"))
    error_text(*invoke("run", run_xml, "--check"), "trial.c3d: column 'ext': MTU 'extensor' mapped to channel 'ext', "
               "which trial.c3d does not have; did you mean 'Ext'?")


def test_run_nan_samples_in_a_used_channel(tmp_path, rng):
    run_xml = _c3d_setup(tmp_path, rng)
    a = read_c3d_analogs(tmp_path / "trial.c3d").table.data.T
    a[1, 400:410] = np.nan
    write_c3d(tmp_path / "trial.c3d", a * 1000, ["flexor", "ext"], integer=False, units=["mV", "mV"])
    error_text(*invoke("run", run_xml, "--check"), "trial.c3d: column 'ext': 10 of 1000 raw EMG samples are NaN or "
               "infinite (the first at 0.4 s)")
    # NaN in a channel the trial does not use is fine
    write_c3d(tmp_path / "trial.c3d", np.vstack([a, a[1:]]) * 1000, ["flexor", "ext_ok", "ext"], integer=False)
    edit(run_xml, "<channel weight=\"1\">ext</channel>", "<channel weight=\"1\">ext_ok</channel>")
    b = read_c3d_analogs(tmp_path / "trial.c3d").table.data.T
    b[1] = b[0]
    write_c3d(tmp_path / "trial.c3d", b * 1000, ["flexor", "ext_ok", "ext"], integer=False)
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out


def test_run_damaged_c3d_is_exit_2(tmp_path, rng):
    run_xml = _c3d_setup(tmp_path, rng)
    data = (tmp_path / "trial.c3d").read_bytes()
    (tmp_path / "trial.c3d").write_bytes(data[:-100])
    error_text(*invoke("run", run_xml, "--check"), "trial.c3d: <POINT:DATA_START>: truncated")


def test_cycle_starts_from_c3d_events(tmp_path, rng):
    from nmsctl.report.data import cycle_starts_from_setup

    run_xml = _c3d_setup(tmp_path, rng, events=[("Right", "Foot Strike", 0.2), ("Right", "Foot Strike", 0.6),
                                                 ("Left", "Foot Strike", 0.4)])
    edit(run_xml, '<timeRange start="0.1" end="0.9"/>',
         '<timeRange start="0.1" end="0.9"/><cycleStarts event="Foot Strike" context="Right"/>')
    assert cycle_starts_from_setup(run_xml)["t1"] == pytest.approx([0.2, 0.6], abs=1e-6)
    code, out = invoke("run", run_xml, "--check")
    assert code == 0, out
    edit(run_xml, 'context="Right"', 'context="Rihgt"')
    from nmsctl.errors import InputError

    with pytest.raises(InputError, match=r"no event 'Foot Strike' of context 'Rihgt' \(asked for in run.xml line "
                                         r"\d+\).*did you mean 'Right'"):
        cycle_starts_from_setup(run_xml)


# ---------------------------------------------------------------------------------------------
# the real Vicon Nexus file


@pytest.fixture(scope="module")
def crosscheck_tool():
    spec = importlib.util.spec_from_file_location("c3d_crosscheck", REPO / "studies" / "c3d_crosscheck.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.requires_data
def test_real_nexus_c3d_equals_nexus_csv_export(crosscheck_tool):
    """Every one of the 38 analog channels equals Nexus' CSV export to the export's printed precision.

    Nexus prints 6 significant digits (fewer for small values) and rounds twice (e.g. 7.274996e-05
    is printed 7.28E-05: 7.27500e-05 first), so a difference may exceed half a unit of the last
    printed digit by a hair: at most 1 % of it here.
    """
    shared_path("c3d-delsys-pyomeca", "markers_analogs.c3d")
    res = crosscheck_tool.crosscheck()
    assert res["matched_columns"] == res["export_columns"] == 38
    assert res["n_samples"] == res["n_export_rows"] == 11600
    assert res["max_time_difference_s"] < 1e-9
    for label, c in res["channels"].items():
        assert c["max_diff_over_rounding"] <= 1.01, (label, c)
        assert c["stored_unit"] == "V"
    # the table of docs/lab-data.md is this one
    doc = (REPO / "docs" / "lab-data.md").read_text()
    for row in crosscheck_tool.markdown(res).splitlines()[2:]:
        assert row in doc, row
    assert re.search(r"38 analog channels", doc)
