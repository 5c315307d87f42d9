"""Neural activation: the twitch filter (Eq. 1) and the excitation–activation non-linearities.

The chain is ``excitation x(t) → twitch response u(t) → activation a(t)``:

* :func:`twitch_response` is the critically damped (or over-damped) second-order recursive
  filter of Lloyd & Besier (2003), Eq. 1 of the seed chapter, with an electromechanical delay;
* :func:`exponential_activation` is Eq. 2; :func:`piecewise_activation` is the one-parameter
  model of Manal & Buchanan (2003) (CEINMS' ``piecewise`` activation);
* :func:`activation` composes the two for the common case.

Shapes: time runs along axis 0 of an excitation ``(n_frames, n_mtus)``; per-MTU parameters have
shape ``(n_mtus,)`` and may carry leading axes for parameter sets ``(..., n_mtus)`` (calibration
evaluates many sets at once); outputs then get the same leading axes, ``(..., n_frames, n_mtus)``.
Everything is dimensionless except ``fs`` (Hz) and delays (samples or seconds, as named).
"""
from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "filter_coefficients",
    "twitch_response",
    "twitch_response_at",
    "twitch_response_ceinms09",
    "exponential_activation",
    "piecewise_activation",
    "piecewise_coefficients",
    "piecewise_equivalent",
    "activation",
]

# Manal & Buchanan (2003): the bend point moves along the line perpendicular to the identity
# through (0.3085, 0.3085); 0.7071 = cos(pi/4).
_PW_CENTRE = 0.3085
_PW_SLOPE = 0.7071
_PW_A_MAX = 0.12
# Below this |A| the non-linear forms are numerically the identity (error < 1e-8).
_LINEAR_TOL = 1e-8


def _fmt_index(idx: tuple) -> str:
    return "[" + ", ".join(str(int(i)) for i in idx) + "]" if idx else ""


def _check_range(name, values, lo=None, hi=None, *, lo_closed=False, hi_closed=False):
    """Raise ValueError unless every element of ``values`` is finite and inside the range.

    The message names the parameter, the first offending index and value and the allowed range,
    e.g. ``"c1[2] = 0.1 is outside the allowed range -1 < c1 < 0"``.
    """
    arr = np.asarray(values, dtype=float)
    ok = np.isfinite(arr)
    if lo is not None:
        ok &= (arr >= lo) if lo_closed else (arr > lo)
    if hi is not None:
        ok &= (arr <= hi) if hi_closed else (arr < hi)
    if ok.all():
        return arr
    bad = np.argwhere(~ok)
    idx = tuple(bad[0])
    parts = []
    if lo is not None:
        parts.append(f"{lo:g} {'<=' if lo_closed else '<'} ")
    parts.append(name)
    if hi is not None:
        parts.append(f" {'<=' if hi_closed else '<'} {hi:g}")
    more = f" ({len(bad)} values rejected; first shown)" if len(bad) > 1 else ""
    where = f"{name}{_fmt_index(idx)} = {float(arr[idx])!r}"
    if lo is None and hi is None:
        raise ValueError(f"{where} is not finite{more}")
    raise ValueError(f"{where} is outside the allowed range {''.join(parts)}{more}")


def _excitation_matrix(excitation, clip: bool) -> np.ndarray:
    """Excitations as a checked float array (n_frames, n_mtus), clipped to [0, 1] when ``clip``."""
    x = np.asarray(excitation, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"excitation must have shape (n_frames, n_mtus); got shape {x.shape}")
    _check_range("excitation", x)
    return np.clip(x, 0.0, 1.0) if clip else x


def filter_coefficients(c1, c2):
    """Coefficients of the twitch filter (Eq. 1) from the two pole parameters.

    Parameters
    ----------
    c1, c2 : array_like
        Pole parameters, broadcastable against each other, each in the open interval (-1, 0).
        The filter poles are at ``-c1`` and ``-c2`` (inside (0, 1)), so the impulse response is
        positive and decays; ``c1 == c2`` is the critically damped case.

    Returns
    -------
    alpha, beta1, beta2 : ndarray
        ``beta1 = c1 + c2``, ``beta2 = c1 * c2`` and ``alpha = 1 + beta1 + beta2``, the value
        that gives unit DC gain for the recursion ``u(t) = alpha x(t-d) - beta1 u(t-1) -
        beta2 u(t-2)``. (The chapter prints the constraint as ``alpha - beta1 - beta2 = 1``;
        with the minus signs of Eq. 1 unit gain requires ``alpha = 1 + beta1 + beta2``, which
        is also what CEINMS computes.)

    Raises
    ------
    ValueError
        If any ``c1`` or ``c2`` is not finite or outside (-1, 0).
    """
    c1 = _check_range("c1", c1, -1.0, 0.0)
    c2 = _check_range("c2", c2, -1.0, 0.0)
    beta1 = c1 + c2
    beta2 = c1 * c2
    alpha = 1.0 + beta1 + beta2
    return alpha, beta1, beta2


def _delayed(x: np.ndarray, delay: np.ndarray) -> np.ndarray:
    """``x(t - d)`` for every (set, MTU) pair: x (n, m), delay (K, m) → (K*m, n), time last.

    Fractional delays interpolate linearly between neighbouring samples; samples before the
    start of the record take the value ``x(0)`` (the signal is held constant into the past).
    """
    n, m = x.shape
    n_sets = delay.shape[0]
    k = np.floor(delay).astype(np.int64)
    frac = delay - k
    # Hold x(0) into the past, then every delayed column is a slice of the padded record.
    pad = int(k.max()) + 1 if k.size else 1
    xp = np.concatenate([np.repeat(x[:1], pad, axis=0), x], axis=0).T.copy()  # (m, pad+n)
    out = np.empty((n_sets * m, n))
    for s in range(n_sets):
        for j in range(m):
            kk, ff = k[s, j], frac[s, j]
            row = s * m + j
            start = pad - kk
            if ff == 0.0:
                out[row] = xp[j, start:start + n]
            else:
                # x(t - k - f) = (1 - f) x(t - k) + f x(t - k - 1)
                out[row] = ((1.0 - ff) * xp[j, start:start + n]
                            + ff * xp[j, start - 1:start - 1 + n])
    return out


def twitch_response(excitation, c1, c2, delay, *, clip=True, initial="steady"):
    """Twitch response ``u(t)`` of Eq. 1 for every MTU.

    ``u(t) = alpha x(t - d) - beta1 u(t - 1) - beta2 u(t - 2)`` with the coefficients of
    :func:`filter_coefficients` (unit DC gain: a constant excitation ``x`` gives ``u -> x``).

    Parameters
    ----------
    excitation : array_like, shape (n_frames, n_mtus)
        Excitation ``x`` (dimensionless, nominally 0–1) sampled at the filter rate (the EMG
        rate in CEINMS). Must be finite.
    c1, c2 : array_like, shape (..., n_mtus)
        Pole parameters in (-1, 0) per MTU; scalars broadcast to all MTUs. Leading axes are
        parameter sets.
    delay : array_like, shape (..., n_mtus)
        Electromechanical delay ``d`` in samples (float, >= 0). Fractional delays interpolate
        linearly between samples; samples before the start of the record take ``x(0)``.
    clip : bool, optional
        Clip the excitation to [0, 1] before filtering, as CEINMS does (default True).
    initial : {"steady", "zero"}, optional
        Filter state before the first sample. ``"steady"`` (default): the filter is at rest at
        the first delayed input, ``u(-1) = u(-2) = x(0)``, so a trial that was cropped out of
        a longer recording has no start-up transient. ``"zero"``: ``u(-1) = u(-2) = 0``, as in
        CEINMS, so ``u`` rises from zero over the first tens of milliseconds.

    Returns
    -------
    u : ndarray, shape (..., n_frames, n_mtus)
        Twitch response; the leading axes are those of the broadcast parameters.

    Raises
    ------
    ValueError
        On a non-2-D or non-finite excitation, parameters that do not broadcast to
        ``(..., n_mtus)``, ``c1``/``c2`` outside (-1, 0), a negative delay, or an unknown
        ``initial``.

    Notes
    -----
    With ``-1 < c1, c2 < 0`` the poles ``-c1, -c2`` are real and in (0, 1), so the impulse
    response is non-negative and an excitation in [0, 1] gives ``u`` in [0, 1]. The recursion
    runs in :func:`scipy.signal.lfilter`; columns sharing the same ``(c1, c2)`` are filtered in
    one call.
    """
    if initial not in ("steady", "zero"):
        raise ValueError(f"initial = {initial!r} is not one of 'steady', 'zero'")
    x = np.asarray(excitation, dtype=float)
    if x.ndim != 2:
        raise ValueError(
            f"excitation must have shape (n_frames, n_mtus); got shape {x.shape}"
        )
    n, m = x.shape
    _check_range("excitation", x)
    if clip:
        x = np.clip(x, 0.0, 1.0)
    c1 = np.asarray(c1, dtype=float)
    c2 = np.asarray(c2, dtype=float)
    delay = np.asarray(delay, dtype=float)
    try:
        shape = np.broadcast_shapes(c1.shape, c2.shape, delay.shape, (m,))
    except ValueError:
        raise ValueError(
            f"c1 {c1.shape}, c2 {c2.shape} and delay {delay.shape} must broadcast to "
            f"(..., n_mtus) with n_mtus = {m}"
        ) from None
    if shape[-1] != m:
        raise ValueError(
            f"c1, c2 and delay broadcast to shape {shape}; the last axis must be n_mtus = {m}"
        )
    filter_coefficients(c1, c2)  # validates the ranges
    _check_range("delay", delay, 0.0, None, lo_closed=True)

    lead = shape[:-1]
    c1f = np.broadcast_to(c1, shape).reshape(-1, m)
    c2f = np.broadcast_to(c2, shape).reshape(-1, m)
    n_sets = c1f.shape[0]
    if n == 0:
        return np.zeros(lead + (0, m))
    # Time on the last axis keeps every filtered series contiguous in memory.
    xd = _delayed(x, np.broadcast_to(delay, shape).reshape(-1, m))  # (K*m, n)

    # scipy.signal is imported here, not at module level: it alone costs ~0.5 s of start-up
    # (`nmsctl run --check` never filters).
    from scipy.signal import lfilter

    # Batch the columns that share a filter: one lfilter call per distinct (c1, c2).
    pairs = np.stack([c1f.reshape(-1), c2f.reshape(-1)], axis=1)
    uniq, inverse = np.unique(pairs, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    u = np.empty_like(xd)
    for g, (g1, g2) in enumerate(uniq):
        cols = np.flatnonzero(inverse == g)
        b1, b2 = g1 + g2, g1 * g2
        b = np.array([1.0 + b1 + b2])
        a = np.array([1.0, b1, b2])
        block = xd[cols]
        if initial == "steady":
            # lfilter's (transposed direct form II) state at rest at y = x = x0 with unit
            # gain: z0 = -(b1 + b2) x0, z1 = -b2 x0 (closed form of lfilter_zi * x0).
            zi = block[:, :1] * np.array([-(b1 + b2), -b2])[None, :]
            u[cols] = lfilter(b, a, block, axis=-1, zi=zi)[0]
        else:
            u[cols] = lfilter(b, a, block, axis=-1)
    u = u.reshape(n_sets, m, n).transpose(0, 2, 1)
    return np.ascontiguousarray(u).reshape(lead + (n, m))


@numba.njit(parallel=True, cache=True)
def _twitch_at_kernel(x, c1, c2, delay, positions, out):
    """Eq. 1 for every (set, MTU) column, sampled at fractional sample positions minus delay.

    x (n, m) clipped excitation; c1, c2, delay (K, m); positions (n_out,); out (K, n_out, m).
    The filter starts at rest at x(0) and the record is held at x(0) into the past, so the
    delayed response is the undelayed one read ``delay`` samples earlier (the filter is LTI).
    """
    n, m = x.shape
    n_sets = c1.shape[0]
    n_out = positions.shape[0]
    for col in numba.prange(n_sets * m):
        s = col // m
        j = col % m
        b1 = c1[s, j] + c2[s, j]
        b2 = c1[s, j] * c2[s, j]
        alpha = 1.0 + b1 + b2
        u = np.empty(n)
        u1 = x[0, j]
        u2 = x[0, j]
        for i in range(n):
            u0 = alpha * x[i, j] - b1 * u1 - b2 * u2
            u[i] = u0
            u2 = u1
            u1 = u0
        d = delay[s, j]
        for i in range(n_out):
            q = positions[i] - d
            if q < 0.0:
                out[s, i, j] = x[0, j]  # before the record: at rest at x(0)
                continue
            k = int(q)
            if k >= n - 1:
                out[s, i, j] = u[n - 1]
            else:
                f = q - k
                out[s, i, j] = (1.0 - f) * u[k] + f * u[k + 1]


def twitch_response_at(excitation, c1, c2, delay, positions, *, clip=True):
    """Eq. 1 with delay ``d``, sampled at fractional sample positions (compiled, batched).

    Equivalent to :func:`twitch_response` with ``initial="steady"`` followed by linear
    interpolation of ``u`` at ``positions`` (the filter is linear and time-invariant, so the
    delay can be applied when sampling). Use it when ``u`` is needed at another rate, e.g. at
    the kinematic frames of a trial, and for many parameter sets at once.

    Parameters
    ----------
    excitation : array_like, shape (n_samples, n_mtus)
    c1, c2 : array_like, shape (n_sets, n_mtus) or (n_mtus,)
    delay : array_like, same shape as ``c1``
        Electromechanical delay in samples (>= 0).
    positions : array_like, shape (n_out,)
        Where to sample ``u``, in (fractional) sample indices of ``excitation``.
    clip : bool
        Clip the excitation to [0, 1] first (as CEINMS).

    Returns
    -------
    ndarray, shape (n_sets, n_out, n_mtus)
    """
    x = _excitation_matrix(excitation, clip)
    m = x.shape[1]
    c1 = np.atleast_2d(np.asarray(c1, dtype=float))
    shape = (c1.shape[0], m)
    c1 = np.ascontiguousarray(np.broadcast_to(c1, shape))
    c2 = np.ascontiguousarray(np.broadcast_to(np.asarray(c2, dtype=float), shape))
    delay = np.ascontiguousarray(np.broadcast_to(np.asarray(delay, dtype=float), shape))
    filter_coefficients(c1, c2)
    _check_range("delay", delay, 0.0, None, lo_closed=True)
    positions = np.ascontiguousarray(positions, dtype=float)
    out = np.empty((shape[0], positions.shape[0], m))
    _twitch_at_kernel(np.ascontiguousarray(x), c1, c2, delay, positions, out)
    return out


@numba.njit(parallel=True, cache=True)
def _ceinms09_kernel(x, c1, c2, first, index, out):
    """Eq. 1 updated as CEINMS 0.9's offline evaluation does, for every (set, MTU) column.

    x (n, m) clipped excitation; c1, c2 (K, m); first (K, m): number of samples filtered one
    by one before the first frame; index (K, n_out, m): the sample used at each frame.
    """
    n_sets, n_out, m = out.shape
    for col in numba.prange(n_sets * m):
        s = col // m
        j = col % m
        b1 = c1[s, j] + c2[s, j]
        b2 = c1[s, j] * c2[s, j]
        alpha = 1.0 + b1 + b2
        # Zero state (CEINMS resets the filter after its fibre-length pre-pass).
        u1 = 0.0
        u2 = 0.0
        e1 = 0.0
        e2 = 0.0
        count = 0
        for k in range(first[s, j] + n_out):
            if k < first[s, j]:
                e = x[k, j]
            else:
                e = x[index[s, k - first[s, j], j], j]
            if count == 2:
                # CEINMS' start-up rule: at the third update the past responses are replaced
                # by the mean of the first two excitations.
                u1 = 0.5 * (e1 + e2)
                u2 = u1
            u0 = alpha * e - b1 * u1 - b2 * u2
            if k >= first[s, j]:
                out[s, k - first[s, j], j] = u0
            u2 = u1
            u1 = u0
            e2 = e1
            e1 = e
            count += 1


def twitch_response_ceinms09(excitation, excitation_time, frame_time, c1, c2, delay_s=0.0, *,
                             clip=True, tolerance=1e-4):
    """Twitch response ``u`` at the kinematic frames, updated the way CEINMS 0.9 does offline.

    CEINMS 0.9 (``ModelEvaluationOffline``) does not run Eq. 1 at the excitation rate. After its
    fibre-length pre-pass it resets the filter to zero, then filters every excitation sample one
    by one only until the first kinematic frame; from the first frame on it updates the filter
    once per kinematic frame, with the first excitation sample at or after the frame time, and
    skips the samples in between. The filter therefore runs at the kinematic rate with
    coefficients meant for the excitation rate, which slows muscles with ``c1, c2`` near -1.
    At its third update CEINMS replaces the two past responses by the mean of the first two
    excitations. This function reproduces that scheme exactly (use :func:`twitch_response` or
    :func:`twitch_response_at` for Eq. 1 at the excitation rate, nmsctl's default).

    Parameters
    ----------
    excitation : array_like, shape (n_samples, n_mtus)
        Excitation at ``excitation_time``. Must be finite.
    excitation_time : array_like, shape (n_samples,)
        Sample times [s], increasing.
    frame_time : array_like, shape (n_frames,)
        Kinematic frame times [s], increasing.
    c1, c2 : array_like, shape (n_sets, n_mtus) or (n_mtus,)
        Pole parameters in (-1, 0).
    delay_s : array_like, same shape as ``c1`` or scalar
        Electromechanical delay [s] (>= 0), added to the sample times as CEINMS adds its global
        delay; here it may differ per MTU.
    clip : bool
        Clip the excitation to [0, 1] first (as CEINMS).
    tolerance : float
        Time tolerance [s] of the comparisons (CEINMS' ``TimeCompare``: 1e-4 s).

    Returns
    -------
    ndarray, shape (n_sets, n_frames, n_mtus)

    Raises
    ------
    ValueError
        On shapes that do not match, non-finite or non-increasing times, ``c1``/``c2`` outside
        (-1, 0) or a negative delay.
    """
    x = np.asarray(excitation, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"excitation must have shape (n_samples, n_mtus); got shape {x.shape}")
    _check_range("excitation", x)
    if clip:
        x = np.clip(x, 0.0, 1.0)
    te = _check_range("excitation_time", excitation_time)
    tk = _check_range("frame_time", frame_time)
    if te.ndim != 1 or te.shape[0] != x.shape[0]:
        raise ValueError(f"excitation_time must have shape ({x.shape[0]},); got {te.shape}")
    if tk.ndim != 1:
        raise ValueError(f"frame_time must be 1-D; got shape {tk.shape}")
    if np.any(np.diff(te) <= 0) or np.any(np.diff(tk) <= 0):
        raise ValueError("excitation_time and frame_time must be strictly increasing")
    m = x.shape[1]
    c1 = np.atleast_2d(np.asarray(c1, dtype=float))
    shape = (c1.shape[0], m)
    c1 = np.ascontiguousarray(np.broadcast_to(c1, shape))
    c2 = np.ascontiguousarray(np.broadcast_to(np.asarray(c2, dtype=float), shape))
    delay = np.broadcast_to(np.asarray(delay_s, dtype=float), shape)
    filter_coefficients(c1, c2)
    _check_range("delay_s", delay, 0.0, None, lo_closed=True)
    n = x.shape[0]
    out = np.empty((shape[0], tk.shape[0], m))
    if n == 0 or tk.shape[0] == 0:
        return out
    # Sample i counts as before frame k when t_i + d < t_k - tol (CEINMS' TimeCompare::less);
    # the frame uses the first sample that is not before it (the last one if all are).
    shifted = te[None, None, :] + delay[:, :, None]                  # (K, m, n)
    target = tk[None, None, :] - tolerance                           # (1, 1, n_out)
    index = np.empty((shape[0], tk.shape[0], m), dtype=np.int64)
    first = np.empty(shape, dtype=np.int64)
    for s in range(shape[0]):
        for j in range(m):
            pos = np.searchsorted(shifted[s, j], target[0, 0], side="left")
            index[s, :, j] = np.minimum(pos, n - 1)
            first[s, j] = min(pos[0], n - 1)
    _ceinms09_kernel(np.ascontiguousarray(x), c1, c2, first, index, out)
    return out


def exponential_activation(u, A):
    """Exponential excitation–activation non-linearity, Eq. 2.

    ``a = (exp(A u) - 1) / (exp(A) - 1)``, so ``a(0) = 0`` and ``a(1) = 1``; more negative
    ``A`` bends the curve further above the identity.

    Parameters
    ----------
    u : array_like, shape (..., n_mtus)
        Twitch response (nominally in [0, 1]).
    A : array_like, shape (n_mtus,) or broadcastable against ``u``
        Shape factor in (-3, 0]. ``A = 0`` is the linear limit ``a = u`` (used whenever
        ``|A| < 1e-8``, so there is no division by zero).

    Returns
    -------
    a : ndarray
        Activation, the broadcast shape of ``u`` and ``A``.

    Raises
    ------
    ValueError
        If any ``A`` is not finite or outside (-3, 0].
    """
    A = _check_range("A", A, -3.0, 0.0, hi_closed=True)
    u = np.asarray(u, dtype=float)
    linear = np.abs(A) < _LINEAR_TOL
    A_safe = np.where(linear, -1.0, A)
    # expm1 keeps accuracy when A*u is small, where exp(.) - 1 would cancel.
    a = np.expm1(A_safe * u) / np.expm1(A_safe)
    return np.where(linear, u, a)


def piecewise_coefficients(A):
    """Coefficients of the Manal & Buchanan (2003) piecewise activation for shape factors ``A``.

    Parameters
    ----------
    A : array_like
        Shape factor in [0, 0.12]; ``A = 0`` is the linear limit.

    Returns
    -------
    x0, d, beta, m, c : ndarray
        Bend point ``x0 = 0.3085 - 0.7071 A``; log part ``a = d ln(beta u + 1)`` for
        ``u < x0``; linear part ``a = m u + c`` for ``u >= x0``. For ``A`` below 1e-8,
        ``d = beta = nan`` and ``m = 1, c = 0`` (use the linear form everywhere).

    Raises
    ------
    ValueError
        If any ``A`` is not finite or outside [0, 0.12].

    Notes
    -----
    Derivation. With the bend point ``(x0, y0)``, ``y0 = 0.3085 + 0.7071 A``:

    * the linear part passes through ``(x0, y0)`` and ``(1, 1)``:
      ``m = (1 - y0) / (1 - x0)``, ``c = 1 - m``;
    * the log part has ``a(0) = 0`` by construction and must match value and slope at
      ``x0``: ``d ln(1 + z) = y0`` and ``d beta / (1 + z) = m`` with ``z = beta x0``.
      Eliminating ``d`` gives one equation in ``z``,
      ``g(z) = z / ((1 + z) ln(1 + z)) = m x0 / y0``.

    ``g`` falls strictly from 1 (``z -> 0``) towards 0, since
    ``g'(z) ∝ ln(1 + z) - z < 0``, and ``m x0 / y0 < 1`` for ``A > 0``, so the root is unique.
    It is found by vectorised bisection (all ``A`` at once, 200 halvings of [0, 1e4]), then
    ``beta = z / x0`` and ``d = y0 / ln(1 + z)``.
    """
    A = _check_range("A", A, 0.0, _PW_A_MAX, lo_closed=True, hi_closed=True)
    x0 = _PW_CENTRE - _PW_SLOPE * A
    y0 = _PW_CENTRE + _PW_SLOPE * A
    m = (1.0 - y0) / (1.0 - x0)
    c = 1.0 - m
    linear = A < _LINEAR_TOL
    target = np.where(linear, 0.5, m * x0 / y0)  # 0.5: any solvable value; replaced below

    def g(z):
        # g(0) = 1 is the limit; avoid 0/0 at the lower bracket end.
        zs = np.maximum(z, 1e-300)
        return np.where(z > 0, zs / ((1.0 + zs) * np.log1p(zs)), 1.0)

    lo = np.zeros_like(target)
    hi = np.full_like(target, 1e4)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        above = g(mid) > target  # g decreasing: root lies to the right of mid
        lo = np.where(above, mid, lo)
        hi = np.where(above, hi, mid)
    z = 0.5 * (lo + hi)
    beta = np.where(linear, np.nan, z / x0)
    d = np.where(linear, np.nan, y0 / np.log1p(z))
    m = np.where(linear, 1.0, m)
    c = np.where(linear, 0.0, c)
    return x0, d, beta, m, c


def piecewise_activation(u, A):
    """Piecewise log-linear excitation–activation relation of Manal & Buchanan (2003).

    ``a = d ln(beta u + 1)`` for ``u < x0`` and ``a = m u + c`` for ``u >= x0``, with the
    bend point ``(x0, y0) = (0.3085 - 0.7071 A, 0.3085 + 0.7071 A)``, the linear part through
    ``(x0, y0)`` and ``(1, 1)``, and the log part matching value and slope at ``x0``
    (derivation in :func:`piecewise_coefficients`). ``a(0) = 0``, ``a(1) = 1``, and ``a`` is
    continuous with a continuous slope.

    Parameters
    ----------
    u : array_like, shape (..., n_mtus)
        Twitch response (nominally in [0, 1]).
    A : array_like, shape (n_mtus,) or broadcastable against ``u``
        Shape factor in [0, 0.12] (``A = 0``: linear, ``a = u``).

    Returns
    -------
    a : ndarray
        Activation, the broadcast shape of ``u`` and ``A``.

    Raises
    ------
    ValueError
        If any ``A`` is not finite or outside [0, 0.12].
    """
    x0, d, beta, m, c = piecewise_coefficients(A)
    u = np.asarray(u, dtype=float)
    linear_part = m * u + c
    # A ~ 0 has nan log coefficients: those MTUs take the linear part (m=1, c=0) everywhere.
    use_log = (u < x0) & ~np.isnan(d)
    with np.errstate(invalid="ignore"):
        log_part = d * np.log1p(beta * u)
    return np.where(use_log, log_part, linear_part)


def piecewise_equivalent(A_exponential, n_grid: int = 201, n_candidates: int = 1201):
    """Piecewise shape factors whose curves are closest to given exponential curves.

    For each exponential shape factor ``A_e`` the piecewise ``A_p`` in [0, 0.12] minimising
    ``∫_0^1 (a_p(u) - a_e(u))² du`` (trapezoid rule on ``n_grid`` points, exhaustive search over
    ``n_candidates`` equally spaced ``A_p``). Used to start a piecewise calibration from the same
    non-linearity as an exponential model.

    Parameters
    ----------
    A_exponential : array_like
        Exponential shape factors in (-3, 0].
    n_grid, n_candidates : int, optional

    Returns
    -------
    ndarray
        Piecewise shape factors, same shape as ``A_exponential``.
    """
    A_e = np.atleast_1d(_check_range("A", A_exponential, -3.0, 0.0, hi_closed=True))
    u = np.linspace(0.0, 1.0, n_grid)
    cand = np.linspace(0.0, _PW_A_MAX, n_candidates)
    a_p = piecewise_activation(u[:, None], cand[None, :])          # (n_grid, n_candidates)
    a_e = exponential_activation(u[:, None], A_e.ravel()[None, :])  # (n_grid, n)
    # trapezoid rule on the uniform grid, written out (np.trapezoid needs numpy >= 2)
    w = np.full(n_grid, u[1] - u[0])
    w[[0, -1]] *= 0.5
    err = np.tensordot(w, (a_p[:, :, None] - a_e[:, None, :]) ** 2, axes=(0, 0))
    return cand[np.argmin(err, axis=0)].reshape(np.shape(A_exponential))


def activation(excitation, c1, c2, shape_factor, delay_s, fs, *, model="exponential",
               clip=True, initial="steady"):
    """Excitation → twitch response (Eq. 1) → activation (Eq. 2 or piecewise).

    Parameters
    ----------
    excitation : array_like, shape (n_frames, n_mtus)
        Excitation sampled at ``fs``.
    c1, c2 : array_like, shape (..., n_mtus)
        Twitch filter pole parameters in (-1, 0).
    shape_factor : array_like, shape (..., n_mtus)
        ``A`` of the chosen non-linearity: (-3, 0] for ``"exponential"``, [0, 0.12] for
        ``"piecewise"``.
    delay_s : array_like, shape (..., n_mtus)
        Electromechanical delay in seconds (>= 0); converted to ``delay_s * fs`` samples
        (fractional delays interpolate linearly).
    fs : float
        Sampling rate of ``excitation`` in Hz (> 0).
    model : {"exponential", "piecewise"}, optional
        Excitation–activation non-linearity (CEINMS' names).
    clip, initial
        Passed to :func:`twitch_response`.

    Returns
    -------
    u, a : ndarray, shape (..., n_frames, n_mtus)
        Twitch response and activation.

    Raises
    ------
    ValueError
        On an unknown ``model``, ``fs <= 0``, and any error of the composed functions.
    """
    if model not in ("exponential", "piecewise"):
        raise ValueError(f"model = {model!r} is not one of 'exponential', 'piecewise'")
    fs = float(_check_range("fs", fs, 0.0, None))
    delay_s = _check_range("delay_s", delay_s, 0.0, None, lo_closed=True)
    u = twitch_response(excitation, c1, c2, delay_s * fs, clip=clip, initial=initial)
    if model == "exponential":
        A = _check_range("shape_factor", shape_factor, -3.0, 0.0, hi_closed=True)
    else:
        A = _check_range("shape_factor", shape_factor, 0.0, _PW_A_MAX,
                         lo_closed=True, hi_closed=True)
    # Parameter-set axes of A sit before the time axis of u.
    A_b = A[..., None, :] if A.ndim >= 1 else A
    if model == "exponential":
        a = exponential_activation(u, A_b)
    else:
        a = piecewise_activation(u, A_b)
    return u, a


# --------------------------------------------------------------------------------------------
# Motor-unit-specific twitch models (one twitch filter per unit, summed per muscle)

#: Fuglevand, Winter & Patla (1993), J Neurophysiol 70:2470: range of twitch forces (RP), of
#: contraction times (RT), the contraction time of the smallest unit (TL, s) and of recruitment
#: thresholds (RR) of their standard pool.
FUGLEVAND_1993 = {"force_range": 100.0, "contraction_time_range": 3.0, "longest_contraction_time_s": 0.090,
                  "threshold_range": 30.0}


def motor_unit_twitch_parameters(thresholds, *, exponent: float = 1.0, force_range: float = 100.0,
                                 contraction_time_range: float = 3.0, longest_contraction_time_s: float = 0.090):
    """Twitch force and contraction time of each unit from its recruitment threshold.

    Convention (Fuglevand, Winter & Patla 1993, J Neurophysiol 70:2470): the twitch forces of
    a pool in recruitment order are ``P_i = exp(b i)``, ``b = ln(RP) / n``: they are counted
    from the *smallest* unit (``P ~ 1``) and span ``RP`` = ``force_range`` over the whole
    pool. Decoded units are a sample of the pool recorded at a submaximal force, so their
    largest unit is not the pool's largest: the lowest decoded threshold is taken as the bottom
    of the pool and, by the size principle,

        ``P = (RT / RT_min) ** exponent``

    (1 for the lowest-threshold unit). With thresholds on a *force* channel the relation is
    about linear (Milner-Brown, Stein & Yemm 1973, J Physiol 230:359: twitch tension
    proportional to recruitment force), the default ``exponent = 1``; with thresholds on
    Fuglevand et al.'s *excitation* scale ``RTE_i = exp(a i)``, ``a = ln(RR) / n``, it is
    ``ln RP / ln RR = ln 100 / ln 30 = 1.354``, which gives their ``P_i / P_1`` exactly.
    ``P`` spans at most ``force_range``: when the thresholds span more than
    ``force_range ** (1 / exponent)`` (e.g. a unit recruited at zero force), those below
    ``RT_max / force_range ** (1 / exponent)`` are raised to it, i.e. ``RT_min`` in the formula
    is ``max(RT_min, RT_max / force_range ** (1 / exponent))``. The contraction time follows
    Fuglevand et al.: ``T = TL * (1 / P) ** (1 / log_RT(RP))`` (larger units are faster),
    RT = ``contraction_time_range``, TL = ``longest_contraction_time_s`` (the smallest unit's).

    Parameters
    ----------
    thresholds : array_like, shape (n_units,)
        Recruitment thresholds (>= 0, the largest > 0; any unit, e.g. % of the maximal force).
    exponent, force_range, contraction_time_range, longest_contraction_time_s : float
        ``force_range`` > 1, ``contraction_time_range`` >= 1.

    Returns
    -------
    peak_force : ndarray, shape (n_units,)
        Relative twitch force (1 at the lowest threshold, at most ``force_range``).
    contraction_time_s : ndarray, shape (n_units,)
    """
    rt = _check_range("thresholds", thresholds, 0.0, None, lo_closed=True)
    rt = np.atleast_1d(rt).astype(np.float64)
    if rt.max() <= 0:
        raise ValueError("every threshold is 0; thresholds must be on a scale where the last unit is > 0")
    exponent = float(_check_range("exponent", exponent, 0.0, None))
    force_range = float(_check_range("force_range", force_range, 1.0, None))
    contraction_time_range = float(_check_range("contraction_time_range", contraction_time_range, 1.0, None,
                                                lo_closed=True))
    # in logs (ratio ** exponent and force_range ** (1 / exponent) may overflow a float)
    log_rt = np.full(rt.shape, -np.inf)
    np.log(rt, out=log_rt, where=rt > 0)
    log_range = np.log(force_range)
    if rt.min() > 0 and exponent * (log_rt.max() - log_rt.min()) <= log_range:
        log_p = exponent * (log_rt - log_rt.min())  # 0 (P = 1) at the lowest threshold
    else:  # the bottom raised to RT_max / force_range ** (1 / exponent)
        log_p = np.maximum(exponent * (log_rt - log_rt.max()) + log_range, 0.0)
    P = np.exp(log_p)
    T = longest_contraction_time_s * P ** (-np.log(contraction_time_range) / np.log(force_range))
    return P, T


def _fuglevand_gain(normalised_rate):
    """Fuglevand et al. (1993) twitch-force gain for the stimulus rate ``T / ISI``: 1 up to 0.4,
    then the sigmoidal saturation ``[(1 - exp(-2 x^3)) / x] / [(1 - exp(-2 * 0.4^3)) / 0.4]``.
    """
    x = np.asarray(normalised_rate, dtype=np.float64)
    ref = (1.0 - np.exp(-2.0 * 0.4 ** 3)) / 0.4
    with np.errstate(divide="ignore", invalid="ignore"):
        g = ((1.0 - np.exp(-2.0 * x ** 3)) / x) / ref
    return np.where(x <= 0.4, 1.0, g)


def motor_unit_twitch_force(discharges, fs: float, n_samples: int, peak_force, contraction_time_s, *,
                            unit_to_muscle=None, n_muscles=None, saturation: bool = True):
    """Force of each muscle as the sum of its units' twitches (one twitch filter per unit).

    Each discharge of unit ``i`` adds the twitch ``P_i (t / T_i) exp(1 - t / T_i)`` (the
    impulse response of a critically damped second-order filter, i.e. Eq. 1 with
    ``c1 = c2 = -exp(-1 / (T_i fs))``, scaled), times Fuglevand's saturation gain for the
    unit's instantaneous rate ``T_i / ISI`` (the interval to the previous discharge) when
    ``saturation``.

    Parameters
    ----------
    discharges : sequence of 1-D int arrays
        Discharge samples per unit (``0 <= sample < n_samples``).
    fs : float
    n_samples : int
    peak_force, contraction_time_s : array_like, shape (n_units,)
        From :func:`motor_unit_twitch_parameters` or known.
    unit_to_muscle : array_like of int, shape (n_units,), optional
    n_muscles : int, optional
    saturation : bool

    Returns
    -------
    force : ndarray, shape (n_samples, n_muscles)
        In units of the peak twitch force of ``peak_force == 1``.
    """
    from scipy.signal import lfilter

    P = np.atleast_1d(np.asarray(peak_force, dtype=np.float64))
    T = np.atleast_1d(_check_range("contraction_time_s", contraction_time_s, 0.0, None)).astype(np.float64)
    fs = float(_check_range("fs", fs, 0.0, None))
    units = [np.sort(np.asarray(d, dtype=np.int64)) for d in discharges]
    if not (len(units) == len(P) == len(T)):
        raise ValueError(f"{len(units)} units but {len(P)} peak forces and {len(T)} contraction times")
    labels = np.zeros(len(units), np.int64) if unit_to_muscle is None else np.asarray(unit_to_muscle, np.int64)
    n_muscles = int(labels.max()) + 1 if n_muscles is None else int(n_muscles)
    out = np.zeros((int(n_samples), n_muscles))
    for i, d in enumerate(units):
        if not len(d):
            continue
        if d[0] < 0 or d[-1] >= n_samples:
            raise ValueError(f"discharges[{i}] has samples outside 0..{n_samples - 1}")
        w = np.ones(len(d))
        if saturation and len(d) > 1:
            isi = np.diff(d) / fs
            w[1:] = _fuglevand_gain(T[i] / isi)
        x = np.zeros(int(n_samples))
        np.add.at(x, d, w)
        p = np.exp(-1.0 / (T[i] * fs))
        # h[n] = n p^n (one sample delay): (t/T) e^{1 - t/T} at t = n / fs is e/(T fs) * n p^n
        h_scale = P[i] * np.e / (T[i] * fs)
        out[:, labels[i]] += h_scale * lfilter([0.0, p], [1.0, -2.0 * p, p * p], x)
    return out


def delayed_at(excitation, delay, positions, *, clip=True):
    """``x(t - d)`` sampled at fractional sample positions, for every parameter set and MTU.

    The counterpart of :func:`twitch_response_at` for excitations that already are twitch
    responses (``<excitations type="muTwitch">``): only the electromechanical delay is applied.
    Before the first sample ``x(0)`` is held.

    Parameters
    ----------
    excitation : array_like, shape (n_samples, n_mtus)
    delay : array_like, shape (n_sets, n_mtus) or (n_mtus,)
        In samples (>= 0).
    positions : array_like, shape (n_out,)
    clip : bool
        Clip to [0, 1] first.

    Returns
    -------
    ndarray, shape (n_sets, n_out, n_mtus)
    """
    x = _excitation_matrix(excitation, clip)
    d = np.atleast_2d(_check_range("delay", delay, 0.0, None, lo_closed=True))
    d = np.broadcast_to(d, (d.shape[0], x.shape[1]))
    pos = np.asarray(positions, dtype=float)
    grid = np.arange(x.shape[0], dtype=float)
    out = np.empty((d.shape[0], pos.shape[0], x.shape[1]))
    for s in range(d.shape[0]):
        for j in range(x.shape[1]):
            out[s, :, j] = np.interp(pos - d[s, j], grid, x[:, j])
    return out
