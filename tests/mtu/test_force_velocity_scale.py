"""<forceVelocityScale>: the model's force-velocity curve pulled toward 1 before calibration."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from minimal import write_minimal

from nmsctl.cli.main import cli
from nmsctl.mtu.curves import CurveSet
from nmsctl.pipeline import curve_set
from nmsctl.setup.model_xml import read_model

CAL = """<?xml version="1.0" encoding="UTF-8"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <forceVelocityScale>{kappa}</forceVelocityScale>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="60" polishEvaluations="0"/></optimizer>
  <step name="s1">
    <dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>
  </step>
  <trial name="a">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.0" end="0.5"/>
  </trial>
</nmsctlCalibration>
"""


@pytest.fixture
def tiny(tmp_path):
    write_minimal(tmp_path)
    return tmp_path


@pytest.mark.parametrize("kappa", [0.0, 0.3, 0.5, 1.0])
def test_scaled_curve_is_one_plus_kappa_times_the_deviation(tiny, rng, kappa):
    model = read_model(tiny / "model.xml")  # CEINMS' default curves (no point lists in the file)
    scaled = model.with_force_velocity_scale(kappa)
    v = rng.uniform(-1.2, 1.2, 500)
    fv = CurveSet.ceinms_default().force_velocity
    got = curve_set(scaled).force_velocity(v)
    assert np.allclose(got, 1.0 + kappa * (fv(v) - 1.0), rtol=0, atol=1e-12)
    assert np.allclose(curve_set(scaled).force_velocity.derivative(v), kappa * fv.derivative(v), rtol=0, atol=1e-10)
    # the other curves and the MTUs are untouched; twice is the product
    assert curve_set(scaled).active_force_length == curve_set(model).active_force_length
    assert scaled.mtus == model.mtus
    twice = scaled.with_force_velocity_scale(0.5)
    assert twice.provenance["forceVelocityScale"] == f"{0.5 * kappa:g}"
    assert np.allclose(curve_set(twice).force_velocity(v), 1.0 + 0.5 * kappa * (fv(v) - 1.0), atol=1e-12)


def test_refused_outside_unit_interval(tiny):
    model = read_model(tiny / "model.xml")
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(ValueError, match="must be in"):
            model.with_force_velocity_scale(bad)
        with pytest.raises(ValueError, match="must be in"):
            replace(model, curve_set="thelen2003").with_force_velocity_scale(bad)


@pytest.mark.parametrize("name", ["thelen2003", "deGrooteFregly2016"])
def test_analytic_sets_take_the_scale_as_a_curve_parameter(tiny, rng, name):
    """OpenSim's curve sets: the published force-velocity formula scaled and tabulated like the
    original (its table is kappa * table + 1 - kappa), the other curves the same bits."""
    from nmsctl.mtu.curves import analytic_curves

    model = replace(read_model(tiny / "model.xml"), curve_set=name)
    scaled = model.with_force_velocity_scale(0.5)
    assert scaled.curve_parameters == {"forceVelocityScale": 0.5} and scaled.curves == {}
    assert scaled.provenance["forceVelocityScale"] == "0.5"
    v = rng.uniform(-1.2, 1.2, 2000)
    full, half = curve_set(model), curve_set(scaled)
    assert np.allclose(half.force_velocity(v), 1.0 + 0.5 * (full.force_velocity(v) - 1.0), rtol=0, atol=1e-13)
    assert np.allclose(half.force_velocity.derivative(v), 0.5 * full.force_velocity.derivative(v), rtol=0, atol=1e-12)
    exact = analytic_curves(name, forceVelocityScale=0.5)
    assert np.allclose(exact.value("force_velocity", v), 1.0 + 0.5 * (analytic_curves(name).value("force_velocity", v) - 1.0))
    for c in ("active_force_length", "passive_force_length", "tendon_force_strain"):
        assert np.array_equal(getattr(half, c).table, getattr(full, c).table), c
    # kappa 1 is the published set itself; twice multiplies
    assert np.array_equal(curve_set(replace(model, curve_parameters={"forceVelocityScale": 1.0})).force_velocity.table,
                          full.force_velocity.table)
    twice = scaled.with_force_velocity_scale(0.5)
    assert twice.curve_parameters["forceVelocityScale"] == 0.25 and twice.provenance["forceVelocityScale"] == "0.25"


def test_calibrate_applies_it_and_writes_the_scaled_curve(tiny):
    (tiny / "cal.xml").write_text(CAL.format(kappa="0.5"))
    r = CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")])
    assert r.exit_code == 0, r.output
    report = json.loads((tiny / "cal" / "calibration.json").read_text())
    assert report["force_velocity_scale"] == 0.5
    written = read_model(tiny / "cal" / "calibrated_model.xml")
    x, y = written.curves["forceVelocity"]
    fv = CurveSet.ceinms_default().force_velocity
    assert np.allclose(x, fv.x) and np.allclose(y, 1.0 + 0.5 * (fv.y - 1.0), rtol=0, atol=1e-12)
    assert "forceVelocityScale" in (tiny / "cal" / "calibrated_model.xml").read_text()


@pytest.mark.parametrize("kappa, message", [
    ("1.5", "forceVelocityScale = 1.5 is outside [0, 1]"),
    ("-0.2", "forceVelocityScale = -0.2 is outside [0, 1]"),
    ("nan", "give a finite number"),
    ("0,5", "use a point as the decimal separator"),
    ("half", "is not a number"),
    ("inf", "give a finite number"),
    ("1e400", "give a finite number"),
    ("", "is not a number"),
    ("50", "forceVelocityScale = 50 is outside [0, 1]"),  # a percentage for a fraction
])
def test_bad_scale_is_exit_2_with_the_line(tiny, kappa, message):
    (tiny / "cal.xml").write_text(CAL.format(kappa=kappa))
    r = CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")])
    assert r.exit_code == 2, r.output
    assert message in r.output and "cal.xml:5" in r.output and "Traceback" not in r.output
    assert not (tiny / "cal").exists()


def test_analytic_curve_set_calibrates_and_runs_with_the_scale(tiny):
    m = (tiny / "model.xml").read_text().replace("<defaults>", "<defaults>\n    <curveSet>thelen2003</curveSet>")
    (tiny / "model.xml").write_text(m)
    (tiny / "cal.xml").write_text(CAL.format(kappa="0.5"))
    r = CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")])
    assert r.exit_code == 0, r.output
    written = read_model(tiny / "cal" / "calibrated_model.xml")
    assert written.curve_set == "thelen2003" and written.curve_parameters == {"forceVelocityScale": 0.5}
    assert "<forceVelocityScale>0.5</forceVelocityScale>" in (tiny / "cal" / "calibrated_model.xml").read_text()
    run = (tiny / "run.xml").read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
    (tiny / "run2.xml").write_text(run)
    r = CliRunner().invoke(cli, ["run", str(tiny / "run2.xml")])
    assert r.exit_code == 0, r.output


@pytest.mark.parametrize("value, message", [("1.5", "forceVelocityScale = 1.5 must be in [0, 1]"),
                                            ("-1", "forceVelocityScale = -1 must be in [0, 1]"),
                                            ("50", "forceVelocityScale = 50 must be in [0, 1]"),  # a percentage
                                            ("nan", "content 'nan' is not a number"),
                                            ("inf", "content 'inf' is not a number"),
                                            ("", "content '' is not a number"),
                                            ("0,5", "content '0,5' is not a number"),
                                            ("1e400", "value is '1e400'; give a finite number")])
def test_model_file_scale_outside_unit_interval_is_exit_2(tiny, value, message):
    m = (tiny / "model.xml").read_text().replace(
        "<defaults>", "<defaults>\n    <curveSet>thelen2003</curveSet>\n    <curveParameters><forceVelocityScale>"
        f"{value}</forceVelocityScale></curveParameters>")
    (tiny / "model.xml").write_text(m)
    r = CliRunner().invoke(cli, ["run", str(tiny / "run.xml")])
    assert r.exit_code == 2, r.output
    assert "model.xml:" in r.output and message in r.output and "Traceback" not in r.output


@pytest.mark.parametrize("fmt", ["nmsctl", "ceinms"])
def test_written_model_reads_back_with_its_scale_and_scaling_again_compounds(tiny, tmp_path, fmt):
    """A calibrated model scaled again (e.g. re-calibrated with the element) records the product of
    the scales in its provenance in both formats: the CEINMS writer's provenance comments are read back."""
    from nmsctl.setup.model_xml import model_to_ceinms_xml, model_to_xml

    scaled = read_model(tiny / "model.xml").with_force_velocity_scale(0.5)
    path = tmp_path / f"written_{fmt}.xml"
    path.write_bytes((model_to_ceinms_xml if fmt == "ceinms" else model_to_xml)(scaled, {"calibrated_by": "nmsctl"}))
    back = read_model(path)
    assert back.source_format == fmt
    assert np.array_equal(back.curves["forceVelocity"][1], scaled.curves["forceVelocity"][1])
    assert back.provenance["forceVelocityScale"] == "0.5" and back.provenance["calibrated_by"] == "nmsctl"
    again = back.with_force_velocity_scale(0.5)
    fv = CurveSet.ceinms_default().force_velocity
    assert np.allclose(again.curves["forceVelocity"][1], 1.0 + 0.25 * (fv.y - 1.0), rtol=0, atol=1e-12)
    assert again.provenance["forceVelocityScale"] == "0.25"


def test_ceinms_subject_not_written_by_nmsctl_has_no_provenance(tmp_path):
    (tmp_path / "s.xml").write_text(
        "<subject><!-- forceVelocityScale: 0.5 --><mtuDefault><emDelay>0.01</emDelay></mtuDefault><mtuSet><mtu>"
        "<name>m</name><c1>-0.5</c1><c2>-0.5</c2><shapeFactor>-1</shapeFactor><optimalFibreLength>0.1</optimalFibreLength>"
        "<pennationAngle>0</pennationAngle><tendonSlackLength>0.2</tendonSlackLength>"
        "<maxIsometricForce>1000</maxIsometricForce><strengthCoefficient>1</strengthCoefficient></mtu></mtuSet>"
        "<dofSet><dof><name>knee</name><mtuNameSet>m</mtuNameSet></dof></dofSet></subject>")
    assert read_model(tmp_path / "s.xml").provenance == {}


def test_point_override_of_an_analytic_set_is_scaled(tiny, rng):
    """An analytic curve set whose force-velocity curve the model gives as points: those points are
    scaled, the analytic set's other curves stay."""
    v = np.linspace(-1.0, 1.0, 41)
    model = replace(read_model(tiny / "model.xml"), curve_set="thelen2003",
                    curves={"forceVelocity": (v, 1.0 + 0.8 * v)})
    scaled = model.with_force_velocity_scale(0.25)
    u = rng.uniform(-1.0, 1.0, 200)
    assert np.allclose(curve_set(scaled).force_velocity(u), 1.0 + 0.2 * u, rtol=0, atol=1e-12)
    assert curve_set(scaled).active_force_length == curve_set(model).active_force_length


def test_kappa_one_is_the_model_bit_for_bit_and_zero_is_exactly_flat():
    """1 + kappa (y - 1) rounds: 1 + (0.08 - 1) is 0.07999999999999996, which moved a
    leave-one-trial-out R² by 0.008 when the round-6 default was rebuilt with kappa 1."""
    from nmsctl.model import Model

    y = np.array([0, 0, 0.08, 0.2, 0.55, 1, 1.4, 1.6, 1.7, 1.75, 1.75])
    x = np.array([-10, -1, -0.6, -0.3, -0.1, 0, 0.1, 0.3, 0.6, 0.8, 10.0])
    model = Model(name="m", mtus=[], dofs=[], curves={"forceVelocity": (x, y)})
    assert np.array_equal(model.with_force_velocity_scale(1.0).curves["forceVelocity"][1], y)
    assert np.array_equal(model.with_force_velocity_scale(0.0).curves["forceVelocity"][1], np.ones_like(y))


@pytest.mark.parametrize("earlier", ["half", "2", "nan"])
def test_model_with_a_bad_earlier_scale_in_its_provenance_is_exit_2_naming_it(tiny, earlier):
    m = (tiny / "model.xml").read_text()
    assert "<provenance>" not in m
    m = m.replace("<defaults>", f'<provenance><item key="forceVelocityScale">{earlier}</item></provenance>\n  <defaults>', 1)
    (tiny / "model.xml").write_text(m)
    (tiny / "cal.xml").write_text(CAL.format(kappa="0.5"))
    r = CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")])
    assert r.exit_code == 2, r.output
    assert "cal.xml:5" in r.output and f"provenance item forceVelocityScale is '{earlier}'" in r.output
    assert "model.xml" in r.output and "use a model with point curves" not in r.output
    assert not (tiny / "cal").exists()


def test_kappa_one_is_the_model_for_any_curve_set(tiny):
    model = read_model(tiny / "model.xml")
    analytic = replace(model, curve_set="thelen2003")
    assert analytic.with_force_velocity_scale(1.0) is analytic and model.with_force_velocity_scale(1) is model


def test_scaling_a_scaled_model_again_is_a_warning(tiny):
    """Calibrating the calibrated model with the element again multiplies the scales: said."""
    (tiny / "cal.xml").write_text(CAL.format(kappa="0.5"))
    assert CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")]).exit_code == 0
    again = CAL.format(kappa="0.5").replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
    (tiny / "again.xml").write_text(again.replace("<resultsDirectory>cal</resultsDirectory>",
                                                  "<resultsDirectory>cal2</resultsDirectory>"))
    r = CliRunner().invoke(cli, ["calibrate", str(tiny / "again.xml")])
    assert r.exit_code == 0, r.output
    assert "again.xml:5: forceVelocityScale: the model's curve is scaled already (forceVelocityScale 0.5" in r.output
    report = json.loads((tiny / "cal2" / "calibration.json").read_text())
    assert report["warnings"] and report["force_velocity_scale"] == 0.5
    assert report["model_force_velocity_scale"] == 0.25  # what the calibrated model's curve carries
    assert read_model(tiny / "cal2" / "calibrated_model.xml").provenance["forceVelocityScale"] == "0.25"
    # a first scaling says nothing
    assert "scaled already" not in CliRunner().invoke(cli, ["calibrate", str(tiny / "cal.xml")]).output


def test_scaling_an_analytic_model_with_a_scale_in_its_curve_parameters_is_a_warning(tiny):
    """An analytic set's earlier scale lives in <curveParameters> (a hand-written model or one
    written without provenance has no provenance item): the scales multiply, which must be said
    as for a point curve."""
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    m = (tiny / "model.xml").read_text().replace(
        "<defaults>", "<defaults>\n    <curveSet>thelen2003</curveSet>\n    <curveParameters><forceVelocityScale>"
        "0.5</forceVelocityScale></curveParameters>")
    (tiny / "model.xml").write_text(m)
    (tiny / "cal.xml").write_text(CAL.format(kappa="0.5"))
    s = read_calibration_setup(tiny / "cal.xml")
    assert s.model.curve_parameters["forceVelocityScale"] == 0.25
    assert any("cal.xml:5: forceVelocityScale: the model's curve is scaled already (forceVelocityScale 0.5" in w
               for w in s.warnings), s.warnings


def test_ceinms_writer_refuses_an_analytic_curve_set(tiny):
    """A CEINMS subject file cannot name an analytic set or its parameters: writing one would lose
    the curves silently (cannot arise from the readers today; guarded for conversions)."""
    from nmsctl.setup.model_xml import model_to_ceinms_xml

    model = replace(read_model(tiny / "model.xml"), curve_set="thelen2003")
    with pytest.raises(ValueError, match="can only hold CEINMS' curves"):
        model_to_ceinms_xml(model)
    with pytest.raises(ValueError, match="forceVelocityScale"):
        model_to_ceinms_xml(model.with_force_velocity_scale(0.5))
    model_to_ceinms_xml(read_model(tiny / "model.xml"))  # CEINMS' curves: fine


def test_repeated_scales_are_recorded_to_the_last_digit(tiny):
    """The provenance's product of scales reads back exactly (it was rounded to 6 digits)."""
    model = read_model(tiny / "model.xml")
    for m in (model, replace(model, curve_set="thelen2003")):
        k = 1.0
        for _ in range(3):
            m = m.with_force_velocity_scale(1 / 3)
            k *= 1 / 3
        assert float(m.provenance["forceVelocityScale"]) == k
