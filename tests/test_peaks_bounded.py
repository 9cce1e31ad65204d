"""``record="peaks"`` in bounded memory (issue 26, item 5).

A peaks run samples its track block by block (the part of the run's grid each block
reads, with a margin), so the samplers' memory is a block's; ``histories=False`` keeps
no history at all.  The values equal the whole-range samplers' (and the full record's)
to round-off.
"""

import numpy as np
import pytest

from hldesign.irregularity import SettlementStep, TrackIrregularity
from hldesign.simulation import crossing, kmh, simulate
from hldesign.simulation import schedule as S

REL = 1e-12


def _close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    assert float(np.max(np.abs(a - b))) <= REL * max(float(np.max(np.abs(b))), 1e-300), what


def _compare_peaks(peaks, full):
    for name, st in peaks.statistics.items():
        y = full[name]
        assert st["abs_max"] == pytest.approx(np.max(np.abs(y)), rel=REL, abs=1e-18), name
        assert st["max"] == pytest.approx(np.max(y), rel=REL, abs=1e-18), name
        assert st["rms"] == pytest.approx(np.sqrt(np.mean(y ** 2)), rel=1e-9, abs=1e-18), name
    for name in peaks.channels:
        if peaks[name].size == full[name].size:
            _close(peaks[name], full[name], name)
    if full.span_peak_deflection is not None:
        _close(peaks.span_peak_deflection, full.span_peak_deflection, "span peaks")


@pytest.mark.parametrize("path", ["fused", "schedule"])
def test_blockwise_samplers_equal_the_whole_range(capsule, monkeypatch, path):
    if path == "schedule":
        monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    track = TrackIrregularity.from_psd("low", seed=5, n_components=300)
    kw = dict(distance=300.0, dt=1e-4)
    full = simulate(capsule, kmh(2000), track, **kw)
    peaks = simulate(capsule, kmh(2000), track, record="peaks", chunk_steps=1200, **kw)
    assert full.metadata["n_steps"] > 4 * 1200
    _compare_peaks(peaks, full)
    bare = simulate(capsule, kmh(2000), track, record="peaks", chunk_steps=1200,
                    histories=False, **kw)
    assert bare.statistics == peaks.statistics
    assert set(bare.channels) == {"speed", "distance", "acceleration_longitudinal"}
    np.testing.assert_array_equal(bare.t, [0.0, full.t[-1]])
    np.testing.assert_array_equal(bare.span_peak_deflection, peaks.span_peak_deflection)


def test_blockwise_piecewise_linear_samplers(capsule_rigid):
    """A settlement step (non-smooth: the piecewise-linear sampler, the schedule path)."""
    track = TrackIrregularity(SettlementStep(60.0, 2e-3, 0.5), SettlementStep(140.0, -1e-3, 0.5))
    kw = dict(distance=200.0, dt=1e-4)
    full = simulate(capsule_rigid, kmh(1000), track, **kw)
    peaks = simulate(capsule_rigid, kmh(1000), track, record="peaks", chunk_steps=1500, **kw)
    _compare_peaks(peaks, full)


def test_window_of_a_sampler_is_the_whole_grid_there():
    track = TrackIrregularity.from_psd("low", seed=2, n_components=200)
    whole = S.make_samplers(track, 0.0, 2000.0, 0.05)
    part = S.make_samplers(track, 0.0, 2000.0, 0.05, within=(900.0, 1000.0))
    x = np.linspace(900.0, 1000.0, 777)
    for w, p in zip(whole, part):
        assert p._spline.x.size < 0.1 * w._spline.x.size
        assert np.all(np.isin(p._spline.x, w._spline.x))  # the same grid numbers
        for length in (0.0, 1.5):
            for a, b in zip(w.mean_and_rate(x, length, 500.0), p.mean_and_rate(x, length, 500.0)):
                _close(b, a, "window")


def test_peaks_memory_does_not_grow_with_distance(capsule_rigid):
    """tracemalloc (numpy reports its buffers): a bare peaks run 4 x as long peaks within a
    generous bound of the short one (the whole-range samplers alone would grow it ~4 x)."""
    import tracemalloc

    track = TrackIrregularity.from_psd("low", seed=8, n_components=200)
    kw = dict(dt=1e-4, record="peaks", chunk_steps=2000, histories=False)

    def peak(distance):
        tracemalloc.start()
        simulate(capsule_rigid, kmh(2000), track, distance=distance, **kw)
        out = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return out

    simulate(capsule_rigid, kmh(2000), track, distance=20.0, **kw)  # build and compile first
    short, long = peak(500.0), peak(2000.0)
    assert long < 1.25 * short, (short, long)
