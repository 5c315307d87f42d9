"""CEINMS-RT spline coefficient files and subjects: layout, checks against OpenSim geometry, import."""
from __future__ import annotations

import importlib.util

import numpy as np
import pytest
from cases import cli_group
from click.testing import CliRunner
from conftest import shared_path

from nmsctl.errors import DataFileError, SetupError
from nmsctl.importers import import_ceinms_rt
from nmsctl.io.ceinms_rt import read_spline_coefficients, read_spline_directory
from nmsctl.kinematics import SplineGrid, evaluate_bspline
from nmsctl.setup.model_xml import read_model, write_model

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="needs the opensim package (pip install 'nmsctl[opensim]')")
RT = "gait-ceinms-rt"


@pytest.mark.requires_data
def test_coefficient_file_layout():
    files = read_spline_directory(shared_path(RT, "spline_coefficients"))
    assert [f.path.name for f in files] == [f"LowerLimbModel_Coefficients_{i}.txt" for i in range(4)]
    by = {f.path.name[-5]: f for f in files}
    two = by["1"]
    assert two.subject == "LowerLimbModel" and two.dofs == ["ankle_angle_r", "knee_angle_r"]
    assert two.lower == pytest.approx([-1.570796, -2.094395]) and two.upper == pytest.approx([1.570796, 0.174533])
    assert list(two.n_intervals) == [9, 9] and two.muscles == ["med_gas_r", "lat_gas_r"]
    assert two.coefficients.shape == (2, 12, 12)
    # the rows carry (n + 4)(n + 3) values of intermediate arrays after the coefficients
    assert all(f.extra_values == 13 * 12 for f in files)
    g = two.spline_group()
    assert list(g.n_nodes) == [10, 10] and g.dofs == ("ankle_angle_r", "knee_angle_r")


@pytest.mark.requires_data
def test_ceinms_rt_splines_reproduce_opensim_grid_lengths():
    """Layout check without OpenSim: the same gait2392 geometry as opensim-reference's grid."""
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(shared_path("opensim-reference", "mtu_grid_gait2392.csv"))
    worst = 0.0
    for f in read_spline_directory(shared_path(RT, "spline_coefficients")):
        g = f.spline_group()
        grid = SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes)
        for i, m in enumerate(g.mtus):
            d = df[df["muscle"] == m]
            cols = {"knee_angle_r": np.radians(d["knee_angle_r_deg"].to_numpy()),
                    "ankle_angle_r": np.radians(d["ankle_angle_r_deg"].to_numpy()),
                    "hip_flexion_r": np.zeros(len(d))}
            L, _, _ = evaluate_bspline(grid, g.coefficients[i], np.column_stack([cols[x] for x in g.dofs]), derivatives=0)
            err = np.abs(L - d["mtu_length_m"].to_numpy()).max() * 1e3
            print(f"{m:10s} {'+'.join(g.dofs):28s} max |dL| {err:.3f} mm")
            worst = max(worst, err)
    # CEINMS-RT's own fit: 9 intervals over +-90 deg (ankle) and 130 deg (knee); a wrong layout
    # (axis order, 1/6 scaling) is off by centimetres
    assert worst < 0.4


@pytest.mark.requires_data
@needs_opensim
def test_ceinms_rt_splines_against_opensim_at_random_poses():
    from nmsctl.opensim_bridge import OpenSimPaths

    rng = np.random.default_rng(20261212)
    osim = shared_path(RT, "gait2392.osim")
    for f in read_spline_directory(shared_path(RT, "spline_coefficients")):
        g = f.spline_group()
        grid = SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes)
        q = np.column_stack([rng.uniform(0.8 * lo, 0.8 * hi, 100) for lo, hi in zip(g.lower, g.upper)])
        paths = OpenSimPaths(osim, g.mtus, list(g.dofs))
        ref = paths.lengths(q)
        L, _, _ = evaluate_bspline(grid, g.coefficients, q, derivatives=0)
        err = np.abs(L - ref).max(axis=0) * 1e3
        print(f.path.name, {m: round(float(e), 3) for m, e in zip(g.mtus, err)})
        assert err.max() < 0.5


def _write_file(tmp_path, text):
    p = tmp_path / "c.txt"
    p.write_text(text)
    return p


def test_malformed_coefficient_files_are_reported_with_line(tmp_path):
    head = "Name of the subject\tNumber of DOF\tNumbers of Muscle\nS\t1\t2\n\nq -1 1 2\n\na\tb\t\nMuscle number\tCoefficients\n"
    ok_row = "\t".join(["0"] + ["0.1"] * 5)
    p = _write_file(tmp_path, head + ok_row + "\n" + "\t".join(["1"] + ["0.2"] * 5) + "\n")
    f = read_spline_coefficients(p)
    assert f.coefficients.shape == (2, 5) and f.coefficients[1] == pytest.approx(0.2 * 6)
    with pytest.raises(DataFileError) as e:
        read_spline_coefficients(_write_file(tmp_path, head + ok_row + "\n" + "1\t0.2\t0.2\n"))
    assert f"{tmp_path / 'c.txt'}:9" in str(e.value) and "needs 5 = 5" in str(e.value)
    with pytest.raises(DataFileError, match="2 muscle names but the header says 3"):
        read_spline_coefficients(_write_file(tmp_path, head.replace("S\t1\t2", "S\t1\t3") + ok_row))
    with pytest.raises(DataFileError, match="expected 'dofName min max nIntervals'"):
        read_spline_coefficients(_write_file(tmp_path, head.replace("q -1 1 2", "q -1 x 2") + ok_row))
    with pytest.raises(DataFileError, match="file ends before the coefficients of muscle 'b'"):
        read_spline_coefficients(_write_file(tmp_path, head + ok_row + "\n"))
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(DataFileError, match="no CEINMS-RT spline coefficient files"):
        read_spline_directory(empty)


@pytest.mark.requires_data
def test_import_calibrated_subject(tmp_path):
    res = import_ceinms_rt(shared_path(RT, "subject_calibrated.xml"), shared_path(RT, "spline_coefficients"),
                           em_delay=0.1)
    m = res.model
    assert m.dof_names == ["ankle_angle_r", "knee_angle_r", "hip_flexion_r"]
    assert len(m.mtus) == 11 and set(m.mtu_names) == {x for d in m.dofs for x in d.mtus}
    assert {g.dofs for g in m.spline_groups} == {("ankle_angle_r",), ("ankle_angle_r", "knee_angle_r"),
                                                 ("hip_flexion_r", "knee_angle_r"), ("knee_angle_r",)}
    assert all(mt.em_delay == 0.1 for mt in m.mtus)
    # CEINMS-RT leaves uncalibrated MTUs at A = 0.1; nmsctl's exponential model needs A <= 0
    assert any("shapeFactor 0.1 of 7 MTUs" in w for w in res.warnings)
    assert all(-3 < mt.shape_factor <= 0 for mt in m.mtus)
    sol = m.mtu("soleus_r")
    assert sol.strength_coefficient == pytest.approx(0.50000658823958) and sol.damping == 0.5
    assert "forceVelocity" in m.curves
    out = tmp_path / "rt.xml"
    write_model(m, out)
    back = read_model(out)
    assert back.mtu_names == m.mtu_names and len(back.spline_groups) == 4
    assert back.mtu("tib_ant_r").pennation_angle == pytest.approx(m.mtu("tib_ant_r").pennation_angle)


@pytest.mark.requires_data
def test_import_ceinms_rt_cli_and_missing_splines(tmp_path):
    out = tmp_path / "rt.xml"
    r = CliRunner().invoke(cli_group(), ["import-ceinms-rt", str(shared_path(RT, "subject_uncalibrated.xml")),
                                         "--splines", str(shared_path(RT, "spline_coefficients")), "-o", str(out)])
    assert r.exit_code == 0, r.output
    m = read_model(out)
    assert m.provenance["import_command"].startswith("nmsctl import-ceinms-rt")
    assert any(k.startswith("input:") and k.endswith("LowerLimbModel_Coefficients_2.txt") for k in m.provenance)
    # a DOF's MTU without a spline over that DOF
    only_one = tmp_path / "one"
    only_one.mkdir()
    (only_one / "c.txt").write_text(shared_path(RT, "spline_coefficients", "LowerLimbModel_Coefficients_0.txt").read_text())
    with pytest.raises(SetupError, match="MTU 'med_gas_r' has no spline"):
        import_ceinms_rt(shared_path(RT, "subject_calibrated.xml"), only_one)
