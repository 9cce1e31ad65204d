"""Extreme-value factors: Rice rate, Poisson / Vanmarcke exceedance and their inverse."""

import math

import casadi as ca
import numpy as np
import pytest

from hldesign.design.extreme import (
    bandwidth,
    exceedance_probability,
    gaussian_tail_factor,
    peak_factor,
    peak_level,
    rice_rate,
)
from hldesign.errors import ParameterError


def test_rice_rate_matches_zero_crossings_of_a_sine_sum():
    """x(t) = sum a_i cos(w_i t + phi_i): lambda_0 = sum a^2/2, lambda_2 = sum a^2 w^2 / 2.

    The up-crossings of zero counted on a long realisation agree with Rice's
    nu_0 T (the count of a Gaussian-like sum of 60 cosines; 3 % for ~2000 crossings).
    """
    rng = np.random.default_rng(7)
    w = rng.uniform(2.0, 30.0, 60)
    a = rng.uniform(0.5, 1.5, 60)
    lam0, lam2 = np.sum(a**2) / 2, np.sum(a**2 * w**2) / 2
    nu0 = rice_rate(lam0, lam2)
    T = 600.0
    t = np.arange(0.0, T, 2e-3)
    phi = rng.uniform(0, 2 * np.pi, 60)
    x = np.zeros_like(t)
    for ai, wi, pi in zip(a, w, phi):
        x += ai * np.cos(wi * t + pi)
    ups = np.count_nonzero((x[:-1] < 0) & (x[1:] >= 0))
    assert ups == pytest.approx(nu0 * T, rel=0.03)
    # a single cosine: exactly its frequency, and bandwidth 0 (lambda_1^2 = lambda_0 lambda_2)
    assert rice_rate(0.5, 0.5 * 4.0**2) == pytest.approx(4.0 / (2 * np.pi))
    assert bandwidth(0.5, 0.5 * 4.0, 0.5 * 16.0) == pytest.approx(0.0, abs=1e-7)


def test_poisson_inverse_and_limits():
    nu0T = 50.0
    for p in (1e-1, 1e-3, 1e-6):
        r = peak_factor(p, nu0T, method="poisson")
        assert exceedance_probability(r, 1.0, nu0T, 1.0, method="poisson") == pytest.approx(p)
        # closed form: 2 nu0 T exp(-r^2/2) = -ln(1-p)
        assert r == pytest.approx(math.sqrt(2 * math.log(2 * nu0T / -math.log1p(-p))))
    # fewer than one expected crossing: floored at the one-instant Gaussian factor
    assert peak_factor(1e-3, 1e-6, method="poisson") == pytest.approx(gaussian_tail_factor(1e-3))
    assert gaussian_tail_factor(0.0455) == pytest.approx(2.0, rel=1e-3)  # 2 sigma: 4.55 %
    b = peak_level(1e-3, 2e-3, 10.0, 3.0, method="poisson")
    assert b == pytest.approx(2e-3 * peak_factor(1e-3, 30.0, method="poisson"))


def test_vanmarcke_tends_to_poisson_and_is_less_conservative_for_narrow_band():
    nu0T = 40.0
    r_p = peak_factor(1e-3, nu0T, method="poisson")
    r_wide = peak_factor(1e-3, nu0T, 1.0, "vanmarcke")
    r_narrow = peak_factor(1e-3, nu0T, 0.1, "vanmarcke")
    assert r_wide == pytest.approx(r_p, rel=0.01)
    assert r_narrow < r_p - 0.1
    for q in (0.1, 0.5, 0.9):
        r = peak_factor(1e-3, nu0T, q)
        assert exceedance_probability(r, 1.0, nu0T, 1.0, q) == pytest.approx(1e-3, rel=1e-8)
    # monotone in the level
    P = exceedance_probability(np.linspace(2, 6, 20), 1.0, 5.0, 8.0, 0.4)
    assert np.all(np.diff(P) < 0) and 0 < P[-1] < P[0] < 1


def test_peak_factor_derivative_matches_finite_differences():
    x = ca.SX.sym("x", 2)
    f = ca.Function("f", [x], [peak_factor(1e-3, x[0], x[1])])
    J = ca.Function("J", [x], [ca.jacobian(f(x), x)])
    x0 = np.array([25.0, 0.45])
    fd = [(float(f(x0 + h)) - float(f(x0 - h))) / (2 * 1e-6)
          for h in (np.array([1e-6, 0]), np.array([0, 1e-6]))]
    assert np.asarray(J(x0)).ravel() == pytest.approx(fd, rel=1e-5)


def test_bad_arguments():
    with pytest.raises(ParameterError):
        peak_factor(1.5, 10.0)
    with pytest.raises(ParameterError):
        exceedance_probability(1.0, 1.0, 1.0, 1.0, method="gumbel")


def test_moving_mean_crossing_rate_against_a_simulated_process():
    """x = m(t) + xi(t): xi a 60-cosine sum, m a sine of comparable rate (Rice, moving level).

    Counted crossings of |x| = b over 300 s vs T times the phase-averaged rate (8 %);
    with m = 0 the rate is 2 nu_0 exp(-b^2 / 2 sigma^2) exactly.
    """
    from hldesign.design.extreme import mean_crossing_rate

    rng = np.random.default_rng(3)
    w = rng.uniform(5.0, 40.0, 60)
    a = rng.uniform(0.5, 1.5, 60) * 0.05
    sigma, sigma_dot = math.sqrt(np.sum(a**2) / 2), math.sqrt(np.sum(a**2 * w**2) / 2)
    A, Om = 1.2 * sigma, 2 * math.pi * 1.7  # mean amplitude and frequency
    T = 300.0
    t = np.arange(0.0, T, 2e-3)
    x = A * np.sin(Om * t)
    for ai, wi, pi in zip(a, w, rng.uniform(0, 2 * np.pi, 60)):
        x += ai * np.cos(wi * t + pi)
    b = 2.5 * sigma
    count = (np.count_nonzero((x[:-1] < b) & (x[1:] >= b))
             + np.count_nonzero((x[:-1] > -b) & (x[1:] <= -b)))
    ph = np.linspace(0, 2 * np.pi, 256, endpoint=False)
    rate = mean_crossing_rate(b, sigma, sigma_dot, A * np.sin(ph), A * Om * np.cos(ph),
                              np.full(256, 1 / 256))
    assert count == pytest.approx(rate * T, rel=0.08)
    nu0 = rice_rate(sigma**2, sigma_dot**2)
    r0 = mean_crossing_rate(b, sigma, sigma_dot, np.zeros(4), np.zeros(4), np.full(4, 0.25))
    assert r0 == pytest.approx(2 * nu0 * math.exp(-0.5 * (b / sigma) ** 2), rel=1e-12)


def test_mean_level_inverse_and_derivative():
    from hldesign.design.extreme import mean_crossing_rate, mean_level

    ph = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    w = np.full(64, 1 / 64)
    b = mean_level(1e-3, 1.0, 30.0, 2.0, 1.5 * np.sin(ph), 40.0 * np.cos(ph), w)
    rate = mean_crossing_rate(b, 1.0, 30.0, 1.5 * np.sin(ph), 40.0 * np.cos(ph), w)
    assert 1 - math.exp(-2.0 * rate) == pytest.approx(1e-3, rel=1e-8)
    # less than the conservative sum max|m| + stationary level, more than the stationary one
    r_stat = peak_factor(1e-3, 30.0 / (2 * math.pi) * 2.0, method="poisson")
    assert r_stat < b < 1.5 + r_stat
    x = ca.MX.sym("x", 2)  # sigma, amplitude of the mean
    f = ca.Function("f", [x], [mean_level(1e-3, x[0], 30.0, 2.0, x[1] * np.sin(ph),
                                          40.0 * np.cos(ph), w)])
    J = np.asarray(ca.Function("J", [x], [ca.jacobian(f(x), x)])([1.0, 1.5])).ravel()
    h = 1e-6
    fd = [(float(f([1.0 + h, 1.5])) - float(f([1.0 - h, 1.5]))) / (2 * h),
          (float(f([1.0, 1.5 + h])) - float(f([1.0, 1.5 - h]))) / (2 * h)]
    assert J == pytest.approx(fd, rel=1e-5)
