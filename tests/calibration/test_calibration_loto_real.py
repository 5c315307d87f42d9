"""Leave-one-trial-out over CEINMS' five test trials (slow; needs ../shared/data).

setups/calibrate_ceinms_testdata_loto.xml (knee and ankle, all five trials, elastic tendon,
prior 10, c1/c2 down to -0.995, one calibrated maximum contraction velocity and damping, half the
force-velocity curve's deviation from 1; the defaults chosen
by this cross-validation, README "Calibration that generalises") is cross-validated: each trial is predicted by a calibration on the other four. The held-out R²
are pinned, and compared with CEINMS 0.9's own calibration (its Torques.sto in
ceinms09-reference/out_cal; calibrated on CrossOvers1, so its other four trials are held out
for it too). The full table, with the 2015 subject, is printed by benchmarks/loto_table.py.
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import REPO, shared_path

# held-out trial -> DOF -> R² of nmsctl's leave-one-trial-out calibration (measured; the shipped
# 2015 subject through nmsctl, elastic tendon: knee -0.19, 0.17, 0.75, 0.64, 0.80 / ankle 0.70,
# 0.67, 0.85, 0.88, 0.80; CEINMS 0.9's calibration: knee -2.63, -1.30, 0.67 (fit), 0.43, 0.63 /
# ankle 0.43, 0.33, 0.97 (fit), 0.90, 0.66). Earlier defaults: stiff tendon, prior 1, c1/c2 in
# [-0.95, -0.05]: knee 0.306, 0.461, 0.491, 0.591, 0.399 / ankle 0.772, 0.774, 0.614, 0.826, 0.828;
# elastic, prior 10, same c range: knee 0.300, 0.536, 0.652, 0.683, 0.662 / ankle 0.742, 0.698,
# 0.491, 0.826, 0.816; c1/c2 down to -0.995 (round 6) without the velocity scale: knee 0.321,
# 0.552, 0.642, 0.645, 0.644 / ankle 0.812, 0.763, 0.484, 0.866, 0.818; + velocity and damping
# (round 7), full force-velocity curve: knee 0.350, 0.562, 0.717, 0.649, 0.673 / ankle 0.841,
# 0.783, 0.397, 0.890, 0.822.
LOTO_R2 = {
    "FastWalking": {"R_knee_fe": 0.326, "R_ankle_fe": 0.914},
    "FastWalking1": {"R_knee_fe": 0.579, "R_ankle_fe": 0.859},
    "CrossOvers1": {"R_knee_fe": 0.757, "R_ankle_fe": 0.510},
    "Running1": {"R_knee_fe": 0.835, "R_ankle_fe": 0.925},
    "SideStep1": {"R_knee_fe": 0.708, "R_ankle_fe": 0.899},
}
# where nmsctl's held-out R² is more than 0.05 below CEINMS 0.9's (pinned so that a change is
# seen): none with c1/c2 down to -0.995 (Running1 ankle now 0.925 vs 0.902); the elastic default with
# CEINMS' c range missed Running1 ankle by 0.08, the stiff one also SideStep1 knee by 0.23
BELOW_CEINMS = []


@pytest.mark.slow
@pytest.mark.requires_data
def test_leave_one_trial_out_over_ceinms_trials():
    shared_path("gait-ceinms-testdata")
    shared_path("ceinms09-reference", "out_cal")
    import sys

    sys.path.insert(0, str(REPO / "benchmarks"))
    from loto_table import ceinms_output_scores

    from nmsctl.calibration.calibrate import CalibrationResult, validate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_ceinms_testdata_loto.xml", results_dir="/tmp/x")
    v = validate(setup, CalibrationResult(model=setup.model))
    loto = v["leave_one_trial_out"]
    got = {t: {d: round(m["r2"], 3) for d, m in dd.items()} for t, dd in loto.items()}
    print(got, v["folds"])
    budget = setup.optimizer_options["maxEvaluations"]
    assert all(f["evaluations"] <= budget for f in v["folds"])
    for trial, dofs in LOTO_R2.items():
        for dof, pinned in dofs.items():
            assert got[trial][dof] == pytest.approx(pinned, abs=0.03), (trial, dof)
    # against CEINMS 0.9's calibration on the trials neither calibration saw
    dofs = ["R_knee_fe", "R_ankle_fe"]
    held = ["FastWalking", "FastWalking1", "Running1", "SideStep1"]
    theirs = {t: {d: m["r2"] for d, m in ceinms_output_scores(REPO.parent / "shared" / "data" / "ceinms09-reference"
                                                               / "out_cal", t, dofs).items()} for t in held}
    for d in dofs:
        ours_mean = np.mean([loto[t][d]["r2"] for t in held])
        theirs_mean = np.mean([theirs[t][d] for t in held])
        print(d, round(ours_mean, 3), round(theirs_mean, 3))
        assert ours_mean > theirs_mean  # mean over the four trials both held out
    below = sorted((t, d) for t in held for d in dofs if loto[t][d]["r2"] < theirs[t][d] - 0.05)
    assert below == BELOW_CEINMS


@pytest.mark.slow
@pytest.mark.requires_data
def test_walk36_walk45_both_ways():
    """gait2392 import, 8-18 s of each walk, envelope floors removed: each walk predicted by a
    calibration on the other (uncalibrated: walk36 knee 0.43 / ankle 0.82, walk45 0.24 / 0.79;
    without the floor removal the walk45 ankle fell to 0.24 after calibration)."""
    shared_path("gait-ceinms-rt")
    from nmsctl.calibration.calibrate import CalibrationResult, validate
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    setup = read_calibration_setup(REPO / "setups" / "calibrate_gait_ceinms_rt_walk36_walk45.xml",
                                   results_dir="/tmp/x")
    loto = validate(setup, CalibrationResult(model=setup.model))["leave_one_trial_out"]
    got = {t: {d: round(m["r2"], 3) for d, m in dd.items()} for t, dd in loto.items()}
    print(got)
    pinned = {"walk36": {"knee_angle_r": 0.660, "ankle_angle_r": 0.884},
              "walk45": {"knee_angle_r": 0.665, "ankle_angle_r": 0.884}}
    for trial, dofs in pinned.items():
        for dof, r2 in dofs.items():
            assert got[trial][dof] == pytest.approx(r2, abs=0.03), (trial, dof)
