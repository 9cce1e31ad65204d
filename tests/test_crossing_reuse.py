"""Per-crossing work reused across parameter sets (issue 26, item 3).

The track samplers depend only on the track, the range and the grid step: repeated
crossings of one realisation with new parameters reuse them (a registered, bounded
cache keyed by the profiles' values).  Results must be bit-identical with and without
the reuse.
"""

import numpy as np
import pytest

import hldesign
from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.simulation import kmh, simulate
from hldesign.simulation import schedule as S


def _same(a, b):
    assert set(a.channels) == set(b.channels)
    np.testing.assert_array_equal(a.t, b.t)
    for name in a.channels:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for field in ("span_midspan_deflection", "span_peak_deflection"):
        fa, fb = getattr(a, field), getattr(b, field)
        assert (fa is None) == (fb is None)
        if fa is not None:
            np.testing.assert_array_equal(fa, fb, err_msg=field)
    assert a.statistics == b.statistics


def _fresh(monkeypatch, *args, **kw):
    """The run with the samplers built anew (no reuse)."""
    with monkeypatch.context() as m:
        m.setattr(S, "SAMPLER_CACHE_POINTS", -1)
        return simulate(*args, **kw)


@pytest.mark.parametrize("record", ["full", "peaks"])
def test_reused_samplers_give_bit_identical_runs(capsule, monkeypatch, record):
    hldesign.clear_caches()
    kw = dict(distance=120.0, dt=5e-4, record=record)
    track = TrackIrregularity.from_psd("low", seed=3, n_components=300)
    designs = [None, {"primary.vertical_stiffness": 1.3 * capsule.parameter_values[
        capsule.parameter_index("primary.vertical_stiffness")]}]
    for design in designs:
        reused = simulate(capsule, kmh(2000), track, parameters=design, **kw)
        plain = _fresh(monkeypatch, capsule, kmh(2000), track, parameters=design, **kw)
        _same(reused, plain)
    assert hldesign.cache_info()["simulation.schedule._SAMPLER_CACHE"] == 1
    # a new object with the same values (verification re-synthesises its realisations)
    again = TrackIrregularity.from_psd("low", seed=3, n_components=300)
    _same(simulate(capsule, kmh(2000), again, **kw), simulate(capsule, kmh(2000), track, **kw))
    assert hldesign.cache_info()["simulation.schedule._SAMPLER_CACHE"] == 1


def test_sampler_reuse_tells_tracks_apart():
    hold = []
    a = TrackIrregularity.from_psd("low", seed=1, n_components=50)
    b = TrackIrregularity.from_psd("low", seed=2, n_components=50)
    key = S.profile_key
    assert key(a.vertical, hold) == key(TrackIrregularity.from_psd(
        "low", seed=1, n_components=50).vertical, hold)
    assert key(a.vertical, hold) != key(b.vertical, hold)
    assert key(a.vertical.faded(0.0, 50.0), hold) != key(a.vertical.faded(1.0, 50.0), hold)
    assert key(SineProfile(1e-3, 10.0), hold) == key(SineProfile(1e-3, 10.0), hold)
    assert key(SineProfile(1e-3, 10.0), hold) != key(SineProfile(1e-3, 11.0), hold)
    assert hold == []  # every profile here is keyed by value
    s1 = S.reusable_samplers(a, 0.0, 100.0, 0.05)
    assert S.reusable_samplers(a, 0.0, 100.0, 0.05) is s1
    assert S.reusable_samplers(a, 0.0, 101.0, 0.05) is not s1
    assert S.reusable_samplers(b, 0.0, 100.0, 0.05) is not s1
