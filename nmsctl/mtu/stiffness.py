"""Muscle, tendon and muscle–tendon-unit stiffness (Eqs. 4–5 of the seed chapter).

All functions are pure and vectorised over numpy arrays (SI: N, m, N/m). Each has a scalar
compiled twin (``*_scalar``) with identical arithmetic, used inside the MTU kernels so that the
numbers reported by :mod:`nmsctl.mtu.dynamics` are exactly those of these formulas.

Conventions
-----------
- Fibre stiffness ``K_m = dF_m/dl_m`` along the fibre, with fibre velocity held constant, i.e. the
  slopes of the active (× activation × force–velocity) and passive force–length curves. This is
  Eq. 5 of the chapter (``dF_m/dl~_m``) divided by the optimal fibre length. On the descending limb
  of the active force–length curve ``K_m`` is negative; it is kept as is.
- For the series law the fibre stiffness is projected on the MTU line of action. With pennation
  at constant thickness (``l_m sin(phi) = h``) and ``x = l_m cos(phi)`` the fibre's length along
  the MTU, ``d(F_m cos phi)/dx = K_m cos^2(phi) + F_m sin^2(phi) / l_m``; it equals ``K_m`` at zero
  pennation.
- Tendon stiffness ``K_t = F_iso f_t'(eps) / l_ts``; a stiff (rigid) tendon has ``K_t = inf``.
- Series law (Eq. 4) ``K_MTU = (1/K_m + 1/K_t)^-1``, computed as ``K_m K_t / (K_m + K_t)`` so that
  a zero stiffness on either side gives 0 instead of a division by zero; ``K_t = inf`` gives the
  muscle value; ``K_m + K_t = 0`` (possible only with a negative muscle stiffness, where the static
  equilibrium is at a fold) gives ``+inf``.
"""
from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "fibre_stiffness",
    "projected_fibre_stiffness",
    "tendon_stiffness",
    "series_stiffness",
    "fibre_stiffness_scalar",
    "projected_fibre_stiffness_scalar",
    "tendon_stiffness_scalar",
    "series_stiffness_scalar",
]


def fibre_stiffness(f_iso, activation, dfa_dl, fv, dfp_dl, optimal_length, optimal_length_act):
    """Fibre stiffness along the fibre, ``K_m = dF_m/dl_m`` [N/m] (velocity held constant).

    Parameters
    ----------
    f_iso : array_like
        Effective maximum isometric force ``F_max * strength`` [N].
    activation : array_like
        Activation in [0, 1].
    dfa_dl : array_like
        Slope of the active force–length curve at ``l_m / l0(a)`` (per normalised length).
    fv : array_like
        Force–velocity multiplier.
    dfp_dl : array_like
        Slope of the passive force–length curve at ``l_m / l0``.
    optimal_length : array_like
        Optimal fibre length ``l0`` [m].
    optimal_length_act : array_like
        Activation-dependent optimal fibre length ``l0(a)`` [m] (the active curve's scale).

    Returns
    -------
    ndarray
        ``F_iso * (a * fv * fa'(l/l0a) / l0a + fp'(l/l0) / l0)`` [N/m].
    """
    return np.asarray(f_iso) * (
        np.asarray(activation) * fv * dfa_dl / optimal_length_act + np.asarray(dfp_dl) / optimal_length
    )


def projected_fibre_stiffness(k_fibre, fibre_force, fibre_length, pennation):
    """Fibre stiffness seen along the MTU line, ``d(F_m cos phi)/d(l_m cos phi)`` [N/m].

    Parameters
    ----------
    k_fibre : array_like
        Fibre stiffness along the fibre ``dF_m/dl_m`` [N/m].
    fibre_force : array_like
        Fibre force ``F_m`` [N] (before projection).
    fibre_length : array_like
        Fibre length ``l_m`` [m], > 0.
    pennation : array_like
        Pennation angle [rad], in [0, pi/2).

    Returns
    -------
    ndarray
        ``K_m cos^2(phi) + F_m sin^2(phi) / l_m``; equal to ``K_m`` at ``phi = 0``.

    Notes
    -----
    Derivation: constant thickness ``l_m sin(phi) = h`` gives ``x = l_m cos(phi) = sqrt(l_m^2 - h^2)``,
    ``dx/dl_m = 1/cos(phi)`` and ``d cos(phi)/dl_m = sin^2(phi)/(l_m cos(phi))``; the chain rule on
    ``F_m cos(phi)`` then gives the expression above.
    """
    s = np.sin(pennation)
    c = np.cos(pennation)
    return np.asarray(k_fibre) * c * c + np.asarray(fibre_force) * s * s / np.asarray(fibre_length)


def tendon_stiffness(f_iso, dft_deps, tendon_slack_length):
    """Tendon stiffness ``K_t = F_iso f_t'(eps) / l_ts`` [N/m].

    Parameters
    ----------
    f_iso : array_like
        Effective maximum isometric force [N].
    dft_deps : array_like
        Slope of the normalised tendon force–strain curve at the current strain.
    tendon_slack_length : array_like
        Tendon slack length [m].

    Returns
    -------
    ndarray
    """
    return np.asarray(f_iso) * np.asarray(dft_deps) / np.asarray(tendon_slack_length)


def series_stiffness(k_muscle, k_tendon):
    """Stiffness of two springs in series, ``(1/K_m + 1/K_t)^-1`` (Eq. 4).

    Parameters
    ----------
    k_muscle : array_like
        Muscle stiffness projected on the MTU line [N/m]; may be zero or negative.
    k_tendon : array_like
        Tendon stiffness [N/m]; ``inf`` for a stiff tendon.

    Returns
    -------
    ndarray or float
        ``K_m K_t / (K_m + K_t)``; ``K_m`` when ``K_t = inf`` (and ``K_t`` when ``K_m = inf``);
        0 when either is 0; ``+inf`` when ``K_m + K_t = 0``.

    Examples
    --------
    >>> float(series_stiffness(3000.0, 6000.0))
    2000.0
    """
    km = np.asarray(k_muscle, dtype=np.float64)
    kt = np.asarray(k_tendon, dtype=np.float64)
    km, kt = np.broadcast_arrays(km, kt)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        total = km + kt
        out = km * kt / total
    out = np.where(total == 0.0, np.inf, out)
    out = np.where((km == 0.0) | (kt == 0.0), 0.0, out)
    out = np.where(np.isinf(kt) & ~np.isinf(km), km, out)
    out = np.where(np.isinf(km) & ~np.isinf(kt), kt, out)
    out = np.where(np.isinf(km) & np.isinf(kt), np.inf, out)
    return out if out.ndim else float(out)


@numba.njit(cache=True, inline="always")
def fibre_stiffness_scalar(f_iso, activation, dfa_dl, fv, dfp_dl, optimal_length, optimal_length_act):
    """Scalar compiled :func:`fibre_stiffness`."""
    return f_iso * (activation * fv * dfa_dl / optimal_length_act + dfp_dl / optimal_length)


@numba.njit(cache=True, inline="always")
def projected_fibre_stiffness_scalar(k_fibre, fibre_force, fibre_length, sin_phi, cos_phi):
    """Scalar compiled :func:`projected_fibre_stiffness` (takes sin and cos of the pennation)."""
    return k_fibre * cos_phi * cos_phi + fibre_force * sin_phi * sin_phi / fibre_length


@numba.njit(cache=True, inline="always")
def tendon_stiffness_scalar(f_iso, dft_deps, tendon_slack_length):
    """Scalar compiled :func:`tendon_stiffness`."""
    return f_iso * dft_deps / tendon_slack_length


@numba.njit(cache=True, inline="always", error_model="numpy")
def series_stiffness_scalar(k_muscle, k_tendon):
    """Scalar compiled :func:`series_stiffness` (same special cases).

    Written as selects in reverse order of precedence, not early returns, so that loops over it
    compile to vector code. The division is computed before the selects (also where the total
    is zero), hence numpy's error model: IEEE results instead of ZeroDivisionError.
    """
    total = k_muscle + k_tendon
    k = k_muscle * k_tendon / total
    k = math.inf if total == 0.0 else k
    k = 0.0 if (k_muscle == 0.0) | (k_tendon == 0.0) else k
    inf_m = math.isinf(k_muscle)
    inf_t = math.isinf(k_tendon)
    k = k_tendon if inf_m else k
    k = k_muscle if inf_t else k
    return math.inf if inf_m & inf_t else k
