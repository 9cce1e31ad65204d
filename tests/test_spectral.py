"""Spectral gap variances: analytic random-vibration results, AD gradients, time domain."""

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pytest

from hldesign.design.spectral import (
    SpectralCase,
    clearance_channels,
    predicted_exceedance,
    spectral_details,
    spectral_moments_function,
    spectral_peak_function,
)
from hldesign.errors import HLDesignError, ParameterError
from hldesign.irregularity import Spectrum, TrackIrregularity
from hldesign.linear import linearize, stochastic_response
from hldesign.model import build_capsule_model
from hldesign.model.system import MagnetChannel, SystemBuilder
from hldesign.simulation import kmh, simulate


@dataclass(frozen=True)
class WhiteAcceleration(Spectrum):
    """Profile whose time second derivative at speed ``v`` is white: one-sided ``G_a``.

    ``S(Omega) = G_a / (v^3 Omega^4)`` [m^2/(rad/m)], i.e. ``G_r(omega) = G_a / omega^4``.
    """

    g_a: float = 1.0
    speed: float = 1.0
    name: str = "white-acceleration"

    def __call__(self, omega):
        return self.g_a / (self.speed**3 * np.asarray(omega, dtype=float) ** 4)


def oscillator_model(two_dof: bool):
    """SDOF (mass on spring-damper to the track) or the same with a tuned absorber on it."""
    b = SystemBuilder("oscillator")
    m1 = b.parameter("m1", 1.0)
    k1 = b.parameter("primary.vertical_stiffness", 1.0)
    c1 = b.parameter("primary.vertical_damping", 0.0 if two_dof else 0.2)
    z1, _ = b.dof("frame", m1)
    r = b.input("irr_vertical_a")
    b.set_rate("irr_vertical_a", b.input("irr_vertical_rate_a"))
    gap = r - z1
    b.spring_damper(-gap, k1, c1)  # force k1 (z1 - r) restoring the mass
    if two_dof:
        m2 = b.parameter("m2", 0.1)
        z2, _ = b.dof("body", m2)
        b.spring_damper(z2 - z1, b.parameter("secondary.vertical_stiffness", 0.08),
                        b.parameter("secondary.vertical_damping", 0.03))
    b.add_output("gap_vertical_a", gap, "m")
    return b.build(magnets=[MagnetChannel("a", 0.0, 0.0, "irr_vertical_a", None)])


def white_case(v=1.0, w1=1e-3, w2=1e3):
    spec = WhiteAcceleration(2.0, v)
    return SpectralCase(3.6 * v, spec, 2 * math.pi * v / w2, 2 * math.pi * v / w1, 100.0)


def test_sdof_white_noise_variance_is_crandall_mark():
    """m y'' + c y' + k y = -m a(t), a white (one-sided G_a): sigma^2 = pi m^2 G_a / (2 k c).

    Also the exact elasticities d ln sigma^2 / d ln k = d ln sigma^2 / d ln c = -1 (AD).
    Band 1e-3 .. 1e3 rad/s around omega_n = 1: truncation < 2e-4 of the variance.
    """
    model = oscillator_model(False)
    case = white_case()
    names = ["primary.vertical_stiffness", "primary.vertical_damping"]
    F = spectral_moments_function(model, case, names, n_points=2400)
    p = ca.MX.sym("p", 2)
    g = ca.Function("g", [p], [ca.jacobian(ca.log(F(p)[0, 0]), p)])
    for k, c in ((1.0, 0.2), (4.0, 0.1), (0.5, 0.7)):
        lam0 = float(F([k, c])[0, 0])
        assert lam0 == pytest.approx(math.pi * 1.0 * 2.0 / (2 * k * c), rel=1e-3)
        assert np.asarray(g([k, c])).ravel() * [k, c] == pytest.approx([-1.0, -1.0], rel=2e-3)


def test_log_grid_error_follows_the_damping_rule():
    """Trapezoid in ln(omega): error ~ 2 exp(-2 pi zeta / h) for a mode of damping zeta.

    zeta = 0.025 with h = 2.3 % (600 points over 1e-3..1e3): ~2e-3; with the default
    automatic grid (h <= zeta / 3 from the modes of A at the nominal design) < 1e-4.
    """
    model = oscillator_model(False)
    model.parameter_values[model.parameter_index("primary.vertical_stiffness")] = 4.0
    model.parameter_values[model.parameter_index("primary.vertical_damping")] = 0.1
    case = white_case()
    names = ["primary.vertical_stiffness"]
    from scipy.integrate import quad

    exact = quad(lambda w: 2.0 / abs(4.0 - w**2 + 0.1j * w) ** 2, 1e-3, 1e3,
                 points=[1.9, 2.0, 2.1], limit=500, epsabs=0, epsrel=1e-11)[0]
    assert exact == pytest.approx(math.pi * 2.0 / (2 * 4.0 * 0.1), rel=1e-4)  # Crandall-Mark
    h = math.log(1e6) / 599
    err = abs(float(spectral_moments_function(model, case, names, n_points=600)([4.0])[0, 0])
              / exact - 1)
    assert 0.2 < err / (2 * math.exp(-2 * math.pi * 0.025 / h)) < 5
    auto = float(spectral_moments_function(model, case, names)([4.0])[0, 0])
    assert auto == pytest.approx(exact, rel=1e-4)


def test_tuned_absorber_variance_optimum_is_warburton():
    """Undamped primary + absorber (mass ratio 0.1), white base acceleration.

    Minimising the gap variance over the absorber stiffness and damping with the exact
    AD gradient reproduces Warburton's (1982) optimum f = sqrt(1 - mu/2)/(1 + mu),
    zeta = sqrt(mu (1 - mu/4) / (4 (1 + mu)(1 - mu/2))).
    """
    model = oscillator_model(True)
    names = ["secondary.vertical_stiffness", "secondary.vertical_damping"]
    F = spectral_moments_function(model, white_case(w1=1e-2, w2=1e2), names, n_points=1500)
    x = ca.MX.sym("x", 2)  # log-scaled design
    p = ca.exp(x) * np.array([0.08, 0.03])
    S = ca.nlpsol("S", "ipopt", {"x": x, "f": ca.log(F(p)[0, 0])},
                  {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-12})
    sol = np.exp(np.asarray(S(x0=[0.0, 0.0])["x"]).ravel()) * [0.08, 0.03]
    mu, m2 = 0.1, 0.1
    w2 = math.sqrt(sol[0] / m2)
    assert w2 == pytest.approx(math.sqrt(1 - mu / 2) / (1 + mu), rel=2e-3)
    assert sol[1] / (2 * m2 * w2) == pytest.approx(
        math.sqrt(mu * (1 - mu / 4) / (4 * (1 + mu) * (1 - mu / 2))), rel=1e-2)


@pytest.fixture(scope="module")
def capsule():
    return build_capsule_model("kisilowski2020", layout="3d", guideway="rigid")


NAMES = ["primary.vertical_stiffness", "primary.vertical_damping",
         "secondary.vertical_damping", "secondary.lateral_stiffness",
         "primary.lateral_damping"]


def _nominal(model, names=NAMES):
    return np.array([model.parameter_values[model.parameter_index(n)] for n in names])


def test_symbolic_linearisation_matches_linearize_and_stochastic_response(capsule):
    """Independent implementations: control.StateSpace from linearize + numpy resolvent."""
    from hldesign.design.spectral import _core

    core = _core(capsule, NAMES, clearance_channels(capsule))
    A = np.asarray(ca.Function("A", [core.pv], [core.A])(_nominal(capsule)))
    sys = linearize(capsule)
    assert A == pytest.approx(np.asarray(sys.A), abs=1e-9 * np.max(np.abs(A)))
    case = SpectralCase(1000.0)
    lam = np.asarray(spectral_moments_function(capsule, case, NAMES)(_nominal(capsule)))
    ch = clearance_channels(capsule)
    for direction in ("vertical", "lateral"):
        outs = [c for c in ch if direction in c]
        ref = stochastic_response(capsule, kmh(1000.0), outputs=outs, direction=direction)
        for o in outs:
            # the other direction adds a little through roll; both below 0.1 %
            assert math.sqrt(lam[ch.index(o), 0]) == pytest.approx(ref.rms[o], rel=1e-3)


def test_moment_and_peak_gradients_match_finite_differences(capsule):
    case = SpectralCase(2000.0, "high", route_length=5000.0)
    f, chans = spectral_peak_function(capsule, case, NAMES)
    p0 = _nominal(capsule) * np.array([0.5, 1.3, 0.7, 1.2, 0.8])
    p = ca.MX.sym("p", len(NAMES))
    J = np.asarray(ca.Function("J", [p], [ca.jacobian(f(p), p)])(p0))
    for j in range(len(NAMES)):
        h = 1e-5 * p0[j]
        e = np.zeros(len(NAMES))
        e[j] = h
        fd = (np.asarray(f(p0 + e)) - np.asarray(f(p0 - e))).ravel() / (2 * h)
        assert J[:, j] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.max(np.abs(J)))
    assert len(chans) == 8 and all(c.startswith("gap_") for c in chans)


def test_grid_convergence_for_a_lightly_damped_design(capsule):
    """Trapezoid on a log grid: converged to 1e-3 at the default points, damping / 20."""
    p0 = _nominal(capsule) * np.array([0.05, 0.05, 0.2, 1.0, 0.05])
    case = SpectralCase(1000.0)
    ref = np.asarray(spectral_moments_function(capsule, case, NAMES, n_points=3200)(p0))
    lam = np.asarray(spectral_moments_function(capsule, case, NAMES)(p0))
    assert lam == pytest.approx(ref, rel=1e-3)


def test_spectral_moments_match_time_domain(capsule):
    """Monte Carlo over 3 realisations x a whole period of the synthesis (0.22 s steps).

    sigma (lambda_0), the gap-rate r.m.s. (sqrt(lambda_2): the Rice ingredient) and the
    zero up-crossing rate of the gaps against the simulation; the first 3 s (start
    transient) are discarded.  Tolerances: 4 % (sigma, rate), 10 % (crossing count).
    """
    v = kmh(1000.0)
    n_comp = 400
    d_om = (2 * math.pi - 2 * math.pi / 300.0) / n_comp
    period = 2 * math.pi / (v * d_om)
    case = SpectralCase(1000.0)
    d = spectral_details(capsule, case, {})
    lam = np.asarray(spectral_moments_function(capsule, case, NAMES)(_nominal(capsule)))
    ch = clearance_channels(capsule)
    ms, rate_ms, ups = {}, {}, {}
    for seed in (11, 12, 13):
        irr = TrackIrregularity.from_psd("low", seed=seed, n_components=n_comp)
        res = simulate(capsule, v, irr, duration=3.0 + period, start_position=0.0, dt=2e-4)
        sel = res.t >= 3.0
        for o in ("gap_vertical_front_left", "gap_lateral_rear_right"):
            x = res[o][sel]
            ms[o] = ms.get(o, 0.0) + np.mean(x**2) / 3
            rate = res[o.replace("gap_", "gap_rate_", 1)][sel]
            rate_ms[o] = rate_ms.get(o, 0.0) + np.mean(rate**2) / 3
            ups[o] = ups.get(o, 0) + np.count_nonzero((x[:-1] < 0) & (x[1:] >= 0))
    for o in ms:
        i = ch.index(o)
        assert math.sqrt(ms[o]) == pytest.approx(d[o]["sigma"], rel=0.04)
        assert math.sqrt(rate_ms[o]) == pytest.approx(math.sqrt(lam[i, 2]), rel=0.04)
        assert ups[o] == pytest.approx(3 * period * d[o]["nu0"], rel=0.10)


def test_exceedance_is_consistent_with_the_peak(capsule):
    case = SpectralCase(1000.0)
    f, chans = spectral_peak_function(capsule, case, NAMES, probability=1e-2)
    pk = np.asarray(f(_nominal(capsule))).ravel()
    P = predicted_exceedance(capsule, case, {}, chans[0], [0.5 * pk[0], pk[0], 2 * pk[0]])
    # spectral_peak_function uses probability per crossing; exceedance returns it back
    assert P[1] == pytest.approx(1e-2, rel=1e-6)
    assert P[0] > 0.5 and P[2] < 1e-8
    with pytest.raises(ParameterError):
        predicted_exceedance(capsule, case, {}, "acc_carbody_vertical", [1e-3])
    with pytest.raises(ParameterError):
        spectral_details(capsule, case, {"primary.no_such": 1.0})


def test_bad_cases(capsule):
    with pytest.raises(ParameterError):
        spectral_moments_function(capsule, SpectralCase(-5.0), NAMES)
    with pytest.raises(ParameterError):
        spectral_moments_function(capsule, SpectralCase(1000.0, "medium"), NAMES)
    with pytest.raises(ParameterError):
        spectral_moments_function(capsule, SpectralCase(1000.0, wavelength_min=400.0), NAMES)
    ems = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid",
                              magnets="ems")
    f, _ = spectral_peak_function(ems, SpectralCase(1000.0), ["ems.gap_gain"])
    assert np.all(np.isfinite(np.asarray(f([262.548]))))
    with pytest.raises(HLDesignError):
        from hldesign.design.spectral import LinearCore

        LinearCore(build_capsule_model("kisilowski2020", layout="vertical"), NAMES[:1], [])
