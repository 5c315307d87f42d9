"""Muscle synergies: non-negative matrix factorisation with the rank chosen by VAF.

``X ≈ W H`` with ``X`` (n_muscles x n_frames) non-negative (excitations, activations or
smoothed CSTs), ``W`` (n_muscles x k) the synergy weights and ``H`` (k x n_frames) their
activation coefficients. Factorised by the multiplicative updates of Lee & Seung (2001) for
the Frobenius norm, the algorithm of the synergy literature (Tresch et al. 2006), from
``n_init`` seeded random starts, keeping the best fit. The number of modules is the smallest
``k`` whose variance accounted for, ``VAF = 1 - ||X - WH||² / ||X||²`` (uncentred, as in that
literature), reaches ``vaf_threshold`` and, as Torres-Oviedo, Macpherson & Ting (2006) also
require, every muscle's own VAF reaches ``muscle_vaf_threshold`` (uncentred VAF of the whole
matrix is lenient: a large muscle fitted well can hide a small one fitted badly).

Why our own updates and not ``sklearn.decomposition.NMF``: they are 20 lines of numpy, the
factorisation sizes here are small (a few to tens of muscles), and scikit-learn would be a
large dependency for this alone; the updates are the same ``solver="mu"`` scikit-learn offers.
Columns of ``W`` are scaled to unit Euclidean norm (``H`` takes the scale) and the modules
ordered by their share of ``||WH||²``, so results compare across runs.

Ranks are fitted in increasing order and the search stops at the first rank that meets the
thresholds (``all_ranks=True`` fits every rank up to ``max_modules`` for the whole VAF curve):
``vaf_curve_`` holds the ranks fitted, ``ranks_``.

:func:`resample` brings signals to an analysis rate with an anti-aliased polyphase filter at an
exact rational ratio of rates (``scipy.signal.resample_poly``).
"""
from __future__ import annotations

import numpy as np

__all__ = ["nmf", "vaf", "muscle_vaf", "Synergies", "resample"]

_EPS = 1e-12


#: Largest denominator of the ratio of rates :func:`resample` uses (the filter grows with it).
MAX_RATIO_DENOMINATOR = 2000


def resample(X, fs: float, rate: float):
    """Resample the rows of ``X`` from ``fs`` to (about) ``rate`` Hz, anti-aliased.

    The ratio ``rate / fs`` is taken as the nearest fraction ``up / down`` with ``down <=``
    :data:`MAX_RATIO_DENOMINATOR` (exact for the usual rates: 100 Hz of 2048 Hz is 25/512), and
    the rows are filtered and resampled by ``scipy.signal.resample_poly`` (Kaiser-windowed FIR
    low-pass at the new Nyquist frequency, edges extended linearly). Output sample ``k`` is at
    ``k * down / up`` input samples. Negative values (the filter's ringing on non-negative
    signals) are set to 0.

    Parameters
    ----------
    X : array_like, shape (n_rows, n_samples)
    fs, rate : float
        Input rate and requested rate (Hz), ``0 < rate <= fs``.

    Returns
    -------
    Y : ndarray, shape (n_rows, ceil(n_samples * up / down))
    true_rate : float
        ``fs * up / down``, the rate of ``Y``.
    """
    from fractions import Fraction

    from scipy.signal import resample_poly

    if not 0 < rate <= fs:
        raise ValueError(f"rate {rate:g} Hz must be in (0, {fs:g}] (the input rate)")
    ratio = Fraction(rate / fs).limit_denominator(MAX_RATIO_DENOMINATOR)
    up, down = max(ratio.numerator, 1), ratio.denominator
    X = np.asarray(X, dtype=np.float64)
    Y = X.copy() if up == down else resample_poly(X, up, down, axis=1, padtype="line")
    return np.maximum(Y, 0.0), fs * up / down


def vaf(X, W, H) -> float:
    """Uncentred variance accounted for, ``1 - ||X - WH||² / ||X||²``."""
    X = np.asarray(X, dtype=np.float64)
    den = float(np.sum(X * X))
    return 1.0 - float(np.sum((X - W @ H) ** 2)) / den if den > 0 else float("nan")


def muscle_vaf(X, W, H):
    """VAF of every row (muscle) of ``X``, shape (n_muscles,)."""
    X = np.asarray(X, dtype=np.float64)
    den = np.sum(X * X, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, 1.0 - np.sum((X - W @ H) ** 2, axis=1) / den, np.nan)


def nmf(X, k: int, *, n_init: int = 5, max_iter: int = 1000, tol: float = 1e-6, seed: int = 0):
    """Best of ``n_init`` multiplicative-update NMF fits of rank ``k``.

    Parameters
    ----------
    X : array_like, shape (n_muscles, n_frames)
        Non-negative.
    k : int
    n_init : int
        Random starts (uniform on [0, sqrt(mean(X)/k)], seeded from ``seed``).
    max_iter : int
    tol : float
        Stop when the relative decrease of the error over 10 iterations is below ``tol``.
    seed : int

    Returns
    -------
    W : ndarray, shape (n_muscles, k)
        Unit-norm columns, ordered by contribution.
    H : ndarray, shape (k, n_frames)
    vaf : float
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or np.any(X < 0) or not np.all(np.isfinite(X)):
        raise ValueError("X must be a finite, non-negative 2-D array (n_muscles, n_frames)")
    m, n = X.shape
    if not 1 <= k <= m:
        raise ValueError(f"rank {k} is outside 1..{m} (the number of muscles)")
    rng = np.random.default_rng(seed)
    scale = np.sqrt(max(X.mean(), _EPS) / k)
    best = None
    for _ in range(n_init):
        W = rng.uniform(0, scale, (m, k)) + _EPS
        H = rng.uniform(0, scale, (k, n)) + _EPS
        prev = np.inf
        for it in range(max_iter):
            H *= (W.T @ X) / (W.T @ W @ H + _EPS)
            W *= (X @ H.T) / (W @ (H @ H.T) + _EPS)
            if it % 10 == 9:
                err = float(np.sum((X - W @ H) ** 2))
                if np.isfinite(prev) and prev - err <= tol * prev:
                    break
                prev = err
        err = float(np.sum((X - W @ H) ** 2))
        if best is None or err < best[0]:
            best = (err, W.copy(), H.copy())
    _, W, H = best
    norms = np.linalg.norm(W, axis=0)
    norms = np.where(norms > 0, norms, 1.0)
    W, H = W / norms, H * norms[:, None]
    share = np.sum(H * H, axis=1)  # ||w_j h_j||^2 with unit w_j
    order = np.argsort(-share)
    W, H = W[:, order], H[order]
    return W, H, vaf(X, W, H)


class Synergies:
    """NMF synergies with the number of modules chosen by VAF (scikit-learn style).

    Parameters
    ----------
    vaf_threshold : float
        Smallest VAF accepted (default 0.9).
    muscle_vaf_threshold : float or None
        Smallest VAF of every muscle (default 0.75); None: overall VAF only.
    max_modules : int, optional
        Largest rank tried (default: the number of muscles).
    n_init, max_iter, tol, seed
        See :func:`nmf`.
    all_ranks : bool
        Fit every rank up to ``max_modules`` (the whole VAF curve); by default the search stops
        at the first rank that meets the thresholds.

    Attributes
    ----------
    n_modules_ : int
    weights_ : ndarray, shape (n_muscles, n_modules_)
    activations_ : ndarray, shape (n_modules_, n_frames)
    ranks_ : ndarray of int
        The ranks fitted: ``1..n_modules_`` (``1..max_modules`` with ``all_ranks`` or when the
        thresholds are never met).
    vaf_curve_ : ndarray, shape (len(ranks_),)
        VAF of the best fit of every rank fitted.
    muscle_vaf_curve_ : ndarray, shape (len(ranks_), n_muscles)
        Per-muscle VAF of those fits.
    threshold_reached_ : bool
    vaf_ : float
    """

    def __init__(self, vaf_threshold: float = 0.9, muscle_vaf_threshold: float | None = 0.75,
                 max_modules: int | None = None, n_init: int = 5, max_iter: int = 1000, tol: float = 1e-6,
                 seed: int = 0, all_ranks: bool = False):
        self.vaf_threshold = vaf_threshold
        self.muscle_vaf_threshold = muscle_vaf_threshold
        self.max_modules = max_modules
        self.n_init = n_init
        self.max_iter = max_iter
        self.tol = tol
        self.seed = seed
        self.all_ranks = all_ranks

    def _meets(self, X, fit) -> bool:
        if fit[2] < self.vaf_threshold:
            return False
        if self.muscle_vaf_threshold is None:
            return True
        return bool(np.all(np.nan_to_num(muscle_vaf(X, fit[0], fit[1]), nan=1.0) >= self.muscle_vaf_threshold))

    def fit(self, X) -> Synergies:
        """Fit ranks 1, 2, ... and keep the first that reaches the thresholds.

        Parameters
        ----------
        X : array_like, shape (n_muscles, n_frames)
            Non-negative, not all zero.

        Returns
        -------
        Synergies
            ``self``.
        """
        if not 0 < self.vaf_threshold <= 1:
            raise ValueError(f"vaf_threshold {self.vaf_threshold} must be in (0, 1]")
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or not np.any(X > 0):
            raise ValueError("X must be a 2-D non-negative array with a non-zero value (a muscle with activity)")
        kmax = X.shape[0] if self.max_modules is None else min(int(self.max_modules), X.shape[0])
        fits, chosen = [], None
        for k in range(1, kmax + 1):
            fits.append(nmf(X, k, n_init=self.n_init, max_iter=self.max_iter, tol=self.tol, seed=self.seed + k))
            if chosen is None and self._meets(X, fits[-1]):
                chosen = k
                if not self.all_ranks:
                    break
        self.ranks_ = np.arange(1, len(fits) + 1)
        self.vaf_curve_ = np.array([f[2] for f in fits])
        self.muscle_vaf_curve_ = np.array([muscle_vaf(X, f[0], f[1]) for f in fits])
        self.threshold_reached_ = chosen is not None
        k = chosen if chosen is not None else kmax  # threshold never reached: the largest rank
        self.n_modules_ = k
        self.weights_, self.activations_, self.vaf_ = fits[k - 1]
        return self
