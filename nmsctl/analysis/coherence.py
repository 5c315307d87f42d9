"""Pooled coherence between cumulative spike trains: the estimate of common synaptic input.

Method (Negro & Farina 2011; Castronovo et al. 2015 for the random equal groups): the units are
split at random into two *disjoint groups of equal size*; the coherence between the two groups'
cumulative spike trains (CSTs, mean removed) is estimated with Welch's method
(``scipy.signal.coherence``, Hann windows of ``window_s``, no overlap so the ``L`` segments are
disjoint); this is repeated for ``n_iter`` random splits and the coherence spectra are averaged
(pooled). Within a muscle both groups come from its units; between two muscles one group comes
from each.

* Confidence level (Rosenberg et al. 1989): ``CL = 1 - (1 - alpha)^(1 / (L - 1))``, the value
  a single estimate from ``L`` disjoint segments exceeds with probability ``1 - alpha`` when
  there is no coherence.
* z-transform: ``z = atanh(sqrt(C)) * sqrt(2 L)`` (Fisher's transform of the coherency
  magnitude; unit variance where there is coherence; without coherence ``sqrt(C)`` is Rayleigh
  distributed and ``z`` has sd ``sqrt((4 - pi) / 2) = 0.66``), and the bias, the mean of ``z`` in ``bias_band`` (250-500 Hz: no common input there), subtracted
  (``z_corrected``).
* Band integrals (delta 1-5 Hz, alpha 5-15 Hz, beta 15-35 Hz by default): ``area`` =
  sum of C df over the band, ``area_above_cl`` = sum of max(C - CL, 0) df, ``z_mean`` = mean of
  the bias-corrected z, and ``fraction_above_cl`` = share of the band's bins above CL.

Pure functions on discharge arrays; randomness only through the given seed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import coherence as _coherence

__all__ = ["DEFAULT_BANDS", "CoherenceResult", "pooled_coherence", "confidence_level", "z_transform",
           "band_integrals"]

#: name -> (low, high) Hz
DEFAULT_BANDS = {"delta": (1.0, 5.0), "alpha": (5.0, 15.0), "beta": (15.0, 35.0)}


@dataclass
class CoherenceResult:
    """Pooled coherence of two groups of motor units.

    Attributes
    ----------
    freqs : ndarray, shape (n_f,)
    coherence : ndarray, shape (n_f,)
        Mean over the random splits.
    coherence_sd : ndarray, shape (n_f,)
        Standard deviation over the splits.
    confidence_level : float
    z, z_corrected : ndarray, shape (n_f,)
    z_bias : float
    n_segments : int
    group_size : int
    n_iter : int
    bands : dict of str to dict
        Band integrals (see :func:`band_integrals`).
    """

    freqs: np.ndarray
    coherence: np.ndarray
    coherence_sd: np.ndarray
    confidence_level: float
    z: np.ndarray
    z_corrected: np.ndarray
    z_bias: float
    n_segments: int
    group_size: int
    n_iter: int
    bands: dict = field(default_factory=dict)


def confidence_level(n_segments: int, alpha: float = 0.95) -> float:
    """Coherence that ``alpha`` of estimates stay below without coherence (Rosenberg 1989)."""
    if n_segments < 2:
        raise ValueError(f"need at least 2 disjoint segments for a confidence level, got {n_segments}")
    return float(1.0 - (1.0 - alpha) ** (1.0 / (n_segments - 1)))


def z_transform(coh, n_segments: int):
    """Fisher z of the coherence, ``atanh(sqrt(C)) * sqrt(2 L)``."""
    c = np.clip(np.asarray(coh, dtype=np.float64), 0.0, 1.0 - 1e-12)
    return np.arctanh(np.sqrt(c)) * np.sqrt(2.0 * n_segments)


def band_integrals(freqs, coh, cl: float, z_corrected, bands=None) -> dict:
    """Integrated coherence per band (see the module docstring)."""
    f = np.asarray(freqs)
    df = float(f[1] - f[0]) if len(f) > 1 else 0.0
    out = {}
    for name, (lo, hi) in (bands or DEFAULT_BANDS).items():
        m = (f >= lo) & (f <= hi)
        c = coh[m]
        out[name] = {"low_hz": lo, "high_hz": hi, "area": float(np.sum(c) * df),
                     "area_above_cl": float(np.sum(np.clip(c - cl, 0.0, None)) * df),
                     "z_mean": float(np.mean(z_corrected[m])) if m.any() else float("nan"),
                     "fraction_above_cl": float(np.mean(c > cl)) if m.any() else float("nan")}
    return out


def _cst(units, n_samples):
    x = np.zeros(n_samples)
    for d in units:
        d = np.asarray(d, dtype=np.int64)
        np.add.at(x, d[(d >= 0) & (d < n_samples)], 1.0)
    return x


def pooled_coherence(units_a, n_samples: int, fs: float, units_b=None, *, group_size: int | None = None,
                     n_iter: int = 100, window_s: float = 1.0, alpha: float = 0.95, seed: int = 0,
                     bands=None, bias_band=(250.0, 500.0), max_freq: float | None = 100.0) -> CoherenceResult:
    """Pooled coherence between CSTs of random, equal-sized, disjoint groups of units.

    Parameters
    ----------
    units_a : sequence of 1-D int arrays
        Discharge samples of the units of one muscle.
    n_samples : int
        Record length in samples.
    fs : float
    units_b : sequence of 1-D int arrays, optional
        Units of a second muscle: coherence *between* muscles (one group from each). Without
        it, both groups are drawn from ``units_a`` (within the muscle).
    group_size : int, optional
        Units per group; default as many as possible (half of ``units_a`` within a muscle,
        the smaller muscle's count between muscles).
    n_iter : int
        Random splits averaged (drawn with replacement: with few units a split can recur).
    window_s : float
        Welch segment length (s); the resolution is ``1 / window_s`` Hz.
    alpha : float
        Confidence for the confidence level.
    seed : int
    bands : dict, optional
        name -> (low, high) Hz; default :data:`DEFAULT_BANDS`.
    bias_band : (float, float)
        Band of the z bias; clipped to below Nyquist.
    max_freq : float or None
        Keep frequencies up to this in the result arrays (the bias uses all of them).

    Returns
    -------
    CoherenceResult
    """
    a = [np.asarray(d) for d in units_a]
    b = None if units_b is None else [np.asarray(d) for d in units_b]
    if b is None:
        kmax = len(a) // 2
    else:
        kmax = min(len(a), len(b))
    if kmax < 1:
        raise ValueError(f"need at least {2 if b is None else 1} unit(s) per group set; got {len(a)}"
                         + ("" if b is None else f" and {len(b)}"))
    k = kmax if group_size is None else int(group_size)
    if not 1 <= k <= kmax:
        raise ValueError(f"group_size {k} is outside 1..{kmax} for these units")
    nper = int(round(window_s * fs))
    L = n_samples // nper
    cl = confidence_level(L, alpha)
    rng = np.random.default_rng(seed)
    spectra = []
    for _ in range(n_iter):
        if b is None:
            p = rng.permutation(len(a))
            ga, gb = sorted(p[:k]), sorted(p[k:2 * k])
            xa, xb = [a[i] for i in ga], [a[i] for i in gb]
        else:
            ga, gb = sorted(rng.choice(len(a), k, replace=False)), sorted(rng.choice(len(b), k, replace=False))
            xa, xb = [a[i] for i in ga], [b[i] for i in gb]
        f, c = _coherence(_cst(xa, n_samples), _cst(xb, n_samples), fs=fs, window="hann", nperseg=nper,
                          noverlap=0, detrend="constant")
        spectra.append(c)
    S = np.array(spectra)
    coh = S.mean(axis=0)
    sd = S.std(axis=0)
    z = z_transform(coh, L)
    lo, hi = bias_band[0], min(bias_band[1], 0.5 * fs)
    m = (f >= lo) & (f <= hi)
    bias = float(np.mean(z[m])) if m.any() else 0.0
    zc = z - bias
    bands_out = band_integrals(f, coh, cl, zc, bands)
    if max_freq is not None:
        keep = f <= max_freq
        f, coh, sd, z, zc = f[keep], coh[keep], sd[keep], z[keep], zc[keep]
    return CoherenceResult(f, coh, sd, cl, z, zc, bias, L, k, len(spectra), bands_out)

