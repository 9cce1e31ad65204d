"""Deterministic track events and long-wave random track against closed forms."""

import math

import numpy as np
import pytest
from _models import quarter_car
from scipy import integrate, signal

from hldesign.irregularity import (
    CosineBump,
    GermanHighSpeedPSD,
    SettlementStep,
    SpanJoints,
    TrackIrregularity,
    ZeroProfile,
    profile_from_dict,
    synthesize,
)
from hldesign.irregularity.track import LONG_WAVE_SPLIT, synthesize_band
from hldesign.simulation import simulate


def test_cosine_bump_closed_forms():
    b = CosineBump(at=10.0, height=4e-3, length=20.0)
    assert b(np.array([20.0]))[0] == pytest.approx(4e-3, rel=1e-15)
    assert np.all(b(np.array([9.99, 30.01])) == 0.0)
    area = integrate.quad(lambda x: float(b(np.array([x]))[0]), 0, 40, points=[10, 30])[0]
    assert area == pytest.approx(0.5 * 4e-3 * 20.0, rel=1e-10)  # h l / 2
    x = np.linspace(10.5, 29.5, 7)
    fd = (b(x + 1e-6) - b(x - 1e-6)) / 2e-6
    np.testing.assert_allclose(b.derivative(x), fd, rtol=1e-6, atol=1e-12)
    assert b.is_smooth and b.shortest_wavelength == 20.0
    assert profile_from_dict(b.to_dict()) == b


def test_span_joints_steps_kinks_and_camber():
    L, step, kink = 25.0, 1e-3, 2e-3
    p = SpanJoints(L, 6, step=step, kink=kink, ramp_length=0.1)
    e = 1e-6
    for j in range(1, 6):
        xj = j * L
        jump = p(np.array([xj + 0.05 + e]))[0] - p(np.array([xj - 0.05 - e]))[0]
        assert abs(jump) == pytest.approx(step, rel=1e-3)  # the step (camber slope ~ 0 here)
        assert np.sign(jump) == (1 if j % 2 == 0 else -1)
    q = SpanJoints(L, 6, kink=kink)  # kinks alone: slope jump at the interior joints
    for j in range(1, 6):
        d = q.derivative(np.array([j * L + e]))[0] - q.derivative(np.array([j * L - e]))[0]
        assert d == pytest.approx(kink, rel=1e-6)
    assert q(np.array([2.5 * L]))[0] == pytest.approx(kink * L / 8, rel=1e-12)  # mid-span
    assert q(np.array([3 * L]))[0] == pytest.approx(0.0, abs=1e-18)
    assert not p.is_smooth and np.all(np.isin(np.arange(7) * L, p.knots()))
    assert profile_from_dict(p.to_dict()).to_dict() == p.to_dict()


def _variance(profile, lo, hi):
    """Variance [m^2] of the cosines of a (sum of) harmonic profile(s) in a band [m]."""
    terms = getattr(profile, "terms", (profile,))
    w = np.concatenate([t.wavenumbers for t in terms])
    a = np.concatenate([t.amplitudes for t in terms])
    sel = (w >= 2 * math.pi / hi) & (w <= 2 * math.pi / lo)
    return float(np.sum(a[sel] ** 2) / 2)


def test_long_wave_band_carries_its_spectral_variance():
    psd = GermanHighSpeedPSD("low", "vertical")

    def exact(lo, hi):
        return integrate.quad(lambda w: float(psd(np.array([w]))[0]), 2 * math.pi / hi,
                              2 * math.pi / lo, limit=200)[0]

    z = synthesize_band(psd, 7, 1.0, 1000.0)
    for lo, hi in [(300.0, 500.0), (500.0, 1000.0), (1.0, 300.0)]:
        assert _variance(z, lo, hi) == pytest.approx(exact(lo, hi), rel=0.02)
    # one comb over 1-1000 m puts 5 cosines above 300 m (the same five wavelengths in
    # every realisation); the split band puts LONG_WAVE_COMPONENTS there
    one_comb = synthesize(psd, wavelength_min=1.0, wavelength_max=1000.0, seed=7)
    assert np.sum(one_comb.wavenumbers < 2 * math.pi / 300) == 5
    assert np.sum(z.terms[1].wavenumbers < 2 * math.pi / 300) == 400
    assert TrackIrregularity.from_psd("low", 3, wavelength_max=1000.0).band() == {
        "vertical": [1.0, 1000.0], "lateral": [1.0, 1000.0]}
    # bands up to the split are the earlier realisations, unchanged
    a = TrackIrregularity.from_psd("low", 3).vertical
    b = synthesize(GermanHighSpeedPSD("low", "vertical"), seed=6)
    x = np.linspace(0, 600, 1001)
    np.testing.assert_array_equal(a(x), b(x))


def test_long_wave_sample_psd_matches_the_spectrum():
    """Ensemble periodogram of synthesised 300-1000 m track against S(Omega)."""
    psd = GermanHighSpeedPSD("low", "vertical")
    dx, n = 2.0, 2**14  # 32.8 km records: 0.19 mrad/m resolution
    x = np.arange(n) * dx
    f, pxx = None, 0.0
    for s in range(12):
        z = synthesize_band(psd, 100 + s, 1.0, 1000.0)(x)
        f, p = signal.welch(z, fs=1 / dx, nperseg=n // 4, window="hann")
        pxx = pxx + p / 12
    omega = 2 * math.pi * f
    band = (omega > 2 * math.pi / 800) & (omega < 2 * math.pi / 350)
    s_emp = pxx[band] / (2 * math.pi)  # one-sided per (cycles/m) -> per (rad/m)
    ratio = np.mean(s_emp) / np.mean(psd(omega[band]))
    assert ratio == pytest.approx(1.0, abs=0.15)


def test_fade_detrends_long_waves_at_the_ramp_start():
    irr = TrackIrregularity.from_psd("low", 5, wavelength_max=1000.0)
    f = irr.faded(20.0, 50.0)
    z, zp = f.vertical(np.array([20.0])), f.vertical.derivative(np.array([20.0]))
    assert z[0] == 0.0 and zp[0] == 0.0
    long = irr.vertical.terms[1]
    # beyond the ramp: the track minus the long waves' value and slope at the start
    x = np.array([100.0, 300.0])
    lin = long(np.array([20.0]))[0] + long.derivative(np.array([20.0]))[0] * (x - 20.0)
    np.testing.assert_allclose(f.vertical(x), irr.vertical(x) - lin, rtol=1e-12, atol=1e-15)


def _reference_gap(profile, v, t, length=1.0, x0=-0.5):
    """Exact linear response of the quarter car (hand-written matrices, scipy.lsim)."""
    m_c, m_f, k1, c1, k2, c2 = 1000.0, 200.0, 2e5, 500.0, 4e4, 2e3
    xs = x0 + v * t

    # the magnet's average of the profile over its length, from the antiderivative on a
    # 1 mm grid (trapezoid rule; the toolkit uses a spline or piecewise-linear sampler)
    g = np.arange(xs[0] - length, xs[-1] + length, 1e-3)
    F = integrate.cumulative_trapezoid(profile(g), g, initial=0.0)
    r = (np.interp(xs + length / 2, g, F) - np.interp(xs - length / 2, g, F)) / length
    rd = v * (profile(xs + length / 2) - profile(xs - length / 2)) / length
    # states [zc, zf, zc', zf']; inputs [r, r']
    A = np.array([[0, 0, 1, 0], [0, 0, 0, 1],
                  [-k2 / m_c, k2 / m_c, -c2 / m_c, c2 / m_c],
                  [k2 / m_f, -(k1 + k2) / m_f, c2 / m_f, -(c1 + c2) / m_f]])
    B = np.array([[0, 0], [0, 0], [0, 0], [k1 / m_f, c1 / m_f]])
    C = np.array([[0, -1, 0, 0]])
    D = np.array([[1, 0]])
    _, y, _ = signal.lsim((A, B, C, D), np.column_stack([r, rd]), t)
    return y


@pytest.mark.parametrize("profile, kmh", [
    (CosineBump(20.0, 5e-3, 15.0), 100.0),               # smooth: fused kernel
    (SettlementStep(25.0, 3e-3, 0.2), 100.0),            # step on a 0.2 m ramp: schedule path
    (SpanJoints(25.0, 3, step=1e-3, kink=2e-3), 150.0),  # steps and kinks at every joint
])
def test_event_response_matches_the_exact_linear_solution(profile, kmh):
    m = quarter_car()
    v = kmh / 3.6
    r = simulate(m, v, TrackIrregularity(profile, ZeroProfile()), dt=2e-4, distance=90.0,
                 fade_in=0.0)
    ref = _reference_gap(profile, v, r.t[::4])  # lsim interpolates the input linearly
    gap = r["gap_vertical_front"][::4]
    peak = np.max(np.abs(ref))
    assert np.max(np.abs(gap - ref)) <= 2e-3 * peak
    assert np.max(np.abs(gap)) == pytest.approx(peak, rel=2e-3)


def test_split_is_where_the_docs_say():
    assert LONG_WAVE_SPLIT == 300.0


def test_event_and_long_wave_load_cases():
    from hldesign.design import TuningProblem
    from hldesign.design.cases import EVENTS, realisation_irregularity, track_events

    pr = TuningProblem(track_cases=("random", "events", "long-wave"), speeds_kmh=(1000.0,))
    rnd, ev, lw = pr.cases()
    assert [c.track for c in (rnd, ev, lw)] == ["random", "events", "long-wave"]
    assert len({rnd.label, ev.label, lw.label}) == 3
    assert "1-1000 m" in lw.describe() and "1 mm steps" in ev.describe()
    a = realisation_irregularity(pr, rnd, 12, wavelength_min=1.0)
    b = realisation_irregularity(pr, ev, 12, wavelength_min=1.0)
    e = track_events()
    x = np.linspace(0.0, 600.0, 2401)
    np.testing.assert_allclose(b.vertical(x), a.vertical(x) + e.vertical(x), atol=1e-15)
    np.testing.assert_allclose(b.lateral(x), a.lateral(x) + e.lateral(x), atol=1e-15)
    assert e.vertical.step == EVENTS["vertical"]["step"] and e.vertical.span_length == 25.0
    assert realisation_irregularity(pr, lw, 12, wavelength_min=1.0).band()["vertical"] == [
        1.0, 1000.0]
