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

- scalar kernels (:mod:`nmsctl.mtu.kernels`: ``_equilibrium_kernel``, ``_store_kernel``): curve pieces searched from the
  previous frame's piece (as FMM's ``seval`` does), a few comparisons per curve evaluation;
- vector kernels (:mod:`nmsctl.mtu.kernels_vec`; ``_equilibrium_kernel_vec``: a thread's MTUs as vector lanes, used when every
  thread gets at least :data:`LANE_MIN_MTUS`; ``_store_kernel_vec``: an MTU's frames as lanes),
  on branch-free :func:`~nmsctl.mtu.tables.vector_table` lookups, written without
  data-dependent branches so that the compiler vectorises them (see the comments there for what
  stops it). A curve set with a curve that has no vector table uses the scalar kernels.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from nmsctl.mtu.curves import CurveSet
from nmsctl.mtu.fmm import fmm_coefficients
from nmsctl.mtu.kernels import (
    _N_OUT,
    _OK,
    _OUT_NAMES,
    _PHI,
    BRACKET_HIGH,
    BRACKET_LOW,
    _equilibrium_kernel,
    _spline_factor,
    _spline_slopes_kernel,
    _stiff_x_kernel,
    _store_kernel,
)
from nmsctl.mtu.kernels_vec import (
    LANE_MIN_MTUS,
    _equilibrium_kernel_vec,
    _store_kernel_vec,
    from_lanes,
    lane_layout,
    to_lanes,
)
from nmsctl.mtu.parameters import MTUParameters, MTUState

__all__ = ["MTUParameters", "MTUState", "solve_stiff", "solve_elastic", "fibre_velocity_from_history",
           "BRACKET_LOW", "BRACKET_HIGH"]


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
    it by ``l0(a) vmax``; ``vel`` is the fibre velocity reported.
    """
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
