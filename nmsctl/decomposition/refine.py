"""CKC-style refinement of separation vectors and the final re-estimation on the whole signal.

Given discharges, the separation vector that best matches them in whitened space is their
spike-triggered average ``w = mean_k z(t_k)`` (convolution kernel compensation, Holobar & Zazula
2007: in whitened coordinates ``C^-1`` is the identity). Alternating "source -> discharges ->
new vector" climbs towards the discharge pattern; it is stopped when the regularity of the
discharges (coefficient of variation of the inter-discharge intervals) no longer improves,
as in Negro et al. 2016.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nmsctl.decomposition.spikes import classify_spikes, isi_cov

__all__ = ["Refined", "spike_triggered_vector", "refine", "reestimate"]


@dataclass
class Refined:
    """A refined candidate: unit-norm vector ``w`` (whitened coordinates) and its discharges."""

    w: np.ndarray
    spikes: np.ndarray
    sil: float
    cov: float
    n_iter: int


def spike_triggered_vector(Z, spikes, lag: int = 0) -> np.ndarray:
    """Unit-norm mean of the whitened columns at ``spikes + lag`` (those inside the record)."""
    t = np.asarray(spikes, dtype=np.int64) + int(lag)
    t = t[(t >= 0) & (t < Z.shape[1])]
    if len(t) == 0:
        return np.zeros(Z.shape[0], dtype=Z.dtype)
    w = Z[:, t].mean(axis=1, dtype=np.float64)
    n = np.linalg.norm(w)
    return (w / n if n > 0 else w).astype(Z.dtype)


def refine(Z, W, fs: float, min_distance: int, max_iter: int = 10, max_isi_s: float = 0.5):
    """Refine every column of ``W`` by CKC iterations, keeping the most regular state.

    Parameters
    ----------
    Z : ndarray, shape (K, n_samples)
        Whitened signals.
    W : ndarray, shape (K, b)
        Separation vectors from the fixed-point stage.
    fs : float
    min_distance : int
        Minimum inter-peak distance in samples.
    max_iter : int
        At most this many re-estimations per vector (0: only classify).
    max_isi_s : float
        Intervals longer than this are pauses, not irregularity (see :func:`isi_cov`).

    Returns
    -------
    list of Refined
    """
    W = np.array(W, dtype=Z.dtype, copy=True)
    b = W.shape[1]
    best: list[Refined | None] = [None] * b
    active = list(range(b))
    for it in range(max_iter + 1):
        if not active:
            break
        S = W[:, active].T @ Z  # one BLAS call for the whole batch
        still = []
        for row, j in enumerate(active):
            cls = classify_spikes(S[row], min_distance)
            cov = isi_cov(cls.spikes, fs, max_isi_s)
            prev = best[j]
            if prev is not None and not cov < prev.cov:
                continue  # regularity no longer improves: keep the previous state
            best[j] = Refined(W[:, j].copy(), cls.spikes, cls.sil, cov, it)
            if it < max_iter and len(cls.spikes) >= 2:
                W[:, j] = spike_triggered_vector(Z, cls.spikes)
                still.append(j)
        active = still
    return best


def reestimate(Z, spikes, min_distance: int, n_iter: int = 3, emphasise: bool = True):
    """Final re-estimation of a unit's vector on the whole signal.

    Alternates spike-triggered averaging and classification ``n_iter`` times (stopping early
    when the discharges no longer change).

    Parameters
    ----------
    Z : ndarray, shape (K, n_samples)
    spikes : array_like of int
        Starting discharges.
    min_distance : int
    n_iter : int
    emphasise : bool
        Classify the peaks of ``s * |s|`` (True) or of ``s`` (see
        :func:`~nmsctl.decomposition.spikes.classify_spikes`).

    Returns
    -------
    w : ndarray, shape (K,)
    source : ndarray, shape (n_samples,)
    classes : SpikeClasses
    """
    spikes = np.asarray(spikes, dtype=np.int64)
    cls = None
    w = s = None
    for _ in range(max(1, n_iter)):
        w = spike_triggered_vector(Z, spikes)
        s = w @ Z
        cls = classify_spikes(s, min_distance, emphasise=emphasise)
        if len(cls.spikes) == len(spikes) and np.array_equal(cls.spikes, spikes):
            break
        if len(cls.spikes) < 2:
            break
        spikes = cls.spikes
    return w, s, cls
