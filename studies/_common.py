"""Shared helpers of the decomposition studies (issue 23): conditions, oracle filters, scoring.

Nothing here is used by nmsctl itself. Results are cached outside the repository
(``$NMSCTL_STUDY_CACHE``, default ``/tmp/nmsctl_study_cache``).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

CACHE = Path(os.environ.get("NMSCTL_STUDY_CACHE", "/tmp/nmsctl_study_cache"))


def cached(key: str, fn):
    """``fn()`` once per key (JSON on disk)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    p = CACHE / f"{key}.json"
    if p.is_file():
        return json.loads(p.read_text())
    out = fn()
    tmp = p.with_suffix(".tmp")
    tmp.write_text(json.dumps(out))
    tmp.replace(p)
    return out


def own_simulation(seed, snr, *, n_units=30, duration=20.0, level=0.5, grid="GR10MM0808", noise_band=(20.0, 500.0),
                   lateral_spread=1.0, **kw):
    """Our simulator in the issue's conditions (8x8 grid, 2048 Hz, trapezoid, band-limited noise)."""
    from nmsctl.simulate import simulate_hdemg

    return simulate_hdemg(duration, 2048.0, grid=grid, n_units=n_units, level=level, snr_db=snr, seed=seed,
                          noise_band=noise_band, lateral_spread=lateral_spread, **kw)


def whitened(emg, fs, R=None, band=(20.0, 500.0), threshold="auto"):
    """The decomposer's whitened extended signals of ``emg`` (samples x channels)."""
    from nmsctl.decomposition.preprocessing import bandpass, choose_extension_factor
    from nmsctl.decomposition.whitening import (
        extended_covariance,
        whiten,
        whitening_matrix,
    )

    x = np.ascontiguousarray(np.asarray(emg, dtype=np.float64).T)
    x -= x.mean(axis=1, keepdims=True)
    x = bandpass(x, fs, *band)
    R = R or choose_extension_factor(x.shape[0])
    C = extended_covariance(x, R)
    P, lam, thr = whitening_matrix(C, threshold)
    return whiten(x, P, R), R, lam


def oracle(Z, truth, fs, lags=range(-8, 33, 4)):
    """CKC oracle: start from the true discharges, refine as the decomposer's final pass does.

    The spike-triggered vector at the true discharges (at several lags within the MUAP) is
    re-estimated on its own discharges (:func:`~nmsctl.decomposition.refine.reestimate`, peak
    classification as in the final pass) and scored; the best lag is kept. A unit this reaches
    with RoA >= 0.9 and SIL >= 0.9 is one the decomposer could accept if its search started
    near it: missing it is a search failure, not a limit of the filter.
    """
    from nmsctl.decomposition import rate_of_agreement
    from nmsctl.decomposition.refine import reestimate
    from nmsctl.decomposition.spikes import classify_spikes

    dist = int(round(0.02 * fs))
    out = []
    for t in truth:
        best = None
        for lag in lags:
            tt = np.asarray(t) + lag
            tt = tt[(tt >= 0) & (tt < Z.shape[1])]
            w, s, cls = reestimate(Z, tt, dist, 4, emphasise=False)
            sil = classify_spikes(s, dist).sil
            ag = rate_of_agreement(t, cls.spikes, fs)
            if best is None or ag.roa > best[0]:
                best = (ag.roa, sil, lag)
        out.append({"roa": round(best[0], 3), "sil": round(best[1], 3), "lag": best[2]})
    return out


def score(truth, trains, fs, thr=0.9):
    """Sensitivity, precision and the per-unit best RoA (both ways)."""
    from nmsctl.decomposition import match_units

    if not trains:
        return {"sensitivity": 0.0, "precision": float("nan"), "best_roa_true": [0.0] * len(truth), "best_roa_est": []}
    _, mat = match_units(truth, trains, fs)
    return {"sensitivity": float(np.mean(mat.max(axis=1) >= thr)),
            "precision": float(np.mean(mat.max(axis=0) >= thr)),
            "best_roa_true": [round(float(v), 3) for v in mat.max(axis=1)],
            "best_roa_est": [round(float(v), 3) for v in mat.max(axis=0)]}


def muap_oracle(emg, fs, muaps, truth, *, R=None, band=(20.0, 500.0), threshold="auto"):
    """Upper-bound filter from the true MUAPs (as muniverse's UpperBoundCBSS): the extended,
    whitened MUAP column of largest norm; SIL and RoA of its source.
    """
    from nmsctl.decomposition import rate_of_agreement
    from nmsctl.decomposition.preprocessing import bandpass, choose_extension_factor
    from nmsctl.decomposition.spikes import classify_spikes
    from nmsctl.decomposition.whitening import (
        extend,
        extended_covariance,
        whiten,
        whitening_matrix,
    )

    x = np.ascontiguousarray(np.asarray(emg, dtype=np.float64).T)
    x -= x.mean(axis=1, keepdims=True)
    x = bandpass(x, fs, *band)
    R = R or choose_extension_factor(x.shape[0])
    C = extended_covariance(x, R)
    P, lam, thr = whitening_matrix(C, threshold)
    Z = whiten(x, P, R)
    dist = int(round(0.02 * fs))
    out = []
    for m, t in zip(muaps, truth):
        mz = P.T @ extend(bandpass(np.asarray(m, np.float64), fs, *band), R)
        j = int(np.argmax(np.linalg.norm(mz, axis=0)))
        w = (mz[:, j] / np.linalg.norm(mz[:, j])).astype(Z.dtype)
        s = w @ Z
        cls = classify_spikes(s, dist)
        ag = rate_of_agreement(t, cls.spikes, fs)
        out.append({"roa": round(ag.roa, 3), "sil": round(cls.sil, 3)})
    return out, P.shape[1]
