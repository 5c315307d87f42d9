"""Closed-loop modes: static optimisation, EMG-assisted, hybrid and synergy extrapolation.

Open loop, recorded excitations drive the model. The closed-loop modes adjust (``tracked``
MTUs) or synthesise (``predicted`` MTUs) excitations so that the joint moments follow inverse
dynamics. Per kinematic frame ``k`` the excitations ``x`` of the free MTUs minimise

    J_k(x) = w_M * sum_d (tau_d(x) - tau_ID,d)^2            (moment term, N*m squared)
           + w_E * sum_{j free} x_j^2                        (excitation term)
           + w_T * sum_{j tracked} (x_j - x_EMG,j)^2          (tracking term)

subject to ``lower <= x_j <= upper`` and, for tracked MTUs, ``|x_j - x_EMG,j| <= max_adjustment``.
DOFs without a recorded moment at a frame drop out of the moment term. Nothing is normalised:
like CEINMS the moment term is in N*m squared and excitations are in [0, 1], so ``w_M = 1``
makes a 1 N*m error cost as much as a full unit of excitation.

Relation to CEINMS: its hybrid objective (``MinTorqueTrackEMGs``) is
``alpha * sum (tau - tau_ID)^2 + beta * sum |e - e_EMG| + gamma * sum e^2``, i.e. CEINMS' beta
weights the *tracking* term and gamma the *excitation* term (the issue text has them the other
way round), and its tracking term is a sum of absolute values. We read CEINMS' execution files
with that meaning (alpha -> ``w_M``, beta -> ``w_T``, gamma -> ``w_E``) but use a squared tracking
term, which makes every frame a smooth bound-constrained least-squares problem. CEINMS solves
each frame with simulated annealing (up to 200,000 evaluations); we use Gauss-Newton steps on
the exact structure (below), warm-started from the previous frame.

How Eq. 1's history is handled. Eq. 1 is linear, so the twitch response is the open-loop
response to the recorded excitation plus the response to the adjustment ``delta = x - x_EMG``:
``u = u_open + L(delta)``. ``delta`` is held constant over the EMG samples between two kinematic
frames (zero-order hold, the filter still runs at the EMG rate) and enters the filter after the
electromechanical delay, i.e. ``x`` is the filter input at ``t_k`` (recorded excitation
``x_EMG = e(t_k - d)``). Within frame ``k``, the adjustment filter's state from the previous
frames' solutions gives a free response ``f_k`` and the block's unit response ``g_k``, so
``u_k = u_open,k + f_k + g_k * delta_k`` exactly (affine in the unknowns); after the frame is
solved the state is advanced with the chosen ``delta_k``. Frames are therefore solved in order
(the history couples them); all the model work is done beforehand for every frame at once:
the force of every MTU is tabulated as a function of ``u`` at every frame (activation Eq. 2 and
the Hill model of :mod:`nmsctl.mtu.dynamics` evaluated on a grid of ``u``, vectorised over
frames, MTUs and grid nodes), and the per-frame solver interpolates that table (cubic Hermite,
exact values and slopes at the nodes). With a stiff tendon the force at a frame depends only
on that frame's activation, so the table is the model itself up to interpolation error; with an
elastic tendon the table uses the equilibrium of constant-activation trajectories (fibre
velocity from that history), an approximation. In every case the reported outputs come from
the full forward model run with the solved twitch responses, and the table error is reported.

Synergy extrapolation (as the NMSM Pipeline's muscle-tendon personalisation): the excitations
of predicted MTUs are non-negative combinations ``x_p = H w_p`` of synergy activations ``H``
extracted by NMF from the measured channels; ``w`` is constant over the trial and found by
tracking the moments over all frames at once (the twitch response is linear in ``w``).
:func:`nmsctl.analysis.synergies.nmf` (the analyses' NMF, best of its seeded starts) extracts them.

Shapes: ``(n_frames, n_mtus)``, moment arms ``(n_frames, n_mtus, n_dofs)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from nmsctl import activation as act
from nmsctl import joints
from nmsctl.analysis.synergies import nmf
from nmsctl.errors import InputError, Issue
from nmsctl.mtu.dynamics import MTUParameters, solve_elastic, solve_stiff
from nmsctl.mtu.model_inputs import curve_set, model_parameters, mtu_parameters

MODES = ("openLoop", "staticOptimisation", "emgAssisted", "hybrid", "synergyExtrapolation")


@dataclass
class ClosedLoopProblem:
    """Everything the per-frame solver needs, in arrays (see :func:`build_problem`)."""

    mode: str
    free: np.ndarray              # (n_free,) indices of adjusted or synthesised MTUs
    tracked: np.ndarray           # (n_free,) bool, True for adjusted (tracked) MTUs
    force_table: np.ndarray       # (n, m, G) MTU force at u = linspace(0, 1, G)
    slope_table: np.ndarray       # (n, m, G) dF/du there
    moment_arms: np.ndarray       # (n, m, d)
    target: np.ndarray            # (n, d) recorded moments (NaN: not tracked)
    u_open: np.ndarray            # (n, m) open-loop twitch response at the frames
    x_recorded: np.ndarray        # (n, m) recorded filter input e(t_k - d) (clipped to [0, 1])
    lower: np.ndarray             # (n, n_free)
    upper: np.ndarray             # (n, n_free)
    beta1: np.ndarray             # (m,) Eq. 1 coefficients
    beta2: np.ndarray
    alpha: np.ndarray
    block: np.ndarray             # (n,) EMG samples per frame (zero-order hold of the adjustment)
    weights: tuple                # (w_M, w_E, w_T)


# ---------------------------------------------------------------------------------------------
# force tables


def activation_of(u, shape_factor, activation_model):
    """Eq. 2 (or the piecewise model) of twitch responses ``u`` (..., m), clipped to [0, 1]."""
    f = act.piecewise_activation if activation_model == "piecewise" else act.exponential_activation
    return np.clip(f(u, shape_factor), 0.0, 1.0)


def _solve_mtus(time, a, lmt, params, curves, tendon, tolerance):
    if tendon == "elastic":
        return solve_elastic(time, a, lmt, params, curves, tol=tolerance)
    return solve_stiff(time, a, lmt, params, curves)


def _tiled_parameters(params: dict, reps: int):
    t = lambda k: np.tile(np.asarray(params[k], dtype=float), reps)  # noqa: E731
    return MTUParameters.from_arrays(
        optimal_fibre_length=t("optimal_fibre_length"), pennation_at_optimal=t("pennation_angle"),
        tendon_slack_length=t("tendon_slack_length"), max_isometric_force=t("max_isometric_force"),
        strength_coefficient=t("strength_coefficient"), max_contraction_velocity=t("max_contraction_velocity"),
        damping=t("damping"), percentage_change=t("percentage_change"))


def force_tables(time, mtu_length, params: dict, curves, *, activation_model="exponential", tendon="stiff",
                 tolerance=1e-6, n_nodes=11, step=1e-5):
    """MTU force as a function of the twitch response ``u`` at every frame, on a grid of ``u``.

    Parameters
    ----------
    time : ndarray, shape (n,)
    mtu_length : ndarray, shape (n, m)
    params : dict of ndarray
        :data:`nmsctl.mtu.model_inputs.FORWARD_PARAMETERS`, each (m,).
    curves : CurveSet
    activation_model, tendon : str
    n_nodes : int
        Grid nodes ``u = linspace(0, 1, n_nodes)``.
    step : float
        Finite-difference step in ``u`` for the slopes (one-sided at 0 and 1).

    Returns
    -------
    force, slope : ndarray, shape (n, m, n_nodes)
        ``F(u)`` and ``dF/du`` at the nodes (activation, then the Hill model, per frame).
    """
    n, m = mtu_length.shape
    nodes = np.linspace(0.0, 1.0, n_nodes)
    lo, hi = np.clip(nodes - step, 0, 1), np.clip(nodes + step, 0, 1)
    u_all = np.concatenate([nodes, lo, hi])                       # (3G,)
    a = activation_of(np.repeat(u_all[:, None], m, axis=1), np.asarray(params["shape_factor"], float),
                      activation_model)                            # (3G, m)
    reps = a.shape[0]
    cols = np.broadcast_to(a.reshape(1, reps * m), (n, reps * m))
    state = _solve_mtus(time, np.ascontiguousarray(cols), np.tile(mtu_length, (1, reps)),
                        _tiled_parameters(params, reps), curves, tendon, tolerance)
    F = np.asarray(state.force).reshape(n, 3, n_nodes, m)
    force = np.moveaxis(F[:, 0], 1, 2)
    slope = np.moveaxis((F[:, 2] - F[:, 1]) / (hi - lo)[None, :, None], 1, 2)
    return np.ascontiguousarray(force), np.ascontiguousarray(slope)


@numba.njit(cache=True)
def _hermite(F, dF, u):
    """Cubic Hermite interpolation of one table row ``F``/``dF`` on linspace(0, 1, G) at ``u``,
    value held outside [0, 1] (slope: the end slope). Returns (value, slope).
    """
    G = F.shape[0]
    h = 1.0 / (G - 1)
    # the forward model clips activation to [0, 1]: so does the table's value; the slope is the
    # inner one so that a variable at u = 0 or 1 (the solver's bounds) can move back inside
    if u <= 0.0:
        return F[0], dF[0]
    if u >= 1.0:
        return F[G - 1], dF[G - 1]
    s = u / h
    i = min(int(s), G - 2)
    t = s - i
    t2 = t * t
    t3 = t2 * t
    v = ((2 * t3 - 3 * t2 + 1) * F[i] + (t3 - 2 * t2 + t) * h * dF[i]
         + (-2 * t3 + 3 * t2) * F[i + 1] + (t3 - t2) * h * dF[i + 1])
    d = ((6 * t2 - 6 * t) * F[i] + (3 * t2 - 4 * t + 1) * h * dF[i]
         + (-6 * t2 + 6 * t) * F[i + 1] + (3 * t2 - 2 * t) * h * dF[i + 1]) / h
    return v, d


@numba.njit(cache=True)
def _hermite_curvature(F, dF, u):
    """Second derivative of :func:`_hermite` at ``u`` (0 outside [0, 1])."""
    G = F.shape[0]
    h = 1.0 / (G - 1)
    if u <= 0.0 or u >= 1.0:
        return 0.0
    s = u / h
    i = min(int(s), G - 2)
    t = s - i
    return ((12 * t - 6) * F[i] + (6 * t - 4) * h * dF[i] + (-12 * t + 6) * F[i + 1]
            + (6 * t - 2) * h * dF[i + 1]) / (h * h)


@numba.njit(cache=True)
def _hermite_many(F, dF, u, out_v, out_d):
    """:func:`_hermite` over rows: F, dF (R, G), u (R,)."""
    for r in range(u.shape[0]):
        v, d = _hermite(F[r], dF[r], u[r])
        out_v[r] = v
        out_d[r] = d


def table_force(force, slope, u):
    """Interpolated force and ``dF/du`` of tables (..., G) at ``u`` (...)."""
    G = force.shape[-1]
    Fr = np.ascontiguousarray(force.reshape(-1, G))
    dr = np.ascontiguousarray(slope.reshape(-1, G))
    ur = np.ascontiguousarray(np.asarray(u, float).reshape(-1))
    v, d = np.empty_like(ur), np.empty_like(ur)
    _hermite_many(Fr, dr, ur, v, d)
    return v.reshape(np.shape(u)), d.reshape(np.shape(u))


# ---------------------------------------------------------------------------------------------
# the per-frame solver


@numba.njit(cache=True)
def _cholesky_solve(A, idx, nf, rhs, L, out):
    """Solve A[idx, idx] y = rhs (first ``nf`` entries) by Cholesky into ``out``; L is scratch.
    Returns False when the submatrix is not positive definite.
    """
    for a in range(nf):
        for b in range(a + 1):
            s = A[idx[a], idx[b]]
            for k in range(b):
                s -= L[a, k] * L[b, k]
            if a == b:
                if s <= 0.0:
                    return False
                L[a, a] = math.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    for a in range(nf):
        s = rhs[a]
        for k in range(a):
            s -= L[a, k] * out[k]
        out[a] = s / L[a, a]
    for a in range(nf - 1, -1, -1):
        s = out[a]
        for k in range(a + 1, nf):
            s -= L[k, a] * out[k]
        out[a] = s / L[a, a]
    return True


@numba.njit(cache=True)
def _release_bounds(g, x, lo, hi, fixed, releases):
    """Active-set release of the box QPs: free the bound constraints whose multipliers are negative.

    The first three times every such bound is freed at once (fast on warm starts), later only the
    most negative one (guarantees termination). Returns the updated release count, or -1 when no
    multiplier is negative (the point is optimal).
    """
    n = x.shape[0]
    worst, w = -1, 0.0
    for i in range(n):
        if fixed[i] and lo[i] < hi[i]:
            lam = g[i] if x[i] <= lo[i] else -g[i]
            if lam < -1e-14 * (1.0 + abs(g[i])) and lam < w:
                worst, w = i, lam
    if worst < 0:
        return -1
    releases += 1
    if releases <= 3:
        for i in range(n):
            if fixed[i] and lo[i] < hi[i]:
                lam = g[i] if x[i] <= lo[i] else -g[i]
                if lam < -1e-14 * (1.0 + abs(g[i])):
                    fixed[i] = False
    else:
        fixed[worst] = False
    return releases


@numba.njit(cache=True)
def _step_to_bounds(x, p, lo, hi, fixed):
    """Take the step ``p`` from ``x`` up to the first bound it meets; that bound becomes fixed."""
    n = x.shape[0]
    t, block = 1.0, -1
    for i in range(n):
        if p[i] > 0.0 and x[i] + p[i] > hi[i]:
            ti = (hi[i] - x[i]) / p[i]
            if ti < t:
                t, block = ti, i
        elif p[i] < 0.0 and x[i] + p[i] < lo[i]:
            ti = (lo[i] - x[i]) / p[i]
            if ti < t:
                t, block = ti, i
    for i in range(n):
        x[i] = min(max(x[i] + t * p[i], lo[i]), hi[i])
    if block >= 0:
        x[block] = hi[block] if p[block] > 0.0 else lo[block]
        fixed[block] = True


@numba.njit(cache=True)
def _box_qp(H, q, lo, hi, x, max_iter):
    """Min 0.5 x'Hx + q'x on lo <= x <= hi (H symmetric positive definite), from feasible ``x``.

    Primal active-set method: Newton step (Cholesky) on the variables not in the working set;
    a step that leaves the box stops at the first bound and adds it to the set; at a subspace
    minimum the bounds with negative multipliers are released (all at once, then one at a time
    if that cycles); done when none is negative. Returns the number of iterations.
    """
    n = x.shape[0]
    fixed = np.zeros(n, dtype=np.bool_)
    g = np.empty(n)
    p = np.zeros(n)
    idx = np.empty(n, dtype=np.int64)
    rhs = np.empty(n)
    sol = np.empty(n)
    L = np.empty((n, n))
    for i in range(n):
        s = q[i]
        for k in range(n):
            s += H[i, k] * x[k]
        g[i] = s
        fixed[i] = (x[i] <= lo[i] and g[i] >= 0.0) or (x[i] >= hi[i] and g[i] <= 0.0) or lo[i] >= hi[i]
    releases = 0
    it = 0
    for it in range(max_iter):
        for i in range(n):
            s = q[i]
            for k in range(n):
                s += H[i, k] * x[k]
            g[i] = s
        nf = 0
        for i in range(n):
            if not fixed[i]:
                idx[nf] = i
                rhs[nf] = -g[i]
                nf += 1
        p[:] = 0.0
        if nf > 0:
            if not _cholesky_solve(H, idx, nf, rhs, L, sol):
                return it
            for a in range(nf):
                p[idx[a]] = sol[a]
        size = 0.0
        xmax = 1.0
        for i in range(n):
            size = max(size, abs(p[i]))
            xmax = max(xmax, abs(x[i]))
        if size <= 1e-14 * xmax:
            # subspace minimum: release bounds with negative multipliers
            releases = _release_bounds(g, x, lo, hi, fixed, releases)
            if releases < 0:
                return it
            continue
        _step_to_bounds(x, p, lo, hi, fixed)
    return it


@numba.njit(cache=True)
def _box_qp_lowrank(D, Jw, q, lo, hi, x, max_iter):
    """:func:`_box_qp` for ``H = diag(D) + Jw' Jw`` (D > 0, Jw of few rows), the structure of
    the per-frame problem: the Newton step on the free set uses the Woodbury identity, a
    (d x d) Cholesky instead of an (n_free x n_free) one. Returns the number of iterations.
    """
    n = x.shape[0]
    d = Jw.shape[0]
    fixed = np.zeros(n, dtype=np.bool_)
    g = np.empty(n)
    p = np.zeros(n)
    z = np.empty(d)
    M = np.empty((d, d))
    L = np.empty((d, d))
    idxd = np.arange(d)
    y = np.empty(d)

    def grad():
        for k in range(d):
            s = 0.0
            for i in range(n):
                s += Jw[k, i] * x[i]
            z[k] = s
        for i in range(n):
            s = q[i] + D[i] * x[i]
            for k in range(d):
                s += Jw[k, i] * z[k]
            g[i] = s

    grad()
    for i in range(n):
        fixed[i] = (x[i] <= lo[i] and g[i] >= 0.0) or (x[i] >= hi[i] and g[i] <= 0.0) or lo[i] >= hi[i]
    releases = 0
    it = 0
    for it in range(max_iter):
        grad()
        # p_F = -(D_F + Jw_F' Jw_F)^-1 g_F = -[D^-1 g - D^-1 Jw' (I + Jw D^-1 Jw')^-1 Jw D^-1 g]_F
        for a in range(d):
            s = 0.0
            for i in range(n):
                if not fixed[i]:
                    s += Jw[a, i] * g[i] / D[i]
            z[a] = s
            for b in range(a + 1):
                s = 1.0 if a == b else 0.0
                for i in range(n):
                    if not fixed[i]:
                        s += Jw[a, i] * Jw[b, i] / D[i]
                M[a, b] = s
                M[b, a] = s
        if not _cholesky_solve(M, idxd, d, z, L, y):
            return -1
        size = 0.0
        xmax = 1.0
        for i in range(n):
            if fixed[i]:
                p[i] = 0.0
            else:
                s = g[i]
                for k in range(d):
                    s -= Jw[k, i] * y[k]
                p[i] = -s / D[i]
            size = max(size, abs(p[i]))
            xmax = max(xmax, abs(x[i]))
        if size <= 1e-14 * xmax:
            releases = _release_bounds(g, x, lo, hi, fixed, releases)
            if releases < 0:
                return it
            continue
        _step_to_bounds(x, p, lo, hi, fixed)
    return it


@numba.njit(cache=True)
def _frame_objective(Ft, dFt, arms, free, c, g, xr, x, target_eff, wd, wE, wT, tracked, tau, J):
    """Objective at ``x``; fills model moments ``tau`` (d,) and Jacobian ``J`` (d, nf)."""
    d = arms.shape[1]
    nf = free.shape[0]
    for k in range(d):
        tau[k] = 0.0
    for a in range(nf):
        j = free[a]
        F, dF = _hermite(Ft[j], dFt[j], c[a] + g[a] * (x[a] - xr[a]))
        for k in range(d):
            tau[k] += F * arms[j, k]
            J[k, a] = dF * g[a] * arms[j, k]
    f = 0.0
    for k in range(d):
        f += wd[k] * (tau[k] - target_eff[k]) ** 2
    for a in range(nf):
        f += wE * x[a] ** 2
        if tracked[a]:
            f += wT * (x[a] - xr[a]) ** 2
    return f


@numba.njit(cache=True)
def _filter_responses(i, free, block, b1, b2, alpha, u_open, x_rec, y1, y2, c, g, f2, g2, xr):
    """Free and unit-hold responses of each free MTU's adjustment filter over frame ``i``'s EMG samples.

    Fills ``c`` (response with no new adjustment, plus the open-loop twitch response), ``g`` (response
    to a unit hold), ``f2`` and ``g2`` (the same one sample earlier) and ``xr`` (the recorded input).
    """
    for a in range(free.shape[0]):
        j = free[a]
        p1, p2 = y1[a], y2[a]      # free response
        q1, q2 = 0.0, 0.0          # response to a unit hold
        for _smp in range(block[i]):
            p0 = -b1[j] * p1 - b2[j] * p2
            q0 = alpha[j] - b1[j] * q1 - b2[j] * q2
            p2, p1 = p1, p0
            q2, q1 = q1, q0
        c[a] = u_open[i, j] + p1
        g[a] = q1
        f2[a] = p2
        g2[a] = q2
        xr[a] = x_rec[i, j]


@numba.njit(cache=True)
def _target_for_free(Ft, dFt, arms_i, target_i, u_open_i, free, wM, wd, target_eff, out_u_i):
    """The moments the free MTUs must produce: the target minus the fixed MTUs' moments.

    A DOF without a target (NaN) gets weight 0. ``out_u_i`` receives the fixed MTUs' twitch
    responses (NaN at the free ones, filled once they are solved).
    """
    d = arms_i.shape[1]
    m = u_open_i.shape[0]
    for k in range(d):
        if math.isnan(target_i[k]):
            wd[k] = 0.0
            target_eff[k] = 0.0
        else:
            wd[k] = wM
            target_eff[k] = target_i[k]
    for j in range(m):
        out_u_i[j] = u_open_i[j]
    for a in range(free.shape[0]):
        out_u_i[free[a]] = np.nan
    for j in range(m):
        if not math.isnan(out_u_i[j]):
            F, _ = _hermite(Ft[j], dFt[j], u_open_i[j])
            for k in range(d):
                target_eff[k] -= F * arms_i[j, k]


@numba.njit(cache=True)
def _frame_box(lower_i, upper_i, c, g, xr, lo, hi):
    """Bounds on the free inputs at one frame: the user's, narrowed so that u stays in [0, 1].

    A twitch response outside [0, 1] is not physical (and the table is smooth inside); with
    u = c + g (x - x_rec) these are bounds on x.
    """
    for a in range(c.shape[0]):
        lo[a] = lower_i[a]
        hi[a] = upper_i[a]
        if g[a] > 0.0:
            lo[a] = max(lo[a], xr[a] - c[a] / g[a])
            hi[a] = min(hi[a], xr[a] + (1.0 - c[a]) / g[a])
        lo[a] = min(lo[a], upper_i[a])
        hi[a] = max(hi[a], lo[a])


@numba.njit(cache=True)
def _solve_frame(Ft, dFt, arms_i, free, c, g, xr, target_eff, wd, wE, wT, tracked, lo, hi, max_gn, tol, x,
                 work):
    """Minimise one frame's objective over the box [lo, hi], from ``x`` (updated in place).

    Levenberg-Marquardt on a Gauss-Newton model with each MTU's exact (diagonal) force curvature;
    each step is a box-constrained QP. ``work`` holds the scratch arrays. Returns the iterations made.
    """
    tau, J, tau_t, Jt, H, q, Dg, Dm, lin, Jw, zk, xt = work
    d = arms_i.shape[1]
    nf = free.shape[0]
    for a in range(nf):            # warm start: the previous frame's solution
        x[a] = min(max(x[a], lo[a]), hi[a])
    f = _frame_objective(Ft, dFt, arms_i, free, c, g, xr, x, target_eff, wd, wE, wT, tracked, tau, J)
    it = 0
    mu = 0.0
    for it in range(1, max_gn + 1):  # noqa: B007 (it: the iterations made, returned after the loop)
        # Gauss-Newton model (moments linear in x around the current x) plus the exact
        # curvature of each MTU's force, which is diagonal: H = diag(Dg) + Jw'Jw, Jw = sqrt(w) J
        trace = 0.0
        for k in range(d):
            sw = math.sqrt(wd[k])
            for a in range(nf):
                Jw[k, a] = sw * J[k, a]
        for a in range(nf):
            j = free[a]
            s = 0.0
            jj = 0.0
            for k in range(d):
                s += wd[k] * (tau[k] - target_eff[k]) * arms_i[j, k]
                jj += Jw[k, a] * Jw[k, a]
            curv = _hermite_curvature(Ft[j], dFt[j], c[a] + g[a] * (x[a] - xr[a])) * g[a] * g[a]
            reg = wE + (wT if tracked[a] else 0.0)
            # negative curvature is limited so that H stays positive definite
            Dg[a] = max(s * curv, -0.9 * reg) + reg
            trace += Dg[a] + jj
            # gradient of the objective (halved) at x
            gs = 0.0
            for k in range(d):
                gs += wd[k] * J[k, a] * (tau[k] - target_eff[k])
            q[a] = gs + wE * x[a] + (wT * (x[a] - xr[a]) if tracked[a] else 0.0)
        scale = trace / max(nf, 1) + 1e-300
        # Levenberg-Marquardt: minimise q'p + 0.5 p'(H + mu I)p on the box (a QP in xt = x + p),
        # accept when the tabulated objective decreases, else raise mu
        accepted = False
        ft = f
        for _ in range(40):
            dmin = np.inf
            for a in range(nf):
                Dm[a] = Dg[a] + mu + 1e-12 * scale
                dmin = min(dmin, Dm[a])
            for k in range(d):
                s = 0.0
                for a in range(nf):
                    s += Jw[k, a] * x[a]
                zk[k] = s
            for a in range(nf):
                s = Dm[a] * x[a]
                for k in range(d):
                    s += Jw[k, a] * zk[k]
                lin[a] = q[a] - s
                xt[a] = x[a]
            if dmin > 1e-9 * scale:
                _box_qp_lowrank(Dm, Jw, lin, lo, hi, xt, 4 * nf + 10)
            else:  # no excitation weight: the diagonal may vanish, use the dense form
                for a in range(nf):
                    for bb in range(nf):
                        s = 0.0
                        for k in range(d):
                            s += Jw[k, a] * Jw[k, bb]
                        H[a, bb] = s
                    H[a, a] += Dm[a]
                _box_qp(H, lin, lo, hi, xt, 4 * nf + 10)
            ft = _frame_objective(Ft, dFt, arms_i, free, c, g, xr, xt, target_eff, wd, wE, wT, tracked, tau_t, Jt)
            if ft <= f:
                accepted = True
                mu = mu / 4.0 if mu > 1e-8 * scale else 0.0
                break
            mu = max(4.0 * mu, 1e-6 * scale)
        if not accepted:
            break
        change = 0.0
        for a in range(nf):
            change = max(change, abs(xt[a] - x[a]))
            x[a] = xt[a]
        for k in range(d):
            tau[k] = tau_t[k]
            for a in range(nf):
                J[k, a] = Jt[k, a]
        # converged: projected gradient ~ 0 (first-order optimality on the box), or a full
        # undamped step that no longer moves
        pg = 0.0
        for a in range(nf):
            s = wE * x[a] + (wT * (x[a] - xr[a]) if tracked[a] else 0.0)
            for k in range(d):
                s += wd[k] * J[k, a] * (tau[k] - target_eff[k])
            if (x[a] <= lo[a] and s > 0.0) or (x[a] >= hi[a] and s < 0.0):
                s = 0.0
            pg = max(pg, abs(s) * max(hi[a] - lo[a], 1e-12))
        done = pg <= tol * max(ft, 1.0) or change < 1e-12 or f - ft <= 1e-12 * f
        f = ft
        if done:
            break
    return it


@numba.njit(cache=True)
def _solve_frames(tables, filters, problem, weights, max_gn, tol, outs):
    """Solve every frame in order, each warm-started from the previous frame's solution.

    ``tables`` = (force, slope, arms); ``filters`` = (beta1, beta2, alpha, block);
    ``problem`` = (target, u_open, x_recorded, free, tracked, lower, upper); ``weights`` =
    (moment, excitation, tracking); ``outs`` = (x, u, u_free, gain, iterations), filled in place
    (see :func:`solve_frames`).
    """
    force, slope, arms = tables
    b1, b2, alpha, block = filters
    target, u_open, x_rec, free, tracked, lower, upper = problem
    wM, wE, wT = weights
    out_x, out_u, out_free, out_gain, out_iter = outs
    n = force.shape[0]
    d = arms.shape[2]
    nf = free.shape[0]
    y1 = np.zeros(nf)   # adjustment-filter state (response to delta) at the last two EMG samples
    y2 = np.zeros(nf)
    x = np.empty(nf)
    c = np.empty(nf)
    g = np.empty(nf)
    f2 = np.empty(nf)
    g2 = np.empty(nf)
    xr = np.empty(nf)
    lo = np.empty(nf)
    hi = np.empty(nf)
    wd = np.empty(d)
    target_eff = np.empty(d)
    work = (np.empty(d), np.empty((d, nf)), np.empty(d), np.empty((d, nf)), np.empty((nf, nf)), np.empty(nf),
            np.empty(nf), np.empty(nf), np.empty(nf), np.empty((d, nf)), np.empty(d), np.empty(nf))
    for a in range(nf):
        x[a] = min(max(x_rec[0, free[a]], lower[0, a]), upper[0, a])
    for i in range(n):
        _filter_responses(i, free, block, b1, b2, alpha, u_open, x_rec, y1, y2, c, g, f2, g2, xr)
        for a in range(nf):
            out_free[i, a] = c[a]
            out_gain[i, a] = g[a]
        _target_for_free(force[i], slope[i], arms[i], target[i], u_open[i], free, wM, wd, target_eff, out_u[i])
        _frame_box(lower[i], upper[i], c, g, xr, lo, hi)
        out_iter[i] = _solve_frame(force[i], slope[i], arms[i], free, c, g, xr, target_eff, wd, wE, wT, tracked,
                                   lo, hi, max_gn, tol, x, work)
        for a in range(nf):
            delta = x[a] - xr[a]
            out_x[i, a] = x[a]
            out_u[i, free[a]] = c[a] + g[a] * delta
            # advance the adjustment filter with the chosen hold
            y1[a] = c[a] - u_open[i, free[a]] + g[a] * delta
            y2[a] = f2[a] + g2[a] * delta


def frame_blocks(excitation_time, time):
    """EMG samples per kinematic frame: frame k holds its adjustment on samples (i_{k-1}, i_k]
    with ``i_k`` the EMG sample at or just before ``t_k`` (at least one sample per frame).
    """
    pos = np.interp(time, excitation_time, np.arange(excitation_time.shape[0]))
    idx = np.floor(pos + 1e-9).astype(np.int64)
    for k in range(1, idx.shape[0]):
        idx[k] = max(idx[k], idx[k - 1] + 1)
    block = np.empty_like(idx)
    block[1:] = np.diff(idx)
    block[0] = block[1] if idx.shape[0] > 1 else 1
    return block


def solve_frames(problem: ClosedLoopProblem, *, max_iterations=50, tol=1e-6):
    """Solve every frame of ``problem`` in order (compiled; warm-started from the previous frame).

    Returns
    -------
    dict
        ``x`` (n, n_free) solved filter inputs, ``u`` (n, m) twitch responses of all MTUs,
        ``u_free`` and ``gain`` (n, n_free): ``u = u_free + gain * (x - x_recorded)`` at each
        frame given the earlier frames (the exact per-frame map, for cross-checks), ``iterations`` (n,).
    """
    pr = problem
    n, m, _ = pr.force_table.shape
    nf = pr.free.shape[0]
    out = {"x": np.empty((n, nf)), "u": np.empty((n, m)), "u_free": np.empty((n, nf)), "gain": np.empty((n, nf)),
           "iterations": np.zeros(n, dtype=np.int64)}
    wM, wE, wT = (float(w) for w in pr.weights)
    _solve_frames((pr.force_table, pr.slope_table, np.ascontiguousarray(pr.moment_arms)),
                  (pr.beta1, pr.beta2, pr.alpha, pr.block.astype(np.int64)),
                  (pr.target, pr.u_open, pr.x_recorded, pr.free.astype(np.int64), pr.tracked.astype(np.bool_),
                   pr.lower, pr.upper),
                  (wM, wE, wT), int(max_iterations), float(tol),
                  (out["x"], out["u"], out["u_free"], out["gain"], out["iterations"]))
    return out


def frame_objective(problem: ClosedLoopProblem, i, x, u_free, gain):
    """The per-frame objective J_i(x) (tabulated model) given the frame's exact history map
    ``u = u_free + gain * (x - x_recorded)``: a plain function for cross-checks (e.g. scipy).
    """
    pr = problem
    wM, wE, wT = pr.weights
    u = pr.u_open[i].copy()
    u[pr.free] = u_free + gain * (np.asarray(x) - pr.x_recorded[i, pr.free])
    F, _ = table_force(pr.force_table[i], pr.slope_table[i], u)
    tau = F @ pr.moment_arms[i]
    ok = ~np.isnan(pr.target[i])
    xr = pr.x_recorded[i, pr.free]
    return (wM * np.sum((tau[ok] - pr.target[i, ok]) ** 2) + wE * np.sum(np.asarray(x) ** 2)
            + wT * np.sum(((np.asarray(x) - xr) ** 2)[pr.tracked]))


# ---------------------------------------------------------------------------------------------
# NMF and synergy extrapolation


def synergy_weights(H_u, force_table, slope_table, arms, target, u_fixed, predicted, H_frames, *,
                    moment_weight=1.0, excitation_weight=0.0):
    """Non-negative synergy weights of the predicted MTUs that track the moments over all frames.

    Parameters
    ----------
    H_u : ndarray, shape (n_pred, n, k)
        Twitch response (Eq. 1, each predicted MTU's filter and delay) to each synergy activation.
    force_table, slope_table : ndarray, shape (n, m, G)
    arms : ndarray, shape (n, m, d)
    target : ndarray, shape (n, d)
    u_fixed : ndarray, shape (n, m)
        Twitch responses of the other MTUs (the predicted columns are ignored).
    predicted : ndarray of int, shape (n_pred,)
    H_frames : ndarray, shape (n, k)
        Synergy activations at the frames (for the excitation term).

    Returns
    -------
    w : ndarray, shape (n_pred, k)
    """
    from scipy.optimize import least_squares
    n, m, _ = force_table.shape
    n_pred, _, k = H_u.shape
    fixed = np.setdiff1d(np.arange(m), predicted)
    F_fixed, _ = table_force(force_table[:, fixed], slope_table[:, fixed], u_fixed[:, fixed])
    tau_fixed = np.einsum("nm,nmd->nd", F_fixed, arms[:, fixed])
    ok = ~np.isnan(target)
    sM, sE = math.sqrt(moment_weight), math.sqrt(excitation_weight)

    def unpack(w):
        return w.reshape(n_pred, k)

    def residual(w):
        W = unpack(w)
        u = np.einsum("pnk,pk->np", H_u, W)
        F, _ = table_force(force_table[:, predicted], slope_table[:, predicted], u)
        tau = tau_fixed + np.einsum("np,npd->nd", F, arms[:, predicted])
        r = [sM * (tau - np.nan_to_num(target))[ok]]
        if sE:
            r.append(sE * (H_frames @ W.T).ravel())
        return np.concatenate(r)

    def jac(w):
        W = unpack(w)
        u = np.einsum("pnk,pk->np", H_u, W)
        _, dF = table_force(force_table[:, predicted], slope_table[:, predicted], u)
        # d tau_{n,d} / d w_{p,j} = arms[n,p,d] * dF[n,p] * H_u[p,n,j]
        Jt = np.einsum("npd,np,pnj->ndpj", arms[:, predicted], dF, H_u)
        rows = [sM * Jt[ok].reshape(-1, n_pred * k)]
        if sE:
            Je = np.zeros((n, n_pred, n_pred, k))
            for p in range(n_pred):
                Je[:, p, p, :] = H_frames
            rows.append(sE * Je.reshape(n * n_pred, n_pred * k))
        return np.vstack(rows)

    w0 = np.full(n_pred * k, 0.1 / k)
    sol = least_squares(residual, w0, jac=jac, bounds=(0.0, np.inf), method="trf", xtol=1e-10, ftol=1e-10,
                        gtol=1e-10, max_nfev=500)
    return unpack(sol.x)


# ---------------------------------------------------------------------------------------------
# driving a trial


def _recorded_filter_input(inputs, delay_s):
    """``e(t_k - d)`` per MTU at the kinematic frames (excitation clipped to [0, 1])."""
    e = np.clip(inputs.excitation, 0.0, 1.0)
    out = np.empty((inputs.time.shape[0], e.shape[1]))
    for j in range(e.shape[1]):
        out[:, j] = np.interp(inputs.time - delay_s[j], inputs.excitation_time, e[:, j])
    return out


def measured_mtus(excitation):
    """MTUs with a recorded excitation (a mapped column that is not identically zero)."""
    return np.flatnonzero(np.any(np.asarray(excitation) > 0, axis=0))


def resolve_lists(spec, mtu_names, excitation, synthesise=(), held_zero=()):
    """Tracked (adjusted) and predicted (synthesised) MTU indices of a mode specification.

    Defaults: staticOptimisation — every MTU predicted; emgAssisted — every MTU with a
    recorded excitation tracked, the others predicted; hybrid and synergyExtrapolation — MTUs
    without a recorded excitation predicted (hybrid: none tracked). Explicit lists win, except
    that the MTUs in ``synthesise`` (those without an EMG channel, under
    ``<unmappedMTUs policy="synthesise">``) are always predicted: they have nothing to track; and
    that the MTUs in ``held_zero`` (``policy="zero"``) are neither tracked nor predicted unless an
    explicit list names them: their excitation stays zero.
    """
    index = {n: i for i, n in enumerate(mtu_names)}
    measured = set(measured_mtus(excitation).tolist())
    allm = list(range(len(mtu_names)))
    # the lists are sets: a name given twice is one MTU (the setup readers refuse it, see
    # nmsctl.check.unique_names); a repeated index would solve the MTU twice over
    zero = {index[n] for n in held_zero if n in index}
    if spec.predicted is not None:
        predicted = list(dict.fromkeys(index[n] for n in spec.predicted if n in index))
        predicted += [index[n] for n in synthesise if n in index and index[n] not in predicted]
    elif spec.kind == "staticOptimisation":
        predicted = [j for j in allm if j not in zero]
    else:
        predicted = [j for j in allm if j not in measured and j not in zero]
    if spec.tracked is not None:
        tracked = list(dict.fromkeys(index[n] for n in spec.tracked if n in index and index[n] not in predicted))
    elif spec.kind == "emgAssisted":
        tracked = [j for j in allm if j in measured and j not in predicted]
    else:
        tracked = []
    return np.array(sorted(tracked), dtype=np.int64), np.array(sorted(predicted), dtype=np.int64)


def _shift(values, time, delay_s):
    """``values(t + d)`` per column on ``time`` (zero beyond the end: not determined by the trial)."""
    out = np.empty_like(values)
    for j in range(values.shape[1]):
        out[:, j] = np.interp(time + delay_s[j], time, values[:, j], right=0.0)
    return out


def run_closed_loop(inputs, model, spec, open_loop: dict, *, tendon="stiff", activation_model="exponential",
                    tolerance=1e-6, n_nodes=11):
    """Run a closed-loop mode on one trial and return the arrays of :func:`nmsctl.pipeline.simulate`
    recomputed with the closed-loop excitations, plus the closed-loop outputs.

    Parameters
    ----------
    inputs : TrialInputs
    model : Model
    spec : ModeSpec
        ``kind`` in :data:`MODES` (not ``openLoop``), weights, lists, bounds.
    open_loop : dict
        The open-loop arrays of :func:`nmsctl.pipeline.simulate` (kept as ``open_loop_*``).

    Returns
    -------
    dict of ndarray
        Every key of ``open_loop`` (activation, forces, moments... now closed loop) and
        ``closed_loop_excitation`` (n, m) excitations after adjustment/synthesis, in the time of
        the recorded ones (recorded where the MTU is not free); ``excitation_adjustment``
        (closed loop − recorded); ``open_loop_activation``; ``objective_excitation_terms``,
        ``objective_tracking_terms`` (n, m) and ``objective_moment_terms`` (n, d) per frame;
        ``open_loop_moments``, ``tracking_error`` (n, d) (closed-loop moment − recorded);
        ``table_error`` (n, d) tabulated − full-model moments; ``solver_iterations`` (n, 1) is
        left out of the tables (HDF5 only); ``free_mtus`` (m,) 0 fixed, 1 adjusted, 2 synthesised.
    """
    names = inputs.mtu_names
    params = model_parameters(model, names)
    curves = curve_set(model)
    fs = 1.0 / np.median(np.diff(inputs.excitation_time))
    delay_s = params["em_delay"]
    def fail(message):
        raise InputError(Issue(spec.source, spec.line, "mode", f"trial '{inputs.name}': {message}"))

    if inputs.recorded_moments is None or np.all(np.isnan(inputs.recorded_moments)):
        fail(f"mode '{spec.kind}' tracks inverse-dynamics moments; give the trial <jointMoments file=.../>")
    target = inputs.recorded_moments
    positions = np.interp(inputs.time, inputs.excitation_time, np.arange(inputs.excitation_time.shape[0]))
    u_open = act.twitch_response_at(inputs.excitation, params["c1"], params["c2"], delay_s * fs, positions)[0]
    force, slope = force_tables(inputs.time, inputs.mtu_length, params, curves, activation_model=activation_model,
                                tendon=tendon, tolerance=tolerance, n_nodes=n_nodes)
    tracked, predicted = resolve_lists(spec, names, inputs.excitation, getattr(inputs, "synthesise", ()),
                                       getattr(inputs, "held_zero", ()))
    x_rec = _recorded_filter_input(inputs, delay_s)
    n, m = inputs.mtu_length.shape
    wM, wE, wT = spec.moment_weight, spec.excitation_weight, spec.tracking_weight
    kind_code = np.zeros(m)
    kind_code[tracked] = 1
    kind_code[predicted] = 2
    e_rec = np.clip(open_loop["excitation"], 0.0, 1.0)
    extra = {}
    if spec.kind == "synergyExtrapolation":
        measured = np.setdiff1d(measured_mtus(inputs.excitation), predicted)
        if measured.size == 0 or predicted.size == 0:
            held = list(getattr(inputs, "held_zero", ()))
            why = (f" (held at zero by <unmappedMTUs policy=\"zero\">: {', '.join(held)}; policy=\"synthesise\" "
                   "predicts them)") if held and predicted.size == 0 else ""
            fail("synergy extrapolation needs MTUs with recorded excitations and MTUs to predict "
                 f"({measured.size} measured, {predicted.size} predicted{why}); list them in <predictedMTUs>")
        E = np.clip(inputs.excitation[:, measured], 0.0, 1.0)
        _, first = np.unique(np.round(E, 12), axis=1, return_index=True)
        channels = E[:, np.sort(first)]   # one column per distinct recorded channel
        k = min(spec.synergies, channels.shape[1])
        _, H, vaf = nmf(channels.T, k, seed=0)  # the analyses' NMF: (channels, frames) = W H
        Hs = np.ascontiguousarray(H.T)       # synergy activations, (n_samples, k)
        H_u = np.stack([act.twitch_response_at(Hs, np.full(k, params["c1"][p]), np.full(k, params["c2"][p]),
                                               np.full(k, delay_s[p] * fs), positions, clip=False)[0]
                        for p in predicted])
        H_frames = np.column_stack([np.interp(inputs.time, inputs.excitation_time, Hs[:, j]) for j in range(k)])
        w = synergy_weights(H_u, force, slope, inputs.moment_arms, target, u_open, predicted, H_frames,
                            moment_weight=wM, excitation_weight=wE)
        u = u_open.copy()
        u[:, predicted] = np.einsum("pnk,pk->np", H_u, w)
        x_cl = e_rec.copy()
        x_cl[:, predicted] = H_frames @ w.T
        extra["synergy_weights"] = w
        extra["synergy_vaf"] = np.array([vaf])
        free = predicted
        x_free_input = x_cl[:, free]
        iterations = np.zeros((n, 1))
    else:
        free = np.concatenate([tracked, predicted])
        is_tracked = np.zeros(free.shape[0], dtype=bool)
        is_tracked[:tracked.shape[0]] = True
        order = np.argsort(free)
        free, is_tracked = free[order], is_tracked[order]
        lo = np.full((n, free.shape[0]), spec.lower)
        hi = np.full((n, free.shape[0]), spec.upper)
        if spec.max_adjustment is not None:
            xr = x_rec[:, free]
            lo = np.where(is_tracked, np.maximum(lo, xr - spec.max_adjustment), lo)
            hi = np.where(is_tracked, np.minimum(hi, xr + spec.max_adjustment), hi)
        hi = np.maximum(hi, lo)
        al, b1, b2 = act.filter_coefficients(params["c1"], params["c2"])
        problem = ClosedLoopProblem(
            mode=spec.kind, free=free, tracked=is_tracked, force_table=force, slope_table=slope,
            moment_arms=inputs.moment_arms, target=np.ascontiguousarray(target, dtype=float), u_open=u_open,
            x_recorded=x_rec, lower=np.ascontiguousarray(lo), upper=np.ascontiguousarray(hi),
            beta1=np.asarray(b1, float), beta2=np.asarray(b2, float), alpha=np.asarray(al, float),
            block=frame_blocks(inputs.excitation_time, inputs.time), weights=(wM, wE, wT))
        sol = solve_frames(problem)
        u = sol["u"]
        x_free_input = sol["x"]
        x_cl = e_rec.copy()
        delta = _shift(sol["x"] - x_rec[:, free], inputs.time, delay_s[free])
        x_cl[:, free] = np.clip(e_rec[:, free] + delta, 0.0, None)
        iterations = sol["iterations"][:, None].astype(float)
        extra["_problem"] = problem
        extra["_solution"] = sol
    # full forward model with the solved twitch responses
    a = activation_of(u, np.asarray(params["shape_factor"], float), activation_model)
    state = _solve_mtus(inputs.time, a, inputs.mtu_length, mtu_parameters(model, names), curves, tendon, tolerance)
    out = dict(open_loop)
    out["open_loop_activation"] = open_loop["activation"]
    out["open_loop_moments"] = open_loop["joint_moments"]
    out["neural_activation"] = u
    out["activation"] = a
    for f in ("fibre_length", "norm_fibre_length", "fibre_velocity", "norm_fibre_velocity", "pennation",
              "tendon_length", "tendon_strain", "force", "active_force", "passive_force", "muscle_stiffness",
              "tendon_stiffness", "mtu_stiffness", "converged"):
        if f in open_loop:
            out[f] = np.ascontiguousarray(getattr(state, f))
    out["joint_moments"] = np.einsum("nm,nmd->nd", out["force"], inputs.moment_arms)
    darms = inputs.dmoment_arms if inputs.dmoment_arms is not None else np.zeros_like(inputs.moment_arms)
    out["joint_stiffness"] = joints.joint_stiffness(out["mtu_stiffness"], inputs.moment_arms, darms, out["force"])
    out["coactivation_index"] = joints.coactivation_index(a, inputs.moment_arms, out["force"])
    out["n_failed"] = np.array(state.n_failed)
    out["closed_loop_excitation"] = x_cl
    out["excitation_adjustment"] = x_cl - e_rec
    Ftab, _ = table_force(force, slope, u)
    out["table_error"] = np.einsum("nm,nmd->nd", Ftab, inputs.moment_arms) - out["joint_moments"]
    out["tracking_error"] = out["joint_moments"] - target
    out["objective_moment_terms"] = wM * out["tracking_error"] ** 2
    eterm = np.zeros((n, m))
    tterm = np.zeros((n, m))
    eterm[:, free] = wE * x_free_input ** 2
    if spec.kind != "synergyExtrapolation" and tracked.size:   # free and tracked are both sorted
        tterm[:, tracked] = wT * (x_free_input[:, np.isin(free, tracked)] - x_rec[:, tracked]) ** 2
    out["objective_excitation_terms"] = eterm
    out["objective_tracking_terms"] = tterm
    out["closed_loop_role"] = kind_code
    out["solver_iterations"] = iterations
    out.update(extra)
    return out
