"""The Profile protocol: faded / scaled profiles, the type registry, names, fast evaluation.

Expected values come from the definitions (half-cosine ramp times the profile,
chain rule, sums of cosines evaluated term by term here), finite differences,
or round trips -- never from output of the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hldesign.irregularity as irr_pkg
from hldesign.errors import ParameterError
from hldesign.irregularity import (
    CosineBump,
    FadedProfile,
    HarmonicProfile,
    LinearProfile,
    PierSettlement,
    Profile,
    ScaledProfile,
    SettlementStep,
    SineProfile,
    SpanJoints,
    SumProfile,
    TabulatedProfile,
    TrackIrregularity,
    ZeroProfile,
    canonical_track_name,
    get_psd,
    make_irregularity,
    profile_from_dict,
    profile_types,
    synthesize,
)
from hldesign.parameters.scaling import scale_profile

SINE = SineProfile(0.003, 40.0, 0.4)


def _ramp(x, start, length):
    s = np.clip((x - start) / length, 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(math.pi * s)


def _central(f, x, h=1e-5):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_faded_profile_is_the_ramp_times_the_profile_with_exact_slope():
    start, length = 10.0, 25.0
    x = np.linspace(-5.0, 60.0, 1301)
    f = FadedProfile(SINE, start, length)
    z = 0.003 * np.sin(2 * math.pi * x / 40.0 + 0.4)
    np.testing.assert_allclose(f(x), _ramp(x, start, length) * z, rtol=0, atol=1e-15)
    assert np.all(f(x[x <= start]) == 0.0)
    # exact slope: zero before the ramp (the old tune helper returned the un-faded slope there)
    assert np.all(f.derivative(x[x < start]) == 0.0)
    inside = (x > start + 1e-3) & (x < start + length - 1e-3)
    np.testing.assert_allclose(f.derivative(x[inside]), _central(f, x[inside]),
                               rtol=1e-6, atol=1e-11)
    after = x > start + length
    np.testing.assert_allclose(f.derivative(x[after]), SINE.derivative(x[after]), atol=1e-15)
    assert f.is_smooth and not f.is_zero
    assert f.shortest_wavelength == pytest.approx(40.0)


def test_faded_and_scaled_profiles_are_real_profiles_accepted_by_the_track():
    base = synthesize("german-low-vertical", 2.0, 100.0, 200, seed=3)
    faded = TrackIrregularity(base, SINE).faded(5.0, 30.0)
    assert isinstance(faded.vertical, FadedProfile) and isinstance(faded.vertical, Profile)
    model = scale_profile(SINE, 0.1)
    assert isinstance(model, ScaledProfile)
    TrackIrregularity(model, ZeroProfile())  # the old parameters.scaling class was refused
    x = np.linspace(0.0, 8.0, 801)
    np.testing.assert_allclose(model(x), 0.1 * 0.003 * np.sin(2 * math.pi * x / 4.0 + 0.4),
                               atol=1e-16)
    # both axes scale by phi: the slope is unchanged, the wavelength scales
    np.testing.assert_allclose(model.derivative(x), SINE.derivative(x / 0.1), rtol=1e-12)
    assert model.shortest_wavelength == pytest.approx(4.0)
    back = profile_from_dict(faded.vertical.to_dict())
    np.testing.assert_array_equal(back(x), faded.vertical(x))


def _examples():
    table = TabulatedProfile([0.0, 3.0, 7.0], [0.0, 0.002, -0.001])
    return [ZeroProfile(), SINE, SettlementStep(5.0, -0.002, 3.0), PierSettlement(25.0, [0, -1e-3]),
            table, HarmonicProfile([1e-3, 2e-3], [0.5, 1.3], [0.1, 0.2]),
            SumProfile([SINE, table]), ScaledProfile(SINE, 2.0, 3.0), FadedProfile(table, 1.0, 2.0),
            CosineBump(1.0, 2e-3, 6.0), SpanJoints(4.0, 3, step=1e-3, kink=2e-3, ramp_length=0.5),
            LinearProfile(1e-3, 2e-4, 1.0)]


def test_every_registered_type_round_trips_and_has_an_exact_slope():
    examples = _examples()
    from hldesign.irregularity.profile import _PROFILE_TYPES

    builtin = {n for n in profile_types() if _PROFILE_TYPES[n].__module__.startswith("hldesign.")}
    assert {p.type_name for p in examples} == builtin
    x = np.linspace(-3.0, 12.0, 301) + 0.0123  # off the knots
    for p in examples:
        back = profile_from_dict(p.to_dict())
        assert type(back) is type(p)
        np.testing.assert_array_equal(back(x), p(x))
        np.testing.assert_allclose(p.derivative(x), _central(p, x, 1e-6), rtol=1e-5, atol=1e-9)


def test_protocol_properties_follow_the_definitions():
    assert SumProfile([SINE, SineProfile(1e-3, 7.0)]).shortest_wavelength == 7.0
    assert not SumProfile([SINE, SettlementStep(1.0, 1e-3, 2.0)]).is_smooth
    assert SumProfile([ZeroProfile(), ZeroProfile()]).is_zero
    assert ScaledProfile(SINE, 0.0).is_zero
    assert SettlementStep(1.0, 1e-3, 2.0).shortest_wavelength is None
    np.testing.assert_array_equal(TabulatedProfile([0, 1, 3], [0, 1, 0]).knots(), [0, 1, 3])
    p = synthesize("german-low-vertical", 2.5, 300.0, 100, seed=1)
    assert p.shortest_wavelength == pytest.approx(2 * math.pi / p.wavenumbers.max())


def test_a_new_profile_type_is_one_subclass():
    """A profile type defined outside the package works in the track, dicts and simulate's
    sampler without touching any other module (the registry and the protocol do it)."""
    from hldesign.simulation.schedule import TrackSampler

    class Bump(Profile):
        type_name = "test_bump"

        def __init__(self, at, height):
            self.at, self.height = at, height

        def __call__(self, x):
            return self.height * np.exp(-((np.asarray(x, float) - self.at) ** 2))

        def derivative(self, x):
            return -2 * (np.asarray(x, float) - self.at) * self(x)

        @property
        def is_smooth(self):
            return True

        def to_dict(self):
            return {"type": "test_bump", "at": self.at, "height": self.height}

        @classmethod
        def from_dict(cls, d):
            return cls(d["at"], d["height"])

    b = Bump(3.0, 1e-3)
    track = TrackIrregularity.from_dict(TrackIrregularity(b, SINE).to_dict())
    assert isinstance(track.vertical, Bump)
    sampler = TrackSampler(track.vertical, -5.0, 10.0, 0.01)
    mean, _ = sampler.mean_and_rate(np.array([3.0]), 0.0, 1.0)
    assert mean[0] == pytest.approx(1e-3, rel=1e-9)


def test_chirp_evaluation_on_a_uniform_grid_equals_the_sum_of_cosines():
    p = synthesize("german-high-alignment", 1.0, 300.0, 300, seed=5)
    x = 1.0e4 + 0.037 * np.arange(5000)  # far from the origin: large phases
    direct = np.zeros_like(x)
    slope = np.zeros_like(x)
    for a, w, ph in zip(p.amplitudes, p.wavenumbers, p.phases):
        direct += a * np.cos(w * x + ph)
        slope -= a * w * np.sin(w * x + ph)
    scale = np.sum(p.amplitudes)
    assert np.max(np.abs(p(x) - direct)) < 1e-12 * scale
    assert np.max(np.abs(p.derivative(x) - slope)) < 1e-12 * np.sum(p.amplitudes * p.wavenumbers)


def test_one_naming_scheme_with_aliases():
    assert canonical_track_name("low") == "german-low"
    assert canonical_track_name("FRA5") == canonical_track_name("fra-class-5") == "fra-5"
    assert canonical_track_name("german-medium") is None
    assert get_psd("low-lateral") is get_psd("german-low-alignment")
    assert get_psd("fra5-vertical") is get_psd("fra-5-vertical")
    x = np.linspace(0.0, 50.0, 11)
    for alias, name in (("fra5", "fra-5"), ("low", "german-low")):
        a, b = make_irregularity(alias, seed=2), make_irregularity(name, seed=2)
        np.testing.assert_array_equal(a.vertical(x), b.vertical(x))
        np.testing.assert_array_equal(a.lateral(x), b.lateral(x))
    # the FRA class sets both spectra, with the documented seeds 2s and 2s + 1
    fra = make_irregularity("fra-3", seed=4)
    assert fra.vertical.synthesis["psd"]["name"] == "fra-3-vertical"
    assert fra.lateral.synthesis["seed"] == 9
    with pytest.raises(ParameterError, match="fra-N"):
        make_irregularity("fra-7")
    np.testing.assert_array_equal(TrackIrregularity.from_psd("german-high", seed=1).lateral(x),
                                  TrackIrregularity.from_psd("high", seed=1).lateral(x))
    with pytest.raises(ParameterError, match="make_irregularity"):
        TrackIrregularity.from_psd("fra-4")


def test_make_irregularity_lives_in_the_irregularity_layer():
    from hldesign.study import clearance

    assert clearance.make_irregularity is irr_pkg.make_irregularity
    assert make_irregularity("none").is_zero


def test_simulate_does_not_fade_an_already_faded_track_again():
    """A track faded by the caller (TrackIrregularity.faded) runs as given: the
    default fade is not applied on top (that would square the ramp)."""
    from hldesign.model import build_capsule_model
    from hldesign.simulation import simulate
    from hldesign.simulation.simulate import default_run, fade_start

    model = build_capsule_model("krri2021_full", layout="vertical", guideway="rigid")
    track = TrackIrregularity.from_psd("low", seed=4)
    faded = track.faded(fade_start(model, default_run(model)[0]), 50.0)
    assert faded.is_faded and not track.is_faded
    speed, dist = 100.0, 150.0
    by_default = simulate(model, speed, faded, distance=dist)
    explicit = simulate(model, speed, faded, distance=dist, fade_in=0.0)
    own_fade = simulate(model, speed, track, distance=dist)  # simulate's own 50 m fade
    name = model.output_names[0]
    np.testing.assert_array_equal(by_default[name], explicit[name])
    np.testing.assert_allclose(by_default[name], own_fade[name], rtol=0, atol=1e-12)
    assert by_default.metadata["fade_in_m"] == 0.0 and own_fade.metadata["fade_in_m"] == 50.0
