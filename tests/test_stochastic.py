"""Frequency-domain r.m.s. under a track PSD against a time-domain Monte Carlo."""

import math

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.irregularity import GermanHighSpeedPSD, TrackIrregularity
from hldesign.linear import stochastic_response, track_frequency_response
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate


@pytest.fixture(scope="module")
def model():
    return build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")


def test_unit_transmissibility_gives_profile_variance(model):
    # the integral with |H| = 1 is the profile variance over the band (closed form)
    psd = GermanHighSpeedPSD("low", "vertical")
    lo, hi = 2 * math.pi / 300.0, 2 * math.pi / 1.0
    A, wc, wr = psd.roughness, psd.omega_c, psd.omega_r

    def F(w):  # antiderivative of A wc^2 / ((w^2 + wr^2)(w^2 + wc^2))
        return A * wc**2 / (wc**2 - wr**2) * (np.arctan(w / wr) / wr - np.arctan(w / wc) / wc)

    exact = F(hi) - F(lo)
    Om = np.geomspace(lo, hi, 4000)
    assert np.trapezoid(psd(Om), Om) == pytest.approx(exact, rel=1e-5)
    # a high-frequency limit of the gap response is the (magnet-averaged) profile itself
    tr = track_frequency_response(model, 100.0, [2000.0], ["gap_vertical_front"],
                                  magnet_averaging=False)
    assert abs(tr["gap_vertical_front"][0]) == pytest.approx(1.0, rel=1e-3)


def test_speed_scaling_of_temporal_psd(model):
    # sigma^2 = int |H(j v Omega)|^2 S(Omega) dOmega: identical to int |H|^2 S(w/v)/v dw
    v = 150.0
    psd = GermanHighSpeedPSD("low", "vertical")
    r = stochastic_response(model, v, psd, ["acc_carbody_vertical"], n_points=6000)
    w = np.geomspace(v * 2 * math.pi / 300.0, v * 2 * math.pi, 6000)
    tr = track_frequency_response(model, v, w / (2 * math.pi), ["acc_carbody_vertical"])
    var_t = np.trapezoid(np.abs(tr["acc_carbody_vertical"]) ** 2 * psd(w / v) / v, w)
    assert r.rms["acc_carbody_vertical"] == pytest.approx(math.sqrt(var_t), rel=1e-9)
    with pytest.raises(ParameterError):
        stochastic_response(model, 0.0)


def test_frequency_domain_rms_matches_monte_carlo(model):
    """Monte Carlo: 2 seeds of the harmonic synthesis, steady-state window of whole periods.

    The synthesised profile repeats (up to a phase) with period 2 pi / dOmega, so the
    mean square over a whole number of periods is the discrete spectral sum whatever
    the phases; the residual scatter comes from the transient and the midpoint rule.
    Tolerance: 3 % on the r.m.s. of each seed.
    """
    v = kmh(1000.0)
    outs = ["gap_vertical_front", "gap_vertical_rear", "acc_carbody_vertical",
            "acc_carbody_vertical_front"]
    fd = stochastic_response(model, v, outputs=outs)
    n_comp = 1000
    d_om = (2 * math.pi / 1.0 - 2 * math.pi / 300.0) / n_comp
    period = 2 * math.pi / (v * d_om)
    settle = 5.0  # car body: zeta ~ 0.4 at 1.07 Hz, decayed by e^-13
    for seed in (0, 1):
        irr = TrackIrregularity.from_psd("low", seed=seed, n_components=n_comp)
        res = simulate(model, v, irr, duration=settle + period, start_position=0.0)
        sel = res.t >= settle
        for o in outs:
            mc = math.sqrt(np.mean(res[o][sel] ** 2))
            assert mc == pytest.approx(fd.rms[o], rel=0.03), (seed, o)
    assert fd.rms["gap_vertical_front"] < 8e-3  # clearance usage ~ 0.9 mm r.m.s.
    assert "r.m.s." in fd.table()


def test_spectral_moments_agree_with_the_symbolic_ones(model):
    """Two implementations (control.StateSpace + numpy trapezoid in Omega; CasADi symbolic
    linearisation + trapezoid in ln Omega): lambda_0..lambda_4 and the Rice rate, 0.1 %."""
    from hldesign.design.spectral import SpectralCase, spectral_moments_function

    outs = ["gap_vertical_front", "gap_vertical_rear"]
    r = stochastic_response(model, kmh(1500.0), outputs=outs, n_points=8000)
    lam = np.asarray(spectral_moments_function(model, SpectralCase(1500.0),
                                               ["primary.vertical_damping"], outs)(
        [model.parameter_values[model.parameter_index("primary.vertical_damping")]]))
    for i, o in enumerate(outs):
        assert np.array(r.moments[o]) == pytest.approx(lam[i], rel=1e-3)
        assert r.zero_crossing_rate[o] == pytest.approx(
            math.sqrt(lam[i, 2] / lam[i, 0]) / (2 * math.pi), rel=1e-3)
    assert "nu0+" in r.table()
