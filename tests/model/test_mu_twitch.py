"""Motor-unit-specific twitch model against the single-filter CST model on the simulator's force.

The simulator knows every unit's twitch (Fuglevand et al. 1993 pool: peak force and contraction
time by recruitment order) and sums them in continuous time (``nmsctl.simulate.force``). The
MU-specific model only sees the discharges and the force channel: each unit's twitch comes from
its recruitment threshold measured on that channel (``motor_unit_twitch_parameters``). The CST
model gets one Eq. 1 filter (critically damped, c1 = c2) per muscle and is given its *best*
contraction time on a grid. Both get their least-squares gain.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from nmsctl.activation import motor_unit_twitch_force, motor_unit_twitch_parameters
from nmsctl.analysis.units import discharge_properties
from nmsctl.simulate.force import pool_force, pool_twitches
from nmsctl.simulate.hdemg import simulate_hdemg, trapezoid

FS = 2048.0


def _fit(y, yh):
    """R² and RMSE / range after the least-squares gain."""
    yh = yh * (yh @ y) / (yh @ yh)
    return 1 - np.sum((y - yh) ** 2) / np.sum((y - y.mean()) ** 2), np.sqrt(np.mean((y - yh) ** 2)) / np.ptp(y)


def _best_cst(force, units, n):
    cst = np.zeros(n)
    for d in units:
        np.add.at(cst, d, 1.0)
    best = None
    for T in np.linspace(0.02, 0.30, 29):
        p = np.exp(-1.0 / (T * FS))
        r = _fit(force, lfilter([0.0, p], [1.0, -2.0 * p, p * p], cst))
        if best is None or r[0] > best[0][0]:
            best = (r, T)
    return best


@pytest.fixture(scope="module")
def pool():
    dur = 16.0
    sim = simulate_hdemg(duration_s=dur, n_units=60, snr_db=20, seed=3, level=0.4, ramp_s=3.0,
                         excitation=trapezoid(dur, FS, 0.4, ramp_s=3.0))
    P, T = pool_twitches(60)
    force = pool_force(sim.discharge_times, FS, sim.n_samples, P, T)
    return sim, P, T, force


def test_twitch_filter_is_fuglevands_twitch():
    T = 0.05
    f = motor_unit_twitch_force([np.array([100])], FS, 1000, [2.0], [T], saturation=False)[:, 0]
    t = (np.arange(1000) - 100) / FS
    np.testing.assert_allclose(f, np.where(t >= 0, 2 * t / T * np.exp(1 - t / T), 0.0), atol=1e-9)
    # and the continuous-time truth agrees with the sample-based filter at sample-aligned times
    g = pool_force([np.array([100 / FS])], FS, 1000, [2.0], [T], saturation=False)
    np.testing.assert_allclose(f, g, atol=2e-4 * 2.0)  # the truth truncates each twitch after 12 T


def test_parameters_follow_the_size_principle():
    P, T = motor_unit_twitch_parameters([0.0, 1.0, 10.0, 100.0])
    assert P[0] == P[1] == 1.0 and P[-1] == pytest.approx(100.0) and P[2] == pytest.approx(10.0)
    assert T[0] == pytest.approx(0.090) and T[-1] == pytest.approx(0.030) and np.all(np.diff(T) <= 0)
    P2, _ = motor_unit_twitch_parameters(np.exp(np.linspace(0, np.log(30), 5)), exponent=np.log(100) / np.log(30))
    assert P2[-1] == pytest.approx(100.0)  # Fuglevand's RR = 30 -> RP = 100
    with pytest.raises(ValueError):
        motor_unit_twitch_parameters([0.0, 0.0])


def test_mu_specific_beats_single_filter_cst_on_true_discharges(pool):
    sim, P, T, force = pool
    act = sim.active_units
    units = [sim.discharges[i] for i in act]
    props = discharge_properties(units, FS, force=force)
    Pe, Te = motor_unit_twitch_parameters(props["rt_pct_max"])
    mu = _fit(force, motor_unit_twitch_force(units, FS, sim.n_samples, Pe, Te)[:, 0])
    (cst, t_best) = _best_cst(force, units, sim.n_samples)
    print(f"\n{len(act)} true units: MU-specific R2 {mu[0]:.4f} NRMSE {mu[1]:.4f}; "
          f"CST (best T = {t_best * 1000:.0f} ms) R2 {cst[0]:.4f} NRMSE {cst[1]:.4f}")
    assert mu[0] > cst[0] and mu[1] < 0.6 * cst[1]


@pytest.mark.slow
def test_mu_specific_on_decoded_units(pool):
    """Decoded units: the estimated twitches lose to the best-tuned CST filter; with the true
    twitches of the same decoded units the MU-specific model wins (the estimate is the limit)."""
    from nmsctl.decomposition import Decomposer, match_units

    sim, P, T, force = pool
    dec = Decomposer().fit(sim.emg, FS)
    units = [u.discharges for u in dec.units_]
    props = discharge_properties(units, FS, force=force)
    Pe, Te = motor_unit_twitch_parameters(props["rt_pct_max"])
    mu = _fit(force, motor_unit_twitch_force(units, FS, sim.n_samples, Pe, Te)[:, 0])
    (cst, t_best) = _best_cst(force, units, sim.n_samples)
    act = sim.active_units
    pairs, _ = match_units([sim.discharges[i] for i in act], units, FS)
    match = {j: act[i] for i, (j, ag) in enumerate(pairs) if j is not None and ag.roa > 0.5}
    keep = sorted(match)
    oracle = _fit(force, motor_unit_twitch_force([units[j] for j in keep], FS, sim.n_samples,
                                                 P[[match[j] for j in keep]], T[[match[j] for j in keep]])[:, 0])
    print(f"\n{len(units)} decoded units ({len(keep)} matched): MU-specific R2 {mu[0]:.4f} NRMSE {mu[1]:.4f}; "
          f"with true twitches R2 {oracle[0]:.4f} NRMSE {oracle[1]:.4f}; "
          f"CST (best T = {t_best * 1000:.0f} ms) R2 {cst[0]:.4f} NRMSE {cst[1]:.4f}")
    assert mu[0] > 0.96 and oracle[0] > cst[0]
