"""From a source to discharges: peak detection, 2-class k-means, SIL, PNR, regularity."""
from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["detect_peaks", "two_means", "classify_spikes", "silhouette", "spike_silhouette",
           "pulse_to_noise_ratio", "isi_cov", "SpikeClasses"]


def detect_peaks(s, min_distance: int) -> np.ndarray:
    """Local maxima of ``s`` at least ``min_distance`` samples apart (the higher peak wins)."""
    peaks, _ = signal.find_peaks(np.asarray(s), distance=max(1, int(min_distance)))
    return peaks


def two_means(values) -> tuple[float, float, float]:
    """Exact 2-class k-means of 1-D values.

    In one dimension the optimal 2-means partition is a split of the sorted values, so the
    global optimum is found by scanning every split with prefix sums: no initialisation, no
    randomness, no local minima.

    Parameters
    ----------
    values : array_like, shape (n,), n >= 2

    Returns
    -------
    threshold : float
        Midpoint between the largest value of the low class and the smallest of the high class.
    low_centroid, high_centroid : float
    """
    v = np.sort(np.asarray(values, dtype=np.float64))
    n = len(v)
    if n < 2:
        raise ValueError("two_means needs at least two values")
    cs = np.cumsum(v)
    cs2 = np.cumsum(v * v)
    k = np.arange(1, n)
    left = cs2[k - 1] - cs[k - 1] ** 2 / k
    rs = cs[-1] - cs[k - 1]
    right = (cs2[-1] - cs2[k - 1]) - rs ** 2 / (n - k)
    i = int(np.argmin(left + right))
    return 0.5 * (v[i] + v[i + 1]), float(cs[i] / (i + 1)), float(rs[i] / (n - i - 1))


def silhouette(spike_values, noise_values) -> float:
    """Silhouette of the spike class (Negro et al. 2016).

    ``(b - a) / max(a, b)`` with ``a`` the sum of squared distances of the spike-class values to
    their centroid and ``b`` their sum of squared distances to the noise-class centroid. 1 is a
    perfect separation, 0 none.
    """
    hi = np.asarray(spike_values, dtype=np.float64)
    lo = np.asarray(noise_values, dtype=np.float64)
    if len(hi) < 2 or len(lo) < 1:
        return 0.0
    a = float(np.sum((hi - hi.mean()) ** 2))
    b = float(np.sum((hi - lo.mean()) ** 2))
    m = max(a, b)
    return (b - a) / m if m > 0 else 0.0


class SpikeClasses:
    """Result of :func:`classify_spikes`: discharges (sample indices), SIL and threshold."""

    __slots__ = ("spikes", "sil", "threshold", "n_peaks")

    def __init__(self, spikes, sil, threshold, n_peaks):
        self.spikes = spikes
        self.sil = sil
        self.threshold = threshold
        self.n_peaks = n_peaks


def classify_spikes(s, min_distance: int, emphasise: bool = True) -> SpikeClasses:
    """Discharges of a source by peak detection and 2-class k-means on the peak heights.

    Parameters
    ----------
    s : array_like, shape (n_samples,)
        Source (a separation vector applied to the whitened signals), spikes positive.
    min_distance : int
        Minimum distance between peaks, in samples (the shortest plausible inter-discharge
        interval).
    emphasise : bool
        Classify ``s * |s|`` rather than ``s``: squaring with the sign spreads the large spike
        peaks away from the noise peaks and keeps negative excursions negative.

    Returns
    -------
    SpikeClasses
        ``spikes`` (sorted sample indices of the high class), ``sil`` (0 when fewer than four
        peaks), ``threshold`` (on the emphasised scale) and ``n_peaks``.
    """
    s = np.asarray(s)
    v = s * np.abs(s) if emphasise else s
    peaks = detect_peaks(v, min_distance)
    if len(peaks) < 4:
        return SpikeClasses(peaks[:0], 0.0, np.inf, len(peaks))
    h = v[peaks].astype(np.float64)
    thr, _, _ = two_means(h)
    high = h > thr
    return SpikeClasses(peaks[high], silhouette(h[high], h[~high]), thr, len(peaks))


def spike_silhouette(s, spikes, min_distance: int) -> float:
    """SIL of given discharges on source ``s``: peaks of ``s * |s|`` at the discharges against
    all other peaks (the same scale as :func:`classify_spikes`, whatever split gave them).
    """
    s = np.asarray(s)
    v = s * np.abs(s)
    peaks = detect_peaks(v, min_distance)
    spikes = np.asarray(spikes, dtype=np.int64)
    is_spike = np.isin(peaks, spikes)
    hi = np.concatenate([v[peaks[is_spike]], v[np.setdiff1d(spikes, peaks)]]) if len(spikes) else np.zeros(0)
    return silhouette(hi, v[peaks[~is_spike]])


def pulse_to_noise_ratio(s, spikes) -> float:
    """Pulse-to-noise ratio in dB (Holobar et al. 2014).

    ``10 log10(mean(s[spikes]^2) / mean(s[other samples]^2))``.
    """
    s = np.asarray(s, dtype=np.float64)
    spikes = np.asarray(spikes, dtype=np.int64)
    if len(spikes) == 0:
        return 0.0
    mask = np.ones(len(s), dtype=bool)
    mask[spikes] = False
    num = float(np.mean(s[spikes] ** 2))
    den = float(np.mean(s[mask] ** 2)) if mask.any() else 0.0
    if den <= 0:
        return np.inf
    return 10.0 * np.log10(max(num, 1e-300) / den)


def isi_cov(spikes, fs: float, max_isi_s: float = 0.5) -> float:
    """Coefficient of variation of the inter-discharge intervals shorter than ``max_isi_s``.

    Longer intervals are pauses (de-recruitment, rest) rather than variability.
    Returns inf with fewer than three such intervals.
    """
    d = np.diff(np.asarray(spikes, dtype=np.float64)) / fs
    d = d[d < max_isi_s]
    if len(d) < 3:
        return np.inf
    return float(np.std(d) / np.mean(d))
