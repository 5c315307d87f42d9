"""Plausible muscles (issue 22): the plausibility report against an independent computation, its
warnings, the tendon slack length as a shift in optimal fibre lengths, holding the parameters the
identifiability report flags, and all of it end to end through ``nmsctl calibrate``."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.calibration import plausibility as pl
from nmsctl.calibration.parameters import ParameterSpace, ParameterSpec
from nmsctl.cli.main import cli
from nmsctl.mtu.curves import CurveSet
from nmsctl.setup.model_xml import read_model

CAL = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>elastic</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="150" polishEvaluations="0"/></optimizer>
  <step name="s1"{step_attr}>
    <dofs>knee</dofs>
    {parameters}
  </step>
  <trial name="a">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.0" end="0.9"/>
  </trial>
</nmsctlCalibration>
"""
STRENGTH = '<parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>'


def _cal(tmp_path, parameters=STRENGTH, step_attr=""):
    write_minimal(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.format(parameters=parameters, step_attr=step_attr))
    return tmp_path / "cal.xml"


def test_mtu_figures_equal_an_independent_computation(tmp_path, rng):
    write_minimal(tmp_path)
    model = read_model(tmp_path / "model.xml")
    model = model.subset(["knee"])
    curves = CurveSet.ceinms_default()
    names = model.mtu_names
    n = 400
    outs = []
    for _ in range(2):  # two "trials"
        lm = np.column_stack([np.linspace(0.55, 1.15, n), 1.0 + 0.45 * rng.random(n)])
        outs.append({"norm_fibre_length": lm, "activation": rng.random((n, 2)),
                     "active_force": 300 * rng.random((n, 2)), "tendon_strain": 0.03 * rng.random((n, 2))})
    rows = pl.mtu_figures(outs, model, names, curves)
    f_iso = np.array([m.max_isometric_force * m.strength_coefficient for m in model.mtus])
    lm = np.vstack([o["norm_fibre_length"] for o in outs])
    fa = np.vstack([o["active_force"] for o in outs])
    act = np.vstack([o["activation"] for o in outs])
    for j, row in enumerate(rows):
        fp = np.array([float(curves.passive_force_length(np.array([x]))[0]) for x in lm[:, j]]) * f_iso[j]
        fp = np.maximum(fp, 0)
        k = int(np.argmax(fp))
        assert row["mtu"] == names[j]
        # the 1st percentile by linear interpolation between order statistics (numpy's default)
        srt, pos = np.sort(lm[:, j]), 0.01 * (lm.shape[0] - 1)
        lo_i = int(np.floor(pos))
        assert row["fibre_length_p01"] == pytest.approx(srt[lo_i] + (pos - lo_i) * (srt[lo_i + 1] - srt[lo_i]))
        assert row["fibre_length_p99"] == pytest.approx(np.percentile(lm[:, j], 99))
        assert row["fibre_length_min"] == lm[:, j].min() and row["fibre_length_max"] == lm[:, j].max()
        assert row["passive_peak_n"] == pytest.approx(fp.max(), rel=1e-9)
        assert row["passive_peak_share"] == pytest.approx(fp.max() / f_iso[j], rel=1e-9)
        assert row["activation_at_passive_peak"] == act[k, j]
        assert row["passive_share"] == pytest.approx(fp.sum() / (fa[:, j] + fp).sum(), rel=1e-9)
    # the extensor's fibres reach 1.45 l0 (CEINMS' passive curve: ~0.8 F_iso there): long and passive
    w = pl.warnings_for(rows, [], 2)
    assert any(x.startswith("fibre operating range: 1 of 2 MTUs have fibres above 1.4 l0") and "worst extensor" in x
               for x in w), w
    assert any(x.startswith("passive force: 1 of 2 MTUs") and "worst extensor" in x for x in w), w
    assert any(x.startswith("fibre operating range: 1 of 2 MTUs have fibres below 0.6 l0") and "worst flexor" in x
               for x in w), w


def test_warnings_count_and_name_the_worst():
    def row(name, lo, hi, passive=0.0, share=0.1):
        return {"mtu": name, "fibre_length_p01": lo, "fibre_length_p99": hi, "fibre_length_min": lo,
                "fibre_length_max": hi, "passive_peak_share": passive, "passive_peak_n": 1000 * passive,
                "activation_at_passive_peak": 0.1, "passive_share": share, "peak_force_share": 0.5,
                "tendon_strain_max": 0.02}

    inside = [row("a", 0.7, 1.2), row("b", 0.61, 1.39, passive=0.19, share=0.49)]
    assert pl.warnings_for(inside, [], 10) == []
    rows = inside + [row("c", 0.5, 1.0), row("d", 0.55, 1.1), row("e", 0.9, 1.5, passive=0.6, share=0.9)]
    w = pl.warnings_for(rows, [{"parameter": "c1[a]", "value": -0.05}], 10)
    assert w[0].startswith("fibre operating range: 2 of 5 MTUs have fibres below 0.6 l0") and "worst c 0.50-1.00" in w[0]
    assert w[1].startswith("fibre operating range: 1 of 5 MTUs have fibres above 1.4 l0") and "worst e" in w[1]
    assert w[2].startswith("passive force: 1 of 5 MTUs") and "worst e 600 N (0.60 F_iso) at activation 0.10" in w[2]
    assert w[3].startswith("passive share: 1 of 5 MTUs") and "worst e 90%" in w[3]
    assert w[4].startswith("parameters at a bound: 1 of 10 (c1[a] -0.05")


def test_tendon_strain_at_fmax_of_the_curve_sets():
    assert pl.tendon_strain_at_fmax(CurveSet.ceinms_default()) == pytest.approx(0.0322, abs=2e-4)
    assert pl.tendon_strain_at_fmax(CurveSet.named("thelen2003")) == pytest.approx(0.04, abs=1e-4)


def test_tendon_slack_shift_in_optimal_fibre_lengths(tmp_path):
    write_minimal(tmp_path)
    model = read_model(tmp_path / "model.xml").subset(["knee"])
    spec = ParameterSpec("tendonSlackLength", "single", -0.1, 0.1, mode="fibre_lengths")
    space = ParameterSpace(model, [spec])
    assert np.allclose(space.start(), 0.5)  # a shift of 0 starts mid-range
    z = np.array([[0.0, 1.0], [0.75, 0.25]])
    lts = space.arrays(z)["tendon_slack_length"]
    base = np.array([m.tendon_slack_length for m in model.mtus])
    l0 = np.array([m.optimal_fibre_length for m in model.mtus])
    shift = -0.1 + 0.2 * z
    np.testing.assert_allclose(lts, base[None] + shift * l0[None], rtol=0, atol=1e-15)
    table = space.table(z[1])
    assert [r["mode"] for r in table] == ["fibre_lengths"] * 2 and table[0]["value"] == pytest.approx(0.05)
    # a shift never takes more than half of a tendon slack length: the flexor's l_ts / l0 is 2,
    # so its range [-2, 2] becomes [-1, 1]; the extensor's (2.75) [-1.375, 1.375]
    wide = ParameterSpace(model, [ParameterSpec("tendonSlackLength", "single", -2.0, 2.0, mode="fibre_lengths")])
    np.testing.assert_allclose(wide.lower, -0.5 * base / l0)
    np.testing.assert_allclose(wide.upper, 0.5 * base / l0)
    lts = wide.arrays(np.array([[0.0, 1.0]]))["tendon_slack_length"][0]
    np.testing.assert_allclose(lts, [0.5 * base[0], 1.5 * base[1]])
    # held components keep the model's values and leave the vector
    held = ParameterSpace(model, [spec], held=["tendonSlackLength[flexor]"])
    assert held.labels == ["tendonSlackLength[extensor]"]
    lts = held.arrays(np.array([[1.0]]))["tendon_slack_length"][0]
    assert lts[0] == base[0] and lts[1] == pytest.approx(base[1] + 0.1 * l0[1])


@pytest.mark.parametrize("parameter, message", [
    ('<parameter name="c1"><fibreLengths lo="-0.1" hi="0.1"/></parameter>', "is for tendonSlackLength only"),
    ('<parameter name="tendonSlackLength"><fibreLengths lo="0.1" hi="-0.1"/></parameter>', "must be below hi"),
    ('<parameter name="tendonSlackLength"><fibreLengths lo="-0.1" hi="0.1"/><relative lo="0.9" hi="1.1"/></parameter>',
     "give exactly one range"),
])
def test_bad_fibre_length_ranges_are_exit_2_naming_the_line(tmp_path, parameter, message):
    cal = _cal(tmp_path, parameter)
    r = CliRunner().invoke(cli, ["calibrate", str(cal)])
    assert r.exit_code == 2, r.output
    assert message in r.output and "cal.xml:" in r.output, r.output
    assert "Traceback" not in r.output


def test_calibrate_reports_plausibility_and_shifts_tendon_slack_in_l0(tmp_path):
    cal = _cal(tmp_path, STRENGTH + '<parameter name="tendonSlackLength"><fibreLengths lo="-0.05" hi="0.05"/></parameter>')
    r = CliRunner().invoke(cli, ["calibrate", str(cal)])
    assert r.exit_code == 0, r.output
    assert "plausibility over the calibration trials (2 MTUs" in r.output
    report = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    p = report["plausibility"]
    assert [row["mtu"] for row in p["mtus"]] == ["flexor", "extensor"]
    assert p["limits"]["fibre_warn_band"] == [0.6, 1.4] and p["n_parameters"] == 4
    for w in p["warnings"]:
        assert f"warning: {w}" in r.output
    # the calibrated model's tendon slack lengths: the model's plus the shift times l0
    from nmsctl.setup.model_xml import read_model as rm

    cal_model = rm(tmp_path / "cal" / "calibrated_model.xml")
    start = rm(tmp_path / "model.xml")
    for row in report["steps"][0]["parameters"]:
        if row["name"] == "tendonSlackLength":
            m = row["mtus"][0]
            a, b = next(u for u in start.mtus if u.name == m), next(u for u in cal_model.mtus if u.name == m)
            assert b.tendon_slack_length == pytest.approx(a.tendon_slack_length + row["value"] * a.optimal_fibre_length)
    from nmsctl.report.build import plausibility_table

    html = plausibility_table(p)
    assert "plausibility of the calibrated muscles" in html and html.count("<tr>") == 3


def test_unidentifiable_parameters_are_held_and_the_rest_refitted(tmp_path):
    """Strength and maximal isometric force scale the force identically: the first fit's report
    flags both, the refit holds them at the model's values and still calibrates the shape factor."""
    params = (STRENGTH.replace('sharing="single"', 'sharing="global"')
              + '<parameter name="maxIsometricForce" sharing="global"><relative lo="0.5" hi="2"/></parameter>'
              + '<parameter name="shapeFactor" sharing="single"><absolute lo="-2.5" hi="-0.1"/></parameter>')
    cal = _cal(tmp_path, params, ' unidentifiable="hold"')
    r = CliRunner().invoke(cli, ["calibrate", str(cal)])
    assert r.exit_code == 0, r.output
    step = json.loads((tmp_path / "cal" / "calibration.json").read_text())["steps"][0]
    assert sorted(step["held"]) == ["maxIsometricForce", "strengthCoefficient"]
    assert [p["parameter"] for p in step["parameters"]] == ["shapeFactor[flexor]", "shapeFactor[extensor]"]
    model = read_model(tmp_path / "cal" / "calibrated_model.xml")
    start = read_model(tmp_path / "model.xml")
    for a, b in zip(start.mtus, model.mtus):
        assert b.strength_coefficient == a.strength_coefficient and b.max_isometric_force == a.max_isometric_force
    assert any(b.shape_factor != a.shape_factor for a, b in zip(start.mtus, model.mtus))
    assert step["objective"] <= step["objective_start"]
    # without hold, both stay free (and are reported as not identifiable)
    cal = _cal(tmp_path, params)
    r = CliRunner().invoke(cli, ["calibrate", str(cal)])
    step = json.loads((tmp_path / "cal" / "calibration.json").read_text())["steps"][0]
    assert step["held"] == [] and len(step["parameters"]) == 4
    assert {"strengthCoefficient", "maxIsometricForce"} <= set(step["identifiability"]["not_identifiable"])
