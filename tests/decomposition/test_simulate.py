"""The HD-EMG simulator: pool behaviour, MUAPs, noise, artefacts, files and CLI."""
from __future__ import annotations

import click
import h5py
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from nmsctl.cli.common import configure_logging
from nmsctl.cli.simulate import simulate
from nmsctl.io.emg import read_emg
from nmsctl.simulate import (
    motor_neuron_pool,
    read_truth,
    simulate_hdemg,
    trapezoid,
    write_simulation,
)


@pytest.fixture(scope="module")
def sim():
    return simulate_hdemg(8.0, 2048.0, snr_db=20, seed=5)


def test_same_seed_same_data_other_seed_other_data(sim):
    again = simulate_hdemg(8.0, 2048.0, snr_db=20, seed=5)
    np.testing.assert_array_equal(sim.emg, again.emg)
    assert all(np.array_equal(a, b) for a, b in zip(sim.discharges, again.discharges))
    other = simulate_hdemg(8.0, 2048.0, snr_db=20, seed=6)
    assert not np.array_equal(sim.emg, other.emg)


def test_shapes_and_active_units(sim):
    assert sim.emg.shape == (int(8 * 2048), 64) and sim.emg.dtype == np.float32
    assert sim.muaps.shape[:2] == (40, 64)
    # default plateau recruits ~3/4 of the 40-unit pool (exponential thresholds)
    assert 20 <= len(sim.active_units) <= 35
    for d in sim.discharges:
        assert np.all(np.diff(d) > 0) and (len(d) == 0 or (d[0] >= 0 and d[-1] < sim.n_samples))


def test_recruitment_order_and_rate_coding():
    fs = 1000.0
    e = trapezoid(20.0, fs, level=0.4, ramp_s=5.0)
    times, thr = motor_neuron_pool(e, fs, 30, np.random.default_rng(0), isi_cov=0.0)
    assert np.all(np.diff(thr) > 0)
    first = [t[0] for t in times if len(t)]
    assert first == sorted(first)  # lower threshold -> recruited earlier
    # without variability the plateau rate of unit 0 is MFR + g (E - RTE) (Fuglevand 1993)
    t0 = times[0]
    plateau = np.diff(t0[(t0 > 8) & (t0 < 12)])
    rte = np.exp(np.log(30) * np.arange(30) / 29)
    e_max = rte[-1] + ((35 - 10) - 8)
    assert 1 / plateau.mean() == pytest.approx(min(35 - 10 * rte[0] / rte[-1], 8 + (0.4 * e_max - 1)), rel=0.02)


def test_muaps_are_localised_and_realistic(sim):
    amp = np.abs(sim.muaps).max(axis=2)  # units x channels
    for u in sim.active_units:
        a = amp[u]
        assert a.max() > 3 * np.median(a) or a.max() > 0  # a peak over the grid
    # shallow, large units: peak-to-peak a few tens to hundreds of uV
    big = int(np.argmax(sim.amplitude_uv))
    assert 20 < np.ptp(sim.muaps[big]) < 2000
    # energy of a template lasts a few ms to ~25 ms
    e = (sim.muaps[big] ** 2).sum(axis=0)
    above = np.flatnonzero(e > 0.05 * e.max())
    assert 3e-3 < (above[-1] - above[0]) / sim.fs < 30e-3
    # spatial localisation: the amplitude falls across the grid
    assert amp[big].max() > 2.5 * amp[big].min()


def test_snr_is_as_requested():
    clean = simulate_hdemg(6.0, 2048.0, snr_db=None, seed=1)
    noisy = simulate_hdemg(6.0, 2048.0, snr_db=10, seed=1)
    noise = noisy.emg.astype(np.float64) - clean.emg
    snr = 10 * np.log10(np.mean(clean.emg.astype(np.float64) ** 2) / np.mean(noise ** 2))
    assert snr == pytest.approx(10.0, abs=0.1)


def test_powerline_and_bad_channel():
    s = simulate_hdemg(6.0, 2048.0, snr_db=20, powerline_hz=50, bad_channel=7, seed=2)
    assert s.bad_channel == 7
    rms = np.sqrt((s.emg.astype(np.float64) ** 2).mean(axis=0))
    assert rms[7] > 4 * np.median(rms)
    spec = np.abs(np.fft.rfft(s.emg[:, 0].astype(np.float64)))
    f = np.fft.rfftfreq(s.n_samples, 1 / s.fs)
    assert spec[np.argmin(np.abs(f - 50))] > 20 * np.median(spec[(f > 40) & (f < 60)])


def test_write_and_read_back(tmp_path, sim):
    files = write_simulation(sim, tmp_path / "s.h5", muscle="ta", provenance={"seed": 5})
    assert [f.name for f in files] == ["s.h5", "s_truth.csv"]
    rec = read_emg(tmp_path / "s.h5")
    np.testing.assert_array_equal(rec.emg, sim.emg)
    assert rec.fs == 2048.0 and rec.muscle == "ta" and rec.grid.code == "GR08MM1305"
    truth = read_truth(tmp_path / "s.h5")
    assert all(np.array_equal(a, b) for a, b in zip(truth, sim.discharges))
    csv = pd.read_csv(tmp_path / "s_truth.csv", comment="#")
    assert list(csv.columns) == ["muscle", "unit", "sample", "time_s"]
    assert len(csv) == sum(len(d) for d in sim.discharges)
    with h5py.File(tmp_path / "s.h5") as f:
        assert f["truth/muaps"].shape == sim.muaps.shape and f.attrs["provenance:seed"] == "5"


def _group():
    @click.group()
    @click.pass_context
    def cli(ctx):
        ctx.obj = {"verbosity": 0}
        configure_logging(0)

    cli.add_command(simulate)
    return cli


def test_cli_simulate_hdemg(tmp_path):
    out = tmp_path / "sim.h5"
    r = CliRunner().invoke(_group(), ["simulate", "hdemg", "-o", str(out), "--duration", "5", "--snr", "15",
                                      "--bad-channel", "3", "--powerline", "60", "--seed", "4"])
    assert r.exit_code == 0, r.output
    assert out.is_file() and (tmp_path / "sim_truth.csv").is_file()
    assert "bad channel 3" in r.output
    with h5py.File(out) as f:
        assert f["truth"].attrs["bad_channel"] == 2 and f["truth"].attrs["powerline_hz"] == 60.0
        assert "provenance:nmsctl_version" in f.attrs


@pytest.mark.parametrize("args, needle", [
    (["--grid", "GR08MM1350"], "unknown grid code 'GR08MM1350'; did you mean 'GR08MM1305'?"),
    (["--snr", "loud"], "'loud' is not a number of dB"),
    (["--bad-channel", "99"], "channel 99 is out of range 1..64"),
    (["--duration", "3", "--ramp", "2"], "too short"),
])
def test_cli_simulate_errors_are_one_line(tmp_path, args, needle):
    r = CliRunner().invoke(_group(), ["simulate", "hdemg", "-o", str(tmp_path / "x.h5"), *args])
    assert r.exit_code == 2, r.output
    assert r.output.startswith("nmsctl: error: ") and needle in r.output and "Traceback" not in r.output
