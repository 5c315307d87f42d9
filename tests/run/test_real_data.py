"""End-to-end runs on real data (../shared/data) and on the embedded synthetic example.

The CEINMS figures are pinned so a numerical change shows up as a failure; see the README
("Validation") for why they are what they are.
"""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import REPO, shared_path
from numeric_text import assert_text_numerically_equal

from nmsctl.io.sto import read_table
from nmsctl.pipeline import run_setup
from nmsctl.setup.run_xml import read_run_setup

# (trial, dof) -> (R2, RMSE N*m) with CEINMS' calibrated subject, stiff tendon, exponential activation
CEINMS_CALIBRATED = {
    ("FastWalking", "R_hip_aa"): (-0.194, 36.242), ("FastWalking", "R_hip_fe"): (0.533, 32.855),
    ("FastWalking", "R_knee_fe"): (0.031, 25.257), ("FastWalking", "R_ankle_fe"): (0.589, 22.548),
    ("FastWalking1", "R_hip_aa"): (-0.439, 48.700), ("FastWalking1", "R_hip_fe"): (0.614, 33.432),
    ("FastWalking1", "R_knee_fe"): (0.290, 26.629), ("FastWalking1", "R_ankle_fe"): (0.499, 24.626),
    ("CrossOvers1", "R_hip_aa"): (0.394, 61.764), ("CrossOvers1", "R_hip_fe"): (-0.070, 54.737),
    ("CrossOvers1", "R_knee_fe"): (0.618, 71.460), ("CrossOvers1", "R_ankle_fe"): (0.599, 38.677),
    ("Running1", "R_hip_aa"): (-0.420, 76.433), ("Running1", "R_hip_fe"): (0.232, 66.278),
    ("Running1", "R_knee_fe"): (0.410, 72.467), ("Running1", "R_ankle_fe"): (0.159, 67.528),
    ("SideStep1", "R_hip_aa"): (-0.447, 42.581), ("SideStep1", "R_hip_fe"): (0.259, 54.200),
    ("SideStep1", "R_knee_fe"): (0.655, 74.809), ("SideStep1", "R_ankle_fe"): (0.242, 50.304),
}


@pytest.mark.requires_data
def test_ceinms_testdata_calibrated_subject_pinned():
    shared_path("gait-ceinms-testdata")
    results = run_setup(read_run_setup(REPO / "setups" / "ceinms_testdata_calibrated.xml"))
    got = {(r.name, d): (m["r2"], m["rmse"]) for r in results for d, m in r.metrics.items()}
    assert set(got) == set(CEINMS_CALIBRATED)
    for key, (r2, rmse) in CEINMS_CALIBRATED.items():
        assert got[key][0] == pytest.approx(r2, abs=2e-3), key
        assert got[key][1] == pytest.approx(rmse, rel=1e-3), key
    assert all(r.n_failed_equilibria == 0 for r in results)


def test_embedded_example_reproduces_its_inverse_dynamics():
    results = run_setup(read_run_setup(REPO / "setups" / "example_walk.xml"))
    (res,) = results
    for dof in ("knee_angle_r", "ankle_angle_r"):
        assert res.metrics[dof]["r2"] > 0.99, res.metrics
        # the example's moments carry 0.5 N*m of noise; the rest is B-spline vs OpenSim geometry
        assert res.metrics[dof]["rmse"] < 1.0, res.metrics
    assert res.n_failed_equilibria == 0


@pytest.mark.requires_data
@pytest.mark.slow
def test_example_data_and_default_model_regenerate_identically(tmp_path):
    shared_path("opensim-reference", "mtu_grid_gait2392.csv")
    subprocess.run([sys.executable, str(REPO / "tools" / "build_default_model.py"), str(tmp_path / "m.xml")],
                   check=True, capture_output=True)
    committed = (REPO / "models" / "lower_limb_knee_ankle_r.xml").read_text()
    rebuilt = (tmp_path / "m.xml").read_text()
    strip = lambda s: "\n".join(ln for ln in s.splitlines() if "written by nmsctl" not in ln)  # noqa: E731
    # another machine (libm, BLAS, CPU) prints the same floats with other last digits: every number
    # to 1e-9 relative, every name, tag and count exactly (bit-identical reruns are tested on one machine)
    assert_text_numerically_equal(strip(rebuilt), strip(committed), "models/lower_limb_knee_ankle_r.xml")
    subprocess.run([sys.executable, str(REPO / "tools" / "make_example_data.py"), str(tmp_path / "ex")],
                   check=True, capture_output=True)
    # the inputs to round-off, their headers and labels exactly; the moments (made by the forward
    # model) to solver tolerance, so that a harmless change of the root finder's iterations does
    # not demand regenerating the example
    for name in ("walk_ik.mot", "walk_excitations.sto", "isometric_ik.mot"):
        assert_text_numerically_equal((tmp_path / "ex" / name).read_text(),
                                      (REPO / "example_data" / name).read_text(), f"example_data/{name}")
    new, old = read_table(tmp_path / "ex" / "walk_id.sto"), read_table(REPO / "example_data" / "walk_id.sto")
    assert new.labels == old.labels
    np.testing.assert_allclose(new.data, old.data, rtol=0, atol=1e-6)
