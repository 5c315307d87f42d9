"""Tests of nmsctl.kinematics: tensor-product cubic B-splines for MTU length and moment arms."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import shared_path

from nmsctl.kinematics import (
    MTUSplineSet,
    SplineGrid,
    evaluate_bspline,
    fit_bspline,
    out_of_grid,
)

GRIDS = {
    1: SplineGrid(("knee",), [-2.0], [0.1], [7]),
    2: SplineGrid(("knee", "ankle"), [-2.0, -0.7], [0.1, 0.5], [7, 5]),
    3: SplineGrid(("hip", "knee", "ankle"), [-0.5, -2.0, -0.7], [1.5, 0.1, 0.5], [5, 6, 4]),
}


def random_angles(rng, grid, n):
    return np.column_stack([rng.uniform(lo, hi, n) for lo, hi in zip(grid.lower, grid.upper)])


def random_tensor_cubic(rng, nd):
    """A polynomial of degree <= 3 in each variable with its first and same-axis second derivatives."""
    powers = list(itertools.product(range(4), repeat=nd))
    weights = rng.normal(size=len(powers))

    def f(x):
        val = np.zeros(x.shape[0])
        d1 = np.zeros(x.shape)
        d2 = np.zeros(x.shape)
        for w, p in zip(weights, powers):
            mono = np.ones(x.shape[0])
            for j, e in enumerate(p):
                mono = mono * x[:, j] ** e
            val += w * mono
            for j, e in enumerate(p):
                others = np.ones(x.shape[0])
                for i, ei in enumerate(p):
                    if i != j:
                        others = others * x[:, i] ** ei
                if e >= 1:
                    d1[:, j] += w * e * x[:, j] ** (e - 1) * others
                if e >= 2:
                    d2[:, j] += w * e * (e - 1) * x[:, j] ** (e - 2) * others
        return val, d1, d2

    return f


def on_grid(f, axes):
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.column_stack([m.ravel() for m in mesh])
    return f(pts)[0].reshape(mesh[0].shape)


# ------------------------------------------------------------------------------------------
# Exact reproduction of cubics
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("nd", [1, 2, 3])
@pytest.mark.parametrize("sampling", ["nodes", "dense", "scattered"])
def test_cubic_reproduced_exactly(rng, nd, sampling):
    grid = GRIDS[nd]
    f = random_tensor_cubic(rng, nd)
    if sampling == "nodes":
        coef = fit_bspline(grid, on_grid(f, grid.nodes))
    elif sampling == "dense":
        # Sample grid offset from the nodes and denser than them.
        axes = tuple(
            np.linspace(lo, hi, 2 * int(n) + 3)[1:-1] for lo, hi, n in zip(grid.lower, grid.upper, grid.n_nodes)
        )
        axes = tuple(np.concatenate([[lo], a, [hi]]) for lo, hi, a in zip(grid.lower, grid.upper, axes))
        coef = fit_bspline(grid, on_grid(f, axes), points=axes)
    else:
        pts = random_angles(rng, grid, 40 * int(np.prod(grid.shape)))
        coef = fit_bspline(grid, f(pts)[0], points=pts)
    assert coef.shape == grid.shape
    q = random_angles(rng, grid, 300)
    length, r, dr = evaluate_bspline(grid, coef, q)
    val, d1, d2 = f(q)
    scale = np.abs(val).max()
    tol = 1e-10 if sampling != "scattered" else 1e-7
    np.testing.assert_allclose(length, val, atol=tol * scale)
    np.testing.assert_allclose(r, -d1, atol=tol * 10 * np.abs(d1).max())
    np.testing.assert_allclose(dr, -d2, atol=tol * 100 * np.abs(d2).max())


def test_node_interpolation_is_exact_for_any_data(rng):
    grid = GRIDS[2]
    data = rng.normal(size=(3, *[int(n) for n in grid.n_nodes]))
    coef = fit_bspline(grid, data)
    mesh = np.meshgrid(*grid.nodes, indexing="ij")
    length, _, _ = evaluate_bspline(grid, coef, np.column_stack([m.ravel() for m in mesh]), derivatives=0)
    np.testing.assert_allclose(length.T.reshape(data.shape), data, atol=1e-12)


@pytest.mark.parametrize("n_nodes, degree", [(2, 1), (3, 2)])
def test_coarse_grids_reproduce_what_they_can(rng, n_nodes, degree):
    """With 2 (3) nodes interpolation can only pin down a line (parabola)."""
    grid = SplineGrid(("q",), [0.2], [1.4], [n_nodes])
    poly = rng.normal(size=degree + 1)
    coef = fit_bspline(grid, np.polyval(poly, grid.nodes[0]))
    x = np.linspace(0.2, 1.4, 31)
    length, r, _ = evaluate_bspline(grid, coef, x[:, None])
    np.testing.assert_allclose(length, np.polyval(poly, x), atol=1e-12)
    np.testing.assert_allclose(r, -np.polyval(np.polyder(poly), x)[:, None], atol=1e-11)


def test_matches_scipy_bspline_convention(rng):
    """Coefficient i is the B-spline centred on node i-1, knots continuing 3 beyond each end."""
    from scipy.interpolate import NdBSpline

    grid = GRIDS[3]
    coef = rng.normal(size=grid.shape)
    knots = tuple(lo + h * np.arange(-3, int(n) + 3) for lo, h, n in zip(grid.lower, grid.h, grid.n_nodes))
    ref = NdBSpline(knots, coef, 3)
    q = random_angles(rng, grid, 200)
    length, r, dr = evaluate_bspline(grid, coef, q)
    np.testing.assert_allclose(length, ref(q), atol=1e-13)
    for j in range(3):
        nu = [0, 0, 0]
        nu[j] = 1
        np.testing.assert_allclose(r[:, j], -ref(q, nu=nu), atol=1e-12)
        nu[j] = 2
        np.testing.assert_allclose(dr[:, j], -ref(q, nu=nu), atol=1e-10)


# ------------------------------------------------------------------------------------------
# Derivatives against finite differences of the evaluated length
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("nd", [1, 2, 3])
def test_derivatives_match_finite_differences(rng, nd):
    grid = GRIDS[nd]
    coef = rng.normal(0.3, 0.02, size=(4, *grid.shape))
    # Keep the stencil inside the grid (clamping would flatten it).
    step1, step2 = 1e-6, 1e-4
    q = random_angles(rng, grid, 100)
    q = np.clip(q, grid.lower + 2 * step2, grid.upper - 2 * step2)
    _, r, dr = evaluate_bspline(grid, coef, q)
    for j in range(nd):
        e = np.zeros(nd)
        e[j] = 1.0
        lp1 = evaluate_bspline(grid, coef, q + step1 * e, derivatives=0)[0]
        lm1 = evaluate_bspline(grid, coef, q - step1 * e, derivatives=0)[0]
        np.testing.assert_allclose(r[:, :, j], -(lp1 - lm1) / (2 * step1), atol=1e-7)
        l0 = evaluate_bspline(grid, coef, q, derivatives=0)[0]
        lp2 = evaluate_bspline(grid, coef, q + step2 * e, derivatives=0)[0]
        lm2 = evaluate_bspline(grid, coef, q - step2 * e, derivatives=0)[0]
        # L''' jumps at knots, so the central second difference is only O(h) accurate there.
        fd2 = (lp2 - 2 * l0 + lm2) / step2**2
        np.testing.assert_allclose(dr[:, :, j], -fd2, atol=1e-3 * max(1.0, np.abs(fd2).max()))


# ------------------------------------------------------------------------------------------
# Fitting a smooth function, accuracy between the nodes
# ------------------------------------------------------------------------------------------
def smooth_length(x):
    """A smooth MTU-like length (metres) over (knee, ankle) in radians, with derivatives."""
    k, a = x[:, 0], x[:, 1]
    val = 0.4 + 0.03 * np.sin(1.3 * k + 0.4) + 0.02 * np.cos(2.0 * a) + 0.005 * k * a
    dk = 0.039 * np.cos(1.3 * k + 0.4) + 0.005 * a
    da = -0.04 * np.sin(2.0 * a) + 0.005 * k
    dkk = -0.0507 * np.sin(1.3 * k + 0.4)
    daa = -0.08 * np.cos(2.0 * a)
    return val, np.column_stack([dk, da]), np.column_stack([dkk, daa])


def test_smooth_fit_between_nodes(rng):
    grid = SplineGrid(("knee", "ankle"), np.deg2rad([-120.0, -40.0]), np.deg2rad([0.0, 30.0]), [13, 8])
    axes = tuple(np.linspace(lo, hi, 4 * int(n) - 3) for lo, hi, n in zip(grid.lower, grid.upper, grid.n_nodes))
    coef = fit_bspline(grid, on_grid(smooth_length, axes), points=axes)
    # Points halfway between nodes, where an interpolant is least constrained.
    mids = tuple(nodes[:-1] + np.diff(nodes) / 2 for nodes in grid.nodes)
    mesh = np.meshgrid(*mids, indexing="ij")
    q = np.column_stack([m.ravel() for m in mesh])
    length, r, dr = evaluate_bspline(grid, coef, q)
    val, d1, d2 = smooth_length(q)
    assert np.abs(length - val).max() < 1e-6  # metres: < 1 micrometre
    assert np.abs(r + d1).max() < 2e-5  # metres per radian
    assert np.abs(dr + d2).max() < 5e-4


def test_smoothing_reduces_noise(rng):
    grid = SplineGrid(("knee", "ankle"), [-2.0, -0.7], [0.0, 0.5], [9, 7])
    axes = tuple(np.linspace(lo, hi, 41) for lo, hi in zip(grid.lower, grid.upper))
    clean = on_grid(smooth_length, axes)
    noisy = clean + rng.normal(0, 1e-3, size=clean.shape)
    q = random_angles(rng, grid, 500)
    truth = smooth_length(q)[0]
    def max_error(data, smoothing):
        coef = fit_bspline(grid, data, points=axes, smoothing=smoothing)
        return np.abs(evaluate_bspline(grid, coef, q, derivatives=0)[0] - truth).max()

    assert max_error(noisy, 1.0) < 0.6 * max_error(noisy, 0.0)
    # Heavy smoothing tends to the penalty null space (one cubic per axis): it biases clean data.
    assert max_error(clean, 1e6) > 100 * max_error(clean, 0.0)


def test_scattered_and_grid_fits_agree(rng):
    grid = GRIDS[2]
    axes = tuple(np.linspace(lo, hi, 25) for lo, hi in zip(grid.lower, grid.upper))
    mesh = np.meshgrid(*axes, indexing="ij")
    pts = np.column_stack([m.ravel() for m in mesh])
    f = on_grid(smooth_length, axes)
    c_grid = fit_bspline(grid, np.stack([f, 2 * f]), points=axes)
    c_scat = fit_bspline(grid, np.stack([f.ravel(), 2 * f.ravel()]), points=pts)
    assert c_grid.shape == c_scat.shape == (2, *grid.shape)
    np.testing.assert_allclose(c_scat, c_grid, atol=1e-7)


# ------------------------------------------------------------------------------------------
# Clamping, NaN, shapes, serial vs parallel
# ------------------------------------------------------------------------------------------
def test_clamping_beyond_bounds(rng):
    grid = GRIDS[2]
    coef = rng.normal(size=(3, *grid.shape))
    inside = np.array([[grid.lower[0], 0.1], [grid.upper[0], grid.upper[1]], [-1.0, grid.lower[1]]])
    outside = np.array([[grid.lower[0] - 0.5, 0.1], [grid.upper[0] + 1.0, grid.upper[1] + 0.2], [-1.0, -5.0]])
    for a, b in zip(evaluate_bspline(grid, coef, inside), evaluate_bspline(grid, coef, outside)):
        np.testing.assert_array_equal(a, b)
    # Boundary derivatives are those of the spline there, not zero.
    assert np.all(np.abs(evaluate_bspline(grid, coef, outside)[1]) > 0)
    np.testing.assert_array_equal(out_of_grid(grid, outside), [2, 2])
    np.testing.assert_array_equal(out_of_grid(grid, inside), [0, 0])
    # Rounding at the bounds is not reported.
    np.testing.assert_array_equal(out_of_grid(grid, [[grid.upper[0] + 1e-12, grid.lower[1] - 1e-12]]), [0, 0])


def test_nan_angles_give_nan_frames(rng):
    grid = GRIDS[2]
    coef = rng.normal(size=(2, *grid.shape))
    q = np.array([[-1.0, 0.0], [np.nan, 0.0], [-1.0, 0.1]])
    length, r, dr = evaluate_bspline(grid, coef, q)
    assert np.isnan(length[1]).all() and np.isnan(r[1]).all() and np.isnan(dr[1]).all()
    assert np.isfinite(length[[0, 2]]).all() and np.isfinite(dr[[0, 2]]).all()
    np.testing.assert_array_equal(out_of_grid(grid, q), [0, 0])


def test_shapes_with_and_without_mtu_axis(rng):
    grid = GRIDS[3]
    q = random_angles(rng, grid, 11)
    coef = rng.normal(size=(5, *grid.shape))
    length, r, dr = evaluate_bspline(grid, coef, q)
    assert length.shape == (11, 5) and r.shape == (11, 5, 3) and dr.shape == (11, 5, 3)
    single = evaluate_bspline(grid, coef[2], q)
    assert single[0].shape == (11,) and single[1].shape == (11, 3) and single[2].shape == (11, 3)
    np.testing.assert_array_equal(single[0], length[:, 2])
    np.testing.assert_array_equal(single[2], dr[:, 2])
    l0, r0, dr0 = evaluate_bspline(grid, coef, q, derivatives=0)
    assert r0 is None and dr0 is None
    np.testing.assert_array_equal(l0, length)
    l1, r1, dr1 = evaluate_bspline(grid, coef, q, derivatives=1)
    assert dr1 is None
    np.testing.assert_array_equal(r1, r)
    # 1-D grid: a flat angle vector is accepted.
    g1 = GRIDS[1]
    c1 = rng.normal(size=(2, *g1.shape))
    x = random_angles(rng, g1, 7)
    np.testing.assert_array_equal(evaluate_bspline(g1, c1, x[:, 0])[0], evaluate_bspline(g1, c1, x)[0])
    # Empty trial.
    assert evaluate_bspline(grid, coef, np.empty((0, 3)))[1].shape == (0, 5, 3)
    # Fit shapes mirror the MTU axis.
    data = rng.normal(size=[int(n) for n in grid.n_nodes])
    assert fit_bspline(grid, data).shape == grid.shape
    assert fit_bspline(grid, np.stack([data] * 4)).shape == (4, *grid.shape)


def test_parallel_and_serial_paths_agree(rng):
    grid = GRIDS[2]
    coef = rng.normal(size=(22, *grid.shape))
    q = random_angles(rng, grid, 3000)  # above the parallel threshold
    big = evaluate_bspline(grid, coef, q)
    for i in range(0, 3000, 500):
        part = evaluate_bspline(grid, coef, q[i:i + 100])
        for a, b in zip(big, part):
            np.testing.assert_allclose(a[i:i + 100], b, rtol=0, atol=1e-15)


# ------------------------------------------------------------------------------------------
# Validation messages
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(names=("a",), lower=[1.0], upper=[0.5], n_nodes=[5]), r"lower = 1\.0 must be < upper = 0\.5"),
        (dict(names=("a",), lower=[0.0], upper=[1.0], n_nodes=[1]), r"n_nodes = 1 .*'a'.* >= 2"),
        (dict(names=("a",), lower=[0.0], upper=[1.0], n_nodes=[2.5]), r"n_nodes = 2\.5 .* integer"),
        (dict(names=("a", "b"), lower=[0.0], upper=[1.0, 1.0], n_nodes=[3, 3]), r"lower = \[0\.0\] must have one value per DOF"),
        (dict(names=tuple("abcde"), lower=[0] * 5, upper=[1] * 5, n_nodes=[3] * 5), r"names = .* 5 DOFs"),
        (dict(names=(), lower=[], upper=[], n_nodes=[]), r"names = \(\) has 0 DOFs"),
        (dict(names=("a", "a"), lower=[0, 0], upper=[1, 1], n_nodes=[3, 3]), r"duplicates"),
        (dict(names=("a",), lower=[np.nan], upper=[1.0], n_nodes=[3]), r"lower = nan .* finite"),
        (dict(names=("",), lower=[0.0], upper=[1.0], n_nodes=[3]), r"non-empty"),
    ],
)
def test_bad_grids_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SplineGrid(**kwargs)


def test_grid_properties():
    grid = SplineGrid(["knee", "ankle"], [-2.0, -1.0], [0.0, 0.5], [5, 4])
    assert grid.names == ("knee", "ankle")
    assert grid.shape == (7, 6)
    np.testing.assert_allclose(grid.h, [0.5, 0.5])
    np.testing.assert_allclose(grid.nodes[1], [-1.0, -0.5, 0.0, 0.5])
    assert grid == SplineGrid(("knee", "ankle"), [-2.0, -1.0], [0.0, 0.5], [5, 4])
    assert hash(grid) == hash(SplineGrid(("knee", "ankle"), [-2.0, -1.0], [0.0, 0.5], [5, 4]))
    assert grid != SplineGrid(("knee", "ankle"), [-2.0, -1.0], [0.0, 0.5], [5, 5])
    with pytest.raises((AttributeError, TypeError)):
        grid.names = ("x",)
    with pytest.raises(ValueError):
        grid.lower[0] = 3.0


def test_bad_fit_and_evaluate_inputs(rng):
    grid = GRIDS[2]
    nodes = [int(n) for n in grid.n_nodes]
    with pytest.raises(ValueError, match=r"lengths has shape \(3, 3\)"):
        fit_bspline(grid, np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"points for DOF 'knee' spans .* outside the grid"):
        fit_bspline(grid, np.zeros(nodes), points=(grid.nodes[0] + 0.5, grid.nodes[1]))
    with pytest.raises(ValueError, match=r"strictly ascending"):
        fit_bspline(grid, np.zeros(nodes), points=(grid.nodes[0][::-1], grid.nodes[1]))
    with pytest.raises(ValueError, match=r"non-finite"):
        fit_bspline(grid, np.full(nodes, np.nan))
    with pytest.raises(ValueError, match=r"smoothing = -1\.0"):
        fit_bspline(grid, np.zeros(nodes), smoothing=-1)
    with pytest.raises(ValueError, match=r"points has shape \(4, 3\)"):
        fit_bspline(grid, np.zeros(4), points=np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"points \(30 scattered samples\) do not determine"):
        x = np.linspace(-1.0, 0.0, 30)
        fit_bspline(grid, np.zeros(30), points=np.column_stack([x, np.full(30, 0.2)]))
    with pytest.raises(ValueError, match=r"coefficients has shape"):
        evaluate_bspline(grid, np.zeros((2, 3, 3)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"angles has shape \(4, 3\)"):
        evaluate_bspline(grid, np.zeros(grid.shape), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"derivatives = 3"):
        evaluate_bspline(grid, np.zeros(grid.shape), np.zeros((4, 2)), derivatives=3)


# ------------------------------------------------------------------------------------------
# MTUSplineSet
# ------------------------------------------------------------------------------------------
@pytest.fixture
def spline_set(rng):
    g_knee = SplineGrid(("knee",), [-2.0], [0.0], [6])
    g_ankle = SplineGrid(("ankle",), [-0.7], [0.5], [5])
    g_both = SplineGrid(("knee", "ankle"), [-2.0, -0.7], [0.0, 0.5], [6, 5])
    groups = [
        (g_knee, ["vas_lat", "vas_med"], rng.normal(size=(2, *g_knee.shape))),
        (g_ankle, ["soleus"], rng.normal(size=(1, *g_ankle.shape))),
        (g_both, ["med_gas"], rng.normal(size=(1, *g_both.shape))),
    ]
    mtus = ["med_gas", "soleus", "vas_lat", "vas_med"]
    dofs = ["hip", "knee", "ankle"]
    return MTUSplineSet(groups, mtus, dofs), groups


def test_spline_set_places_groups(rng, spline_set):
    sset, groups = spline_set
    n = 50
    knee = rng.uniform(-2.0, 0.0, n)
    ankle = rng.uniform(-0.7, 0.5, n)
    lengths, r, dr = sset.evaluate({"knee": knee, "ankle": ankle, "hip": np.zeros(n)})
    assert lengths.shape == (n, 4) and r.shape == (n, 4, 3) and dr.shape == (n, 4, 3)
    (gk, _, ck), (ga, _, ca), (gb, _, cb) = groups
    lk, rk, drk = evaluate_bspline(gk, ck, knee[:, None])
    la, ra, _ = evaluate_bspline(ga, ca, ankle[:, None])
    lb, rb, drb = evaluate_bspline(gb, cb, np.column_stack([knee, ankle]))
    np.testing.assert_array_equal(lengths[:, 2:], lk)
    np.testing.assert_array_equal(lengths[:, 1], la[:, 0])
    np.testing.assert_array_equal(lengths[:, 0], lb[:, 0])
    np.testing.assert_array_equal(r[:, 2:, 1], rk[:, :, 0])
    np.testing.assert_array_equal(r[:, 1, 2], ra[:, 0, 0])
    np.testing.assert_array_equal(r[:, 0, 1:], rb[:, 0])
    np.testing.assert_array_equal(dr[:, 0, 1:], drb[:, 0])
    np.testing.assert_array_equal(dr[:, 2:, 1], drk[:, :, 0])
    # No group spans the hip; vasti do not cross the ankle nor soleus the knee.
    assert not r[:, :, 0].any() and not dr[:, :, 0].any()
    assert not r[:, 2:, 2].any() and not r[:, 1, 1].any()
    # The same poses as an array with named columns (hip absent, order shuffled).
    again = sset.evaluate(np.column_stack([ankle, knee]), dof_names=["ankle", "knee"])
    for a, b in zip(again, (lengths, r, dr)):
        np.testing.assert_array_equal(a, b)
    l0, r0, dr0 = sset.evaluate({"knee": knee, "ankle": ankle}, derivatives=0)
    assert r0 is None and dr0 is None
    np.testing.assert_array_equal(l0, lengths)


def test_spline_set_out_of_grid(spline_set):
    sset, _ = spline_set
    counts = sset.out_of_grid({"knee": np.array([-2.5, -1.0, 0.3]), "ankle": np.array([0.0, 0.9, 0.0])})
    assert counts == {"knee": 2, "ankle": 1}


def test_spline_set_validation(rng, spline_set):
    _, groups = spline_set
    mtus = ["med_gas", "soleus", "vas_lat", "vas_med"]
    dofs = ["hip", "knee", "ankle"]
    with pytest.raises(ValueError, match=r"MTU 'med_gas' is in groups\[2\] and groups\[3\]"):
        MTUSplineSet(groups + [groups[2]], mtus, dofs)
    with pytest.raises(ValueError, match=r"MTUs \['tib_ant'\] in mtu_order have no spline group"):
        MTUSplineSet(groups, mtus + ["tib_ant"], dofs)
    with pytest.raises(ValueError, match=r"MTU 'soleus' is not in mtu_order"):
        MTUSplineSet(groups, ["med_gas", "vas_lat", "vas_med"], dofs)
    with pytest.raises(ValueError, match=r"DOF 'ankle' is not in dof_order"):
        MTUSplineSet(groups, mtus, ["hip", "knee"])
    with pytest.raises(ValueError, match=r"coefficients has shape"):
        MTUSplineSet([(groups[0][0], ["vas_lat"], groups[0][2])], ["vas_lat"], dofs)
    with pytest.raises(ValueError, match=r"duplicates"):
        MTUSplineSet(groups, mtus, ["knee", "knee", "ankle"])
    sset = MTUSplineSet(groups, mtus, dofs)
    with pytest.raises(ValueError, match=r"missing DOFs \['ankle'\]"):
        sset.evaluate({"knee": np.zeros(3)})
    with pytest.raises(ValueError, match=r"different lengths"):
        sset.evaluate({"knee": np.zeros(3), "ankle": np.zeros(4)})


# ------------------------------------------------------------------------------------------
# Real data: OpenSim gait2392 MTU lengths over knee x ankle
# ------------------------------------------------------------------------------------------
# Kinks of L(q) in gait2392 (knee flexion, degrees) where the length is not smooth: the
# gastrocnemius path at 45 deg and the quadriceps at the ends of the range. Further kinks are
# detected from the data (where the central-difference moment arm disagrees with OpenSim's).
KNOWN_KINKS = {
    "med_gas_r": [45],
    "lat_gas_r": [45],
    "rect_fem_r": [0, 120],
    "vas_med_r": [0, 120],
    "vas_int_r": [0, 120],
    "vas_lat_r": [0, 120],
}
KINK_HALF_WIDTH_DEG = 10  # one fitting-node spacing either side
# Measured (see the printed table): held-out length error <= 0.045 mm away from kinks; knee
# moment-arm error <= 0.47 mm away from kinks and from the first interval at knee extension,
# <= 1.42 mm inside that interval (end effect of the interpolant); ankle moment arm <= 0.22 mm.
TOL_LENGTH_MM = 0.1
TOL_ARM_MM = 0.6
TOL_ARM_EDGE_MM = 2.0


@pytest.mark.requires_data
def test_gait2392_held_out_accuracy():
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(shared_path("opensim-reference", "mtu_grid_gait2392.csv"))
    assert (df["hip_flexion_r_deg"] == 0).all()
    muscles = list(dict.fromkeys(df["muscle"]))
    knee = np.sort(df["knee_angle_r_deg"].unique())  # OpenSim coordinate: -flexion
    ankle = np.sort(df["ankle_angle_r_deg"].unique())
    assert np.allclose(np.diff(knee), 5) and np.allclose(np.diff(ankle), 5)

    def table(col):
        out = np.empty((len(muscles), knee.size, ankle.size))
        for i, m in enumerate(muscles):
            piv = df[df["muscle"] == m].pivot(index="knee_angle_r_deg", columns="ankle_angle_r_deg", values=col)
            out[i] = piv.loc[knee, ankle].to_numpy()
        return out

    length = table("mtu_length_m")
    arm_k, arm_a = table("moment_arm_knee_fd_m"), table("moment_arm_ankle_fd_m")
    arm_k_osim = table("moment_arm_knee_m")

    # Fit on the 10-degree sub-grid, test on the 5-degree points in between.
    ik, ia = np.arange(0, knee.size, 2), np.arange(0, ankle.size, 2)
    grid = SplineGrid(
        ("knee_angle_r", "ankle_angle_r"),
        np.deg2rad([knee[0], ankle[0]]),
        np.deg2rad([knee[-1], ankle[-1]]),
        [ik.size, ia.size],
    )
    coef = fit_bspline(grid, length[:, ik][:, :, ia], points=(np.deg2rad(knee[ik]), np.deg2rad(ankle[ia])))
    kk, aa = np.meshgrid(knee, ankle, indexing="ij")
    held = np.ones(kk.shape, bool)
    held[np.ix_(ik, ia)] = False
    q = np.deg2rad(np.column_stack([kk[held], aa[held]]))
    flexion = -kk[held]
    fit_l, fit_r, _ = evaluate_bspline(grid, coef, q, derivatives=1)
    assert not out_of_grid(grid, q).any()

    print("\ngait2392: fit on 10 deg grid, errors at held-out 5 deg points (mm)")
    print(f"{'muscle':12s} {'kinks(deg)':>12s} {'max|dL|':>8s} {'max|dr_knee|':>12s} {'edge|dr_knee|':>13s} "
          f"{'max|dr_ankle|':>13s} {'at kinks|dL|':>12s}")
    worst = dict(length=0.0, arm=0.0, edge=0.0, ankle=0.0)
    for i, m in enumerate(muscles):
        kinks = set(KNOWN_KINKS.get(m, []))
        kinks |= set((-kk[np.abs(arm_k[i] - arm_k_osim[i]) > 0.5e-3]).tolist())
        smooth = np.ones(flexion.size, bool)
        for kink in kinks:
            smooth &= np.abs(flexion - kink) > KINK_HALF_WIDTH_DEG
        edge = flexion < 10  # the first fitting interval at knee extension
        e_l = np.abs(fit_l[:, i] - length[i][held]) * 1e3
        e_k = np.abs(fit_r[:, i, 0] - arm_k[i][held]) * 1e3
        e_a = np.abs(fit_r[:, i, 1] - arm_a[i][held]) * 1e3
        row = dict(
            length=e_l[smooth].max(),
            arm=e_k[smooth & ~edge].max(),
            edge=e_k[smooth & edge].max() if (smooth & edge).any() else 0.0,
            ankle=e_a[smooth].max(),
        )
        at_kinks = e_l[~smooth].max() if (~smooth).any() else 0.0
        for key in worst:
            worst[key] = max(worst[key], row[key])
        print(f"{m:12s} {','.join(str(int(k)) for k in sorted(kinks)) or '-':>12s} {row['length']:8.3f} "
              f"{row['arm']:12.3f} {row['edge']:13.3f} {row['ankle']:13.3f} {at_kinks:12.3f}")
    print("worst away from kinks: " + ", ".join(f"{k} {v:.3f}" for k, v in worst.items()))
    assert worst["length"] <= TOL_LENGTH_MM
    assert worst["arm"] <= TOL_ARM_MM
    assert worst["edge"] <= TOL_ARM_EDGE_MM
    assert worst["ankle"] <= TOL_ARM_MM
