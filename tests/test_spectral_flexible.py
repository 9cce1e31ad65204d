"""Span passing on the flexible guideway: harmonics through H(jw; p) vs the time domain."""

import casadi as ca
import numpy as np
import pytest

from hldesign.design.spectral import (
    SpectralCase,
    clearance_channels,
    predicted_exceedance,
    span_passing_function,
    spectral_details,
    spectral_peak_function,
)
from hldesign.model import build_capsule_model
from hldesign.simulation import kmh, simulate

NAMES = ["primary.vertical_stiffness", "primary.vertical_damping", "secondary.vertical_damping"]


@pytest.fixture(scope="module")
def flexible():
    return build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible")


def test_periodic_span_passing_matches_the_simulation(flexible):
    """The deflection under the magnets, expanded in v/L harmonics and passed through the
    rigid vehicle's H(jw; p), reproduces the coupled simulation's gap in the periodic part
    of the run (spans 6..18): 1 % of the peak, at the nominal and at a changed design
    (the deflection taken from a simulation at that design)."""
    v = kmh(1000.0)
    case = SpectralCase(1000.0)
    L = flexible.beam.span_length
    for scale in (1.0, 0.4):
        design = {"primary.vertical_damping": scale * flexible.parameter_values[
            flexible.parameter_index("primary.vertical_damping")]}
        from hldesign.design.spectral import span_passing

        sp = span_passing(flexible, v, parameters=design)
        fn, _ = span_passing_function(flexible, case, NAMES, None, sp)
        p = [design.get(n, flexible.parameter_values[flexible.parameter_index(n)])
             for n in NAMES]
        peak, gap, _, entry = (np.asarray(x) for x in fn(p))
        res = simulate(flexible, v, None, dt=L / (v * 256), parameters=design)
        ch = clearance_channels(flexible)
        for i, c in enumerate(ch):
            sim = res[c][6 * 256:18 * 256].reshape(12, 256)
            # same phase: both periods start where the front magnet's run started
            ref = sim.mean(axis=0)
            amp = np.max(np.abs(ref))
            rec = np.interp(np.arange(256) / 256, np.arange(gap.shape[1]) / gap.shape[1],
                            gap[i], period=1.0)
            assert np.max(np.abs(rec - ref)) < 0.01 * amp, (scale, c)
            assert peak[i, 0] >= np.max(np.abs(res[c][6 * 256:18 * 256])) * 0.999
            assert peak[i, 0] >= 0.999 * np.max(np.abs(res[c]))  # entry factor included
            assert entry[i, 0] >= 1.0


def test_combinations_and_gradients_on_the_flexible_guideway(flexible):
    case = SpectralCase(2000.0)
    f_sum, ch = spectral_peak_function(flexible, case, NAMES)
    f_rice, _ = spectral_peak_function(flexible, case, NAMES, combination="rice")
    p0 = np.array([flexible.parameter_values[flexible.parameter_index(n)] for n in NAMES])
    d = spectral_details(flexible, case, {})
    s, r = np.asarray(f_sum(p0)).ravel(), np.asarray(f_rice(p0)).ravel()
    for i, c in enumerate(ch):
        det, rnd = d[c]["span_passing_peak"], d[c]["random_peak"]
        assert det > 0
        assert s[i] == pytest.approx(det + rnd)
        assert max(det, rnd) < r[i] < s[i]
        P = predicted_exceedance(flexible, case, {}, c, [r[i]], combination="rice")
        assert P[0] == pytest.approx(1e-3, rel=1e-6)
    p = ca.MX.sym("p", len(NAMES))
    for f in (f_sum, f_rice):
        J = np.asarray(ca.Function("J", [p], [ca.jacobian(f(p), p)])(p0))
        for j in range(len(NAMES)):
            e = np.zeros(len(NAMES))
            e[j] = 1e-5 * p0[j]
            fd = (np.asarray(f(p0 + e)) - np.asarray(f(p0 - e))).ravel() / (2 * e[j])
            assert J[:, j] == pytest.approx(fd, rel=1e-4, abs=1e-6 * np.max(np.abs(J)))


def test_refresh_span_passing_moves_the_linearisation_point(flexible):
    """After refresh at a design, the span-passing peak at that design is the coupled
    simulation's (entry included), and the cached peak Function is rebuilt."""
    from hldesign.design.spectral import refresh_span_passing

    case = SpectralCase(1000.0)
    f0, _ = spectral_peak_function(flexible, case, NAMES)
    design = {"secondary.vertical_damping": 3 * flexible.parameter_values[
        flexible.parameter_index("secondary.vertical_damping")]}
    sp = refresh_span_passing(flexible, case, design)
    assert sp.design == design
    f1, ch = spectral_peak_function(flexible, case, NAMES)
    assert f1 is not f0
    d = spectral_details(flexible, case, design)
    res = simulate(flexible, kmh(1000.0), None, parameters=design,
                   dt=flexible.beam.span_length / (kmh(1000.0) * 256))
    for c in ch:
        assert d[c]["span_passing_peak"] == pytest.approx(np.max(np.abs(res[c])), rel=0.02)
    refresh_span_passing(flexible, case, None)  # back to the model's values for other tests


def test_guideway_coupling_limits():
    """The spans' receptance in the loop: a 1e4 x stiffer guideway (E and I both 100 x,
    each within the parameter set's physical bounds) gives the rigid result;
    coupling=False is exactly the rigid-guideway model; the real spans make the rear gaps
    (span excited by the front magnets) rougher than the front ones."""
    from hldesign.design.spectral import spectral_moments_function
    from hldesign.parameters import load_parameter_set

    case = SpectralCase(1000.0)
    names = ["primary.vertical_damping"]
    ps = load_parameter_set("kisilowski2020")
    stiff = build_capsule_model(ps.updated({"guideway.youngs_modulus": 100 * 35.748e9,
                                            "guideway.second_moment_of_area": 100 * 0.543244}),
                                layout="vertical", guideway="flexible")
    rigid = build_capsule_model(ps, layout="vertical", guideway="rigid")
    real = build_capsule_model(ps, layout="vertical", guideway="flexible")
    c0 = [1.075e6]
    ref = np.asarray(spectral_moments_function(rigid, case, names)(c0))
    lam_stiff = np.asarray(spectral_moments_function(stiff, case, names)(c0))
    assert lam_stiff == pytest.approx(ref, rel=2e-3)
    off = np.asarray(spectral_moments_function(real, case, names, coupling=False)(c0))
    assert off == pytest.approx(ref, rel=1e-12)
    lam = np.asarray(spectral_moments_function(real, case, names)(c0))
    ch = clearance_channels(real)
    front, rear = ch.index("gap_vertical_front"), ch.index("gap_vertical_rear")
    assert lam[front, 0] < ref[front, 0] and lam[rear, 0] > ref[rear, 0]
