"""Tracking motor units across recordings by their grid MUAPs (``nmsctl analyze track``)."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from nmsctl.analysis.tracking import (
    grid_templates,
    match_by_similarity,
    muap_similarity,
    similarity_matrix,
)


@pytest.fixture
def rng():
    return np.random.default_rng(23)


def _blob(rows, cols, n_t, r0, c0, rng, width=1.5):
    """A smooth travelling-wave MUAP centred at electrode (r0, c0)."""
    r = np.arange(rows)[:, None, None]
    c = np.arange(cols)[None, :, None]
    t = np.arange(n_t)[None, None, :]
    env = np.exp(-((r - r0) ** 2 + (c - c0) ** 2) / (2 * width ** 2))
    return env * np.sin(2 * np.pi * (t - 20 - 2 * (r - r0)) / 12.0) * np.exp(-((t - 20 - 2 * (r - r0)) / 8.0) ** 2)


def _brute(a, b, dr, dc, tau):
    """The similarity formula of the module docstring for one shift and lag, by loops."""
    num = ea = eb = 0.0
    R, C, T = a.shape
    for r in range(R):
        for c in range(C):
            r2, c2 = r + dr, c + dc
            if not (0 <= r2 < b.shape[0] and 0 <= c2 < b.shape[1]):
                continue
            x, y = a[r, c], b[r2, c2]
            if not (np.isfinite(x).all() and np.isfinite(y).all()):
                continue
            x, y = x - x.mean(), y - y.mean()
            ea += float(x @ x)
            eb += float(y @ y)
            for t in range(T):
                if 0 <= t + tau < T:
                    num += x[t] * y[t + tau]
    return num / np.sqrt(ea * eb)


def test_similarity_equals_the_formula_by_loops(rng):
    a = rng.standard_normal((5, 4, 30))
    b = rng.standard_normal((5, 4, 30))
    a[0, 0] = np.nan
    s, tau, (dr, dc) = muap_similarity(a, b, max_shift=1, max_lag=6)
    want = max(_brute(a, b, r, c, t) for r in (-1, 0, 1) for c in (-1, 0, 1) for t in range(-6, 7))
    assert s == pytest.approx(want, abs=1e-12)
    assert _brute(a, b, dr, dc, tau) == pytest.approx(s, abs=1e-12)


def test_a_grid_moved_by_one_electrode_and_delayed_is_found(rng):
    m = _blob(10, 8, 60, 5.0, 4.0, rng)
    moved = np.full_like(m, np.nan)
    moved[:-1, 1:] = m[1:, :-1]  # electrode (r, c) of m is (r - 1, c + 1) of moved
    moved = np.roll(moved, 3, axis=2)  # 3 samples later
    s, tau, shift = muap_similarity(m, moved, max_shift=1, max_lag=10)
    assert s > 0.99 and tau == 3 and shift == (-1, 1)
    far = _blob(10, 8, 60, 1.0, 1.0, rng)
    assert muap_similarity(m, far, max_shift=1, max_lag=10)[0] < 0.5


def test_one_displacement_for_all_units_keeps_neighbours_apart(rng):
    """Units one electrode apart look alike in a grid moved by one electrode: a per-pair shift
    matches each unit with its neighbour's copy, a common shift does not."""
    centres = [(3.0, c) for c in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)]
    A = np.stack([_blob(8, 8, 50, r, c, rng, width=0.8) * (1 + 0.1 * k) for k, (r, c) in enumerate(centres)])
    B = np.full_like(A, np.nan)
    B[:, :, :-1] = A[:, :, 1:]  # the second grid sits one column further: unit k is at column c - 1
    B = B + 0.02 * rng.standard_normal(B.shape)
    sim, _, shift = similarity_matrix(A, B, max_shift=1, max_lag=5)
    assert match_by_similarity(sim, 0.8) == [(k, k) for k in range(6)] and (shift == (0, -1)).all()
    free, _, _ = similarity_matrix(A, B, max_shift=1, max_lag=5, common_shift=False)
    assert (free >= 0.8).sum() > 6  # neighbours match too when each pair picks its own shift


def test_grid_templates_place_channels_and_differentiate():
    lay = np.array([[0, 1], [2, -1], [3, 4]])
    t = np.arange(5 * 3, dtype=float).reshape(1, 5, 3)
    g = grid_templates(t, lay, derivation="monopolar")
    assert g.shape == (1, 3, 2, 3) and np.array_equal(g[0, 1, 0], t[0, 2]) and np.isnan(g[0, 1, 1]).all()
    sd = grid_templates(t, lay, derivation="sd")
    assert sd.shape == (1, 2, 2, 3) and np.allclose(sd[0, 0, 0], t[0, 2] - t[0, 0]) and np.isnan(sd[0, 0, 1]).all()
    with pytest.raises(ValueError, match="derivation"):
        grid_templates(t, lay, derivation="laplacian")


def test_matching_is_one_to_one_and_respects_the_threshold():
    sim = np.array([[0.95, 0.90, 0.1], [0.92, 0.3, 0.2], [0.1, 0.2, 0.75]])
    # greedy best-first would take (0, 0) and leave unit 1 unmatched; the assignment pairs both
    assert match_by_similarity(sim, 0.8) == [(0, 1), (1, 0)]
    assert match_by_similarity(sim, 0.7) == [(0, 1), (1, 0), (2, 2)]
    assert match_by_similarity(np.zeros((0, 3)), 0.8) == []


def test_similarity_matrix_of_shuffled_units(rng):
    A = np.stack([_blob(8, 8, 50, r, c, rng) for r, c in ((2, 2), (5, 6), (6, 1))])
    B = A[[2, 0, 1]] + 0.05 * rng.standard_normal(A.shape)
    sim, lag, shift = similarity_matrix(A, B, max_shift=1, max_lag=5)
    assert match_by_similarity(sim, 0.8) == [(0, 1), (1, 2), (2, 0)]
    assert np.all(np.diag(sim[:, [1, 2, 0]]) > 0.85)  # the noise is spread over the whole grid


@pytest.mark.slow
def test_track_cli_on_two_sessions_with_a_moved_grid(tmp_path):
    """Two simulated sessions of the same units, the second grid one electrode along the fibres."""
    from click.testing import CliRunner

    from nmsctl.cli.main import cli
    from nmsctl.io.emg import write_emg_hdf5
    from nmsctl.simulate import simulate_hdemg

    files = []
    for session, offset in ((0, 0.0), (1, 10.0)):
        sim = simulate_hdemg(8.0, 2048.0, grid="GR10MM0808", n_units=12, level=0.6, snr_db=20, seed=40 + session,
                             units_seed=7, noise_seed=70 + session, grid_offset_mm=(offset, 0.0), ramp_s=1.0)
        p = tmp_path / f"s{session}.h5"
        write_emg_hdf5(p, sim.emg, sim.fs, grid=sim.grid, muscle="ta")
        files.append(p)
    runner = CliRunner()
    outs = []
    for p in files:
        out = tmp_path / (p.stem + "_dec")
        r = runner.invoke(cli, ["decompose", "--emg", str(p), "-o", str(out), "--param", "threads=1"])
        assert r.exit_code == 0, r.output
        outs.append(out)
    r = runner.invoke(cli, ["analyze", "track", str(outs[0]), str(outs[1]), "-o", str(tmp_path / "track")])
    assert r.exit_code == 0, r.output
    t = pd.read_csv(tmp_path / "track" / "tracking.csv", comment="#")
    full = pd.read_csv(tmp_path / "track" / "tracking_similarity.csv", comment="#")
    assert len(t) >= 5 and (t.similarity >= 0.8).all()
    assert t.unit_a.is_unique and t.unit_b.is_unique
    # the grid moved by one electrode along the fibres (rows): most pairs are found at that shift
    assert (t.shift_rows.abs() == 1).mean() >= 0.5
    n_a, n_b = (len(pd.read_csv(o / "units.csv", comment="#")) for o in outs)
    assert "matched at >= 0.8" in r.output and len(full) == n_a * n_b


def test_track_cli_needs_two_grids_and_templates(tmp_path):
    from click.testing import CliRunner

    from nmsctl.cli.main import cli

    r = CliRunner().invoke(cli, ["analyze", "track", str(tmp_path), "-o", str(tmp_path / "o")])
    assert r.exit_code == 2 and "decomposition.h5" in r.output
