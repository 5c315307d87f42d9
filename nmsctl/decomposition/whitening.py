"""Channel extension and whitening without building the extended matrix.

The extended observation at sample t stacks the last R samples of every channel,
``e(t) = [x(t); x(t-1); ...; x(t-R+1)]`` (lag-major, zeros before the first sample), so the
extended matrix has ``n_channels * R`` rows. For 64 channels, R = 16 and two minutes at
2048 Hz that is 2 GB in float64, and the whitened copy as much again. Neither is built here:

* the covariance of ``e`` is block-Toeplitz, made of the lagged products
  ``sum_t x(t) x(t-k)^T`` (k < R) of the raw channels, accumulated over time blocks, plus an
  exact correction for the zero padding at the end of the record;
* the whitened signals ``z(t) = P^T e(t) = sum_d P_d^T x(t-d)`` are accumulated from the
  R lag blocks ``P_d`` of the whitening matrix, one time block at a time, directly into the
  (reduced, float32) output.

Whitening is ZCA-equivalent: the eigen-directions below the noise floor (by default the mean
of the smaller half of the eigenvalues, as in Negro et al. 2016) are dropped, and the kept ones
are scaled by ``1/sqrt(eigenvalue)``. The separation works in these reduced coordinates; a ZCA
rotation back to ``n_channels * R`` dimensions would change nothing in the fixed-point
iterations (they are rotation-invariant) but cost more.
"""
from __future__ import annotations

import numpy as np

__all__ = ["extend", "extended_covariance", "whitening_matrix", "whiten"]

_BLOCK = 1 << 16


def extend(x, R: int) -> np.ndarray:
    """The explicit extended matrix (for small arrays and tests only).

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
    R : int
        Extension factor.

    Returns
    -------
    ndarray, shape (n_channels * R, n_samples)
        Row ``d * n_channels + i`` is channel ``i`` delayed by ``d`` samples (zeros first).
    """
    x = np.asarray(x)
    n, N = x.shape
    out = np.zeros((n * R, N), dtype=x.dtype)
    for d in range(R):
        out[d * n:(d + 1) * n, d:] = x[:, :N - d]
    return out


def extended_covariance(x, R: int, block: int = _BLOCK) -> np.ndarray:
    """Covariance ``E[e(t) e(t)^T]`` of the extended signals, accumulated in time blocks.

    Equal (to rounding) to ``extend(x, R) @ extend(x, R).T / n_samples`` without forming the
    extended matrix.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
        Zero-mean (e.g. band-passed) signals.
    R : int
        Extension factor.
    block : int
        Time block length; bounds the temporaries.

    Returns
    -------
    ndarray, float64, shape (n_channels * R, n_channels * R)
    """
    x = np.asarray(x, dtype=np.float64)
    n, N = x.shape
    R = int(min(R, N))
    lags = np.zeros((R, n, n))
    # Lam[k] = sum_{u >= k} x(u) x(u - k)^T
    for a in range(0, N, block):
        b = min(N, a + block)
        for k in range(R):
            lo = max(a, k)
            if lo < b:
                lags[k] += x[:, lo:b] @ x[:, lo - k:b - k].T
    C = np.empty((n * R, n * R))
    for d1 in range(R):
        for d2 in range(d1, R):
            k = d2 - d1
            blk = lags[k].copy()
            # e(t) holds x(t - d1) only for t < N: drop the d1 last samples u = N - d1 .. N - 1.
            u0 = max(N - d1, k)
            if u0 < N:
                blk -= x[:, u0:N] @ x[:, u0 - k:N - k].T
            C[d1 * n:(d1 + 1) * n, d2 * n:(d2 + 1) * n] = blk
            if d2 != d1:
                C[d2 * n:(d2 + 1) * n, d1 * n:(d1 + 1) * n] = blk.T
    C /= N
    return C


def whitening_matrix(C, threshold="auto", max_components: int | None = None):
    """Whitening matrix from the extended covariance.

    Parameters
    ----------
    C : array_like, shape (m, m)
        Symmetric covariance.
    threshold : "auto" or float
        Eigenvalues at or below it are dropped (regularisation). ``"auto"``: the mean of the
        smaller half of the eigenvalues, an estimate of the noise floor.
    max_components : int, optional
        Keep at most this many components.

    Returns
    -------
    P : ndarray, float64, shape (m, K)
        ``z = P^T e`` is white: ``P^T C P = I``.
    eigenvalues : ndarray, shape (m,)
        All eigenvalues, descending.
    threshold : float
        The threshold used.
    """
    C = np.asarray(C, dtype=np.float64)
    lam, E = np.linalg.eigh(C)
    lam, E = lam[::-1], E[:, ::-1]
    if isinstance(threshold, str):
        if threshold != "auto":
            raise ValueError(f"threshold must be 'auto' or a number, not {threshold!r}")
        thr = float(np.mean(lam[len(lam) // 2:]))
    else:
        thr = float(threshold)
    keep = int(np.sum(lam > max(thr, lam[0] * 1e-12)))
    if max_components is not None:
        keep = min(keep, int(max_components))
    keep = max(keep, 1)
    P = E[:, :keep] / np.sqrt(lam[:keep])
    return P, lam, thr


def whiten(x, P, R: int, dtype=np.float32, block: int = _BLOCK, out=None) -> np.ndarray:
    """Whitened extended signals ``Z = P^T extend(x, R)``, computed block by block.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
    P : array_like, shape (n_channels * R, K)
        From :func:`whitening_matrix`.
    R : int
    dtype : numpy dtype
        Of the result (float32 halves memory; the separation is insensitive to it).
    block : int
        Time block length.
    out : ndarray, optional
        Preallocated result, shape (K, n_samples).

    Returns
    -------
    ndarray, shape (K, n_samples)
    """
    x = np.asarray(x)
    n, N = x.shape
    P = np.asarray(P)
    K = P.shape[1]
    if P.shape[0] != n * R:
        raise ValueError(f"P has {P.shape[0]} rows, expected n_channels * R = {n * R}")
    Z = np.zeros((K, N), dtype=dtype) if out is None else out
    Pd = [np.ascontiguousarray(P[d * n:(d + 1) * n].T, dtype=dtype) for d in range(R)]
    xs = x.astype(dtype, copy=False)
    for a in range(0, N, block):
        b = min(N, a + block)
        acc = Z[:, a:b]
        for d in range(R):
            lo = max(a, d)  # z(t) gets P_d^T x(t - d) for t >= d
            if lo < b:
                acc[:, lo - a:] += Pd[d] @ xs[:, lo - d:b - d]
    return Z
