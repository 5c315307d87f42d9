"""<emgNormalisation> tried as an adversary would: unit mistakes, typos, damaged MVC recordings.

A divisor a thousand times too large (an MVC table in mV for a trial in V, a value given in mV)
leaves every excitation near zero: a silent wrong result unless it is said loudly. A setting that
names no channel of the setup is a typo, not a no-op. A problem of the setup's normalisation is
reported once, not once per trial.
"""
from __future__ import annotations

import numpy as np

from badinput import error_text, invoke, warning_lines
from minimal import _sto
from test_normalisation import T, _norm, _run, lab  # noqa: F401 -- the fixture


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
