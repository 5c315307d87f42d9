"""Numerics of the decomposition: each pure function against a direct computation, and the estimator."""
from __future__ import annotations

import inspect
import itertools
import logging

import numpy as np
import pytest

from nmsctl.decomposition import DEFAULTS, Decomposer, match_units, rate_of_agreement
from nmsctl.decomposition.agreement import count_matches, tolerance_samples
from nmsctl.decomposition.duplicates import remove_duplicates
from nmsctl.decomposition.ica import fixed_point, orthonormal_extend
from nmsctl.decomposition.preprocessing import (
    bandpass,
    choose_extension_factor,
    detect_bad_channels,
    detect_powerline,
    notch,
)
from nmsctl.decomposition.refine import refine
from nmsctl.decomposition.spikes import (
    classify_spikes,
    isi_cov,
    pulse_to_noise_ratio,
    silhouette,
    two_means,
)
from nmsctl.decomposition.whitening import (
    extend,
    extended_covariance,
    whiten,
    whitening_matrix,
)
from nmsctl.errors import InputError
from nmsctl.simulate import simulate_hdemg

# One BLAS thread: as fast as two on a free 2-core machine for these small fits, and far faster
# when other jobs share the cores (multi-threaded OpenBLAS then spins).
ONE = {"n_threads": 1}


# ------------------------------------------------------------------------------ spikes

def test_two_means_is_the_global_optimum(rng):
    for _ in range(20):
        v = np.concatenate([rng.normal(0, 1, rng.integers(3, 30)), rng.normal(rng.uniform(2, 8), 1, rng.integers(2, 10))])
        thr, lo, hi = two_means(v)
        o = np.sort(v)
        best = min(((o[:k] - o[:k].mean()) ** 2).sum() + ((o[k:] - o[k:].mean()) ** 2).sum() for k in range(1, len(o)))
        got = ((v[v <= thr] - lo) ** 2).sum() + ((v[v > thr] - hi) ** 2).sum()
        assert got == pytest.approx(best, rel=1e-9)
        assert lo < thr < hi


def test_spike_silhouette_of_a_given_split(rng):
    from nmsctl.decomposition.spikes import spike_silhouette

    s = rng.normal(0, 0.05, 5000)
    t = np.arange(100, 4900, 150)
    s[t] = 1.0
    assert spike_silhouette(s, t, 40) == pytest.approx(classify_spikes(s, 40).sil)
    noise = np.arange(175, 4900, 150)  # noise peaks called spikes
    assert spike_silhouette(s, np.sort(np.r_[t, noise]), 40) < 0.5


def test_silhouette_limits():
    assert silhouette([10, 10, 10.0], [0, 0, 0.0]) == pytest.approx(1.0)
    assert silhouette([1, 2, 3.0], [2.0]) < 0.3
    assert silhouette([5.0], [0.0]) == 0.0


def test_classify_spikes_finds_an_impulse_train(rng):
    n = 20000
    s = rng.normal(0, 0.05, n)
    spikes = np.arange(500, n - 500, 200) + rng.integers(-20, 20, len(np.arange(500, n - 500, 200)))
    s[spikes] += rng.normal(1.0, 0.05, len(spikes))
    cls = classify_spikes(s, min_distance=40)
    np.testing.assert_array_equal(cls.spikes, np.sort(spikes))
    assert cls.sil > 0.95
    assert pulse_to_noise_ratio(s, cls.spikes) > 15
    assert classify_spikes(np.zeros(3), 10).sil == 0.0


def test_isi_cov_ignores_pauses():
    t = np.concatenate([np.arange(0, 1000, 100), np.arange(5000, 6000, 100)])
    assert isi_cov(t, 1000.0) == pytest.approx(0.0)
    assert isi_cov([0, 10], 1000.0) == np.inf


# ------------------------------------------------------------------------------ agreement

def test_rate_of_agreement_finds_the_lag_and_counts_within_tolerance(rng):
    a = np.sort(rng.choice(np.arange(0, 60000), 300, replace=False))
    a = a[np.r_[True, np.diff(a) > 10]]
    b = a + 37 + rng.integers(-1, 2, len(a))  # constant lag, +-1 sample jitter
    ag = rate_of_agreement(a, b, 2048.0)  # tolerance 0.5 ms = 1 sample
    assert ag.lag == 37 and ag.roa == pytest.approx(1.0)
    # drop 10 %, add 10 % spurious
    keep = b[rng.random(len(b)) > 0.1]
    extra = rng.integers(0, 60000, len(a) // 10)
    ag = rate_of_agreement(a, np.concatenate([keep, extra]), 2048.0)
    m = count_matches(a, np.sort(np.concatenate([keep, extra])) - 37, 1)
    assert ag.matched == m and ag.roa == pytest.approx(m / (len(a) + len(keep) + len(extra) - m))
    assert 0.75 < ag.roa < 0.85
    # outside the lag range: no agreement
    assert rate_of_agreement(a, a + 500, 2048.0).roa < 0.05
    assert rate_of_agreement([], a, 2048.0).roa == 0.0


def test_tolerance_in_samples():
    assert tolerance_samples(0.0005, 2048.0) == 1
    assert tolerance_samples(0.0005, 10000.0) == 5
    assert tolerance_samples(0.001, 1000.0) == 1


def test_count_matches_is_one_to_one():
    assert count_matches([10, 11, 12], [11], 1) == 1
    assert count_matches([10, 20, 30], [9, 21, 29, 31], 1) == 3


def test_match_units_and_duplicates(rng):
    base = [np.sort(rng.choice(100000, 200, replace=False)) for _ in range(3)]
    est = [base[1] + 5, base[0] - 12, rng.integers(0, 100000, 150)]
    pairs, mat = match_units(base, est, 2048.0)
    assert [p[0] for p in pairs[:2]] == [1, 0]
    assert mat.shape == (3, 3) and mat[0, 1] > 0.99 and mat[2].max() < 0.1
    trains = [base[0], base[0] + 9, base[1]]
    assert remove_duplicates(trains, [0.91, 0.95, 0.9], tolerance=2, max_lag=60) == [1, 2]


# ------------------------------------------------------------------------------ preprocessing

def test_bandpass_and_notch(rng):
    fs = 2048.0
    t = np.arange(8192) / fs
    x = np.vstack([np.sin(2 * np.pi * 5 * t) + np.sin(2 * np.pi * 100 * t), 3 * np.sin(2 * np.pi * 50 * t) + rng.normal(0, 0.1, t.size)])
    y = bandpass(x, fs, 20, 500)
    assert np.std(y[0, 2000:-2000]) == pytest.approx(np.sqrt(0.5), rel=0.02)  # 5 Hz gone, 100 Hz kept
    assert detect_powerline(x[1:], fs) == 50.0
    assert detect_powerline(rng.normal(size=(4, 8192)), fs) is None
    z = notch(x[1:], fs, 50.0)
    assert np.std(z[0, 2000:-2000]) < 0.15


def test_bad_channel_detection(rng):
    fs = 2048.0
    x = rng.normal(0, 10, (16, 4096))
    x[3] = 0.0
    x[7] *= 20
    t = np.arange(4096) / fs
    x[11] = 60 * np.sin(2 * np.pi * 50 * t) + rng.normal(0, 3, 4096)
    bad = detect_bad_channels(x, fs)
    assert set(bad) == {3, 7, 11}
    assert "flat" in bad[3] and "noisy" in bad[7] and "power-line" in bad[11]
    assert choose_extension_factor(64) == 16 and choose_extension_factor(128) == 8 and choose_extension_factor(5000) == 1


# ------------------------------------------------------------------------------ whitening

@pytest.mark.parametrize("R", [1, 3, 8])
def test_block_covariance_equals_explicit_extension(rng, R):
    x = rng.normal(size=(5, 700))
    E = extend(x, R)
    np.testing.assert_allclose(extended_covariance(x, R, block=128), E @ E.T / x.shape[1], rtol=1e-10, atol=1e-12)


def test_whitening_without_the_extended_matrix(rng):
    x = bandpass(rng.normal(size=(6, 3000)), 2048.0, 20, 500)
    R = 4
    C = extended_covariance(x, R)
    P, lam, thr = whitening_matrix(C)
    assert np.all(np.diff(lam) <= 0) and P.shape[0] == 24 and P.shape[1] == np.sum(lam > thr)
    Z = whiten(x, P, R, dtype=np.float64, block=500)
    np.testing.assert_allclose(Z, P.T @ extend(x, R), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(Z @ Z.T / Z.shape[1], np.eye(P.shape[1]), atol=1e-8)
    Z32 = whiten(x, P, R)
    assert Z32.dtype == np.float32 and np.abs(Z32 - Z).max() < 1e-4


def test_fixed_point_separates_sparse_sources(rng):
    n = 20000
    S = np.zeros((3, n))
    for k in range(3):
        S[k, rng.choice(n, 150, replace=False)] = 1.0
    S += rng.normal(0, 0.02, S.shape)
    A = rng.normal(size=(3, 3))
    X = A @ S
    Xc = X - X.mean(axis=1, keepdims=True)
    P, _, _ = whitening_matrix(Xc @ Xc.T / n, threshold=0.0)
    Z = P.T @ Xc
    W, n_iter, conv = fixed_point(Z, rng.normal(size=(3, 3)), contrast="skew", max_iter=200, tol=1e-8)
    corr = np.abs(np.corrcoef(np.vstack([W.T @ Z, S]))[:3, 3:])
    assert np.all(corr.max(axis=1) > 0.99)
    # deflation: a new vector orthogonal to the basis never returns to it
    B = orthonormal_extend(np.zeros((3, 0)), W[:, :1])
    W2, _, _ = fixed_point(Z, W[:, :1] + 0.1, B, contrast="logcosh", max_iter=50)
    assert abs(float(W2[:, 0] @ W[:, 0])) < 1e-6
    with pytest.raises(ValueError, match="unknown contrast"):
        fixed_point(Z, W, contrast="nope")


def test_orthonormal_extend_skips_diverged_vectors_without_a_warning(rng):
    import warnings

    B = orthonormal_extend(np.zeros((4, 0)), rng.normal(size=(4, 2)))
    V = np.column_stack([np.full(4, np.inf), np.array([np.nan, 1.0, 0.0, 0.0]), rng.normal(size=4)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = orthonormal_extend(B, V)
    assert out.shape == (4, 3) and np.all(np.isfinite(out))
    assert np.allclose(out.T @ out, np.eye(3), atol=1e-12)


def test_refine_improves_a_noisy_start(rng):
    n = 30000
    S = np.zeros((4, n))
    trains = []
    for k in range(4):
        t = np.cumsum(rng.normal(200, 20, 140)).astype(int)
        t = t[t < n]
        trains.append(t)
        S[k, t] = 1.0
    X = rng.normal(size=(12, 4)) @ S + rng.normal(0, 0.05, (12, n))
    Xc = X - X.mean(axis=1, keepdims=True)
    P, _, _ = whitening_matrix(Xc @ Xc.T / n, threshold=1e-6)
    Z = (P.T @ Xc).astype(np.float32)
    target = Z[:, trains[0]].mean(axis=1)
    w0 = target / np.linalg.norm(target) + rng.normal(0, 0.15, Z.shape[0])
    res = refine(Z, w0[:, None], 2048.0, min_distance=40)[0]
    assert rate_of_agreement(trains[0], res.spikes, tolerance=0, max_lag=0).roa > 0.98


# ------------------------------------------------------------------------------ estimator

@pytest.fixture(scope="module")
def small_sim():
    return simulate_hdemg(10.0, 2048.0, snr_db=20, n_units=25, seed=11)


@pytest.fixture(scope="module")
def small_fit(small_sim):
    return Decomposer(max_sources=48, **ONE).fit(small_sim.emg, small_sim.fs)


def test_decomposer_finds_true_units(small_sim, small_fit):
    d = small_fit
    truth = [small_sim.discharges[i] for i in small_sim.active_units]
    _, mat = match_units(truth, d.discharges_, small_sim.fs)
    assert len(d.units_) >= 10
    assert np.mean(mat.max(axis=0) >= 0.9) >= 0.9  # accepted units are real
    for u in d.units_:
        assert d.accepts(u.sil, u.cov_isi) and len(u.discharges) >= 10 and np.all(np.diff(u.discharges) > 0)
    assert d.sources_.shape == (len(d.units_), small_sim.n_samples) and d.sources_.dtype == np.float32
    assert d.templates_.shape[:2] == (len(d.units_), 64)
    assert d.filters_.shape == (64 * d.extension_factor_, len(d.units_))
    assert d.extension_factor_ == 16 and d.n_candidates_ <= 48
    assert set(d.timings_) >= {"whiten", "search", "final", "total"}


def test_transform_applies_the_learned_filters(small_sim, small_fit):
    # the stored sources have the other units peeled off; the filters on the raw EMG give the
    # same discharges (plus the others' residue)
    src = small_fit.transform(small_sim.emg)
    assert src.shape == (small_sim.n_samples, len(small_fit.units_))
    for k, u in enumerate(small_fit.units_):
        assert np.corrcoef(src[:, k], small_fit.sources_[k])[0, 1] > 0.8
        found = classify_spikes(src[:, k], 41, emphasise=False).spikes
        assert rate_of_agreement(u.discharges, found, tolerance=1, max_lag=0).roa > 0.85


def test_decomposer_is_deterministic(small_sim, small_fit):
    again = Decomposer(max_sources=48, **ONE).fit(small_sim.emg, small_sim.fs)
    assert len(again.units_) == len(small_fit.units_)
    for a, b in zip(again.units_, small_fit.units_):
        np.testing.assert_array_equal(a.discharges, b.discharges)
        assert a.sil == b.sil


def test_signature_is_explicit_and_keyword_only():
    """Every parameter is a keyword-only argument whose default is the documented one."""
    signature = inspect.signature(Decomposer)
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in signature.parameters.values())
    assert {name: p.default for name, p in signature.parameters.items()} == DEFAULTS
    tuned = Decomposer(sil_threshold=0.85, max_sources=48)
    again = type(tuned)(**tuned.get_params(deep=True))  # what sklearn.base.clone does
    assert again.get_params() == tuned.get_params() and again is not tuned


def test_params_api():
    d = Decomposer(sil_threshold=0.85, contrast="logcosh")
    assert d.get_params()["sil_threshold"] == 0.85
    assert "sil_threshold=0.85" in repr(d)
    assert d.set_params(batch_size=4).batch_size == 4
    with pytest.raises(TypeError, match="unexpected keyword argument 'silThreshold'"):
        Decomposer(silThreshold=0.8)
    with pytest.raises(TypeError, match="positional"):
        Decomposer(20.0)
    with pytest.raises(TypeError, match="unknown Decomposer parameter"):
        d.set_params(silThreshold=0.8)
    with pytest.raises(RuntimeError):
        Decomposer().transform(np.zeros((10, 2)))


@pytest.mark.parametrize("kwargs, emg, fs, needle", [
    ({}, np.zeros(5000), 2048, "must be 2-D"),
    ({}, np.zeros((5000, 4)), 0, "must be a positive number"),
    ({}, np.zeros((5000, 4)), "fast", "is not a number"),
    ({}, np.zeros((5000, 4)), 200, "too low for HD-EMG"),
    ({}, np.zeros((500, 4)), 2048, "at least 1 s"),
    ({}, np.zeros((4, 5000)).T.copy()[:3], 2048, "at least 1 s"),
    ({"contrast": "cosh"}, np.ones((5000, 4)), 2048, "unknown contrast 'cosh'"),
    ({"band_low": 600, "band_high": 500}, np.ones((5000, 4)), 2048, "need 0 <= low < high"),
])
def test_decomposer_input_errors(kwargs, emg, fs, needle):
    with pytest.raises(InputError, match=needle):
        Decomposer(**kwargs).fit(emg, fs)


def test_nan_channel_is_left_out_and_logged(small_sim, caplog):
    emg = small_sim.emg[: 3 * 2048].copy()
    emg[100:110, 5] = np.nan
    emg[:, 9] = 0.0  # flat
    with caplog.at_level(logging.WARNING, logger="nmsctl"):
        d = Decomposer(max_sources=16, **ONE).fit(emg, small_sim.fs, exclude=[20])
    assert set(d.excluded_channels_) == {5, 9, 20}
    assert "non-finite" in d.excluded_channels_[5] and "flat" in d.excluded_channels_[9]
    assert d.excluded_channels_[20] == "excluded by the user"
    assert 5 not in d.channels_ and len(d.channels_) == 61
    assert np.isnan(d.templates_[:, 5]).all() if len(d.units_) else True
    assert "channel 6" in caplog.text and "non-finite" in caplog.text


def test_nan_in_most_channels_is_an_error(small_sim):
    emg = small_sim.emg[: 3 * 2048].copy()
    emg[1000:1020, :40] = np.nan
    with pytest.raises(InputError, match="non-finite .* in 40 of 64 channels .*samples 1000..1019"):
        Decomposer(**ONE).fit(emg, small_sim.fs)
    with pytest.raises(InputError, match="out of range"):
        Decomposer().fit(small_sim.emg[:4096], small_sim.fs, exclude=[64])


def test_zero_units_is_a_valid_result(rng):
    d = Decomposer(max_sources=8, **ONE).fit(rng.normal(size=(4096, 8)), 2048.0)
    assert d.units_ == [] and d.sources_.shape == (0, 4096) and d.templates_.shape[0] == 0


def test_contrasts_and_deflations_run(small_sim):
    emg = small_sim.emg[: 4 * 2048]
    for contrast, deflation in itertools.product(["logcosh", "kurtosis", "exp"], ["vector"]):
        d = Decomposer(contrast=contrast, deflation=deflation, max_sources=16, batch_size=8, **ONE).fit(emg, small_sim.fs)
        assert d.n_candidates_ <= 16
    d = Decomposer(deflation="delays", deflation_lags=2, max_sources=16, **ONE).fit(emg, small_sim.fs)
    assert all(d.accepts(u.sil, u.cov_isi) for u in d.units_)


def test_blas_threads_context_restores_the_count():
    from nmsctl.decomposition._threads import blas_thread_count, blas_threads

    before = blas_thread_count()
    with blas_threads(1):
        assert blas_thread_count() in (1, None)
    assert blas_thread_count() == before


def test_auto_threads(monkeypatch):
    from nmsctl.decomposition import _threads

    monkeypatch.setattr(_threads, "available_cores", lambda: 4)
    monkeypatch.setattr(_threads.os, "getloadavg", lambda: (1.2, 0.0, 0.0))
    assert _threads.resolve_threads("auto") == 3
    monkeypatch.setattr(_threads.os, "getloadavg", lambda: (9.0, 0.0, 0.0))
    assert _threads.resolve_threads("auto") == 1
    assert _threads.resolve_threads(None) is None and _threads.resolve_threads(2) == 2


@pytest.mark.parametrize("scale", [1e306, 1e-150])
def test_orthonormal_extend_of_a_huge_or_tiny_finite_vector_is_silent(scale):
    """A diverging separation vector can still be finite (norm ~1e306): its Gram-Schmidt
    projections overflowed (inf, then 0 * inf = NaN: the sporadic 'invalid value encountered in
    matmul' of the test runs); it is scaled first, and gives the direction of the unit vector."""
    import warnings

    from nmsctl.decomposition.ica import orthonormal_extend

    rng = np.random.default_rng(0)
    A = rng.normal(size=(200, 5))
    A[0, :] = 0.0  # an exact zero row: 0 * inf = NaN once a projection overflows
    B = np.linalg.qr(A)[0]
    v = rng.normal(size=200)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = orthonormal_extend(B, v * scale)
    np.testing.assert_allclose(got, orthonormal_extend(B, v / np.linalg.norm(v)), atol=1e-12)
    assert got.shape == (200, 6) and np.allclose(got.T @ got, np.eye(6), atol=1e-12)


@pytest.mark.parametrize("band_high, clipped", [(5000.0, True), (1024.0, True), (1000.0, True), (972.8, False)])
def test_a_band_above_nyquist_is_said(small_sim, caplog, band_high, clipped):
    """bandHigh above what the filter applies (it clips at 0.95 of the Nyquist frequency, 972.8 Hz
    at 2048 Hz) is said: the band applied is not the one asked for. bandHigh 1000 or 1024 (at
    Nyquist) was clipped without a word, the warning's own advice 'bandHigh <= 1024' too."""
    emg = small_sim.emg[: 2 * 2048]
    with caplog.at_level(logging.WARNING, logger="nmsctl"):
        Decomposer(max_sources=2, band_high=band_high, **ONE).fit(emg, small_sim.fs)
    said = [r.getMessage() for r in caplog.records if "Nyquist" in r.getMessage()]
    if clipped:
        assert len(said) == 1 and f"band_high {band_high:g} Hz is above" in said[0], said
        assert "the band ends at 972.8 Hz" in said[0] and "bandHigh <= 972.8" in said[0], said
    else:
        assert not said, said


def test_duplicates_between_grids_ranking_and_three_grids(rng):
    """The cross-grid test keeps the best SIL of each group (NaN last, ties the earlier grid and
    unit), never compares units of one grid, marks a unit that repeats two kept units as the
    better one's, and with three grids points every copy at the one kept unit."""
    from nmsctl.decomposition.duplicates import duplicates_between_grids, pool_units

    def train(n=80):
        return np.sort(rng.choice(np.arange(100, 40000), n, replace=False))

    u, v, w = train(), train(), train()
    kw = dict(tolerance=2, max_lag=60)
    # the same unit on three grids: the best SIL (grid 2) is kept, a NaN SIL ranks last
    assert duplicates_between_grids([[u], [u + 3], [u + 1]], [[0.9], [np.nan], [0.95]], **kw) == [
        [(2, 0)], [(2, 0)], [None]]
    # ties: the earlier grid is kept
    assert duplicates_between_grids([[u], [u + 2]], [[0.9], [0.9]], **kw) == [[None], [(0, 0)]]
    # two units of one grid that agree are not marked here (the grid's own decomposition decides)
    assert duplicates_between_grids([[u, u + 1]], [[0.9, 0.8]], **kw) == [[None, None]]
    # a unit of grid 1 that repeats two units of grid 0 (their discharges merged): the better one's
    merged = np.union1d(u, v)
    marks = duplicates_between_grids([[u, v, w], [merged]], [[0.9, 0.95, 0.9], [0.8]], **kw)
    assert marks == [[None, None, None], [(0, 1)]]
    # pooled: the kept units once each; a marked unit adds nothing where its kept copy's grid recorded
    pooled = pool_units([[u, v, w], [merged]], marks, [(0, 50000), (0, 50000)])
    assert [gk for gk, _ in pooled] == [(0, 0), (0, 1), (0, 2)]
