"""Calibration: parameter recovery on synthetic data, every parameter really calibrated, setup
errors before any work, the CLI end to end, simulated annealing reproducibility."""
from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO
from minimal import write_minimal

from nmsctl import metrics
from nmsctl.calibration.objective import CalibrationProblem
from nmsctl.calibration.optimizers import least_squares_multistart, simulated_annealing
from nmsctl.calibration.parameters import CALIBRATABLE, ParameterSpace, ParameterSpec
from nmsctl.cli.main import cli
from nmsctl.pipeline import curve_set, forward, load_trial, model_parameters
from nmsctl.setup.model_xml import read_model
from nmsctl.setup.run_xml import read_run_setup

ANKLE_GROUPS = [["soleus_r", "med_gas_r", "lat_gas_r"], ["tib_ant_r", "per_tert_r"], ["per_brev_r", "per_long_r"]]


@pytest.fixture(scope="module")
def ankle_trial():
    """The embedded example's trial (1.0-3.2 s) on the ankle part of the default model."""
    setup = read_run_setup(REPO / "setups" / "example_walk.xml")
    setup.trials[0].time_range = (1.0, 3.2)
    model = setup.model.subset(["ankle_angle_r"])
    return model, load_trial(setup, setup.trials[0], model)


def _specs():
    return [
        ParameterSpec("strengthCoefficient", "groups", 0.5, 2.0, groups=ANKLE_GROUPS),
        ParameterSpec("shapeFactor", "global", -2.9, -0.1),
        ParameterSpec("c1", "global", -0.95, -0.3),
        ParameterSpec("c2", "global", -0.95, -0.3),
        ParameterSpec("tendonSlackLength", "groups", 0.9, 1.1, mode="relative", groups=ANKLE_GROUPS),
    ]


def _truth_problem(model, trial, z_true_fn, noise_nm=0.0, rng=None):
    """A problem whose 'recorded' moments are the model's own with parameters z_true (+ noise)."""
    space = ParameterSpace(model, _specs())
    z_true = z_true_fn(space)
    params = model_parameters(model, trial.mtu_names)
    params.update({k: v for k, v in space.arrays(z_true[None]).items()})
    truth = forward(trial, params, curve_set(model))["joint_moments"][0]
    trial.recorded_moments = truth + (noise_nm * rng.standard_normal(truth.shape) if noise_nm else 0.0)
    # no fibre-length penalty: the truth itself has fibres outside 0.5-1.5 l0 with a stiff tendon
    problem = CalibrationProblem(space, [trial], ["ankle_angle_r"], curve_set(model), fibre_weight=0.0)
    return space, problem, z_true


def test_parameter_recovery_on_synthetic_data(ankle_trial, rng):
    model, trial = ankle_trial

    def truth(space):
        x = np.array([1.35, 0.75, 1.2, -1.9, -0.8, -0.7, 1.05, 0.95, 1.02])  # within every range
        return space.to_unit(x)

    space, problem, z_true = _truth_problem(model, trial, truth, noise_nm=2.0, rng=rng)
    assert space.labels[0].startswith("strengthCoefficient[") and space.size == 9
    z0 = space.start()
    j0 = problem.objective(z0[None])[0]
    found = least_squares_multistart(problem, z0, starts=3, seed=3, max_evaluations=3000)
    pred = problem.moments(found.z)[0][:, 0]
    r2 = metrics.r2(trial.recorded_moments[:, 0], pred)
    assert j0 > 0.05 and r2 > 0.999
    x, x_true = space.from_unit(found.z), space.from_unit(z_true)
    print("recovered", np.round(x, 4), "true", x_true)
    # with 2 N*m of noise on a ~200 N*m moment (measured: plantarflexor strength within 0.5 %,
    # the weakly loaded dorsiflexors within 7 %): strengths within 7 %, tendon slack lengths
    # within 5 % (plantarflexors 0.5 %), shape factor within 0.1, filter poles within 0.06
    # (c1 and c2 are interchangeable: compared as a set)
    np.testing.assert_allclose(x[:3], x_true[:3], rtol=0.07)
    assert abs(x[0] / x_true[0] - 1) < 0.01 and abs(x[6] / x_true[6] - 1) < 0.005
    np.testing.assert_allclose(x[6:], x_true[6:], rtol=0.05)
    assert abs(x[3] - x_true[3]) < 0.1
    assert np.allclose(sorted(x[4:6]), sorted(x_true[4:6]), atol=0.06)


@pytest.mark.parametrize("name", sorted(CALIBRATABLE))
def test_every_listed_parameter_really_changes_the_model(ankle_trial, name):
    """CEINMS 0.9 silently ignores some parameters; here each one reaches the forward model."""
    model, trial = ankle_trial
    attr = CALIBRATABLE[name]
    base = model.parameter_array(attr)
    lo, hi, mode = (0.8, 1.25, "relative") if base.min() > 0 else (-0.95, -0.2, "absolute")
    if attr == "shape_factor":
        lo, hi, mode = -2.5, -0.5, "absolute"
    if attr in ("em_delay", "damping", "percentage_change"):
        lo, hi, mode = {"em_delay": (0.0, 0.05), "damping": (0.2, 0.5), "percentage_change": (0.0, 0.3)}[attr] + ("absolute",)
    space = ParameterSpace(model, [ParameterSpec(name, "global", lo, hi, mode=mode)])
    z = np.array([[0.0], [1.0]])
    calibrated = space.apply(z[1]).parameter_array(attr)
    expected = base * hi if mode == "relative" else np.full_like(base, hi)
    np.testing.assert_allclose(calibrated, expected)
    assert not np.allclose(calibrated, base)
    params = model_parameters(model, trial.mtu_names)
    params.update(space.arrays(z))
    m = forward(trial, params, curve_set(model), tendon="elastic")["joint_moments"]
    assert np.abs(m[0] - m[1]).max() > 1e-3, f"{name} does not change the moments"


def test_simulated_annealing_is_seeded_and_improves(ankle_trial):
    model, trial = ankle_trial
    space, problem, _ = _truth_problem(model, trial, lambda s: s.to_unit(
        np.array([1.2, 0.9, 1.1, -1.5, -0.7, -0.6, 1.0, 1.0, 1.0])))
    z0 = space.start()
    j0 = problem.objective(z0[None])[0]
    runs = [simulated_annealing(problem, z0, T=1.0, NS=2, NT=2, max_evaluations=300, seed=7) for _ in range(2)]
    assert runs[0].objective == runs[1].objective and np.array_equal(runs[0].z, runs[1].z)
    assert runs[0].objective < j0 and runs[0].n_evaluations == 300


CAL = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="2" maxEvaluations="400"/></optimizer>
  <step name="s1">
    <dofs>knee</dofs>
    <parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>
    <parameter name="shapeFactor" sharing="global"><absolute lo="-2.5" hi="-0.1"/></parameter>
  </step>
  <trial name="t1">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/>
    <jointMoments file="id.sto"/>
  </trial>
</nmsctlCalibration>
"""


def test_calibrate_cli_end_to_end(tmp_path):
    write_minimal(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL)
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 0, r.output
    assert "R2" in r.output and "->" in r.output
    report = json.loads((tmp_path / "cal" / "calibration.json").read_text())
    step = report["steps"][0]
    assert step["objective"] <= step["objective_start"]
    assert {p["name"] for p in step["parameters"]} == {"strengthCoefficient", "shapeFactor"}
    assert all(p["lower"] <= p["value"] <= p["upper"] for p in step["parameters"])
    assert step["metrics_after"]["t1"]["knee"]["r2"] >= step["metrics_before"]["t1"]["knee"]["r2"]
    calibrated = read_model(tmp_path / "cal" / "calibrated_model.xml")
    assert calibrated.provenance["calibration_setup_sha256"] == report["provenance"]["setup_sha256"]
    table = {p["parameter"]: p["value"] for p in step["parameters"]}
    assert calibrated.mtu("flexor").strength_coefficient == pytest.approx(table["strengthCoefficient[flexor]"])
    # the calibrated model runs: validation on a trial is `nmsctl run`
    run = (tmp_path / "run.xml").read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
    (tmp_path / "run2.xml").write_text(run)
    assert CliRunner().invoke(cli, ["run", str(tmp_path / "run2.xml")]).exit_code == 0


@pytest.mark.parametrize("edit, message", [
    (('name="shapeFactor"', 'name="shapeFactr"'), "unknown parameter; did you mean 'shapeFactor'"),
    (('lo="0.3" hi="3"', 'lo="3" hi="0.3"'), "lo=3 must be below hi=0.3"),
    (("<dofs>knee</dofs>", "<dofs>kne</dofs>"), "DOF 'kne' is not in the model; did you mean 'knee'"),
    (('lo="-2.5" hi="-0.1"', 'lo="-3.5" hi="-0.1"'), "leaves its admissible range"),
])
def test_malformed_calibration_setup_is_rejected_before_any_work(tmp_path, edit, message):
    write_minimal(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL.replace(*edit))
    r = CliRunner().invoke(cli, ["calibrate", str(tmp_path / "cal.xml")])
    assert r.exit_code == 2, r.output
    assert "cal.xml:" in r.output and message in r.output and "Traceback" not in r.output
    assert not (tmp_path / "cal").exists()
