"""Normalised muscle–tendon curves: :class:`Curve`, :class:`CurveSet` and the curve sets by name.

A :class:`Curve` is a cubic spline through a point list with CEINMS' Forsythe–Malcolm–Moler end
conditions (:mod:`nmsctl.mtu.fmm`), or a cubic Hermite table of an exact function; a
:class:`CurveSet` holds the four curves of a Hill-type MTU. The compiled kernels read them as
flat lookup tables (:mod:`nmsctl.mtu.tables`).

Besides CEINMS' point-list curves, the analytic curve sets of two OpenSim muscle models
(:mod:`nmsctl.mtu.analytic`) are selectable by name (:meth:`CurveSet.named`, ``<curveSet>`` in the model XML):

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

import numpy as np

from nmsctl.curvesets import (
    CEINMS_DEFAULT_POINTS,
    CURVE_SET_PARAMETERS,
    CURVE_SETS,
    curve_set_problem,
)
from nmsctl.mtu.analytic import (
    DeGrooteFregly2016Curves,
    Thelen2003Curves,
    _AnalyticCurves,
    analytic_curves,
)
from nmsctl.mtu.fmm import fmm_coefficients
from nmsctl.mtu.tables import _readonly, curve_table, vector_table

__all__ = [
    "Curve",
    "CurveSet",
    "CURVE_NAMES",
    "CURVE_SETS",
    "CURVE_SET_PARAMETERS",
    "DeGrooteFregly2016Curves",
    "Thelen2003Curves",
    "analytic_curves",
    "analytic_curve_set",
]

#: Names of the four curves of a :class:`CurveSet`, in the order used by :meth:`CurveSet.packed`.
CURVE_NAMES = ("active_force_length", "passive_force_length", "force_velocity", "tendon_force_strain")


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
    def from_hermite(cls, x, y, slope_right, slope_left=None, name: str = "") -> Curve:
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
    def from_function(cls, f, df, breaks, step: float, name: str = "") -> Curve:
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
    def from_points(cls, x, y, name: str = "") -> Curve:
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

    def scaled(self, y_factor: float, name: str | None = None) -> Curve:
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
    def ceinms_default(cls) -> CurveSet:
        """CEINMS' default curves (FMM splines through its published point lists).

        Returns
        -------
        CurveSet
        """
        curves = {k: Curve(x, y, name=k) for k, (x, y) in CEINMS_DEFAULT_POINTS.items()}
        return cls(**curves, name="ceinms-default")

    @classmethod
    def named(cls, name: str, **params) -> CurveSet:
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

    def with_overrides(self, name: str | None = None, **curves) -> CurveSet:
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
        has none (the kernels then use the scalar path for the whole set).
        """
        out = tuple(getattr(self, key).vector_table for key in CURVE_NAMES)
        return None if any(t is None for t in out) else out

    def items(self):
        """``(name, Curve)`` pairs in :data:`CURVE_NAMES` order."""
        return [(f.name, getattr(self, f.name)) for f in fields(self) if f.name in CURVE_NAMES]





def _named_curve_set(name: str, **params) -> CurveSet:
    problem = curve_set_problem(name, params)
    if problem:
        raise ValueError(problem)
    if name == "ceinms":
        return CurveSet.ceinms_default()
    return _cached_analytic_set(name, tuple(sorted((k, float(v)) for k, v in params.items())))


@functools.lru_cache(maxsize=32)
def _cached_analytic_set(name, items) -> CurveSet:
    return analytic_curve_set(analytic_curves(name, **dict(items)))


def analytic_curve_set(curves: _AnalyticCurves) -> CurveSet:
    """The Hermite tables of an analytic curve set, as the :class:`CurveSet` the kernels use.

    Parameters
    ----------
    curves : DeGrooteFregly2016Curves or Thelen2003Curves
        The exact curves (:func:`analytic_curves`).

    Returns
    -------
    CurveSet
        Named after the set; each curve a :meth:`Curve.from_function` table of its segments.
    """
    tables = {}
    for key in CURVE_NAMES:
        f, df, breaks, step = curves.segments(key)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            tables[key] = Curve.from_function(f, df, breaks, step, name=key)
    return CurveSet(**tables, name=curves.NAME)
