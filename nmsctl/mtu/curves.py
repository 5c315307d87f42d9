"""Normalised muscle–tendon curves as Forsythe–Malcolm–Moler (FMM) cubic splines.

CEINMS interpolates its curve point lists (active and passive force–length, force–velocity,
tendon force–strain) with the cubic spline of Forsythe, Malcolm & Moler, *Computer Methods for
Mathematical Computations* (1977), routines ``spline``/``seval``. The end conditions are not the
"natural" ones: the third derivative at each end equals the third derivative of the cubic through
the first (last) four points. With duplicated-looking knots (0.401, 0.402, 0.4035 …) this choice
changes the curve shape markedly compared with a natural spline, so we reproduce it exactly,
including the way ``seval`` extrapolates (the first piece left of the first knot, the last piece
continued to the right of the last knot).

Storage follows ``spline``: for ``n`` knots the arrays ``b, c, d`` have length ``n`` and on
``[x[i], x[i+1])`` the curve is ``y[i] + t*(b[i] + t*(c[i] + t*d[i]))`` with ``t = u - x[i]``;
index ``n-1`` holds the coefficients used at and beyond the last knot.

The scalar evaluators :func:`fmm_eval`, :func:`fmm_eval_deriv` and :func:`fmm_eval_both` are numba
functions meant to be called from other compiled kernels with the arrays of :meth:`Curve.packed`.

Besides CEINMS' point-list curves this module provides the analytic curve sets of two OpenSim
muscle models, selectable by name (:meth:`CurveSet.named`, ``<curveSet>`` in the model XML):

* ``deGrooteFregly2016``: De Groote, Kinney, Rao & Fregly (2016), Ann Biomed Eng 44:2922-2936
  (sum of three Gaussian-like active force–length terms, exponential passive and tendon curves,
  inverse-hyperbolic-sine force–velocity), with OpenSim 4.6's parametrisation (see
  :class:`DeGrooteFregly2016Curves`);
* ``thelen2003``: Thelen (2003), J Biomech Eng 125:70-77 (Gaussian active force–length,
  exponential passive curve, exponential toe + linear tendon, Hill-type hyperbolic
  force–velocity); see :class:`Thelen2003Curves`.

Both are evaluated in the compiled kernels through the same piecewise-cubic representation as the
FMM splines: a dense cubic Hermite table (:meth:`Curve.from_hermite`) of the exact function and
its exact derivative, with knots at every kink, accurate to ~1e-9 of the curves' scale (the tests
check it). The kernels therefore run unchanged (and as fast) for every curve set.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, fields, replace

import numba
import numpy as np

__all__ = [
    "Curve",
    "CurveSet",
    "fmm_coefficients",
    "fmm_eval",
    "fmm_eval_deriv",
    "fmm_eval_both",
    "fmm_locate",
    "fmm_eval_both_hint",
    "curve_table",
    "table_locate",
    "table_eval_both",
    "vector_table",
    "vector_table_eval",
    "CURVE_NAMES",
    "CURVE_SETS",
    "CURVE_SET_PARAMETERS",
    "DeGrooteFregly2016Curves",
    "Thelen2003Curves",
]

#: Names of the four curves of a :class:`CurveSet`, in the order used by :meth:`CurveSet.packed`.
CURVE_NAMES = ("active_force_length", "passive_force_length", "force_velocity", "tendon_force_strain")


def fmm_coefficients(x, y):
    """Coefficients of the Forsythe–Malcolm–Moler interpolating cubic spline.

    Parameters
    ----------
    x : array_like, shape (n,)
        Knots, strictly increasing, ``n >= 2``.
    y : array_like, shape (n,)
        Values at the knots.

    Returns
    -------
    b, c, d : ndarray, shape (n,)
        First-, second- and third-order coefficients: on ``[x[i], x[i+1])`` the spline is
        ``y[i] + t*(b[i] + t*(c[i] + t*d[i]))`` with ``t = u - x[i]``. ``b[n-1]``, ``c[n-1]`` and
        ``d[n-1]`` continue the last piece beyond ``x[n-1]``.

    Notes
    -----
    ``n == 2`` gives the straight line. ``n == 3`` uses FMM's rule for three points (zero third
    derivative at both ends, i.e. the parabola through the points). For ``n >= 4`` the third
    derivative at each end matches the cubic through the four end points. Inputs are not
    validated here; :class:`Curve` does that.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    n = x.size
    b = np.zeros(n)
    c = np.zeros(n)
    d = np.zeros(n)
    if n == 2:
        b[:] = (y[1] - y[0]) / (x[1] - x[0])
        return b, c, d

    # Tridiagonal system for sigma_i = s''(x_i)/6, stored in c; diagonal in b, off-diagonal in d.
    h = np.diff(x)
    d[: n - 1] = h
    slope = np.diff(y) / h                      # divided differences [x_i, x_{i+1}]
    b[1 : n - 1] = 2.0 * (h[:-1] + h[1:])
    c[1 : n - 1] = slope[1:] - slope[:-1]
    # End rows: -h*sigma_0 + h*sigma_1 = h^2 * (third divided difference of the end cubic).
    b[0] = -h[0]
    b[n - 1] = -h[n - 2]
    c[0] = 0.0
    c[n - 1] = 0.0
    if n > 3:
        c0 = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        cn = c[n - 2] / (x[n - 1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
        c[0] = c0 * h[0] ** 2 / (x[3] - x[0])
        c[n - 1] = -cn * h[n - 2] ** 2 / (x[n - 1] - x[n - 4])

    # Forward elimination (the system is symmetric: sub- and super-diagonal are both h).
    for i in range(1, n):
        t = h[i - 1] / b[i - 1]
        b[i] -= t * h[i - 1]
        c[i] -= t * c[i - 1]
    # Back substitution.
    c[n - 1] /= b[n - 1]
    for i in range(n - 2, -1, -1):
        c[i] = (c[i] - h[i] * c[i + 1]) / b[i]

    # Polynomial coefficients from sigma.
    sigma = c.copy()
    b[n - 1] = slope[n - 2] + h[n - 2] * (sigma[n - 2] + 2.0 * sigma[n - 1])
    b[: n - 1] = slope - h * (sigma[1:] + 2.0 * sigma[:-1])
    d[: n - 1] = (sigma[1:] - sigma[:-1]) / h
    d[n - 1] = d[n - 2]
    c[:] = 3.0 * sigma
    return b, c, d


@numba.njit(cache=True, inline="always")
def _fmm_interval(xk, u):
    """Index of the piece used by ``seval`` at ``u`` (0 left of the knots, n-1 at/after the last)."""
    i = 0
    j = xk.shape[0]
    while j > i + 1:
        k = (i + j) // 2
        if u < xk[k]:
            j = k
        else:
            i = k
    return i


@numba.njit(cache=True, inline="always")
def fmm_eval(xk, y, b, c, d, u):
    """Value of an FMM spline at scalar ``u`` (compiled; callable from numba kernels).

    Parameters
    ----------
    xk, y, b, c, d : ndarray, shape (n,)
        Knots, values and coefficients (see :func:`fmm_coefficients`).
    u : float
        Evaluation point; outside the knots the end pieces are extended as in ``seval``.

    Returns
    -------
    float
    """
    i = _fmm_interval(xk, u)
    t = u - xk[i]
    return y[i] + t * (b[i] + t * (c[i] + t * d[i]))


@numba.njit(cache=True, inline="always")
def fmm_eval_deriv(xk, y, b, c, d, u):
    """First derivative of an FMM spline at scalar ``u`` (compiled).

    Parameters
    ----------
    xk, y, b, c, d : ndarray, shape (n,)
        Knots, values and coefficients.
    u : float
        Evaluation point.

    Returns
    -------
    float
    """
    i = _fmm_interval(xk, u)
    t = u - xk[i]
    return b[i] + t * (2.0 * c[i] + 3.0 * t * d[i])


@numba.njit(cache=True, inline="always")
def fmm_eval_both(xk, y, b, c, d, u):
    """Value and first derivative of an FMM spline at ``u`` with a single interval search.

    Parameters
    ----------
    xk, y, b, c, d : ndarray, shape (n,)
        Knots, values and coefficients.
    u : float
        Evaluation point.

    Returns
    -------
    value, derivative : float
    """
    i = _fmm_interval(xk, u)
    t = u - xk[i]
    return (y[i] + t * (b[i] + t * (c[i] + t * d[i])), b[i] + t * (2.0 * c[i] + 3.0 * t * d[i]))


@numba.njit(cache=True, inline="always")
def fmm_locate(xk, u, hint):
    """Piece index for ``u`` (as :func:`fmm_eval`), trying the piece ``hint`` first.

    Like ``seval``, which remembers the last interval, this makes repeated evaluations at nearby
    points cost two comparisons. The result does not depend on ``hint`` (any integer is safe).

    Parameters
    ----------
    xk : ndarray, shape (n,)
        Knots.
    u : float
        Evaluation point.
    hint : int
        Guess of the piece index (e.g. the previous result).

    Returns
    -------
    int
        ``0`` left of ``xk[1]``, ``n-1`` at or right of ``xk[n-1]``, else ``i`` with
        ``xk[i] <= u < xk[i+1]``.
    """
    n = xk.shape[0]
    if 0 <= hint < n:
        if (hint == 0 or xk[hint] <= u) and (hint == n - 1 or u < xk[hint + 1]):
            return hint
    return _fmm_interval(xk, u)


@numba.njit(cache=True, inline="always")
def fmm_eval_both_hint(xk, y, b, c, d, u, hint):
    """Value, derivative and piece index of an FMM spline at ``u``, searching from ``hint``.

    Parameters
    ----------
    xk, y, b, c, d : ndarray, shape (n,)
        Knots, values and coefficients.
    u : float
        Evaluation point.
    hint : int
        Guess of the piece index.

    Returns
    -------
    value, derivative : float
    index : int
        The piece used (pass it back as the next ``hint``).
    """
    i = fmm_locate(xk, u, hint)
    t = u - xk[i]
    return (y[i] + t * (b[i] + t * (c[i] + t * d[i])), b[i] + t * (2.0 * c[i] + 3.0 * t * d[i]), i)


# ----------------------------------------------------------------------------------------------
# One flat table per curve, for the compiled MTU kernels
# ----------------------------------------------------------------------------------------------
#: Tables with more knots than this get a uniform piece grid; below it the remembered piece and a
#: binary search of a few steps are as fast.
GRID_MIN_KNOTS = 64
#: Header of a curve table: n, grid origin, grid cells per unit, number of grid cells.
_TABLE_HEADER = 4


#: at most this many runs of equally spaced knots make a table "piecewise uniform"
MAX_UNIFORM_RUNS = 8


def _uniform_runs(x):
    """Runs of equally spaced knots in ``x[1:n-1]`` as (first knot, 1/spacing, first piece), or
    None when there are more than :data:`MAX_UNIFORM_RUNS` of them or a 1/spacing overflows."""
    n = x.size
    k = np.arange(1, n - 1)  # pieces 1 .. n-2 span [x[k], x[k+1])
    h = x[k + 1] - x[k]
    new = np.ones(h.size, dtype=bool)
    new[1:] = np.abs(h[1:] - h[:-1]) > 1e-9 * np.maximum(np.abs(h[1:]), np.abs(h[:-1]))
    first = k[new]
    if first.size > MAX_UNIFORM_RUNS:
        return None
    with np.errstate(divide="ignore", over="ignore"):
        inverse = 1.0 / (x[first + 1] - x[first])
    if not np.all(np.isfinite(inverse)):
        # subnormal spacing: 1/spacing overflows and (u - x0) * inf is NaN at a knot
        return None
    return [(x[i], float(v), float(i)) for i, v in zip(first, inverse)]


def _grid_fits(x) -> bool:
    """Whether the lookup grid's cells per unit are finite (not with subnormal knot spacing)."""
    with np.errstate(divide="ignore", over="ignore"):
        span = x[-1] - x[1]
        return bool(np.isfinite(span / np.diff(x[1:]).min()) and np.isfinite(16 * x.size / span))


def curve_table(x, y, b, c, d):
    """One contiguous float64 array holding a piecewise cubic and a lookup grid for its pieces.

    The kernels take one array per curve instead of five: fewer arguments keep the compiled
    helpers small enough for LLVM to inline them (each extra array argument is seven machine
    words), and a piece's four coefficients share a cache line.

    Layout: ``[n, origin, cells_per_unit, n_cells]``, then the ``n`` knots, then ``y, b, c, d``
    interleaved per piece (``4 n`` values), then the lookup data. Dense tables (more than
    :data:`GRID_MIN_KNOTS` knots) need it: a Newton iterate moves several knots per step, so the
    remembered piece rarely holds there and a binary search (~11 unpredictable branches) was most
    of a curve evaluation.

    * Piecewise-uniform knots (the Hermite tables of the analytic curve sets, 200–2,200 knots in
      one to three equally spaced runs over ``[x[1], x[n-1]]``): ``n_cells = -runs`` and, per run,
      its first knot, 1/spacing and first piece; the piece is computed from ``u`` (no grid read:
      one dependent memory access less per lookup, 11–17 % faster forward model with these sets).
    * Other dense tables: ``n_cells`` start pieces of a uniform grid over ``[x[1], x[n-1])`` with
      about four cells per knot where the knots are densest.
    * At most :data:`GRID_MIN_KNOTS` knots: nothing (``n_cells = 0``; remembered piece, bisection).

    The lookup data only decide where the search starts: :func:`table_locate` returns exactly the
    piece of :func:`fmm_locate`, so the values are the same bits in every mode.

    Parameters
    ----------
    x, y, b, c, d : ndarray, shape (n,)
        Knots (strictly increasing), values and coefficients (as :meth:`Curve.packed`).

    Returns
    -------
    ndarray of float64, read-only
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    coef = np.stack([np.asarray(a, dtype=np.float64) for a in (y, b, c, d)], axis=1).ravel()
    runs = _uniform_runs(x) if n > GRID_MIN_KNOTS else None
    if runs is not None:
        # piecewise-uniform knots (the analytic sets' tables): the piece is computed from u in
        # its run, no grid to read (one dependent memory access less per lookup)
        lo, per_unit, n_cells = 0.0, 0.0, -len(runs)
        start = np.array([v for run in runs for v in run], dtype=np.float64)
    elif n > GRID_MIN_KNOTS and _grid_fits(x):
        lo, hi = x[1], x[n - 1]
        span = hi - lo
        # about four cells per knot where the knots are densest (at most 16 per knot overall): the
        # start piece then holds for most u and the walk's unpredictable branch is rarely taken
        # (one cell per knot walked on about half the lookups; measured 5-10 % faster forward
        # model with the analytic sets, identical pieces)
        n_cells = int(min(16 * n, 4 * math.ceil(span / np.diff(x[1:]).min()) + 1))
        per_unit = n_cells / span
        edges = lo + np.arange(n_cells) / per_unit
        start = np.clip(np.searchsorted(x, edges, side="right") - 1, 1, n - 2).astype(np.float64)
    else:
        lo, per_unit, n_cells, start = 0.0, 0.0, 0, np.empty(0)
    head = np.array([n, lo, per_unit, n_cells], dtype=np.float64)
    return _readonly(np.concatenate((head, x, coef, start)))


@numba.njit(cache=True, inline="always")
def table_locate(tab, u, hint):
    """Piece index of ``u`` in a :func:`curve_table`.

    Small tables: ``hint`` if it holds, else bisection. Piecewise-uniform tables: the piece
    computed from the run's spacing; tables with a grid: the grid's start piece; both walked a step
    if rounding put them one off (the hint is not tried: it rarely holds there).

    Parameters
    ----------
    tab : ndarray
        A :func:`curve_table`.
    u : float
        Evaluation point.
    hint : int
        Guess of the piece index (any integer is safe).

    Returns
    -------
    int
        The same index as :func:`fmm_locate` on the table's knots, for every ``u`` (NaN included)
        and every hint.
    """
    n = int(tab[0])
    k0 = _TABLE_HEADER  # tab[k0 + i] is knot i
    n_cells = int(tab[3])
    if n_cells == 0:
        if 0 <= hint < n:
            if (hint == 0 or tab[k0 + hint] <= u) and (hint == n - 1 or u < tab[k0 + hint + 1]):
                return hint
        i = 0
        j = n
        while j > i + 1:
            k = (i + j) // 2
            if u < tab[k0 + k]:
                j = k
            else:
                i = k
        return i
    if u < tab[k0 + 1]:
        return 0
    if not u < tab[k0 + n - 1]:  # at/after the last knot, or NaN (as the bisection)
        return n - 1
    if n_cells < 0:
        # piecewise-uniform knots: the run holding u, then the piece from the spacing
        q = k0 + 5 * n + 3 * (-n_cells - 1)
        while q > k0 + 5 * n and u < tab[q]:
            q -= 3
        i = int(tab[q + 2]) + int((u - tab[q]) * tab[q + 1])
        if i > n - 2:
            i = n - 2
        while u < tab[k0 + i]:
            i -= 1
        while u >= tab[k0 + i + 1]:
            i += 1
        return i
    cell = int((u - tab[1]) * tab[2])
    if cell >= n_cells:
        cell = n_cells - 1
    elif cell < 0:
        cell = 0
    i = int(tab[k0 + 5 * n + cell])
    # x[1] <= u < x[n-1] keeps both walks inside [1, n-2]
    while u < tab[k0 + i]:
        i -= 1
    while u >= tab[k0 + i + 1]:
        i += 1
    return i


@numba.njit(cache=True, inline="always")
def table_eval_both(tab, u, hint):
    """Value, first derivative and piece index at ``u`` of a :func:`curve_table`.

    Parameters
    ----------
    tab : ndarray
        A :func:`curve_table`.
    u : float
        Evaluation point.
    hint : int
        Guess of the piece index (pass the returned index back).

    Returns
    -------
    value, derivative : float
    index : int
    """
    i = table_locate(tab, u, hint)
    n = int(tab[0])
    t = u - tab[_TABLE_HEADER + i]
    q = _TABLE_HEADER + n + 4 * i
    yi = tab[q]
    bi = tab[q + 1]
    ci = tab[q + 2]
    di = tab[q + 3]
    return (yi + t * (bi + t * (ci + t * di)), bi + t * (2.0 * ci + 3.0 * t * di), i)


#: A :func:`vector_table` has at most this many grid cells (knots so unevenly spaced that it
#: would need more leave the curve set to the scalar kernels).
VECTOR_TABLE_MAX_CELLS = 1 << 16
#: Header of a vector table: n, x[1], cells per unit, number of cells, x[n-1].
_VT_HEADER = 5


def _vector_grid(x, n_cells):
    """Start pieces of a grid of ``n_cells`` over ``[x[1], x[n-1]]``, or None when some cell
    (widened by a quarter cell below and above, far more than rounding moves ``u``) holds more
    than two knots."""
    n = x.size
    span = x[n - 1] - x[1]
    per_unit = n_cells / span
    cell = np.arange(n_cells, dtype=np.float64)
    start = np.clip(np.searchsorted(x, x[1] + (cell - 0.25) / per_unit, side="right") - 1, 1, n - 2)
    top = np.clip(np.searchsorted(x, x[1] + (cell + 1.25) / per_unit, side="right") - 1, 1, n - 2)
    if (top - start).max() > 2:
        return None
    return per_unit, start


def vector_table(x, y, b, c, d):
    """A piecewise cubic laid out for loops that the compiler vectorises (no data-dependent branch).

    Like :func:`curve_table`, but with a lookup grid fine enough that a grid cell spans at most
    two knots: :func:`vector_table_eval` finds the piece with one grid read and two comparisons,
    the same piece as :func:`fmm_locate` for every ``u`` (NaN included), so the values are the
    same bits as :func:`table_eval_both`'s. The grid is the coarsest power-of-two one that does it.

    Layout: ``[n, x[1], cells_per_unit, n_cells, x[n-1]]``, the ``n`` knots and two ``+inf``,
    ``y, b, c, d`` interleaved per piece (``4 n`` values), then each cell's start piece.

    Parameters
    ----------
    x, y, b, c, d : ndarray, shape (n,)
        Knots (strictly increasing, ``n >= 2``), values and coefficients (as :meth:`Curve.packed`).

    Returns
    -------
    ndarray of float64 (read-only), or None
        None when the grid would need more than :data:`VECTOR_TABLE_MAX_CELLS` cells.
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.size
    coef = np.stack([np.asarray(a, dtype=np.float64) for a in (y, b, c, d)], axis=1).ravel()
    if n <= 2:
        # fmm_locate: piece 0 left of x[1], else piece n - 1 = 1 (the comparisons give it)
        n_cells, per_unit, start = 1, 0.0, np.zeros(1)
    else:
        grid = None
        n_cells = 1
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            while grid is None and n_cells < VECTOR_TABLE_MAX_CELLS:
                n_cells *= 2
                if np.isfinite(n_cells / (x[n - 1] - x[1])):
                    grid = _vector_grid(x, n_cells)
        if grid is None:
            return None
        per_unit, start = grid
    head = np.array([n, x[min(1, n - 1)], per_unit, n_cells, x[n - 1]], dtype=np.float64)
    pad = np.full(2, np.inf)
    return _readonly(np.concatenate((head, x, pad, coef, np.asarray(start, dtype=np.float64))))


@numba.njit(cache=True, inline="always", error_model="numpy")
def vector_table_eval(vt, u):
    """Value and first derivative at ``u`` of a :func:`vector_table` (branch-free, no hint).

    Parameters
    ----------
    vt : ndarray
        A :func:`vector_table`.
    u : float
        Evaluation point.

    Returns
    -------
    value, derivative : float
        The same bits as :func:`table_eval_both` on the same curve.
    """
    n = int(vt[0])
    k0 = _VT_HEADER
    cell = (u - vt[1]) * vt[2]
    cell = cell if cell > 0.0 else 0.0  # also NaN: the end tests below decide then
    top = vt[3] - 1.0
    cell = cell if cell < top else top
    i = int(vt[k0 + 5 * n + 2 + int(cell)])
    i += np.int64(u >= vt[k0 + i + 1]) + np.int64(u >= vt[k0 + i + 2])
    i = 0 if u < vt[1] else i
    i = i if u < vt[4] else n - 1  # at/after the last knot, or NaN (as fmm_locate)
    t = u - vt[k0 + i]
    q = k0 + n + 2 + 4 * i
    yi = vt[q]
    bi = vt[q + 1]
    ci = vt[q + 2]
    di = vt[q + 3]
    return yi + t * (bi + t * (ci + t * di)), bi + t * (2.0 * ci + 3.0 * t * di)


def _readonly(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class Curve:
    """A cubic spline through a point list, with CEINMS' (FMM) end conditions.

    Parameters
    ----------
    x : array_like, shape (n,)
        Strictly increasing abscissae, ``n >= 2``, finite.
    y : array_like, shape (n,)
        Ordinates, finite.
    name : str, optional
        Used in error messages and ``repr``.

    Attributes
    ----------
    x, y, b, c, d : ndarray of float64, shape (n,)
        Knots, values and spline coefficients (read-only), for compiled kernels.
    name : str

    Raises
    ------
    ValueError
        When the lists differ in length, have fewer than two points, contain non-finite values
        or ``x`` is not strictly increasing (the message names the curve and the offending index).
    """

    __slots__ = ("x", "y", "b", "c", "d", "name", "kind", "_table", "_vector_table")

    def __init__(self, x, y, name: str = ""):
        label = f"curve '{name}'" if name else "curve"
        xa = np.asarray(x, dtype=np.float64).ravel()
        ya = np.asarray(y, dtype=np.float64).ravel()
        if xa.size != ya.size:
            raise ValueError(f"{label}: {xa.size} x points but {ya.size} y points; give one y per x")
        if xa.size < 2:
            raise ValueError(f"{label}: needs at least 2 points, got {xa.size}")
        for arr, axis in ((xa, "x"), (ya, "y")):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{label}: {axis}[{bad[0]}] = {arr[bad[0]]} is not finite")
        steps = np.diff(xa)
        bad = np.flatnonzero(steps <= 0.0)
        if bad.size:
            k = bad[0]
            raise ValueError(
                f"{label}: x must be strictly increasing, but x[{k}] = {xa[k]!r} and "
                f"x[{k + 1}] = {xa[k + 1]!r}"
            )
        b, c, d = fmm_coefficients(xa, ya)
        self.x = _readonly(xa)
        self.y = _readonly(ya)
        self.b = _readonly(b)
        self.c = _readonly(c)
        self.d = _readonly(d)
        self.name = str(name)
        self.kind = "fmm"

    @classmethod
    def from_hermite(cls, x, y, slope_right, slope_left=None, name: str = "") -> "Curve":
        """Piecewise cubic Hermite curve through values and slopes (linear beyond both ends).

        Parameters
        ----------
        x : array_like, shape (n,)
            Strictly increasing knots, ``n >= 2``.
        y : array_like, shape (n,)
            Values at the knots.
        slope_right : array_like, shape (n,)
            Derivative at each knot as seen from the right (used by the piece that starts there
            and, at the last knot, by the linear extension beyond it).
        slope_left : array_like, shape (n,), optional
            Derivative at each knot from the left (used by the piece that ends there and, at the
            first knot, by the linear extension before it). Defaults to ``slope_right``; give
            both at a kink of the curve.
        name : str, optional
            Curve name for messages.

        Returns
        -------
        Curve
            ``kind == "hermite"``. Its arrays follow the storage of :func:`fmm_coefficients`,
            so the compiled evaluators and kernels use it unchanged. An extra knot is put far
            to the left of ``x[0]`` so that the first piece is the linear extension.

        Raises
        ------
        ValueError
            On inconsistent lengths, fewer than two knots, non-finite values or knots that do
            not increase.
        """
        label = f"curve '{name}'" if name else "curve"
        xa = np.asarray(x, dtype=np.float64).ravel()
        ya = np.asarray(y, dtype=np.float64).ravel()
        mr = np.asarray(slope_right, dtype=np.float64).ravel()
        ml = mr if slope_left is None else np.asarray(slope_left, dtype=np.float64).ravel()
        n = xa.size
        if not (ya.size == mr.size == ml.size == n):
            raise ValueError(f"{label}: x, y and slopes must have the same length")
        if n < 2:
            raise ValueError(f"{label}: needs at least 2 knots, got {n}")
        for arr, axis in ((xa, "x"), (ya, "y"), (mr, "slope"), (ml, "slope")):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise ValueError(f"{label}: {axis}[{bad[0]}] = {arr[bad[0]]} is not finite")
        if np.any(np.diff(xa) <= 0.0):
            k = int(np.flatnonzero(np.diff(xa) <= 0.0)[0])
            raise ValueError(f"{label}: x must be strictly increasing, but x[{k}] = {xa[k]!r} and "
                             f"x[{k + 1}] = {xa[k + 1]!r}")
        h = np.diff(xa)
        dy = np.diff(ya) / h
        m0, m1 = mr[:-1], ml[1:]
        span = 1e3 * (xa[-1] - xa[0]) + 1.0
        # knots: one far left (linear piece), the given ones; the last index continues linearly.
        xk = np.concatenate(([xa[0] - span], xa))
        yk = np.concatenate(([ya[0] - span * ml[0]], ya))
        bk = np.concatenate(([ml[0]], m0, [mr[-1]]))
        ck = np.concatenate(([0.0], (3.0 * dy - 2.0 * m0 - m1) / h, [0.0]))
        dk = np.concatenate(([0.0], (m0 + m1 - 2.0 * dy) / (h * h), [0.0]))
        self = object.__new__(cls)
        self.x = _readonly(xk)
        self.y = _readonly(yk)
        self.b = _readonly(bk)
        self.c = _readonly(ck)
        self.d = _readonly(dk)
        self.name = str(name)
        self.kind = "hermite"
        return self

    @classmethod
    def from_function(cls, f, df, breaks, step: float, name: str = "") -> "Curve":
        """Hermite table of a piecewise-smooth function, with a knot at every break point.

        Parameters
        ----------
        f, df : sequence of callables, one per segment
            Value and derivative of the function on each segment ``[breaks[k], breaks[k+1]]``
            (vectorised over numpy arrays). Each segment's own formulas give the slopes at its
            ends, so kinks at the break points are represented exactly.
        breaks : array_like, shape (n_segments + 1,)
            Increasing break points; the table covers ``[breaks[0], breaks[-1]]`` and continues
            linearly beyond.
        step : float or sequence of float
            Largest knot spacing inside a segment (one value, or one per segment; a linear
            segment needs no knot inside).
        name : str, optional

        Returns
        -------
        Curve
        """
        breaks = np.asarray(breaks, dtype=np.float64)
        if len(f) != breaks.size - 1 or len(df) != breaks.size - 1:
            raise ValueError(f"curve '{name}': need one (f, df) per segment between the breaks")
        steps = np.broadcast_to(np.asarray(step, dtype=np.float64), (breaks.size - 1,))
        xs, ys, right, left = [], [], [], []
        for k in range(breaks.size - 1):
            a, b = breaks[k], breaks[k + 1]
            n_int = max(1, int(math.ceil((b - a) / steps[k] - 1e-9)))
            knots = np.linspace(a, b, n_int + 1)
            val = np.asarray(f[k](knots), dtype=np.float64)
            der = np.asarray(df[k](knots), dtype=np.float64)
            if k == 0:
                xs.append(knots)
                ys.append(val)
                right.append(der.copy())
                left.append(der.copy())
            else:
                # the shared break point: value from this segment (continuous curves), slope from
                # the right here and from the left (previous segment) already stored.
                right[-1][-1] = der[0]
                xs.append(knots[1:])
                ys.append(val[1:])
                right.append(der[1:].copy())
                left.append(der[1:].copy())
        return cls.from_hermite(np.concatenate(xs), np.concatenate(ys), np.concatenate(right),
                                np.concatenate(left), name=name)

    @classmethod
    def from_points(cls, x, y, name: str = "") -> "Curve":
        """Build a curve from point lists (same as the constructor).

        Parameters
        ----------
        x, y : array_like, shape (n,)
            Point lists (``x`` strictly increasing).
        name : str, optional
            Curve name for messages.

        Returns
        -------
        Curve
        """
        return cls(x, y, name=name)

    def _pieces(self, u):
        u = np.asarray(u, dtype=np.float64)
        # side='right' puts a knot value in the piece that starts there, as seval does.
        i = np.clip(np.searchsorted(self.x, u, side="right") - 1, 0, self.x.size - 1)
        return u, i, u - self.x[i]

    def __call__(self, u):
        """Evaluate the spline (vectorised).

        Parameters
        ----------
        u : array_like
            Evaluation points; outside the knots the end pieces are extended.

        Returns
        -------
        ndarray or float
            Same shape as ``u``.
        """
        u, i, t = self._pieces(u)
        out = self.y[i] + t * (self.b[i] + t * (self.c[i] + t * self.d[i]))
        return out if out.ndim else float(out)

    def derivative(self, u):
        """First derivative of the spline (vectorised).

        Parameters
        ----------
        u : array_like
            Evaluation points.

        Returns
        -------
        ndarray or float
            Same shape as ``u``.
        """
        u, i, t = self._pieces(u)
        out = self.b[i] + t * (2.0 * self.c[i] + 3.0 * t * self.d[i])
        return out if out.ndim else float(out)

    def packed(self):
        """The arrays ``(x, y, b, c, d)`` for the compiled evaluators."""
        return (self.x, self.y, self.b, self.c, self.d)

    @property
    def table(self):
        """The :func:`curve_table` of this curve (built once, on first use)."""
        try:
            return self._table
        except AttributeError:
            self._table = curve_table(self.x, self.y, self.b, self.c, self.d)
            return self._table

    @property
    def vector_table(self):
        """The :func:`vector_table` of this curve, or None (built once, on first use)."""
        try:
            return self._vector_table
        except AttributeError:
            self._vector_table = vector_table(self.x, self.y, self.b, self.c, self.d)
            return self._vector_table

    def scaled(self, y_factor: float, name: str | None = None) -> "Curve":
        """A copy with the ordinates multiplied by ``y_factor`` (the spline scales linearly)."""
        if self.kind == "fmm":
            return Curve(self.x, self.y * float(y_factor), name=self.name if name is None else name)
        out = object.__new__(Curve)
        out.x = self.x
        for attr in ("y", "b", "c", "d"):
            setattr(out, attr, _readonly(getattr(self, attr) * float(y_factor)))
        out.name = self.name if name is None else name
        out.kind = self.kind
        return out

    def __len__(self) -> int:
        return int(self.x.size)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Curve):
            return NotImplemented
        same = np.array_equal(self.x, other.x) and np.array_equal(self.y, other.y)
        if self.kind == "fmm" and other.kind == "fmm":
            return same
        return same and all(np.array_equal(getattr(self, a), getattr(other, a)) for a in "bcd")

    __hash__ = None

    def __repr__(self) -> str:
        first = self.x[0] if self.kind == "fmm" else self.x[1]
        kind = "" if self.kind == "fmm" else f", kind={self.kind!r}"
        return (
            f"Curve(name={self.name!r}, n={self.x.size}, "
            f"x=[{first:g} … {self.x[-1]:g}]{kind})"
        )


# CEINMS' default curves (the point lists of its public subject files, e.g. the mtuDefault block).
_CEINMS_DEFAULT_POINTS = {
    "active_force_length": (
        [-5, 0, 0.401, 0.402, 0.4035, 0.52725, 0.62875, 0.71875, 0.86125, 1.045, 1.2175,
         1.43875, 1.61875, 1.62, 1.621, 2.2, 5],
        [0, 0, 0, 0, 0, 0.226667, 0.636667, 0.856667, 0.95, 0.993333, 0.77, 0.246667, 0, 0, 0,
         0, 0],
    ),
    "passive_force_length": (
        [-5, 0.998, 0.999, 1, 1.1, 1.2, 1.3, 1.4, 1.5, 1.6, 1.601, 1.602, 5],
        [0, 0, 0, 0, 0.035, 0.12, 0.26, 0.55, 1.17, 2, 2, 2, 2],
    ),
    "force_velocity": (
        [-10, -1, -0.6, -0.3, -0.1, 0, 0.1, 0.3, 0.6, 0.8, 10],
        [0, 0, 0.08, 0.2, 0.55, 1, 1.4, 1.6, 1.7, 1.75, 1.75],
    ),
    "tendon_force_strain": (
        [-10, -0.002, -0.001, 0, 0.00131, 0.00281, 0.00431, 0.00581, 0.00731, 0.00881, 0.0103,
         0.0118, 0.0123, 9.2, 9.201, 9.202, 20],
        [0, 0, 0, 0, 0.0108, 0.0257, 0.0435, 0.0652, 0.0915, 0.123, 0.161, 0.208, 0.227, 345,
         345, 345, 345],
    ),
}


@dataclass(frozen=True)
class CurveSet:
    """The four normalised curves of a Hill-type MTU.

    Attributes
    ----------
    active_force_length : Curve
        Active force (× max isometric force) against fibre length / activation-dependent optimal
        fibre length.
    passive_force_length : Curve
        Passive force against fibre length / optimal fibre length.
    force_velocity : Curve
        Force multiplier against normalised fibre velocity (positive = lengthening, in [-1, 1]).
    tendon_force_strain : Curve
        Tendon force (× max isometric force) against tendon strain (l_t - l_ts) / l_ts.
    name : str
        Label of the set (e.g. ``"ceinms-default"``).
    """

    active_force_length: Curve
    passive_force_length: Curve
    force_velocity: Curve
    tendon_force_strain: Curve
    name: str = "custom"

    def __post_init__(self):
        for key in CURVE_NAMES:
            if not isinstance(getattr(self, key), Curve):
                raise ValueError(f"CurveSet '{self.name}': {key} must be a Curve, got "
                                 f"{type(getattr(self, key)).__name__}")

    @classmethod
    def ceinms_default(cls) -> "CurveSet":
        """CEINMS' default curves (FMM splines through its published point lists).

        Returns
        -------
        CurveSet
        """
        curves = {k: Curve(x, y, name=k) for k, (x, y) in _CEINMS_DEFAULT_POINTS.items()}
        return cls(**curves, name="ceinms-default")

    @classmethod
    def named(cls, name: str, **params) -> "CurveSet":
        """A curve set by name, as ``<curveSet>`` in the model XML selects it.

        Parameters
        ----------
        name : {"ceinms", "deGrooteFregly2016", "thelen2003"}
            CEINMS' default point lists, or one of the analytic sets of OpenSim's muscle models
            (:class:`DeGrooteFregly2016Curves`, :class:`Thelen2003Curves`).
        **params : float
            Parameters of an analytic set (see :data:`CURVE_SET_PARAMETERS`; OpenSim property
            names); missing ones take OpenSim 4.6's class defaults.

        Returns
        -------
        CurveSet
            Named ``name``. Analytic sets are cached per parameter values.

        Raises
        ------
        ValueError
            For an unknown name (with the closest valid one) or parameter, or a value out of range.
        """
        return _named_curve_set(name, **params)

    def with_overrides(self, name: str | None = None, **curves) -> "CurveSet":
        """A copy with some curves replaced.

        Parameters
        ----------
        name : str, optional
            Name of the new set (default: this name + ``"+overrides"`` when anything changes).
        **curves : Curve or (x, y) pair
            Keyword per curve to replace, among :data:`CURVE_NAMES`.

        Returns
        -------
        CurveSet

        Raises
        ------
        ValueError
            For an unknown curve name or invalid points.
        """
        new = {}
        for key, value in curves.items():
            if key not in CURVE_NAMES:
                raise ValueError(f"unknown curve '{key}'; expected one of {', '.join(CURVE_NAMES)}")
            if not isinstance(value, Curve):
                try:
                    xs, ys = value
                except (TypeError, ValueError):
                    raise ValueError(f"curve '{key}': give a Curve or an (x, y) pair") from None
                value = Curve(xs, ys, name=key)
            new[key] = value
        if name is None:
            name = self.name + ("+overrides" if new else "")
        return replace(self, name=name, **new)

    def packed(self):
        """Arrays for compiled kernels.

        Returns
        -------
        tuple of 4 tuples
            ``(x, y, b, c, d)`` for each curve in :data:`CURVE_NAMES` order.
        """
        return tuple(getattr(self, key).packed() for key in CURVE_NAMES)

    def tables(self):
        """One :func:`curve_table` per curve, in :data:`CURVE_NAMES` order (for the MTU kernels)."""
        return tuple(getattr(self, key).table for key in CURVE_NAMES)

    def vector_tables(self):
        """One :func:`vector_table` per curve in :data:`CURVE_NAMES` order, or None when a curve
        has none (the kernels then use the scalar path for the whole set)."""
        out = tuple(getattr(self, key).vector_table for key in CURVE_NAMES)
        return None if any(t is None for t in out) else out

    def items(self):
        """``(name, Curve)`` pairs in :data:`CURVE_NAMES` order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self) if f.name in CURVE_NAMES]


# ----------------------------------------------------------------------------------------------
# Analytic curve sets of OpenSim's muscle models
# ----------------------------------------------------------------------------------------------
class _AnalyticCurves:
    """Base of the analytic curve sets: exact values/derivatives and their Hermite tables.

    Subclasses define ``NAME``, ``DEFAULTS`` (parameter name -> default), ``_segments(curve)``
    returning ``(f_list, df_list, breaks, step)`` for each curve in :data:`CURVE_NAMES` and
    ``_check()`` for the parameter ranges.
    """

    NAME = ""
    DEFAULTS: dict = {}
    #: nmsctl's own parameters of every analytic set (not OpenSim properties):
    #: ``forceVelocityScale`` kappa in [0, 1] makes the force-velocity curve 1 + kappa (fv - 1)
    #: (the calibration setups' ``<forceVelocityScale>``; 1 is the published curve, bit for bit)
    COMMON = {"forceVelocityScale": 1.0}

    def __init__(self, **params):
        known = {**self.DEFAULTS, **self.COMMON}
        unknown = sorted(set(params) - set(known))
        if unknown:
            raise ValueError(f"curve set '{self.NAME}': unknown parameter(s) {', '.join(unknown)}; "
                             f"expected {', '.join(known)}")
        self.params = {k: float(params.get(k, v)) for k, v in known.items()}
        for k, v in self.params.items():
            if not math.isfinite(v):
                raise ValueError(f"curve set '{self.NAME}': {k} = {v!r} must be finite")
        if not 0.0 <= self.params["forceVelocityScale"] <= 1.0:
            raise ValueError(f"curve set '{self.NAME}': forceVelocityScale = {self.params['forceVelocityScale']:g} "
                             "must be in [0, 1]")
        self._check()

    def _scaled_segments(self, curve: str):
        """``_segments`` with the force-velocity curve's deviation from 1 scaled by kappa (the
        published formulas unchanged at kappa = 1)."""
        f, df, breaks, step = self._segments(curve)
        kappa = self.params["forceVelocityScale"]
        if curve != "force_velocity" or kappa == 1.0:
            return f, df, breaks, step
        f = [(lambda u, g=g: kappa * g(u) + (1.0 - kappa)) for g in f]
        df = [(lambda u, g=g: kappa * g(u)) for g in df]
        return f, df, breaks, step

    def _check(self):  # pragma: no cover - overridden
        pass

    def _segments(self, curve: str):  # pragma: no cover - overridden
        raise NotImplementedError

    def _piece(self, curve: str, u):
        f, df, breaks, _ = self._scaled_segments(curve)
        u = np.asarray(u, dtype=np.float64)
        k = np.clip(np.searchsorted(breaks, u, side="right") - 1, 0, len(f) - 1)
        return f, df, breaks, k, u

    def value(self, curve: str, u):
        """Exact value of ``curve`` (one of :data:`CURVE_NAMES`) at ``u`` (vectorised).

        Inside the tabulated range this is the published formula; outside it the curve is
        continued linearly, exactly as the table used by the kernels.
        """
        return self._eval(curve, u, 0)

    def derivative(self, curve: str, u):
        """Exact first derivative of ``curve`` at ``u`` (vectorised; right derivative at kinks)."""
        return self._eval(curve, u, 1)

    def _eval(self, curve, u, order):
        f, df, breaks, k, u = self._piece(curve, u)
        out = np.empty(u.shape)
        lo, hi = breaks[0], breaks[-1]
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for s in range(len(f)):
                m = (k == s) & (u >= lo) & (u <= hi)
                if np.any(m):
                    out[m] = (f[s] if order == 0 else df[s])(u[m])
            left, right = u < lo, u > hi
            if np.any(left):
                out[left] = (f[0](lo) + df[0](lo) * (u[left] - lo)) if order == 0 else df[0](lo)
            if np.any(right):
                out[right] = (f[-1](hi) + df[-1](hi) * (u[right] - hi)) if order == 0 else df[-1](hi)
        return out if out.ndim else float(out)

    def curve(self, curve: str) -> Curve:
        """The Hermite table of ``curve`` used by the compiled kernels."""
        f, df, breaks, step = self._scaled_segments(curve)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            return Curve.from_function(f, df, breaks, step, name=curve)

    def curve_set(self) -> "CurveSet":
        """All four tables as a :class:`CurveSet` named after the set."""
        return CurveSet(**{k: self.curve(k) for k in CURVE_NAMES}, name=self.NAME)


# De Groote et al. (2016), Table/Eq. of the active force-length curve: b1, b2, b3, b4 of the
# three Gaussian-like terms, and the force-velocity constants d2, d3 (d1, d4 follow from
# f(0) = 1 and f(-1) = 0, which reproduces OpenSim's values to the last digit).
_DGF_B = ((0.8150671134243542, 1.055033428970575, 0.162384573599574, 0.063303448465465),
          (0.433004984392647, 0.716775413397760, -0.029947116970696, 0.200356847296188),
          (0.1, 1.0, 0.5 * math.sqrt(0.5), 0.0))
_DGF_D2, _DGF_D3 = -8.149, -0.374
_DGF_D1 = 1.0 / (math.asinh(_DGF_D3) - math.asinh(_DGF_D3 - _DGF_D2))
_DGF_D4 = 1.0 - _DGF_D1 * math.asinh(_DGF_D3)
# Tendon curve f = c1 exp(kT (lT~ - c2)) - c3; passive curve exponent kPE.
_DGF_C1, _DGF_C2, _DGF_C3 = 0.2, 1.0, 0.2
_DGF_KPE = 4.0
_DGF_MIN_NORM_FIBRE_LENGTH = 0.2


class DeGrooteFregly2016Curves(_AnalyticCurves):
    """The DeGroote–Fregly 2016 curves, parametrised as in OpenSim 4.6.

    Parameters (keyword, OpenSim property names)
    ---------------------------------------------
    active_force_width_scale : float, default 1
        Widens the active force–length curve about 1: ``fa(l) = g(1 + (l - 1) / w)`` with ``g``
        the sum of the three published Gaussian-like terms ``b1 exp(-(l - b2)^2 / (2 (b3 + b4 l)^2))``.
    passive_fiber_strain_at_one_norm_force : float, default 0.6
        ``e0`` of the passive curve ``fp(l) = (exp(kPE (l - 1) / e0) - o) / (exp(kPE) - o)``,
        ``kPE = 4``, with the offset ``o = exp(kPE (0.2 - 1) / e0)`` that makes ``fp(0.2) = 0``
        (OpenSim's minimum normalised fibre length).
    tendon_strain_at_one_norm_force : float, default 0.049
        ``e0T`` of the tendon curve ``ft(eps) = c1 exp(kT (1 + eps - c2)) - c3`` with
        ``c1 = 0.2, c2 = 1, c3 = 0.2`` and ``kT = ln((1 + c3) / c1) / (1 + e0T - c2)``, so that
        ``ft(e0T) = 1`` (35-ish for the default, the published value).

    Force–velocity: ``fv(v) = d1 asinh(d2 v + d3) + d4`` with the published ``d2 = -8.149``,
    ``d3 = -0.374`` and ``d1, d4`` fixed by ``fv(-1) = 0, fv(0) = 1`` (v in max contraction
    velocities, positive lengthening). Note the tendon curve is negative (compressive) below
    slack, as in OpenSim.
    """

    NAME = "deGrooteFregly2016"
    DEFAULTS = {
        "active_force_width_scale": 1.0,
        "passive_fiber_strain_at_one_norm_force": 0.6,
        "tendon_strain_at_one_norm_force": 0.049,
    }

    def _check(self):
        p = self.params
        if not p["active_force_width_scale"] >= 1.0:
            raise ValueError(f"curve set '{self.NAME}': active_force_width_scale = "
                             f"{p['active_force_width_scale']:g} must be >= 1")
        for k in ("passive_fiber_strain_at_one_norm_force", "tendon_strain_at_one_norm_force"):
            if not 0.0 < p[k] < 1.0:
                raise ValueError(f"curve set '{self.NAME}': {k} = {p[k]:g} must be in (0, 1)")

    @property
    def tendon_stiffness_exponent(self) -> float:
        """``kT`` of the tendon curve."""
        return math.log((1.0 + _DGF_C3) / _DGF_C1) / (1.0 + self.params["tendon_strain_at_one_norm_force"] - _DGF_C2)

    def _segments(self, curve):
        p = self.params
        if curve == "active_force_length":
            w = p["active_force_width_scale"]

            def fa(l):
                s = 1.0 + (l - 1.0) / w
                return sum(b1 * np.exp(-0.5 * (s - b2) ** 2 / (b3 + b4 * s) ** 2) for b1, b2, b3, b4 in _DGF_B)

            def dfa(l):
                s = 1.0 + (l - 1.0) / w
                total = 0.0
                for b1, b2, b3, b4 in _DGF_B:
                    den = b3 + b4 * s
                    g = b1 * np.exp(-0.5 * (s - b2) ** 2 / den ** 2)
                    # d/ds of -0.5 (s-b2)^2 / den^2 = -(s-b2)/den^2 + b4 (s-b2)^2 / den^3
                    total = total + g * (-(s - b2) / den ** 2 + b4 * (s - b2) ** 2 / den ** 3)
                return np.nan_to_num(total / w)

            return [fa], [dfa], np.array([0.0, 1.0 + 1.5 * w]), 0.0025
        if curve == "passive_force_length":
            e0 = p["passive_fiber_strain_at_one_norm_force"]
            off = math.exp(_DGF_KPE * (_DGF_MIN_NORM_FIBRE_LENGTH - 1.0) / e0)
            den = math.exp(_DGF_KPE) - off
            top = 1.0 + e0 * math.log(50.0 * den + off) / _DGF_KPE  # where fp reaches 50
            return ([lambda l: (np.exp(_DGF_KPE * (l - 1.0) / e0) - off) / den],
                    [lambda l: (_DGF_KPE / e0) * np.exp(_DGF_KPE * (l - 1.0) / e0) / den],
                    np.array([0.0, max(top, 2.0)]), 0.0025 * e0 / 0.6)
        if curve == "force_velocity":
            return ([lambda v: _DGF_D1 * np.arcsinh(_DGF_D2 * v + _DGF_D3) + _DGF_D4],
                    [lambda v: _DGF_D1 * _DGF_D2 / np.sqrt((_DGF_D2 * v + _DGF_D3) ** 2 + 1.0)],
                    np.array([-1.25, 1.25]), 0.002)
        if curve == "tendon_force_strain":
            kt = self.tendon_stiffness_exponent
            top = _DGF_C2 - 1.0 + math.log((50.0 + _DGF_C3) / _DGF_C1) / kt  # where ft reaches 50
            bottom = _DGF_C2 - 1.0 + math.log(1e-6 / _DGF_C1) / kt  # within 1e-6 of -c3
            return ([lambda e: _DGF_C1 * np.exp(kt * (1.0 + e - _DGF_C2)) - _DGF_C3],
                    [lambda e: _DGF_C1 * kt * np.exp(kt * (1.0 + e - _DGF_C2))],
                    np.array([bottom, top]), 0.008 / kt)
        raise KeyError(curve)


class Thelen2003Curves(_AnalyticCurves):
    """The Thelen 2003 curves, parametrised as OpenSim's ``Thelen2003Muscle``.

    Parameters (keyword, OpenSim property names)
    ---------------------------------------------
    KshapeActive : float, default 0.45
        ``gamma`` of the Gaussian active force–length curve ``fa(l) = exp(-(l - 1)^2 / gamma)``.
    KshapePassive, FmaxMuscleStrain : float, defaults 5 and 0.6
        ``kPE`` and ``e0M`` of the passive curve ``fp(l) = (exp(kPE (l - 1) / e0M) - 1) / (exp(kPE) - 1)``
        for ``l > 1`` and zero below (OpenSim 4.6 keeps the exponential beyond ``1 + e0M``; the
        table continues linearly only where ``fp`` exceeds 1000).
    FmaxTendonStrain : float, default 0.04
        ``e0T`` of the tendon curve: zero for strain ``<= 0``, exponential toe
        ``Ftoe (exp(ktoe eps / etoe) - 1) / (exp(ktoe) - 1)`` up to ``etoe``, linear above, with
        the published ``ktoe = 3, Ftoe = 0.33``; ``etoe`` and the linear stiffness ``klin`` follow
        from ``ft(e0T) = 1`` and a continuous slope at ``etoe`` (``etoe = 0.609 e0T``,
        ``klin = 1.712 / e0T`` as in the paper).
    Af, Flen : float, defaults 0.25 and 1.4
        Force–velocity shape: shortening ``fv = (1 + v) / (1 - v / Af)``, lengthening
        ``fv = (Flen - 1 + k Flen v) / (Flen - 1 + k v)`` with ``k = 2 + 2 / Af`` (Thelen 2003,
        Eq. 6 solved for the force, v in max contraction velocities, positive lengthening).
    fv_linear_extrap_threshold : float, default 0.95
        Above ``fv = threshold * Flen`` the lengthening branch is continued linearly (as
        OpenSim does when it inverts the curve).

    The activation scaling of the maximum velocity in Thelen's paper (``0.25 + 0.75 a``) is not
    applied (nmsctl's maximum contraction velocity is a per-MTU constant).
    """

    NAME = "thelen2003"
    DEFAULTS = {
        "FmaxTendonStrain": 0.04,
        "FmaxMuscleStrain": 0.6,
        "KshapeActive": 0.45,
        "KshapePassive": 5.0,
        "Af": 0.25,
        "Flen": 1.4,
        "fv_linear_extrap_threshold": 0.95,
    }
    #: published toe-region constants
    KTOE = 3.0
    FTOE = 0.33

    def _check(self):
        p = self.params
        for k in ("FmaxTendonStrain", "FmaxMuscleStrain", "KshapeActive", "KshapePassive", "Af"):
            if not p[k] > 0.0:
                raise ValueError(f"curve set '{self.NAME}': {k} = {p[k]:g} must be > 0")
        if not p["Flen"] > 1.0:
            raise ValueError(f"curve set '{self.NAME}': Flen = {p['Flen']:g} must be > 1")
        if not 1.0 / p["Flen"] < p["fv_linear_extrap_threshold"] < 1.0:
            raise ValueError(f"curve set '{self.NAME}': fv_linear_extrap_threshold = "
                             f"{p['fv_linear_extrap_threshold']:g} must be in (1/Flen, 1)")

    @property
    def toe(self):
        """``(etoe, klin)`` of the tendon curve."""
        e0 = self.params["FmaxTendonStrain"]
        ek = math.exp(self.KTOE)
        # slope continuity at etoe: FTOE ktoe ek / ((ek - 1) etoe) = klin, and FTOE + klin (e0 - etoe) = 1
        s = self.FTOE * self.KTOE * ek / (ek - 1.0)
        etoe = s * e0 / (1.0 - self.FTOE + s)
        return etoe, (1.0 - self.FTOE) / (e0 - etoe)

    def _segments(self, curve):
        p = self.params
        zero = lambda u: np.zeros_like(np.asarray(u, dtype=np.float64))  # noqa: E731
        if curve == "active_force_length":
            g = p["KshapeActive"]
            return ([lambda l: np.exp(-(l - 1.0) ** 2 / g)],
                    [lambda l: -2.0 * (l - 1.0) / g * np.exp(-(l - 1.0) ** 2 / g)],
                    np.array([1.0 - 6.0 * math.sqrt(g), 1.0 + 6.0 * math.sqrt(g)]),
                    0.01 * math.sqrt(g))
        if curve == "passive_force_length":
            kpe, e0 = p["KshapePassive"], p["FmaxMuscleStrain"]
            den = math.expm1(kpe)
            top = 1.0 + e0 * math.log1p(1e3 * den) / kpe  # where fp reaches 1000
            return ([zero, lambda l: np.expm1(kpe * (l - 1.0) / e0) / den],
                    [zero, lambda l: kpe / e0 * np.exp(kpe * (l - 1.0) / e0) / den],
                    np.array([0.0, 1.0, max(top, 2.5)]), [1.0, 0.02 * e0 / kpe])
        if curve == "tendon_force_strain":
            etoe, klin = self.toe
            ek = math.exp(self.KTOE)
            ftoe, ktoe = self.FTOE, self.KTOE
            return ([zero, lambda e: ftoe / (ek - 1.0) * np.expm1(ktoe * e / etoe),
                     lambda e: ftoe + klin * (e - etoe)],
                    [zero, lambda e: ftoe / (ek - 1.0) * ktoe / etoe * np.exp(ktoe * e / etoe),
                     lambda e: np.full_like(np.asarray(e, dtype=np.float64), klin)],
                    np.array([-etoe, 0.0, etoe, etoe + 10.0 * p["FmaxTendonStrain"]]),
                    [etoe, etoe / 200.0, 1.0])
        if curve == "force_velocity":
            af, flen, thr = p["Af"], p["Flen"], p["fv_linear_extrap_threshold"]
            k = 2.0 + 2.0 / af
            v_thr = (flen - 1.0) * (thr * flen - 1.0) / (k * flen * (1.0 - thr))
            fv_ecc = lambda v: (flen - 1.0 + k * flen * v) / (flen - 1.0 + k * v)  # noqa: E731
            dfv_ecc = lambda v: k * (flen - 1.0) ** 2 / (flen - 1.0 + k * v) ** 2  # noqa: E731
            f_thr, s_thr = float(fv_ecc(v_thr)), float(dfv_ecc(v_thr))
            segs_f = [lambda v: (1.0 + v) / (1.0 - v / af), fv_ecc]
            segs_df = [lambda v: (1.0 + 1.0 / af) / (1.0 - v / af) ** 2, dfv_ecc]
            breaks, steps = [-1.0, 0.0, v_thr], [0.002, 0.002]
            if v_thr < 1.25:
                segs_f.append(lambda v: f_thr + s_thr * (v - v_thr))
                segs_df.append(lambda v: np.full_like(np.asarray(v, dtype=np.float64), s_thr))
                breaks.append(1.25)
                steps.append(10.0)
            return segs_f, segs_df, np.array(breaks), steps
        raise KeyError(curve)


#: Curve sets selectable by name (``<curveSet>`` in the model XML).
CURVE_SETS = ("ceinms", "deGrooteFregly2016", "thelen2003")
#: Parameters of each curve set and their defaults (OpenSim 4.6 class defaults).
CURVE_SET_PARAMETERS = {
    "ceinms": {},
    "deGrooteFregly2016": {**DeGrooteFregly2016Curves.DEFAULTS, **_AnalyticCurves.COMMON},
    "thelen2003": {**Thelen2003Curves.DEFAULTS, **_AnalyticCurves.COMMON},
}
_ANALYTIC = {"deGrooteFregly2016": DeGrooteFregly2016Curves, "thelen2003": Thelen2003Curves}


def analytic_curves(name: str, **params) -> _AnalyticCurves:
    """The exact curves of an analytic set (``"deGrooteFregly2016"`` or ``"thelen2003"``).

    Parameters
    ----------
    name : str
        Curve set name.
    **params : float
        Curve parameters (see :data:`CURVE_SET_PARAMETERS`).

    Returns
    -------
    DeGrooteFregly2016Curves or Thelen2003Curves

    Raises
    ------
    ValueError
        For an unknown set or parameter, or a parameter out of range.
    """
    if name not in _ANALYTIC:
        raise ValueError(f"curve set '{name}' has no analytic form; expected one of {', '.join(_ANALYTIC)}")
    return _ANALYTIC[name](**params)


def _named_curve_set(name: str, **params) -> "CurveSet":
    if name == "ceinms":
        if params:
            raise ValueError(f"curve set 'ceinms' takes no parameters (got {', '.join(sorted(params))}); "
                             "give point lists with <curve> instead")
        return CurveSet.ceinms_default()
    if name not in CURVE_SETS:
        from difflib import get_close_matches

        close = get_close_matches(name, CURVE_SETS, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        raise ValueError(f"unknown curve set '{name}'{hint} (expected one of {', '.join(CURVE_SETS)})")
    return _cached_analytic_set(name, tuple(sorted((k, float(v)) for k, v in params.items())))


@functools.lru_cache(maxsize=32)
def _cached_analytic_set(name, items) -> "CurveSet":
    return analytic_curves(name, **dict(items)).curve_set()
