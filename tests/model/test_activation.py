"""Twitch filter (Eq. 1) and activation non-linearities (Eq. 2, Manal & Buchanan 2003)."""
from __future__ import annotations

import numpy as np
import pytest

from nmsctl.activation import (
    activation,
    exponential_activation,
    filter_coefficients,
    piecewise_activation,
    piecewise_coefficients,
    piecewise_equivalent,
    twitch_response,
)


def _recursion(x, c1, c2, n_steps):
    """Eq. 1 written out sample by sample from rest at zero."""
    b1, b2 = c1 + c2, c1 * c2
    alpha = 1 + b1 + b2
    u = []
    for t in range(n_steps):
        um1 = u[t - 1] if t >= 1 else 0.0
        um2 = u[t - 2] if t >= 2 else 0.0
        u.append(alpha * x[t] - b1 * um1 - b2 * um2)
    return np.array(u)


# --- coefficients --------------------------------------------------------------------------

def test_coefficients_unit_gain():
    alpha, b1, b2 = filter_coefficients([-0.5, -0.9], [-0.3, -0.05])
    np.testing.assert_allclose(b1, [-0.8, -0.95])
    np.testing.assert_allclose(b2, [0.15, 0.045])
    np.testing.assert_allclose(alpha / (1 + b1 + b2), 1.0)


@pytest.mark.parametrize("c1, c2, name", [
    ([-0.5, 0.1], -0.5, "c1"),
    (-0.5, [-1.0, -0.4], "c2"),
    ([-0.5, np.nan], -0.5, "c1"),
])
def test_coefficients_invalid(c1, c2, name):
    with pytest.raises(ValueError) as err:
        filter_coefficients(c1, c2)
    msg = str(err.value)
    assert f"{name}[" in msg and "-1 < " in msg and "< 0" in msg


# --- twitch response ------------------------------------------------------------------------

def test_step_converges_to_one():
    x = np.ones((400, 3))
    u = twitch_response(x, [-0.5, -0.8, -0.95], [-0.5, -0.3, -0.9], 0, initial="zero")
    assert u[0, 0] < 1.0
    np.testing.assert_allclose(u[-1], 1.0, atol=1e-6)


def test_impulse_matches_hand_recursion():
    c1, c2 = -0.6, -0.3
    x = np.zeros((5, 1))
    x[0] = 1.0
    u = twitch_response(x, c1, c2, 0, initial="zero")[:, 0]
    # By hand: alpha = 1 - 0.9 + 0.18 = 0.28, beta1 = -0.9, beta2 = 0.18.
    alpha, b1, b2 = 0.28, -0.9, 0.18
    expect = [alpha]
    expect.append(-b1 * expect[0])
    expect.append(-b1 * expect[1] - b2 * expect[0])
    expect.append(-b1 * expect[2] - b2 * expect[1])
    expect.append(-b1 * expect[3] - b2 * expect[2])
    np.testing.assert_allclose(u, expect, rtol=1e-12)
    np.testing.assert_allclose(u, _recursion(x[:, 0], c1, c2, 5), rtol=1e-12)


def test_critically_damped_impulse(rng):
    c = -0.7
    x = np.zeros((30, 1))
    x[0] = 1.0
    u = twitch_response(x, c, c, 0, initial="zero")[:, 0]
    # Double pole p = -c: h(t) = alpha (t + 1) p^t, positive and decaying.
    p = -c
    t = np.arange(30)
    np.testing.assert_allclose(u, (1 - p) ** 2 * (t + 1) * p ** t, rtol=1e-10)
    assert np.all(u > 0)


def test_random_input_matches_recursion(rng):
    x = rng.uniform(0, 1, (50, 1))
    u = twitch_response(x, -0.55, -0.45, 0, initial="zero")[:, 0]
    np.testing.assert_allclose(u, _recursion(x[:, 0], -0.55, -0.45, 50), rtol=1e-10)


def test_integer_delay_is_a_shift(rng):
    x = rng.uniform(0, 1, (100, 2))
    d = 7
    u0 = twitch_response(x, -0.5, -0.5, 0, initial="zero")
    ud = twitch_response(x, -0.5, -0.5, [d, 0], initial="zero")
    # Shifted by d samples; the first d inputs are x(0) held, so compare against that input.
    x_shift = np.vstack([np.repeat(x[:1], d, axis=0), x[:-d]])
    ref = twitch_response(x_shift, -0.5, -0.5, 0, initial="zero")
    np.testing.assert_allclose(ud[:, 0], ref[:, 0], rtol=1e-12)
    np.testing.assert_allclose(ud[:, 1], u0[:, 1], rtol=1e-12)
    # With the steady start, the delayed response is exactly the shifted undelayed one.
    s0 = twitch_response(x, -0.5, -0.5, 0)
    sd = twitch_response(x, -0.5, -0.5, d)
    np.testing.assert_allclose(sd[d:], s0[:-d], rtol=1e-12)
    np.testing.assert_allclose(sd[:d], np.broadcast_to(x[0], (d, 2)), rtol=1e-12)


def test_fractional_delay_interpolates(rng):
    x = rng.uniform(0, 1, (100, 1))
    d = 3.25
    u = twitch_response(x, -0.6, -0.4, d)
    # Linear filter: delaying by 3.25 = 0.75 * delay 3 + 0.25 * delay 4.
    u3 = twitch_response(x, -0.6, -0.4, 3.0)
    u4 = twitch_response(x, -0.6, -0.4, 4.0)
    np.testing.assert_allclose(u, 0.75 * u3 + 0.25 * u4, rtol=1e-12)
    # Linear ramp: fractional delay shifts it exactly.
    ramp = np.linspace(0, 1, 100)[:, None]
    ur = twitch_response(ramp, -0.5, -0.5, 2.5)
    ref = twitch_response(np.interp(np.arange(100) - 2.5, np.arange(100), ramp[:, 0])[:, None],
                          -0.5, -0.5, 0)
    np.testing.assert_allclose(ur, ref, rtol=1e-12)


def test_steady_start_has_no_transient():
    x = np.full((200, 2), 0.37)
    u = twitch_response(x, [-0.9, -0.5], [-0.9, -0.2], [0, 12.5])
    np.testing.assert_allclose(u, 0.37, rtol=1e-12)
    uz = twitch_response(x, [-0.9, -0.5], [-0.9, -0.2], [0, 12.5], initial="zero")
    assert uz[0, 0] < 0.1


def test_clipping():
    x = np.array([[-0.5], [2.0]] * 200)
    u = twitch_response(x, -0.5, -0.5, 0)
    assert u.min() >= 0 and u.max() <= 1
    u_nc = twitch_response(x, -0.5, -0.5, 0, clip=False)
    assert u_nc.min() < 0


def test_parameter_sets_broadcast(rng):
    x = rng.uniform(0, 1, (60, 3))
    c1 = rng.uniform(-0.9, -0.1, (4, 3))
    c2 = rng.uniform(-0.9, -0.1, (4, 3))
    delay = rng.uniform(0, 5, (4, 3))
    u = twitch_response(x, c1, c2, delay)
    assert u.shape == (4, 60, 3)
    for k in range(4):
        np.testing.assert_allclose(u[k], twitch_response(x, c1[k], c2[k], delay[k]), rtol=1e-12)


def test_twitch_invalid_inputs():
    x = np.ones((10, 2))
    with pytest.raises(ValueError, match=r"delay\[1\] = -1.0 .*0 <= delay"):
        twitch_response(x, -0.5, -0.5, [0, -1])
    with pytest.raises(ValueError, match=r"excitation\[3, 1\] = nan is not finite"):
        y = x.copy()
        y[3, 1] = np.nan
        twitch_response(y, -0.5, -0.5, 0)
    with pytest.raises(ValueError, match="n_mtus = 2"):
        twitch_response(x, [-0.5, -0.5, -0.5], -0.5, 0)
    with pytest.raises(ValueError, match="initial"):
        twitch_response(x, -0.5, -0.5, 0, initial="rest")


# --- exponential (Eq. 2) ----------------------------------------------------------------------

def test_exponential_end_points_and_monotonic():
    u = np.linspace(0, 1, 101)[:, None]
    A = np.array([-2.9, -1.0, -0.01, 0.0])
    a = exponential_activation(u, A)
    np.testing.assert_allclose(a[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(a[-1], 1.0, rtol=1e-12)
    assert np.all(np.diff(a, axis=0) > 0)
    # More negative A bends further above the identity.
    assert np.all(a[50, 0] > a[50, 1]) and a[50, 1] > a[50, 2] > 0.5 - 1e-3


def test_exponential_linear_limit():
    u = np.linspace(0, 1, 11)
    np.testing.assert_array_equal(exponential_activation(u, 0.0), u)
    np.testing.assert_allclose(exponential_activation(u, -1e-9), u, atol=1e-8)
    np.testing.assert_allclose(exponential_activation(u, -1e-6), u, atol=1e-6)
    np.testing.assert_allclose(exponential_activation(0.5, -1.0),
                               (np.exp(-0.5) - 1) / (np.exp(-1) - 1), rtol=1e-14)


@pytest.mark.parametrize("A", [-3.0, 0.5, np.nan])
def test_exponential_invalid(A):
    with pytest.raises(ValueError, match=r"A\[1\] = .* outside the allowed range -3 < A <= 0"):
        exponential_activation(np.ones(2), [-1.0, A])


# --- piecewise (Manal & Buchanan 2003) --------------------------------------------------------

@pytest.mark.parametrize("A", [0.001, 0.05, 0.1, 0.12])
def test_piecewise_continuity_and_ends(A):
    x0, d, beta, m, c = piecewise_coefficients(A)
    y0 = 0.3085 + 0.7071 * A
    assert x0 == pytest.approx(0.3085 - 0.7071 * A)
    # Log part meets the bend point with the slope of the linear part.
    assert d * np.log1p(beta * x0) == pytest.approx(y0, rel=1e-10)
    assert d * beta / (beta * x0 + 1) == pytest.approx(m, rel=1e-10)
    assert m * x0 + c == pytest.approx(y0, rel=1e-12)
    eps = 1e-7
    a = piecewise_activation(np.array([0.0, x0 - eps, x0, x0 + eps, 1.0]), A)
    assert a[0] == 0.0
    assert a[-1] == pytest.approx(1.0, rel=1e-12)
    assert abs(a[1] - a[2]) < 2 * eps and abs(a[3] - a[2]) < 2 * eps
    u = np.linspace(0, 1, 1001)
    assert np.all(np.diff(piecewise_activation(u, A)) > 0)


def test_piecewise_linear_limit_and_broadcast():
    u = np.linspace(0, 1, 21)[:, None]
    a = piecewise_activation(u, [0.0, 0.12])
    np.testing.assert_allclose(a[:, 0], u[:, 0], atol=1e-15)
    assert np.all(a[1:-1, 1] > u[1:-1, 0])
    np.testing.assert_allclose(piecewise_activation(u, 1e-7)[:, 0], u[:, 0], atol=1e-6)


@pytest.mark.parametrize("A", [-0.01, 0.13])
def test_piecewise_invalid(A):
    with pytest.raises(ValueError, match=r"A = .* outside the allowed range 0 <= A <= 0.12"):
        piecewise_activation(0.5, A)


def test_piecewise_equivalent_matches_curves():
    # linear maps to linear; a mildly bent exponential curve has a piecewise twin within 0.03
    # everywhere; stronger bending is monotonic in A and saturates at the piecewise maximum
    A_e = np.array([0.0, -0.5, -1.0, -2.0, -2.999])
    A_p = piecewise_equivalent(A_e)
    assert A_p.shape == A_e.shape
    assert A_p[0] == 0.0
    assert np.all(np.diff(A_p) >= 0) and A_p[-1] == pytest.approx(0.12)
    u = np.linspace(0, 1, 101)
    gap = np.abs(piecewise_activation(u, A_p[1]) - exponential_activation(u, A_e[1]))
    assert gap.max() < 0.03  # measured 0.025 at A = -0.5
    # the chosen twin is the best of its neighbours in the L2 sense
    for d in (-0.005, 0.005):
        other = np.clip(A_p[1] + d, 0, 0.12)
        e_best = np.trapezoid((piecewise_activation(u, A_p[1]) - exponential_activation(u, A_e[1])) ** 2, u)
        e_other = np.trapezoid((piecewise_activation(u, other) - exponential_activation(u, A_e[1])) ** 2, u)
        assert e_best <= e_other + 1e-12
    assert piecewise_equivalent(-1.0).shape == ()
    with pytest.raises(ValueError):
        piecewise_equivalent([0.5])


# --- composition ------------------------------------------------------------------------------

def test_activation_composes(rng):
    fs = 1000.0
    x = rng.uniform(0, 1, (300, 2))
    u, a = activation(x, [-0.5, -0.7], [-0.5, -0.2], [-1.5, -0.5], [0.01, 0.0155], fs)
    np.testing.assert_allclose(u, twitch_response(x, [-0.5, -0.7], [-0.5, -0.2], [10.0, 15.5]))
    np.testing.assert_allclose(a, exponential_activation(u, [-1.5, -0.5]))
    u2, a2 = activation(x, -0.5, -0.5, 0.1, 0.0, fs, model="piecewise")
    np.testing.assert_allclose(a2, piecewise_activation(u2, 0.1))
    # Parameter sets: shape factor rows pair with the matching parameter-set axis of u.
    A = np.array([[-1.0, -2.0], [-0.5, -0.1]])
    u3, a3 = activation(x, -0.5, -0.5, A, 0.0, fs)
    assert a3.shape == (2, 300, 2)
    assert u3.shape == (300, 2)  # u carries only the axes of its own parameters
    np.testing.assert_allclose(a3[1], exponential_activation(u3, A[1]))
    with pytest.raises(ValueError, match=r"shape_factor\[1\] = 0.5"):
        activation(x, -0.5, -0.5, [-1.0, 0.5], 0.0, fs)
    with pytest.raises(ValueError, match="fs = 0.0"):
        activation(x, -0.5, -0.5, -1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="model"):
        activation(x, -0.5, -0.5, -1.0, 0.0, fs, model="linear")


def test_twitch_response_at_matches_the_reference_filter(rng):
    """The compiled, batched filter sampled at frames equals lfilter + delay (Eq. 1)."""
    from nmsctl.activation import twitch_response, twitch_response_at

    x = rng.random((400, 3))
    c1 = -rng.uniform(0.05, 0.95, (4, 3))
    c2 = -rng.uniform(0.05, 0.95, (4, 3))
    delay = rng.uniform(0, 12, (4, 3))
    positions = np.arange(0, 400, 7, dtype=float)
    ref = twitch_response(x, c1, c2, delay, initial="steady")[:, positions.astype(int), :]
    got = twitch_response_at(x, c1, c2, delay, positions)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    # before the record the filter is at rest at x(0)
    early = twitch_response_at(x, c1[:1], c2[:1], np.full((1, 3), 5.0), np.array([2.0]))
    np.testing.assert_allclose(early[0, 0], np.clip(x[0], 0, 1))
