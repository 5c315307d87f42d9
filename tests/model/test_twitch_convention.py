"""The twitch parameters of `nmsctl analyze twitch` against Fuglevand, Winter & Patla (1993).

Fuglevand et al. define the pool in recruitment order, ``i = 1..n``: peak twitch forces
``P_i = exp(b i)`` with ``b = ln(R_P) / n`` (the range ``R_P`` spans the *whole* pool, the
smallest unit has ``P ~ 1``), recruitment thresholds ``RTE_i = exp(a i)`` with ``a = ln(R_R) / n``,
and contraction times ``T_i = T_L (1 / P_i)^(1 / log_{R_T} R_P)``. So ``P`` grows with the
threshold as ``(RTE_i / RTE_1)^(ln R_P / ln R_R)``, counted from the bottom of the pool.

Decoded units are a sample of the pool recorded at a submaximal force: their largest unit is not
the pool's largest. The functions below are written from the paper's equations and the
documented rule, independently of ``nmsctl.activation``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from nmsctl.activation import motor_unit_twitch_parameters

RP, RT, TL, RR = 100.0, 3.0, 0.090, 30.0


def fuglevand_pool(n):
    """(RTE_i, P_i, T_i) of Fuglevand et al.'s pool, i = 1..n, from the paper's equations."""
    a, b = math.log(RR) / n, math.log(RP) / n
    rte = [math.exp(a * i) for i in range(1, n + 1)]
    p = [math.exp(b * i) for i in range(1, n + 1)]
    t = [TL * (1.0 / pi) ** (1.0 / (math.log(RP) / math.log(RT))) for pi in p]
    return rte, p, t


def documented_rule(thresholds, exponent):
    """docs/analyze.md: P = (RT / RT_min) ** exponent, 1 at the lowest decoded threshold, at most R_P
    (thresholds below RT_max / R_P ** (1 / exponent) raised to it); T = T_L * P ** (-ln R_T / ln R_P)."""
    lo = max(min(thresholds), max(thresholds) / RP ** (1.0 / exponent))
    p = [(max(x, lo) / lo) ** exponent for x in thresholds]
    t = [TL * pi ** (-math.log(RT) / math.log(RP)) for pi in p]
    return p, t


def test_a_decoded_sample_of_the_pool_keeps_its_twitches_relative_to_the_bottom():
    """The 12 lowest-threshold units of a 120-unit Fuglevand pool (a submaximal contraction):
    from their thresholds on the excitation scale (exponent ln R_P / ln R_R) the twitch forces
    are the pool's, relative to its first unit, and the contraction times the pool's."""
    n, k = 120, 12
    rte, p, t = fuglevand_pool(n)
    P, T = motor_unit_twitch_parameters(rte[:k], exponent=math.log(RP) / math.log(RR))
    np.testing.assert_allclose(P, np.array(p[:k]) / p[0], rtol=1e-12)
    # T follows P: the pool's own T_i, up to the pool's first unit (P_1 = R_P^(1/n), not 1)
    np.testing.assert_allclose(T, np.array(t[:k]) * (p[0]) ** (math.log(RT) / math.log(RP)), rtol=1e-12)
    assert P[-1] < 1.6 and T[-1] > 0.08  # not the top of the pool (P 100, 30 ms)


def test_twelve_unit_pool_follows_the_documented_rule():
    """The issue's case: thresholds spanning 12.5-fold (2..25 % MVC), exponent 1."""
    rt = list(np.linspace(2.0, 25.0, 12))
    P, T = motor_unit_twitch_parameters(rt)
    p, t = documented_rule(rt, 1.0)
    np.testing.assert_allclose(P, p, rtol=1e-12)
    np.testing.assert_allclose(T, t, rtol=1e-12)
    assert P[0] == pytest.approx(1.0) and T[0] == pytest.approx(0.090)
    assert P[-1] == pytest.approx(12.5) and T[-1] == pytest.approx(0.0493, abs=5e-5)


@pytest.mark.parametrize("exponent", [0.5, 1.0, np.log(100) / np.log(30), 3.0])
def test_documented_rule_including_the_clamp(rng, exponent):
    """Thresholds spanning more than R_P ** (1 / exponent) (a unit recruited at zero force): the
    lowest ones are raised to the bottom of the range, P never exceeds R_P."""
    rt = list(np.concatenate([[0.0, 0.01], rng.uniform(0.5, 80.0, 20)]))
    P, T = motor_unit_twitch_parameters(rt, exponent=exponent)
    p, t = documented_rule(rt, exponent)
    np.testing.assert_allclose(P, p, rtol=1e-12)
    np.testing.assert_allclose(T, t, rtol=1e-12)
    assert P.min() == pytest.approx(1.0) and P.max() <= RP * (1 + 1e-12)


def test_cli_twitch_parameters_and_the_bound_warning(tmp_path, rng):
    """`nmsctl analyze twitch` writes the documented P and T, and says when the 100-fold bound
    raises units to the bottom of the pool (a unit recruited at zero force)."""
    import h5py
    import pandas as pd
    from click.testing import CliRunner

    from nmsctl.cli.main import cli

    fs, n = 2048.0, 4096
    units = [np.sort(rng.choice(n, 20, replace=False)) for _ in range(12)]
    dec = tmp_path / "dec"
    dec.mkdir()
    with h5py.File(dec / "decomposition.h5", "w") as f:
        g = f.create_group("m")
        g.attrs.update({"muscle": "m", "fs": fs, "n_samples": n, "start_sample": 0, "source_file": ""})
        g["discharge_unit"] = np.concatenate([np.full(len(u), k) for k, u in enumerate(units)])
        g["discharge_sample"] = np.concatenate(units)
        g["n_discharges"] = np.array([len(u) for u in units])
    for rt, warned in ((np.linspace(2.0, 25.0, 12), False), (np.r_[0.0, np.linspace(2.0, 25.0, 11)], True)):
        pd.DataFrame({"muscle": "m", "grid": "m", "unit": range(12), "rt_pct_max": rt}).to_csv(tmp_path / "p.csv",
                                                                                               index=False)
        r = CliRunner().invoke(cli, ["analyze", "twitch", str(dec), "--properties", str(tmp_path / "p.csv"),
                                     "-o", str(tmp_path / "tw")])
        assert r.exit_code == 0, r.output
        used = pd.read_csv(tmp_path / "tw" / "twitch_parameters.csv", comment="#")
        p, t = documented_rule(list(rt), 1.0)
        np.testing.assert_allclose(used.peak_force_rel, p, rtol=1e-9)
        np.testing.assert_allclose(used.contraction_time_s, t, rtol=1e-9)
        assert ("1 of 12 units recruited below 0.25 %" in r.output) == warned, r.output
