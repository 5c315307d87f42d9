"""Calibration on real data, validated on held-out trials (slow; needs ../shared/data).

CEINMS' uncalibrated test subject is calibrated on FastWalking + CrossOvers1 (knee and ankle,
setups/calibrate_ceinms_testdata.xml with a smaller evaluation budget) and scored on the trials
it never saw. The figures are pinned so that a regression fails; README "Calibration" explains them.
"""
from __future__ import annotations

import pytest
from conftest import REPO, shared_path

from nmsctl.calibration.calibrate import calibrate
from nmsctl.pipeline import run_setup
from nmsctl.setup.calibrate_xml import read_calibration_setup
from nmsctl.setup.model_xml import write_model_like_source
from nmsctl.setup.run_xml import read_run_setup

BUDGET = 8000
# held-out trial -> DOF -> R2 measured with this budget (CEINMS' published calibrated subject
# gives, through nmsctl: FastWalking1 knee 0.29 / ankle 0.50, Running1 0.41 / 0.16,
# SideStep1 0.66 / 0.24). With the bounded Levenberg-Marquardt that replaced the trust-region
# solver (same budget) every figure went up (before: 0.483/0.735, 0.292/0.753, 0.447/0.671).
HELD_OUT = {
    "FastWalking1": {"R_knee_fe": 0.579, "R_ankle_fe": 0.837},
    "Running1": {"R_knee_fe": 0.348, "R_ankle_fe": 0.787},
    "SideStep1": {"R_knee_fe": 0.499, "R_ankle_fe": 0.869},
}


@pytest.mark.slow
@pytest.mark.requires_data
def test_ceinms_testdata_calibration_predicts_held_out_trials(tmp_path):
    shared_path("gait-ceinms-testdata")
    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata.xml", results_dir=tmp_path)
    setup.optimizer_options["maxEvaluations"] = BUDGET
    setup.optimizer_options["polishEvaluations"] = 0  # least squares only, to keep the test short
    result = calibrate(setup)
    write_model_like_source(result.model, tmp_path / "calibrated.xml")
    run = read_run_setup(REPO / "setups" / "ceinms_testdata_heldout.xml", model_path=tmp_path / "calibrated.xml")
    got = {r.name: {d: m["r2"] for d, m in r.metrics.items()} for r in run_setup(run)}
    print(got, result.objective)
    for trial, dofs in HELD_OUT.items():
        for dof, pinned in dofs.items():
            assert got[trial][dof] == pytest.approx(pinned, abs=0.02), (trial, dof)


@pytest.mark.slow
@pytest.mark.requires_data
def test_walk36_calibration_predicts_walk45(tmp_path):
    """gait2392 imported model calibrated on walk36 8-12 s, validated on all of walk45."""
    shared_path("gait-ceinms-rt")
    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36.xml", results_dir=tmp_path)
    result = calibrate(setup)
    after = result.steps[0].metrics_after["walk36"]
    write_model_like_source(result.model, tmp_path / "calibrated.xml")
    run = read_run_setup(REPO / "setups" / "gait_ceinms_rt_walk45_heldout.xml", model_path=tmp_path / "calibrated.xml")
    (res,) = run_setup(run)
    got = {d: (m["r2"], m["rmse"]) for d, m in res.metrics.items()}
    print(after, got)
    # calibration window and held-out trial (uncalibrated imported model on walk45: knee 0.19,
    # ankle 0.46; CEINMS-RT's calibrated subject: knee -0.13, ankle 0.44). The bounded
    # Levenberg-Marquardt search fits walk36 less closely than the earlier trust-region one
    # (objective 0.2489 against 0.2348; 91,500 annealing evaluations: 0.2342) and predicts
    # walk45 better (knee 0.56 against 0.43, ankle 0.44 against 0.40).
    assert result.objective == pytest.approx(0.2489, rel=0.02)
    assert after["knee_angle_r"]["r2"] == pytest.approx(0.831, abs=0.02)
    assert after["ankle_angle_r"]["r2"] == pytest.approx(0.921, abs=0.02)
    assert got["knee_angle_r"][0] == pytest.approx(0.561, abs=0.03)
    assert got["ankle_angle_r"][0] == pytest.approx(0.436, abs=0.03)
