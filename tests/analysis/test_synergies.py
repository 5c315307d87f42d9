"""NMF synergies recover planted modules and choose their number by VAF."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from nmsctl.analysis.synergies import Synergies, nmf, vaf


def _planted(rng, m=8, k=3, n=1500, noise=0.03):
    # every muscle mostly in one module, a little in the others (as in d'Avella et al. 2003)
    W = rng.uniform(0, 0.3, (m, k))
    W[np.arange(m), np.arange(m) % k] += rng.uniform(0.7, 1.0, m)
    t = np.linspace(0, 1, n)
    centres = rng.uniform(0.1, 0.9, (k, 4))
    H = np.zeros((k, n))
    for j in range(k):
        for c0 in centres[j]:
            H[j] += np.exp(-0.5 * ((t - c0) / 0.03) ** 2)
    X = np.clip(W @ H + noise * rng.standard_normal((m, n)), 0, None)
    return X, W, H


def _match(W_true, W_est):
    C = np.corrcoef(W_true.T, W_est.T)[:W_true.shape[1], W_true.shape[1]:]
    r, c = linear_sum_assignment(-C)
    return C[r, c]


def test_recovers_planted_synergies(rng):
    X, W, H = _planted(rng)
    # Uncentred VAF is lenient: on these data 2 modules already explain 0.89-0.98 (seeds 0-3), so
    # the default 0.9 / 0.75 picks 2 of the 3 planted modules in 3 of 4 seeds; 0.95 with every
    # muscle >= 0.9 picks 3 in all of them (VAF(3) = 0.999).
    s = Synergies(vaf_threshold=0.95, muscle_vaf_threshold=0.9, seed=0).fit(X)
    print("\nVAF curve:", np.round(s.vaf_curve_, 3))
    assert s.n_modules_ == 3 and s.threshold_reached_
    assert s.vaf_curve_[2] > 0.99 and s.vaf_curve_[2] - s.vaf_curve_[1] > 0.02  # the knee
    assert np.all(np.diff(s.vaf_curve_) >= -1e-3)  # more modules never fit worse
    corr = _match(W, s.weights_)
    print("weight correlations:", np.round(corr, 3))
    assert np.all(corr >= 0.95)
    assert np.allclose(np.linalg.norm(s.weights_, axis=0), 1.0)
    assert s.vaf_ == pytest.approx(vaf(X, s.weights_, s.activations_))


def test_reproducible_with_a_seed(rng):
    X, _, _ = _planted(rng, n=400)
    a = Synergies(seed=5).fit(X)
    b = Synergies(seed=5).fit(X)
    assert np.array_equal(a.weights_, b.weights_) and np.array_equal(a.activations_, b.activations_)


def test_threshold_and_input_checks(rng):
    X, _, _ = _planted(rng, n=300)
    assert Synergies(vaf_threshold=0.5).fit(X).n_modules_ <= Synergies(vaf_threshold=0.99).fit(X).n_modules_
    with pytest.raises(ValueError, match="non-negative"):
        nmf(-X, 2)
    with pytest.raises(ValueError, match="rank"):
        nmf(X, 9)


def test_nmf_recovers_a_known_factorisation(rng):
    """The one NMF (the analyses' and synergy extrapolation's): an identifiable sparse
    factorisation is found again (each synergy owns a channel)."""
    H = np.maximum(rng.normal(size=(400, 3)), 0.0) ** 2        # sparse activations (frames, k)
    W = rng.uniform(0, 1, (3, 7)) * (rng.uniform(size=(3, 7)) > 0.5)   # sparse weights (k, channels)
    W[np.arange(3), np.arange(3)] = 1.0
    X = (H @ W).T                                              # (channels, frames)
    W_fit, H_fit, v = nmf(X, 3, max_iter=5000, tol=1e-14, seed=1)
    assert v > 0.9999
    assert W_fit.min() >= 0 and H_fit.min() >= 0
    cos = (W / np.linalg.norm(W, axis=1, keepdims=True)) @ (W_fit / np.linalg.norm(W_fit, axis=0))
    assert np.all(cos.max(axis=1) > 0.99)
