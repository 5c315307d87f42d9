"""Forsythe–Malcolm–Moler (FMM) cubic splines: coefficients and compiled evaluators.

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
functions meant to be called from other compiled kernels with the arrays of
:meth:`nmsctl.mtu.curves.Curve.packed`.
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = ["fmm_coefficients", "fmm_eval", "fmm_eval_deriv", "fmm_eval_both", "fmm_locate", "fmm_eval_both_hint"]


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
