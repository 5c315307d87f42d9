"""Multidimensional uniform cubic B-splines for musculotendon-unit (MTU) kinematics.

The MTU length ``L(theta)`` over 1-4 joint angles is a tensor-product cubic B-spline on a
uniform grid. Moment arms and their derivatives come from the *same* spline, so they are
consistent with the length by construction:

* moment arm ``r_j = -dL/dtheta_j``
* moment-arm derivative ``dr_j/dtheta_j = -d2L/dtheta_j2`` (needed for joint stiffness
  ``K = sum_i K_i r_i**2 + dr_i/dtheta F_i``).

Conventions (the model XML stores these)
-----------------------------------------
Each DOF has a grid ``lower``, ``upper`` (radians) and ``n_nodes >= 2`` uniformly spaced nodes
``x_k = lower + k h`` with ``h = (upper - lower) / (n_nodes - 1)``. The knots sit at the nodes and
continue uniformly for 3 knots beyond each end, which gives ``n_nodes + 2`` coefficients per
dimension; coefficient ``i`` belongs to the basis function centred on node ``i - 1``. The
coefficient array has shape ``(n_1 + 2, ..., n_d + 2)`` and is stored flattened in C order.
Angles outside ``[lower, upper]`` are clamped to the boundary before evaluation (as CEINMS-RT
does), so outputs there equal the boundary values, derivatives included.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numba
import numpy as np
from numba import njit, prange

if TYPE_CHECKING:  # annotations only: scipy.sparse is imported where a fit needs it (start-up time)
    import scipy.sparse as sp

__all__ = [
    "SplineGrid",
    "fit_bspline",
    "evaluate_bspline",
    "out_of_grid",
    "MTUSplineSet",
]

MAX_DOFS = 4

# Relative weight of the roughness penalty that only resolves rank deficiency in scattered fits
# (smoothing=0). Tiny, so the fit stays an interpolant/least-squares fit to ~1e-9 relative; it
# has no effect at all on data that are a tensor-product cubic (penalty null space).
_SCATTER_RIDGE = 1e-9
# Singular values below this fraction of the largest count as zero in the 1-D collocation solve.
_RCOND = 1e-10
# Angles within this many radians outside the grid are not reported as out of grid (rounding of
# degree->radian conversions at the bounds).
_GRID_ATOL = 1e-9


# --------------------------------------------------------------------------------------------
# Grid
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SplineGrid:
    """Uniform node grid of a tensor-product cubic B-spline over 1-4 DOFs.

    Parameters
    ----------
    names : tuple of str
        DOF (coordinate) names, in the order of the coefficient axes and of angle columns.
    lower, upper : array_like of float, shape (n_dofs,)
        First and last node per DOF, in radians; ``lower < upper``.
    n_nodes : array_like of int, shape (n_dofs,)
        Number of nodes per DOF (>= 2), i.e. ``n_nodes - 1`` intervals.

    Raises
    ------
    ValueError
        Naming the offending parameter and value, when the grid is invalid.
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    n_nodes: np.ndarray

    def __post_init__(self):
        names = self.names
        if isinstance(names, str):
            names = (names,)
        names = tuple(names)
        if not 1 <= len(names) <= MAX_DOFS:
            raise ValueError(
                f"SplineGrid: names = {names!r} has {len(names)} DOFs; a spline spans 1 to {MAX_DOFS} DOFs"
            )
        for name in names:
            if not isinstance(name, str) or not name:
                raise ValueError(f"SplineGrid: names contains {name!r}; DOF names must be non-empty strings")
        if len(set(names)) != len(names):
            raise ValueError(f"SplineGrid: names = {names!r} contains duplicates")
        n = len(names)

        def as_vector(value, label, dtype):
            try:
                arr = np.array(value, dtype=dtype, ndmin=1)
            except (TypeError, ValueError):
                raise ValueError(f"SplineGrid: {label} = {value!r} is not numeric") from None
            if arr.shape != (n,):
                raise ValueError(
                    f"SplineGrid: {label} = {value!r} must have one value per DOF ({n} for names {names!r})"
                )
            return arr

        lower = as_vector(self.lower, "lower", float)
        upper = as_vector(self.upper, "upper", float)
        raw_nodes = as_vector(self.n_nodes, "n_nodes", float)
        for j, name in enumerate(names):
            # float(): plain reprs in messages (numpy 2 would print np.float64(...)).
            lo, hi, nn = float(lower[j]), float(upper[j]), float(raw_nodes[j])
            if not np.isfinite(lo):
                raise ValueError(f"SplineGrid: lower = {lo!r} for DOF {name!r} must be finite")
            if not np.isfinite(hi):
                raise ValueError(f"SplineGrid: upper = {hi!r} for DOF {name!r} must be finite")
            if not lo < hi:
                raise ValueError(
                    f"SplineGrid: lower = {lo!r} must be < upper = {hi!r} for DOF {name!r}"
                )
            if not (np.isfinite(nn) and nn == int(nn)):
                raise ValueError(f"SplineGrid: n_nodes = {nn!r} for DOF {name!r} must be an integer")
            if nn < 2:
                raise ValueError(f"SplineGrid: n_nodes = {int(nn)} for DOF {name!r} must be >= 2")
        n_nodes = raw_nodes.astype(np.int64)
        for arr in (lower, upper, n_nodes):
            arr.setflags(write=False)  # the dataclass is frozen; keep its arrays immutable too
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "n_nodes", n_nodes)

    # ndarray fields break the generated __eq__/__hash__; compare by value instead.
    def __eq__(self, other):
        if not isinstance(other, SplineGrid):
            return NotImplemented
        return (
            self.names == other.names
            and np.array_equal(self.lower, other.lower)
            and np.array_equal(self.upper, other.upper)
            and np.array_equal(self.n_nodes, other.n_nodes)
        )

    def __hash__(self):
        return hash((self.names, self.lower.tobytes(), self.upper.tobytes(), self.n_nodes.tobytes()))

    @property
    def n_dofs(self) -> int:
        """Number of DOFs (spline dimensions)."""
        return len(self.names)

    @property
    def shape(self) -> tuple[int, ...]:
        """Coefficient array shape, ``n_nodes + 2`` per DOF."""
        return tuple(int(n) + 2 for n in self.n_nodes)

    @property
    def h(self) -> np.ndarray:
        """Node spacing per DOF, in radians."""
        return (self.upper - self.lower) / (self.n_nodes - 1)

    @cached_property
    def _kernel_params(self):
        # Cached (instance __dict__, allowed on a frozen dataclass): evaluate is a hot path.
        strides = np.array([int(np.prod(self.shape[j + 1:])) for j in range(self.n_dofs)], dtype=np.int64)
        return self.lower, self.upper, 1.0 / self.h, self.n_nodes - 1, strides

    @property
    def nodes(self) -> tuple[np.ndarray, ...]:
        """Node positions per DOF (radians); the default sample grid of :func:`fit_bspline`."""
        return tuple(np.linspace(lo, hi, int(n)) for lo, hi, n in zip(self.lower, self.upper, self.n_nodes))


# --------------------------------------------------------------------------------------------
# 1-D basis
# --------------------------------------------------------------------------------------------
def _basis_1d(x: np.ndarray, lower: float, h: float, n_nodes: int):
    """Index of the first of the 4 non-zero bases at ``x`` and their weights.

    Returns ``first (m,)``, ``w, dw, d2w (m, 4)`` with derivatives per radian. ``x`` must already
    be inside the grid (callers clamp or validate).
    """
    u = (x - lower) / h
    # The last node belongs to the last interval, so the spline is defined on the closed range.
    k = np.clip(np.floor(u), 0, n_nodes - 2).astype(np.int64)
    t = u - k
    t2 = t * t
    t3 = t2 * t
    s = 1.0 - t
    w = np.stack([s * s * s, 3 * t3 - 6 * t2 + 4, -3 * t3 + 3 * t2 + 3 * t + 1, t3], axis=-1) / 6.0
    dw = np.stack([-s * s, 3 * t2 - 4 * t, -3 * t2 + 2 * t + 1, t2], axis=-1) / (2.0 * h)
    d2w = np.stack([s, 3 * t - 2, -3 * t + 1, t], axis=-1) / (h * h)
    return k, w, dw, d2w


def _collocation_1d(x: np.ndarray, lower: float, h: float, n_nodes: int) -> np.ndarray:
    """Dense collocation matrix ``(len(x), n_nodes + 2)`` of the 1-D basis at ``x``."""
    k, w, _, _ = _basis_1d(x, lower, h, n_nodes)
    a = np.zeros((x.size, n_nodes + 2))
    rows = np.arange(x.size)
    for i in range(4):
        a[rows, k + i] = w[:, i]
    return a


def _difference_matrix(n_coef: int, order: int) -> np.ndarray:
    """``order``-th finite-difference operator on ``n_coef`` coefficients."""
    return np.diff(np.eye(n_coef), n=order, axis=0)


def _penalty_order(n_nodes: int) -> int:
    # 4th differences of uniform cubic B-spline coefficients are the jumps of L''' at the knots:
    # their null space is exactly the cubics, so penalising them never biases a cubic. With 2-3
    # nodes that null space is too big to pin down an interpolant, so drop to order n_nodes.
    return min(4, int(n_nodes))


def _fit_operator_1d(x, lower, h, n_nodes, smoothing) -> np.ndarray:
    """Linear map ``S (n_nodes + 2, len(x))`` from samples on one axis to coefficients.

    ``smoothing == 0``: least squares, and whatever the data leave undetermined (always two
    degrees of freedom when sampling only at the nodes) is fixed by minimising the knot jumps of
    the third derivative (the limit of a vanishing 4th-difference penalty, computed exactly rather
    than with a tiny ridge so node interpolation stays exact). ``smoothing > 0``: P-spline with
    that penalty, weight relative to the data term.
    """
    a = _collocation_1d(x, lower, h, n_nodes)
    d = _difference_matrix(n_nodes + 2, _penalty_order(n_nodes))
    if smoothing > 0:
        ata = a.T @ a
        dtd = d.T @ d
        lam = smoothing * np.trace(ata) / np.trace(dtd)
        return np.linalg.solve(ata + lam * dtd, a.T)
    u, s, vt = np.linalg.svd(a, full_matrices=True)
    rank = int(np.sum(s > _RCOND * s[0]))
    a_pinv = vt[:rank].T @ (u[:, :rank].T / s[:rank, None])
    null = vt[rank:].T
    if null.shape[1] == 0:
        return a_pinv
    # Among all least-squares solutions a_pinv y + null z, take the least rough one.
    return a_pinv - null @ (np.linalg.pinv(d @ null) @ (d @ a_pinv))


# --------------------------------------------------------------------------------------------
# Fitting
# --------------------------------------------------------------------------------------------
def _check_inside(grid: SplineGrid, j: int, x: np.ndarray, what: str):
    tol = 1e-9 * (grid.upper[j] - grid.lower[j])
    if not np.all(np.isfinite(x)):
        raise ValueError(f"fit_bspline: {what} for DOF {grid.names[j]!r} contains non-finite values")
    lo, hi = float(np.min(x)), float(np.max(x))
    if lo < grid.lower[j] - tol or hi > grid.upper[j] + tol:
        raise ValueError(
            f"fit_bspline: {what} for DOF {grid.names[j]!r} spans [{lo!r}, {hi!r}] rad, outside the grid "
            f"[{float(grid.lower[j])!r}, {float(grid.upper[j])!r}]; the spline is clamped there, so widen the grid"
        )


def fit_bspline(grid: SplineGrid, lengths, *, points=None, smoothing: float = 0.0) -> np.ndarray:
    """Fit tensor-product cubic B-spline coefficients to sampled MTU lengths.

    Parameters
    ----------
    grid : SplineGrid
        Node grid of the spline.
    lengths : array_like
        Sampled lengths (metres). On a rectilinear sample grid: shape ``sample_shape`` or
        ``(n_mtus, *sample_shape)`` with ``sample_shape = tuple(len(p) for p in points)``.
        At scattered points: shape ``(n_samples,)`` or ``(n_mtus, n_samples)``.
    points : None, sequence of 1-D arrays, or ndarray (n_samples, n_dofs), optional
        Sample positions in radians, inside the grid. ``None``: samples at the grid nodes. A
        sequence of ascending 1-D arrays (one per DOF, in ``grid.names`` order; need not coincide
        with the nodes, may be denser): rectilinear sample grid, fitted by separable least
        squares, one 1-D solve per axis (Kronecker structure). A 2-D array: scattered samples,
        fitted by sparse least squares.
    smoothing : float, optional
        Weight (>= 0) of a roughness penalty on the 4th differences of the coefficients along
        each DOF (3rd differences with 3 nodes, 2nd with 2), relative to the data term
        (``lambda = smoothing * trace(A'A) / trace(D'D)``, so it does not depend on the number of
        samples or the units of length). ``0`` (default) gives plain least squares: an exact
        interpolant when sampling at the nodes. Interpolation at the nodes leaves two degrees of
        freedom per axis (``n_nodes`` equations, ``n_nodes + 2`` coefficients); they are fixed
        by minimising the sum of squared jumps of the third derivative at the interior knots (a
        least-squares form of the "not-a-knot" end condition). Cubics have no such jumps, so
        polynomials of degree <= 3 per axis are reproduced exactly. On a rectilinear grid the
        penalty is applied per axis (sequential 1-D P-spline smoothing); at scattered points it is
        the sum over axes, and with ``smoothing=0`` a vanishing weight (1e-9) still fills in
        coefficients that no sample touches.

    Returns
    -------
    ndarray
        Coefficients, shape ``grid.shape`` or ``(n_mtus, *grid.shape)`` when ``lengths`` had a
        leading MTU axis.

    Raises
    ------
    ValueError
        When shapes disagree, values are not finite, or sample points lie outside the grid.
    """
    if not isinstance(grid, SplineGrid):
        raise ValueError(f"fit_bspline: grid = {grid!r} must be a SplineGrid")
    smoothing = float(smoothing)
    if not (np.isfinite(smoothing) and smoothing >= 0):
        raise ValueError(f"fit_bspline: smoothing = {smoothing!r} must be finite and >= 0")
    y = np.asarray(lengths, dtype=float)
    if not np.all(np.isfinite(y)):
        raise ValueError("fit_bspline: lengths contains non-finite values (NaN/inf)")
    nd = grid.n_dofs

    scattered = isinstance(points, np.ndarray) and points.ndim == 2
    if not scattered:
        if points is None:
            axes = grid.nodes
        else:
            if isinstance(points, np.ndarray) and points.ndim == 1 and nd == 1:
                points = (points,)
            axes = tuple(np.asarray(p, dtype=float) for p in points)
            if len(axes) != nd or any(p.ndim != 1 for p in axes):
                raise ValueError(
                    f"fit_bspline: points must be {nd} 1-D arrays (one per DOF {grid.names}), "
                    f"got {len(axes)} arrays of shapes {[p.shape for p in axes]}"
                )
        for j, p in enumerate(axes):
            _check_inside(grid, j, p, "points")
            if p.size > 1 and np.any(np.diff(p) <= 0):
                raise ValueError(f"fit_bspline: points for DOF {grid.names[j]!r} must be strictly ascending")
        sample_shape = tuple(p.size for p in axes)
        if y.shape == sample_shape:
            lead = 0
        elif y.ndim == nd + 1 and y.shape[1:] == sample_shape:
            lead = 1
        else:
            raise ValueError(
                f"fit_bspline: lengths has shape {y.shape}; expected {sample_shape} or (n_mtus, *{sample_shape})"
            )
        coef = y
        for j, p in enumerate(axes):
            op = _fit_operator_1d(p, grid.lower[j], grid.h[j], int(grid.n_nodes[j]), smoothing)
            coef = np.moveaxis(np.tensordot(op, coef, axes=([1], [j + lead])), 0, j + lead)
        return np.ascontiguousarray(coef)

    pts = np.asarray(points, dtype=float)
    if pts.shape[1] != nd:
        raise ValueError(f"fit_bspline: points has shape {pts.shape}; expected (n_samples, {nd})")
    n_samples = pts.shape[0]
    for j in range(nd):
        _check_inside(grid, j, pts[:, j], "points")
    if y.shape == (n_samples,):
        rhs, lead = y[:, None], 0
    elif y.ndim == 2 and y.shape[1] == n_samples:
        rhs, lead = y.T, 1
    else:
        raise ValueError(
            f"fit_bspline: lengths has shape {y.shape}; expected ({n_samples},) or (n_mtus, {n_samples})"
        )
    a = _scattered_design(grid, pts)
    ata = (a.T @ a).tocsc()
    penalty = _scattered_penalty(grid)
    lam = max(smoothing, _SCATTER_RIDGE) * ata.diagonal().sum() / penalty.diagonal().sum()
    # The penalised system is singular exactly when some function in the penalty's null space
    # (a polynomial of degree < penalty order per axis) vanishes at every sample.
    null = np.ones((1, 1))
    for n in grid.n_nodes:
        d = _difference_matrix(int(n) + 2, _penalty_order(int(n)))
        null = np.kron(null, np.linalg.svd(d)[2][d.shape[0]:].T)
    sv = np.linalg.svd(np.asarray(a @ null), compute_uv=False)
    if sv.size < null.shape[1] or sv[-1] <= _RCOND * sv[0]:
        raise ValueError(
            f"fit_bspline: points ({n_samples} scattered samples) do not determine the spline on grid "
            f"{grid.names}; spread the samples over every DOF's range"
        )
    import scipy.sparse.linalg as spla  # lazy, as scipy.sparse below: ~0.15 s of every command's start-up

    solve = spla.splu((ata + lam * penalty).tocsc()).solve
    coef = solve(np.ascontiguousarray(a.T @ rhs))
    coef = coef.T.reshape((-1, *grid.shape))
    return coef if lead else coef[0]


def _scattered_design(grid: SplineGrid, pts: np.ndarray) -> sp.csr_matrix:
    """Sparse tensor-product collocation matrix ``(n_samples, prod(grid.shape))``."""
    import scipy.sparse as sp  # lazy: start-up time (see fit_bspline)

    n_samples, nd = pts.shape
    shape = grid.shape
    strides = np.array([int(np.prod(shape[j + 1:])) for j in range(nd)], dtype=np.int64)
    cols = np.zeros((n_samples, 1), dtype=np.int64)
    vals = np.ones((n_samples, 1))
    for j in range(nd):
        k, w, _, _ = _basis_1d(pts[:, j], grid.lower[j], grid.h[j], int(grid.n_nodes[j]))
        idx = (k[:, None] + np.arange(4)) * strides[j]
        cols = (cols[:, :, None] + idx[:, None, :]).reshape(n_samples, -1)
        vals = (vals[:, :, None] * w[:, None, :]).reshape(n_samples, -1)
    rows = np.repeat(np.arange(n_samples), cols.shape[1])
    return sp.csr_matrix((vals.ravel(), (rows, cols.ravel())), shape=(n_samples, int(np.prod(shape))))


def _scattered_penalty(grid: SplineGrid) -> sp.csc_matrix:
    """Sum over axes of the 1-D roughness penalty ``D'D`` embedded in the tensor product."""
    import scipy.sparse as sp  # lazy: start-up time (see fit_bspline)

    shape = grid.shape
    total = None
    for j, n in enumerate(grid.n_nodes):
        d = sp.csr_matrix(_difference_matrix(int(n) + 2, _penalty_order(int(n))))
        term = sp.identity(1, format="csr")
        for i, m in enumerate(shape):
            term = sp.kron(term, d.T @ d if i == j else sp.identity(m, format="csr"), format="csr")
        total = term if total is None else total + term
    return total.tocsc()


# --------------------------------------------------------------------------------------------
# Evaluation
# --------------------------------------------------------------------------------------------
_BLOCK = 64  # frames per parallel task: amortises the per-task scratch allocations
_PARALLEL_MIN_FRAMES = 256  # below this a serial loop beats waking the thread pool
_EMPTY3 = np.empty((0, 0, 0))  # placeholder for outputs not requested


@njit(cache=True)
def _dot4(w, s0, s1, s2, s3, dst, n):
    """``dst[:n] = w[0] s0 + w[1] s1 + w[2] s2 + w[3] s3`` (a contiguous, vectorisable loop)."""
    w0, w1, w2, w3 = w[0], w[1], w[2], w[3]
    for m in range(n):
        dst[m] = w0 * s0[m] + w1 * s1[m] + w2 * s2[m] + w3 * s3[m]


@njit(cache=True)
def _evaluate_range(start, stop, angles, lower, upper, inv_h, n_int, strides, coef_t, level, length, marm, dmarm):
    """Evaluate the spline and its signed derivatives for frames ``start:stop`` and all MTUs.

    ``coef_t`` is ``(n_coef, n_mtus)`` so every coefficient read is a contiguous row over MTUs,
    and all inner loops run over MTUs. ``level`` 0/1/2 selects length / + first / + second
    derivatives. The 4**nd support block is contracted one axis at a time (last axis first),
    carrying the value channel plus one first- and one second-derivative channel per contracted
    axis: ~3 * 4**nd multiply-adds per MTU instead of (1 + 2 nd) * 4**nd for the naive sum.
    """
    nd = angles.shape[1]
    n_mtus = coef_t.shape[1]
    n_ch = 1 + level * nd  # channel 0 value, 1 + j dL/dq_j, 1 + nd + j d2L/dq_j2
    n_pre = 1 << (2 * (nd - 1))  # support prefixes over axes 0..nd-2
    last = nd - 1
    wts = np.empty((3, nd, 4))  # basis weights, 1st and 2nd derivatives per axis
    offs = np.empty(n_pre, dtype=np.int64)
    buf_a = np.empty((n_ch, n_pre, n_mtus))
    buf_b = np.empty((n_ch, n_pre, n_mtus))
    for f in range(start, stop):
        bad = False
        base = 0
        for d in range(nd):
            x = angles[f, d]
            if np.isnan(x):
                bad = True
                break
            # Clamp: outside the grid the spline and its derivatives take boundary values.
            x = min(max(x, lower[d]), upper[d])
            u = (x - lower[d]) * inv_h[d]
            k = min(max(int(np.floor(u)), 0), n_int[d] - 1)
            t = u - k
            s = 1.0 - t
            t2 = t * t
            t3 = t2 * t
            wts[0, d, 0] = s * s * s / 6.0
            wts[0, d, 1] = (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0
            wts[0, d, 2] = (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
            wts[0, d, 3] = t3 / 6.0
            g1 = 0.5 * inv_h[d]
            wts[1, d, 0] = -s * s * g1
            wts[1, d, 1] = (3.0 * t2 - 4.0 * t) * g1
            wts[1, d, 2] = (-3.0 * t2 + 2.0 * t + 1.0) * g1
            wts[1, d, 3] = t2 * g1
            g2 = inv_h[d] * inv_h[d]
            wts[2, d, 0] = s * g2
            wts[2, d, 1] = (3.0 * t - 2.0) * g2
            wts[2, d, 2] = (1.0 - 3.0 * t) * g2
            wts[2, d, 3] = t * g2
            base += k * strides[d]
        if bad:
            for m in range(n_mtus):
                length[f, m] = np.nan
                for j in range(nd):
                    if level >= 1:
                        marm[f, m, j] = np.nan
                    if level >= 2:
                        dmarm[f, m, j] = np.nan
            continue
        # Coefficient offsets of the prefixes, first axis slowest (C order).
        offs[0] = base
        size = 1
        for d in range(nd - 1):
            for i in range(size - 1, -1, -1):  # backwards: in-place expansion
                o = offs[i]
                for a in range(3, -1, -1):
                    offs[4 * i + a] = o + a * strides[d]
            size *= 4
        # Last axis: contract 4 coefficient rows per prefix.
        sl = strides[last]
        for p in range(n_pre):
            o = offs[p]
            r0 = coef_t[o]
            r1 = coef_t[o + sl]
            r2 = coef_t[o + 2 * sl]
            r3 = coef_t[o + 3 * sl]
            _dot4(wts[0, last], r0, r1, r2, r3, buf_a[0, p], n_mtus)
            if level >= 1:
                _dot4(wts[1, last], r0, r1, r2, r3, buf_a[1 + last, p], n_mtus)
            if level >= 2:
                _dot4(wts[2, last], r0, r1, r2, r3, buf_a[1 + nd + last, p], n_mtus)
        # Remaining axes, ping-ponging between two buffers (no aliasing in _dot4).
        src = buf_a
        dst = buf_b
        size = n_pre
        for d in range(nd - 2, -1, -1):
            size //= 4
            for p in range(size):
                c0 = 4 * p
                v = src[0]
                _dot4(wts[0, d], v[c0], v[c0 + 1], v[c0 + 2], v[c0 + 3], dst[0, p], n_mtus)
                if level >= 1:
                    _dot4(wts[1, d], v[c0], v[c0 + 1], v[c0 + 2], v[c0 + 3], dst[1 + d, p], n_mtus)
                if level >= 2:
                    _dot4(wts[2, d], v[c0], v[c0 + 1], v[c0 + 2], v[c0 + 3], dst[1 + nd + d, p], n_mtus)
                # Derivative channels of axes already contracted only need the plain weights.
                for j in range(d + 1, nd):
                    for lv in range(1, level + 1):
                        ch = (1 if lv == 1 else 1 + nd) + j
                        sc = src[ch]
                        _dot4(wts[0, d], sc[c0], sc[c0 + 1], sc[c0 + 2], sc[c0 + 3], dst[ch, p], n_mtus)
            src, dst = dst, src
        for m in range(n_mtus):
            length[f, m] = src[0, 0, m]
        if level >= 1:
            for m in range(n_mtus):
                for j in range(nd):
                    marm[f, m, j] = -src[1 + j, 0, m]
        if level >= 2:
            for m in range(n_mtus):
                for j in range(nd):
                    dmarm[f, m, j] = -src[1 + nd + j, 0, m]


@njit(cache=True, parallel=True)
def _evaluate_parallel(angles, lower, upper, inv_h, n_int, strides, coef_t, level, length, marm, dmarm):
    """:func:`_evaluate_range` over blocks of frames spread across the numba threads."""
    n_frames = angles.shape[0]
    n_blocks = (n_frames + _BLOCK - 1) // _BLOCK
    for b in prange(n_blocks):
        _evaluate_range(
            b * _BLOCK, min((b + 1) * _BLOCK, n_frames), angles, lower, upper, inv_h, n_int, strides,
            coef_t, level, length, marm, dmarm,
        )


def _as_angles(grid: SplineGrid, angles, caller: str) -> np.ndarray:
    q = np.asarray(angles, dtype=float)
    if q.ndim == 1 and grid.n_dofs == 1:
        q = q[:, None]
    if q.ndim != 2 or q.shape[1] != grid.n_dofs:
        raise ValueError(
            f"{caller}: angles has shape {q.shape}; expected (n_frames, {grid.n_dofs}) with columns {grid.names}"
        )
    return q


def out_of_grid(grid: SplineGrid, angles) -> np.ndarray:
    """Count, per DOF, the frames whose angle lies outside the grid (and is therefore clamped).

    Parameters
    ----------
    grid : SplineGrid
        Node grid.
    angles : array_like, shape (n_frames, n_dofs)
        Joint angles in radians, columns in ``grid.names`` order.

    Returns
    -------
    ndarray of int, shape (n_dofs,)
        Number of frames below ``lower`` or above ``upper`` (by more than 1e-9 rad) per DOF.
        NaN angles are not counted.
    """
    q = _as_angles(grid, angles, "out_of_grid")
    outside = (q < grid.lower - _GRID_ATOL) | (q > grid.upper + _GRID_ATOL)
    return outside.sum(axis=0).astype(np.int64)


def evaluate_bspline(grid: SplineGrid, coefficients, angles, *, derivatives: int = 2):
    """Evaluate MTU length, moment arms and moment-arm derivatives from a B-spline.

    Parameters
    ----------
    grid : SplineGrid
        Node grid of the spline.
    coefficients : array_like
        Shape ``(n_mtus, *grid.shape)`` or ``grid.shape`` (a single MTU without the MTU axis).
    angles : array_like, shape (n_frames, n_dofs)
        Joint angles in radians, columns in ``grid.names`` order (a 1-D array is accepted for a
        1-DOF grid). Angles outside ``[lower, upper]`` are clamped to the boundary, derivatives
        included; count them with :func:`out_of_grid`. A NaN angle gives NaN outputs in its frame.
    derivatives : {0, 1, 2}, optional
        Highest derivative computed: 0 length only, 1 adds moment arms, 2 (default) adds their
        derivatives. Skipped outputs are returned as ``None``.

    Returns
    -------
    length : ndarray, shape (n_frames, n_mtus)
        MTU length (units of the coefficients, metres).
    moment_arms : ndarray, shape (n_frames, n_mtus, n_dofs) or None
        ``-dL/dtheta_j`` (metres per radian).
    dmoment_arms : ndarray, shape (n_frames, n_mtus, n_dofs) or None
        ``-d2L/dtheta_j2`` (same-DOF second derivative, metres per radian squared).

    Without the MTU axis on ``coefficients`` the MTU axis is dropped from the outputs too.
    """
    if not isinstance(grid, SplineGrid):
        raise ValueError(f"evaluate_bspline: grid = {grid!r} must be a SplineGrid")
    if derivatives not in (0, 1, 2):
        raise ValueError(f"evaluate_bspline: derivatives = {derivatives!r} must be 0, 1 or 2")
    c = np.asarray(coefficients, dtype=float)
    if c.shape == grid.shape:
        squeeze = True
        c = c[None]
    elif c.ndim == grid.n_dofs + 1 and c.shape[1:] == grid.shape:
        squeeze = False
    else:
        raise ValueError(
            f"evaluate_bspline: coefficients has shape {c.shape}; expected {grid.shape} or (n_mtus, *{grid.shape})"
        )
    q = np.ascontiguousarray(_as_angles(grid, angles, "evaluate_bspline"))
    nd = grid.n_dofs
    n_frames, n_mtus = q.shape[0], c.shape[0]
    coef_t = np.ascontiguousarray(c.reshape(n_mtus, -1).T)
    length = np.empty((n_frames, n_mtus))
    marm = np.empty((n_frames, n_mtus, nd)) if derivatives >= 1 else _EMPTY3
    dmarm = np.empty((n_frames, n_mtus, nd)) if derivatives >= 2 else _EMPTY3
    args = (q, *grid._kernel_params, coef_t, derivatives, length, marm, dmarm)
    # Waking the thread pool costs tens of microseconds: not worth it for a few frames.
    if n_frames >= _PARALLEL_MIN_FRAMES and numba.get_num_threads() > 1:
        _evaluate_parallel(*args)
    else:
        _evaluate_range(0, n_frames, *args)
    marm = marm if derivatives >= 1 else None
    dmarm = dmarm if derivatives >= 2 else None
    if squeeze:
        length = length[:, 0]
        marm = None if marm is None else marm[:, 0]
        dmarm = None if dmarm is None else dmarm[:, 0]
    return length, marm, dmarm


# --------------------------------------------------------------------------------------------
# Model-level container
# --------------------------------------------------------------------------------------------
class MTUSplineSet:
    """Groups of MTUs sharing a spline grid, evaluated into model MTU and DOF order.

    Parameters
    ----------
    groups : sequence of (SplineGrid, sequence of str, array_like)
        Per group: its grid, the names of its MTUs, and coefficients of shape
        ``(len(mtu_names), *grid.shape)``.
    mtu_order : sequence of str
        Model MTU order: the MTU axis of the outputs. Every MTU must be in exactly one group.
    dof_order : sequence of str
        Model DOF order: the DOF axis of the outputs. Every group DOF must be listed; a DOF that a
        group does not span gets zero moment arm (and derivative) for that group's MTUs.

    Raises
    ------
    ValueError
        On unknown, duplicated or missing MTU/DOF names and on coefficient shape mismatches.
    """

    def __init__(self, groups, mtu_order: Sequence[str], dof_order: Sequence[str]):
        self.mtu_order = tuple(mtu_order)
        self.dof_order = tuple(dof_order)
        for label, order in (("mtu_order", self.mtu_order), ("dof_order", self.dof_order)):
            if len(set(order)) != len(order):
                dup = sorted({n for n in order if order.count(n) > 1})
                raise ValueError(f"MTUSplineSet: {label} contains duplicates {dup}")
        mtu_index = {n: i for i, n in enumerate(self.mtu_order)}
        dof_index = {n: i for i, n in enumerate(self.dof_order)}
        self._groups = []
        owner: dict[str, int] = {}
        for g, group in enumerate(groups):
            try:
                grid, names, coef = group
            except (TypeError, ValueError):
                raise ValueError(
                    f"MTUSplineSet: groups[{g}] must be (grid, mtu_names, coefficients), got {group!r:.80}"
                ) from None
            if not isinstance(grid, SplineGrid):
                raise ValueError(f"MTUSplineSet: groups[{g}] grid = {grid!r} must be a SplineGrid")
            names = (names,) if isinstance(names, str) else tuple(names)
            coef = np.asarray(coef, dtype=float)
            if coef.shape != (len(names), *grid.shape):
                raise ValueError(
                    f"MTUSplineSet: groups[{g}] coefficients has shape {coef.shape}; expected "
                    f"{(len(names), *grid.shape)} for MTUs {list(names)} on grid {grid.names}"
                )
            for n in names:
                if n not in mtu_index:
                    raise ValueError(f"MTUSplineSet: groups[{g}] MTU {n!r} is not in mtu_order")
                if n in owner:
                    raise ValueError(f"MTUSplineSet: MTU {n!r} is in groups[{owner[n]}] and groups[{g}]")
                owner[n] = g
            for d in grid.names:
                if d not in dof_index:
                    raise ValueError(f"MTUSplineSet: groups[{g}] DOF {d!r} is not in dof_order {list(self.dof_order)}")
            self._groups.append((
                grid,
                np.array([mtu_index[n] for n in names], dtype=np.int64),
                np.array([dof_index[d] for d in grid.names], dtype=np.int64),
                np.ascontiguousarray(coef),
            ))
        missing = [n for n in self.mtu_order if n not in owner]
        if missing:
            raise ValueError(f"MTUSplineSet: MTUs {missing} in mtu_order have no spline group")

    @property
    def groups(self):
        """Tuple of ``(grid, model MTU indices, model DOF indices, coefficients)`` per group."""
        return tuple(self._groups)

    def _model_angles(self, angles, dof_names) -> np.ndarray:
        """Angles as ``(n_frames, n_model_dofs)`` in ``dof_order`` (NaN for DOFs not given)."""
        if isinstance(angles, Mapping):
            cols = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in angles.items()}
        else:
            q = np.asarray(angles, dtype=float)
            names = self.dof_order if dof_names is None else tuple(dof_names)
            if q.ndim != 2 or q.shape[1] != len(names):
                raise ValueError(
                    f"MTUSplineSet: angles has shape {q.shape}; expected (n_frames, {len(names)}) for DOFs {list(names)}"
                )
            cols = {n: q[:, i] for i, n in enumerate(names)}
        sizes = {v.size for v in cols.values()}
        if len(sizes) > 1:
            raise ValueError(f"MTUSplineSet: angle columns have different lengths {sorted(sizes)}")
        n_frames = sizes.pop() if sizes else 0
        needed = {self.dof_order[j] for _, _, dofs, _ in self._groups for j in dofs}
        absent = sorted(needed - cols.keys())
        if absent:
            raise ValueError(f"MTUSplineSet: angles are missing DOFs {absent}")
        out = np.full((n_frames, len(self.dof_order)), np.nan)
        for j, n in enumerate(self.dof_order):
            if n in cols:
                out[:, j] = cols[n]
        return out

    def evaluate(self, angles, dof_names: Sequence[str] | None = None, *, derivatives: int = 2):
        """Evaluate all MTUs at the given poses.

        Parameters
        ----------
        angles : mapping of str to array_like (n_frames,), or array_like (n_frames, n)
            Joint angles in radians, by DOF name, or as columns named by ``dof_names``
            (default ``dof_order``). Extra DOFs are ignored.
        dof_names : sequence of str, optional
            Column names of an angle array.
        derivatives : {0, 1, 2}, optional
            As in :func:`evaluate_bspline`.

        Returns
        -------
        lengths : ndarray, shape (n_frames, n_mtus)
            In ``mtu_order``.
        moment_arms : ndarray, shape (n_frames, n_mtus, n_model_dofs) or None
            ``-dL/dtheta`` in ``dof_order``; zero for DOFs an MTU's group does not span.
        dmoment_arms : ndarray, shape (n_frames, n_mtus, n_model_dofs) or None
            ``-d2L/dtheta2`` (same DOF), zero likewise.
        """
        q = self._model_angles(angles, dof_names)
        n_frames, n_mtus, n_dofs = q.shape[0], len(self.mtu_order), len(self.dof_order)
        lengths = np.empty((n_frames, n_mtus))
        marm = np.zeros((n_frames, n_mtus, n_dofs)) if derivatives >= 1 else None
        dmarm = np.zeros((n_frames, n_mtus, n_dofs)) if derivatives >= 2 else None
        for grid, mtus, dofs, coef in self._groups:
            l_g, r_g, dr_g = evaluate_bspline(grid, coef, q[:, dofs], derivatives=derivatives)
            lengths[:, mtus] = l_g
            if marm is not None:
                marm[:, mtus[:, None], dofs[None, :]] = r_g
            if dmarm is not None:
                dmarm[:, mtus[:, None], dofs[None, :]] = dr_g
        return lengths, marm, dmarm

    def out_of_grid(self, angles, dof_names: Sequence[str] | None = None) -> dict[str, int]:
        """Frames outside some group's grid, per model DOF spanned by any group.

        Parameters
        ----------
        angles, dof_names
            As in :meth:`evaluate`.

        Returns
        -------
        dict of str to int
            DOF name -> number of frames clamped by at least one group spanning that DOF.
        """
        q = self._model_angles(angles, dof_names)
        outside = np.zeros(q.shape, dtype=bool)
        for grid, _, dofs, _ in self._groups:
            qg = q[:, dofs]
            outside[:, dofs] |= (qg < grid.lower - _GRID_ATOL) | (qg > grid.upper + _GRID_ATOL)
        spanned = sorted({int(j) for _, _, dofs, _ in self._groups for j in dofs})
        return {self.dof_order[j]: int(outside[:, j].sum()) for j in spanned}
