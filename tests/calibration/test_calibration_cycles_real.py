"""Bootstrap over gait cycles on real walks (needs ../shared/data).

CEINMS' test trials are single stance phases: the cycle bootstrap refuses them, naming every
trial's line. walk36 (8-18 s, 8 complete cycles) calibrated and resampled by cycles, walk45
held out: the band's coverage of the recorded moment and its width are pinned (5 replicates;
the README's table has 20, ``python studies/bootstrap_coverage.py 20 --case walk36 --over cycles``).
"""
from __future__ import annotations

import sys
from dataclasses import replace

import pytest
from conftest import REPO, shared_path

from nmsctl.errors import SetupError

# walk45 held out, 5 cycle-bootstrap replicates of the walk36 calibration (measured)
WALK45 = {"knee_angle_r": {"coverage": 0.105, "mean_band_width_Nm": 1.96, "rmse_main_Nm": 6.49},
          "ankle_angle_r": {"coverage": 0.187, "mean_band_width_Nm": 3.43, "rmse_main_Nm": 9.39}}


@pytest.mark.requires_data
def test_cycle_bootstrap_refuses_stance_only_trials():
    shared_path("gait-ceinms-testdata")
    from nmsctl.calibration.uncertainty import cycle_plan
    from nmsctl.setup.calibrate_xml import read_calibration_setup

    path = REPO / "setups" / "calibrate_ceinms_testdata_loto.xml"
    s = read_calibration_setup(path, results_dir="/tmp/unused")
    s = replace(s, uncertainty={"bootstrap": 2, "seed": 0, "level": 0.95, "over": "cycles", "cycle_starts": {}})
    with pytest.raises(SetupError) as e:
        cycle_plan(s)
    assert len(e.value.issues) == len(s.trials) == 5
    assert {i.line for i in e.value.issues} == {t.line for t in s.trials}
    assert all("found 0" in i.message for i in e.value.issues)


@pytest.mark.slow
@pytest.mark.requires_data
def test_cycle_bootstrap_band_on_held_out_walk():
    shared_path("gait-ceinms-rt", "walk36")
    shared_path("gait-ceinms-rt", "walk45")
    sys.path.insert(0, str(REPO / "studies"))
    from bootstrap_coverage import run_case

    rec = run_case("walk36", 5, "cycles")
    assert rec["cycles"] == {"walk36": 8}
    assert all(sum(m["walk36"]) == 8 for m in rec["replicate_multiplicities"])
    for dof, want in WALK45.items():
        got = rec["per_dof"][dof]
        assert got["coverage"] == pytest.approx(want["coverage"], abs=0.01), (dof, got)
        assert got["mean_band_width_Nm"] == pytest.approx(want["mean_band_width_Nm"], rel=0.05), (dof, got)
        assert got["rmse_main_Nm"] == pytest.approx(want["rmse_main_Nm"], abs=0.01), (dof, got)
        # a finding pinned: the band is far narrower than the held-out error
        assert got["mean_band_width_Nm"] < 0.5 * got["rmse_main_Nm"]
