"""Fixed-point ICA for sparse sources, many candidates at a time.

The update of Hyvarinen's one-unit fixed point, ``w <- E[z g(w^T z)] - E[g'(w^T z)] w``,
followed by orthogonalisation against the basis ``B`` of what was already found and
normalisation, is run for a batch of candidate vectors together: the two products with the
whitened signals become matrix-matrix products (BLAS level 3), several times faster per
candidate than one matrix-vector product each.
"""
from __future__ import annotations

import numpy as np

__all__ = ["CONTRASTS", "contrast_update", "fixed_point", "deflate", "orthonormal_extend"]

#: contrast name -> description (G is the contrast, g its derivative)
CONTRASTS = {
    "skew": "G(s) = s^3/3, g = s^2: skewness, favours sparse positive sources (default)",
    "logcosh": "G(s) = log cosh s, g = tanh s: robust, sign-blind",
    "kurtosis": "G(s) = s^4/4, g = s^3: kurtosis, sign-blind",
    "exp": "G(s) = -exp(-s^2/2), g = s exp(-s^2/2): robust to outliers, sign-blind",
}


def contrast_update(S, contrast: str):
    """``g(S)`` and the row means of ``g'(S)`` for a batch of sources.

    Parameters
    ----------
    S : ndarray, shape (b, n_samples)
    contrast : str
        One of :data:`CONTRASTS`.

    Returns
    -------
    G : ndarray, same shape and dtype as S
    mean_dg : ndarray, shape (b,)
    """
    if contrast == "skew":
        return S * S, 2.0 * S.mean(axis=1, dtype=np.float64)
    if contrast == "kurtosis":
        S2 = S * S
        return S2 * S, 3.0 * S2.mean(axis=1, dtype=np.float64)
    if contrast == "logcosh":
        T = np.tanh(S)
        return T, 1.0 - (T * T).mean(axis=1, dtype=np.float64)
    if contrast == "exp":
        S2 = S * S
        E = np.exp(-0.5 * S2)
        return S * E, ((1.0 - S2) * E).mean(axis=1, dtype=np.float64)
    raise ValueError(f"unknown contrast {contrast!r}; choose one of {', '.join(CONTRASTS)}")


def deflate(W, B):
    """Remove from the columns of ``W`` their components in the span of orthonormal ``B``."""
    if B is None or B.shape[1] == 0:
        return W
    return W - B @ (B.T @ W)


def orthonormal_extend(B, V, min_norm: float = 1e-3):
    """Append to the orthonormal basis ``B`` the parts of ``V``'s columns outside it.

    Columns whose remainder has norm below ``min_norm`` (relative to their own norm) are
    skipped. Returns the new basis (a new array).
    """
    V = np.asarray(V, dtype=B.dtype)
    if V.ndim == 1:
        V = V[:, None]
    cur = B
    for j in range(V.shape[1]):
        v = V[:, j]
        peak = float(np.max(np.abs(v))) if v.size else 0.0
        if peak == 0 or not np.isfinite(peak):  # a diverged (inf/NaN) vector adds nothing (it was
            continue                              # skipped below too, after an invalid-value warning)
        if not 1e-100 < peak < 1e100:
            # a diverging but still finite vector (entries up to ~1e308): its norm and projections
            # overflow (inf, then 0 * inf = NaN in the matmul); scaled by its largest entry they
            # do not, and the direction kept is the same (vectors of ordinary size are left bit for
            # bit as they are)
            v = v / peak
        n0 = float(np.linalg.norm(v))
        # Two passes of Gram-Schmidt keep the basis orthonormal to float precision.
        for _ in range(2):
            if cur.shape[1]:
                v = v - cur @ (cur.T @ v)
        n1 = float(np.linalg.norm(v))
        if n1 > min_norm * n0:
            cur = np.column_stack([cur, (v / n1).astype(B.dtype)]) if cur.shape[1] else (v / n1).astype(B.dtype)[:, None]
    return cur if cur.shape[1] else B


def fixed_point(Z, W, B=None, contrast: str = "skew", max_iter: int = 50, tol: float = 1e-4):
    """Run the one-unit fixed-point iteration for every column of ``W``.

    Parameters
    ----------
    Z : ndarray, shape (K, n_samples)
        Whitened signals.
    W : ndarray, shape (K, b)
        Initial separation vectors (any norm).
    B : ndarray, shape (K, m), optional
        Orthonormal basis to stay orthogonal to (sources already found).
    contrast : str
        See :data:`CONTRASTS`.
    max_iter : int
    tol : float
        A column has converged when ``|1 - |w_new . w_old|| < tol``.

    Returns
    -------
    W : ndarray, shape (K, b)
        Unit-norm separation vectors, signed so that the sources have positive skewness.
    n_iter : ndarray of int, shape (b,)
    converged : ndarray of bool, shape (b,)
    """
    Z = np.asarray(Z)
    N = Z.shape[1]
    W = np.array(W, dtype=Z.dtype, copy=True)
    W = deflate(W, B)
    W /= np.maximum(np.linalg.norm(W, axis=0), 1e-30)
    b = W.shape[1]
    n_iter = np.zeros(b, dtype=np.int64)
    converged = np.zeros(b, dtype=bool)
    active = np.arange(b)
    for it in range(max_iter):
        if len(active) == 0:
            break
        Wa = W[:, active]
        S = Wa.T @ Z
        G, mean_dg = contrast_update(S, contrast)
        Wn = (Z @ G.T) / N - Wa * mean_dg.astype(Z.dtype)
        Wn = deflate(Wn, B)
        Wn /= np.maximum(np.linalg.norm(Wn, axis=0), 1e-30)
        change = np.abs(1.0 - np.abs(np.sum(Wn * Wa, axis=0, dtype=np.float64)))
        W[:, active] = Wn
        n_iter[active] = it + 1
        done = change < tol
        converged[active[done]] = True
        active = active[~done]
    # Spikes positive: the sign with positive third moment.
    S = W.T @ Z
    sk = np.mean(S * S * S, axis=1, dtype=np.float64)
    W[:, sk < 0] *= -1
    return W, n_iter, converged
