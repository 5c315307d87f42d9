"""Motor-unit properties against the simulator's truth and against openhdemg's own functions."""
from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from cases import openhdemg_testfile
from openhdemg_peer import load_openhdemg

from nmsctl.analysis.units import (
    conduction_velocity,
    discharge_properties,
    double_differential,
    plateau_from_force,
    unit_properties,
)
from nmsctl.io.emg import read_emg
from nmsctl.simulate.hdemg import simulate_hdemg


@pytest.fixture(scope="module")
def sim():
    return simulate_hdemg(duration_s=12, n_units=30, snr_db=20, seed=1, level=0.3)


def _fuglevand_rates(n_units, level, rr=30.0, mfr=8.0, pfr1=35.0, pfrd=10.0, gain=1.0):
    """Plateau rates of the Fuglevand et al. (1993) pool, written from the paper's equations."""
    rte = np.exp(np.log(rr) * np.arange(n_units) / (n_units - 1))
    pfr = pfr1 - pfrd * rte / rte[-1]
    e_max = rte[-1] + (pfr[-1] - mfr) / gain
    return np.minimum(pfr, mfr + gain * (level * e_max - rte))


def test_properties_of_simulated_units(sim):
    act = sim.active_units
    d = [sim.discharges[i] for i in act]
    pl = plateau_from_force(sim.excitation, sim.fs)
    # the trapezoid's plateau is 2.5 s .. 9.5 s; the 0.5 s smoothing rounds its corners
    assert abs(pl[0] / sim.fs - 2.5) < 0.3 and abs(pl[1] / sim.fs - 9.5) < 0.3
    df = unit_properties(d, sim.fs, emg=sim.emg, grid=sim.grid, force=sim.excitation, plateau=pl)
    assert len(df) == len(act) >= 20
    # recruitment threshold: the excitation at the first discharge is the unit's threshold
    # (the ramp rises 0.3 / 2 s, i.e. 7e-5 per sample)
    assert np.max(np.abs(df.rt_abs - sim.thresholds[act])) < 2e-4
    assert np.allclose(df.rt_pct_max, 100 * df.rt_abs / sim.excitation.max())
    # plateau rate: 1 / mean interval is the model's rate; the mean of 1/ISI is higher by
    # about CoV^2 (Jensen), 4 % for CoV 0.2
    isi_rate = [1 / np.mean(np.diff(x[(x >= pl[0]) & (x <= pl[1])]) / sim.fs) for x in d]
    want = _fuglevand_rates(30, 0.3)[act]
    assert np.max(np.abs(np.array(isi_rate) / want - 1)) < 0.06
    assert np.all((df.rate_plateau_hz / want > 1.0) & (df.rate_plateau_hz / want < 1.12))
    assert np.all(np.abs(df.cov_isi_plateau_pct - 20.0) < 5.0)  # simulated CoV 0.2
    # conduction velocity of the simulator's MUAPs (double differentials along the fibres)
    ok = np.isfinite(df.cv_m_s)
    assert ok.mean() >= 0.9
    err = np.abs(df.cv_m_s[ok] / sim.cv_m_s[act][ok] - 1)
    print(f"\nCV relative error: median {np.median(err):.3f}, max {np.max(err):.3f} ({ok.sum()} units)")
    assert np.median(err) < 0.05 and np.max(err) < 0.10
    # the MUAP is largest over the unit: lateral position within one IED (units under the grid)
    across = sim.grid.positions_mm(64)[:, 1]
    centre = np.nanmean(across)
    under = np.abs(sim.lateral_mm[act]) < (np.nanmax(across) - centre)
    assert np.all(np.abs(df.centroid_column_mm[under] - centre - sim.lateral_mm[act][under]) < sim.grid.ied_mm)
    # the p2p grows with the simulated amplitude (depth attenuates it)
    assert np.corrcoef(np.log(df.p2p_max_uv), np.log(sim.amplitude_uv[act]))[0, 1] > 0.8


def test_conduction_velocity_needs_a_propagating_run(sim):
    grid = sim.grid
    flat = np.zeros((64, 103))
    assert np.isnan(conduction_velocity(flat, grid, sim.fs)["cv_m_s"])
    # a standing (non-propagating) potential: the same waveform on every channel
    t = np.arange(103)
    wave = np.exp(-0.5 * ((t - 50) / 3.0) ** 2)
    standing = np.tile(wave, (64, 1)) * (1 + 0.1 * np.arange(64))[:, None]
    assert np.isnan(conduction_velocity(standing, grid, sim.fs)["cv_m_s"])


def test_discharge_properties_edge_cases():
    out = discharge_properties([np.array([], int), np.array([100, 300])], 1000.0, force=np.linspace(0, 1, 1000))
    assert out["n_discharges"].tolist() == [0, 2]
    assert np.isnan(out["rate_all_hz"][0]) and out["rate_all_hz"][1] == pytest.approx(5.0)
    assert np.isnan(out["cov_isi_all_pct"][1])  # one interval: no variability
    assert out["rt_abs"][1] == pytest.approx(100 / 999) and out["dert_abs"][1] == pytest.approx(300 / 999)


@pytest.fixture(scope="module")
def real():
    rec = read_emg(openhdemg_testfile())
    analysis, tools, mathtools = load_openhdemg()
    return rec, analysis, mathtools


def test_against_openhdemg_on_its_test_recording(real):
    rec, an, mt = real
    f = rec.force  # "acquired data[ %(MVC)]": already % of MVC, so MVC = 100
    pl = plateau_from_force(f, rec.fs)
    df = unit_properties(rec.reference, rec.fs, emg=rec.emg, grid=rec.grid, force=f, mvc=100.0, plateau=pl,
                         sources=rec.reference_sources.T)
    emgfile = {"NUMBER_OF_MUS": len(rec.reference), "MUPULSES": [np.asarray(r) for r in rec.reference],
               "REF_SIGNAL": pd.DataFrame(f), "FSAMP": rec.fs, "IPTS": pd.DataFrame(rec.reference_sources),
               "EMG_LENGTH": rec.n_samples}
    with _no_warning_check():  # openhdemg warns about pandas idioms
        dr = an.compute_dr(emgfile, start_steady=pl[0], end_steady=pl[1])
        th = an.compute_thresholds(emgfile, mvc=100.0)
        cov = an.compute_covisi(emgfile, start_steady=pl[0], end_steady=pl[1])
    # same definitions: identical to rounding
    np.testing.assert_allclose(df.rate_all_hz, dr.DR_all, rtol=1e-12)
    np.testing.assert_allclose(df.rate_rec_hz, dr.DR_rec, rtol=1e-12)
    np.testing.assert_allclose(df.rate_derec_hz, dr.DR_derec, rtol=1e-12)
    np.testing.assert_allclose(df.cov_isi_all_pct, cov.COVisi_all, rtol=1e-12)
    np.testing.assert_allclose(df.rt_abs, th.abs_RT, rtol=1e-6)
    np.testing.assert_allclose(df.dert_pct_max, th.rel_DERT, rtol=1e-6)
    # plateau: we use intervals with both discharges inside the window; openhdemg's DR also
    # takes the interval that ends at the first discharge after it, its CoV the one that ends
    # at the first discharge inside it
    assert np.max(np.abs(df.rate_plateau_hz - dr.DR_all_steady)) < 0.1
    assert np.max(np.abs(df.cov_isi_plateau_pct - cov.COVisi_steady)) < 1.0
    # SIL: openhdemg's compute_sil on the reference sources, at the same (peak-aligned) discharges
    lags = df.source_lag.astype(int).to_numpy()
    assert np.all(lags == lags[0]) and lags[0] == -8  # the file marks discharges 8 samples after the peaks
    pulses = [np.asarray(r) + lags[0] for r in rec.reference]
    sil_ohd = np.array([mt.compute_sil(emgfile["IPTS"][k], pulses[k]) for k in range(5)])
    np.testing.assert_allclose(df.sil_centroid, sil_ohd, rtol=1e-9)
    sil_sq = np.array([mt.compute_sil(emgfile["IPTS"][k], pulses[k], ignore_negative_ipts=True) for k in range(5)])
    assert np.max(np.abs(df.sil - sil_sq)) < 0.02  # s|s| against peaks vs against all samples
    pnr_ohd = np.array([mt.compute_pnr(emgfile["IPTS"][k], pulses[k], rec.fs) for k in range(5)])
    assert np.max(np.abs(df.pnr_db - pnr_ohd)) < 4.0  # different definitions (see the README)
    # conduction velocity: openhdemg's MLE (mle_cv_est) on the channels our method chose
    templates = df.attrs["templates"]
    for k in range(5):
        c = conduction_velocity(templates[k], rec.grid, rec.fs)
        dd = double_differential(templates[k], rec.grid)[c["cv_line"], c["cv_first"]:c["cv_first"] + c["cv_channels"]]
        d0 = np.mean([np.argmax(np.correlate(dd[j + 1], dd[j], "full")) - (dd.shape[1] - 1) for j in range(len(dd) - 1)])
        cv_ohd, _ = mt.mle_cv_est(dd, float(d0), rec.grid.ied_mm, rec.fs)
        assert abs(abs(cv_ohd) - c["cv_m_s"]) < 0.05 * c["cv_m_s"], (k, cv_ohd, c)
        assert 3.0 < c["cv_m_s"] < 5.5  # vastus lateralis: about 4 m/s


class _no_warning_check:
    def __enter__(self):
        import warnings
        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore")

    def __exit__(self, *exc):
        self._w.__exit__(*exc)
