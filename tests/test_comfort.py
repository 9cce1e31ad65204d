"""Tests of hldesign.analysis.comfort against ISO 2631-1 numbers and closed forms."""

import math

import numpy as np
import pytest
from scipy import signal

from hldesign.analysis import (
    ISO2631_PARAMETERS,
    iso2631_vdv,
    iso2631_weighted_rms,
    iso2631_weighted_signal,
    iso2631_weighting,
    sperling_weighting,
    sperling_wz,
    weighting_magnitude,
)
from hldesign.errors import ParameterError

DT = 1e-3  # 1 kHz sampling

# ISO 2631-1:1997 Table 3 weighting factors (docs/design-brief.md "Reference results" for Wk;
# Wk at 6.3 Hz also ISO 8041-1 Table B.8: 1.054).
WK_TABLE = [(1.0, 0.482), (4.0, 0.967), (6.3, 1.054), (8.0, 1.036), (16.0, 0.769)]
WD_TABLE = [(0.5, 0.853), (1.0, 1.011), (2.0, 0.890), (4.0, 0.512), (8.0, 0.253), (16.0, 0.125)]


def _sine(f, amp=1.0, duration=60.0):
    t = np.arange(int(round(duration / DT))) * DT
    return t, amp * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("f,w", WK_TABLE)
def test_wk_magnitude_matches_iso_table(f, w):
    assert weighting_magnitude("Wk", f) == pytest.approx(w, rel=0.01)


@pytest.mark.parametrize("f,w", WD_TABLE)
def test_wd_magnitude_matches_iso_table(f, w):
    assert weighting_magnitude("Wd", f) == pytest.approx(w, rel=0.01)


@pytest.mark.parametrize("name", sorted(ISO2631_PARAMETERS))
def test_polynomials_agree_with_magnitude(name):
    b, a = iso2631_weighting(name)
    f = np.logspace(-1.5, 2.3, 60)
    _, h = signal.freqs(b, a, worN=2 * np.pi * f)
    np.testing.assert_allclose(np.abs(h), weighting_magnitude(name, f), rtol=1e-9)
    # band-limited: no DC response, falls off far above the band
    assert weighting_magnitude(name, 1e-4) < 1e-3
    assert weighting_magnitude(name, 2000.0) < 0.05


def test_wd_is_velocity_proportional_above_its_transition():
    """Wd has the a-v transition only (no upward step): well above f4 and f1,
    |W| = f4^2 / (f3 f) times the 2nd-order Butterworth low-pass 1/sqrt(1 + (f/f2)^4),
    derived from the filter structure, not from the table."""
    p = ISO2631_PARAMETERS["Wd"]
    for f in (20.0, 30.0, 60.0):
        expected = p["f4"] ** 2 / (p["f3"] * f) / math.sqrt(1 + (f / p["f2"]) ** 4)
        assert weighting_magnitude("Wd", f) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("name", ["Wk", "Wd"])
@pytest.mark.parametrize("f", [1.0, 4.0, 8.0, 16.0, 40.0, 80.0])
def test_weighted_rms_of_sine(name, f):
    amp = 0.8
    _, x = _sine(f, amp)
    expected = amp / math.sqrt(2) * weighting_magnitude(name, f)
    assert iso2631_weighted_rms(x, DT, name) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("f", [1.0, 4.0, 8.0, 16.0, 40.0, 80.0])
def test_weighted_rms_bilinear(f):
    _, x = _sine(f)
    expected = weighting_magnitude("Wk", f) / math.sqrt(2)
    tol = 0.01 if f <= 40 else 0.02
    assert iso2631_weighted_rms(x, DT, "Wk", method="bilinear") == pytest.approx(expected, rel=tol)


def test_weighted_rms_two_dimensional():
    _, x1 = _sine(4.0, 1.0, 30.0)
    _, x2 = _sine(8.0, 2.0, 30.0)
    r = iso2631_weighted_rms(np.vstack([x1, x2]), DT, "Wk")
    rc = iso2631_weighted_rms(np.column_stack([x1, x2]), DT, "Wk", axis=0)
    np.testing.assert_allclose(r, rc, rtol=1e-12)
    np.testing.assert_allclose(
        r,
        [
            weighting_magnitude("Wk", 4.0) / math.sqrt(2),
            2 * weighting_magnitude("Wk", 8.0) / 2**0.5,
        ],
        rtol=0.01,
    )
    y = iso2631_weighted_signal(np.vstack([x1, x2]), DT)
    assert y.shape == (2, x1.size)


def test_vdv_of_sine():
    f, amp, duration = 5.0, 1.3, 60.0
    _, x = _sine(f, amp, duration)
    aw = amp * weighting_magnitude("Wk", f)
    # integral of sin^4 over whole periods = 3T/8
    expected = aw * (3 * duration / 8) ** 0.25
    assert iso2631_vdv(x, DT, "Wk") == pytest.approx(expected, rel=0.01)


def test_unknown_weighting_and_bad_input():
    _, x = _sine(1.0, duration=5.0)
    with pytest.raises(ParameterError, match="'Wz'"):
        iso2631_weighted_rms(x, DT, "Wz")
    with pytest.raises(ParameterError, match="'Wq'"):
        iso2631_weighting("Wq")
    with pytest.raises(ParameterError, match="dt"):
        iso2631_weighted_rms(x, -DT)
    with pytest.raises(ParameterError, match="method"):
        iso2631_weighted_rms(x, DT, method="magic")
    bad = x.copy()
    bad[10] = np.nan
    with pytest.raises(ParameterError, match="NaN"):
        iso2631_vdv(bad, DT)
    with pytest.raises(ParameterError, match="too short"):
        iso2631_weighted_rms(x[:3], DT)
    with pytest.raises(ParameterError, match="too coarse"):
        iso2631_weighted_rms(x, 0.01, method="bilinear")


# ---------------------------------------------------------------- Sperling
def _b_closed_form(f):
    return 0.588 * math.sqrt(
        (1.911 * f**2 + (0.25 * f**2) ** 2)
        / ((1 - 0.277 * f**2) ** 2 + (1.563 * f - 0.0368 * f**3) ** 2)
    )


@pytest.mark.parametrize("f", [0.5, 1.0, 2.0, 5.0, 10.0, 20.0])
def test_sperling_weighting_formula(f):
    assert sperling_weighting(f, "vertical") == pytest.approx(_b_closed_form(f), rel=1e-12)
    assert sperling_weighting(f, "lateral") == pytest.approx(1.25 * _b_closed_form(f), rel=1e-12)


@pytest.mark.parametrize("f", [1.0, 2.0, 5.0])
def test_sperling_weighting_matches_classical_correction_factor(f):
    # Sperling's original per-component form Wz = 0.896 (a^3 F(f)/f)^(1/10) with the
    # tabulated vertical correction F(f) = 0.325 f^2 (0.5..5.9 Hz); B(f) is its fit.
    a = 50.0  # cm/s^2
    classical = 0.896 * (a**3 * 0.325 * f**2 / f) ** 0.1
    assert (a * sperling_weighting(f)) ** 0.3 == pytest.approx(classical, rel=0.015)


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
@pytest.mark.parametrize("f", [1.0, 3.0, 5.0, 12.0])
def test_sperling_wz_single_sine_closed_form(direction, f):
    amp = 0.35  # m/s^2
    _, x = _sine(f, amp, 20.0)
    b = _b_closed_form(f) * (1.25 if direction == "lateral" else 1.0)
    expected = (100.0 * amp * b) ** 0.3  # amplitude in cm/s^2
    assert sperling_wz(x, DT, direction) == pytest.approx(expected, rel=1e-6)
    assert sperling_wz(x, DT, direction, method="rms") == pytest.approx(expected, rel=1e-6)


def test_sperling_scaling_and_superposition():
    f1, f2 = 2.0, 6.0
    _, x1 = _sine(f1, 0.2, 20.0)
    _, x2 = _sine(f2, 0.5, 20.0)
    w1 = sperling_wz(x1, DT)
    assert sperling_wz(3.0 * x1, DT) == pytest.approx(3.0**0.3 * w1, rel=1e-9)
    assert sperling_wz(x1, DT, "lateral") == pytest.approx(1.25**0.3 * w1, rel=1e-9)
    w2 = sperling_wz(x2, DT)
    assert sperling_wz(x1 + x2, DT) == pytest.approx((w1**10 + w2**10) ** 0.1, rel=1e-9)


def test_sperling_rms_form_matches_forstberg_constant():
    # Forstberg / Gangadharan write the energy form as Wz = 4.42 a_wB,rms^0.3 with the
    # B-weighted r.m.s. in m/s^2: 4.42 = 100^0.3 * 2^0.15 (to 0.1 %).
    f, amp = 4.0, 0.6
    _, x = _sine(f, amp, 20.0)
    a_rms = amp * _b_closed_form(f) / math.sqrt(2)
    assert sperling_wz(x, DT, method="rms") == pytest.approx(4.42 * a_rms**0.3, rel=2e-3)


def test_sperling_invalid():
    _, x = _sine(2.0, duration=5.0)
    with pytest.raises(ParameterError, match="direction"):
        sperling_wz(x, DT, "longitudinal")
    with pytest.raises(ParameterError, match="fmin"):
        sperling_wz(x, DT, fmin=10.0, fmax=5.0)
    with pytest.raises(ParameterError, match="f must"):
        sperling_weighting(-1.0)
    with pytest.raises(ParameterError, match="no spectral line"):
        sperling_wz(x[:8], DT, fmin=0.5, fmax=30.0)


# -- the fast paths (cached weights, band-only spectrum) against the plain definitions ----
def _wz_from_amplitude_spectrum(x, dt, direction, fmin=0.5, fmax=30.0, axis=-1):
    """Sperling Wz (both forms) from the general amplitude spectrum, no caching."""
    from hldesign.analysis import amplitude_spectrum

    f, amp = amplitude_spectrum(x, dt, window="rect", detrend="mean", axis=axis)
    sel = (f >= fmin) & (f <= fmax)
    ab = np.compress(sel, amp, axis=axis) * 100.0
    b = sperling_weighting(f[sel], direction)
    ab = ab * (b if axis in (-1, ab.ndim - 1) else b[:, None])
    return np.sum(ab**3, axis=axis) ** 0.1, np.sum(ab**2, axis=axis) ** 0.15


def _weighted_by_direct_response(x, dt, name):
    """ISO weighting by zero-padded FFT with W(j 2 pi f) evaluated afresh (numpy FFT)."""
    from scipy import fft

    n = x.shape[-1]
    nfft = fft.next_fast_len(2 * n, real=True)
    f = np.fft.rfftfreq(nfft, dt)
    b, a = iso2631_weighting(name)
    _, h = signal.freqs(b, a, worN=2 * np.pi * f)
    return np.fft.irfft(np.fft.rfft(x, n=nfft) * h, n=nfft)[..., :n]


@pytest.mark.parametrize("n, dt", [(11251, 0.0001), (4000, 0.002), (4001, 0.002)])
def test_sperling_fast_path_equals_the_amplitude_spectrum_definition(n, dt):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((2, n)) + 0.3      # broadband, with a mean to remove
    for direction in ("vertical", "lateral"):
        spec, rms = _wz_from_amplitude_spectrum(x, dt, direction)
        np.testing.assert_allclose(sperling_wz(x, dt, direction), spec, rtol=1e-12)
        np.testing.assert_allclose(sperling_wz(x, dt, direction, method="rms"), rms,
                                   rtol=1e-12)
        # time along axis 0, and one channel at a time (same cache entries)
        np.testing.assert_allclose(sperling_wz(x.T, dt, direction, axis=0), spec, rtol=1e-12)
        assert sperling_wz(x[1], dt, direction) == pytest.approx(spec[1], rel=1e-12)
    # a narrower band is its own cache entry, not the previous one
    narrow, _ = _wz_from_amplitude_spectrum(x, dt, "vertical", fmin=2.0, fmax=8.0)
    np.testing.assert_allclose(sperling_wz(x, dt, fmin=2.0, fmax=8.0), narrow, rtol=1e-12)


@pytest.mark.parametrize("name", ["Wk", "Wd", "Wb"])
def test_cached_weighting_equals_a_fresh_response(name):
    rng = np.random.default_rng(3)
    for n, dt in [(3000, 0.001), (3000, 0.0005), (2999, 0.001), (3000, 0.001)]:
        x = rng.standard_normal(n)
        ref = _weighted_by_direct_response(x, dt, name)
        y = iso2631_weighted_signal(x, dt, name)
        np.testing.assert_allclose(y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
        assert y.flags.writeable and y.shape == (n,)
