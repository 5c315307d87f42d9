"""Motor-neuron pools with a known common synaptic input (for coherence and synergy tests).

Leaky integrate-and-fire neurons (membrane time constant ``tau_s``, threshold 1, reset to 0,
absolute refractory period) driven by ``I_i(t) = bias_i + c(t) + n_i(t)``: a per-neuron
constant that sets its rate, a common input ``c`` (band-limited Gaussian noise in the planted
band, shared by every neuron of the pools that receive it) and independent noise ``n_i``.
This is the standard model in which the coherence between cumulative spike trains reflects the
common input's spectrum (Negro & Farina 2011). Seeded; vectorised over neurons.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt

__all__ = ["band_noise", "lif_pool"]


def band_noise(n_samples: int, fs: float, band, rng, *, rms: float = 1.0) -> np.ndarray:
    """Gaussian noise band-passed (zero phase, 4th-order Butterworth) to ``band`` Hz, scaled to ``rms``."""
    x = rng.standard_normal(n_samples)
    lo, hi = band
    if lo <= 0:
        sos = butter(4, hi, btype="low", fs=fs, output="sos")
    else:
        sos = butter(4, [lo, hi], btype="band", fs=fs, output="sos")
    y = sosfiltfilt(sos, x)
    return y * (rms / np.std(y))


def lif_pool(n_units: int, duration_s: float, fs: float, rng, *, common=None, rates_hz=(8.0, 16.0),
             noise_rms: float = 0.4, noise_band=(0.0, 100.0), tau_s: float = 0.02,
             refractory_s: float = 0.005, drive=None):
    """Discharges of ``n_units`` LIF motor neurons.

    Parameters
    ----------
    n_units : int
    duration_s, fs : float
    rng : numpy.random.Generator
    common : ndarray, shape (n_samples,), optional
        Common input added to every neuron (e.g. :func:`band_noise`).
    rates_hz : (float, float)
        Range of the neurons' mean rates without the inputs (each neuron's bias is set from
        the LIF rate formula ``1 / (t_ref + tau ln(I / (I - 1)))``).
    noise_rms : float
        RMS of each neuron's independent noise (band ``noise_band``).
    tau_s, refractory_s : float
    drive : ndarray, shape (n_samples,), optional
        A slow drive multiplying the bias (e.g. a contraction profile in [0, 1]); default 1.

    Returns
    -------
    list of ndarray of int64
        Discharge samples per neuron.
    """
    n = int(round(duration_s * fs))
    dt = 1.0 / fs
    r = np.linspace(rates_hz[0], rates_hz[1], n_units)
    # bias giving rate r for a constant input: T = t_ref + tau ln(I/(I-1))
    T = 1.0 / r - refractory_s
    bias = 1.0 / (1.0 - np.exp(-T / tau_s))
    c = np.zeros(n) if common is None else np.asarray(common, dtype=np.float64)
    g = np.ones(n) if drive is None else np.asarray(drive, dtype=np.float64)
    noise = np.stack([band_noise(n, fs, noise_band, rng, rms=noise_rms) for _ in range(n_units)], axis=1)
    v = rng.uniform(0, 1, n_units)
    ref = np.zeros(n_units)
    decay = np.exp(-dt / tau_s)
    spikes = [[] for _ in range(n_units)]
    for t in range(n):
        inp = bias * g[t] + c[t] + noise[t]
        v = np.where(ref > 0, 0.0, v * decay + (1 - decay) * inp)
        ref = np.maximum(ref - dt, 0.0)
        fire = v >= 1.0
        if fire.any():
            for i in np.flatnonzero(fire):
                spikes[i].append(t)
            v[fire] = 0.0
            ref[fire] = refractory_s
    return [np.asarray(s, dtype=np.int64) for s in spikes]
