"""DeGroote–Fregly 2016 and Thelen 2003 curve sets: exact formulas, their tables, selection in the
model XML, and muscle mechanics against OpenSim 4.6 (reference files, and OpenSim itself when
installed)."""
from __future__ import annotations

import importlib.util
import json
import math

import numpy as np
import pytest
from conftest import shared_path

from nmsctl.errors import SetupError
from nmsctl.mtu.curves import (
    CURVE_NAMES,
    CURVE_SET_PARAMETERS,
    Curve,
    CurveSet,
    DeGrooteFregly2016Curves,
    Thelen2003Curves,
    analytic_curve_set,
    analytic_curves,
)
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic, solve_stiff
from nmsctl.setup.model_xml import read_model, write_model

HAVE_OPENSIM = importlib.util.find_spec("opensim") is not None
needs_opensim = pytest.mark.skipif(not HAVE_OPENSIM, reason="needs the opensim package (pip install 'nmsctl[opensim]')")
ANALYTIC = ("deGrooteFregly2016", "thelen2003")
#: Issue 3 acceptance: max tendon-force error on converged frames, in % of max isometric force.
TOL_FORCE_PCT = 0.5


# --------------------------------------------------------------------------------------------
# Tables vs exact formulas
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ANALYTIC)
def test_hermite_tables_match_the_exact_curves(name, rng):
    exact = analytic_curves(name)
    table = CurveSet.named(name)
    assert table.name == name
    for key in CURVE_NAMES:
        curve = getattr(table, key)
        assert curve.kind == "hermite"
        lo, hi = curve.x[1], curve.x[-1]
        u = np.concatenate([rng.uniform(lo - 0.2, hi + 0.2, 20000), curve.x[1:]])
        f, df = exact.value(key, u), exact.derivative(key, u)
        scale = np.maximum(1.0, np.abs(f))
        assert np.max(np.abs(curve(u) - f) / scale) < 2e-7, key
        # derivatives: exact at the knots, close in between (the kernels use them for Newton)
        assert np.max(np.abs(curve.derivative(u) - df) / np.maximum(1.0, np.abs(df))) < 1e-4, key


def test_curve_tables_keep_kinks_exact():
    th = analytic_curves("thelen2003")
    cs = analytic_curve_set(th)
    # passive: zero up to l = 1, then rising; tendon: zero up to zero strain; fv kink at v = 0
    assert cs.passive_force_length(np.array([0.3, 0.9, 1.0])) == pytest.approx([0, 0, 0], abs=1e-15)
    assert cs.passive_force_length.derivative(1.0 - 1e-9) == pytest.approx(0.0, abs=1e-12)
    kpe, e0 = 5.0, 0.6
    assert cs.passive_force_length.derivative(1.0) == pytest.approx(kpe / e0 / math.expm1(kpe), rel=1e-9)
    assert cs.tendon_force_strain(np.array([-0.01, 0.0])) == pytest.approx([0, 0], abs=1e-15)
    assert cs.force_velocity.derivative(-1e-12) == pytest.approx(1 + 1 / 0.25, rel=1e-6)
    assert cs.force_velocity.derivative(0.0) == pytest.approx(2 + 2 / 0.25, rel=1e-6)


def test_thelen_tendon_constants_are_the_published_ones():
    etoe, klin = Thelen2003Curves(FmaxTendonStrain=0.04).toe
    # Thelen (2003): eps_toe = 0.609 eps0, k_lin = 1.712 / eps0, F_toe = 0.33, f(eps0) = 1
    assert etoe == pytest.approx(0.609 * 0.04, rel=1e-3)
    assert klin == pytest.approx(1.712 / 0.04, rel=1e-3)
    cs = CurveSet.named("thelen2003")
    assert cs.tendon_force_strain(0.04) == pytest.approx(1.0, abs=1e-9)
    assert cs.tendon_force_strain(etoe) == pytest.approx(0.33, abs=1e-9)


def test_degroote_values_at_landmarks():
    cs = CurveSet.named("deGrooteFregly2016")
    assert cs.active_force_length(1.0) == pytest.approx(1.0, abs=2e-3)  # the published fit peaks near 1
    assert cs.passive_force_length(0.2) == pytest.approx(0.0, abs=1e-12)
    assert cs.passive_force_length(1.6) == pytest.approx(1.0, abs=1e-9)
    assert cs.force_velocity(np.array([-1.0, 0.0])) == pytest.approx([0.0, 1.0], abs=1e-12)
    assert cs.tendon_force_strain(0.049) == pytest.approx(1.0, abs=1e-9)
    dgf = DeGrooteFregly2016Curves(tendon_strain_at_one_norm_force=0.06, active_force_width_scale=1.5)
    assert dgf.value("tendon_force_strain", 0.06) == pytest.approx(1.0, abs=1e-12)
    # the width scale stretches the active curve about l = 1
    base = DeGrooteFregly2016Curves()
    assert dgf.value("active_force_length", 1.0 + 1.5 * 0.3) == pytest.approx(base.value("active_force_length", 1.3))


@pytest.mark.requires_data
def test_degroote_curves_match_opensim_samples():
    import pandas as pd

    df = pd.read_csv(shared_path("opensim-reference", "curves_DeGrooteFregly2016.csv"))
    cs = CurveSet.named("deGrooteFregly2016")
    names = {"active_force_length": ("active_force_length", lambda x: x),
             "passive_force_length": ("passive_force_length", lambda x: x),
             "force_velocity": ("force_velocity", lambda x: x),
             "tendon_force_length": ("tendon_force_strain", lambda x: x - 1.0)}
    for osim_name, (ours, to_x) in names.items():
        g = df[df["curve"] == osim_name]
        assert len(g) > 100
        got = getattr(cs, ours)(to_x(g["x"].to_numpy()))
        assert np.max(np.abs(got - g["value"].to_numpy())) < 1e-7, osim_name


@pytest.mark.requires_data
def test_curve_parameter_defaults_are_opensims():
    ref = json.loads(shared_path("opensim-reference", "curve_params.json").read_text())
    ours = {"forceVelocityScale"}  # nmsctl's own parameter of every analytic set, not OpenSim's
    for key, value in CURVE_SET_PARAMETERS["thelen2003"].items():
        if key not in ours:
            assert ref["Thelen2003Muscle"][key] == pytest.approx(value), key
    for key, value in CURVE_SET_PARAMETERS["deGrooteFregly2016"].items():
        if key not in ours:
            assert ref["DeGrooteFregly2016Muscle"][key] == pytest.approx(value), key


def test_named_sets_validate_names_and_parameters():
    with pytest.raises(ValueError, match="did you mean 'thelen2003'"):
        CurveSet.named("thelen")
    with pytest.raises(ValueError, match="unknown parameter"):
        CurveSet.named("thelen2003", tendon_strain_at_one_norm_force=0.05)
    with pytest.raises(ValueError, match="Flen"):
        CurveSet.named("thelen2003", Flen=0.9)
    with pytest.raises(ValueError, match="takes no parameters"):
        CurveSet.named("ceinms", Af=0.3)
    assert CurveSet.named("ceinms").name == "ceinms-default"
    # cached per parameter values, and different parameters give different tables
    assert CurveSet.named("thelen2003") is CurveSet.named("thelen2003")
    assert CurveSet.named("thelen2003", FmaxTendonStrain=0.033) != CurveSet.named("thelen2003")


def test_hermite_curve_basics():
    c = Curve.from_hermite([0.0, 1.0, 2.0], [0.0, 1.0, 0.0], [1.0, 0.0, -1.0], name="bump")
    assert c(np.array([0.0, 1.0, 2.0])) == pytest.approx([0.0, 1.0, 0.0])
    assert c(-1.0) == pytest.approx(-1.0) and c(3.0) == pytest.approx(-1.0)  # linear beyond the ends
    assert c.derivative(-5.0) == pytest.approx(1.0) and c.derivative(5.0) == pytest.approx(-1.0)
    s = c.scaled(2.0)
    assert s.kind == "hermite" and s(0.5) == pytest.approx(2 * c(0.5))
    assert "hermite" in repr(c)
    with pytest.raises(ValueError, match="strictly increasing"):
        Curve.from_hermite([0.0, 0.0], [0, 1], [0, 0])
    with pytest.raises(ValueError, match="same length"):
        Curve.from_hermite([0.0, 1.0], [0, 1], [0])


# --------------------------------------------------------------------------------------------
# Model XML
# --------------------------------------------------------------------------------------------
def _tiny_model_xml(defaults: str) -> str:
    return f"""<?xml version="1.0"?>
<nmsctlModel name="m" version="1">
  <defaults>{defaults}
    <c1>-0.5</c1><c2>-0.5</c2><shapeFactor>-1</shapeFactor>
  </defaults>
  <mtuSet><mtu name="a"><optimalFibreLength>0.1</optimalFibreLength><pennationAngle>5</pennationAngle>
    <tendonSlackLength>0.2</tendonSlackLength><maxIsometricForce>1000</maxIsometricForce></mtu></mtuSet>
  <dofSet><dof name="knee"><mtus>a</mtus></dof></dofSet>
</nmsctlModel>
"""


def test_curve_set_round_trips_through_the_model_xml(tmp_path):
    p = tmp_path / "m.xml"
    p.write_text(_tiny_model_xml("<curveSet>thelen2003</curveSet>"
                                 "<curveParameters><FmaxTendonStrain>0.033</FmaxTendonStrain><Af>0.3</Af></curveParameters>"))
    m = read_model(p)
    assert m.curve_set == "thelen2003" and m.curve_parameters == {"FmaxTendonStrain": 0.033, "Af": 0.3}
    write_model(m, tmp_path / "m2.xml")
    m2 = read_model(tmp_path / "m2.xml")
    assert m2.curve_set == "thelen2003" and m2.curve_parameters == m.curve_parameters
    from nmsctl.pipeline import curve_set

    assert curve_set(m2) == CurveSet.named("thelen2003", FmaxTendonStrain=0.033, Af=0.3)


@pytest.mark.parametrize("defaults, needles", [
    ("<curveSet>thelen2004</curveSet>", ["curveSet", "thelen2004", "did you mean 'thelen2003'"]),
    ("<curveSet>thelen2003</curveSet><curveParameters><tendon_strain_at_one_norm_force>0.05"
     "</tendon_strain_at_one_norm_force></curveParameters>",
     ["not a parameter of curve set 'thelen2003'", "deGrooteFregly2016"]),
    ("<curveSet>deGrooteFregly2016</curveSet><curveParameters><Kshape>1</Kshape></curveParameters>",
     ["Kshape", "did you mean"]),
    ("<curveSet>thelen2003</curveSet><curveParameters><Flen>0.5</Flen></curveParameters>",
     ["Flen = 0.5 must be > 1"]),
    ("<curveParameters><Af>0.3</Af></curveParameters>", ["curve set 'ceinms'", "it takes none"]),
])
def test_bad_curve_sets_are_reported_with_file_and_line(tmp_path, defaults, needles):
    p = tmp_path / "m.xml"
    p.write_text(_tiny_model_xml(defaults))
    with pytest.raises(SetupError) as e:
        read_model(p)
    msg = str(e.value)
    assert f"{p}:3" in msg, msg  # the <defaults> line
    for n in needles:
        assert n in msg, msg


# --------------------------------------------------------------------------------------------
# Muscle mechanics vs OpenSim's computeEquilibrium (reference files)
# --------------------------------------------------------------------------------------------
def _reference(cls):
    pd = pytest.importorskip("pandas")
    d = pd.read_csv(shared_path("opensim-reference", f"ref_{cls}_static.csv"))
    p = pd.read_csv(shared_path("opensim-reference", "params.csv")).set_index("muscle")
    muscles = list(dict.fromkeys(d["muscle"]))
    piv = lambda c: d.pivot(index="frame", columns="muscle", values=c)[muscles].to_numpy()  # noqa: E731
    pp = p.loc[muscles]
    params = MTUParameters.from_arrays(
        names=muscles, optimal_fibre_length=pp["optimal_fiber_length"], pennation_at_optimal=pp["pennation_angle_at_optimal"],
        tendon_slack_length=pp["tendon_slack_length"], max_isometric_force=pp["max_isometric_force"],
        max_contraction_velocity=pp["max_contraction_velocity"], damping=0.0, percentage_change=0.0)
    return muscles, piv, params, pp


@pytest.mark.requires_data
@pytest.mark.parametrize("cls, name", [("DeGrooteFregly2016Muscle", "deGrooteFregly2016"),
                                       ("Thelen2003Muscle", "thelen2003")])
def test_static_equilibrium_matches_opensim_reference(cls, name):
    muscles, piv, params, pp = _reference(cls)
    a, lmt = piv("activation"), piv("mtu_length")
    assert a.shape == (300, 10)
    t = np.arange(a.shape[0]) * 0.01
    s = solve_elastic(t, a, lmt, params, CurveSet.named(name), initial_velocity="zero", max_passes=1)
    conv = piv("converged").astype(bool)
    fmax = pp["max_isometric_force"].to_numpy()
    err_f = np.abs(s.force - piv("tendon_force")) / fmax * 100
    err_l = np.abs(s.fibre_length - piv("fiber_length"))
    err_fa = np.abs(s.active_force - piv("active_fiber_force")) / fmax * 100
    print(f"\n{name} vs OpenSim {cls} computeEquilibrium, {conv.sum()} converged frames:")
    print(f"{'muscle':10s} {'max |dF_T| %Fmax':>17s} {'max |dl_M| mm':>14s} {'max |dF_act| %Fmax':>19s}")
    for j, m in enumerate(muscles):
        c = conv[:, j]
        print(f"{m:10s} {err_f[c, j].max():17.2e} {1e3 * err_l[c, j].max():14.2e} {err_fa[c, j].max():19.2e}")
    assert s.n_failed == 0
    assert err_f[conv].max() <= TOL_FORCE_PCT
    # in fact they agree to solver precision
    assert err_f[conv].max() < 1e-4
    assert np.abs(s.pennation - piv("pennation_angle"))[conv].max() < 1e-6
    np.testing.assert_allclose(s.norm_fibre_length[conv], piv("norm_fiber_length")[conv], atol=1e-6)


@pytest.mark.requires_data
def test_thelen_multipliers_match_opensim_reference():
    muscles, piv, params, pp = _reference("Thelen2003Muscle")
    cs = CurveSet.named("thelen2003")
    lf = piv("norm_fiber_length")
    np.testing.assert_allclose(cs.active_force_length(lf), piv("active_force_length_multiplier"), atol=1e-8)
    np.testing.assert_allclose(cs.passive_force_length(lf), piv("passive_force_multiplier"), atol=1e-8)
    np.testing.assert_allclose(cs.tendon_force_strain(piv("tendon_strain")) * pp["max_isometric_force"].to_numpy(),
                               piv("tendon_force"), rtol=1e-7, atol=1e-6)


def test_analytic_sets_run_in_both_solvers(rng):
    n, m = 200, 3
    t = np.arange(n) * 0.01
    a = np.clip(0.5 + 0.4 * np.sin(np.linspace(0, 6, n))[:, None] + 0 * rng.random((n, m)), 0.01, 1)
    p = MTUParameters.from_arrays(optimal_fibre_length=[0.05, 0.1, 0.08], pennation_at_optimal=[0.3, 0.1, 0.0],
                                  tendon_slack_length=[0.3, 0.2, 0.25], max_isometric_force=1000.0,
                                  damping=0.0, percentage_change=0.0)
    lmt = np.array([0.35, 0.3, 0.33]) + 0.02 * np.sin(np.linspace(0, 4, n))[:, None]
    for name in ANALYTIC:
        cs = CurveSet.named(name)
        el = solve_elastic(t, a, lmt, p, cs)
        st = solve_stiff(t, a, lmt, p, cs)
        assert el.n_failed == 0 and np.all(np.isfinite(el.force)) and np.all(el.force > 0)
        assert np.all(np.isfinite(st.force))
        np.testing.assert_allclose(el.residual, 0.0, atol=1e-5 * 1000)


# --------------------------------------------------------------------------------------------
# Directly against OpenSim, random inputs (needs the opensim package)
# --------------------------------------------------------------------------------------------
@needs_opensim
@pytest.mark.parametrize("cls, name, props", [
    ("DeGrooteFregly2016Muscle", "deGrooteFregly2016", {}),
    ("DeGrooteFregly2016Muscle", "deGrooteFregly2016",
     {"tendon_strain_at_one_norm_force": 0.06, "passive_fiber_strain_at_one_norm_force": 0.7,
      "active_force_width_scale": 1.3}),
    ("Thelen2003Muscle", "thelen2003", {}),
    ("Thelen2003Muscle", "thelen2003",  # gait2392's values
     {"FmaxTendonStrain": 0.033, "KshapeActive": 0.5, "KshapePassive": 4.0, "Af": 0.3, "Flen": 1.8}),
])
def test_static_equilibrium_matches_opensim_at_random_inputs(cls, name, props):
    from nmsctl.opensim_bridge import static_equilibrium

    rng = np.random.default_rng(20261212)
    m, n = 6, 60
    l0 = rng.uniform(0.04, 0.12, m)
    lts = rng.uniform(0.1, 0.4, m)
    phi0 = rng.uniform(0.0, 0.4, m)
    fmax = rng.uniform(300, 5000, m)
    params = {"max_isometric_force": fmax, "optimal_fiber_length": l0, "tendon_slack_length": lts,
              "pennation_angle_at_optimal": phi0, "max_contraction_velocity": np.full(m, 10.0)}
    a = rng.uniform(0.02, 1.0, (n, m))
    x = rng.uniform(0.45, 1.7, (n, m))  # target normalised fibre length of a rigid tendon
    lmt = lts * 1.01 + x * l0 * np.cos(phi0)
    ref = static_equilibrium(cls, params, a, lmt, props)
    p = MTUParameters.from_arrays(optimal_fibre_length=l0, pennation_at_optimal=phi0, tendon_slack_length=lts,
                                  max_isometric_force=fmax, damping=0.0, percentage_change=0.0)
    s = solve_elastic(np.arange(n) * 0.01, a, lmt, p, CurveSet.named(name, **props), initial_velocity="zero",
                      max_passes=1)
    c = ref["converged"]
    assert c.mean() > 0.9
    err = np.abs(s.force - ref["tendon_force"]) / fmax * 100
    print(f"\n{name} {props}: max tendon-force error {err[c].max():.2e} % Fmax over {c.sum()} frames")
    assert err[c].max() <= TOL_FORCE_PCT
    assert err[c].max() < 1e-3


@needs_opensim
def test_degroote_curve_functions_match_opensim():
    import opensim as osim

    mus = osim.DeGrooteFregly2016Muscle()
    cs = CurveSet.named("deGrooteFregly2016")
    for lf in np.linspace(0.25, 1.75, 31):
        assert cs.active_force_length(lf) == pytest.approx(mus.calcActiveForceLengthMultiplier(lf), abs=1e-8)
        assert cs.passive_force_length(lf) == pytest.approx(mus.calcPassiveForceMultiplier(lf), abs=1e-8)
        assert cs.passive_force_length.derivative(lf) == pytest.approx(mus.calcPassiveForceMultiplierDerivative(lf), rel=1e-6)
    for v in np.linspace(-1, 1, 21):
        assert cs.force_velocity(v) == pytest.approx(osim.DeGrooteFregly2016Muscle.calcForceVelocityMultiplier(v), abs=1e-8)
    for lt in np.linspace(0.99, 1.06, 15):
        assert cs.tendon_force_strain(lt - 1) == pytest.approx(mus.calcTendonForceMultiplier(lt), abs=1e-8)


# --------------------------------------------------------------------------------------------
# Millard2012: OpenSim's own curves sampled into point curves
# --------------------------------------------------------------------------------------------
def _millard_sampled(prm, m):
    """Point curves sampled from the first of ``m`` Millard muscles of OpenSim's equilibrium model
    (a muscle inside an initialised model: its curves follow its properties), and the model."""
    from nmsctl.mtu.model_inputs import _CURVE_ATTRS
    from nmsctl.opensim_bridge import _equilibrium_model, millard_point_curves

    model = _equilibrium_model("Millard2012EquilibriumMuscle", prm, m, None)
    points, errors = millard_point_curves(model[2][0])
    curves = CurveSet.ceinms_default().with_overrides(
        name="millard2012-sampled", **{_CURVE_ATTRS[k]: Curve(x, y, name=k) for k, (x, y) in points.items()})
    return curves, errors, model


@needs_opensim
@pytest.mark.requires_data
def test_sampled_millard_curves_reproduce_opensims_static_equilibrium():
    """nmsctl's elastic-tendon equilibrium with Millard2012's curves sampled from OpenSim agrees with
    the reference computeEquilibrium of OpenSim 4.6 on all 3000 frames (its edge cases too: fibres
    at the active curve's lower end with a nearly slack tendon)."""
    muscles, piv, params, pp = _reference("Millard2012EquilibriumMuscle")
    prm = {"max_isometric_force": pp.max_isometric_force.to_numpy(), "optimal_fiber_length": pp.optimal_fiber_length.to_numpy(),
           "tendon_slack_length": pp.tendon_slack_length.to_numpy(),
           "pennation_angle_at_optimal": pp.pennation_angle_at_optimal.to_numpy(),
           "max_contraction_velocity": pp.max_contraction_velocity.to_numpy()}
    curves, errors, _ = _millard_sampled(prm, len(muscles))
    assert max(errors.values()) < 5e-7  # interpolation error of the point curves, x Fmax
    a, lmt = piv("activation"), piv("mtu_length")
    s = solve_elastic(np.arange(a.shape[0]) * 0.01, a, lmt, params, curves, initial_velocity="zero", max_passes=1)
    conv = piv("converged").astype(bool)
    fmax = pp["max_isometric_force"].to_numpy()
    err_f = np.abs(s.force - piv("tendon_force")) / fmax * 100
    assert conv.all() and s.n_failed == 0
    assert err_f.max() < 1e-4, err_f.max()  # measured 1.4e-5 % Fmax
    # the fibre length too, where the force determines it: OpenSim holds a fibre at its minimum
    # length (0.4441 l0, where the active curve reaches 0) with a slack tendon, where nmsctl's
    # fibre may be shorter at the same (zero) force
    ref_l = piv("norm_fiber_length")
    determined = ref_l > 0.46
    assert determined.sum() > 2700
    np.testing.assert_allclose(s.norm_fibre_length[determined], ref_l[determined], atol=1e-6)
    np.testing.assert_allclose(curves.active_force_length(ref_l), piv("active_force_length_multiplier"), atol=1e-6)


@needs_opensim
def test_sampled_millard_curves_match_opensim_at_random_inputs():
    from nmsctl.opensim_bridge import static_equilibrium

    rng = np.random.default_rng(20261215)
    m, n = 6, 60
    l0, lts, phi0 = rng.uniform(0.04, 0.12, m), rng.uniform(0.1, 0.4, m), rng.uniform(0.0, 0.4, m)
    fmax = rng.uniform(300, 5000, m)
    prm = {"max_isometric_force": fmax, "optimal_fiber_length": l0, "tendon_slack_length": lts,
           "pennation_angle_at_optimal": phi0, "max_contraction_velocity": np.full(m, 10.0)}
    a = rng.uniform(0.02, 1.0, (n, m))
    lmt = lts * 1.01 + rng.uniform(0.5, 1.6, (n, m)) * l0 * np.cos(phi0)
    ref = static_equilibrium("Millard2012EquilibriumMuscle", prm, a, lmt)
    curves, _, _ = _millard_sampled(prm, m)
    p = MTUParameters.from_arrays(optimal_fibre_length=l0, pennation_at_optimal=phi0, tendon_slack_length=lts,
                                  max_isometric_force=fmax, damping=0.0, percentage_change=0.0)
    s = solve_elastic(np.arange(n) * 0.01, a, lmt, p, curves, initial_velocity="zero", max_passes=1)
    c = ref["converged"]
    assert c.mean() > 0.9
    err = np.abs(s.force - ref["tendon_force"]) / fmax * 100
    assert err[c].max() < 1e-3, err[c].max()
