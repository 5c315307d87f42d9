"""Pooled coherence against pools with a known (planted) common input."""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.analysis.coherence import confidence_level, pooled_coherence, z_transform
from nmsctl.simulate.pools import band_noise, lif_pool

FS = 2048.0
DUR = 40.0
N = int(DUR * FS)


@pytest.fixture(scope="module")
def pools():
    rng = np.random.default_rng(20261214)
    beta = band_noise(N, FS, (15.0, 35.0), rng, rms=0.15)
    a = lif_pool(12, DUR, FS, rng, common=beta)          # muscle A: common beta input
    b = lif_pool(12, DUR, FS, rng, common=beta)          # muscle B: the same beta input
    c = lif_pool(12, DUR, FS, rng)                       # muscle C: independent inputs only
    return a, b, c


def test_planted_beta_input_within_and_between_muscles(pools):
    a, b, c = pools
    for units, other in ((a, None), (a, b)):
        r = pooled_coherence(units, N, FS, other, n_iter=30, seed=1)
        assert r.n_segments == 40 and r.confidence_level == pytest.approx(1 - 0.05 ** (1 / 39))
        beta, alpha, delta = r.bands["beta"], r.bands["alpha"], r.bands["delta"]
        print(f"\n{'within' if other is None else 'between'}: beta above CL in {beta['fraction_above_cl']:.2f} "
              f"of the bins, area above CL {beta['area_above_cl']:.3f}, z {beta['z_mean']:.2f}; "
              f"alpha {alpha['fraction_above_cl']:.2f}, delta {delta['fraction_above_cl']:.2f}")
        assert beta["fraction_above_cl"] >= 0.8 and beta["area_above_cl"] > 0.5 and beta["z_mean"] > 2.0
        # away from the planted band (beyond the band-pass roll-off of the common input)
        far = ((r.freqs >= 1) & (r.freqs <= 10)) | ((r.freqs >= 45) & (r.freqs <= 100))
        assert np.mean(r.coherence[far] > r.confidence_level) <= 0.1
        assert delta["fraction_above_cl"] <= 0.2


def test_no_common_input_no_coherence(pools):
    a, b, c = pools
    for units, other in ((c, None), (a, c)):
        r = pooled_coherence(units, N, FS, other, n_iter=30, seed=2)
        # a 95 % level is crossed by chance in ~5 % of the bins (one of delta's 5 bins now and
        # then): judge the whole 1-100 Hz range, and the band areas against the planted case's
        m = (r.freqs >= 1) & (r.freqs <= 100)
        assert np.mean(r.coherence[m] > r.confidence_level) <= 0.1
        for name, band in r.bands.items():
            assert band["area_above_cl"] < 0.1 and band["z_mean"] < 1.0, (name, band)


def test_confidence_level_is_calibrated(pools):
    """A single split of independent trains exceeds the 95 % level in about 5 % of the bins."""
    _, _, c = pools
    r = pooled_coherence(c, N, FS, n_iter=1, seed=3, max_freq=None)
    m = (r.freqs >= 1) & (r.freqs <= 500)
    frac = np.mean(r.coherence[m] > r.confidence_level)
    print(f"\nbins above CL without common input: {frac:.3f}")
    assert 0.02 <= frac <= 0.09
    # without coherence sqrt(C) is Rayleigh with sigma^2 = 1/(2L): z has sd sqrt((4 - pi)/2)
    assert np.std(r.z_corrected[m]) == pytest.approx(np.sqrt((4 - np.pi) / 2), abs=0.08)


def test_checks():
    with pytest.raises(ValueError, match="2 disjoint segments"):
        confidence_level(1)
    with pytest.raises(ValueError, match="group_size"):
        pooled_coherence([np.arange(0, 1000, 50)] * 4, 2048, FS, group_size=3)
    assert z_transform([0.0], 10)[0] == 0.0
