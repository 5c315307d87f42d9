"""``nmsctl import-osim``: reading .osim files, spans, the B-spline importer, and end to end vs OpenSim."""
from __future__ import annotations

import importlib.util
import math
import shlex
import sys

import numpy as np
import pytest
from cases import MINI_OSIM as _MINI_OSIM
from cases import FakePaths, cli_group
from click.testing import CliRunner
from conftest import REPO, shared_path

from nmsctl.errors import NmsctlError, SetupError
from nmsctl.importers import import_osim
from nmsctl.io.osim import MUSCLE_DEFAULTS, read_osim
from nmsctl.kinematics import SplineGrid, evaluate_bspline
from nmsctl.setup.model_xml import read_model, write_model

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="needs the opensim package (pip install 'nmsctl[opensim]')")
GAIT2392 = ("gait-ceinms-rt", "gait2392.osim")
RAJAGOPAL = ("walk-rajagopal2016", "subject_walk_scaled.osim")
COMMITTED = REPO / "models" / "gait2392_knee_ankle_r.xml"


# --------------------------------------------------------------------------------------------
# Reading .osim files (lxml only)
# --------------------------------------------------------------------------------------------
@pytest.mark.requires_data
def test_read_gait2392_muscles_and_spans():
    osim = read_osim(shared_path(*GAIT2392))
    assert len(osim.muscles) == 92 and {m.class_name for m in osim.muscles.values()} == {"Thelen2003Muscle"}
    mg = osim.muscles["med_gas_r"]
    assert mg.parameters == pytest.approx({"max_isometric_force": 1558.0, "optimal_fiber_length": 0.06,
                                           "tendon_slack_length": 0.39, "pennation_angle_at_optimal": 0.29670597,
                                           "max_contraction_velocity": 10.0})
    assert mg.properties["FmaxTendonStrain"] == pytest.approx(0.033)
    assert mg.defaults_used == ["fv_linear_extrap_threshold"]  # not in the file: the class default
    assert mg.properties["fv_linear_extrap_threshold"] == 0.95
    span = osim.spanned_coordinates
    assert span("med_gas_r") == ["knee_angle_r", "ankle_angle_r", "subtalar_angle_r"]
    assert span("soleus_r") == ["ankle_angle_r", "subtalar_angle_r"]
    assert span("vas_lat_r") == ["knee_angle_r"]
    assert span("rect_fem_r") == ["hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r"]
    assert span("glut_max1_r") == ["hip_flexion_r", "hip_adduction_r", "hip_rotation_r"]
    assert ("knee_angle_r", pytest.approx(-math.pi / 4, abs=1e-5)) in [(c, v) for c, v in mg.switches]
    spanning = osim.muscles_spanning(["knee_angle_r", "ankle_angle_r"])
    assert len(spanning) == 23 and all(m.endswith("_r") for m in spanning)
    assert osim.coordinates["knee_angle_r"].range == pytest.approx((-2.0943951, 0.17453293))


@pytest.mark.requires_data
def test_read_rajagopal_follows_the_patella_coupler():
    osim = read_osim(shared_path(*RAJAGOPAL))
    assert len(osim.muscles) == 80
    assert osim.independent("knee_angle_r_beta") == ["knee_angle_r"]
    # rectus femoris inserts on the patella, whose joint is driven by the coupled knee_angle_r_beta
    assert "knee_angle_r" in osim.spanned_coordinates("recfem_r")
    assert "knee_angle_r_beta" not in osim.spanned_coordinates("recfem_r")
    assert osim.spanned_coordinates("soleus_r") == ["ankle_angle_r"]  # subtalar is a weld here
    assert osim.muscles["recfem_r"].properties["fiber_damping"] == pytest.approx(0.01)
    assert "max_contraction_velocity" in osim.muscles["recfem_r"].defaults_used
    assert osim.muscles["recfem_r"].parameters["max_contraction_velocity"] == 10.0


def test_missing_tags_take_class_defaults_and_spans_follow_the_tree(tmp_path):
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    osim = read_osim(p)
    assert list(osim.muscles) == ["m1", "m2"]
    m1, m2 = osim.muscles["m1"], osim.muscles["m2"]
    assert m1.parameters["optimal_fiber_length"] == 0.08
    for key in ("max_isometric_force", "tendon_slack_length", "pennation_angle_at_optimal", "max_contraction_velocity"):
        assert m1.parameters[key] == MUSCLE_DEFAULTS[key] and key in m1.defaults_used
    assert m1.properties["tendon_strain_at_one_norm_force"] == 0.06
    assert m1.properties["passive_fiber_strain_at_one_norm_force"] == 0.6  # class default
    assert m2.parameters["max_isometric_force"] == 500.0
    assert osim.spanned_coordinates("m1") == ["knee_q"]
    assert osim.spanned_coordinates("m2") == ["hip_q", "knee_q"]
    assert osim.coordinates["hip_q"].default_value == pytest.approx(0.1)


def test_bad_osim_files_are_reported_with_file_and_line(tmp_path):
    p = tmp_path / "bad.osim"
    p.write_text(_MINI_OSIM.format(force="lots"))
    with pytest.raises(SetupError) as e:
        read_osim(p)
    assert f"{p}:" in str(e.value) and "'lots' is not a number" in str(e.value)
    q = tmp_path / "notosim.osim"
    q.write_text("<nmsctlModel/>")
    with pytest.raises(SetupError, match="not an OpenSim model"):
        read_osim(q)
    r = tmp_path / "frame.osim"
    r.write_text(_MINI_OSIM.format(force="1").replace("/bodyset/shank</socket_parent_frame><location>0 -0.1 0</location></PathPoint>\n"
                                                        "        </objects></PathPointSet></GeometryPath>\n        <optimal",
                                                        "/bodyset/shin</socket_parent_frame><location>0 -0.1 0</location></PathPoint>\n"
                                                        "        </objects></PathPointSet></GeometryPath>\n        <optimal"))
    with pytest.raises(SetupError, match="unknown frame '/bodyset/shin'"):
        read_osim(r)


# --------------------------------------------------------------------------------------------
# The importer with a synthetic length source (no OpenSim)
# --------------------------------------------------------------------------------------------


def test_importer_fits_and_reports_errors(tmp_path):
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    res = import_osim(p, ["knee_q"], extra_coordinates=["hip_q"], paths=FakePaths(["knee_q", "hip_q"]),
                      node_spacing=math.radians(5), validation_poses=100, curve_set="auto")
    m = res.model
    assert m.curve_set == "deGrooteFregly2016" and m.curve_parameters["tendon_strain_at_one_norm_force"] == 0.06
    assert m.dof_names == ["knee_q"] and m.dof("knee_q").mtus == ["m1", "m2"]
    assert [g.dofs for g in m.spline_groups] == [("knee_q",), ("knee_q", "hip_q")]
    mt = m.mtu("m1")
    assert mt.optimal_fibre_length == 0.08 and mt.percentage_change == 0.0 and mt.damping == 0.0
    fits = {f.name: f for f in res.fits}
    assert fits["m1"].max_length_error < 1e-7 and fits["m1"].max_moment_arm_error < 1e-5
    assert fits["m2"].max_length_error < 1e-6 and fits["m2"].max_moment_arm_error < 2e-5
    assert fits["m2"].max_moment_arm["knee_q"] == pytest.approx(0.03, rel=0.05)
    assert "rms fit" in res.table()
    out = tmp_path / "m.xml"
    write_model(m, out)
    back = read_model(out)
    g = back.spline_groups[1]
    assert np.all(np.isfinite(g.fit_max_error)) and np.all(np.isfinite(g.fit_max_moment_arm_error))
    # the spline reproduces the source between the samples
    q = np.column_stack([np.linspace(-1.9, -0.1, 50), np.linspace(-0.9, 0.9, 50)])
    L, r, _ = evaluate_bspline(SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes), g.coefficients, q, derivatives=1)
    ref = FakePaths(["knee_q", "hip_q"]).lengths(q)[:, 1]
    assert np.max(np.abs(L[:, 0] - ref)) < 1e-6
    assert np.max(np.abs(r[:, 0, 0] - 0.03 * np.sin(q[:, 0]) * np.cos(0.7 * q[:, 1]))) < 2e-5


def test_importer_rejects_bad_requests(tmp_path):
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    fake = FakePaths(["knee_q", "hip_q"])
    with pytest.raises(SetupError, match="'kne_q' is not in the model; did you mean 'knee_q'"):
        import_osim(p, ["kne_q"], paths=fake)
    with pytest.raises(SetupError, match="muscle 'm3' is not in the model"):
        import_osim(p, ["knee_q"], muscles=["m3"], paths=fake)
    with pytest.raises(SetupError, match="spans none of hip_q"):
        import_osim(p, ["hip_q"], muscles=["m1"], paths=fake)
    with pytest.raises(NmsctlError, match="range"):
        import_osim(p, ["knee_q"], ranges={"knee_q": (0.5, -0.5)}, paths=fake)
    with pytest.raises(NmsctlError, match="unknown curve set"):
        import_osim(p, ["knee_q"], curve_set="millard", paths=fake)


@pytest.mark.requires_data
def test_coupled_coordinates_are_refused_as_dofs():
    with pytest.raises(SetupError, match="is coupled to knee_angle_r; use that coordinate"):
        import_osim(shared_path(*RAJAGOPAL), ["knee_angle_r_beta"], kinematics=False)


def test_without_opensim_the_importer_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "opensim", None)  # makes `import opensim` fail
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    with pytest.raises(NmsctlError, match=r'pip install "nmsctl\[opensim\]"'):
        import_osim(p, ["knee_q"])
    r = CliRunner().invoke(cli_group(), ["import-osim", str(p), "--dofs", "knee_q", "-o", str(tmp_path / "x.xml")])
    assert r.exit_code == 2, r.output
    assert 'pip install "nmsctl[opensim]"' in r.output and "Traceback" not in r.output
    assert not (tmp_path / "x.xml").exists()
    # parameters only: no OpenSim needed
    r = CliRunner().invoke(cli_group(), ["import-osim", str(p), "--dofs", "knee_q", "--no-kinematics",
                                         "-o", str(tmp_path / "y.xml")])
    assert r.exit_code == 0, r.output
    m = read_model(tmp_path / "y.xml")
    assert m.spline_groups == [] and m.mtu_names == ["m1", "m2"] and m.curve_set == "deGrooteFregly2016"


def test_cli_reports_bad_range_syntax(tmp_path):
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    r = CliRunner().invoke(cli_group(), ["import-osim", str(p), "--dofs", "knee_q", "--range", "knee_q=-90",
                                         "--no-kinematics", "-o", str(tmp_path / "y.xml")])
    assert r.exit_code == 2 and "expected NAME=MIN:MAX in degrees" in r.output


# --------------------------------------------------------------------------------------------
# End to end with OpenSim: import gait2392.osim, compare with Muscle.getLength / computeMomentArm
# --------------------------------------------------------------------------------------------
# gait2392's quadriceps have a kink at full knee extension (a knot cluster of their moving-point
# splines at 0 rad); the conditional path-point switches come from the .osim file.
QUADRICEPS_KINK = {m: [0.0] for m in ("rect_fem_r", "vas_med_r", "vas_int_r", "vas_lat_r")}


@pytest.mark.requires_data
@needs_opensim
def test_import_gait2392_end_to_end_against_opensim(tmp_path):
    from nmsctl.opensim_bridge import OpenSimPaths

    osim_path = shared_path(*GAIT2392)
    out = tmp_path / "gait2392.xml"
    r = CliRunner().invoke(cli_group(), ["import-osim", str(osim_path), "--dofs", "knee_angle_r,ankle_angle_r",
                                         "--range", "ankle_angle_r=-40:30", "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert "rms fit" in r.output and "wrote" in r.output
    model = read_model(out)
    assert model.curve_set == "thelen2003" and model.curve_parameters["FmaxTendonStrain"] == pytest.approx(0.033)
    assert model.provenance["import_command"].startswith(f"nmsctl import-osim {osim_path} --dofs knee_angle_r,ankle_angle_r")
    assert len(model.mtus) == 23 and model.dof_names == ["knee_angle_r", "ankle_angle_r"]
    osim = read_osim(osim_path)
    dofs = ["knee_angle_r", "ankle_angle_r"]
    paths = OpenSimPaths(osim_path, model.mtu_names, dofs)
    rng = np.random.default_rng(20261212)
    n = 300
    q = np.column_stack([rng.uniform(-2.0943951, 0.17453293, n), rng.uniform(-0.6981, 0.5236, n)])
    ref_l = paths.lengths(q)
    ref_r = paths.moment_arms(q)  # OpenSim's computeMomentArm
    print(f"\ngait2392.osim imported (default 5-deg nodes), vs OpenSim at {n} random poses (mm)")
    print(f"{'muscle':11s} {'max|dL|':>8s} {'max|dr|':>8s} {'near kinks |dr|':>15s}")
    worst_l = worst_r = 0.0
    for g in model.spline_groups:
        grid = SplineGrid(g.dofs, g.lower, g.upper, g.n_nodes)
        cols = [dofs.index(d) for d in g.dofs]
        L, R, _ = evaluate_bspline(grid, g.coefficients, q[:, cols], derivatives=1)
        h = (g.upper - g.lower) / (g.n_nodes - 1)
        for i, m in enumerate(g.mtus):
            j = model.mtu_names.index(m)
            kinks = [(c, v) for c, v in osim.muscles[m].switches] + [("knee_angle_r", v) for v in QUADRICEPS_KINK.get(m, [])]
            near = np.zeros(n, bool)
            for c, v in kinks:
                if c in g.dofs:
                    near |= np.abs(q[:, dofs.index(c)] - v) <= 2 * h[g.dofs.index(c)]
            e_l = np.abs(L[:, i] - ref_l[:, j]) * 1e3
            e_r = np.max(np.abs(R[:, i, :] - ref_r[:, j, cols]), axis=1) * 1e3
            # DOFs outside the group: OpenSim's moment arm must be zero there
            other = [k for k in range(len(dofs)) if k not in cols]
            assert np.all(np.abs(ref_r[:, j, other]) < 1e-4), m
            far = ~near
            worst_l, worst_r = max(worst_l, e_l[far].max()), max(worst_r, e_r[far].max())
            print(f"{m:11s} {e_l[far].max():8.3f} {e_r[far].max():8.3f} {e_r[near].max() if near.any() else 0:15.3f}")
    print(f"worst away from kinks: length {worst_l:.3f} mm, moment arm {worst_r:.3f} mm")
    assert worst_l <= 0.5
    assert worst_r <= 1.0


@pytest.mark.requires_data
@needs_opensim
@pytest.mark.slow
def test_committed_gait2392_model_regenerates_from_its_recorded_command(tmp_path, monkeypatch):
    committed = read_model(COMMITTED)
    argv = shlex.split(committed.provenance["import_command"])
    assert argv[:2] == ["nmsctl", "import-osim"]
    i = argv.index("--output")
    argv[i + 1] = str(tmp_path / "again.xml")
    monkeypatch.chdir(REPO)
    r = CliRunner().invoke(cli_group(), argv[1:])
    assert r.exit_code == 0, r.output
    again = read_model(tmp_path / "again.xml")
    assert again.mtu_names == committed.mtu_names and again.dof_names == committed.dof_names
    for a, b in zip(again.mtus, committed.mtus):
        for k, v in vars(a).items():
            if k != "line":
                assert getattr(b, k) == pytest.approx(v), (a.name, k)
    for ga, gb in zip(again.spline_groups, committed.spline_groups):
        assert ga.dofs == gb.dofs and ga.mtus == gb.mtus
        np.testing.assert_allclose(ga.coefficients, gb.coefficients, rtol=0, atol=1e-12)


@pytest.mark.requires_data
@needs_opensim
def test_millard_muscles_get_their_own_curves_sampled_from_opensim(tmp_path):
    """A Millard2012 model (the Rajagopal walk's) keeps its own curves: OpenSim's quintic Bézier
    curves of its muscles, sampled into point curves that the model file carries."""
    import opensim as osim

    from nmsctl.opensim_bridge import millard_point_curves
    from nmsctl.pipeline import curve_set

    res = import_osim(shared_path(*RAJAGOPAL), ["ankle_angle_r"], muscles=["soleus_r", "tibant_r"], kinematics=False)
    m = res.model
    assert sorted(m.curves) == ["activeForceLength", "forceVelocity", "passiveForceLength", "tendonForceStrain"]
    assert "curve_set_choice" in m.provenance and "millard2012" in m.provenance["curve_set_choice"]
    assert not [w for w in res.warnings if "not implemented" in w]
    damping = read_osim(shared_path(*RAJAGOPAL)).muscles["soleus_r"].properties["fiber_damping"]
    assert damping == 0.01 and m.mtu("soleus_r").damping == damping and m.mtu("soleus_r").percentage_change == 0.0
    errors = {k: float(v.split()[0]) for k, v in (item.split(" ", 1) for item in
              m.provenance["curves"].split(": ", 1)[1].split(", "))}
    assert max(errors.values()) < 1e-6
    # the curves are this model's soleus' own (not the class defaults) and survive the model file
    model = osim.Model(str(shared_path(*RAJAGOPAL)))
    model.initSystem()
    soleus = osim.Millard2012EquilibriumMuscle.safeDownCast(model.getMuscles().get("soleus_r"))
    write_model(m, tmp_path / "m.xml")
    cs = curve_set(read_model(tmp_path / "m.xml"))
    for lm in np.linspace(0.3, 2.0, 37):
        assert cs.active_force_length(lm) == pytest.approx(soleus.getActiveForceLengthCurve().calcValue(lm), abs=1e-6)
        assert cs.passive_force_length(lm) == pytest.approx(soleus.getFiberForceLengthCurve().calcValue(lm), abs=1e-6)
    for v in np.linspace(-1.5, 1.5, 31):
        assert cs.force_velocity(v) == pytest.approx(soleus.getForceVelocityCurve().calcValue(v), abs=1e-6)
    for e in np.linspace(-0.01, 0.2, 43):
        assert cs.tendon_force_strain(e) == pytest.approx(soleus.getTendonForceLengthCurve().calcValue(1 + e), abs=1e-6)
    assert millard_point_curves(soleus)[0]["activeForceLength"][1].tolist() == m.curves["activeForceLength"][1].tolist()


def test_millard_curve_set_refuses_muscles_of_another_class(tmp_path):
    p = tmp_path / "mini.osim"
    p.write_text(_MINI_OSIM.format(force="500"))
    with pytest.raises(NmsctlError, match="are of another class"):
        import_osim(p, ["knee_q"], curve_set="millard2012", paths=FakePaths(["knee_q", "hip_q"]))
