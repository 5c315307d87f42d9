"""Pre-processing of HD-EMG before separation: band-pass, power-line notch, bad channels.

Arrays here are channels-first (``n_channels x n_samples``), the layout the separation works
in; :class:`~nmsctl.decomposition.Decomposer` takes the file layout (samples x channels) and
transposes once.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = ["bandpass", "detect_powerline", "notch", "detect_bad_channels", "choose_extension_factor"]


#: The highest band edge the filters apply, as a share of the Nyquist frequency (a Butterworth
#: edge at Nyquist itself is not realisable).
MAX_EDGE_SHARE = 0.95


def applied_band_high(high: float, fs: float) -> float:
    """The upper band edge :func:`bandpass` applies for ``high`` at ``fs`` Hz: ``high`` itself, or
    :data:`MAX_EDGE_SHARE` of the Nyquist frequency when above that.
    """
    return min(high, MAX_EDGE_SHARE * fs / 2.0)


def bandpass(x, fs: float, low: float = 20.0, high: float = 500.0, order: int = 2) -> np.ndarray:
    """Zero-phase Butterworth band-pass along the last axis.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
        Signals.
    fs : float
        Sampling rate in Hz.
    low, high : float
        Pass band in Hz; ``high`` is clipped to :func:`applied_band_high` (0.95 of Nyquist).
        ``low <= 0`` gives a low-pass.
    order : int
        Order of each edge (the band-pass has ``2 * order`` poles, run forwards and backwards).

    Returns
    -------
    ndarray, float64, same shape as ``x``
    """
    x = np.asarray(x, dtype=np.float64)
    high = applied_band_high(high, fs)
    if low > 0:
        sos = signal.butter(order, [low, high], btype="bandpass", fs=fs, output="sos")
    else:
        sos = signal.butter(order, high, btype="lowpass", fs=fs, output="sos")
    # Zero phase keeps discharge times where the MUAPs are (a causal filter would delay them).
    return signal.sosfiltfilt(sos, x, axis=-1)


def _mean_psd(x, fs):
    nper = int(min(x.shape[-1], 2 ** int(np.floor(np.log2(fs)) + 1)))  # ~0.5-1 Hz resolution
    f, p = signal.welch(x, fs, nperseg=nper, axis=-1)
    return f, p


def detect_powerline(x, fs: float, ratio: float = 5.0) -> float | None:
    """The power-line frequency (50 or 60 Hz) when it stands out of the spectrum, else None.

    The mean power spectrum over channels at f0 (±1 Hz) is compared with the median of its
    neighbourhood (f0 ± 10 Hz); EMG itself has a smooth spectrum there.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
    fs : float
    ratio : float
        How many times the neighbourhood level the line must reach.
    """
    x = np.asarray(x, dtype=np.float64)
    f, p = _mean_psd(x, fs)
    pm = p.mean(axis=0) if p.ndim > 1 else p
    best, best_ratio = None, ratio
    for f0 in (50.0, 60.0):
        if f0 >= fs / 2:
            continue
        peak = pm[np.abs(f - f0) <= 1.0].max()
        ring = pm[(np.abs(f - f0) > 2.0) & (np.abs(f - f0) <= 10.0)]
        r = peak / max(np.median(ring), 1e-300)
        if r > best_ratio:
            best, best_ratio = f0, r
    return best


def notch(x, fs: float, f0: float, max_freq: float | None = None, quality: float = 30.0) -> np.ndarray:
    """Zero-phase notch at ``f0`` and its harmonics up to ``max_freq`` (default: Nyquist)."""
    x = np.asarray(x, dtype=np.float64)
    top = min(max_freq or fs / 2, 0.98 * fs / 2)
    k = 1
    while k * f0 < top:
        b, a = signal.iirnotch(k * f0, quality, fs=fs)
        x = signal.filtfilt(b, a, x, axis=-1)
        k += 1
    return x


def detect_bad_channels(x, fs: float, *, low_ratio: float = 0.1, high_ratio: float = 5.0,
                        line_fraction: float = 0.5) -> dict[int, str]:
    """Channels to leave out of the separation, with the reason.

    A channel is bad when it is flat (RMS below ``low_ratio`` x the median RMS of all channels),
    very noisy or saturating (RMS above ``high_ratio`` x the median), or dominated by power-line
    interference (more than ``line_fraction`` of its power within ±2 Hz of 50/60 Hz and
    harmonics while the median channel has far less): the typical signature of an electrode
    that lost contact.

    Parameters
    ----------
    x : array_like, shape (n_channels, n_samples)
        Raw (unfiltered) signals; must be finite.
    fs : float

    Returns
    -------
    dict
        ``{channel index: reason}``, empty when every channel looks fine.
    """
    x = np.asarray(x, dtype=np.float64)
    bad: dict[int, str] = {}
    centred = x - x.mean(axis=1, keepdims=True)
    rms = np.sqrt(np.mean(centred ** 2, axis=1))
    med = float(np.median(rms))
    for i, r in enumerate(rms):
        if r <= low_ratio * med or r == 0.0:
            bad[i] = f"flat or disconnected (RMS {r:.3g}, median of channels {med:.3g})"
        elif r >= high_ratio * med:
            bad[i] = f"noisy or saturated (RMS {r:.3g} = {r / med:.1f} x the median of channels)"
    if x.shape[1] >= fs:  # need ~1 s for a meaningful spectrum
        f, p = _mean_psd(centred, fs)
        line = np.zeros_like(f, dtype=bool)
        for f0 in (50.0, 60.0):
            k = 1
            while k * f0 < fs / 2:
                line |= np.abs(f - k * f0) <= 2.0
                k += 1
        frac = p[:, line].sum(axis=1) / np.maximum(p.sum(axis=1), 1e-300)
        typical = float(np.median(frac))
        for i, fr in enumerate(frac):
            if i not in bad and fr > line_fraction and fr > 5 * typical:
                bad[i] = f"power-line interference ({100 * fr:.0f} % of its power at 50/60 Hz and harmonics)"
    return bad


def choose_extension_factor(n_channels: int, target: int = 1000) -> int:
    """Extension factor R so that ``n_channels * R`` is about ``target`` (at least 1)."""
    return max(1, int(round(target / max(1, n_channels))))
