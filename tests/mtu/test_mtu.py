"""Tests of nmsctl.mtu: FMM curves, Hill-type MTU dynamics (stiff/elastic tendon), stiffness."""
from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from nmsctl.mtu.curves import Curve, CurveSet
from nmsctl.mtu.dynamics import (
    MTUParameters,
    fibre_velocity_from_history,
    solve_elastic,
    solve_stiff,
)
from nmsctl.mtu.fmm import fmm_eval, fmm_eval_both_hint, fmm_eval_deriv, fmm_locate
from nmsctl.mtu.stiffness import (
    fibre_stiffness,
    projected_fibre_stiffness,
    series_stiffness,
    series_stiffness_scalar,
    tendon_stiffness,
)
from nmsctl.mtu.tables import (
    GRID_MIN_KNOTS,
    VECTOR_TABLE_MAX_CELLS,
    table_eval_both,
    table_locate,
    vector_table,
    vector_table_eval,
)


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def fmm_reference(x, y):
    """Dense reference: piecewise cubic, C2, FMM end conditions (s''' = 6 * 3rd divided diff)."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    n = x.size
    k = n - 1
    A = np.zeros((4 * k, 4 * k))
    rhs = np.zeros(4 * k)
    row = 0
    # piece p: y = a + b t + c t^2 + d t^3, t = u - x[p]
    for p in range(k):
        h = x[p + 1] - x[p]
        A[row, 4 * p] = 1.0
        rhs[row] = y[p]
        row += 1
        A[row, 4 * p:4 * p + 4] = [1.0, h, h * h, h ** 3]
        rhs[row] = y[p + 1]
        row += 1
    for p in range(k - 1):
        h = x[p + 1] - x[p]
        A[row, 4 * p:4 * p + 4] = [0.0, 1.0, 2 * h, 3 * h * h]
        A[row, 4 * (p + 1) + 1] = -1.0
        row += 1
        A[row, 4 * p:4 * p + 4] = [0.0, 0.0, 2.0, 6 * h]
        A[row, 4 * (p + 1) + 2] = -2.0
        row += 1

    def dd3(xs, ys):
        f1 = np.diff(ys) / np.diff(xs)
        f2 = np.diff(f1) / (xs[2:] - xs[:-2])
        return (f2[1] - f2[0]) / (xs[3] - xs[0])

    A[row, 3] = 6.0
    rhs[row] = 6.0 * dd3(x[:4], y[:4])
    row += 1
    A[row, 4 * (k - 1) + 3] = 6.0
    rhs[row] = 6.0 * dd3(x[-4:], y[-4:])
    coef = np.linalg.solve(A, rhs).reshape(k, 4)

    def ev(u):
        u = np.asarray(u, float)
        i = np.clip(np.searchsorted(x, u, side="right") - 1, 0, k - 1)
        t = u - x[i]
        c = coef[i]
        return c[..., 0] + t * (c[..., 1] + t * (c[..., 2] + t * c[..., 3]))

    return ev


def fibre_force(curves, fiso, a, lm, v, l0, gamma, vmax, damping):
    """Independent numpy fibre force F_m(l_m) at fixed velocity (for finite differences)."""
    l0a = l0 * (gamma * (1 - a) + 1)
    vn = np.clip(v / (l0a * vmax), -1, 1)
    return fiso * (a * curves.active_force_length(lm / l0a) * curves.force_velocity(vn)
                   + curves.passive_force_length(lm / l0) + damping * vn)


def make_params(rng, m, damping=0.05):
    return MTUParameters.from_arrays(
        optimal_fibre_length=rng.uniform(0.04, 0.12, m),
        pennation_at_optimal=rng.uniform(0.0, 0.45, m),
        tendon_slack_length=rng.uniform(0.08, 0.35, m),
        max_isometric_force=rng.uniform(400.0, 3000.0, m),
        strength_coefficient=rng.uniform(0.7, 1.5, m),
        max_contraction_velocity=10.0,
        damping=damping,
        percentage_change=0.15,
    )


def make_trial(rng, params, n=400, rate=100.0, span=(0.7, 1.3)):
    """Smooth random activations and MTU lengths keeping the tendon taut in the stiff model."""
    m = params.n_mtus
    t = np.arange(n) / rate
    f = rng.uniform(0.2, 1.5, (1, m))
    ph = rng.uniform(0, 2 * np.pi, (1, m))
    a = 0.5 + 0.45 * np.sin(2 * np.pi * f * t[:, None] + ph)
    mid = 0.5 * (span[0] + span[1])
    amp = 0.5 * (span[1] - span[0])
    norm = mid + amp * np.sin(2 * np.pi * 0.7 * f * t[:, None] + 2 * ph)
    l0 = params.optimal_fibre_length
    lmt = params.tendon_slack_length + l0 * np.cos(params.pennation_at_optimal) * norm
    return t, a, lmt


# ------------------------------------------------------------------------------------------------
# curves
# ------------------------------------------------------------------------------------------------
def test_fmm_reproduces_cubic_exactly(rng):
    for n in (4, 5, 9):
        x = np.sort(rng.uniform(-2, 3, n))
        p = np.poly1d([0.7, -1.3, 0.4, 2.0])
        curve = Curve(x, p(x))
        u = np.linspace(x[0] - 1.0, x[-1] + 1.0, 301)  # includes extrapolation
        np.testing.assert_allclose(curve(u), p(u), rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(curve.derivative(u), p.deriv()(u), rtol=1e-9, atol=1e-9)


def test_fmm_hand_values():
    # two points: the straight line
    line = Curve([0.0, 2.0], [1.0, 5.0])
    assert line(1.0) == pytest.approx(3.0)
    assert line(3.0) == pytest.approx(7.0)
    assert line.derivative(-1.0) == pytest.approx(2.0)
    # three points: FMM's rule gives the parabola y = x^2 through (0,0), (1,1), (3,9)
    par = Curve([0.0, 1.0, 3.0], [0.0, 1.0, 9.0])
    assert par(2.0) == pytest.approx(4.0)
    assert par.derivative(2.0) == pytest.approx(4.0)
    assert par(-1.0) == pytest.approx(1.0)
    # four points: the single cubic through them, y = x^3 - x at x = 0.5
    cub = Curve([-1.0, 0.0, 1.0, 2.0], [0.0, 0.0, 0.0, 6.0])
    assert cub(0.5) == pytest.approx(0.125 - 0.5)
    assert cub.derivative(0.5) == pytest.approx(3 * 0.25 - 1)
    # five points 0,0,1,0,0 at 0..4, worked by hand: third divided differences -1/2 and 1/2 at
    # the ends give sigma = s''/6 = [13, 4, -11, 4, 13]/18, hence on [1, 2]
    # s = 7/6 t + 2/3 t^2 - 5/6 t^3 and on [0, 1] s = -5/3 t + 13/6 t^2 - 1/2 t^3.
    bump = Curve([0, 1, 2, 3, 4], [0, 0, 1, 0, 0])
    assert bump(1.5) == pytest.approx(31 / 48, abs=1e-14)
    assert bump.derivative(1.5) == pytest.approx(29 / 24, abs=1e-14)
    assert bump(0.5) == pytest.approx(-17 / 48, abs=1e-14)
    assert bump(-1.0) == pytest.approx(5 / 3 + 13 / 6 + 1 / 2, abs=1e-13)  # first piece extended
    ref = fmm_reference([0, 1, 2, 3, 4], [0, 0, 1, 0, 0])
    u = np.linspace(-0.5, 4.5, 41)
    np.testing.assert_allclose(bump(u), ref(u), atol=1e-12)
    assert bump(2.0) == 1.0
    assert bump(1.5) == pytest.approx(ref(1.5))
    assert bump(1.5) == pytest.approx(bump(2.5))  # symmetry


def test_fmm_matches_dense_reference(rng):
    x = np.cumsum(rng.uniform(0.1, 1.0, 12))
    y = rng.normal(size=12)
    curve = Curve(x, y)
    ref = fmm_reference(x, y)
    u = np.linspace(x[0] - 0.5, x[-1] + 0.5, 500)
    np.testing.assert_allclose(curve(u), ref(u), rtol=1e-9, atol=1e-9)
    # the knots themselves are interpolated
    np.testing.assert_allclose(curve(x), y, atol=1e-12)


def test_fmm_derivative_matches_finite_differences(rng):
    cs = CurveSet.ceinms_default()
    for name, curve in cs.items():
        u = np.linspace(curve.x[1], curve.x[-2], 997)
        h = 1e-6 * max(1.0, float(np.ptp(curve.x))) * 1e-2
        fd = (curve(u + h) - curve(u - h)) / (2 * h)
        scale = max(1.0, float(np.max(np.abs(curve.derivative(u)))))
        np.testing.assert_allclose(curve.derivative(u), fd, atol=1e-5 * scale, err_msg=name)


def test_compiled_evaluators_match_curve(rng):
    cs = CurveSet.ceinms_default()

    @numba.njit
    def ev(x, y, b, c, d, u, hint):
        out = np.empty((u.size, 3))
        for k in range(u.size):
            v, dv, hint = fmm_eval_both_hint(x, y, b, c, d, u[k], hint)
            out[k, 0] = fmm_eval(x, y, b, c, d, u[k])
            out[k, 1] = fmm_eval_deriv(x, y, b, c, d, u[k])
            out[k, 2] = v - out[k, 0] + dv - out[k, 1]
        return out

    for name, curve in cs.items():
        u = np.concatenate([np.linspace(curve.x[0] - 2, curve.x[-1] + 2, 777), curve.x])
        rng.shuffle(u)
        res = ev(*curve.packed(), u, 3)
        np.testing.assert_array_equal(res[:, 0], curve(u), err_msg=name)
        np.testing.assert_array_equal(res[:, 1], curve.derivative(u), err_msg=name)
        np.testing.assert_array_equal(res[:, 2], 0.0, err_msg=name)


@pytest.mark.parametrize("set_name", ["ceinms", "deGrooteFregly2016", "thelen2003"])
def test_curve_tables_give_the_same_piece_and_bits(set_name, rng):
    """The kernels' flat tables (with the piece grid for dense tables) find exactly the piece the
    bisection finds, for any hint, at knots, between them, outside the table and at NaN."""
    cs = CurveSet.named(set_name)

    @numba.njit
    def both(x, y, b, c, d, tab, u, hints):
        out = np.empty((u.size, 6))
        for k in range(u.size):
            v0, d0, i0 = fmm_eval_both_hint(x, y, b, c, d, u[k], -1)
            v1, d1, i1 = table_eval_both(tab, u[k], hints[k])
            out[k, 0] = v0
            out[k, 1] = v1
            out[k, 2] = d0
            out[k, 3] = d1
            out[k, 4] = i0 - i1
            out[k, 5] = fmm_locate(x, u[k], hints[k]) - i1
        return out

    for name, curve in cs.items():
        x = curve.x
        mid = 0.5 * (x[1:] + x[:-1])
        u = np.concatenate([np.linspace(x[0] - 1, x[-1] + 1, 3001), x, np.nextafter(x, -np.inf),
                            np.nextafter(x, np.inf), mid, [np.nan, np.inf, -np.inf]])
        hints = rng.integers(-3, x.size + 3, u.size)
        res = both(*curve.packed(), curve.table, u, hints)
        np.testing.assert_array_equal(res[:, 0], res[:, 1], err_msg=name)
        np.testing.assert_array_equal(res[:, 2], res[:, 3], err_msg=name)
        assert not np.any(res[:, 4]) and not np.any(res[:, 5]), name
        n_cells = int(curve.table[3])
        assert (n_cells != 0) == (x.size > GRID_MIN_KNOTS), name
        if set_name != "ceinms":
            # the analytic sets' Hermite tables have piecewise-uniform knots: computed pieces
            assert -8 <= n_cells < 0, name


@numba.njit
def _table_and_bisection_pieces(tab, xk, u, hints):
    """Per u: the piece table_locate finds (with the given hint) and the bisection's."""
    out = np.empty((u.size, 2), dtype=np.int64)
    for k in range(u.size):
        out[k, 0] = table_locate(tab, u[k], hints[k])
        out[k, 1] = fmm_locate(xk, u[k], -1)
    return out


@pytest.mark.parametrize("spacing", ["uniform", "two_runs", "irregular"])
def test_dense_point_curves_locate_exactly(spacing, rng):
    """Dense point curves: equally spaced runs get computed pieces, irregular knots the grid; both
    find the bisection's piece (and so the same bits) everywhere."""
    if spacing == "uniform":
        x = np.linspace(-0.5, 2.0, 301)
    elif spacing == "two_runs":
        x = np.concatenate([np.linspace(0.0, 1.0, 101), np.linspace(1.0, 1.5, 401)[1:]])
    else:
        x = np.sort(rng.uniform(0.0, 2.0, 300))
    curve = Curve.from_points(x, np.sin(3 * x) + x)
    n_cells = int(curve.table[3])
    assert (n_cells < 0) if spacing != "irregular" else (n_cells > 0)

    xk = curve.x
    u = np.concatenate([rng.uniform(xk[0] - 1, xk[-1] + 1, 20000), xk, np.nextafter(xk, -np.inf),
                        np.nextafter(xk, np.inf), [np.nan, np.inf, -np.inf]])
    got = _table_and_bisection_pieces(curve.table, xk, u, rng.integers(-3, xk.size + 3, u.size))
    np.testing.assert_array_equal(got[:, 0], got[:, 1])


@numba.njit
def _table_and_vector_table(tab, vt, u):
    """Per u: value and derivative from the flat table and from the vector table."""
    out = np.empty((u.size, 4))
    for k in range(u.size):
        v0, d0, _ = table_eval_both(tab, u[k], 0)
        v1, d1 = vector_table_eval(vt, u[k])
        out[k, 0] = v0
        out[k, 1] = v1
        out[k, 2] = d0
        out[k, 3] = d1
    return out


def _every_kind_of_point(x, rng):
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([rng.uniform(x[0] - 1, x[-1] + 1, 20000), x, np.nextafter(x, -np.inf),
                           np.nextafter(x, np.inf), mid, [np.nan, np.inf, -np.inf, 1e300, -1e300]])


@pytest.mark.parametrize("set_name", ["ceinms", "deGrooteFregly2016", "thelen2003"])
def test_vector_tables_give_the_same_bits(set_name, rng):
    """The branch-free vector tables evaluate every shipped curve to the same bits as the flat
    tables (same piece at knots, one ulp either side, between knots, outside, at NaN and inf)."""
    for name, curve in CurveSet.named(set_name).items():
        vt = curve.vector_table
        assert vt is not None, name
        got = _table_and_vector_table(curve.table, vt, _every_kind_of_point(curve.x, rng))
        np.testing.assert_array_equal(got[:, 0], got[:, 1], err_msg=name)
        np.testing.assert_array_equal(got[:, 2], got[:, 3], err_msg=name)


@pytest.mark.parametrize("spacing", ["two_points", "three_points", "irregular", "clustered"])
def test_vector_tables_of_point_curves(spacing, rng):
    """Short, irregular and clustered knot lists (a grid cell then spans up to two knots)."""
    x = {"two_points": np.array([0.0, 1.0]), "three_points": np.array([0.0, 0.3, 1.0]),
         "irregular": np.sort(rng.uniform(0.0, 2.0, 300)),
         "clustered": np.array([0.0, 0.5, 0.5001, 0.50015, 0.6, 3.0, 3.00001, 9.0])}[spacing]
    curve = Curve.from_points(x, np.cos(2 * x) + x) if x.size > 2 else Curve(x, np.array([0.0, 2.0]))
    vt = curve.vector_table
    assert vt is not None
    got = _table_and_vector_table(curve.table, vt, _every_kind_of_point(curve.x, rng))
    np.testing.assert_array_equal(got[:, 0], got[:, 1])
    np.testing.assert_array_equal(got[:, 2], got[:, 3])


def test_too_uneven_knots_have_no_vector_table():
    """Knots whose spacing varies more than the grid can resolve get no vector table, and a set
    with such a curve has none (its forward model runs the scalar kernels)."""
    x = np.array([0.0, 0.5, 0.5 + 1e-9, 0.5 + 2e-9, 0.5 + 3e-9, 1.0, 2.0])
    assert vector_table(x, np.zeros(7), np.zeros(7), np.zeros(7), np.zeros(7)) is None
    base = CurveSet.ceinms_default()
    fl = base.passive_force_length
    xs = np.sort(np.concatenate([fl.x, fl.x[3] + (fl.x[4] - fl.x[3]) * np.array([1e-9, 2e-9, 3e-9])]))
    assert base.with_overrides(passive_force_length=(xs, fl(xs))).vector_tables() is None
    assert base.vector_tables() is not None


@pytest.mark.parametrize("gap, cells", [(1.5e-5, 1 << 16), (7e-6, None)])
def test_vector_table_cell_limit(gap, cells):
    """Three knots ``gap`` apart need a grid of 65536 cells (the limit, built) or 131072 (one
    doubling more: no vector table, as documented)."""
    x = np.array([-1.0, 0.0, 0.5, 0.5 + gap, 0.5 + 2.0 * gap, 1.0])
    z = np.zeros(x.size)
    vt = vector_table(x, z, z, z, z)
    if cells is None:
        assert vt is None
    else:
        assert vt is not None and int(vt[3]) == cells == VECTOR_TABLE_MAX_CELLS


def _fields(state):
    return {f: np.asarray(getattr(state, f)) for f in state.__dataclass_fields__}


@pytest.mark.parametrize("set_name", ["ceinms", "deGrooteFregly2016", "thelen2003"])
def test_vector_and_scalar_kernels_give_the_same_bits(set_name, monkeypatch, rng):
    """The forward model's vector kernels and the scalar ones (used for sets without vector
    tables) give bit-identical states: elastic and stiff tendon, hard inputs (no bracket,
    slack tendon, activation jumps) and a zero-length fibre."""
    # 40 MTUs: each of two threads gets more than LANE_MIN_MTUS, so the vector equilibrium
    # kernel runs (the first five, alone, take the scalar one)
    m = 40
    scale = rng.uniform(0.8, 1.25, m)
    params = MTUParameters.from_arrays(
        optimal_fibre_length=np.resize([0.1, 0.08, 0.05, 0.2], m) * scale,
        pennation_at_optimal=np.resize([0.1, 0.3, 0.0, 0.45], m),
        tendon_slack_length=np.resize([0.3, 0.25, 0.4, 0.05], m),
        max_isometric_force=np.resize([1000.0, 2500.0, 800.0, 300.0], m),
        damping=0.1, percentage_change=0.15)
    t = np.arange(700) / 100.0
    act = np.clip(0.3 + 0.3 * np.sin(np.outer(t, rng.uniform(1.0, 9.0, m))), 0, 1)
    act[rng.random(act.shape) < 0.02] = 1.0
    lmt = (np.resize([0.4, 0.33, 0.45, 0.25], m) * scale * rng.uniform(0.8, 1.25, m)
           + 0.03 * np.sin(np.outer(t, rng.uniform(1.0, 9.0, m))))
    lmt[:50, 2] = params.tendon_slack_length[2]  # l_mt = l_ts with no pennation: zero-length fibre
    curves = CurveSet.named(set_name)
    five = MTUParameters.from_arrays(
        optimal_fibre_length=params.optimal_fibre_length[:5], pennation_at_optimal=params.pennation_at_optimal[:5],
        tendon_slack_length=params.tendon_slack_length[:5], max_isometric_force=params.max_isometric_force[:5],
        damping=0.1, percentage_change=0.15)
    runs = [lambda: solve_elastic(t, act, lmt, params, curves),
            lambda: solve_elastic(t, act[:, :5], lmt[:, :5], five, curves),
            lambda: solve_elastic(t, act, lmt, params, curves, max_passes=4, tol=1e-9),
            lambda: solve_stiff(t, act, lmt, params, curves),
            lambda: solve_stiff(t, act, lmt, params, curves, velocity_spline="fmm", velocity_normalisation="l0")]
    vector = [_fields(run()) for run in runs]
    monkeypatch.setattr(CurveSet, "vector_tables", lambda self: None)
    scalar = [_fields(run()) for run in runs]
    hard = vector[0]
    assert not hard["converged"].all()  # the inputs reach the fallback paths
    for v, s_ in zip(vector, scalar):
        for f in v:
            np.testing.assert_array_equal(v[f], s_[f], err_msg=f)


@pytest.mark.parametrize("m, threads, vector", [(15, 1, False), (16, 1, True), (31, 2, False),
                                                (32, 2, True), (33, 2, True)])
def test_vector_equilibrium_kernel_needs_lane_min_mtus_per_thread(m, threads, vector, monkeypatch):
    """The vector equilibrium kernel runs only when every thread's group has at least
    LANE_MIN_MTUS MTUs (31 MTUs on two threads: groups of 15 and 16, the scalar kernel)."""
    import nmsctl.mtu.dynamics as dyn

    if numba.config.NUMBA_NUM_THREADS < threads:
        pytest.skip(f"needs {threads} numba threads")
    assert dyn.LANE_MIN_MTUS == 16
    calls = []
    kernel = dyn._equilibrium_kernel_vec

    def spy(*args):
        calls.append(1)
        return kernel(*args)

    monkeypatch.setattr(dyn, "_equilibrium_kernel_vec", spy)
    params = MTUParameters.from_arrays(optimal_fibre_length=np.full(m, 0.1),
                                       pennation_at_optimal=np.full(m, 0.1),
                                       tendon_slack_length=np.full(m, 0.3),
                                       max_isometric_force=np.full(m, 1000.0))
    t = np.arange(5) / 100.0
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        solve_elastic(t, np.full((5, m), 0.5), np.full((5, m), 0.4), params)
    finally:
        numba.set_num_threads(before)
    assert bool(calls) == vector


def test_vector_and_scalar_kernels_same_bits_short_and_unequal(monkeypatch, rng):
    """Bit-identical vector and scalar kernels also for one to three frames, unequal groups
    (33 MTUs on two threads: 16 and 17 lanes) and a user point curve (tiny grid), on one and
    two threads, with activation jumps to 0 and 1, MTU lengths without a bracket, max_iter=1."""
    base = CurveSet.ceinms_default()
    ft = base.tendon_force_strain
    xs = np.linspace(ft.x[0], ft.x[-1], 5)
    sets = [base, base.with_overrides(tendon_force_strain=(xs, ft(xs)))]
    assert all(cs.vector_tables() is not None for cs in sets)
    m = 33
    params = MTUParameters.from_arrays(
        optimal_fibre_length=np.resize([0.1, 0.08, 0.05, 0.2], m),
        pennation_at_optimal=np.resize([0.1, 0.3, 0.0, 0.45], m),
        tendon_slack_length=np.resize([0.3, 0.25, 0.4, 0.05], m),
        max_isometric_force=np.resize([1000.0, 2500.0, 800.0, 300.0], m),
        damping=0.1, percentage_change=0.15)
    runs = []
    for n in (1, 2, 3, 9):
        t = np.arange(n) / 100.0
        act = rng.choice([0.0, 1.0, 0.4], size=(n, m))
        lmt = np.resize([0.4, 0.33, 0.45, 0.25], m) * rng.uniform(0.6, 1.6, (n, m))
        lmt[:, 5] *= 4.0  # far beyond the bracket
        for cs in sets:
            runs.append(lambda t=t, a=act, lm=lmt, cs=cs: solve_elastic(t, a, lm, params, cs, max_passes=3))
            runs.append(lambda t=t, a=act, lm=lmt, cs=cs: solve_elastic(t, a, lm, params, cs, max_iter=1))
    before = numba.get_num_threads()

    def run_all():
        out = []
        for threads in sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)}):
            numba.set_num_threads(threads)
            try:
                out += [_fields(run()) for run in runs]
            finally:
                numba.set_num_threads(before)
        return out

    vector = run_all()
    monkeypatch.setattr(CurveSet, "vector_tables", lambda self: None)
    scalar = run_all()
    assert not all(v["converged"].all() for v in vector)
    for v, s_ in zip(vector, scalar):
        for f in v:
            np.testing.assert_array_equal(v[f], s_[f], err_msg=f)


def test_vector_kernel_path_memory(monkeypatch):
    """The lane blocks of the vector equilibrium kernel cost little memory: the peak of a solve is
    at most the scalar path's plus the store kernel's two MTU-major input copies (and half an
    array: numpy allocations, in units of one (m, n) float64 array; 32 MTUs need no padding)."""
    import tracemalloc

    m, n = 32, 4000
    params = MTUParameters.from_arrays(optimal_fibre_length=np.full(m, 0.1),
                                       pennation_at_optimal=np.full(m, 0.1),
                                       tendon_slack_length=np.full(m, 0.3),
                                       max_isometric_force=np.full(m, 1000.0))
    t = np.arange(n) / 1000.0
    phase = np.linspace(0.0, 3.0, m)
    act = 0.3 + 0.3 * np.sin(5.0 * t[:, None] + phase)
    lmt = 0.4 + 0.03 * np.sin(7.0 * t[:, None] + phase)

    def peak():
        solve_elastic(t[:10], act[:10], lmt[:10], params)  # compiled outside the measurement
        tracemalloc.start()
        try:
            solve_elastic(t, act, lmt, params, max_passes=3)
            return tracemalloc.get_traced_memory()[1] / (m * n * 8)
        finally:
            tracemalloc.stop()

    vector = peak()
    monkeypatch.setattr(CurveSet, "vector_tables", lambda self: None)
    scalar = peak()
    assert vector <= scalar + 2.5, (vector, scalar)


def test_ceinms_default_curves_at_knots():
    cs = CurveSet.ceinms_default()
    assert cs.name == "ceinms-default"
    assert cs.active_force_length(1.045) == pytest.approx(0.993333, abs=1e-12)
    assert cs.active_force_length(0.71875) == pytest.approx(0.856667, abs=1e-12)
    assert cs.active_force_length(1.43875) == pytest.approx(0.246667, abs=1e-12)
    assert cs.passive_force_length(1.5) == pytest.approx(1.17, abs=1e-12)
    assert cs.passive_force_length(1.6) == pytest.approx(2.0, abs=1e-12)
    assert cs.force_velocity(0.0) == pytest.approx(1.0, abs=1e-12)
    assert cs.force_velocity(-0.3) == pytest.approx(0.2, abs=1e-12)
    assert cs.force_velocity(0.8) == pytest.approx(1.75, abs=1e-12)
    assert cs.tendon_force_strain(0.0123) == pytest.approx(0.227, abs=1e-12)
    assert cs.tendon_force_strain(0.00581) == pytest.approx(0.0652, abs=1e-12)
    for _, curve in cs.items():
        np.testing.assert_allclose(curve(curve.x), curve.y, atol=1e-12)
    # between knots the FMM spline stays close to the data (it does overshoot a little)
    u = np.linspace(0.5, 1.6, 200)
    assert np.all(cs.active_force_length(u) < 1.01)


def test_curve_validation_messages():
    with pytest.raises(ValueError, match=r"strictly increasing.*x\[2\]"):
        Curve([0, 1, 1, 2], [0, 1, 2, 3], name="bad")
    with pytest.raises(ValueError, match="3 x points but 2 y points"):
        Curve([0, 1, 2], [0, 1])
    with pytest.raises(ValueError, match="at least 2"):
        Curve([0], [1])
    with pytest.raises(ValueError, match="not finite"):
        Curve([0, np.nan, 2], [0, 1, 2])
    cs = CurveSet.ceinms_default()
    with pytest.raises(ValueError, match="unknown curve"):
        cs.with_overrides(tendon=Curve([0, 1], [0, 1]))
    new = cs.with_overrides(force_velocity=([-1, 0, 1], [0, 1, 1.5]))
    assert new.force_velocity(0.5) != cs.force_velocity(0.5)
    assert new.active_force_length is cs.active_force_length
    packed = new.packed()
    assert len(packed) == 4 and all(len(p) == 5 for p in packed)
    assert all(arr.dtype == np.float64 for p in packed for arr in p)
    tables = new.tables()
    assert len(tables) == 4 and all(t.dtype == np.float64 and not t.flags.writeable for t in tables)


# ------------------------------------------------------------------------------------------------
# parameters and inputs
# ------------------------------------------------------------------------------------------------
def test_parameter_validation_names_parameter_index_and_value():
    good = dict(optimal_fibre_length=[0.1, 0.05], pennation_at_optimal=[0.1, 0.2],
                tendon_slack_length=[0.2, 0.3], max_isometric_force=[1000.0, 500.0])
    p = MTUParameters.from_arrays(**good)
    assert p.n_mtus == 2
    np.testing.assert_allclose(p.effective_max_force, [1000.0, 500.0])
    assert p.percentage_change[0] == 0.15 and p.max_contraction_velocity[1] == 10.0
    with pytest.raises(ValueError, match=r"optimal_fibre_length of MTU 1 .*-0.05.*> 0"):
        MTUParameters.from_arrays(**{**good, "optimal_fibre_length": [0.1, -0.05]})
    with pytest.raises(ValueError, match=r"pennation_at_optimal of MTU 0 \('sol'\)"):
        MTUParameters.from_arrays(names=["sol", "ta"], **{**good, "pennation_at_optimal": [1.6, 0.1]})
    with pytest.raises(ValueError, match="missing"):
        MTUParameters.from_arrays(optimal_fibre_length=[0.1])
    with pytest.raises(ValueError, match="unknown"):
        MTUParameters.from_arrays(**good, pennation=0.1)
    with pytest.raises(ValueError, match="3 values, expected 2"):
        MTUParameters.from_arrays(**{**good, "damping": [0.1, 0.1, 0.1]})


def test_input_validation(rng):
    p = make_params(rng, 3)
    t, a, lmt = make_trial(rng, p, n=20)
    bad = a.copy()
    bad[4, 2] = 1.2
    with pytest.raises(ValueError, match=r"activation\[frame 4, MTU 2\]"):
        solve_stiff(t, bad, lmt, p)
    with pytest.raises(ValueError, match="strictly increasing"):
        solve_elastic(t[::-1], a, lmt, p)
    with pytest.raises(ValueError, match="shape"):
        solve_elastic(t, a[:, :2], lmt, p)


def test_velocity_spline_matches_scipy(rng):
    for n in (2, 3, 4, 5, 60):
        t = np.cumsum(rng.uniform(0.005, 0.015, n))
        y = rng.normal(size=(3, n))
        ours = fibre_velocity_from_history(t, y)
        ref = CubicSpline(t, y, axis=1)(t, 1)
        np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    assert np.all(fibre_velocity_from_history(np.array([0.0]), np.ones((2, 1))) == 0.0)


# ------------------------------------------------------------------------------------------------
# stiff tendon
# ------------------------------------------------------------------------------------------------
def test_stiff_tendon_geometry_identities(rng):
    p = make_params(rng, 6)
    t, a, lmt = make_trial(rng, p, n=300)
    s = solve_stiff(t, a, lmt, p)
    l0 = p.optimal_fibre_length
    h = p.thickness
    lm = s.fibre_length
    np.testing.assert_allclose(lm * np.cos(s.pennation), np.abs(lmt - p.tendon_slack_length), rtol=1e-12)
    np.testing.assert_allclose(lm * np.sin(s.pennation), np.broadcast_to(h, lm.shape), rtol=1e-12)
    np.testing.assert_allclose(s.norm_fibre_length, lm / l0, rtol=1e-14)
    assert np.all(s.tendon_strain == 0.0)
    np.testing.assert_array_equal(s.tendon_length, np.broadcast_to(p.tendon_slack_length, lm.shape))
    np.testing.assert_allclose(s.force, (s.active_force + s.passive_force) * np.cos(s.pennation),
                               rtol=1e-12, atol=1e-9)
    assert np.all(np.isinf(s.tendon_stiffness))
    np.testing.assert_array_equal(s.mtu_stiffness, s.muscle_stiffness_mtu)
    assert s.converged.all() and s.n_failed == 0
    # at the optimal length with zero pennation the projection does nothing
    vel = CubicSpline(t, lm, axis=0)(t, 1)
    np.testing.assert_allclose(s.fibre_velocity, vel, rtol=1e-8, atol=1e-10)
    l0a = l0 * (p.percentage_change * (1 - a) + 1)
    np.testing.assert_allclose(s.norm_fibre_velocity, np.clip(vel / (l0a * 10.0), -1, 1), rtol=1e-8, atol=1e-12)
    # the MTU force matches an independent numpy evaluation
    cs = CurveSet.ceinms_default()
    fm = fibre_force(cs, p.effective_max_force, a, lm, s.fibre_velocity, l0, p.percentage_change,
                     p.max_contraction_velocity, p.damping)
    np.testing.assert_allclose(s.force, fm * np.cos(s.pennation), rtol=1e-10, atol=1e-8)


def test_zero_activation_gives_passive_force_only(rng):
    p = make_params(rng, 4, damping=0.0)
    t, a, lmt = make_trial(rng, p, n=200, span=(0.5, 1.5))
    a[:] = 0.0
    cs = CurveSet.ceinms_default()
    for s in (solve_stiff(t, a, lmt, p), solve_elastic(t, a, lmt, p)):
        assert np.all(s.active_force == 0.0)
        fiso = p.effective_max_force
        np.testing.assert_allclose(s.passive_force, fiso * cs.passive_force_length(s.norm_fibre_length),
                                   rtol=1e-12, atol=1e-9)
        short = s.norm_fibre_length < 0.998
        assert short.any() and (~short).any()
        # Below the curve's first non-zero knot only the FMM ripple of CEINMS' curve remains.
        ripple = np.abs(s.force[short]) / np.broadcast_to(fiso, s.force.shape)[short]
        assert ripple.max() < 1e-3
        assert np.all(s.force[s.norm_fibre_length > 1.1] > 0.0)


# ------------------------------------------------------------------------------------------------
# elastic tendon
# ------------------------------------------------------------------------------------------------
def test_very_stiff_elastic_tendon_reproduces_stiff_force(rng):
    p = make_params(rng, 5)
    t, a, lmt = make_trial(rng, p, n=400, span=(0.75, 1.3))
    cs = CurveSet.ceinms_default()
    stiff_cs = cs.with_overrides(tendon_force_strain=cs.tendon_force_strain.scaled(1e4))
    el = solve_elastic(t, a, lmt, p, stiff_cs, max_passes=2)
    st = solve_stiff(t, a, lmt, p, cs)
    assert el.n_failed == 0
    assert np.all(el.tendon_strain < 1e-4)
    np.testing.assert_allclose(el.force, st.force, rtol=1e-3, atol=1e-6 * p.effective_max_force.max())


def test_equilibrium_residual_below_tolerance(rng):
    m = 8
    p = make_params(rng, m)
    n = 600
    t = np.arange(n) / 200.0
    a = np.clip(rng.uniform(0, 1, (n, m)), 0, 1)  # random activations, frame to frame
    norm = rng.uniform(0.3, 2.5, (n, m))
    lmt = p.tendon_slack_length + p.optimal_fibre_length * np.cos(p.pennation_at_optimal) * norm
    tol = 1e-6
    s = solve_elastic(t, a, lmt, p, tol=tol, max_passes=1, initial_velocity="zero")
    fiso = np.broadcast_to(p.effective_max_force, s.force.shape)
    conv = s.converged
    assert conv.mean() > 0.5
    assert np.all(np.abs(s.residual[conv]) < tol * fiso[conv])
    # force balance in newtons: tendon force from the strain equals the MTU force
    cs = CurveSet.ceinms_default()
    ft = fiso * cs.tendon_force_strain(s.tendon_strain)
    np.testing.assert_allclose(s.force[conv], ft[conv], atol=tol * fiso.max())
    np.testing.assert_allclose(s.tendon_length[conv] + (s.fibre_length * np.cos(s.pennation))[conv],
                               lmt[conv], rtol=1e-12)
    assert s.n_failed == int((~conv).sum())
    # the same holds with offline velocity passes
    t2, a2, lmt2 = make_trial(rng, p, n=300)
    s2 = solve_elastic(t2, a2, lmt2, p, tol=tol)
    c2 = s2.converged
    assert c2.all()
    assert np.all(np.abs(s2.residual) < tol * np.broadcast_to(p.effective_max_force, s2.force.shape))


def test_no_root_falls_back_to_stiff_and_is_counted(rng):
    p = MTUParameters.from_arrays(optimal_fibre_length=[0.06, 0.06], pennation_at_optimal=[0.2, 0.2],
                                  tendon_slack_length=[0.25, 0.25], max_isometric_force=[1500.0, 1500.0])
    n = 50
    t = np.arange(n) / 100.0
    a = np.full((n, 2), 0.6)
    lmt = np.empty((n, 2))
    lmt[:, 0] = 0.25 + 0.06  # feasible
    lmt[:, 1] = 0.25 * 1.2 + 3.0 * 0.06  # tendon force beats the fibre even at 2 l0: no root
    lmt[20:25, 0] = 0.25 * 1.2 + 3.0 * 0.06  # five failing frames in the first MTU too
    el = solve_elastic(t, a, lmt, p, max_passes=1, initial_velocity="zero")
    assert not el.converged[:, 1].any()
    assert not el.converged[20:25, 0].any()
    assert el.converged[:20, 0].all() and el.converged[25:, 0].all()
    assert el.n_failed == n + 5
    st = solve_stiff(t, a, lmt, p)
    fail = ~el.converged
    np.testing.assert_allclose(el.fibre_length[fail], st.fibre_length[fail], rtol=1e-12)
    lmt_const = np.full((n, 2), lmt[0, 1])
    el_c = solve_elastic(t, a, lmt_const, p, max_passes=1, initial_velocity="zero")
    st_c = solve_stiff(t, a, lmt_const, p)
    np.testing.assert_allclose(el_c.force, st_c.force, rtol=1e-12)
    assert el_c.n_failed == 2 * n
    # the reported residual says how far from equilibrium the fallback is
    assert np.all(np.abs(el.residual[fail]) > 1.0)


def test_solve_elastic_is_deterministic(rng):
    p = make_params(rng, 7)
    t, a, lmt = make_trial(rng, p, n=500)
    s1 = solve_elastic(t, a, lmt, p)
    s2 = solve_elastic(t.copy(), a.copy(), lmt.copy(), p)
    for name, arr in s1.arrays().items():
        np.testing.assert_array_equal(arr, s2.arrays()[name], err_msg=name)
    assert (s1.n_failed, s1.n_passes) == (s2.n_failed, s2.n_passes)


def test_offline_passes_report_what_they_did(rng):
    p = make_params(rng, 4)
    t, a, lmt = make_trial(rng, p, n=300)
    one = solve_elastic(t, a, lmt, p, max_passes=1)
    two = solve_elastic(t, a, lmt, p, max_passes=2)
    three = solve_elastic(t, a, lmt, p, max_passes=3)
    assert one.n_passes == 1 and math.isnan(one.pass_change)
    assert two.n_passes == 2 and two.pass_change > 0
    assert three.n_passes in (2, 3)
    # pass 2 uses the spline velocity of pass 1's fibre lengths
    vel = CubicSpline(t, one.fibre_length, axis=0)(t, 1)
    np.testing.assert_allclose(two.fibre_velocity, vel, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.abs(two.norm_fibre_length - one.norm_fibre_length).max(),
                               two.pass_change, rtol=1e-12)


# ------------------------------------------------------------------------------------------------
# stiffness
# ------------------------------------------------------------------------------------------------
def test_series_law_hand_numbers():
    assert series_stiffness(3000.0, 6000.0) == pytest.approx(2000.0)
    assert series_stiffness(5000.0, np.inf) == 5000.0
    assert series_stiffness(np.inf, 5000.0) == 5000.0
    assert series_stiffness(0.0, 5000.0) == 0.0
    assert series_stiffness(5000.0, 0.0) == 0.0
    assert series_stiffness(-1000.0, 3000.0) == pytest.approx(-1500.0)
    assert series_stiffness(-3000.0, 3000.0) == np.inf
    out = series_stiffness(np.array([1.0, 2.0, 4.0]), np.array([1.0, 2.0, 4.0]))
    np.testing.assert_allclose(out, [0.5, 1.0, 2.0])
    np.testing.assert_allclose(1 / series_stiffness(1234.0, 4321.0), 1 / 1234.0 + 1 / 4321.0)


def test_series_law_scalar_matches_array_version():
    """The compiled scalar series law gives the array version's value for every special case,
    also called on its own (zero or cancelling stiffnesses: 0 or +inf, no division error)."""
    vals = [0.0, -0.0, 1.0, -1.0, 2.5, np.inf, -np.inf, np.nan, 1e308, -1e308, 5e-324]
    for km in vals:
        for kt in vals:
            got = series_stiffness_scalar(km, kt)
            np.testing.assert_array_equal(got, series_stiffness(km, kt), err_msg=f"{km}, {kt}")


def test_stiffness_helpers():
    # K_m in N/m is Eq. 5 divided by l0
    k = fibre_stiffness(1000.0, 0.5, 2.0, 1.0, 3.0, 0.1, 0.1)
    assert k == pytest.approx(1000.0 * (0.5 * 2.0 + 3.0) / 0.1)
    assert projected_fibre_stiffness(5000.0, 800.0, 0.1, 0.0) == pytest.approx(5000.0)
    phi = 0.3
    assert projected_fibre_stiffness(5000.0, 800.0, 0.1, phi) == pytest.approx(
        5000.0 * math.cos(phi) ** 2 + 800.0 * math.sin(phi) ** 2 / 0.1)
    assert tendon_stiffness(1000.0, 30.0, 0.25) == pytest.approx(120000.0)


def test_elastic_state_stiffnesses(rng):
    p = make_params(rng, 5)
    t, a, lmt = make_trial(rng, p, n=200)
    s = solve_elastic(t, a, lmt, p)
    np.testing.assert_allclose(s.mtu_stiffness, series_stiffness(s.muscle_stiffness_mtu, s.tendon_stiffness),
                               rtol=1e-12)
    cs = CurveSet.ceinms_default()
    fiso = p.effective_max_force
    lts = p.tendon_slack_length
    np.testing.assert_allclose(s.tendon_stiffness, fiso * cs.tendon_force_strain.derivative(s.tendon_strain) / lts,
                               rtol=1e-12)
    # K_t is the slope of the tendon force against the tendon length
    d = 1e-7
    def ft(eps):
        return fiso * cs.tendon_force_strain(eps)
    fd = (ft(s.tendon_strain + d / lts) - ft(s.tendon_strain - d / lts)) / (2 * d)
    np.testing.assert_allclose(s.tendon_stiffness, fd, rtol=1e-5)


def test_muscle_stiffness_matches_finite_differences(rng):
    p = make_params(rng, 6)
    t, a, lmt = make_trial(rng, p, n=250, span=(0.6, 1.5))
    cs = CurveSet.ceinms_default()
    for s in (solve_stiff(t, a, lmt, p), solve_elastic(t, a, lmt, p)):
        args = (p.effective_max_force, a)
        tail = (s.fibre_velocity, p.optimal_fibre_length, p.percentage_change, p.max_contraction_velocity,
                p.damping)
        lm = s.fibre_length
        d = 1e-7
        fp_ = fibre_force(cs, *args, lm + d, *tail)
        fm_ = fibre_force(cs, *args, lm - d, *tail)
        fd = (fp_ - fm_) / (2 * d)
        scale = np.abs(s.muscle_stiffness).max()
        np.testing.assert_allclose(s.muscle_stiffness, fd, atol=1e-5 * scale)
        # projected on the MTU line at constant thickness: d(F_m cos phi)/d(l_m cos phi)
        h = p.thickness

        def along(length):
            f = fibre_force(cs, *args, length, *tail)
            w = np.sqrt(length ** 2 - h ** 2)
            return f * w / length, w

        (f1, w1), (f0, w0) = along(lm + d), along(lm - d)
        fd_mtu = (f1 - f0) / (w1 - w0)
        np.testing.assert_allclose(s.muscle_stiffness_mtu, fd_mtu, atol=1e-5 * scale)
        # the descending limb gives negative stiffness, kept as is
        assert (s.muscle_stiffness < 0).any() and (s.muscle_stiffness > 0).any()


def test_degenerate_geometry_gives_finite_outputs():
    # no pennation and l_mt = l_ts: the stiff fibre has zero length; nothing may turn into NaN
    p = MTUParameters.from_arrays(optimal_fibre_length=[0.05, 0.05], pennation_at_optimal=[0.0, 0.3],
                                  tendon_slack_length=[0.2, 0.2], max_isometric_force=[1000.0, 1000.0])
    t = np.arange(5) / 100.0
    a = np.full((5, 2), 0.5)
    lmt = np.full((5, 2), 0.2)
    for s in (solve_stiff(t, a, lmt, p), solve_elastic(t, a, lmt, p)):
        for name, arr in s.arrays().items():
            if name != "tendon_stiffness":
                assert np.all(np.isfinite(arr)), name
        assert s.force.shape == (5, 2) and s.iterations.shape == (5, 2)
    st = solve_stiff(t, a, lmt, p)
    assert np.all(st.fibre_length[:, 0] == 0.0) and np.all(st.pennation[:, 0] == 0.0)
    np.testing.assert_allclose(st.pennation[:, 1], np.pi / 2)  # l_m = h: fully pennated, no force
    np.testing.assert_allclose(st.force[:, 1], 0.0, atol=1e-9)


def test_parameters_do_not_freeze_caller_arrays():
    l0 = np.array([0.1, 0.05])
    p = MTUParameters.from_arrays(optimal_fibre_length=l0, pennation_at_optimal=0.1,
                                  tendon_slack_length=0.2, max_isometric_force=1000.0)
    l0[0] = 0.2  # still writable, and the parameters did not change
    assert p.optimal_fibre_length[0] == 0.1
    assert p.pennation_at_optimal.shape == (2,)
    with pytest.raises(ValueError):
        p.optimal_fibre_length[0] = 1.0


@pytest.mark.parametrize("x", [np.linspace(0.0, 1e-308, 100), np.linspace(1e-309, 2e-308, 100),
                               np.sort(np.random.default_rng(3).uniform(0.0, 1e-307, 90)),
                               np.concatenate([np.linspace(-1.0, 0.0, 80), [2.0 ** -1074 * 8, 1.0]])],
                         ids=["uniform", "uniform_offset", "irregular", "one_subnormal_step"])
def test_dense_curves_with_subnormal_spacing_locate_exactly(x, rng):
    """Knots closer than 1/DBL_MAX: 1/spacing of the computed pieces overflowed to inf, and
    (u - x0) * inf is NaN at a knot (hundreds of pieces wrong), and the grid's cells per unit
    overflow too (one such step: OverflowError building the curve); such tables are bisected."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the spline's own coefficients overflow
        curve = Curve.from_points(x, np.linspace(0.0, 1.0, x.size))

    xk = curve.x
    u = np.concatenate([rng.uniform(xk[0], xk[-1], 2000), xk, np.nextafter(xk, -np.inf), np.nextafter(xk, np.inf)])
    got = _table_and_bisection_pieces(curve.table, xk, u, rng.integers(-3, xk.size + 3, u.size))
    np.testing.assert_array_equal(got[:, 0], got[:, 1])
