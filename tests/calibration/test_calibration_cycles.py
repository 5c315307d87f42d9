"""Bootstrap over gait cycles without real data: cycle membership and resampling weights, the
frame-weighted objective (against its formula, its structured Jacobian against brute force),
determinism and what the bootstrap file records, the CLI end to end, and the refusals."""
from __future__ import annotations

import json
import re
from dataclasses import replace

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import REPO
from minimal import write_gait_cycles

from nmsctl.calibration.objective import CalibrationProblem
from nmsctl.calibration.parameters import ParameterSpace, ParameterSpec
from nmsctl.calibration.uncertainty import (
    bootstrap,
    cycle_frame_weights,
    cycle_multiplicities,
    cycle_plan,
    resampling,
)
from nmsctl.cli.main import cli
from nmsctl.cycles import find_cycles, frame_cycles
from nmsctl.errors import SetupError
from nmsctl.pipeline import curve_set, load_trial
from nmsctl.report.build import trial_cycles
from nmsctl.setup.calibrate_xml import read_calibration_setup
from nmsctl.setup.run_xml import read_run_setup

CAL = """<?xml version="1.0"?>
<nmsctlCalibration version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <resultsDirectory>cal</resultsDirectory>
  <optimizer><leastSquares starts="1" maxEvaluations="60" polishEvaluations="0"/></optimizer>
  <uncertainty bootstrap="3" seed="4" over="cycles"/>
  <step name="s1">
    <dofs>knee</dofs>
    <objective><prior weight="0.5"/></objective>
    <parameter name="strengthCoefficient" sharing="single"><absolute lo="0.3" hi="3"/></parameter>
    <parameter name="shapeFactor" sharing="global"><absolute lo="-2.5" hi="-0.1"/></parameter>
  </step>
  <trial name="walk">
    <excitations file="emg.sto"><mtu name="extensor"><channel>ext</channel></mtu></excitations>
    <jointAngles file="ik.mot"/><jointMoments file="id.sto"/><timeRange start="0.0" end="5.6"/>
  </trial>
</nmsctlCalibration>
"""


@pytest.fixture
def gait(tmp_path):
    write_gait_cycles(tmp_path)
    (tmp_path / "cal.xml").write_text(CAL)
    return tmp_path


def test_frame_cycles_and_resampling_weights(rng):
    t = np.arange(0.0, 5.0, 0.1)
    cycles = np.array([[0.5, 1.5], [1.5, 2.5], [3.0, 4.0]])  # a gap 2.5-3.0 the detector left
    idx = frame_cycles(t, cycles)
    expect = np.full(t.size, -1)
    for j, (a, b) in enumerate(cycles):
        expect[(t >= a - 1e-9) & (t < b - 1e-9)] = j
    np.testing.assert_array_equal(idx, expect)
    assert frame_cycles(t, np.zeros((0, 2))).tolist() == [-1] * t.size
    w = cycle_frame_weights(idx, [2, 0, 1])
    np.testing.assert_array_equal(w, np.where(idx == 0, 2.0, np.where(idx == 1, 0.0, 1.0)))
    plan = [{"cycles": cycles}, {"cycles": np.zeros((5, 2))}]
    draws = [cycle_multiplicities(np.random.default_rng(7), plan) for _ in range(2)]
    for m1, m2 in zip(*draws):
        np.testing.assert_array_equal(m1, m2)  # a seed gives one draw
    many = [cycle_multiplicities(rng, plan) for _ in range(200)]
    assert all(m[0].sum() == 3 and m[1].sum() == 5 and m[1].size == 5 for m in many)  # stratified by trial
    # each cycle drawn once on average, as a bootstrap with replacement should
    np.testing.assert_allclose(np.mean([m[1] for m in many], axis=0), 1.0, atol=0.2)


@pytest.fixture(scope="module")
def ankle():
    setup = read_run_setup(REPO / "setups" / "example_walk.xml")
    setup.trials[0].time_range = (1.0, 2.2)
    model = setup.model.subset(["ankle_angle_r"])
    return model, load_trial(setup, setup.trials[0], model)


SPECS = [ParameterSpec("c1", "single", -0.95, -0.05), ParameterSpec("shapeFactor", "single", -2.9, -0.1),
         ParameterSpec("tendonSlackLength", "single", 0.9, 1.1, mode="relative")]


def _problem(model, trial, **kw):
    return CalibrationProblem(ParameterSpace(model, SPECS), [trial], ["ankle_angle_r"], curve_set(model), **kw)


def test_frame_weighted_objective_is_the_repeated_frames_objective(ankle, rng):
    model, trial = ankle
    n = trial.time.shape[0]
    z = np.clip(_problem(model, trial).space.start() + rng.uniform(-0.2, 0.2, len(SPECS) * len(model.mtus)), 0, 1)
    plain = _problem(model, trial, tendon="elastic", fibre_band=(0.8, 1.1))
    ones = _problem(model, trial, tendon="elastic", fibre_band=(0.8, 1.1), frame_weights=[np.ones(n)])
    np.testing.assert_array_equal(ones.residuals(z[None]), plain.residuals(z[None]))  # weights 1: same numbers
    w = rng.integers(0, 3, n).astype(float)
    p = _problem(model, trial, frame_weights=[w], fibre_weight=0.0)
    m = p.moments(z)[0][:, 0]
    rec = trial.recorded_moments[:, trial.dof_names.index("ankle_angle_r")]
    # the objective of the data set in which frame t appears w_t times
    rep_m, rep_rec = np.repeat(m, w.astype(int)), np.repeat(rec, w.astype(int))
    expect = np.sum((rep_m - rep_rec) ** 2) / (np.var(rep_rec) * rep_rec.size)
    np.testing.assert_allclose(p.objective(z[None])[0], expect, rtol=1e-12)


@pytest.mark.parametrize("tendon", ["stiff", "elastic"])
def test_frame_weighted_jacobian_equals_brute_force_differences(ankle, rng, tendon):
    model, trial = ankle
    w = rng.integers(0, 4, trial.time.shape[0]).astype(float)
    p = _problem(model, trial, tendon=tendon, fibre_band=(0.8, 1.1), prior_weight=1.0, frame_weights=[w])
    k = p.space.size
    z = np.clip(p.space.start() + rng.uniform(-0.3, 0.3, k), 0, 1)
    r0, J = p.jacobian(z, 1e-3)
    steps = np.where(z + 1e-3 <= 1, 1e-3, -1e-3)
    Z = np.repeat(z[None], k, axis=0)
    Z[np.arange(k), np.arange(k)] += steps
    R, r = p.residuals(Z), p.residuals(z[None])[0]
    J_ref = ((R - r[None]) / steps[:, None]).T
    np.testing.assert_allclose(r0, r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(J, J_ref, rtol=1e-9, atol=1e-9 * np.abs(J_ref).max())


def test_cycles_are_found_as_the_report_finds_them(gait):
    s = read_calibration_setup(gait / "cal.xml")
    plan = cycle_plan(s)
    inputs = load_trial(s.run_setup(), s.trials[0], s.model)
    report = trial_cycles({"time": inputs.time, "joint_angles": inputs.joint_angles, "dofs": inputs.dof_names})
    np.testing.assert_array_equal(plan[0]["cycles"], report[0])
    assert len(plan[0]["cycles"]) == 4 and plan[0]["how"] == report[1]
    # <cycleStarts> of the calibration trial win, as in the report
    (gait / "cal2.xml").write_text(CAL.replace('<timeRange start="0.0" end="5.6"/>',
                                               '<timeRange start="0.0" end="5.6"/><cycleStarts>1 2.5 4</cycleStarts>'))
    plan = cycle_plan(read_calibration_setup(gait / "cal2.xml"))
    np.testing.assert_allclose(plan[0]["cycles"], [[1, 2.5], [2.5, 4]])
    assert plan[0]["cycles"].tolist() == find_cycles(inputs.time, None, ["knee"], [1, 2.5, 4])[0].tolist()


def test_cycle_bootstrap_is_deterministic_and_recorded(gait):
    s = read_calibration_setup(gait / "cal.xml", results_dir=gait / "r")
    a = bootstrap(s, 3, seed=4, cache={})
    b = bootstrap(s, 3, seed=4, cache={})
    assert json.dumps(a) == json.dumps(b)  # bit-identical reruns
    assert a["over"] == "cycles" and a["method"].startswith("bootstrap over gait cycles")
    cyc = a["cycles"]["walk"]
    assert len(cyc["boundaries_s"]) == 4 and cyc["frames_in_cycles"] == 400
    assert cyc["frames_in_cycles"] + cyc["frames_outside_cycles_weight_1"] == 561
    mult = [r["multiplicities"]["walk"] for r in a["replicates"]]
    assert all(sum(m) == 4 and len(m) == 4 for m in mult) and len({tuple(m) for m in mult}) > 1
    assert all(r["trials"] == ["walk"] for r in a["replicates"])
    c = bootstrap(s, 3, seed=5, cache={})
    assert [r["multiplicities"] for r in c["replicates"]] != [r["multiplicities"] for r in a["replicates"]]
    # replicates that drew different cycles end at different parameters
    vals = {json.dumps(r["parameters"]) for r in a["replicates"]}
    assert len(vals) > 1


def test_default_resampling(gait):
    s = read_calibration_setup(gait / "cal.xml")
    one = replace(s, uncertainty=dict(s.uncertainty, over=None))
    assert resampling(one)[0] == "cycles"  # one trial with cycles: resample them
    two = replace(one, trials=[one.trials[0], replace(one.trials[0], name="again")])
    assert resampling(two)[0] == "trials"  # several trials: resample the trials
    short = replace(one, trials=[replace(one.trials[0], time_range=(0.0, 1.4))])
    over, plan, why = resampling(short)
    assert over == "trials" and plan is None and "no 2 complete cycles" in why  # multi-start, as before


def test_calibrate_cli_cycle_bootstrap_and_run_bands(gait):
    r = CliRunner().invoke(cli, ["calibrate", str(gait / "cal.xml")])
    assert r.exit_code == 0, r.output
    assert "bootstrap over gait cycles" in r.output and "4 cycles resampled" in r.output
    side = json.loads((gait / "cal" / "calibrated_model.xml.bootstrap.json").read_text())
    assert side["over"] == "cycles" and len(side["replicates"]) == 3
    # out of bag: the frames of the cycles a replicate drew zero times
    assert "frames of the cycles it drew zero times and on those it fitted" in side["prediction"]["source"]
    assert side["prediction"]["dofs"]["knee"]["frames_out_of_bag"] > 0
    cal = json.loads((gait / "cal" / "calibration.json").read_text())
    assert cal["bootstrap"]["cycles"]["walk"]["boundaries_s"]
    from nmsctl.check import check_json_shape
    from nmsctl.report.data import CALIBRATION_JSON

    assert check_json_shape(cal, CALIBRATION_JSON) == []  # what the report reads has the shape it reads
    run = (gait / "run.xml").read_text().replace("<model>model.xml</model>", "<model>cal/calibrated_model.xml</model>")
    (gait / "run2.xml").write_text(run.replace('<timeRange start="0.1" end="0.9"/>', ""))
    r = CliRunner().invoke(cli, ["run", str(gait / "run2.xml")])
    assert r.exit_code == 0, r.output
    with h5py.File(gait / "out" / "results.h5") as h5:
        lo, hi = h5["t1"]["joint_moments_lower"][()], h5["t1"]["joint_moments_upper"][()]
        plo, phi = h5["t1"]["joint_moments_prediction_lower"][()], h5["t1"]["joint_moments_prediction_upper"][()]
    assert np.all(lo <= hi + 1e-9) and np.any(hi - lo > 1e-6)
    assert np.all(plo <= phi) and np.mean(phi - plo) > np.mean(hi - lo)


def test_cycle_bootstrap_refuses_a_trial_with_fewer_than_two_cycles(gait):
    text = CAL.replace('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="2.0"/>')
    (gait / "cal.xml").write_text(text)
    line = text.splitlines().index('  <trial name="walk">') + 1
    r = CliRunner().invoke(cli, ["calibrate", str(gait / "cal.xml")])
    assert r.exit_code == 2, r.output
    assert re.search(rf"cal\.xml:{line}\b", r.output), r.output
    assert "at least 2 complete gait cycles" in r.output and "found 0 (no periodic joint angle" in r.output
    assert "Traceback" not in r.output and not (gait / "cal").exists()
    with pytest.raises(SetupError):
        cycle_plan(read_calibration_setup(gait / "cal.xml"))


@pytest.mark.parametrize("edit, message", [
    (('over="cycles"', 'over="frames"'), "over"),
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>1 x 3</cycleStarts>'),
     "cycle start time"),
    # adversary's cases: non-finite, huge, unordered, empty, all outside the trial, bad counts
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>1 nan 3</cycleStarts>'),
     "cycle start time"),
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>1 inf</cycleStarts>'),
     "cycle start time"),
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>1 1e400</cycleStarts>'),
     "cycle start time"),
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>3 2 1</cycleStarts>'),
     "increase"),
    (('<timeRange start="0.0" end="5.6"/>', '<timeRange start="0.0" end="5.6"/><cycleStarts>100 200 300</cycleStarts>'),
     "at least 2 complete gait cycles"),
    (('bootstrap="3"', 'bootstrap="0"'), "bootstrap"),
    (('bootstrap="3"', 'bootstrap="nan"'), "bootstrap"),
    (('bootstrap="3"', 'bootstrap="1e9"'), "bootstrap"),
    (('bootstrap="3"', 'bootstrap="1000000000"'), 'bootstrap="1000000000": at most 10000 replicates'),
])
def test_malformed_uncertainty_is_rejected_before_any_work(gait, edit, message):
    (gait / "cal.xml").write_text(CAL.replace(*edit))
    r = CliRunner().invoke(cli, ["calibrate", str(gait / "cal.xml")])
    assert r.exit_code == 2 and message in r.output and "cal.xml:" in r.output, r.output
    assert not (gait / "cal").exists()


def test_cycles_come_from_the_knee_also_when_only_the_ankle_is_calibrated():
    """As in the report: the knee angle finds the cycles even when the knee is not calibrated
    (the ankle's angle would give irregular 'cycles' about foot strike)."""
    s = read_calibration_setup(REPO / "setups" / "calibrate_example_walk36.xml", results_dir="/tmp/nmsctl-x")
    s.steps[0].dofs = ["ankle_angle_r"]
    s = replace(s, uncertainty={"bootstrap": 2, "over": "cycles"})
    plan = cycle_plan(s, strict=False)
    inputs = load_trial(s.run_setup(), s.trials[0], s.model)
    report = trial_cycles({"time": inputs.time, "joint_angles": inputs.joint_angles, "dofs": inputs.dof_names})
    assert "knee_angle_r" in plan[0]["how"] and plan[0]["how"] == report[1]
    np.testing.assert_array_equal(plan[0]["cycles"], report[0])


def test_cycle_bootstrap_setup_reports_every_trials_problems_at_once(gait):
    trial = CAL[CAL.index("  <trial"):CAL.index("</nmsctlCalibration>")]
    bad = [trial.replace("<channel>ext</channel>", f"<channel>nope{k}</channel>").replace('name="walk"', f'name="w{k}"')
           for k in (1, 2)]
    (gait / "two.xml").write_text(CAL.replace(trial, "".join(bad)))
    r = CliRunner().invoke(cli, ["calibrate", str(gait / "two.xml")])
    assert r.exit_code == 2, r.output
    assert "2 problems found" in r.output and "nope1" in r.output and "nope2" in r.output
