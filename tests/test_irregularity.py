"""Tests of hldesign.irregularity: spectra, synthesis, profiles, files, provenance.

Every expected value here comes from mathematics (closed forms, independent
quadrature, finite differences, hand-computed interpolation) or from the
published constants typed in literally -- never from output of the code under
test.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy import integrate, signal

from hldesign.errors import ParameterError
from hldesign.irregularity import (
    FRAPSD,
    GermanHighSpeedPSD,
    HarmonicProfile,
    PierSettlement,
    Profile,
    ScaledProfile,
    SettlementStep,
    SineProfile,
    SumProfile,
    TabulatedProfile,
    TrackIrregularity,
    ZeroProfile,
    get_psd,
    profile_from_dict,
    psd_from_dict,
    psd_names,
    synthesize,
)

# Published constants, typed in independently of the module.
OMEGA_C_DE, OMEGA_R_DE = 0.8246, 0.0206  # rad/m
A_DE = {  # m^2 rad/m
    ("low", "vertical"): 4.032e-7,
    ("low", "alignment"): 2.119e-7,
    ("high", "vertical"): 1.080e-6,
    ("high", "alignment"): 6.125e-7,
}
# FRA track spectra (Hamid et al., FRA 1983) as the literature tabulates them, one row per
# parameter over classes 1..6 (e.g. X. Lei, High Speed Railway Track Dynamics, ch. 5), typed
# row by row from that layout (the module keeps a per-class dict).
FRA_ROWS = {
    "A_v cm^2 rad/m": (1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339),
    "A_a cm^2 rad/m": (3.3634, 1.2107, 0.4128, 0.3027, 0.0762, 0.0339),
}
OMEGA_C_FRA = 0.8245  # rad/m, all classes
A_FRA_CM2 = {c: (FRA_ROWS["A_v cm^2 rad/m"][c - 1], FRA_ROWS["A_a cm^2 rad/m"][c - 1])
             for c in range(1, 7)}

LAM_MIN, LAM_MAX, N_COMP = 1.0, 300.0, 2000
W_LO, W_HI = 2 * math.pi / LAM_MAX, 2 * math.pi / LAM_MIN
D_OMEGA = (W_HI - W_LO) / N_COMP
#: the synthesised sum of cosines on midpoints repeats (up to a common phase)
#: after 2 pi / dOmega; over one such length the cross terms integrate to zero.
RECURRENCE_LENGTH = 2 * math.pi / D_OMEGA


def _band_integral(psd, w_lo=W_LO, w_hi=W_HI):
    """Integral of S over [w_lo, w_hi] by adaptive quadrature [m^2]."""
    val, err = integrate.quad(
        lambda w: float(psd(w)),
        w_lo,
        w_hi,
        limit=500,
        epsabs=0.0,
        epsrel=1e-10,
        points=[OMEGA_R_DE * 2, OMEGA_C_DE],
    )
    assert err < 1e-6 * val
    return val


# ---------------------------------------------------------------------------
# Spectra: constants and units
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(("level", "component"), list(A_DE))
def test_german_closed_form_and_limits(level, component):
    psd = GermanHighSpeedPSD(level, component)
    a = A_DE[(level, component)]
    w = np.geomspace(1e-3, 50.0, 200)
    expected = a * OMEGA_C_DE**2 / ((w**2 + OMEGA_R_DE**2) * (w**2 + OMEGA_C_DE**2))
    np.testing.assert_allclose(psd(w), expected, rtol=1e-13)
    # Omega -> 0: S -> A / Omega_r^2 ; Omega >> Omega_c: S -> A Omega_c^2 / Omega^4
    np.testing.assert_allclose(psd(np.array([0.0])), a / OMEGA_R_DE**2, rtol=1e-13)
    w_hi = 1e3
    np.testing.assert_allclose(psd(w_hi), a * OMEGA_C_DE**2 / w_hi**4, rtol=1e-5)
    assert psd.name == f"german-{level}-{component}"
    assert get_psd(psd.name) == psd


@pytest.mark.parametrize("component", ["vertical", "alignment"])
def test_german_high_over_low_ratio(component):
    w = np.geomspace(1e-3, 20.0, 50)
    ratio = GermanHighSpeedPSD("high", component)(w) / GermanHighSpeedPSD("low", component)(w)
    expected = A_DE[("high", component)] / A_DE[("low", component)]
    np.testing.assert_allclose(ratio, expected, rtol=1e-13)
    assert expected > 2.5  # high interference is the rougher track


@pytest.mark.parametrize("track_class", range(1, 7))
@pytest.mark.parametrize("component", ["vertical", "alignment"])
def test_fra_closed_form_in_si(track_class, component):
    psd = FRAPSD(track_class, component)
    a_cm2 = A_FRA_CM2[track_class][0 if component == "vertical" else 1]
    a_si = a_cm2 * 1e-4  # 1 cm^2 = 1e-4 m^2 exactly
    w = np.geomspace(1e-2, 30.0, 100)
    expected = 0.25 * a_si * OMEGA_C_FRA**2 / (w**2 * (w**2 + OMEGA_C_FRA**2))
    np.testing.assert_allclose(psd(w), expected, rtol=1e-13)
    # asymptotes: k A / Omega^2 below the corner, k A Omega_c^2 / Omega^4 above
    np.testing.assert_allclose(psd(1e-5), 0.25 * a_si / 1e-10, rtol=1e-9)
    np.testing.assert_allclose(psd(1e3), 0.25 * a_si * OMEGA_C_FRA**2 / 1e12, rtol=1e-5)
    assert psd.name == f"fra-{track_class}-{component}"
    assert get_psd(psd.name) == psd


def test_fra_table_relations_of_the_publication():
    """Relations of the published table a transcription error would break: class 1 alignment
    is the roughest entry, class 2 alignment equals class 1 vertical, class 6 vertical equals
    class 6 alignment; the spectra at the corner, S(Omega_c) = k A / (2 Omega_c^2), are
    evaluated here from the rows above."""
    av, aa = FRA_ROWS["A_v cm^2 rad/m"], FRA_ROWS["A_a cm^2 rad/m"]
    assert max(av + aa) == aa[0]
    assert aa[1] == av[0] and av[5] == aa[5]
    for c in range(1, 7):
        for comp, a_cm2 in (("vertical", av[c - 1]), ("alignment", aa[c - 1])):
            corner = 0.25 * a_cm2 * 1e-4 / (2 * OMEGA_C_FRA**2)
            assert FRAPSD(c, comp)(OMEGA_C_FRA) == pytest.approx(corner, rel=1e-12)


@pytest.mark.parametrize("component", ["vertical", "alignment"])
def test_fra_class_ordering(component):
    w = np.geomspace(W_LO, W_HI, 100)
    spectra = np.array([FRAPSD(c, component)(w) for c in range(1, 7)])
    # class 6 (best) is smoother than class 5, ... than class 1 at every wavenumber
    assert np.all(np.diff(spectra, axis=0) < 0.0)


def test_fra_and_german_orders_of_magnitude():
    # Sanity of the unit conversion: the best FRA class (6) and the German
    # low-interference spectrum are the same order of magnitude at 10 m
    # wavelength (a cm^2 / m^2 slip would make them differ by 1e4).
    w = 2 * math.pi / 10.0
    ratio = FRAPSD(6, "vertical")(w) / GermanHighSpeedPSD("low", "vertical")(w)
    assert 0.1 < ratio < 10.0


@pytest.mark.parametrize(
    ("factory", "field", "value"),
    [
        (lambda: GermanHighSpeedPSD("medium", "vertical"), "level", "medium"),
        (lambda: GermanHighSpeedPSD("low", "gauge"), "component", "gauge"),
        (lambda: FRAPSD(7, "vertical"), "track_class", "7"),
        (lambda: FRAPSD(0), "track_class", "0"),
        (lambda: FRAPSD(2.5), "track_class", "2.5"),
        (lambda: FRAPSD(3, "crosslevel"), "component", "crosslevel"),
    ],
)
def test_invalid_spectrum_parameters(factory, field, value):
    with pytest.raises(ParameterError) as exc:
        factory()
    assert field in str(exc.value)
    assert value in str(exc.value)


def test_get_psd_names_and_unknown():
    for name in ("german-low-vertical", "german-high-alignment", "fra-5-vertical"):
        assert get_psd(name).name == name
    assert get_psd("German-Low-Vertical").name == "german-low-vertical"
    assert len(psd_names()) == 2 * 2 + 6 * 2
    with pytest.raises(ParameterError) as exc:
        get_psd("fra-9-vertical")
    msg = str(exc.value)
    assert "fra-9-vertical" in msg
    assert "german-low-vertical" in msg and "fra-6-alignment" in msg


def test_psd_dict_round_trip():
    for name in psd_names():
        psd = get_psd(name)
        d = json.loads(json.dumps(psd.to_dict()))
        assert psd_from_dict(d) == psd
    with pytest.raises(ParameterError):
        psd_from_dict({"type": "iso8608"})


# ---------------------------------------------------------------------------
# Synthesis: amplitudes, variance, spectrum, seeds
# ---------------------------------------------------------------------------


def test_synthesis_components_follow_the_definition():
    psd = get_psd("german-low-vertical")
    p = synthesize(psd, LAM_MIN, LAM_MAX, N_COMP, seed=7, gain=0.3)
    mid = W_LO + (np.arange(N_COMP) + 0.5) * D_OMEGA
    np.testing.assert_allclose(p.wavenumbers, mid, rtol=1e-14)
    a_ref = 0.3 * np.sqrt(
        2.0
        * A_DE[("low", "vertical")]
        * OMEGA_C_DE**2
        / ((mid**2 + OMEGA_R_DE**2) * (mid**2 + OMEGA_C_DE**2))
        * D_OMEGA
    )
    np.testing.assert_allclose(p.amplitudes, a_ref, rtol=1e-13)
    np.testing.assert_array_equal(
        p.phases, np.random.default_rng(7).uniform(0.0, 2 * math.pi, N_COMP)
    )


@pytest.mark.parametrize(
    "name",
    [
        "german-low-vertical",
        "german-low-alignment",
        "german-high-vertical",
        "german-high-alignment",
        "fra-5-vertical",
        "fra-1-alignment",
    ],
)
def test_sample_variance_matches_band_integral(name):
    """Spatial variance of a synthesised profile = integral of S over the band.

    Over an integer number K of recurrence lengths L = 2 pi / dOmega the
    difference-frequency cross terms of the cosine sum vanish exactly, leaving
    sum a_i^2 / 2 = sum S(Omega_i) dOmega (the midpoint rule for the integral)
    plus sum-frequency residues of relative size <~ 1 / (K L 2 Omega_min)
    (0.1 % for K = 4, L = 2007 m).  With S's curvature near Omega_r and
    dOmega = 3.1e-3 rad/m the midpoint rule is within ~0.3 %; tolerance 1 %.
    """
    psd = get_psd(name)
    expected = _band_integral(psd)
    for seed in (0, 11):
        p = synthesize(psd, LAM_MIN, LAM_MAX, N_COMP, seed=seed)
        # 0.05 m << 1 m shortest wavelength; exactly K = 4 recurrence lengths
        x = np.linspace(0.0, 4 * RECURRENCE_LENGTH, 160_000, endpoint=False)
        z = p(x)
        assert np.var(z) == pytest.approx(expected, rel=0.01)
        assert abs(np.mean(z)) < 0.02 * math.sqrt(expected)


def test_gain_scales_variance_quadratically():
    psd = get_psd("german-low-vertical")
    x = np.linspace(0.0, 4 * RECURRENCE_LENGTH, 80_000, endpoint=False)
    z1 = synthesize(psd, seed=4)(x)
    z01 = synthesize(psd, seed=4, gain=0.1)(x)
    np.testing.assert_allclose(z01, 0.1 * z1, rtol=1e-12, atol=1e-18)
    assert np.var(z01) == pytest.approx(0.01 * _band_integral(psd), rel=0.01)


@pytest.mark.parametrize("name", ["german-low-vertical", "german-high-alignment", "fra-5-vertical"])
def test_welch_psd_matches_spectrum(name):
    """Welch estimate of the profile's PSD agrees with S(Omega) in the band.

    ``scipy.signal.welch`` with ``fs = 1/dx`` [samples/m] returns a one-sided
    density in m^2/(cycle/m) over f [cycle/m]; with Omega = 2 pi f the density
    per rad/m is P / (2 pi).  Compared in 7 log-spaced bands between 50 m and
    2 m wavelength (away from the synthesis band edges and from the Welch
    resolution 2 pi / 409.6 m), as the band mean of the ratio estimate / S,
    averaged over 4 seeds.  Single-seed scatter of a band ratio is <~ 8 %;
    the 4-seed mean has ~4 % standard deviation, tolerance 15 % (~4 sigma).
    """
    psd = get_psd(name)
    dx = 0.1
    x = np.arange(0.0, RECURRENCE_LENGTH, dx)
    edges = np.geomspace(2 * math.pi / 50.0, 2 * math.pi / 2.0, 8)
    ratios = []
    for seed in range(4):
        z = synthesize(psd, LAM_MIN, LAM_MAX, N_COMP, seed=seed)(x)
        f, pxx = signal.welch(z, fs=1.0 / dx, nperseg=4096, detrend=False)
        omega = 2 * math.pi * f
        s_est = pxx / (2 * math.pi)
        row = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            m = (omega >= lo) & (omega < hi)
            assert m.sum() >= 2
            row.append(np.mean(s_est[m] / psd(omega[m])))
        ratios.append(row)
    mean_ratio = np.mean(ratios, axis=0)
    np.testing.assert_allclose(mean_ratio, 1.0, atol=0.15)


def test_seed_reproducibility_and_independence():
    psd = get_psd("german-low-vertical")
    x = np.linspace(0.0, 2000.0, 5001)
    a = synthesize(psd, seed=42)
    b = synthesize(psd, seed=42)
    c = synthesize(psd, seed=43)
    np.testing.assert_array_equal(a(x), b(x))
    np.testing.assert_array_equal(a.phases, b.phases)
    assert not np.allclose(a(x), c(x))
    # independent phases -> nearly uncorrelated profiles; over ~2000 m the
    # sample correlation of two independent realisations is dominated by the
    # longest (300 m) waves: |rho| well below 0.5
    rho = np.corrcoef(a(x), c(x))[0, 1]
    assert abs(rho) < 0.5


def test_phases_are_uniform_on_zero_two_pi():
    p = synthesize("german-low-vertical", seed=5)
    assert np.all((p.phases >= 0.0) & (p.phases < 2 * math.pi))
    # circular mean of U(0, 2 pi) phases: |mean exp(i phi)| ~ 1/sqrt(N) = 0.022
    assert abs(np.mean(np.exp(1j * p.phases))) < 0.1


def test_from_psd_seeds_and_spectra():
    t = TrackIrregularity.from_psd(level="high", seed=3, n_components=500)
    d = t.to_dict()
    assert d["vertical"]["synthesis"]["seed"] == 6
    assert d["lateral"]["synthesis"]["seed"] == 7
    assert d["vertical"]["synthesis"]["psd"]["name"] == "german-high-vertical"
    assert d["lateral"]["synthesis"]["psd"]["name"] == "german-high-alignment"
    # variances over the recurrence length follow the two spectra.  With only
    # 500 components (dOmega = 0.0125 rad/m) the midpoint rule is ~3 % off the
    # integral near Omega_r, so compare with the midpoint sum the method targets
    # (written out here from the formula) and with quad at 5 %.
    dw = (W_HI - W_LO) / 500
    mid = W_LO + (np.arange(500) + 0.5) * dw
    x = np.linspace(0.0, 10 * 2 * math.pi / dw, 100_000, endpoint=False)  # K = 10
    for prof, comp in ((t.vertical, "vertical"), (t.lateral, "alignment")):
        a = A_DE[("high", comp)]
        s_mid = a * OMEGA_C_DE**2 / ((mid**2 + OMEGA_R_DE**2) * (mid**2 + OMEGA_C_DE**2))
        assert np.var(prof(x)) == pytest.approx(np.sum(s_mid) * dw, rel=0.01)
        expected = _band_integral(GermanHighSpeedPSD("high", comp))
        assert np.var(prof(x)) == pytest.approx(expected, rel=0.05)
    # vertical and lateral are independent realisations
    rho = np.corrcoef(t.vertical(x), t.lateral(x))[0, 1]
    assert abs(rho) < 0.3
    # different master seeds never reuse a stream
    t4 = TrackIrregularity.from_psd(level="high", seed=4, n_components=500)
    assert not np.allclose(t4.vertical.phases, t.lateral.phases)
    assert TrackIrregularity.from_psd(seed=3, n_components=500).vertical.synthesis["seed"] == 6


@pytest.mark.parametrize(
    "kwargs",
    [
        {"wavelength_min": 0.0},
        {"wavelength_min": 10.0, "wavelength_max": 5.0},
        {"n_components": 0},
        {"n_components": 2.5},
        {"seed": -1},
        {"gain": float("nan")},
    ],
)
def test_synthesize_rejects_bad_arguments(kwargs):
    with pytest.raises(ParameterError):
        synthesize("german-low-vertical", **kwargs)


# ---------------------------------------------------------------------------
# Evaluation: shapes, chunking, large grids
# ---------------------------------------------------------------------------


def _naive(p: HarmonicProfile, x: np.ndarray, slope: bool = False) -> np.ndarray:
    """The sum of cosines term by term (rows of 256 points at a time)."""
    flat = np.ravel(np.asarray(x, dtype=float))
    out = np.empty(flat.size)
    for i in range(0, flat.size, 256):
        arg = flat[i:i + 256, None] * p.wavenumbers[None, :] + p.phases[None, :]
        if slope:
            out[i:i + 256] = -(np.sin(arg) * (p.amplitudes * p.wavenumbers)).sum(axis=1)
        else:
            out[i:i + 256] = (np.cos(arg) * p.amplitudes).sum(axis=1)
    return out.reshape(np.shape(x))


def _naive_slope(p: HarmonicProfile, x: np.ndarray) -> np.ndarray:
    return _naive(p, x, slope=True)


def test_harmonic_evaluation_any_shape():
    p = synthesize("german-low-vertical", seed=1)
    rng = np.random.default_rng(99)
    x = rng.uniform(-500.0, 5000.0, size=(3, 4, 5))
    z = p(x)
    assert z.shape == x.shape
    np.testing.assert_allclose(z, _naive(p, x), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(p.derivative(x), _naive_slope(p, x), rtol=1e-10, atol=1e-12)
    assert np.shape(p(1.5)) == ()
    assert float(p(1.5)) == pytest.approx(float(_naive(p, np.array([1.5]))[0]), rel=1e-12)


@pytest.mark.parametrize("comb", [True, False])
def test_harmonic_uniform_grid_across_blocks(comb):
    """Uniform grids are evaluated blockwise (chirp z-transform blocks of 8192 points for
    wavenumbers on a comb, complex-product blocks of 131 points in groups of 131
    otherwise): 17 500 points cross every block and group boundary; the points at the
    boundaries and every 50th are checked against the naive sum.
    (The naive (N x M) phase matrix of 10^6 points would be 16 GB; the blocks bound it.)"""
    p = synthesize("german-low-vertical", seed=2)
    if not comb:  # jitter the wavenumbers off the comb: the general block path
        jitter = np.random.default_rng(1).uniform(-0.3, 0.3, p.n_components)
        w = p.wavenumbers + jitter * (p.wavenumbers[1] - p.wavenumbers[0])
        p = HarmonicProfile(p.amplitudes, w, p.phases)
    x = np.linspace(0.0, 1.0e5, 17_500)
    z = p(x)
    dz = p.derivative(x)
    assert z.shape == dz.shape == x.shape
    # every point next to a block or group boundary, and every 50th point in between
    edges = np.concatenate([np.arange(0, x.size, 131), np.arange(0, x.size, 8192)])
    idx = np.unique(np.clip(np.concatenate([edges + d for d in (-1, 0, 1)]
                                           + [np.arange(0, x.size, 50), [x.size - 1]]),
                            0, x.size - 1))
    # phases at x ~ 1e5 m carry ~1e-11 relative rounding
    scale = math.sqrt(p.variance)
    np.testing.assert_allclose(z[idx], _naive(p, x[idx]), rtol=0, atol=1e-9 * scale)
    slope_scale = np.sqrt(0.5 * np.sum((p.amplitudes * p.wavenumbers) ** 2))
    np.testing.assert_allclose(dz[idx], _naive_slope(p, x[idx]), rtol=0, atol=1e-9 * slope_scale)


def test_harmonic_nonuniform_points_across_chunks():
    """5 000 scattered points: the direct path's chunks hold 2**21 / 2000 = 1048 points."""
    p = synthesize("german-low-alignment", seed=2)
    rng = np.random.default_rng(0)
    x = np.sort(rng.uniform(0.0, 1.0e4, 5_000))
    np.testing.assert_allclose(p(x), _naive(p, x), rtol=0, atol=1e-11)


# ---------------------------------------------------------------------------
# Deterministic profiles
# ---------------------------------------------------------------------------


def test_sine_profile_values():
    p = SineProfile(amplitude=0.002, wavelength=25.0, phase=0.3)
    x = np.array([0.0, 6.25, 12.5])
    np.testing.assert_allclose(
        p(x), 0.002 * np.sin(np.array([0.3, math.pi / 2 + 0.3, math.pi + 0.3])), rtol=1e-14
    )
    with pytest.raises(ParameterError, match="wavelength"):
        SineProfile(0.001, 0.0)


def test_settlement_step_shape():
    p = SettlementStep(position=100.0, height=-0.01, ramp_length=4.0)
    assert float(p(0.0)) == 0.0
    assert float(p(97.99)) == 0.0
    assert float(p(102.01)) == pytest.approx(-0.01, abs=0.0)
    assert float(p(1e4)) == pytest.approx(-0.01, abs=0.0)
    assert float(p(100.0)) == pytest.approx(-0.005, rel=1e-14)
    # quarter point of the half-cosine ramp: (1 - cos(pi/4)) / 2
    assert float(p(99.0)) == pytest.approx(-0.01 * (1 - math.cos(math.pi / 4)) / 2, rel=1e-13)
    # slope continuous (zero) at the ramp ends, maximum pi h / (2 r) at the centre
    assert float(p.derivative(98.0)) == pytest.approx(0.0, abs=1e-18)
    assert float(p.derivative(102.0)) == pytest.approx(0.0, abs=1e-18)
    assert float(p.derivative(100.0)) == pytest.approx(-0.01 * math.pi / 8.0, rel=1e-13)
    with pytest.raises(ParameterError, match="ramp_length"):
        SettlementStep(0.0, 0.01, 0.0)


def test_pier_settlement_shape():
    p = PierSettlement(span_length=25.0, settlements=[0.0, -0.004, -0.001, 0.002])
    np.testing.assert_allclose(p(np.array([0.0, 25.0, 50.0, 75.0])), [0.0, -0.004, -0.001, 0.002])
    assert float(p(12.5)) == pytest.approx(-0.002, rel=1e-14)
    assert float(p(62.5)) == pytest.approx(0.0005, rel=1e-13)
    # continuous and held outside the piers
    assert float(p(-10.0)) == 0.0
    assert float(p(500.0)) == pytest.approx(0.002)
    eps = 1e-9
    for knot in (25.0, 50.0):
        assert abs(float(p(knot + eps)) - float(p(knot - eps))) < 1e-11
    assert float(p.derivative(10.0)) == pytest.approx(-0.004 / 25.0, rel=1e-13)
    assert float(p.derivative(60.0)) == pytest.approx(0.003 / 25.0, rel=1e-13)
    assert float(p.derivative(-1.0)) == 0.0 and float(p.derivative(80.0)) == 0.0
    with pytest.raises(ParameterError):
        PierSettlement(25.0, [0.0])
    with pytest.raises(ParameterError, match="span_length"):
        PierSettlement(-1.0, [0.0, 1.0])


def test_zero_sum_and_scaled():
    s = SineProfile(0.001, 20.0)
    st = SettlementStep(10.0, 0.002, 5.0)
    x = np.linspace(-5.0, 40.0, 91)
    total = s + st + ZeroProfile()
    assert isinstance(total, SumProfile) and len(total.terms) == 3
    np.testing.assert_allclose(total(x), s(x) + st(x), rtol=1e-14)
    np.testing.assert_allclose(sum([s, st])(x), s(x) + st(x), rtol=1e-14)
    half = st.scaled(0.5)
    assert isinstance(half, ScaledProfile)
    np.testing.assert_allclose(half(x), 0.5 * st(x), rtol=1e-14)
    np.testing.assert_allclose(half.scaled(4.0)(x), 2.0 * st(x), rtol=1e-14)
    assert np.all(ZeroProfile()(x.reshape(7, 13)) == 0.0)
    assert ZeroProfile()(x.reshape(7, 13)).shape == (7, 13)


def _all_profiles(tmp_path) -> dict[str, Profile]:
    csv = tmp_path / "meas.csv"
    csv.write_text("x,z\n0,0\n10,0.001\n20,-0.0005\n30,0.0002\n")
    harmonic = synthesize("fra-4-alignment", 0.5, 120.0, n_components=300, seed=9, gain=2.0)
    return {
        "zero": ZeroProfile(),
        "harmonic": harmonic,
        "harmonic-raw": HarmonicProfile([0.001, 0.0005], [0.3, 1.7], [0.1, 2.0]),
        "sine": SineProfile(0.003, 30.0, 1.0),
        "step": SettlementStep(15.0, 0.004, 6.0),
        "piers": PierSettlement(12.0, [0.0, 0.002, -0.001]),
        "table": TabulatedProfile.from_file(csv),
        "table-hold": TabulatedProfile([0.0, 5.0, 9.0], [0.001, -0.001, 0.0], outside="hold"),
        "sum": SineProfile(0.001, 7.0) + SettlementStep(3.0, -0.002, 2.0),
        "scaled": SineProfile(0.001, 7.0).scaled(-3.0),
    }


def test_derivative_matches_central_differences(tmp_path):
    h = 1e-5  # m
    # avoid knots of the piecewise-linear profiles (kinks) by an irrational offset
    x = (np.linspace(-7.0, 45.0, 520) + 0.0137 * math.sqrt(2)).reshape(20, 26)
    for name, p in _all_profiles(tmp_path).items():
        fd = (p(x + h) - p(x - h)) / (2 * h)
        d = p.derivative(x)
        assert d.shape == x.shape, name
        scale = max(float(np.max(np.abs(fd))), 1e-12)
        np.testing.assert_allclose(d, fd, rtol=0, atol=1e-5 * scale, err_msg=name)


def test_round_trip_to_dict(tmp_path):
    x = np.linspace(-10.0, 60.0, 301)
    for name, p in _all_profiles(tmp_path).items():
        d = json.loads(json.dumps(p.to_dict()))
        q = profile_from_dict(d)
        assert type(q) is type(p), name
        np.testing.assert_array_equal(q(x), p(x), err_msg=name)
        np.testing.assert_array_equal(q.derivative(x), p.derivative(x), err_msg=name)


def test_synthesised_round_trip_stores_recipe_with_seed():
    p = synthesize("german-high-vertical", 2.0, 200.0, n_components=700, seed=123, gain=0.1)
    d = p.to_dict()
    assert "amplitudes" not in d  # compact: the recipe reproduces it exactly
    r = d["synthesis"]
    assert r["seed"] == 123 and r["n_components"] == 700 and r["gain"] == 0.1
    assert r["wavelength_min"] == 2.0 and r["wavelength_max"] == 200.0
    assert r["psd"]["name"] == "german-high-vertical"
    full = p.to_dict(include_components=True)
    q_recipe, q_full = profile_from_dict(d), profile_from_dict(full)
    x = np.linspace(0.0, 3000.0, 1001)
    np.testing.assert_array_equal(q_recipe(x), p(x))
    np.testing.assert_array_equal(q_full(x), p(x))


def test_track_irregularity_dict_and_none():
    t = TrackIrregularity(SineProfile(0.001, 40.0), SettlementStep(5.0, 0.001, 2.0))
    t2 = TrackIrregularity.from_dict(json.loads(json.dumps(t.to_dict())))
    x = np.linspace(0.0, 50.0, 11)
    np.testing.assert_array_equal(t2.vertical(x), t.vertical(x))
    np.testing.assert_array_equal(t2.lateral(x), t.lateral(x))
    n = TrackIrregularity.none()
    assert np.all(n.vertical(x) == 0.0) and np.all(n.lateral.derivative(x) == 0.0)
    assert n.to_dict() == {"vertical": {"type": "zero"}, "lateral": {"type": "zero"}}
    with pytest.raises(ParameterError):
        TrackIrregularity("flat", ZeroProfile())


def test_profile_from_dict_rejects_unknown():
    with pytest.raises(ParameterError, match="unknown profile type"):
        profile_from_dict({"type": "spline"})
    with pytest.raises(ParameterError):
        profile_from_dict({"type": "sine", "amplitude": 1.0})
    with pytest.raises(ParameterError):
        profile_from_dict({"no": "type"})


# ---------------------------------------------------------------------------
# Tabulated profiles and files
# ---------------------------------------------------------------------------


def test_tabulated_file_reading_and_interpolation(tmp_path):
    f = tmp_path / "profile.csv"
    f.write_text(
        "# measured vertical profile, span 3\n"
        "x,z\n"
        "\n"
        "0.0, 0.000   # start\n"
        "2.0, 0.004\n"
        "# a comment line in the middle\n"
        "6.0, -0.002\n"
    )
    p = TabulatedProfile.from_file(f)
    np.testing.assert_array_equal(p.x, [0.0, 2.0, 6.0])
    np.testing.assert_array_equal(p.z, [0.0, 0.004, -0.002])
    # hand-computed linear interpolation
    assert float(p(1.0)) == pytest.approx(0.002, rel=1e-14)
    assert float(p(3.0)) == pytest.approx(0.004 + (-0.006) * 0.25, rel=1e-14)
    assert float(p.derivative(1.0)) == pytest.approx(0.002, rel=1e-14)
    assert float(p.derivative(4.0)) == pytest.approx(-0.0015, rel=1e-13)
    # default: zero outside the table (and zero slope)
    assert float(p(-1.0)) == 0.0 and float(p(7.0)) == 0.0
    assert float(p.derivative(7.0)) == 0.0
    assert p.to_dict()["source"] == str(f)


def test_tabulated_whitespace_columns_and_outside_modes(tmp_path):
    f = tmp_path / "two_cols.txt"
    f.write_text("0 1e-3\n1 2e-3\n3 0\n")
    hold = TabulatedProfile.from_file(f, outside="hold")
    assert float(hold(-5.0)) == pytest.approx(1e-3) and float(hold(10.0)) == 0.0
    err = TabulatedProfile.from_file(f, outside="error")
    assert float(err(2.0)) == pytest.approx(1e-3)
    with pytest.raises(ParameterError, match="two_cols.txt"):
        err(np.array([0.5, 3.5]))
    with pytest.raises(ParameterError, match="outside"):
        TabulatedProfile([0.0, 1.0], [0.0, 0.0], outside="wrap")


@pytest.mark.parametrize(
    ("content", "line", "fragment"),
    [
        ("x,z\n0,0\n1,abc\n2,0\n", 3, "abc"),
        ("x,z\n0,0\n1,0.001\n1,0.002\n", 4, "increase"),
        ("x,z\n0,0\n2,0.001\n1,0.002\n", 4, "increase"),
        ("x,z\n0,0\n1,nan\n2,0\n", 3, "finite"),
        ("x,z\n0,0\ninf,0\n", 3, "finite"),
        ("# only one row\nx,z\n0,0\n", 3, "at least 2"),
        ("x,z\n", 1, "at least 2"),
        ("x,z\n0,0\n1,0.001,5\n", 3, "2 columns"),
        ("0,0\nx,z\n1,0\n", 2, "non-numeric"),
    ],
)
def test_tabulated_malformed_files(tmp_path, content, line, fragment):
    f = tmp_path / "bad_profile.csv"
    f.write_text(content)
    with pytest.raises(ParameterError) as exc:
        TabulatedProfile.from_file(f)
    msg = str(exc.value)
    assert "bad_profile.csv" in msg
    assert f"line {line}" in msg
    assert fragment in msg


def test_tabulated_missing_file(tmp_path):
    f = tmp_path / "does_not_exist.csv"
    with pytest.raises(ParameterError, match="does_not_exist.csv"):
        TabulatedProfile.from_file(f)


def test_tabulated_constructor_validation():
    with pytest.raises(ParameterError, match="strictly increasing"):
        TabulatedProfile([0.0, 1.0, 1.0], [0.0, 0.0, 0.0])
    with pytest.raises(ParameterError, match="at least 2"):
        TabulatedProfile([0.0], [0.0])
    with pytest.raises(ParameterError, match="equal length"):
        TabulatedProfile([0.0, 1.0], [0.0])
    with pytest.raises(ParameterError, match="finite"):
        TabulatedProfile([0.0, 1.0], [0.0, float("nan")])
