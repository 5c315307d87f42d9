"""Motor-unit force of a simulated pool (Fuglevand, Winter & Patla 1993), for ground truth.

Unit ``i`` of ``n`` (in recruitment order) has the peak twitch force
``P_i = exp(ln(RP) i / (n - 1))`` and the contraction time ``T_i = TL (1 / P_i)^(1 / log_RT RP)``;
each discharge at time ``t_k`` adds ``g P_i (t - t_k) / T_i exp(1 - (t - t_k) / T_i)`` with
Fuglevand's saturation gain ``g`` of the stimulus rate ``T_i / ISI``. The twitches are
evaluated in continuous time at the exact (un-rounded) discharge times, independently of the
sample-based filters that :func:`nmsctl.activation.motor_unit_twitch_force` uses to predict it.
"""
from __future__ import annotations

import numpy as np

__all__ = ["pool_twitches", "pool_force"]


def pool_twitches(n_units: int, *, force_range: float = 100.0, contraction_time_range: float = 3.0,
                  longest_contraction_time_s: float = 0.090):
    """(peak_force, contraction_time_s) of the units of a Fuglevand pool, in recruitment order."""
    i = np.arange(n_units)
    P = np.exp(np.log(force_range) * i / max(1, n_units - 1))
    T = longest_contraction_time_s * (1.0 / P) ** (np.log(contraction_time_range) / np.log(force_range))
    return P, T


def pool_force(discharge_times, fs: float, n_samples: int, peak_force, contraction_time_s, *,
               saturation: bool = True, span: float = 12.0) -> np.ndarray:
    """Sum of the units' twitches at the exact discharge times, shape (n_samples,)."""
    t = np.arange(n_samples) / fs
    out = np.zeros(n_samples)
    ref = (1.0 - np.exp(-2.0 * 0.4 ** 3)) / 0.4
    for times, P, T in zip(discharge_times, peak_force, contraction_time_s):
        times = np.asarray(times, dtype=np.float64)
        n_tw = int(np.ceil(span * T * fs)) + 2  # after 12 T the twitch is < 0.02 % of its peak
        prev = np.concatenate([[-np.inf], times[:-1]])
        for tk, tp in zip(times, prev):
            x = T / (tk - tp)
            g = 1.0 if (not saturation or x <= 0.4) else ((1.0 - np.exp(-2.0 * x ** 3)) / x) / ref
            k0 = int(np.ceil(tk * fs))
            k1 = min(n_samples, k0 + n_tw)
            if k0 >= n_samples:
                continue
            dt = t[k0:k1] - tk
            out[k0:k1] += g * P * dt / T * np.exp(1.0 - dt / T)
    return out
