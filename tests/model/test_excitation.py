"""EMG envelopes, channel → MTU mapping and cumulative-spike-train excitations."""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.excitation import (
    cst_excitation,
    cumulative_spike_train,
    emg_envelope,
    map_excitations,
    mapping_matrix,
    spike_train_to_excitation,
)

MTUS = ["tibant", "soleus", "gasmed", "gaslat", "perlong"]
CHANNELS = ["tibant", "soleus", "gastro_med", "gastro_lat"]


# --- mapping ---------------------------------------------------------------------------------

def test_mapping_assign_mean_weighted_nil_identity():
    mapping = {
        "gasmed": [("gastro_med", 1.0)],                          # assign
        "gaslat": [("gastro_med", 0.5), ("gastro_lat", 0.5)],     # mean
        "soleus": [("soleus", 0.7), "gastro_lat"],                 # weighted (bare = 1)
        "perlong": [],                                             # nil
    }
    w = mapping_matrix(MTUS, CHANNELS, mapping)
    expect = np.array([
        [1, 0, 0, 0],       # tibant: same-name default
        [0, 0.7, 0, 1],
        [0, 0, 1, 0],
        [0, 0, 0.5, 0.5],
        [0, 0, 0, 0],
    ])
    np.testing.assert_array_equal(w, expect)


def test_mapping_identity_default():
    w = mapping_matrix(["a", "b"], ["b", "a", "c"])
    np.testing.assert_array_equal(w, [[0, 1, 0], [1, 0, 0]])


def test_mapping_missing_channel_suggests_closest():
    with pytest.raises(ValueError) as err:
        mapping_matrix(["gasmed"], CHANNELS)
    msg = str(err.value)
    assert "'gasmed'" in msg and "'gastro_med'" in msg
    with pytest.raises(ValueError, match=r"mapping\['gasmed'\]\[0\] names channel 'gastro_md'.*'gastro_med'"):
        mapping_matrix(["gasmed"], CHANNELS, {"gasmed": [("gastro_md", 1.0)]})


def test_mapping_other_errors():
    with pytest.raises(ValueError, match=r"MTU 'solues'.*'soleus'"):
        mapping_matrix(MTUS[:2], CHANNELS, {"solues": []})
    with pytest.raises(ValueError, match=r"weight = -1.0 is outside the allowed range 0 <= weight"):
        mapping_matrix(["tibant"], CHANNELS, {"tibant": [("tibant", -1.0)]})
    with pytest.raises(ValueError, match=r"channel_names\[2\] = 'a' duplicates"):
        mapping_matrix(["a"], ["a", "b", "a"])


def test_map_excitations_and_nan_isolation(rng):
    env = rng.uniform(0, 1, (20, 3))
    w = np.array([[1, 0, 0], [0.5, 0.5, 0], [0, 0, 0]])
    ex = map_excitations(env, w)
    np.testing.assert_allclose(ex, env @ w.T)
    env[4, 2] = np.nan                                   # unused channel: harmless
    env[6, 1] = np.nan                                   # used by MTU 1 only
    ex = map_excitations(env, w)
    assert np.isnan(ex[6, 1]) and np.isfinite(ex[6, 0]) and ex[6, 2] == 0
    assert np.isfinite(ex[4]).all()
    with pytest.raises(ValueError, match="n_channels"):
        map_excitations(env, w[:, :2])


# --- envelope --------------------------------------------------------------------------------

def _am_noise(rng, fs, seconds, f_mod=1.0):
    t = np.arange(int(fs * seconds)) / fs
    modulation = 0.5 * (1 - np.cos(2 * np.pi * f_mod * t)) + 0.05
    carrier = rng.standard_normal((t.size, 2))
    return t, modulation, modulation[:, None] * carrier


def test_envelope_follows_modulation_zero_lag(rng):
    fs = 2000.0
    t, mod, raw = _am_noise(rng, fs, 6.0)
    raw = raw + 0.3                                      # DC offset is removed
    env = emg_envelope(raw, fs)
    assert env.shape == raw.shape
    np.testing.assert_allclose(env.max(axis=0), 1.0)
    core = slice(int(fs), -int(fs))                      # away from the edges
    for ch in range(2):
        r = np.corrcoef(env[core, ch], mod[core])[0, 1]
        assert r > 0.9
        # Zero lag: the cross-correlation of the centred signals peaks at lag 0 (±1 sample).
        e = env[core, ch] - env[core, ch].mean()
        m = mod[core] - mod[core].mean()
        lags = np.arange(-200, 201)
        xc = [np.dot(e[max(0, k):len(e) + min(0, k)], m[max(0, -k):len(m) - max(0, k)])
              for k in lags]
        assert abs(lags[int(np.argmax(xc))]) <= 1


def test_envelope_normalise_to_and_1d(rng):
    fs = 1000.0
    _, _, raw = _am_noise(rng, fs, 3.0)
    own = emg_envelope(raw, fs)
    volts = emg_envelope(raw, fs, normalise_to=1.0)
    np.testing.assert_allclose(own, volts / volts.max(axis=0))
    given = emg_envelope(raw, fs, normalise_to=[2.0, 4.0])
    np.testing.assert_allclose(given, volts / [2.0, 4.0])
    one = emg_envelope(raw[:, 0], fs)
    assert one.shape == (raw.shape[0],)
    np.testing.assert_allclose(one, own[:, 0])
    no_band = emg_envelope(raw, fs, band=None)
    assert no_band.shape == raw.shape


def test_envelope_invalid(rng):
    raw = rng.standard_normal((2000, 2))
    with pytest.raises(ValueError, match=r"band = \(30, 300\) Hz .* fs/2 = 250 Hz \(fs = 500 Hz\)"):
        emg_envelope(raw, 500.0)
    with pytest.raises(ValueError, match=r"lowpass = 600.0 is outside the allowed range 0 < lowpass < 500"):
        emg_envelope(raw, 1000.0, lowpass=600.0)
    with pytest.raises(ValueError, match="fs = -1.0"):
        emg_envelope(raw, -1.0)
    bad = raw.copy()
    bad[10, 1] = np.inf
    with pytest.raises(ValueError, match=r"raw\[10, 1\] = inf is not finite"):
        emg_envelope(bad, 1000.0)
    flat = raw.copy()
    flat[:, 1] = 0.0
    with pytest.raises(ValueError, match=r"raw\[:, 1\] is flat"):
        emg_envelope(flat, 1000.0)
    with pytest.raises(ValueError, match=r"normalise_to\[0\] = 0.0"):
        emg_envelope(raw, 1000.0, normalise_to=[0.0, 1.0])
    with pytest.raises(ValueError, match="too few"):
        emg_envelope(raw[:5], 1000.0)


# --- spike trains ----------------------------------------------------------------------------

def test_cumulative_spike_train_from_indices_and_binary():
    units = [np.array([0, 3, 5]), np.array([3, 4]), np.array([1])]
    cst = cumulative_spike_train(units, 6, unit_to_muscle=[0, 0, 1])
    np.testing.assert_array_equal(cst, [[1, 0], [0, 1], [0, 0], [2, 0], [1, 0], [1, 0]])
    binary = np.zeros((6, 3))
    for u, idx in enumerate(units):
        binary[idx, u] = 1
    np.testing.assert_array_equal(cumulative_spike_train(binary, unit_to_muscle=[0, 0, 1]), cst)
    np.testing.assert_array_equal(cumulative_spike_train(binary)[:, 0], binary.sum(axis=1))
    assert cumulative_spike_train(binary, unit_to_muscle=[0, 0, 1], n_muscles=3)[:, 2].sum() == 0
    with pytest.raises(ValueError, match=r"spikes\[1\]\[1\] = 6 is outside the allowed range"):
        cumulative_spike_train([np.array([0]), np.array([2, 6])], 6)
    with pytest.raises(ValueError, match="n_samples is required"):
        cumulative_spike_train(units)
    with pytest.raises(ValueError, match=r"unit_to_muscle\[2\] = 3.0"):
        cumulative_spike_train(binary, unit_to_muscle=[0, 1, 3], n_muscles=2)


def test_cst_excitation_scaling_and_smoothing(rng):
    fs = 2048.0
    cst = rng.poisson(0.3, (4096, 2)).astype(float)
    cst[:, 1] = 0.0
    ex = cst_excitation(cst, fs)
    np.testing.assert_allclose(ex[:, 0], cst[:, 0] / cst[:, 0].max())
    assert np.all(ex[:, 1] == 0)                         # silent muscle stays zero
    sm = cst_excitation(cst, fs, smoothing_s=0.2)
    assert sm[:, 0].max() == pytest.approx(1.0) and sm.min() >= 0
    assert sm[:, 0].std() < ex[:, 0].std()               # smoother
    ref = cst_excitation(cst, fs, normalise_to=[10.0, 1.0])
    np.testing.assert_allclose(ref[:, 0], np.clip(cst[:, 0] / 10.0, 0, 1))
    # Smoothing is zero-phase: a single spike stays centred.
    spike = np.zeros((401, 1))
    spike[200] = 1
    assert int(np.argmax(cst_excitation(spike, 1000.0, smoothing_s=0.05))) == 200
    with pytest.raises(ValueError, match="smoothing_s = -0.1"):
        cst_excitation(cst, fs, smoothing_s=-0.1)


def test_spike_train_to_excitation():
    units = [np.array([0, 3]), np.array([3])]
    ex = spike_train_to_excitation(units, 1000.0, 5)
    np.testing.assert_allclose(ex[:, 0], [0.5, 0, 0, 1, 0])
