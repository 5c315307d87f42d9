"""``nmsctl analyze``: the commands, their files and their errors."""
from __future__ import annotations

import h5py
import numpy as np
import pandas as pd
from cases import openhdemg_testfile
from click.testing import CliRunner

from nmsctl.cli.main import cli
from nmsctl.io.sto import read_table
from nmsctl.simulate.pools import band_noise, lif_pool

FS = 2048.0


def _run(*args, code=0):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    assert r.exit_code == code, r.output
    return r


def _decomposition(path, rng, dur=20.0):
    """A decomposition.h5 in `nmsctl decompose`'s layout, from LIF pools: muscles a and b share a
    beta-band input, c has none."""
    n = int(dur * FS)
    beta = band_noise(n, FS, (15, 35), rng, rms=0.15)
    pools = {"a": lif_pool(6, dur, FS, rng, common=beta), "b": lif_pool(6, dur, FS, rng, common=beta),
             "c": lif_pool(6, dur, FS, rng)}
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        for name, units in pools.items():
            g = f.create_group(name)
            g.attrs.update({"muscle": f"muscle_{name}", "fs": FS, "n_samples": n, "start_sample": 0, "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
            g["discharge_sample"] = np.concatenate(units)
            g["n_discharges"] = np.array([len(u) for u in units])
    return pools


def test_units_of_the_reference_decomposition(tmp_path):
    out = tmp_path / "units"
    r = _run("analyze", "units", "--emg", openhdemg_testfile(), "--reference", "--mvc", 100, "-o", out)
    assert "5 units" in r.output
    head = (out / "unit_properties.csv").read_text().splitlines()
    assert head[0].startswith("# nmsctl_version") and any(h.startswith("# input:") for h in head)
    df = pd.read_csv(out / "unit_properties.csv", comment="#")
    assert len(df) == 5 and df.cv_m_s.between(3, 5.5).all() and (df.source_lag == -8).all()
    with h5py.File(out / "muap_templates.h5") as f:
        assert f["Vastus_Lateralis"].shape == (5, 64, 103)


def test_coherence_synergies_twitch_commands(tmp_path, rng):
    dec = tmp_path / "dec"
    dec.mkdir()
    _decomposition(dec / "decomposition.h5", rng)
    _run("analyze", "coherence", dec, "-o", tmp_path / "coh", "--iterations", 10)
    bands = pd.read_csv(tmp_path / "coh" / "coherence_bands.csv", comment="#").set_index(["pair", "band"])
    shared = bands.loc[("muscle_a:muscle_b", "beta")]
    assert shared.fraction_above_cl > 0.5 and shared.area_above_cl > 1.0  # 6 units, 20 s: less than 12 units, 40 s
    assert bands.loc[("muscle_a:muscle_c", "beta")].area_above_cl < 0.1 * shared.area_above_cl
    spec = pd.read_csv(tmp_path / "coh" / "coherence.csv", comment="#")
    assert set(spec.pair) == {"muscle_a", "muscle_b", "muscle_c", "muscle_a:muscle_b", "muscle_a:muscle_c",
                              "muscle_b:muscle_c"}
    r = _run("analyze", "units", dec, "--emg", openhdemg_testfile(), "-o", tmp_path / "u", code=2)
    assert "3 grids" in r.output and "leave --emg out" in r.output
    r = _run("analyze", "synergies", dec, "-o", tmp_path / "syn")
    assert "modules" in r.output
    w = pd.read_csv(tmp_path / "syn" / "synergy_weights.csv", comment="#")
    assert list(w.muscle) == ["muscle_a", "muscle_b", "muscle_c"]
    t = read_table(tmp_path / "syn" / "synergy_activations.sto")
    assert t.data.shape[1] == w.shape[1] - 1 and (t.data >= 0).all()
    v = pd.read_csv(tmp_path / "syn" / "synergy_vaf.csv", comment="#")
    # ranks fitted up to the chosen one (the last row); --all-ranks fits all three
    assert list(v.n_modules) == list(range(1, w.shape[1])) and list(v.chosen) == [False] * (len(v) - 1) + [True]
    _run("analyze", "synergies", dec, "-o", tmp_path / "syn_all", "--all-ranks")
    v = pd.read_csv(tmp_path / "syn_all" / "synergy_vaf.csv", comment="#")
    assert len(v) == 3 and v.vaf.iloc[-1] > 0.99
    # twitch: thresholds from a properties table
    props = pd.DataFrame([{"muscle": f"muscle_{m}", "unit": k, "rt_pct_max": 5.0 + 10 * k} for m in "abc" for k in range(6)])
    props.to_csv(tmp_path / "props.csv", index=False)
    _run("analyze", "twitch", dec, "--properties", tmp_path / "props.csv", "-o", tmp_path / "tw")
    t = read_table(tmp_path / "tw" / "mu_twitch.sto")
    assert t.labels == ["muscle_a", "muscle_b", "muscle_c"] and np.allclose(t.data.max(axis=0), 1.0)
    # a unit without a threshold: one line per problem, exit 2
    props.iloc[:-2].to_csv(tmp_path / "props2.csv", index=False)
    r = _run("analyze", "twitch", dec, "--properties", tmp_path / "props2.csv", "-o", tmp_path / "tw2", code=2)
    assert r.output.count("no recruitment threshold") == 2 and not (tmp_path / "tw2").exists()


def test_errors(tmp_path):
    r = _run("analyze", "units", "--reference", "-o", tmp_path / "x", code=2)
    assert "--reference" in r.output and "needs --emg" in r.output
    (tmp_path / "empty").mkdir()
    r = _run("analyze", "coherence", tmp_path / "empty", "-o", tmp_path / "y", code=2)
    assert "no decomposition.h5" in r.output


def test_two_grids_of_one_muscle_are_pooled_and_a_shared_unit_counted_once(tmp_path, rng):
    """Grids 'a1' and 'a2' over one muscle share three units (a2 sees them 2 samples later, with a
    lower SIL): coherence, synergies and twitches work per muscle on the units counted once."""
    dur = 10.0
    n = int(dur * FS)
    beta = band_noise(n, FS, (15, 35), rng, rms=0.15)
    a1 = lif_pool(6, dur, FS, rng, common=beta)
    a2 = [np.clip(u + 2, 0, n - 1) for u in a1[:3]] + lif_pool(2, dur, FS, rng, common=beta)
    b = lif_pool(6, dur, FS, rng)
    dec = tmp_path / "dec"
    dec.mkdir()
    with h5py.File(dec / "decomposition.h5", "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        for name, muscle, units, sil in (("a1", "ma", a1, 0.95), ("a2", "ma", a2, 0.9), ("b", "mb", b, 0.95)):
            g = f.create_group(name)
            g.attrs.update({"muscle": muscle, "fs": FS, "n_samples": n, "start_sample": 0, "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
            g["discharge_sample"] = np.concatenate(units)
            g["n_discharges"] = np.array([len(u) for u in units])
            g["sil"] = np.full(len(units), sil)
    _run("analyze", "coherence", dec, "-o", tmp_path / "coh", "--iterations", 5)
    spec = pd.read_csv(tmp_path / "coh" / "coherence.csv", comment="#")
    assert set(spec.pair) == {"ma", "mb", "ma:mb"}
    _run("analyze", "synergies", dec, "-o", tmp_path / "syn")
    assert list(pd.read_csv(tmp_path / "syn" / "synergy_weights.csv", comment="#").muscle) == ["ma", "mb"]
    props = pd.DataFrame([{"muscle": m, "grid": g, "unit": k, "rt_pct_max": 5.0 + 10 * k}
                          for g, m, units in (("a1", "ma", a1), ("a2", "ma", a2), ("b", "mb", b))
                          for k in range(len(units))])
    props.to_csv(tmp_path / "props.csv", index=False)
    _run("analyze", "twitch", dec, "--properties", tmp_path / "props.csv", "-o", tmp_path / "tw")
    t = read_table(tmp_path / "tw" / "mu_twitch.sto")
    assert t.labels == ["ma", "mb"]
    used = pd.read_csv(tmp_path / "tw" / "twitch_parameters.csv", comment="#")
    # a1's six units, a2's two of its own (its first three are a1's), b's six
    assert list(zip(used.grid, used.unit)) == [("a1", k) for k in range(6)] + [("a2", 3), ("a2", 4)] + [
        ("b", k) for k in range(6)]
    # without a grid column the unit numbers of one muscle's two grids are ambiguous: exit 2
    props.drop(columns="grid").to_csv(tmp_path / "props_nogrid.csv", index=False)
    r = _run("analyze", "twitch", dec, "--properties", tmp_path / "props_nogrid.csv", "-o", tmp_path / "tw2", code=2)
    assert "no column grid, but muscle 'ma' has several grids" in r.output and not (tmp_path / "tw2").exists()
    # the unit properties name the grid of each unit
    _run("analyze", "units", dec, "-o", tmp_path / "u")
    u = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    assert list(u.columns[:3]) == ["muscle", "grid", "unit"] and list(u.grid) == ["a1"] * 6 + ["a2"] * 5 + ["b"] * 6


def test_twitch_matches_grids_and_muscles_named_like_numbers_or_na(tmp_path, rng):
    """Grid and muscle names may be digits or 'NA' (valid setup names): the unit_properties.csv
    that `nmsctl analyze units` writes must still match them (pandas would read 1 or NaN)."""
    dur = 5.0
    n = int(dur * FS)
    pools = {"1": ("NA", lif_pool(4, dur, FS, rng)), "2": ("7", lif_pool(4, dur, FS, rng))}
    dec = tmp_path / "dec"
    dec.mkdir()
    with h5py.File(dec / "decomposition.h5", "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        for name, (muscle, units) in pools.items():
            g = f.create_group(name)
            g.attrs.update({"muscle": muscle, "fs": FS, "n_samples": n, "start_sample": 0, "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
            g["discharge_sample"] = np.concatenate(units)
            g["n_discharges"] = np.array([len(u) for u in units])
    _run("analyze", "units", dec, "-o", tmp_path / "u")
    props = pd.read_csv(tmp_path / "u" / "unit_properties.csv", comment="#")
    props["rt_pct_max"] = 5.0 + np.arange(len(props))
    props.to_csv(tmp_path / "props.csv", index=False)
    _run("analyze", "twitch", dec, "--properties", tmp_path / "props.csv", "-o", tmp_path / "tw")
    assert read_table(tmp_path / "tw" / "mu_twitch.sto").labels == ["NA", "7"]
    used = pd.read_csv(tmp_path / "tw" / "twitch_parameters.csv", comment="#", dtype=str, keep_default_na=False)
    assert list(zip(used.muscle, used.grid)) == [("NA", "1")] * 4 + [("7", "2")] * 4


def test_pooling_grids_cropped_differently_keeps_a_shared_unit_where_only_one_grid_recorded(rng):
    """Grid 'a' recorded all 10 s, grid 'b' only the last 2 s, with a higher SIL: the unit both
    found is one unit (compared where both recorded, RoA 1 there though 0.2 over a's record), and
    its pooled train keeps a's discharges before b's start (twitches use the whole record)."""
    from nmsctl.analysis.pooling import pool_by_muscle
    from nmsctl.io.analysis_io import UnitSet

    dur = 10.0
    n = int(dur * FS)
    units = lif_pool(2, dur, FS, rng)
    b0 = int(8.0 * FS)
    a = UnitSet("a", "m", FS, n, 0, [u.copy() for u in units], sil=np.array([0.9, 0.9]))
    b = UnitSet("b", "m", FS, n - b0, b0, [units[0][units[0] >= b0]], sil=np.array([0.95]))
    (pool,) = pool_by_muscle([a, b])
    assert pool.n_duplicates == 1 and sorted(pool.origins) == [("a", 1), ("b", 0)]
    shared = pool.discharges[pool.origins.index(("b", 0))]
    np.testing.assert_array_equal(shared, units[0])  # b's discharges, and a's before 8 s
    assert (pool.start_sample, pool.end_sample) == (b0, n)  # coherence: the span both recorded


def test_grids_of_one_muscle_sharing_no_span_still_give_twitches_and_other_muscles(tmp_path, rng):
    """Grid 'a' recorded the first half of the trial, 'b' the second, over one muscle: twitches
    (over the whole record) and coherence of the other muscle are computed; only the muscle's
    own coherence, which needs its units recorded together, is skipped."""
    dur = 10.0
    n = int(dur * FS)
    half = n // 2
    units = lif_pool(4, dur, FS, rng)
    other = lif_pool(4, dur, FS, rng)
    dec = tmp_path / "dec"
    dec.mkdir()
    with h5py.File(dec / "decomposition.h5", "w") as f:
        f.attrs["format"] = "nmsctl decomposition 1"
        for name, muscle, trains, start, length in (
                ("a", "m", [u[u < half] for u in units], 0, half),
                ("b", "m", [u[u >= half] for u in units], half, n - half), ("c", "o", other, 0, n)):
            g = f.create_group(name)
            g.attrs.update({"muscle": muscle, "fs": FS, "n_samples": length, "start_sample": start, "source_file": ""})
            g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(trains)])
            g["discharge_sample"] = np.concatenate(trains)
            g["n_discharges"] = np.array([len(u) for u in trains])
    props = pd.DataFrame([{"muscle": m, "grid": g, "unit": k, "rt_pct_max": 5.0 + 10 * k}
                          for g, m in (("a", "m"), ("b", "m"), ("c", "o")) for k in range(4)])
    props.to_csv(tmp_path / "props.csv", index=False)
    _run("analyze", "twitch", dec, "--properties", tmp_path / "props.csv", "-o", tmp_path / "tw")
    t = read_table(tmp_path / "tw" / "mu_twitch.sto")
    assert t.labels == ["m", "o"] and t.time.size == n
    assert t.data[: half // 2, 0].max() > 0 and t.data[half + half // 2:, 0].max() > 0  # both halves
    r = _run("analyze", "coherence", dec, "-o", tmp_path / "coh", "--iterations", 5)
    assert "m: no common recorded span, skipped" in r.output
    assert set(pd.read_csv(tmp_path / "coh" / "coherence.csv", comment="#").pair) == {"o"}
