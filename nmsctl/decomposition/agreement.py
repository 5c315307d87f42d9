"""Rate of agreement between discharge trains, with a search for the best constant lag.

Two trains of the same motor unit found by different filters (or a decomposition and a
reference) are usually offset by a constant number of samples, because each filter anchors a
discharge at a different point of the MUAP. The rate of agreement (RoA) is therefore taken at
the best constant lag within ``max_lag``:

    RoA = matched / (n_a + n_b - matched)

where discharges are matched one-to-one when they are at most ``tolerance`` apart after the
lag. RoA is 1 for identical trains and 0 for unrelated ones.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Agreement", "rate_of_agreement", "count_matches", "match_units", "tolerance_samples"]


@dataclass(frozen=True)
class Agreement:
    """RoA of two trains: ``roa``, the ``lag`` (samples, b - a), ``matched``, ``n_a``, ``n_b``."""

    roa: float
    lag: int
    matched: int
    n_a: int
    n_b: int


def tolerance_samples(seconds: float, fs: float) -> int:
    """A tolerance in seconds as a whole number of samples (rounded down, e.g. 0.5 ms -> 1 at 2048 Hz)."""
    return int(np.floor(seconds * fs + 1e-9))


def count_matches(a, b, tolerance: int) -> int:
    """One-to-one matches between sorted integer trains ``a`` and ``b`` within ``tolerance``."""
    a = np.asarray(a, dtype=np.int64)
    b = np.asarray(b, dtype=np.int64)
    i = j = m = 0
    na, nb = len(a), len(b)
    # Greedy two-pointer sweep: optimal for 1-D interval matching with equal tolerances.
    while i < na and j < nb:
        d = b[j] - a[i]
        if d < -tolerance:
            j += 1
        elif d > tolerance:
            i += 1
        else:
            m += 1
            i += 1
            j += 1
    return m


def _candidate_lags(a, b, max_lag, tolerance, n_best=3):
    lo = np.searchsorted(b, a - max_lag - tolerance)
    hi = np.searchsorted(b, a + max_lag + tolerance, side="right")
    counts = hi - lo
    total = int(counts.sum())
    if total == 0:
        return [0]
    idx = np.repeat(np.arange(len(a)), counts)
    offs = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
    diffs = b[lo[idx] + offs] - a[idx]
    width = max_lag + tolerance
    hist = np.bincount(diffs + width, minlength=2 * width + 1).astype(np.float64)
    if tolerance > 0:
        hist = np.convolve(hist, np.ones(2 * tolerance + 1), mode="same")
    hist = hist[tolerance:len(hist) - tolerance]  # lags -max_lag .. max_lag
    order = np.argsort(-hist, kind="stable")[:n_best]
    return [int(o) - max_lag for o in order]


def rate_of_agreement(a, b, fs: float | None = None, *, tolerance_s: float = 0.0005,
                      max_lag_s: float = 0.05, tolerance: int | None = None,
                      max_lag: int | None = None) -> Agreement:
    """Rate of agreement of two discharge trains at their best constant lag.

    Parameters
    ----------
    a, b : array_like of int
        Discharge sample indices (any order; duplicates are kept).
    fs : float, optional
        Sampling rate, to convert ``tolerance_s`` and ``max_lag_s``; not needed when
        ``tolerance`` and ``max_lag`` are given in samples.
    tolerance_s, max_lag_s : float
        Matching tolerance (default ±0.5 ms) and lag search range (default ±50 ms).
    tolerance, max_lag : int, optional
        The same in samples (take precedence).

    Returns
    -------
    Agreement
        ``lag`` is such that ``b - lag`` lines up with ``a``.
    """
    a = np.sort(np.asarray(a, dtype=np.int64))
    b = np.sort(np.asarray(b, dtype=np.int64))
    if tolerance is None or max_lag is None:
        if fs is None:
            raise ValueError("give fs, or tolerance and max_lag in samples")
        tolerance = tolerance_samples(tolerance_s, fs) if tolerance is None else tolerance
        max_lag = int(round(max_lag_s * fs)) if max_lag is None else max_lag
    na, nb = len(a), len(b)
    if na == 0 or nb == 0:
        return Agreement(0.0, 0, 0, na, nb)
    best = (0, 0)
    for lag in _candidate_lags(a, b, int(max_lag), int(tolerance)):
        m = count_matches(a, b - lag, int(tolerance))
        if m > best[0]:
            best = (m, lag)
    m, lag = best
    return Agreement(m / (na + nb - m), lag, m, na, nb)


def match_units(reference, estimated, fs: float, *, tolerance_s: float = 0.0005,
                max_lag_s: float = 0.05):
    """For every reference train, the best-agreeing estimated train.

    Parameters
    ----------
    reference, estimated : sequence of array_like of int
        Discharge trains.
    fs : float

    Returns
    -------
    list of (int or None, Agreement or None)
        One ``(estimated index, agreement)`` per reference train (None when nothing was
        estimated). Several reference units may pick the same estimated one.
    roa : ndarray, shape (n_reference, n_estimated)
        The full RoA matrix.
    """
    mat = np.zeros((len(reference), len(estimated)))
    ags = {}
    for i, r in enumerate(reference):
        for j, e in enumerate(estimated):
            ag = rate_of_agreement(r, e, fs, tolerance_s=tolerance_s, max_lag_s=max_lag_s)
            mat[i, j] = ag.roa
            ags[i, j] = ag
    out = []
    for i in range(len(reference)):
        if mat.shape[1] == 0:
            out.append((None, None))
        else:
            j = int(np.argmax(mat[i]))
            out.append((j, ags[i, j]))
    return out, mat
