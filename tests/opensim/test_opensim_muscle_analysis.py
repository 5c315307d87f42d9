"""OpenSim MuscleAnalysis outputs as nmsctl inputs: reading them, and a run that uses them."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from conftest import shared_path

from nmsctl.errors import DataFileError
from nmsctl.io.ceinms_rt import find_muscle_analysis, read_muscle_analysis

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="needs the opensim package (pip install 'nmsctl[opensim]')")

# The header OpenSim 4.6's MuscleAnalysis writes (copied from a real output of ours).
_HEADER = """{name}
version=1
nRows={n}
nColumns={c}
inDegrees=no

This analysis gathers basic information about muscles during a simulation (e.g., forces, tendon lengths, moment arms, etc).
Units are S.I. units (second, meters, Newtons, ...)
If the header above contains a line with 'inDegrees', this indicates whether rotational values are in degrees (yes) or radians (no).

endheader
"""


def _write(path, name, time, labels, data):
    rows = "\n".join("\t".join(f"{v:.8f}" for v in (t, *row)) for t, row in zip(time, data))
    path.write_text(_HEADER.format(name=name, n=len(time), c=len(labels) + 1) + "\t".join(["time", *labels]) + "\n" + rows + "\n")


def test_read_muscle_analysis_files(tmp_path):
    t = np.arange(5) * 0.01
    _write(tmp_path / "walk_MuscleAnalysis_Length.sto", "Length", t, ["a", "b"], np.column_stack([0.3 + t, 0.4 - t]))
    _write(tmp_path / "walk_MuscleAnalysis_MomentArm_knee.sto", "MomentArm_knee", t, ["a", "b"],
           np.column_stack([0.02 + 0 * t, -0.03 + 0 * t]))
    _write(tmp_path / "walk_MuscleAnalysis_FiberLength.sto", "FiberLength", t, ["a", "b"], np.ones((5, 2)))
    files = find_muscle_analysis(tmp_path)
    assert set(files) == {"length", "knee"}
    ma = read_muscle_analysis(tmp_path)
    assert ma.muscles == ["a", "b"] and ma.lengths[:, 1] == pytest.approx(0.4 - t)
    assert ma.moment_arms["knee"][:, 1] == pytest.approx(-0.03)
    ma = read_muscle_analysis(tmp_path / "walk_MuscleAnalysis_Length.sto", muscles=["b"])
    assert ma.lengths.shape == (5, 1)
    with pytest.raises(DataFileError, match="no moment-arm file for coordinate 'ankle'"):
        read_muscle_analysis(tmp_path, coordinates=["ankle"])
    with pytest.raises(DataFileError, match="no column 'c'"):
        read_muscle_analysis(tmp_path, muscles=["c"])
    _write(tmp_path / "run_MuscleAnalysis_Length.sto", "Length", t, ["a"], np.ones((5, 1)))
    with pytest.raises(DataFileError, match="several MuscleAnalysis outputs"):
        find_muscle_analysis(tmp_path)
    assert find_muscle_analysis(tmp_path, "run") == {"length": tmp_path / "run_MuscleAnalysis_Length.sto"}
    with pytest.raises(DataFileError, match="did you mean 'walk'"):
        find_muscle_analysis(tmp_path, "wlk")


MUSCLES = ["tib_ant_r", "soleus_r", "med_gas_r", "lat_gas_r", "rect_fem_r", "vas_lat_r", "bifemsh_r"]


@pytest.mark.requires_data
@needs_opensim
def test_run_with_muscle_analysis_inputs_matches_bspline_run(tmp_path):
    """walk36 10-11 s: a run from MuscleAnalysis lengths/moment arms (OpenSim) against the same run
    from the B-splines of the imported gait2392 model, on the same poses."""
    import math

    from nmsctl.importers import import_osim
    from nmsctl.io.sto import read_table, write_sto
    from nmsctl.opensim_bridge import run_muscle_analysis
    from nmsctl.pipeline import run_setup
    from nmsctl.setup.model_xml import write_model
    from nmsctl.setup.run_xml import read_run_setup

    osim = shared_path("gait-ceinms-rt", "gait2392.osim")
    trial = shared_path("gait-ceinms-rt", "walk36")
    # the IK pose with only the three coordinates the B-splines vary (the others at their default 0)
    ik = read_table(trial / "ik.sto")
    keep = ["knee_angle_r", "ankle_angle_r", "hip_flexion_r"]
    data = np.where(np.isin(ik.labels, keep)[None, :], ik.data, 0.0)
    write_sto(tmp_path / "ik3.sto", ik.time, data, ik.labels, name="Coordinates", in_degrees=True)
    files = run_muscle_analysis(osim, tmp_path / "ik3.sto", tmp_path / "ma", muscles=MUSCLES,
                                coordinates=["knee_angle_r", "ankle_angle_r"], start=10.0, end=11.0, name="walk36")
    ma = read_muscle_analysis(tmp_path / "ma")
    assert ma.lengths.shape == (101, len(MUSCLES)) and set(ma.moment_arms) == {"knee_angle_r", "ankle_angle_r"}
    res = import_osim(osim, ["knee_angle_r", "ankle_angle_r"], muscles=MUSCLES, extra_coordinates=["hip_flexion_r"],
                      ranges={"ankle_angle_r": (math.radians(-40), math.radians(30)),
                              "hip_flexion_r": (math.radians(-40), math.radians(60))}, validation_poses=0)
    write_model(res.model, tmp_path / "model.xml")

    def setup(kinematics):
        return f"""<?xml version="1.0"?>
<nmsctlRun version="1">
  <model>model.xml</model>
  <tendon>stiff</tendon>
  <trial name="t">
    <excitations file="{trial / 'emgFilt.sto'}"><mtu name="bifemsh_r"><channel>bifemlh_r</channel></mtu></excitations>
    {kinematics}
    <jointMoments file="{trial / 'id.sto'}"/>
    <timeRange start="10.0" end="11.0"/>
  </trial>
</nmsctlRun>
"""
    (tmp_path / "spl.xml").write_text(setup(f'<jointAngles file="{tmp_path / "ik3.sto"}"/>'))
    (tmp_path / "ma.xml").write_text(setup(
        f'<mtuLengths file="{files["length"]}"/>'
        f'<momentArms dof="knee_angle_r" file="{files["knee_angle_r"]}"/>'
        f'<momentArms dof="ankle_angle_r" file="{files["ankle_angle_r"]}"/>'))
    (r_spl,) = run_setup(read_run_setup(tmp_path / "spl.xml"))
    (r_ma,) = run_setup(read_run_setup(tmp_path / "ma.xml"))
    assert r_ma.time == pytest.approx(r_spl.time)
    dl = np.abs(r_ma.arrays["mtu_length"] - r_spl.arrays["mtu_length"]).max(axis=0) * 1e3
    dr = np.abs(r_ma.arrays["moment_arms"] - r_spl.arrays["moment_arms"]).max(axis=(0, 2)) * 1e3
    dm = np.sqrt(np.mean((r_ma.arrays["joint_moments"] - r_spl.arrays["joint_moments"]) ** 2, axis=0))
    print("\nMuscleAnalysis vs B-splines, walk36 10-11 s: max |dL| mm", {m: round(float(v), 3) for m, v in zip(MUSCLES, dl)},
          "max |dr| mm", {m: round(float(v), 3) for m, v in zip(MUSCLES, dr)}, "moment RMS difference N*m", dm.round(3))
    # the gastrocnemii cross their conditional path point (a 0.36 mm jump at knee 45 deg) in this
    # window: the spline smooths the jump there; everything else agrees closely
    gas = np.isin(MUSCLES, ["med_gas_r", "lat_gas_r"])
    assert dl[~gas].max() < 0.02 and dr[~gas].max() < 0.5
    assert dl[gas].max() < 0.5 and dr[gas].max() < 5.0
    assert np.all(dm < 0.01 * np.sqrt(np.mean(r_spl.arrays["joint_moments"] ** 2, axis=0)))
