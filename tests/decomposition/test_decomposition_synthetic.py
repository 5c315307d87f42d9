"""Pinned accuracy on simulated HD-EMG with ground truth (64 ch, 2048 Hz, 20 s, 29 active units).

Sensitivity: true units found with RoA >= 0.9; precision: accepted units that match a true unit
with RoA >= 0.9. The seeded simulation and the decomposition are deterministic; the bounds are
the measured values (see docs/decompose.md and benchmarks/bench_decompose.py) less one unit, so
that a harmless change of BLAS rounding does not fail the test but a real regression does.
"""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.decomposition import Decomposer, match_units
from nmsctl.simulate import simulate_hdemg

# seed, SNR dB -> (min units found with RoA >= 0.9, min precision); measured: 27/29 and 1.00 at
# 20 dB, 21/29 and 0.95 at 10 dB
PINNED = {(1, 20.0): (26, 0.95), (1, 10.0): (20, 0.90)}


@pytest.mark.parametrize("seed, snr", sorted(PINNED))
@pytest.mark.slow
def test_sensitivity_and_precision(seed, snr):
    sim = simulate_hdemg(20.0, 2048.0, snr_db=snr, seed=seed)
    truth = [sim.discharges[i] for i in sim.active_units]
    assert len(truth) >= 20 and sim.emg.shape == (40960, 64)
    d = Decomposer(n_threads=1).fit(sim.emg, sim.fs)
    _, mat = match_units(truth, d.discharges_, sim.fs)
    found = int(np.sum(mat.max(axis=1) >= 0.9))
    precision = float(np.mean(mat.max(axis=0) >= 0.9))
    print(f"\nseed {seed}, {snr:g} dB: {len(truth)} active, {len(d.units_)} accepted, {found} found "
          f"(sensitivity {found / len(truth):.2f}), precision {precision:.2f}")
    min_found, min_precision = PINNED[seed, snr]
    assert found >= min_found
    assert precision >= min_precision
    assert all(d.accepts(u.sil, u.cov_isi) for u in d.units_)
