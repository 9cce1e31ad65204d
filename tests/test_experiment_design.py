"""Optimal experiment design of rig runs (hldesign.identification.experiment_design)."""

from __future__ import annotations

import numpy as np
import pytest

from hldesign.identification.experiment_design import (
    fisher_information,
    german_excitation,
    largest_scale,
    monte_carlo,
    multisine_excitation,
    optimise_multisine,
    platform_reports,
    standard_errors,
)
from hldesign.rig.hil import NOISE_SIGMA, OUTPUTS, simulate_hil
from hldesign.rig.parameters import RigParameters
from hldesign.rig.stewart import PlatformLimits, StewartGeometry, check_trajectory

FREE = ("c_secondary", "k_secondary", "loadcell_gain")
P = RigParameters.design("vertical")


@pytest.fixture(scope="module")
def short_design():
    """A-optimal design for a 3 s run on a coarse 5-15 Hz grid (fast)."""
    return optimise_multisine(P, FREE, criterion="A", f_min=5.0, f_max=15.0, df=0.5,
                              duration=3.0)


def test_fisher_matches_finite_difference_sensitivities():
    ex = german_excitation(1.0, duration=1.5, seed=3)
    F = fisher_information(P, ex, FREE)
    w = np.array([1.0 / NOISE_SIGMA[c] for c in OUTPUTS])[:, None]
    cols = []
    for name in FREE:
        v = getattr(P, name)
        h = 1e-6 * v
        yp = simulate_hil(P.replace(**{name: v + h}), ex.t, ex.zg1, ex.zg2)
        ym = simulate_hil(P.replace(**{name: v - h}), ex.t, ex.zg1, ex.zg2)
        d = np.vstack([(yp[c] - ym[c]) / (2 * h) for c in OUTPUTS])
        cols.append((d * w).ravel())
    J = np.column_stack(cols)
    F_fd = J.T @ J
    scale = np.sqrt(np.outer(np.diag(F_fd), np.diag(F_fd)))
    assert np.max(np.abs(F - F_fd) / scale) < 1e-6


def test_fisher_scales_with_gain_squared():
    ex = german_excitation(1.0, duration=1.0, seed=1)
    F1 = fisher_information(P, ex, FREE)
    F3 = fisher_information(P, ex.scaled(3.0), FREE)
    np.testing.assert_allclose(F3, 9.0 * F1, rtol=1e-10)
    se1, se3 = standard_errors(F1, FREE), standard_errors(F3, FREE)
    for n in FREE:
        assert se3[n] == pytest.approx(se1[n] / 3.0, rel=1e-8)


def test_largest_scale_is_the_limit():
    ex = german_excitation(1.0, duration=2.0, seed=0)
    s = largest_scale(P, ex)
    assert all(r.ok for r in platform_reports(P, ex.scaled(s)))
    assert not all(r.ok for r in platform_reports(P, ex.scaled(1.01 * s)))


def test_optimised_design_respects_every_limit_independently(short_design):
    ex = short_design.excitation
    sim = simulate_hil(P, ex.t, ex.zg1, ex.zg2)
    limits = PlatformLimits()
    for k in (1, 2):
        zb, force = sim[f"zb{k}"], sim[f"F{k}"] / P.loadcell_gain
        poses = np.zeros((ex.t.size, 6))
        poses[:, 2] = zb
        wrench = np.zeros((ex.t.size, 6))
        wrench[:, 2] = 0.5 * 9.81 * P.m_carbody - force
        rep = check_trajectory(ex.t, poses, StewartGeometry(), wrench, limits)
        assert rep.ok, rep.summary()
        # it uses the room it has: the binding limit is within 2 % of active
        assert np.max(np.abs(zb)) > 0.98 * limits.workspace or \
            np.max(rep.max_abs_force) > 0.98 * limits.force_peak
    # the spectrum stays below the platform bandwidth
    assert max(short_design.frequencies) <= 15.0 + 1e-9


def test_optimised_beats_scaled_german_at_the_same_limits(short_design):
    ex = german_excitation(1.0, duration=3.0, seed=0)
    s = largest_scale(P, ex)
    se_g = standard_errors(fisher_information(P, ex.scaled(s), FREE), FREE)["c_secondary"]
    se_o = short_design.stderr["c_secondary"]
    assert se_o < se_g
    # and each design is the optimum of its own family: a flat multisine at its
    # largest admissible scale over the same band does no better
    flat = multisine_excitation(short_design.frequencies,
                                np.full(short_design.frequencies.size, 1e-4), duration=3.0)
    flat = flat.scaled(largest_scale(P, flat))
    se_f = standard_errors(fisher_information(P, flat, FREE), FREE)["c_secondary"]
    assert se_o <= se_f * (1 + 1e-6)


def test_d_optimal_beats_scaled_german_on_det(short_design):
    d = optimise_multisine(P, FREE, criterion="D", f_min=5.0, f_max=15.0, df=0.5, duration=3.0)
    ex = german_excitation(1.0, duration=3.0, seed=0)
    ex = ex.scaled(largest_scale(P, ex))
    theta = np.array([getattr(P, n) for n in FREE])
    S = np.diag(theta)
    ld_d = np.linalg.slogdet(S @ d.fisher @ S)[1]
    ld_g = np.linalg.slogdet(S @ fisher_information(P, ex, FREE) @ S)[1]
    assert ld_d > ld_g
    assert all(r.ok for r in d.reports)
    # the A-optimal design is at least as good for var(c) as the D-optimal one
    assert short_design.stderr["c_secondary"] <= d.stderr["c_secondary"] * (1 + 1e-3)


def test_monte_carlo_spread_matches_cramer_rao(short_design):
    """12 fresh-noise logs of the optimised 3 s design fitted with identify().

    The sample variance of c_hat over n runs is s^2 ~ sigma^2 chi2(n-1)/(n-1); with
    n = 12 the ratio s/sigma lies in [0.58, 1.42] with probability 0.99.  The mean is
    within 3.5 sigma/sqrt(n) of the truth.
    """
    n = 12
    est = monte_carlo(P, short_design.excitation, n_runs=n, free=FREE, seed=100)
    assert est.shape == (n, 3)
    se = short_design.stderr["c_secondary"]
    c = est[:, 0]
    ratio = np.std(c, ddof=1) / se
    assert 0.58 < ratio < 1.42, (ratio, se)
    assert abs(np.mean(c) - P.c_secondary) < 3.5 * se / np.sqrt(n)
