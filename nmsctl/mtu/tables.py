"""Flat lookup tables of piecewise-cubic curves for the compiled MTU kernels.

A curve (an FMM spline or a Hermite table, :class:`nmsctl.mtu.curves.Curve`) becomes one flat
float64 array per curve: :func:`curve_table` (knots, interleaved coefficients and, for long
tables, a uniform piece grid; read by :func:`table_locate` / :func:`table_eval_both` with a
remembered piece) and :func:`vector_table` (a grid at most two knots wide per cell, read
branch-free by :func:`vector_table_eval` in the vector kernels). Both return exactly the piece
that :func:`nmsctl.mtu.fmm.fmm_locate` finds, so every kernel gives the same bits.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["curve_table", "table_locate", "table_eval_both", "vector_table", "vector_table_eval"]


def _readonly(a):
    a = np.ascontiguousarray(a, dtype=np.float64)
    a.setflags(write=False)
    return a


#: Tables with more knots than this get a uniform piece grid; below it the remembered piece and a
#: binary search of a few steps are as fast.
GRID_MIN_KNOTS = 64
#: Header of a curve table: n, grid origin, grid cells per unit, number of grid cells.
_TABLE_HEADER = 4


#: at most this many runs of equally spaced knots make a table "piecewise uniform"
MAX_UNIFORM_RUNS = 8


def _uniform_runs(x):
    """Runs of equally spaced knots in ``x[1:n-1]`` as (first knot, 1/spacing, first piece), or
    None when there are more than :data:`MAX_UNIFORM_RUNS` of them or a 1/spacing overflows.
    """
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
    than two knots.
    """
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
