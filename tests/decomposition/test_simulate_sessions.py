"""Simulator options for sessions of the same units, a moved grid and band-limited noise."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from nmsctl.simulate import simulate_hdemg


def _sim(**kw):
    base = dict(duration_s=6.0, fs=2048.0, grid="GR10MM0808", n_units=8, level=0.6, ramp_s=1.0, snr_db=20.0)
    return simulate_hdemg(**{**base, **kw})


def test_defaults_are_unchanged_by_the_new_options():
    a = simulate_hdemg(6.0, 2048.0, snr_db=20, seed=5, ramp_s=1.0)
    b = simulate_hdemg(6.0, 2048.0, snr_db=20, seed=5, ramp_s=1.0, noise_band=None, units_seed=None, noise_seed=None,
                       grid_offset_mm=(0.0, 0.0), lateral_spread=1.0, depth_range_mm=(3.0, 12.0))
    assert np.array_equal(a.emg, b.emg)


def test_sessions_share_units_but_not_discharges_or_noise():
    s1, s2 = _sim(seed=1, units_seed=9, noise_seed=11), _sim(seed=2, units_seed=9, noise_seed=12)
    assert np.array_equal(s1.muaps, s2.muaps) and np.array_equal(s1.depth_mm, s2.depth_mm)
    assert not np.array_equal(s1.discharges[0], s2.discharges[0])
    other = _sim(seed=1, units_seed=10)
    assert not np.allclose(other.muaps, s1.muaps)


def test_a_grid_moved_by_one_electrode_sees_the_same_units_one_row_further():
    ied = 10.0
    s0 = _sim(seed=1, units_seed=9, snr_db=None)
    s1 = _sim(seed=1, units_seed=9, snr_db=None, grid_offset_mm=(ied, 0.0))
    lay = s0.grid.layout  # GR10MM0808: rows along the fibres
    # electrode (r, c) of the moved grid sits where electrode (r + 1, c) of the first one was
    a = s1.muaps[:, lay[:-1, :].ravel()]
    b = s0.muaps[:, lay[1:, :].ravel()]
    assert np.allclose(a, b, atol=1e-4 * np.abs(b).max())
    assert not np.allclose(s1.muaps, s0.muaps, atol=1e-4 * np.abs(b).max())


def test_band_limited_noise_keeps_the_snr_and_its_band():
    clean = _sim(seed=3, snr_db=None)
    noisy = _sim(seed=3, snr_db=10.0, noise_band=(20.0, 500.0))
    noise = (noisy.emg - clean.emg).astype(np.float64)
    snr = 10 * np.log10(np.mean(clean.emg.astype(np.float64) ** 2) / np.mean(noise ** 2))
    assert snr == pytest.approx(10.0, abs=0.05)
    f, p = signal.welch(noise[:, 0], 2048.0, nperseg=2048)
    inside, outside = p[(f > 40) & (f < 400)].mean(), p[f > 700].mean()
    assert outside < 1e-3 * inside
    assert noisy.params["noise_band"] == [20.0, 500.0]


def test_lateral_spread_gathers_the_units():
    wide, narrow = _sim(seed=4, units_seed=4), _sim(seed=4, units_seed=4, lateral_spread=0.25)
    assert np.ptp(narrow.lateral_mm) < 0.3 * np.ptp(wide.lateral_mm) + 1e-9
