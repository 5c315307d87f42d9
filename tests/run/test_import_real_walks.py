"""The imported real models on CEINMS-RT's walking trials (walk36, walk45): knee and ankle moments.

Two setups (setups/gait_ceinms_rt_walk_*.xml): (a) the model nmsctl imported from gait2392.osim
(models/gait2392_knee_ankle_r.xml, uncalibrated, Thelen 2003 curves, elastic tendon) and (b)
CEINMS-RT's calibrated subject with its own B-spline files (models/ceinms_rt_subject06_calibrated.xml,
stiff tendon as CEINMS-RT runs it). The figures are pinned so that a numerical change shows up.
"""
from __future__ import annotations

import pytest
from conftest import REPO, shared_path

from nmsctl.pipeline import run_setup
from nmsctl.setup.run_xml import read_run_setup

# (setup, trial, dof) -> (R2, RMSE N*m)
PINNED = {
    ("gait2392_imported", "walk36", "knee_angle_r"): (0.212, 8.45),
    ("gait2392_imported", "walk36", "ankle_angle_r"): (0.811, 12.78),
    ("gait2392_imported", "walk45", "knee_angle_r"): (0.193, 10.54),
    ("gait2392_imported", "walk45", "ankle_angle_r"): (0.460, 21.19),
    ("ceinms_rt_calibrated", "walk36", "knee_angle_r"): (-0.015, 9.59),
    ("ceinms_rt_calibrated", "walk36", "ankle_angle_r"): (0.589, 18.85),
    ("ceinms_rt_calibrated", "walk45", "knee_angle_r"): (-0.130, 12.47),
    ("ceinms_rt_calibrated", "walk45", "ankle_angle_r"): (0.443, 21.52),
}


@pytest.mark.requires_data
@pytest.mark.parametrize("name", ["gait2392_imported", "ceinms_rt_calibrated"])
def test_walk_setups_pinned(name):
    shared_path("gait-ceinms-rt", "walk36")
    setup = read_run_setup(REPO / "setups" / f"gait_ceinms_rt_walk_{name}.xml")
    results = run_setup(setup)
    print()
    for r in results:
        assert r.n_failed_equilibria == 0
        for dof, m in r.metrics.items():
            print(f"{name:22s} {r.name}  {dof:14s} R2 {m['r2']:6.3f}  RMSE {m['rmse']:6.2f} N*m")
            r2, rmse = PINNED[(name, r.name, dof)]
            assert m["r2"] == pytest.approx(r2, abs=2e-3), (name, r.name, dof)
            assert m["rmse"] == pytest.approx(rmse, abs=0.01), (name, r.name, dof)
    assert {(r.name, d) for r in results for d in r.metrics} == {
        (t, d) for (s, t, d) in PINNED if s == name}
