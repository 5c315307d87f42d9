"""Joint moments, joint stiffness (Eq. 6), co-activation indices, and agreement metrics."""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.joints import (
    coactivation_index,
    cocontraction_index,
    joint_moments,
    joint_stiffness,
    joint_stiffness_terms,
    moment_contributions,
)
from nmsctl.metrics import moment_metrics, nrmse, pearson_r, r2, rmse

# Two MTUs about one DOF (ankle-like): a dorsiflexor (r > 0) and a plantarflexor (r < 0).
F = np.array([[100.0, 400.0], [50.0, 0.0]])                     # (n=2, m=2) N
R = np.array([[[0.04], [-0.05]], [[0.03], [-0.06]]])            # (2, 2, 1) m
DR = np.array([[[0.01], [0.02]], [[-0.01], [0.0]]])             # (2, 2, 1) m/rad
K = np.array([[2e4, 5e4], [1e4, 3e4]])                          # (2, 2) N/m


# --- moments and stiffness --------------------------------------------------------------------

def test_joint_moments_by_hand():
    M = joint_moments(F, R)
    assert M.shape == (2, 1)
    np.testing.assert_allclose(M[:, 0], [100 * 0.04 - 400 * 0.05, 50 * 0.03 + 0.0])
    np.testing.assert_allclose(moment_contributions(F, R)[0, :, 0], [4.0, -20.0])


def test_joint_stiffness_by_hand():
    muscle, geometric = joint_stiffness_terms(K, R, DR, F)
    m0 = 2e4 * 0.04 ** 2 + 5e4 * 0.05 ** 2            # 32 + 125
    g0 = 0.01 * 100 + 0.02 * 400                      # 1 + 8
    m1 = 1e4 * 0.03 ** 2 + 3e4 * 0.06 ** 2            # 9 + 108
    g1 = -0.01 * 50 + 0.0 * 0.0
    np.testing.assert_allclose(muscle[:, 0], [m0, m1])
    np.testing.assert_allclose(geometric[:, 0], [g0, g1])
    np.testing.assert_allclose(joint_stiffness(K, R, DR, F)[:, 0], [m0 + g0, m1 + g1])
    np.testing.assert_allclose(joint_stiffness(K, R, DR, F, form="derivative")[:, 0],
                               [m0 - g0, m1 - g1])
    with pytest.raises(ValueError, match="form"):
        joint_stiffness(K, R, DR, F, form="other")


def test_derivative_form_is_minus_dM_dtheta():
    # One MTU with L(θ) = L0 - a θ - b θ²/2, so r = a + b θ, dr/dθ = b; linear spring force.
    a, b, L0, Ls, k = 0.04, 0.02, 0.40, 0.30, 3e4
    length = lambda th: L0 - a * th - b * th ** 2 / 2                    # noqa: E731
    force = lambda th: k * (length(th) - Ls)                             # noqa: E731
    moment = lambda th: force(th) * (a + b * th)                         # noqa: E731
    th, h = 0.1, 1e-6
    dM = (moment(th + h) - moment(th - h)) / (2 * h)
    ks = joint_stiffness([[k]], [[[a + b * th]]], [[[b]]], [[force(th)]], form="derivative")
    assert ks[0, 0] == pytest.approx(-dM, rel=1e-6)


def test_parameter_sets_broadcast():
    Fk = np.stack([F, 2 * F])                                        # (2 sets, n, m)
    M = joint_moments(Fk, R)
    assert M.shape == (2, 2, 1)
    np.testing.assert_allclose(M[1], 2 * joint_moments(F, R))


def test_shape_errors():
    with pytest.raises(ValueError, match="force has shape"):
        joint_moments(F[:, :1], R)
    with pytest.raises(ValueError, match="moment_arms must have shape"):
        joint_moments(F, R[..., 0])
    with pytest.raises(ValueError, match="dmoment_arms has shape"):
        joint_stiffness(K, R, DR[:1], F)


# --- co-activation ----------------------------------------------------------------------------

def test_coactivation_limits():
    r = np.array([[[0.04], [-0.05]]] * 4)                           # (4, 2, 1)
    act = np.array([[0.8, 0.0], [0.0, 0.6], [0.5, 0.4], [0.0, 0.0]])
    ci = coactivation_index(act, r)[:, 0]
    # Dorsiflexor only: +1; plantarflexor only: -1; balanced drive (0.5*0.04 = 0.4*0.05): 0;
    # no drive: 0 (not NaN).
    np.testing.assert_allclose(ci, [1.0, -1.0, 0.0, 0.0], atol=1e-12)
    cci = cocontraction_index(act, r)[:, 0]
    np.testing.assert_allclose(cci, [0.0, 0.0, 1.0, 0.0], atol=1e-12)


def test_coactivation_with_force():
    ci = coactivation_index(np.ones_like(F), R, F)[:, 0]
    m_pos, m_neg = 100 * 0.04, 400 * 0.05
    assert ci[0] == pytest.approx((m_pos - m_neg) / (m_pos + m_neg))
    assert ci[1] == pytest.approx(1.0)
    cci = cocontraction_index(np.ones_like(F), R, F)[:, 0]
    assert cci[0] == pytest.approx(2 * m_pos / (m_pos + m_neg))
    np.testing.assert_allclose(cci, 1 - np.abs(ci))


# --- metrics ----------------------------------------------------------------------------------

def test_metrics_by_hand():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    p = np.array([1.0, 2.0, 4.0, 3.0])
    # SSE = 2, SST = 5 → R² = 0.6; RMSE = sqrt(2/4); range 3.
    assert r2(y, p) == pytest.approx(0.6)
    assert rmse(y, p) == pytest.approx(np.sqrt(0.5))
    assert nrmse(y, p) == pytest.approx(np.sqrt(0.5) / 3)
    # Σdy·dp = 4 (with means 2.5): r = 4 / sqrt(5·5) = 0.8.
    assert pearson_r(y, p) == pytest.approx(0.8)
    assert r2(y, y) == 1.0 and pearson_r(y, 2 * y + 1) == pytest.approx(1.0)
    assert np.isnan(r2(np.ones(3), np.arange(3.0)))
    two = np.column_stack([y, y])
    np.testing.assert_allclose(r2(two, np.column_stack([p, y])), [0.6, 1.0])


def test_moment_metrics_ignores_nan_frames():
    t = np.arange(5) * 0.01
    rec = np.array([[1.0, 0.0], [2.0, 1.0], [np.nan, 2.0], [3.0, 3.0], [4.0, np.nan]])
    pred = np.array([[1.0, 0.0], [2.0, 1.0], [9.0, 2.0], [4.0, 3.0], [3.0, 7.0]])
    out = moment_metrics(t, pred, rec, ["ankle", "knee"])
    assert out["ankle"]["n_frames"] == 4 and out["knee"]["n_frames"] == 4
    assert out["ankle"]["r2"] == pytest.approx(0.6)
    assert out["ankle"]["pearson_r"] == pytest.approx(0.8)
    assert out["ankle"]["nrmse"] == pytest.approx(np.sqrt(0.5) / 3)
    assert out["knee"]["rmse"] == 0.0 and out["knee"]["r2"] == 1.0
    assert set(out["ankle"]) == {"r2", "rmse", "nrmse", "pearson_r", "n_frames"}
    with pytest.raises(ValueError, match="dof_names"):
        moment_metrics(t, pred, rec, ["ankle"])
    with pytest.raises(ValueError, match="time has shape"):
        moment_metrics(t[:3], pred, rec, ["ankle", "knee"])
