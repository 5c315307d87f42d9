"""EMG normalisation as labs do it (<emgNormalisation>): MVC trials, the maximum over the subject's
trials, given values; the divisors recorded in metrics.json and shown in the report.

The expected divisors are computed here with scipy directly (band-pass, rectification, low-pass,
forward-backward), not with nmsctl's envelope function.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from badinput import edit, error_text, invoke, setup_in, warning_lines
from minimal import _sto
from scipy.signal import butter, sosfiltfilt

from nmsctl.setup.calibrate_xml import read_calibration_setup
from nmsctl.setup.run_xml import read_run_setup

FS = 1000.0
T = np.arange(0, 1.0 + 1e-9, 1 / FS)


def envelope_peak(x, fs=FS, band=(30.0, 300.0), lowpass=6.0, order=2):
    """The largest value of the linear envelope of ``x`` (volts), computed independently."""
    y = x - x.mean()
    y = sosfiltfilt(butter(order, band, btype="bandpass", fs=fs, output="sos"), y)
    env = sosfiltfilt(butter(order, lowpass, btype="lowpass", fs=fs, output="sos"), np.abs(y))
    return float(env.max())


def raw_trial(rng, gain_flexor, gain_ext, t=T):
    """Raw EMG in volts (noise carriers, amplitude-modulated like the minimal trial's envelopes)."""
    flex = gain_flexor * (0.2 + 0.2 * np.sin(2 * np.pi * t) ** 2) * rng.standard_normal(t.size)
    ext = gain_ext * (0.1 + 0.3 * np.cos(2 * np.pi * t) ** 2) * rng.standard_normal(t.size)
    return np.column_stack([flex, ext])


TRIAL2 = """  <trial name="t2">
    <excitations file="emg2.sto" type="raw">
      <mtu name="extensor"><channel weight="1">ext</channel></mtu>
    </excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
    <timeRange start="0.1" end="0.9"/>
  </trial>
"""


@pytest.fixture
def lab(tmp_path, rng):
    """The minimal set-up with two raw-EMG trials: t2's EMG twice t1's (flexor) and 3x (ext)."""
    run_xml = setup_in(tmp_path)
    raw1, raw2 = raw_trial(rng, 1e-3, 1e-3), raw_trial(rng, 2e-3, 3e-3)
    _sto(tmp_path / "emg.sto", "emg", ["flexor", "ext"], T, raw1)
    _sto(tmp_path / "emg2.sto", "emg", ["flexor", "ext"], T, raw2)
    edit(run_xml, '<excitations file="emg.sto" type="envelope">', '<excitations file="emg.sto" type="raw">')
    edit(run_xml, "</nmsctlRun>", TRIAL2 + "</nmsctlRun>")
    # an MVC of the flexor: a burst 5x t1's amplitude
    mvc = np.zeros((T.size, 2))
    burst = (T > 0.3) & (T < 0.7)
    mvc[:, 0] = 1e-3 * np.where(burst, 2.0, 0.05) * rng.standard_normal(T.size)
    mvc[:, 1] = 1e-4 * rng.standard_normal(T.size)
    _sto(tmp_path / "mvc_flexor.sto", "emg", ["flexor", "ext"], T, mvc)
    return {"run": run_xml, "raw1": raw1, "raw2": raw2, "mvc": mvc, "dir": tmp_path}


def _norm(lab, inner, method=None):
    m = f' method="{method}"' if method else ""
    edit(lab["run"], "</nmsctlRun>", f"  <emgNormalisation{m}>{inner}</emgNormalisation>\n</nmsctlRun>")


def _run(lab):
    code, out = invoke("run", lab["run"])
    assert code == 0, out
    metrics = json.loads((lab["dir"] / "out" / "metrics.json").read_text())["trials"]
    return metrics, out


def test_cross_trial_maximum(lab):
    """method="maxOverTrials": each channel divided by its largest envelope over t1 and t2."""
    _norm(lab, "", "maxOverTrials")
    metrics, out = _run(lab)
    for ch, j in (("flexor", 0), ("ext", 1)):
        expected = max(envelope_peak(lab["raw1"][:, j]), envelope_peak(lab["raw2"][:, j]))
        for t in ("t1", "t2"):
            f = metrics[t]["excitations"]["normalisation"]["channels"][ch]
            assert f["divisor"] == pytest.approx(expected, rel=1e-9), (t, ch)
            assert f["unit"] == "as in the file" and f["source"].startswith("maximum over the trials t1, t2")
        # t2 holds the maxima; t1's envelopes peak at about 1/2 (flexor) and 1/3 (ext) of them
        assert metrics["t2"]["excitations"]["normalisation"]["channels"][ch]["trial_peak_over_divisor"] == \
            pytest.approx(1.0)
    assert metrics["t1"]["excitations"]["normalisation"]["channels"]["flexor"]["trial_peak_over_divisor"] == \
        pytest.approx(0.5, abs=0.1)
    assert metrics["t1"]["excitations"]["normalisation"]["channels"]["ext"]["trial_peak_over_divisor"] == \
        pytest.approx(1 / 3, abs=0.07)
    assert metrics["t1"]["excitations"]["normalisation"]["method"] == "maxOverTrials"
    assert "own maximum" not in out


def test_named_trials_and_extra_recordings(lab):
    """<trials> picks the set; <recording> adds a recording of the subject that is not simulated."""
    _norm(lab, '<trials>t1</trials><recording file="mvc_flexor.sto"/>', "maxOverTrials")
    metrics, out = _run(lab)
    f = metrics["t2"]["excitations"]["normalisation"]["channels"]["flexor"]
    assert f["divisor"] == pytest.approx(max(envelope_peak(lab["raw1"][:, 0]), envelope_peak(lab["mvc"][:, 0])))
    assert "t1, mvc_flexor.sto" in f["source"]
    # t2 is not in the set: its extensor (3x t1's, the MVC's extensor is quiet) exceeds the divisor
    assert metrics["t2"]["excitations"]["normalisation"]["channels"]["ext"]["trial_peak_over_divisor"] > 2
    assert "t2: the envelope of 1 channel(s) exceeds its divisor (worst 'ext'" in out


def test_mvc_and_given_value_per_channel(lab):
    """The flexor from its MVC trial, the extensor from a given value (V); the rest by method."""
    _norm(lab, '<mvc file="mvc_flexor.sto"><channel>flexor</channel></mvc><value channel="ext">0.002</value>')
    metrics, out = _run(lab)
    for t in ("t1", "t2"):
        ch = metrics[t]["excitations"]["normalisation"]["channels"]
        assert ch["flexor"]["divisor"] == pytest.approx(envelope_peak(lab["mvc"][:, 0]), rel=1e-9)
        assert ch["flexor"]["source"].startswith("MVC mvc_flexor.sto (maximum at 0.")
        assert ch["ext"]["divisor"] == 0.002
        assert ch["ext"]["source"] == "given in run.xml line 23"
    from nmsctl.io.sto import read_table

    raw = read_table(lab["dir"] / "out" / "t1" / "excitations.sto").data
    # the extensor's excitation is its envelope / 0.002 (t1's envelope peaks near 0.6 mV)
    assert metrics["t1"]["excitations"]["normalisation"]["channels"]["ext"]["trial_peak_over_divisor"] == \
        pytest.approx(envelope_peak(lab["raw1"][:, 1]) / 0.002, rel=1e-9)
    assert raw[:, 1].max() <= metrics["t1"]["excitations"]["normalisation"]["channels"]["ext"][
        "trial_peak_over_divisor"] + 1e-9
    assert "own maximum" not in out


def test_method_mvc_needs_every_used_channel(lab):
    _norm(lab, '<mvc file="mvc_flexor.sto"><channel>flexor</channel></mvc>', "mvc")
    error_text(*invoke("run", lab["run"], "--check"),
               "run.xml:23: <emgNormalisation>: trial 't1' uses channel 'ext', which has no divisor: in no <mvc> "
               "recording (method=\"mvc\")")


def test_report_shows_the_divisors(lab):
    _norm(lab, "", "maxOverTrials")
    _run(lab)
    code, out = invoke("report", lab["run"], "-o", lab["dir"] / "rep")
    assert code == 0, out
    html = (lab["dir"] / "rep" / "out.html").read_text()
    assert "t1: excitations" in html and "method maxOverTrials" in html
    assert "maximum over the trials t1, t2" in html


@pytest.mark.parametrize("inner, method, needle", [
    ("<trials>t1 t11</trials>", "maxOverTrials",
     "<trials>: trial 't11' is not a trial of this setup; did you mean 't1'?"),
    ('<mvc file="mvc_flexor.sto"><channel>flexr</channel></mvc>', None,
     "<mvc>: channel 'flexr' is not in mvc_flexor.sto; did you mean 'flexor'?"),
    ('<mvc file="nope.sto"/>', None, "MVC recording file 'nope.sto' not found"),
    ('<value channel="ext">0</value>', None, "the divisor of channel 'ext' = 0 V is outside (0, inf)"),
    ('<value channel="ext">1</value><value channel="ext">2</value>', None, "channel 'ext' is given a value twice"),
    ("", "mvc", 'method="mvc" names no MVC recording'),
], ids=["trial-typo", "mvc-channel-typo", "mvc-missing", "value-zero", "value-twice", "mvc-none"])
def test_setup_problems(lab, inner, method, needle):
    _norm(lab, inner, method)
    error_text(*invoke("run", lab["run"], "--check"), needle)


def test_one_envelope_pipeline_for_the_set(lab):
    edit(lab["run"], '<excitations file="emg2.sto" type="raw">', '<excitations file="emg2.sto" type="raw" lowPass="8">')
    _norm(lab, "", "maxOverTrials")
    error_text(*invoke("run", lab["run"], "--check"), "<excitations>: trial 't2' computes its envelope with",
               "every raw trial needs the same bandLow, bandHigh, lowPass, order, zeroPhase and rectification")


def test_normalisation_needs_raw_emg(tmp_path):
    run_xml = setup_in(tmp_path)
    edit(run_xml, "</nmsctlRun>", '<emgNormalisation method="maxOverTrials"/></nmsctlRun>')
    error_text(*invoke("run", run_xml, "--check"), "<emgNormalisation>: normalises raw EMG envelopes, but no trial has "
               "<excitations type=\"raw\">")


def test_envelope_pipeline_is_stated_and_written(lab):
    edit(lab["run"], '<excitations file="emg.sto" type="raw">',
         '<excitations file="emg.sto" type="raw" bandLow="20" bandHigh="400" lowPass="5" order="4" '
         'zeroPhase="false" rectification="half">')
    setup = read_run_setup(lab["run"])
    spec = setup.trials[0].excitations
    assert (spec.band_hz, spec.lowpass_hz, spec.order, spec.zero_phase, spec.rectification) == \
        ((20.0, 400.0), 5.0, 4, False, "half")
    metrics, _ = _run(lab)
    assert metrics["t1"]["excitations"]["envelope"] == {"band_pass_hz": [20.0, 400.0], "rectification": "half",
                                                         "low_pass_hz": 5.0, "order": 4, "zero_phase": False}
    assert metrics["t2"]["excitations"]["envelope"]["order"] == 2
    edit(lab["run"], 'order="4"', 'order="12"')
    error_text(*invoke("run", lab["run"], "--check"), "order = 12 is outside [1, 8]")


def test_causal_and_half_wave_envelopes():
    """zero_phase=False filters forward only (the envelope lags); half-wave keeps max(y, 0)."""
    from scipy.signal import sosfilt

    from nmsctl.excitation import emg_envelope

    rng = np.random.default_rng(3)
    x = (T > 0.5) * rng.standard_normal(T.size)
    causal = emg_envelope(x, FS, zero_phase=False, normalise_to=1.0)
    y = sosfilt(butter(2, (30, 300), btype="bandpass", fs=FS, output="sos"), x - x.mean())
    expected = sosfilt(butter(2, 6.0, btype="lowpass", fs=FS, output="sos"), np.abs(y))
    np.testing.assert_allclose(causal, expected, rtol=1e-12, atol=1e-15)
    half = emg_envelope(x, FS, rectification="half", normalise_to=1.0)
    y = sosfiltfilt(butter(2, (30, 300), btype="bandpass", fs=FS, output="sos"), x - x.mean())
    np.testing.assert_allclose(half, sosfiltfilt(butter(2, 6.0, btype="lowpass", fs=FS, output="sos"),
                                                 np.maximum(y, 0)), rtol=1e-12, atol=1e-15)
    with pytest.raises(ValueError, match="rectification"):
        emg_envelope(x, FS, rectification="square")


CAL = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="60" polishEvaluations="0"/></optimizer>
  <step name="s"><dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="global"><absolute lo="0.5" hi="2"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto" type="raw"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/>
  </trial>
  <validation>
    <trial name="t2">
      <excitations file="emg2.sto" type="raw"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
      <jointAngles file="ik.mot"/><jointMoments file="id.sto"/>
    </trial>
  </validation>
  <emgNormalisation method="maxOverTrials"/>
  {policy}
</nmsctlCalibration>
"""


def test_calibration_takes_the_maximum_over_calibration_and_validation_trials(lab):
    """A calibration normalises its calibration and held-out trials alike (the subject's session);
    the divisors are computed once and shared by both.
    """
    (lab["dir"] / "cal.xml").write_text(CAL.format(policy=""))
    setup = read_calibration_setup(lab["dir"] / "cal.xml")
    assert [n for n, _, _ in setup.normalisation.recordings] == ["t1", "t2"]
    assert setup.run_setup().normalisation is setup.normalisation
    code, out = invoke("calibrate", lab["dir"] / "cal.xml")
    assert code == 0, out
    (lab["dir"] / "cal.xml").write_text(CAL.format(policy='<unmappedMTUs policy="synthesise"/>'))
    error_text(*invoke("calibrate", lab["dir"] / "cal.xml"), "<unmappedMTUs>: policy=\"synthesise\" needs a "
               "closed-loop <mode>, and a calibration runs the model open loop")


# ------------------------------------------------------------
# <emgNormalisation> tried as an adversary would: unit mistakes, typos, damaged MVC recordings.

def test_a_divisor_far_above_the_trial_is_a_loud_warning(lab):  # noqa: F811
    """An MVC table in mV for a trial in V: every trial peaks at ~1/1000 of its divisor."""
    _sto(lab["dir"] / "mvc_mV.sto", "emg", ["flexor", "ext"], T, lab["mvc"] * 1000)
    _norm(lab, '<mvc file="mvc_mV.sto"/>')
    metrics, out = _run(lab)
    ratios = {ch: f["trial_peak_over_divisor"] for ch, f in metrics["t1"]["excitations"]["normalisation"][
        "channels"].items()}
    worst = min(ratios, key=ratios.get)
    lines = [w for w in warning_lines(out) if w.startswith("warning: t1: the envelope of")]
    assert lines, out
    assert "2 channel(s) peak below 1% of their divisor" in lines[0], lines
    assert f"worst '{worst}': {ratios[worst]:.3g} x its divisor" in lines[0], lines
    assert "mV" in lines[0] and "<value>" in lines[0], lines


def test_a_value_given_in_millivolts_is_a_loud_warning(lab):  # noqa: F811
    _norm(lab, '<value channel="ext">0.71</value>')
    _, out = _run(lab)
    assert any("1 channel(s) peak below 1% of their divisor (worst 'ext'" in w for w in warning_lines(out)), out


def test_a_value_for_a_channel_no_trial_has_is_an_error(lab):  # noqa: F811
    _norm(lab, '<value channel="exx">0.002</value>')
    error_text(*invoke("run", lab["run"], "--check"),
               "<value>: channel 'exx' is in no raw EMG file of this setup's trials; did you mean 'ext'?")


def test_a_damaged_mvc_recording_is_reported_once(lab):  # noqa: F811
    """Two trials share the divisors: the MVC file's problem is one problem, not one per trial."""
    flat = lab["mvc"].copy()
    flat[:, 1] = 0.0
    _sto(lab["dir"] / "mvc_flat.sto", "emg", ["flexor", "ext"], T, flat)
    _norm(lab, '<mvc file="mvc_flat.sto"><channel>ext</channel></mvc>')
    out = error_text(*invoke("run", lab["run"], "--check"), "the MVC recording's channel 'ext' has no envelope maximum")
    assert out.count("has no envelope maximum") == 1, out
    nan = lab["mvc"].copy()
    nan[5, 1] = np.nan
    _sto(lab["dir"] / "mvc_nan.sto", "emg", ["flexor", "ext"], T, nan)
    text = lab["run"].read_text().replace("mvc_flat.sto", "mvc_nan.sto")
    lab["run"].write_text(text)
    out = error_text(*invoke("run", lab["run"], "--check"), "NaN value in row 6")
    assert out.count("NaN value in row 6") == 1, out
