"""Hill-type muscle–tendon unit (MTU) dynamics as in CEINMS: stiff and equilibrium-elastic tendon.

Model (SI inside; per MTU ``j`` and frame ``i``):

- effective maximum force ``F_iso = F_max * s`` (fibre and tendon);
- activation-dependent optimal fibre length ``l0a = l0 * (gamma * (1 - a) + 1)``;
- pennation at constant thickness ``h = l0 sin(phi0)``, ``phi = asin(h / l_m)``;
- normalised velocity ``v~ = clip(v_m / (l0a * vmax), -1, 1)`` (``v_m`` > 0 lengthening, m/s);
- fibre force ``F_m = F_iso * (a fa(l_m/l0a) fv(v~) + fp(l_m/l0) + damping v~)``;
  MTU (tendon) force ``F = F_m cos(phi)`` (Eq. 3 of the chapter).

Stiff tendon: ``l_m = sqrt(h^2 + (l_mt - l_ts)^2)``. Elastic tendon in static equilibrium: find
``l_m`` with ``R(l_m) = F_m(l_m) cos(phi) - F_iso ft((l_mt - l_m cos(phi) - l_ts)/l_ts) = 0`` on
``[max(0.2 l0, 1.0001 h), 2 l0]`` (CEINMS: Brent on [0.2, 2] l0). The root is found by a
bracketed, safeguarded Newton iteration (bisection when Newton leaves the bracket or stalls),
compiled with numba: threads take groups of MTUs, frames run in order so that each frame starts
from a continuation (tangent) prediction off the previous one. No sign change of ``R`` on the
bracket means no equilibrium: the stiff-tendon state is reported and the frame is flagged.

Fibre velocity follows CEINMS' offline mode: the velocity of a pass is the time derivative of the
cubic spline through the fibre-length history of the previous pass (the spline of
:class:`scipy.interpolate.CubicSpline`, not-a-knot ends, on the ``time`` vector); the first pass
uses the stiff-tendon fibre-length history. Passes repeat until the fibre length changes by less
than ``pass_tol`` (in ``l_m/l0``), ``max_passes`` is reached, or the change stops decreasing (see
:func:`solve_elastic`).

Performance notes: the outputs are MTU-major (m, n) buffers; the (n, m) arrays of
:class:`MTUState` are transposed views of them. Two kernels of each kind give the same bits:

- scalar kernels (``_equilibrium_kernel``, ``_store_kernel``): curve pieces searched from the
  previous frame's piece (as FMM's ``seval`` does), a few comparisons per curve evaluation;
- vector kernels (``_equilibrium_kernel_vec``: a thread's MTUs as vector lanes, used when every
  thread gets at least :data:`LANE_MIN_MTUS`; ``_store_kernel_vec``: an MTU's frames as lanes),
  on branch-free :func:`~nmsctl.mtu.curves.vector_table` lookups, written without
  data-dependent branches so that the compiler vectorises them (see the comments there for what
  stops it). A curve set with a curve that has no vector table uses the scalar kernels.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numba
import numpy as np
from numba import prange

from nmsctl.mtu.curves import CurveSet, fmm_coefficients, table_eval_both, vector_table_eval
from nmsctl.mtu.stiffness import (
    projected_fibre_stiffness_scalar,
    series_stiffness_scalar,
    tendon_stiffness_scalar,
)

__all__ = ["MTUParameters", "MTUState", "solve_stiff", "solve_elastic", "fibre_velocity_from_history",
           "BRACKET_LOW", "BRACKET_HIGH"]

#: Equilibrium bracket in normalised fibre length (CEINMS: Brent on [0.2, 2] l0).
BRACKET_LOW = 0.2
BRACKET_HIGH = 2.0
#: The lower bracket end is kept just above the thickness so that cos(phi) stays > 0.
_THICKNESS_MARGIN = 1.0001


# ----------------------------------------------------------------------------------------------
# Parameters and state
# ----------------------------------------------------------------------------------------------
_PARAM_DEFAULTS = {
    "strength_coefficient": 1.0,
    "max_contraction_velocity": 10.0,
    "damping": 0.0,
    "percentage_change": 0.15,
}
_PARAM_REQUIRED = ("optimal_fibre_length", "pennation_at_optimal", "tendon_slack_length",
                   "max_isometric_force")


@dataclass(frozen=True, eq=False)
class MTUParameters:
    """Hill-type MTU parameters, one entry per MTU (arrays of shape (m,), SI units).

    Attributes
    ----------
    optimal_fibre_length : ndarray
        ``l0`` [m], > 0.
    pennation_at_optimal : ndarray
        ``phi0`` [rad], in [0, pi/2).
    tendon_slack_length : ndarray
        ``l_ts`` [m], > 0.
    max_isometric_force : ndarray
        ``F_max`` [N], > 0.
    strength_coefficient : ndarray
        ``s`` (dimensionless), > 0; the effective force is ``F_max * s``.
    max_contraction_velocity : ndarray
        ``vmax`` [optimal fibre lengths / s], > 0.
    damping : ndarray
        Fibre damping coefficient (× ``F_iso`` per unit normalised velocity), >= 0.
    percentage_change : ndarray
        ``gamma`` of the activation-dependent optimal fibre length, > -1.
    names : tuple of str or None
        MTU names, used in messages only.
    """

    optimal_fibre_length: np.ndarray
    pennation_at_optimal: np.ndarray
    tendon_slack_length: np.ndarray
    max_isometric_force: np.ndarray
    strength_coefficient: np.ndarray
    max_contraction_velocity: np.ndarray
    damping: np.ndarray
    percentage_change: np.ndarray
    names: tuple | None = None

    @classmethod
    def from_arrays(cls, names=None, **kw) -> "MTUParameters":
        """Validated parameters from arrays (or scalars broadcast to the number of MTUs).

        Parameters
        ----------
        names : sequence of str, optional
            MTU names for messages.
        **kw : array_like
            ``optimal_fibre_length``, ``pennation_at_optimal`` (radians), ``tendon_slack_length``,
            ``max_isometric_force`` are required; ``strength_coefficient`` (1),
            ``max_contraction_velocity`` (10 l0/s), ``damping`` (0) and ``percentage_change``
            (0.15) default as shown.

        Returns
        -------
        MTUParameters

        Raises
        ------
        ValueError
            Unknown or missing parameter, inconsistent lengths, or a value out of range (the
            message names the parameter, the MTU index (and name) and the value).
        """
        known = set(_PARAM_REQUIRED) | set(_PARAM_DEFAULTS)
        unknown = sorted(set(kw) - known)
        if unknown:
            raise ValueError(f"unknown MTU parameter(s) {', '.join(unknown)}; expected "
                             f"{', '.join(sorted(known))}")
        missing = [k for k in _PARAM_REQUIRED if k not in kw]
        if missing:
            raise ValueError(f"missing MTU parameter(s): {', '.join(missing)}")
        # np.array copies, so freezing the arrays below never touches the caller's.
        values = {k: np.atleast_1d(np.array(kw.get(k, _PARAM_DEFAULTS.get(k)), dtype=np.float64))
                  for k in (*_PARAM_REQUIRED, *_PARAM_DEFAULTS)}
        for k, v in values.items():
            if v.ndim != 1:
                raise ValueError(f"MTU parameter {k} must be 1-D (one value per MTU), got shape {v.shape}")
        # The number of MTUs comes from the names, else from the optimal fibre lengths, else
        # from any non-scalar parameter; scalars are broadcast.
        if names is not None:
            names = tuple(str(n) for n in names)
            m = len(names)
        elif values["optimal_fibre_length"].size > 1:
            m = values["optimal_fibre_length"].size
        else:
            m = max(v.size for v in values.values())
        for k, v in values.items():
            if v.size == 1 and m > 1:
                values[k] = np.full(m, v[0])
            elif v.size != m:
                raise ValueError(f"MTU parameter {k} has {v.size} values, expected {m} (one per MTU)")

        def where(k, idx):
            label = f"MTU {idx}" + (f" ('{names[idx]}')" if names else "")
            return f"{k} of {label} = {values[k][idx]!r}"

        rules = {
            "optimal_fibre_length": (lambda v: v > 0, "must be > 0 (metres)"),
            "tendon_slack_length": (lambda v: v > 0, "must be > 0 (metres)"),
            "max_isometric_force": (lambda v: v > 0, "must be > 0 (newtons)"),
            "strength_coefficient": (lambda v: v > 0, "must be > 0"),
            "max_contraction_velocity": (lambda v: v > 0, "must be > 0 (optimal lengths per second)"),
            "pennation_at_optimal": (lambda v: (v >= 0) & (v < np.pi / 2),
                                     "must be in [0, pi/2) radians (convert degrees on import)"),
            "damping": (lambda v: v >= 0, "must be >= 0"),
            "percentage_change": (lambda v: v > -1, "must be > -1 so that l0(a) stays positive"),
        }
        for k, (ok, text) in rules.items():
            v = values[k]
            bad = np.flatnonzero(~(np.isfinite(v) & ok(v)))
            if bad.size:
                raise ValueError(f"{where(k, bad[0])} {text}")
        for v in values.values():
            v.setflags(write=False)
        return cls(**values, names=names)

    @property
    def n_mtus(self) -> int:
        """Number of MTUs."""
        return int(self.optimal_fibre_length.size)

    @property
    def effective_max_force(self) -> np.ndarray:
        """``F_iso = F_max * strength_coefficient`` [N]."""
        return self.max_isometric_force * self.strength_coefficient

    @property
    def thickness(self) -> np.ndarray:
        """Constant fibre 'thickness' ``h = l0 sin(phi0)`` [m]."""
        return self.optimal_fibre_length * np.sin(self.pennation_at_optimal)


@dataclass(frozen=True, eq=False)
class MTUState:
    """Results of an MTU solve; every array has shape (n_frames, n_mtus).

    Attributes
    ----------
    fibre_length : ndarray
        ``l_m`` [m].
    norm_fibre_length : ndarray
        ``l_m / l0``.
    fibre_velocity : ndarray
        ``v_m`` [m/s], positive when lengthening: the velocity used in the force–velocity
        relation, i.e. the spline derivative of the stiff-tendon history (stiff tendon, first
        elastic pass) or of the previous pass's fibre lengths (later elastic passes).
    norm_fibre_velocity : ndarray
        ``clip(v_m / (l0(a) vmax), -1, 1)``: the value used in the force–velocity curve.
    pennation : ndarray
        ``phi`` [rad].
    tendon_length : ndarray
        ``l_t`` [m] (``l_ts`` for a stiff tendon).
    tendon_strain : ndarray
        ``(l_t - l_ts) / l_ts`` (0 for a stiff tendon).
    force : ndarray
        MTU force ``F_m cos(phi)`` [N].
    active_force : ndarray
        Active fibre force ``F_iso a fa fv`` [N] (along the fibre).
    passive_force : ndarray
        Passive fibre force ``F_iso (fp + damping v~)`` [N] (elastic + viscous, along the fibre);
        ``active_force + passive_force = F_m``.
    muscle_stiffness : ndarray
        ``K_m = dF_m/dl_m`` along the fibre [N/m] (Eq. 5 / l0).
    muscle_stiffness_mtu : ndarray
        Fibre stiffness projected on the MTU line, used in the series law [N/m].
    tendon_stiffness : ndarray
        ``K_t`` [N/m] (``inf`` for a stiff tendon).
    mtu_stiffness : ndarray
        ``K_MTU`` from the series law (Eq. 4) [N/m].
    converged : ndarray of bool
        Equilibrium found (always True for a stiff tendon).
    iterations : ndarray of int16
        Residual evaluations inside the bracket in the reported pass (0 for a stiff tendon or a
        fallback frame; the two bracket-end evaluations are not counted).
    residual : ndarray
        Equilibrium residual ``F_m cos(phi) - F_t`` [N] (0 for a stiff tendon).
    n_failed : int
        Number of (frame, MTU) pairs with ``converged == False``.
    n_passes : int
        Offline velocity pass whose result is reported (1 for a stiff tendon).
    pass_change : float
        ``max |Δ(l_m/l0)|`` between the reported pass and the one before it (NaN for one pass).

    Notes
    -----
    The arrays are transposed views of MTU-major buffers (Fortran-ordered); use
    ``np.ascontiguousarray`` if a C-ordered copy is needed.
    """

    fibre_length: np.ndarray
    norm_fibre_length: np.ndarray
    fibre_velocity: np.ndarray
    norm_fibre_velocity: np.ndarray
    pennation: np.ndarray
    tendon_length: np.ndarray
    tendon_strain: np.ndarray
    force: np.ndarray
    active_force: np.ndarray
    passive_force: np.ndarray
    muscle_stiffness: np.ndarray
    muscle_stiffness_mtu: np.ndarray
    tendon_stiffness: np.ndarray
    mtu_stiffness: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    n_failed: int = 0
    n_passes: int = 1
    pass_change: float = math.nan

    def arrays(self) -> dict:
        """The (n_frames, n_mtus) arrays by name."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("n_failed", "n_passes", "pass_change")}


# Row index of each float output of the store kernel's (N_OUT, m, n) buffer; the normalised fibre
# length and the fibre velocity are the solver's own arrays and are not copied.
(_LM, _VN, _PHI, _LT, _EPS, _F, _FA, _FP, _KM, _KMM, _KT, _K, _RES) = range(13)
_N_OUT = 13
_OUT_NAMES = ("fibre_length", "norm_fibre_velocity", "pennation", "tendon_length",
              "tendon_strain", "force", "active_force", "passive_force", "muscle_stiffness",
              "muscle_stiffness_mtu", "tendon_stiffness", "mtu_stiffness", "residual")


# ----------------------------------------------------------------------------------------------
# Compiled kernels
# ----------------------------------------------------------------------------------------------
# error_model="numpy": a float division by zero gives inf/nan instead of raising (the cases are
# guarded anyway) and spares the per-division checks.
_JIT = dict(cache=True, error_model="numpy")

# Per-frame status of the equilibrium solve.
_OK, _NO_BRACKET, _MAX_ITER = 0, 1, 2


@numba.njit(inline="always", **_JIT)
def _normalised_velocity(v, a, l0, gamma, vmax):
    """l0(a) and the normalised velocity v / (l0(a) vmax) clipped to [-1, 1] (NaN kept), as
    selects (loops over it vectorise)."""
    l0a = l0 * (gamma * (1.0 - a) + 1.0)
    vn = v / (l0a * vmax)
    vn = 1.0 if vn > 1.0 else vn
    vn = -1.0 if vn < -1.0 else vn
    return l0a, vn


@numba.njit(inline="always", **_JIT)
def _predicted(x_prev, t1, t2, t3, t4, t5, afv, k_act, vn, lmt, afv_prev, k_act_prev, vn_prev,
               lmt_prev):
    """Tangent (continuation) prediction of x from the previous frame's solution x_prev:
    dx = -(dR/dinputs . dinputs) / (dR/dx), with the sensitivities t1..t5 of :func:`_sensitivities`
    and the changes of a*fv, k_act = l0/l0(a), v~ and l_mt."""
    return x_prev - (t2 * (afv - afv_prev) + t3 * (k_act - k_act_prev) + t4 * (vn - vn_prev)
                     - t5 * (lmt - lmt_prev)) / t1


@numba.njit(inline="always", **_JIT)
def _sensitivities(res, a, fv, x, damping, inv_lts):
    """dR/d(a fv), dR/dk_act, dR/dv~ and -dR/dl_mt at x from the terms ``res`` of
    :func:`_mtu_combine` (dR/dx is ``res[1]``), for the next frame's prediction."""
    return res[9], a * fv * res[10] * x, damping * res[3], res[8] * inv_lts


@numba.njit(**_JIT)
def _velocity_terms(v, a, l0, gamma, vmax, iv, tab_fv):
    """l0(a), clipped normalised velocity, force–velocity multiplier and its piece index."""
    l0a, vn = _normalised_velocity(v, a, l0, gamma, vmax)
    fv, _, iv = table_eval_both(tab_fv, vn, iv)
    return l0a, vn, fv, iv


@numba.njit(**_JIT)
def _mtu_terms(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt, l0, k_act, h, lts, inv_lts, damping,
               ia, ip, it, tab_fa, tab_fp,
               tab_ft):
    """Everything at x = lm/l0, with w = lm cos(phi) = sqrt(lm^2 - h^2) and 1/lm, 1/w given.

    Forces are in units of F_iso, derivatives per unit x. Returns the equilibrium residual
    r = F_m cos(phi) - F_t, dr/dx, the terms needed for the outputs, fa cos(phi) and
    fa' cos(phi) (for the predictor) and the curve piece hints.
    k_act = l0/l0(a): the active curve is read at lm/l0(a) = x*k_act.
    """
    fa, dfa, ia = table_eval_both(tab_fa, x * k_act, ia)
    fp, dfp, ip = table_eval_both(tab_fp, x, ip)
    eps = (lmt - w - lts) * inv_lts
    ft, dft, it = table_eval_both(tab_ft, eps, it)
    return _mtu_combine(lm, w, inv_lm, inv_w, a, fv, vn, l0, k_act, h, inv_lts, damping,
                        fa, dfa, fp, dfp, eps, ft, dft) + (ia, ip, it)


@numba.njit(inline="always", **_JIT)
def _mtu_terms_vec(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt, l0, k_act, h, lts, inv_lts, damping,
                   vt_fa, vt_fp, vt_ft):
    """:func:`_mtu_terms` on :func:`~nmsctl.mtu.curves.vector_table` curves (no piece hints, no
    branch: for loops the compiler vectorises). The same bits."""
    fa, dfa = vector_table_eval(vt_fa, x * k_act)
    fp, dfp = vector_table_eval(vt_fp, x)
    eps = (lmt - w - lts) * inv_lts
    ft, dft = vector_table_eval(vt_ft, eps)
    return _mtu_combine(lm, w, inv_lm, inv_w, a, fv, vn, l0, k_act, h, inv_lts, damping,
                        fa, dfa, fp, dfp, eps, ft, dft)


@numba.njit(inline="always", **_JIT)
def _mtu_combine(lm, w, inv_lm, inv_w, a, fv, vn, l0, k_act, h, inv_lts, damping,
                 fa, dfa, fp, dfp, eps, ft, dft):
    """The residual and output terms of :func:`_mtu_terms` from the curve values."""
    s = h * inv_lm
    c = w * inv_lm
    act = a * fa * fv
    fm = act + fp + damping * vn
    dfm = a * fv * dfa * k_act + dfp
    r = fm * c - ft
    # With dw/dlm = 1/cos(phi) and d(cos phi)/dlm = sin^2(phi)/w:
    # dr/dx = dF_m/dx cos(phi) + (F_m sin^2(phi) + ft'(eps) lm / l_ts) l0 / w.
    dr = dfm * c + (fm * s * s + dft * inv_lts * lm) * (l0 * inv_w)
    return r, dr, s, c, act, fm, dfm, eps, dft, fa * c, dfa * c, ft


@numba.njit(**_JIT)
def _geometry(x, l0, h2):
    """lm, w = lm cos(phi), 1/lm and 1/w at x = lm/l0 (one division for both reciprocals)."""
    lm = x * l0
    w = math.sqrt(lm * lm - h2)
    q = 1.0 / (lm * w)
    return lm, w, w * q, lm * q


@numba.njit(parallel=True, **_JIT)
def _stiff_x_kernel(lmt, h, lts, l0, out):
    """Stiff-tendon normalised fibre lengths sqrt(h^2 + (l_mt - l_ts)^2)/l0, MTU-major (m, n)."""
    n, m = lmt.shape
    for j in prange(m):
        hh = h[j] * h[j]
        for i in range(n):
            dl = lmt[i, j] - lts[j]
            out[j, i] = math.sqrt(hh + dl * dl) / l0[j]


# Slots of the per-MTU integer state of the equilibrium kernel.
FAST_NEWTON_ITER = 4  # plain Newton steps tried before the bracketed solve
_H_V, _H_A, _H_P, _H_T, _H_ALO, _H_PLO, _H_TLO, _H_AHI, _H_PHI, _H_THI, _N_OK = range(11)


@numba.njit(parallel=True, **_JIT)
def _equilibrium_kernel(act, lmt, vel, guess, l0, h, lts, vmax,
                        damping, gamma, tol, max_iter, n_groups,
                        tab_fa, tab_fp,
                        tab_fv, tab_ft,
                        x_out, status, max_change, iterations):
    """One pass of the elastic-tendon equilibrium: x_out = l_m/l0 and status per (MTU, frame).

    guess (m, n) is the start where no solved previous frame exists (stiff-tendon lengths in the
    first pass, the previous pass's solution afterwards).

    Threads take contiguous groups of MTUs and walk the frames in order (each frame starts from
    the previous one), visiting the group's MTUs frame by frame so that a frame's inputs are read
    from one row. max_change[j] receives max_i |x_out - guess| (used between offline passes);
    iterations[j, i] counts the residual evaluations inside the bracket.
    """
    n, m = act.shape
    for g in prange(n_groups):
        j0 = g * m // n_groups
        j1 = (g + 1) * m // n_groups
        k = j1 - j0
        # Per-MTU constants and state.
        lo = np.empty(k)
        hi = np.empty(k)
        x_prev = np.empty(k)
        tan = np.zeros((6, k))  # predictor sensitivities of the last frame (see below)
        prev = np.zeros((k, 4))  # inputs of the last frame: a*fv, k_act, v~, l_mt
        ints = np.zeros((k, 11), dtype=np.int64)
        for jj in range(k):
            j = j0 + jj
            lo[jj] = max(BRACKET_LOW, _THICKNESS_MARGIN * h[j] / l0[j])
            hi[jj] = BRACKET_HIGH
            x_prev[jj] = guess[j, 0]
            max_change[j] = 0.0
        for i in range(n):
            for jj in range(k):
                j = j0 + jj
                l0j = l0[j]
                hj = h[j]
                h2 = hj * hj
                ltsj = lts[j]
                inv_lts = 1.0 / ltsj
                dj = damping[j]
                a = act[i, j]
                lmt_i = lmt[i, j]
                l0a, vn, fv, iv = _velocity_terms(vel[j, i], a, l0j, gamma[j], vmax[j],
                                                  ints[jj, _H_V], tab_fv)
                ints[jj, _H_V] = iv
                k_act = l0j / l0a
                # Fast path: plain Newton from the continuation predictor. When it converges
                # inside the bracket a root exists there, so the two bracket-end evaluations
                # (half the cost of a typical frame) are not needed. Otherwise, or without a
                # solved previous frame, the bracketed, safeguarded solve below runs.
                fast = False
                n_eval = 0
                if ints[jj, _N_OK] >= 1 and tan[1, jj] > 0.0 and math.isfinite(tan[1, jj]):
                    x = _predicted(x_prev[jj], tan[1, jj], tan[2, jj], tan[3, jj], tan[4, jj],
                                   tan[5, jj], a * fv, k_act, vn, lmt_i, prev[jj, 0], prev[jj, 1],
                                   prev[jj, 2], prev[jj, 3])
                    ia = ints[jj, _H_A]
                    ip = ints[jj, _H_P]
                    it = ints[jj, _H_T]
                    for n_it in range(FAST_NEWTON_ITER):
                        if not (x > lo[jj] and x < hi[jj]):
                            break
                        n_eval = n_it + 1
                        lm, w, ilm, iw = _geometry(x, l0j, h2)
                        res = _mtu_terms(x, lm, w, ilm, iw, a, fv, vn, lmt_i, l0j, k_act, hj,
                                         ltsj, inv_lts, dj, ia, ip, it,
                                         tab_fa, tab_fp, tab_ft)
                        r = res[0]
                        dr = res[1]
                        ia = res[12]
                        ip = res[13]
                        it = res[14]
                        if not (dr > 0.0 and math.isfinite(dr)):
                            break
                        tan[1, jj] = dr
                        tan[2, jj], tan[3, jj], tan[4, jj], tan[5, jj] = _sensitivities(
                            res, a, fv, x, dj, inv_lts)
                        step = -r / dr
                        if abs(step) < tol and abs(r) < tol:
                            x_new = x + step
                            if x_new > lo[jj] and x_new < hi[jj]:
                                x = x_new
                            fast = True
                            break
                        x = x + step
                    if fast:
                        ints[jj, _H_A] = ia
                        ints[jj, _H_P] = ip
                        ints[jj, _H_T] = it
                        state = _OK
                if not fast:
                    # Tangent (continuation) predictor from the previous frame's solution,
                    # dx = -(dR/dinputs . dinputs) / (dR/dx) for the changes of l_mt, a*fv, l0(a)
                    # and v~. It follows the equilibrium branch through fast input changes (better
                    # than restarting from the previous pass, measured), and keeps a near-rigid
                    # tendon off the spurious roots that the FMM ripple of a slack tendon curve
                    # creates. Without a solved previous frame: the guess.
                    if ints[jj, _N_OK] >= 1 and tan[1, jj] > 0.0 and math.isfinite(tan[1, jj]):
                        x0 = _predicted(x_prev[jj], tan[1, jj], tan[2, jj], tan[3, jj], tan[4, jj],
                                        tan[5, jj], a * fv, k_act, vn, lmt_i, prev[jj, 0],
                                        prev[jj, 1], prev[jj, 2], prev[jj, 3])
                    else:
                        x0 = guess[j, i]
                    x, state, ne = _bracketed(
                        x0, a, fv, vn, lmt_i, l0j, k_act, hj, h2, ltsj, inv_lts, dj, lo[jj],
                        hi[jj], tol, max_iter, tab_fa, tab_fp, tab_ft, ints[jj, _H_A:_H_THI + 1],
                        False, tan, jj)
                    if ne >= 0:
                        n_eval = ne
                x_out[j, i] = x
                status[j, i] = state
                iterations[j, i] = n_eval
                change = abs(x - guess[j, i])
                if change > max_change[j]:
                    max_change[j] = change
                x_prev[jj] = x
                prev[jj, 0] = a * fv
                prev[jj, 1] = k_act
                prev[jj, 2] = vn
                prev[jj, 3] = lmt_i
                ints[jj, _N_OK] = ints[jj, _N_OK] + 1 if state == _OK else 0


@numba.njit(inline="always", **_JIT)
def _terms_either(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt, l0, k_act, h, lts, inv_lts, damping,
                  t_fa, t_fp, t_ft, hints, slot, vector):
    """:func:`_mtu_terms_vec` on vector tables (``vector``) or :func:`_mtu_terms` on flat tables
    with the piece hints ``hints[slot:slot + 3]`` (updated). The same values either way."""
    if vector:
        return _mtu_terms_vec(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt, l0, k_act, h, lts, inv_lts,
                              damping, t_fa, t_fp, t_ft)
    res = _mtu_terms(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt, l0, k_act, h, lts, inv_lts, damping,
                     hints[slot], hints[slot + 1], hints[slot + 2], t_fa, t_fp, t_ft)
    hints[slot] = res[12]
    hints[slot + 1] = res[13]
    hints[slot + 2] = res[14]
    return res[:12]


@numba.njit(**_JIT)
def _bracketed(x_start, a, fv, vn, lmt_i, l0j, k_act, hj, h2, ltsj, inv_lts, dj, lo, hi, tol,
               max_iter, t_fa, t_fp, t_ft, hints, vector, tan, col):
    """Safeguarded Newton-bisection for one MTU-frame of the equilibrium kernels.

    Starts from ``x_start`` (the continuation prediction or the guess; the bracket's middle if
    it lies outside), inside the bracket ``[lo, hi]`` whose ends are evaluated first. Curves
    through :func:`_terms_either` (``hints[0:3]`` for the iterates, ``[3:6]`` and ``[6:9]`` for
    the two ends). Returns ``(x, status, evaluations)``: ``evaluations`` is -1 when none was made
    inside the bracket (the caller keeps its count). ``tan[1:6, col]`` receives dr/dx,
    dr/d(a fv), dr/dk_act, dr/dvn and -dr/dl_mt at the last iterate (the next frame's predictor).
    """
    lm_e, w_e, ilm_e, _ = _geometry(lo, l0j, h2)
    e_lo = _terms_either(lo, lm_e, w_e, ilm_e, 0.0, a, fv, vn, lmt_i, l0j, k_act, hj, ltsj,
                         inv_lts, dj, t_fa, t_fp, t_ft, hints, 3, vector)
    lm_e, w_e, ilm_e, _ = _geometry(hi, l0j, h2)
    e_hi = _terms_either(hi, lm_e, w_e, ilm_e, 0.0, a, fv, vn, lmt_i, l0j, k_act, hj, ltsj,
                         inv_lts, dj, t_fa, t_fp, t_ft, hints, 6, vector)
    f_lo = e_lo[0]
    f_hi = e_hi[0]
    if not ((f_lo <= 0.0 and f_hi >= 0.0) or (f_lo >= 0.0 and f_hi <= 0.0)):
        # No sign change on the bracket (or NaN): CEINMS' stiff-tendon fallback.
        dl = lmt_i - ltsj
        return math.sqrt(h2 + dl * dl) / l0j, _NO_BRACKET, -1
    if f_lo == 0.0 or f_hi == 0.0:
        return (lo if f_lo == 0.0 else hi), _OK, -1
    # x_neg keeps r < 0 and x_pos keeps r > 0 (r may rise or fall with l_m).
    if f_lo < 0.0:
        x_neg = lo
        x_pos = hi
    else:
        x_neg = hi
        x_pos = lo
    x = x_start
    if not (x > lo and x < hi):
        x = 0.5 * (lo + hi)
    step_old = hi - lo
    n_slow = 0
    for n_it in range(max_iter):
        lm, w, ilm, iw = _geometry(x, l0j, h2)
        res = _terms_either(x, lm, w, ilm, iw, a, fv, vn, lmt_i, l0j, k_act, hj, ltsj, inv_lts,
                            dj, t_fa, t_fp, t_ft, hints, 0, vector)
        r = res[0]
        dr = res[1]
        tan[1, col] = dr
        tan[2, col], tan[3, col], tan[4, col], tan[5, col] = _sensitivities(res, a, fv, x, dj, inv_lts)
        if r == 0.0:
            return x, _OK, n_it + 1
        if r < 0.0:
            x_neg = x
        else:
            x_pos = x
        newton = dr != 0.0 and math.isfinite(dr)
        step = -r / dr if newton else 0.0
        # Converged when the Newton step is below tol and the force balance holds to tol (in
        # F_iso); the step is still taken, which makes the reported length accurate to ~tol^2
        # at no extra evaluation (inside the bracket by construction of the test).
        if newton and abs(step) < tol and abs(r) < tol:
            x_new = x + step
            if x_new > min(x_neg, x_pos) and x_new < max(x_neg, x_pos):
                x = x_new
            return x, _OK, n_it + 1
        x_new = x + step
        a_end = min(x_neg, x_pos)
        b_end = max(x_neg, x_pos)
        # Bisect when Newton leaves the bracket, or twice running fails to halve the step (one
        # slow step is tolerated to keep a good warm start).
        if newton and abs(2.0 * step) > abs(step_old):
            n_slow += 1
        else:
            n_slow = 0
        if (not newton) or x_new <= a_end or x_new >= b_end or n_slow >= 2:
            n_slow = 0
            if b_end - a_end <= 4e-16 * b_end:
                return x, _MAX_ITER, n_it + 1  # bracket exhausted
            x_new = 0.5 * (x_neg + x_pos)
            step = x_new - x
        step_old = step
        x = x_new
    return x, _MAX_ITER, max_iter


#: Lanes of a group of :func:`_equilibrium_kernel_vec` are padded to a multiple of this many (whole
#: vectors: no scalar remainder loop).
LANE_PAD = 8
#: The vector equilibrium kernel runs when each thread gets at least this many MTUs: with fewer,
#: the padding lanes and the masked steps of the slowest lane cost more than vectors gain
#: (measured here, AVX2 gathers: 10 MTUs 0.85-1.1x, 20 per thread 1.0-1.3x, 40-80 1.3-1.9x of the
#: scalar kernel's speed on one thread).
LANE_MIN_MTUS = 16
#: Extra lanes between two groups' state (8 float64/int64: a cache line, so that two threads
#: never write the same line).
_GROUP_GAP = 8


def lane_layout(m: int, n_groups: int) -> tuple[int, int]:
    """Groups and padded lanes per group of :func:`_equilibrium_kernel_vec` for m MTUs."""
    n_groups = max(1, min(m, n_groups))
    per_group = (m + n_groups - 1) // n_groups
    return n_groups, (per_group + LANE_PAD - 1) // LANE_PAD * LANE_PAD


def to_lanes(arr, n_groups: int, width: int):
    """(m, n) MTU-major -> (n_groups, n, width) lane blocks (zeros in the padding)."""
    m, n = arr.shape
    out = np.zeros((n_groups, n, width), dtype=arr.dtype)
    for g in range(n_groups):
        j0, j1 = g * m // n_groups, (g + 1) * m // n_groups
        out[g, :, :j1 - j0] = arr[j0:j1].T
    return out


def from_lanes(blocks, m: int):
    """(n_groups, n, width) lane blocks -> (m, n) MTU-major (C-contiguous)."""
    n_groups, n, _ = blocks.shape
    out = np.empty((m, n), dtype=blocks.dtype)
    for g in range(n_groups):
        j0, j1 = g * m // n_groups, (g + 1) * m // n_groups
        out[j0:j1] = blocks[g, :, :j1 - j0].T
    return out


@numba.njit(parallel=True, **_JIT)
def _equilibrium_kernel_vec(act, lmt, vel, guess, l0, h, lts, vmax, damping, gamma, tol,
                            max_iter, vt_fa, vt_fp, vt_fv, vt_ft,
                            x_out, status, max_change, iterations):
    """:func:`_equilibrium_kernel` with the MTUs of a group as vector lanes (frame-major arrays).

    Every frame runs in stages, each a loop over the group's lanes without data-dependent
    branches (the compiler vectorises them): inputs, force-velocity and the continuation
    predictor; up to FAST_NEWTON_ITER masked Newton steps (a lane stops when it converges or
    leaves the fast path); the bracketed solve, one lane at a time, for the lanes that did not
    converge; the stores. Each lane does exactly the operations of the scalar kernel: the same
    bits. ``vel`` is (m, n); ``guess, x_out, status, iterations`` are lane blocks
    (n_groups, n, width) of :func:`to_lanes` (:func:`lane_layout`): each thread writes its own
    memory (frame-major rows shared by two threads would be written by both, every frame).
    """
    n, m = act.shape
    n_groups, _, width = guess.shape
    stride = width + _GROUP_GAP
    n_lanes = n_groups * stride
    # Lane state and per-lane constants, allocated here, outside the parallel loop, so that the
    # compiler knows the arrays do not overlap (else it does not vectorise). Group g owns lanes
    # [g stride, g stride + width); the padding lanes hold benign constants and never take part.
    lo = np.full(n_lanes, BRACKET_LOW)
    hi = np.full(n_lanes, BRACKET_HIGH)
    lane_l0 = np.ones(n_lanes)
    lane_h = np.zeros(n_lanes)
    lane_lts = np.ones(n_lanes)
    lane_damping = np.zeros(n_lanes)
    x_prev = np.ones(n_lanes)
    tan = np.zeros((6, n_lanes))
    prev = np.zeros((4, n_lanes))
    n_ok = np.zeros(n_lanes, dtype=np.int64)
    cur = np.zeros((6, n_lanes))  # a, fv, vn, k_act, l_mt, a fv of this frame
    cur[1] = 1.0
    cur[3] = 1.0
    cur[4] = 2.0
    xs = np.ones(n_lanes)
    # lane masks as int64: loads from numba's boolean arrays stop the vectoriser
    active = np.zeros(n_lanes, dtype=np.int64)
    done = np.zeros(n_lanes, dtype=np.int64)
    n_eval = np.zeros(n_lanes, dtype=np.int64)
    state = np.zeros(n_lanes, dtype=np.int64)
    change_max = np.zeros(n_lanes)
    no_hints = np.zeros(9, dtype=np.int64)  # the vector tables need none
    for g in range(n_groups):
        j0 = g * m // n_groups
        for jj in range((g + 1) * m // n_groups - j0):
            q = g * stride + jj
            j = j0 + jj
            lo[q] = max(BRACKET_LOW, _THICKNESS_MARGIN * h[j] / l0[j])
            lane_l0[q] = l0[j]
            lane_h[q] = h[j]
            lane_lts[q] = lts[j]
            lane_damping[q] = damping[j]
            x_prev[q] = guess[g, 0, jj]
    for g in prange(n_groups):
        # unsigned indices: numba then indexes without the negative-index select, which would
        # stop the vectoriser (they are only used as indices)
        j0 = np.uint64(g * m // n_groups)
        k = np.uint64((g + 1) * m // n_groups) - j0
        q0 = np.uint64(g * stride)
        q1 = q0 + np.uint64(width)
        for i in range(n):
            for jj in range(k):
                q = q0 + jj
                j = j0 + jj
                l0j = lane_l0[q]
                a = act[i, j]
                lmt_i = lmt[i, j]
                l0a, vn = _normalised_velocity(vel[j, i], a, l0j, gamma[j], vmax[j])
                fv, _ = vector_table_eval(vt_fv, vn)
                k_act = l0j / l0a
                t1 = tan[1, q]
                predict = (n_ok[q] >= 1) & (t1 > 0.0) & math.isfinite(t1)
                xs[q] = _predicted(x_prev[q], t1, tan[2, q], tan[3, q], tan[4, q], tan[5, q],
                                   a * fv, k_act, vn, lmt_i, prev[0, q], prev[1, q], prev[2, q],
                                   prev[3, q])
                cur[0, q] = a
                cur[1, q] = fv
                cur[2, q] = vn
                cur[3, q] = k_act
                cur[4, q] = lmt_i
                cur[5, q] = a * fv
                active[q] = predict
                done[q] = 0
                n_eval[q] = 0
            for n_it in range(FAST_NEWTON_ITER):
                for q in range(q0, q1):
                    l0j = lane_l0[q]
                    hj = lane_h[q]
                    h2 = hj * hj
                    ltsj = lane_lts[q]
                    inv_lts = 1.0 / ltsj
                    dj = lane_damping[q]
                    a = cur[0, q]
                    fv = cur[1, q]
                    x = xs[q]
                    on = (active[q] != 0) & (x > lo[q]) & (x < hi[q])
                    lm, w, ilm, iw = _geometry(x, l0j, h2)
                    res = _mtu_terms_vec(x, lm, w, ilm, iw, a, fv, cur[2, q], cur[4, q], l0j,
                                         cur[3, q], hj, ltsj, inv_lts, dj, vt_fa, vt_fp, vt_ft)
                    r = res[0]
                    dr = res[1]
                    # Selects between values computed on every lane (a choice between a
                    # computation and a load is compiled as a branch, which stops vectorising).
                    count = n_eval[q]
                    n_eval[q] = n_it + 1 if on else count
                    upd = on & (dr > 0.0) & math.isfinite(dr)
                    t_1, t_2, t_3, t_4, t_5 = tan[1, q], tan[2, q], tan[3, q], tan[4, q], tan[5, q]
                    d_2, d_3, d_4, d_5 = _sensitivities(res, a, fv, x, dj, inv_lts)
                    tan[1, q] = dr if upd else t_1
                    tan[2, q] = d_2 if upd else t_2
                    tan[3, q] = d_3 if upd else t_3
                    tan[4, q] = d_4 if upd else t_4
                    tan[5, q] = d_5 if upd else t_5
                    step = -r / dr
                    conv = upd & (abs(step) < tol) & (abs(r) < tol)
                    x_new = x + step
                    keep = conv & (not ((x_new > lo[q]) & (x_new < hi[q])))
                    moved = x if keep else x_new
                    xs[q] = moved if upd else x
                    done[q] = (done[q] != 0) | conv
                    active[q] = upd & (not conv)
                # (a reduction inside the loop above, or a short-circuit one here, stops the
                # vectoriser)
                n_active = 0
                for q in range(q0, q1):
                    n_active += active[q]
                if n_active == 0:
                    break
            for jj in range(k):
                q = q0 + jj
                if done[q] != 0:
                    state[q] = _OK
                    continue
                j = j0 + jj
                t1 = tan[1, q]
                if n_ok[q] >= 1 and t1 > 0.0 and math.isfinite(t1):
                    x0 = _predicted(x_prev[q], t1, tan[2, q], tan[3, q], tan[4, q], tan[5, q],
                                    cur[5, q], cur[3, q], cur[2, q], cur[4, q], prev[0, q],
                                    prev[1, q], prev[2, q], prev[3, q])
                else:
                    x0 = guess[g, i, jj]
                hj = lane_h[q]
                # tan is written inside the call: a conditional store to it here (after the
                # bracketed solve) stopped the vectoriser of the masked steps above
                x, st, ne = _bracketed(
                    x0, cur[0, q], cur[1, q], cur[2, q], cur[4, q], lane_l0[q], cur[3, q], hj,
                    hj * hj, lane_lts[q], 1.0 / lane_lts[q], lane_damping[q], lo[q], hi[q], tol,
                    max_iter, vt_fa, vt_fp, vt_ft, no_hints, True, tan, q)
                xs[q] = x
                state[q] = st
                if ne >= 0:
                    n_eval[q] = ne
            for jj in range(k):
                q = q0 + jj
                x = xs[q]
                x_out[g, i, jj] = x
                status[g, i, jj] = state[q]
                iterations[g, i, jj] = n_eval[q]
                change = abs(x - guess[g, i, jj])
                largest = change_max[q]
                change_max[q] = change if change > largest else largest
                x_prev[q] = x
                prev[0, q] = cur[5, q]
                prev[1, q] = cur[3, q]
                prev[2, q] = cur[2, q]
                prev[3, q] = cur[4, q]
                run = n_ok[q] + 1
                n_ok[q] = run if state[q] == _OK else 0
        for jj in range(k):
            max_change[j0 + jj] = change_max[q0 + jj]


@numba.njit(inline="always", **_JIT)
def _store_geometry(x, lmt_i, rigid, l0j, hj, h2, ltsj):
    """lm, w, 1/lm, 1/w and the effective thickness of a solved frame, without a
    data-dependent branch (both cases computed, then selected: loops over it vectorise). It
    returns no bool (lm > 0 is recomputed by the caller): a bool in the returned tuple stopped the
    vectoriser."""
    # Stiff geometry: lm from w = |l_mt - l_ts| exactly (two divisions); elastic: w from
    # lm = x l0 (one division for both reciprocals), as _geometry.
    w_rigid = abs(lmt_i - ltsj)
    lm_el = x * l0j
    root = math.sqrt(h2 + w_rigid * w_rigid if rigid else lm_el * lm_el - h2)
    lm = root if rigid else lm_el
    w = w_rigid if rigid else root
    q1 = 1.0 / (lm if rigid else lm * w)
    q2 = 1.0 / (w if rigid else 1.0)
    inv_lm = q1 if rigid else w * q1
    inv_w = q2 if rigid else lm * q1
    # lm = 0: a zero-length fibre (stiff tendon, no pennation, l_mt = l_ts): no pennation terms
    inv_lm = inv_lm if lm > 0.0 else 0.0
    w = w if lm > 0.0 else 0.0
    h_eff = hj if lm > 0.0 else 0.0
    return lm, w, inv_lm, inv_w, h_eff


@numba.njit(inline="always", **_JIT)
def _store_frame(out, j, i, terms, rigid, stiff_tendon, lm, w, h_eff, vn, lmt_i, ltsj, l0j, fj):
    """Write every reported quantity of frame i of MTU j from the terms of :func:`_mtu_combine`
    (selects only, as :func:`_store_geometry`)."""
    (r, _, s, c, act_n, fm, dfm, eps, dft, _, _, ft) = terms
    positive = lm > 0.0
    c = c if positive else 1.0
    r = r if positive else fm - ft
    fm_n = fj * fm
    km = fj * dfm / l0j
    kmm = projected_fibre_stiffness_scalar(km, fm_n, lm, s, c) if positive else km
    kt = tendon_stiffness_scalar(fj, dft, ltsj)
    out[_LM, j, i] = lm
    out[_VN, j, i] = vn
    # w only: the pennation angle atan2(h, w) is taken after the loop by numpy's vectorised
    # arctan2 (15 ns per call in the loop, 2 ns there); +inf gives 0 for the zero-length fibre
    out[_PHI, j, i] = w if h_eff > 0.0 or w > 0.0 else math.inf
    out[_F, j, i] = fm_n * c
    out[_FA, j, i] = fj * act_n
    out[_FP, j, i] = fj * (fm - act_n)
    out[_KM, j, i] = km
    out[_KMM, j, i] = kmm
    # stiff solve: no equilibrium to check; no-bracket fallback: the elastic imbalance left
    out[_LT, j, i] = ltsj if rigid else lmt_i - w
    out[_EPS, j, i] = 0.0 if rigid else eps
    out[_KT, j, i] = math.inf if rigid else kt
    out[_K, j, i] = kmm if rigid else series_stiffness_scalar(kmm, kt)
    out[_RES, j, i] = (0.0 if stiff_tendon else fj * r) if rigid else fj * r


@numba.njit(parallel=True, **_JIT)
def _store_kernel(act, lmt, vel, xs, status, stiff_tendon, l0, h, lts, fiso, vmax, damping, gamma,
                  tab_fa, tab_fp, tab_fv, tab_ft, out):
    """All reported quantities at the solved fibre lengths, into out[field, MTU, frame]
    (flat tables with piece hints; :func:`_store_kernel_vec` is the vector version)."""
    n, m = act.shape
    for j in prange(m):
        l0j = l0[j]
        hj = h[j]
        h2 = hj * hj
        ltsj = lts[j]
        inv_lts = 1.0 / ltsj
        fj = fiso[j]
        iv = 0
        ia = 0
        ip = 0
        it = 0
        for i in range(n):
            a = act[i, j]
            lmt_i = lmt[i, j]
            l0a, vn, fv, iv = _velocity_terms(vel[j, i], a, l0j, gamma[j], vmax[j], iv, tab_fv)
            rigid = stiff_tendon | (status[j, i] == _NO_BRACKET)
            x = xs[j, i]
            lm, w, inv_lm, inv_w, h_eff = _store_geometry(x, lmt_i, rigid, l0j, hj, h2, ltsj)
            res = _mtu_terms(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt_i, l0j, l0j / l0a, h_eff, ltsj,
                             inv_lts, damping[j], ia, ip, it, tab_fa, tab_fp, tab_ft)
            ia = res[12]
            ip = res[13]
            it = res[14]
            _store_frame(out, j, i, res[:12], rigid, stiff_tendon, lm, w, h_eff, vn, lmt_i, ltsj, l0j,
                         fj)


@numba.njit(parallel=True, **_JIT)
def _store_kernel_vec(act_t, lmt_t, vel, xs, status, stiff_tendon, l0, h, lts, fiso, vmax, damping,
                      gamma, vt_fa, vt_fp, vt_fv, vt_ft, out):
    """:func:`_store_kernel` on vector tables with MTU-major inputs ``act_t, lmt_t`` (m, n).

    The frames of an MTU are independent here, so the frame loop is written without a
    data-dependent branch (both cases of each choice computed, then selected) and the compiler
    runs it on vector registers. Same operations in the same order on every frame: the same bits.
    """
    m, n = act_t.shape
    for j in prange(m):
        l0j = l0[j]
        hj = h[j]
        h2 = hj * hj
        ltsj = lts[j]
        inv_lts = 1.0 / ltsj
        fj = fiso[j]
        gj = gamma[j]
        vmaxj = vmax[j]
        dj = damping[j]
        for i in range(n):
            a = act_t[j, i]
            lmt_i = lmt_t[j, i]
            l0a, vn = _normalised_velocity(vel[j, i], a, l0j, gj, vmaxj)
            fv, _ = vector_table_eval(vt_fv, vn)
            rigid = stiff_tendon | (status[j, i] == _NO_BRACKET)  # no short-circuit branch
            x = xs[j, i]
            lm, w, inv_lm, inv_w, h_eff = _store_geometry(x, lmt_i, rigid, l0j, hj, h2, ltsj)
            terms = _mtu_terms_vec(x, lm, w, inv_lm, inv_w, a, fv, vn, lmt_i, l0j, l0j / l0a, h_eff,
                                   ltsj, inv_lts, dj, vt_fa, vt_fp, vt_ft)
            # unsigned indices: the helper then stores without the negative-index select (which
            # stops the vectoriser)
            _store_frame(out, np.uint64(j), np.uint64(i), terms, rigid, stiff_tendon, lm, w, h_eff,
                         vn, lmt_i, ltsj, l0j, fj)


@numba.njit(cache=True)
def _spline_factor(t):
    """LU factors of the not-a-knot spline system for knots t (shared by every MTU and pass).

    Returns (dx, mult, sup, inv_diag): forward-elimination multipliers, super-diagonal and the
    reciprocal eliminated diagonal of the tridiagonal system for the knot slopes (n >= 4).
    """
    n = t.shape[0]
    dx = np.empty(n - 1)
    for i in range(n - 1):
        dx[i] = t[i + 1] - t[i]
    mult = np.zeros(n)
    sup = np.zeros(n)
    inv_diag = np.zeros(n)
    if n < 4:
        return dx, mult, sup, inv_diag
    diag = dx[1]
    sup[0] = dx[0] + dx[1]
    inv_diag[0] = 1.0 / diag
    for i in range(1, n - 1):
        mult[i] = dx[i] * inv_diag[i - 1]
        diag = 2.0 * (dx[i - 1] + dx[i]) - mult[i] * sup[i - 1]
        sup[i] = dx[i - 1]
        inv_diag[i] = 1.0 / diag
    mult[n - 1] = (dx[n - 3] + dx[n - 2]) * inv_diag[n - 2]
    inv_diag[n - 1] = 1.0 / (dx[n - 3] - mult[n - 1] * sup[n - 2])
    return dx, mult, sup, inv_diag


@numba.njit(parallel=True, **_JIT)
def _spline_slopes_kernel(dx, mult, sup, inv_diag, y, scale, out):
    """First derivative at the knots of the not-a-knot cubic spline through scale[j] * y[j].

    Same system as scipy.interpolate.CubicSpline (bc_type="not-a-knot"): knot slopes k_i with C2
    continuity at interior knots. The not-a-knot end rows are eliminated without pivoting
    (stable for the time grids met here); the factors come from _spline_factor.
    """
    m, n = y.shape
    for j in prange(m):
        sl = np.empty(n - 1)
        for i in range(n - 1):
            sl[i] = scale[j] * (y[j, i + 1] - y[j, i]) / dx[i]
        if n == 2:
            out[j, 0] = sl[0]
            out[j, 1] = sl[0]
            continue
        if n == 3:
            # not-a-knot with three points is the interpolating parabola.
            f2 = (sl[1] - sl[0]) / (dx[0] + dx[1])
            out[j, 0] = sl[0] - f2 * dx[0]
            out[j, 1] = sl[0] + f2 * dx[0]
            out[j, 2] = sl[0] + f2 * (dx[0] + 2.0 * dx[1])
            continue
        # Forward elimination of the right-hand side, stored in out.
        d0 = dx[0] + dx[1]
        out[j, 0] = ((dx[0] + 2.0 * d0) * dx[1] * sl[0] + dx[0] * dx[0] * sl[1]) / d0
        for i in range(1, n - 1):
            out[j, i] = 3.0 * (dx[i] * sl[i - 1] + dx[i - 1] * sl[i]) - mult[i] * out[j, i - 1]
        dn = dx[n - 3] + dx[n - 2]
        out[j, n - 1] = ((dx[n - 2] * dx[n - 2] * sl[n - 3]
                          + (2.0 * dn + dx[n - 2]) * dx[n - 3] * sl[n - 2]) / dn
                         - mult[n - 1] * out[j, n - 2])
        # Back substitution.
        out[j, n - 1] *= inv_diag[n - 1]
        for i in range(n - 2, -1, -1):
            out[j, i] = (out[j, i] - sup[i] * out[j, i + 1]) * inv_diag[i]


# ----------------------------------------------------------------------------------------------
# Public API
# ----------------------------------------------------------------------------------------------
def _check_inputs(time, activation, mtu_length, params):
    if not isinstance(params, MTUParameters):
        raise TypeError("params must be an MTUParameters (use MTUParameters.from_arrays)")
    t = np.ascontiguousarray(time, dtype=np.float64)
    a = np.ascontiguousarray(activation, dtype=np.float64)
    lmt = np.ascontiguousarray(mtu_length, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"time must be 1-D (n_frames,), got shape {t.shape}")
    n = t.size
    m = params.n_mtus
    for arr, label in ((a, "activation"), (lmt, "mtu_length")):
        if arr.shape != (n, m):
            raise ValueError(f"{label} must have shape (n_frames, n_mtus) = ({n}, {m}), got {arr.shape}")
    if n == 0:
        raise ValueError("no frames: time is empty")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"time[{int(np.flatnonzero(~np.isfinite(t))[0])}] is not finite")
    if n > 1 and not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(~(np.diff(t) > 0))[0])
        raise ValueError(f"time must be strictly increasing: time[{k}] = {t[k]!r}, "
                         f"time[{k + 1}] = {t[k + 1]!r}")
    if not (np.all(a >= 0.0) and np.all(a <= 1.0)):  # also False for NaN
        i, j = (int(v) for v in np.argwhere(~((a >= 0.0) & (a <= 1.0)))[0])
        raise ValueError(f"activation[frame {i}, MTU {j}] = {a[i, j]!r} is outside [0, 1]")
    if not (np.all(lmt > 0.0) and np.all(np.isfinite(lmt))):
        i, j = (int(v) for v in np.argwhere(~(np.isfinite(lmt) & (lmt > 0.0)))[0])
        raise ValueError(f"mtu_length[frame {i}, MTU {j}] = {lmt[i, j]!r} must be finite and > 0 (metres)")
    return t, a, lmt


def fibre_velocity_from_history(time, fibre_length):
    """Fibre velocity as the time derivative of a cubic spline through a length history.

    Parameters
    ----------
    time : array_like, shape (n,)
        Strictly increasing times [s].
    fibre_length : array_like, shape (m, n)
        Fibre-length history per MTU (MTU-major) [m].

    Returns
    -------
    ndarray, shape (m, n)
        ``d l_m / dt`` at the frames [m/s]; zeros when there is a single frame.

    Notes
    -----
    The spline is the one of :class:`scipy.interpolate.CubicSpline` with its default not-a-knot
    end conditions (a line for two frames, the parabola for three), differentiated at the knots.
    It is computed by a compiled tridiagonal solve, parallel over MTUs, several times faster than
    building the scipy object; the tests check it against scipy.
    """
    t = np.ascontiguousarray(time, dtype=np.float64)
    y = np.ascontiguousarray(fibre_length, dtype=np.float64)
    if t.ndim != 1 or y.ndim != 2 or y.shape[1] != t.size:
        raise ValueError(f"fibre_length must have shape (n_mtus, {t.size}), got {y.shape}")
    return _velocity(t, y, np.ones(y.shape[0]))


def _velocity(t, x, scale):
    """d(scale[j] * x[j])/dt at the knots of the not-a-knot spline, (m, n)."""
    out = np.zeros_like(x)
    if t.size >= 2:
        _spline_slopes_kernel(*_spline_factor(t), x, np.ascontiguousarray(scale, dtype=np.float64), out)
    return out


def _param_arrays(params):
    return dict(
        l0=np.ascontiguousarray(params.optimal_fibre_length),
        h=np.ascontiguousarray(params.thickness),
        lts=np.ascontiguousarray(params.tendon_slack_length),
        fiso=np.ascontiguousarray(params.effective_max_force),
        vmax=np.ascontiguousarray(params.max_contraction_velocity),
        damping=np.ascontiguousarray(params.damping),
        gamma=np.ascontiguousarray(params.percentage_change),
    )


def _stiff_x(lmt, p):
    """Stiff-tendon normalised fibre lengths, MTU-major (m, n)."""
    n, m = lmt.shape
    x = np.empty((m, n))
    _stiff_x_kernel(lmt, p["h"], p["lts"], p["l0"], x)
    return x


def _flat(curves):
    return list(curves.tables())


def _state(a, lmt, vel, x, status, iters, stiff_tendon, p, curves, n_passes, pass_change=math.nan,
           vel_kernel=None):
    """Evaluate every output at the solved fibre lengths and wrap them as (n, m) arrays.

    ``vel_kernel`` (default ``vel``) is the velocity handed to the force kernel, which divides
    it by ``l0(a) vmax``; ``vel`` is the fibre velocity reported."""
    m, n = x.shape
    out = np.empty((_N_OUT, m, n))
    vel_k = vel if vel_kernel is None else vel_kernel
    common = (x, status, stiff_tendon, p["l0"], p["h"], p["lts"], p["fiso"], p["vmax"], p["damping"],
              p["gamma"])
    vector_tables = curves.vector_tables()
    if vector_tables is not None:
        # MTU-major inputs: the frame loop then reads them contiguously (vector loads)
        _store_kernel_vec(np.ascontiguousarray(a.T), np.ascontiguousarray(lmt.T), vel_k, *common,
                          *vector_tables, out)
    else:
        _store_kernel(a, lmt, vel_k, *common, *_flat(curves), out)
    np.arctan2(p["h"][:, None], out[_PHI], out=out[_PHI])
    arrays = {name: out[k].T for k, name in enumerate(_OUT_NAMES)}
    conv = (status == _OK).T
    return MTUState(**arrays, norm_fibre_length=x.T, fibre_velocity=vel.T, converged=conv,
                    iterations=iters.T,
                    n_failed=int(conv.size - np.count_nonzero(conv)), n_passes=int(n_passes),
                    pass_change=float(pass_change))


def solve_stiff(time, activation, mtu_length, params: MTUParameters, curves: CurveSet | None = None,
                *, velocity_spline: str = "not-a-knot", velocity_normalisation: str = "l0a"
                ) -> MTUState:
    """MTU state with a stiff (inextensible) tendon.

    Parameters
    ----------
    time : array_like, shape (n,)
        Frame times [s], strictly increasing.
    activation : array_like, shape (n, m)
        Muscle activation in [0, 1].
    mtu_length : array_like, shape (n, m)
        MTU length [m].
    params : MTUParameters
        Parameters of the m MTUs.
    curves : CurveSet, optional
        Normalised curves (default :meth:`CurveSet.ceinms_default`).
    velocity_spline : {"not-a-knot", "fmm"}, optional
        Spline through the fibre-length history whose derivative is the fibre velocity:
        scipy's not-a-knot cubic spline (default) or the Forsythe–Malcolm–Moler spline that
        CEINMS 0.9 fits to its fibre-length trace (end slopes from cubics through the four end
        points), which differs from the default only in the first and last few frames.
    velocity_normalisation : {"l0a", "l0"}, optional
        Normalise the fibre velocity by ``l0(a) vmax`` (default, consistent with the
        activation-dependent optimal length of the force–length curve) or by ``l0 vmax`` as
        CEINMS 0.9 does.

    Returns
    -------
    MTUState
        With ``l_m = sqrt(h^2 + (l_mt - l_ts)^2)``, fibre velocity from the spline derivative of
        that history, ``tendon_length = l_ts``, ``tendon_strain = 0``, ``tendon_stiffness = inf``
        and ``mtu_stiffness = muscle_stiffness_mtu``.
    """
    if velocity_spline not in ("not-a-knot", "fmm"):
        raise ValueError(f"velocity_spline must be 'not-a-knot' or 'fmm', got {velocity_spline!r}")
    if velocity_normalisation not in ("l0a", "l0"):
        raise ValueError(f"velocity_normalisation must be 'l0a' or 'l0', got {velocity_normalisation!r}")
    curves = CurveSet.ceinms_default() if curves is None else curves
    t, a, lmt = _check_inputs(time, activation, mtu_length, params)
    p = _param_arrays(params)
    x = _stiff_x(lmt, p)
    if velocity_spline == "fmm" and t.size >= 2:
        vel = np.empty_like(x)
        for j in range(x.shape[0]):
            vel[j] = fmm_coefficients(t, x[j])[0] * p["l0"][j]
    else:
        vel = _velocity(t, x, p["l0"])
    vel_kernel = None
    if velocity_normalisation == "l0":
        # The kernel divides by l0(a) vmax = l0 (gamma (1 - a) + 1) vmax: pre-multiply.
        vel_kernel = vel * (p["gamma"][:, None] * (1.0 - a.T) + 1.0)
    status = np.zeros(x.shape, dtype=np.int8)
    return _state(a, lmt, vel, x, status, np.zeros(x.shape, dtype=np.int16), True, p, curves, 1,
                  vel_kernel=vel_kernel)


def solve_elastic(time, activation, mtu_length, params: MTUParameters, curves: CurveSet | None = None,
                  *, tol: float = 1e-6, max_passes: int = 2, pass_tol: float = 1e-6,
                  max_iter: int = 100, initial_velocity: str = "stiff") -> MTUState:
    """MTU state with an elastic tendon in static equilibrium (CEINMS ``equilibriumElastic``).

    Parameters
    ----------
    time : array_like, shape (n,)
        Frame times [s], strictly increasing.
    activation : array_like, shape (n, m)
        Muscle activation in [0, 1].
    mtu_length : array_like, shape (n, m)
        MTU length [m].
    params : MTUParameters
        Parameters of the m MTUs.
    curves : CurveSet, optional
        Normalised curves (default :meth:`CurveSet.ceinms_default`).
    tol : float, optional
        A frame is accepted when the next Newton step is below ``tol`` in ``l_m / l0`` and the
        force residual is below ``tol * F_iso``.
    max_passes : int, optional
        Maximum number of offline velocity passes (>= 1).
    pass_tol : float, optional
        The passes stop when ``max |Δ(l_m/l0)|`` between two passes is below this.
    max_iter : int, optional
        Iterations per frame before the frame is marked not converged.
    initial_velocity : {"stiff", "zero"}, optional
        Fibre velocity of the first pass: spline derivative of the stiff-tendon fibre-length
        history, or zero.

    Returns
    -------
    MTUState
        ``converged`` is False where ``R`` has no sign change on the bracket (the stiff-tendon
        state is reported there, with the elastic residual of that state) or where ``max_iter``
        was reached (last iterate reported); ``n_failed`` counts them in the last pass.

    Notes
    -----
    Every pass starts each frame from a tangent (continuation) prediction off the previous frame's
    solution, using the changes of MTU length, activation and velocity; frames without a solved
    predecessor start from the stiff-tendon length (first pass) or the previous pass's solution.
    Where the equilibrium is not unique (slack tendon at near-zero force, where the FMM ripple of
    the default tendon curve makes ``R`` wiggle around zero) this keeps the branch continuous in
    time. The result is deterministic (MTUs are independent; no reductions across threads).

    The velocity passes are a fixed-point iteration ``v <- d/dt l_m(v)``. A perturbation of
    angular frequency ``omega`` is multiplied by about ``omega * tau`` per pass, with
    ``tau = (dR/dv) / (dR/dl_m)`` (for the default curves and a compliant tendon, tens of ms), so
    content above a few hertz is *not* contracted and more passes can make things worse. The passes
    therefore stop, and the previous pass is reported, as soon as the change between passes stops
    decreasing; ``n_passes`` and ``pass_change`` say what happened. CEINMS itself runs exactly two
    passes (``max_passes=2``).
    """
    curves = CurveSet.ceinms_default() if curves is None else curves
    if not (tol > 0):
        raise ValueError(f"tol must be > 0, got {tol!r}")
    if int(max_passes) < 1:
        raise ValueError(f"max_passes must be >= 1, got {max_passes!r}")
    if not 1 <= int(max_iter) <= 10_000:
        raise ValueError(f"max_iter must be in 1..10000, got {max_iter!r}")
    if initial_velocity not in ("stiff", "zero"):
        raise ValueError(f"initial_velocity must be 'stiff' or 'zero', got {initial_velocity!r}")
    t, a, lmt = _check_inputs(time, activation, mtu_length, params)
    n, m = a.shape
    p = _param_arrays(params)
    vector_tables = curves.vector_tables()
    groups = max(1, min(m, numba.get_num_threads()))
    # The vector kernel keeps lengths, status and counts in per-thread lane blocks
    # (n_groups, n, width), the scalar one MTU-major (m, n) like the velocity spline.
    # (the smallest group has m // groups MTUs)
    lanes = vector_tables is not None and m // groups >= LANE_MIN_MTUS
    if lanes:
        groups, width = lane_layout(m, groups)
        shape = (groups, n, width)
    else:
        shape = (m, n)
    guess = _stiff_x(lmt, p)
    vel = _velocity(t, guess, p["l0"]) if initial_velocity == "stiff" else np.zeros((m, n))
    factors = _spline_factor(t) if n >= 2 else None
    change = np.zeros(m)
    # Two buffers each for lengths, status and velocity: the current pass and the previous one
    # (kept to fall back to when the passes stop contracting).
    x, x_prev = np.empty(shape), (to_lanes(guess, groups, width) if lanes else guess)
    del guess  # (the lane blocks are a copy: not kept alongside)
    status, status_prev = np.empty(shape, dtype=np.int8), np.zeros(shape, dtype=np.int8)
    iters, iters_prev = np.empty(shape, dtype=np.int16), np.zeros(shape, dtype=np.int16)
    vel_prev = None
    last_change = math.inf
    pass_change = math.nan
    passes = 0
    for passes in range(1, int(max_passes) + 1):
        if lanes:
            _equilibrium_kernel_vec(a, lmt, vel, x_prev, p["l0"], p["h"], p["lts"], p["vmax"],
                                    p["damping"], p["gamma"], float(tol), int(max_iter),
                                    *vector_tables, x, status, change, iters)
        else:
            _equilibrium_kernel(a, lmt, vel, x_prev, p["l0"], p["h"], p["lts"], p["vmax"],
                                p["damping"], p["gamma"], float(tol), int(max_iter), groups,
                                *_flat(curves), x, status, change, iters)
        if passes > 1:
            pass_change = float(change.max())
            if pass_change < pass_tol:
                break
            if pass_change >= last_change:
                # The velocity passes are not contracting (see Notes): keep the previous pass.
                x, status, iters, vel = x_prev, status_prev, iters_prev, vel_prev
                passes -= 1
                pass_change = last_change
                break
            last_change = pass_change
        if passes == int(max_passes):
            break
        # Next pass: velocity from this pass's fibre lengths, started from this solution.
        if vel_prev is None or vel_prev is vel:
            vel_prev = np.empty_like(vel)
        vel_prev, vel = vel, vel_prev
        if factors is not None:
            _spline_slopes_kernel(*factors, from_lanes(x, m) if lanes else x, p["l0"], vel)
        else:
            vel[:] = 0.0
        x_prev, x = x, x_prev
        status_prev, status = status, status_prev
        iters_prev, iters = iters, iters_prev
    # the other pass's buffers are no longer needed (memory: the outputs are allocated next)
    x_prev = status_prev = iters_prev = vel_prev = None
    if lanes:
        x, status, iters = (from_lanes(v, m) for v in (x, status, iters))
    return _state(a, lmt, vel, x, status, iters, False, p, curves, passes, pass_change)
