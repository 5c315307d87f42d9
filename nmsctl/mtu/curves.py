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
"""
from __future__ import annotations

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
    "CURVE_NAMES",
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

    __slots__ = ("x", "y", "b", "c", "d", "name")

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

    def scaled(self, y_factor: float, name: str | None = None) -> "Curve":
        """A copy with the ordinates multiplied by ``y_factor`` (the spline scales linearly)."""
        return Curve(self.x, self.y * float(y_factor), name=self.name if name is None else name)

    def __len__(self) -> int:
        return int(self.x.size)

    def __eq__(self, other) -> bool:
        if not isinstance(other, Curve):
            return NotImplemented
        return np.array_equal(self.x, other.x) and np.array_equal(self.y, other.y)

    __hash__ = None

    def __repr__(self) -> str:
        return (
            f"Curve(name={self.name!r}, n={self.x.size}, "
            f"x=[{self.x[0]:g} … {self.x[-1]:g}])"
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

    def items(self):
        """``(name, Curve)`` pairs in :data:`CURVE_NAMES` order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self) if f.name in CURVE_NAMES]
