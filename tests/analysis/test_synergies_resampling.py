"""`nmsctl analyze synergies`: the smoothed CSTs are resampled to exactly --rate (not decimated
by round(fs / rate): 102.4 Hz for 100 Hz at 2048 Hz), the rank search stops at the chosen rank
(and says which ranks were fitted), and muscles without units are a clear message."""
from __future__ import annotations

import warnings

import h5py
import numpy as np
import pandas as pd
import pytest
from analyze_cases import run

from nmsctl.analysis import synergies as syn
from nmsctl.excitation import cst_excitation, cumulative_spike_train
from nmsctl.io.sto import read_table

FS = 2048.0


def steady(rng, dur, rate=10.0, cov=0.15, start=0.2):
    isi = np.clip(rng.normal(1 / rate, cov / rate, int(2 * dur * rate)), 0.02, None)
    t = start + np.cumsum(isi)
    return np.round(t[t < dur - 0.2] * FS).astype(np.int64)


def write_decomposition(path, muscles, n, start_sample=0):
    """decomposition.h5 in `nmsctl decompose`'s layout: {muscle: [discharge samples per unit]}."""
    with h5py.File(path, "w") as f:
        for name, units in muscles.items():
            g = f.create_group(name)
            g.attrs.update({"muscle": name, "fs": FS, "n_samples": n, "start_sample": start_sample, "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)]).astype(np.int64) \
                if units else np.zeros(0, np.int64)
            g["discharge_sample"] = (np.concatenate(units) + start_sample) if units else np.zeros(0, np.int64)
            g["n_discharges"] = np.array([len(u) for u in units], dtype=np.int64)


def test_activations_are_at_exactly_the_requested_rate(tmp_path, rng):
    """One muscle: rank 1, W = [1], so the activation is the resampled smoothed CST itself."""
    dur, a = 10.0, 1000
    n = int(dur * FS)
    # a slowly modulated population: rate 8..14 Hz over the record
    units = [steady(rng, dur, rate=r) for r in (8.0, 10.0, 12.0, 14.0)]
    dec = tmp_path / "dec"
    dec.mkdir()
    write_decomposition(dec / "decomposition.h5", {"m": units}, n, start_sample=a)
    run("analyze", "synergies", dec, "-o", tmp_path / "syn", "--rate", "100")
    t = read_table(tmp_path / "syn" / "synergy_activations.sto")
    np.testing.assert_allclose(np.diff(t.time), 0.01, rtol=0, atol=1e-9)
    assert t.time[0] == pytest.approx(a / FS, abs=1e-12) and len(t.time) == int(np.ceil(n * 25 / 512))
    header = (tmp_path / "syn" / "synergy_activations.sto").read_text().split("endheader")[0]
    assert "rate_hz=100.0" in header
    # independently: the smoothed CST at the EMG rate, read at the exact output times
    x = cst_excitation(cumulative_spike_train(units, n), FS, smoothing_s=0.4)[:, 0]
    want = np.interp(t.time, (a + np.arange(n)) / FS, x)
    inner = (t.time > a / FS + 0.5) & (t.time < (a + n) / FS - 0.5)
    scale = want.max() / t.data[:, 0].max()  # (NMF's unit-norm W: H carries the scale, W = [1])
    assert np.max(np.abs(t.data[inner, 0] * scale - want[inner])) < 0.01


def test_a_rate_above_the_emg_rate_is_exit_2(tmp_path, rng):
    dec = tmp_path / "dec"
    dec.mkdir()
    write_decomposition(dec / "decomposition.h5", {"m": [steady(rng, 5.0)]}, int(5 * FS))
    r = run("analyze", "synergies", dec, "-o", tmp_path / "syn", "--rate", "5000", code=2)
    assert "5000 Hz is above the EMG rate of 2048 Hz" in r.output and not (tmp_path / "syn").exists()


def test_rank_search_stops_at_the_chosen_rank(monkeypatch, rng):
    """Six muscles from two synergies: rank 2 is chosen after fitting ranks 1 and 2 only."""
    t = np.linspace(0, 4, 400)
    H = np.array([np.sin(np.pi * t) ** 2 * (t % 2 < 1), np.sin(np.pi * t) ** 2 * (t % 2 >= 1)])  # alternating bursts
    W = np.array([[1.0, 0.1], [0.8, 0.0], [0.6, 0.2], [0.1, 1.0], [0.0, 0.7], [0.2, 0.9]])
    X = W @ H + 0.01 * rng.random((6, 400))
    fitted = []
    real = syn.nmf

    def counting(X, k, **kw):
        fitted.append(k)
        return real(X, k, **kw)

    monkeypatch.setattr(syn, "nmf", counting)
    m = syn.Synergies(vaf_threshold=0.95).fit(X)
    assert m.n_modules_ == 2 and fitted == [1, 2] and list(m.ranks_) == [1, 2] and len(m.vaf_curve_) == 2
    assert m.vaf_curve_[1] == pytest.approx(syn.vaf(X, m.weights_, m.activations_))
    fitted.clear()
    full = syn.Synergies(vaf_threshold=0.95, all_ranks=True).fit(X)
    assert fitted == [1, 2, 3, 4, 5, 6] and full.n_modules_ == 2 and np.allclose(full.vaf_curve_[:2], m.vaf_curve_)


def test_muscles_without_units_are_a_message_not_nan(tmp_path, rng):
    dur = 6.0
    n = int(dur * FS)
    dec = tmp_path / "dec"
    dec.mkdir()
    write_decomposition(dec / "decomposition.h5", {"a": [steady(rng, dur), steady(rng, dur)], "b": []}, n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning on the way
        r = run("analyze", "synergies", dec, "-o", tmp_path / "syn")
    assert "warning: 1 of 2 muscles have no discharge in the common span and are left out of the synergies: 'b'" \
        in r.output, r.output
    v = pd.read_csv(tmp_path / "syn" / "synergy_vaf.csv", comment="#")
    assert v.vaf.notna().all()
    assert list(pd.read_csv(tmp_path / "syn" / "synergy_weights.csv", comment="#").muscle) == ["a"]
    write_decomposition(dec / "decomposition.h5", {"a": [], "b": []}, n)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = run("analyze", "synergies", dec, "-o", tmp_path / "syn2", code=2)
    lines = [ln for ln in r.output.splitlines() if ln.startswith("nmsctl: error:")]
    assert len(lines) == 1 and "no muscle has a discharge" in lines[0] and "nothing to factorise" in lines[0], r.output
    assert "nan" not in r.output.lower() and not (tmp_path / "syn2").exists()
