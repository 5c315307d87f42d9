"""Analytic curve sets of two OpenSim muscle models, as exact formulas.

* ``deGrooteFregly2016``: De Groote, Kinney, Rao & Fregly (2016), Ann Biomed Eng 44:2922-2936
  (sum of three Gaussian-like active force–length terms, exponential passive and tendon curves,
  inverse-hyperbolic-sine force–velocity), with OpenSim 4.6's parametrisation (see
  :class:`DeGrooteFregly2016Curves`);
* ``thelen2003``: Thelen (2003), J Biomech Eng 125:70-77 (Gaussian active force–length,
  exponential passive curve, exponential toe + linear tendon, Hill-type hyperbolic
  force–velocity); see :class:`Thelen2003Curves`.

Each set gives its exact values and derivatives (:meth:`_AnalyticCurves.value`,
:meth:`_AnalyticCurves.derivative`) and the segments from which
:func:`nmsctl.mtu.curves.analytic_curve_set` builds the dense cubic Hermite tables the compiled
kernels evaluate (knots at every kink, accurate to ~1e-9 of the curves' scale; the tests check it).
To add a curve set: a subclass of :class:`_AnalyticCurves` here, listed in :data:`ANALYTIC_SETS`.
"""
from __future__ import annotations

import math

import numpy as np

from nmsctl.curvesets import CURVE_SET_COMMON, CURVE_SET_DEFAULTS, curve_set_problem

__all__ = ["ANALYTIC_SETS", "DeGrooteFregly2016Curves", "Thelen2003Curves", "analytic_curves"]


class _AnalyticCurves:
    """Base of the analytic curve sets: exact values/derivatives and their Hermite tables.

    Subclasses define ``NAME``, ``DEFAULTS`` (parameter name -> default), ``_segments(curve)``
    returning ``(f_list, df_list, breaks, step)`` for each curve in :data:`CURVE_NAMES` and
    the parameter ranges in :func:`nmsctl.curvesets.curve_parameter_problem`.
    """

    NAME = ""
    DEFAULTS: dict = {}
    #: nmsctl's own parameters of every analytic set (:data:`nmsctl.curvesets.CURVE_SET_COMMON`)
    COMMON = CURVE_SET_COMMON

    def __init__(self, **params):
        problem = curve_set_problem(self.NAME, params)
        if problem:
            raise ValueError(problem)
        self.params = {k: float(params.get(k, v)) for k, v in {**self.DEFAULTS, **self.COMMON}.items()}

    def segments(self, curve: str):
        """``(f_list, df_list, breaks, step)`` of ``curve``: ``_segments`` with the force-velocity curve's deviation from 1 scaled by kappa (the
        published formulas unchanged at kappa = 1).
        """
        f, df, breaks, step = self._segments(curve)
        kappa = self.params["forceVelocityScale"]
        if curve != "force_velocity" or kappa == 1.0:
            return f, df, breaks, step
        f = [(lambda u, g=g: kappa * g(u) + (1.0 - kappa)) for g in f]
        df = [(lambda u, g=g: kappa * g(u)) for g in df]
        return f, df, breaks, step

    def _segments(self, curve: str):  # pragma: no cover - overridden
        raise NotImplementedError

    def _piece(self, curve: str, u):
        f, df, breaks, _ = self.segments(curve)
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
    DEFAULTS = CURVE_SET_DEFAULTS["deGrooteFregly2016"]

    @property
    def tendon_stiffness_exponent(self) -> float:
        """``kT`` of the tendon curve."""
        return math.log((1.0 + _DGF_C3) / _DGF_C1) / (1.0 + self.params["tendon_strain_at_one_norm_force"] - _DGF_C2)

    def _segments(self, curve):
        p = self.params
        if curve == "active_force_length":
            w = p["active_force_width_scale"]

            def fa(lf):
                s = 1.0 + (lf - 1.0) / w
                return sum(b1 * np.exp(-0.5 * (s - b2) ** 2 / (b3 + b4 * s) ** 2) for b1, b2, b3, b4 in _DGF_B)

            def dfa(lf):
                s = 1.0 + (lf - 1.0) / w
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
            return ([lambda lf: (np.exp(_DGF_KPE * (lf - 1.0) / e0) - off) / den],
                    [lambda lf: (_DGF_KPE / e0) * np.exp(_DGF_KPE * (lf - 1.0) / e0) / den],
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
    DEFAULTS = CURVE_SET_DEFAULTS["thelen2003"]
    #: published toe-region constants
    KTOE = 3.0
    FTOE = 0.33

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
            return ([lambda lf: np.exp(-(lf - 1.0) ** 2 / g)],
                    [lambda lf: -2.0 * (lf - 1.0) / g * np.exp(-(lf - 1.0) ** 2 / g)],
                    np.array([1.0 - 6.0 * math.sqrt(g), 1.0 + 6.0 * math.sqrt(g)]),
                    0.01 * math.sqrt(g))
        if curve == "passive_force_length":
            kpe, e0 = p["KshapePassive"], p["FmaxMuscleStrain"]
            den = math.expm1(kpe)
            top = 1.0 + e0 * math.log1p(1e3 * den) / kpe  # where fp reaches 1000
            return ([zero, lambda lf: np.expm1(kpe * (lf - 1.0) / e0) / den],
                    [zero, lambda lf: kpe / e0 * np.exp(kpe * (lf - 1.0) / e0) / den],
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


#: The analytic curve sets by name (``<curveSet>`` in the model XML).
ANALYTIC_SETS = {"deGrooteFregly2016": DeGrooteFregly2016Curves, "thelen2003": Thelen2003Curves}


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
    if name not in ANALYTIC_SETS:
        raise ValueError(f"curve set '{name}' has no analytic form; expected one of {', '.join(ANALYTIC_SETS)}")
    return ANALYTIC_SETS[name](**params)
