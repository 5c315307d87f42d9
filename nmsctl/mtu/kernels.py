"""Compiled scalar kernels of the MTU solvers (:mod:`nmsctl.mtu.dynamics` is their API).

The equilibrium kernel (:func:`_equilibrium_kernel`: threads take groups of MTUs, frames run in
order, each frame starting from a continuation prediction off the previous one, with a bracketed
safeguarded Newton solve, :func:`_bracketed`), the output kernel (:func:`_store_kernel`), the
stiff-tendon fibre length (:func:`_stiff_x_kernel`) and the spline slopes of the fibre-length
history (:func:`_spline_slopes_kernel`). Curve pieces are searched from the previous frame's piece
(as FMM's ``seval`` does), a few comparisons per curve evaluation. The helpers shared with the
vector kernels (:mod:`nmsctl.mtu.kernels_vec`) live here too; both families give the same bits.
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange

from nmsctl.mtu.stiffness import (
    projected_fibre_stiffness_scalar,
    series_stiffness_scalar,
    tendon_stiffness_scalar,
)
from nmsctl.mtu.tables import table_eval_both, vector_table_eval

#: Equilibrium bracket in normalised fibre length (CEINMS: Brent on [0.2, 2] l0).
BRACKET_LOW = 0.2
BRACKET_HIGH = 2.0
#: The lower bracket end is kept just above the thickness so that cos(phi) stays > 0.
_THICKNESS_MARGIN = 1.0001

# Row index of each float output of the store kernel's (N_OUT, m, n) buffer; the normalised fibre
# length and the fibre velocity are the solver's own arrays and are not copied.
(_LM, _VN, _PHI, _LT, _EPS, _F, _FA, _FP, _KM, _KMM, _KT, _K, _RES) = range(13)
_N_OUT = 13
_OUT_NAMES = ("fibre_length", "norm_fibre_velocity", "pennation", "tendon_length",
              "tendon_strain", "force", "active_force", "passive_force", "muscle_stiffness",
              "muscle_stiffness_mtu", "tendon_stiffness", "mtu_stiffness", "residual")

# error_model="numpy": a float division by zero gives inf/nan instead of raising (the cases are
# guarded anyway) and spares the per-division checks.
_JIT = dict(cache=True, error_model="numpy")

# Per-frame status of the equilibrium solve.
_OK, _NO_BRACKET, _MAX_ITER = 0, 1, 2


@numba.njit(inline="always", **_JIT)
def _normalised_velocity(v, a, l0, gamma, vmax):
    """l0(a) and the normalised velocity v / (l0(a) vmax) clipped to [-1, 1] (NaN kept), as
    selects (loops over it vectorise).
    """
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
    and the changes of a*fv, k_act = l0/l0(a), v~ and l_mt.
    """
    return x_prev - (t2 * (afv - afv_prev) + t3 * (k_act - k_act_prev) + t4 * (vn - vn_prev)
                     - t5 * (lmt - lmt_prev)) / t1


@numba.njit(inline="always", **_JIT)
def _sensitivities(res, a, fv, x, damping, inv_lts):
    """dR/d(a fv), dR/dk_act, dR/dv~ and -dR/dl_mt at x from the terms ``res`` of
    :func:`_mtu_combine` (dR/dx is ``res[1]``), for the next frame's prediction.
    """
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
    branch: for loops the compiler vectorises). The same bits.
    """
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
    with the piece hints ``hints[slot:slot + 3]`` (updated). The same values either way.
    """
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


@numba.njit(inline="always", **_JIT)
def _store_geometry(x, lmt_i, rigid, l0j, hj, h2, ltsj):
    """lm, w, 1/lm, 1/w and the effective thickness of a solved frame, without a
    data-dependent branch (both cases computed, then selected: loops over it vectorise). It
    returns no bool (lm > 0 is recomputed by the caller): a bool in the returned tuple stopped the
    vectoriser.
    """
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
    (selects only, as :func:`_store_geometry`).
    """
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
    (flat tables with piece hints; :func:`_store_kernel_vec` is the vector version).
    """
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
