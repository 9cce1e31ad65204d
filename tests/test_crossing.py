"""The fused crossing kernel (hldesign.simulation.crossing) against the schedule path.

The kernel computes the stage inputs, steps and outputs in one C loop; the
schedule path (build_schedule -> Simulator.run -> evaluate_outputs) is the
independent reference that every other caller (sensitivities, cvodes, the
virtual machine) still uses.  Both must give the same run to round-off.
"""

import numpy as np
import pytest

from hldesign.irregularity import SettlementStep, SineProfile, TrackIrregularity
from hldesign.simulation import crossing, kmh, simulate
from hldesign.simulation import schedule as S
from hldesign.simulation.compiled import have_compiler

pytestmark = pytest.mark.skipif(have_compiler() is None, reason="no C compiler: no fused path")

REL = 1e-12


def _schedule_only(monkeypatch):
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)


def _close(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape, what
    scale = max(float(np.max(np.abs(b))), 1e-300)
    assert float(np.max(np.abs(a - b))) <= REL * scale, what


def _compare(a, b):
    assert set(a.channels) == set(b.channels)
    np.testing.assert_array_equal(a.t, b.t)
    for name in b.channels:
        _close(a[name], b[name], name)
    for field in ("span_midspan_deflection", "span_peak_deflection", "states"):
        fa, fb = getattr(a, field), getattr(b, field)
        assert (fa is None) == (fb is None), field
        if fb is not None:
            _close(fa, fb, field)
    assert (a.statistics is None) == (b.statistics is None)
    for name, st in (b.statistics or {}).items():
        for key, val in st.items():
            assert a.statistics[name][key] == pytest.approx(val, rel=REL, abs=1e-300), (name, key)


def _both(monkeypatch, *args, **kw):
    fused = simulate(*args, **kw)
    with monkeypatch.context() as m:
        _schedule_only(m)
        plain = simulate(*args, **kw)
    return fused, plain


def test_fused_path_is_used_for_smooth_compiled_rk4_runs(capsule):
    from hldesign.simulation.simulate import _simulator

    sim = _simulator(capsule, "rk4", 1e-4, None)
    assert sim.has_cross
    irr = TrackIrregularity.from_psd("low", seed=3, n_components=100)
    samplers = S.make_samplers(irr, -20.0, 80.0, S.grid_step(irr))
    assert crossing.plan_for(sim, capsule, kmh(2000), 1e-4, -14.0, samplers) is not None
    step = TrackIrregularity(SettlementStep(30.0, -2e-3, 4.0), SineProfile(5e-4, 55.0))
    samplers = S.make_samplers(step, -20.0, 80.0, S.grid_step(step))
    assert crossing.plan_for(sim, capsule, kmh(2000), 1e-4, -14.0, samplers) is None


def test_flexible_guideway_with_window_shifts_equals_the_schedule(capsule, monkeypatch):
    """PSD track, 5 spans crossed (window shifts, spans dropped into free vibration),
    the default fade-in and the whole state history."""
    irr = TrackIrregularity.from_psd("high", seed=5, n_components=300)
    fused, plain = _both(monkeypatch, capsule, kmh(1800), irr, distance=130.0, dt=1e-4,
                         keep_states=True)
    assert np.count_nonzero(np.diff(fused.states[0])) > 0
    assert np.sum(np.abs(fused.span_midspan_deflection).max(axis=1) > 0) >= 5
    _compare(fused, plain)
    # without the state history the spans are recorded from the mid-span outputs
    light, _ = _both(monkeypatch, capsule, kmh(1800), irr, distance=130.0, dt=1e-4)
    assert light.states is None
    plain.states = None
    _compare(light, plain)


def test_rigid_guideway_equals_the_schedule(capsule_rigid, monkeypatch):
    irr = TrackIrregularity(SineProfile(2e-3, 40.0), SineProfile(5e-4, 55.0))
    fused, plain = _both(monkeypatch, capsule_rigid, kmh(1000), irr, distance=60.0, dt=1e-4)
    assert fused.span_peak_deflection is None
    _compare(fused, plain)


def test_peaks_record_in_chunks_equals_the_schedule(capsule, monkeypatch):
    irr = TrackIrregularity.from_psd("low", seed=2, n_components=300)
    fused, plain = _both(monkeypatch, capsule, kmh(2000), irr, distance=150.0, dt=1e-4,
                         record="peaks", chunk_steps=997)
    _compare(fused, plain)


def test_progress_blocks_equal_one_block(capsule, monkeypatch):
    """A full record with progress runs in blocks of 20 000 steps; the blocks join exactly."""
    irr = TrackIrregularity.from_psd("low", seed=7, n_components=100)
    seen = []
    kw = dict(distance=1250.0, dt=1e-4)  # 22 500 steps: two blocks
    blocks = simulate(capsule, kmh(2000), irr, progress=seen.append, **kw)
    assert len(seen) == 2
    one = simulate(capsule, kmh(2000), irr, **kw)
    _compare(blocks, one)


def test_non_smooth_track_falls_back_to_the_schedule(capsule, monkeypatch):
    """A settlement step (piecewise-linear sampler) is run on the schedule."""
    irr = TrackIrregularity(SettlementStep(30.0, -2e-3, 4.0), SineProfile(5e-4, 55.0))
    calls = []
    real = crossing.plan_for

    def spy(*a, **k):
        calls.append(real(*a, **k))
        return calls[-1]

    monkeypatch.setattr(crossing, "plan_for", spy)
    res = simulate(capsule, kmh(1500), irr, distance=60.0, dt=1e-4)
    assert calls == [None]
    assert np.max(np.abs(res["gap_vertical_front_left"])) > 0


def test_kernel_blocks_and_schedule_agree_step_by_step(capsule):
    """run_crossing in two pieces equals one call and the schedule + step loop + outputs."""
    from hldesign.simulation.simulate import _simulator

    v, dt, n, x0 = kmh(2000), 1e-4, 3000, -14.0
    irr = TrackIrregularity.from_psd("high", seed=4, n_components=300)
    sim = _simulator(capsule, "rk4", dt, None)
    lo, hi = S.track_range(capsule, x0, x0 + v * dt * n)
    samplers = S.make_samplers(irr, lo, hi, S.grid_step(irr))
    sched = S.build_schedule(capsule, v, dt, n, x0, samplers=samplers)
    assert sched.shift.sum() >= 2
    p = capsule.parameter_vector(None)
    xs = np.zeros(capsule.nx)
    X, D = sim.run(xs, sched.packed(), p)
    Y = sim.evaluate_outputs(np.hstack([xs[:, None], X]), sched.u_start, p)
    plan = crossing.plan_for(sim, capsule, v, dt, x0, samplers)
    Xf, Df = np.empty((capsule.nx, n)), np.empty((sim.nd, n))
    Yf, n0 = np.empty((sim.ny, n + 1)), np.empty(n + 1, dtype=np.int64)
    k = 1234
    crossing.run_crossing(sim, plan, xs, p, 0, Xf[:, :k], Df[:, :k], n0[:k + 1], Yf[:, :k + 1])
    crossing.run_crossing(sim, plan, Xf[:, k - 1], p, k, Xf[:, k:], Df[:, k:], n0[k:],
                          Yf[:, k + 1:], with_start=False)
    np.testing.assert_array_equal(n0, sched.n0)
    for a, b, what in ((Xf, X, "X"), (Df, D, "D"), (Yf, Y, "Y")):
        _close(a, b, what)


def test_a_non_finite_state_is_reported_as_a_blow_up(capsule_rigid):
    from hldesign.errors import SolverError
    from hldesign.simulation.simulate import _simulator

    sim = _simulator(capsule_rigid, "rk4", 1e-4, None)
    samplers = S.make_samplers(None, 0.0, 1.0, 0.05)
    plan = crossing.plan_for(sim, capsule_rigid, kmh(500), 1e-4, 0.0, samplers)
    x0 = np.zeros(capsule_rigid.nx)
    n = 50
    X, D = np.empty((capsule_rigid.nx, n)), np.empty((1, n))
    Y, n0 = np.empty((sim.ny, n + 1)), np.empty(n + 1, dtype=np.int64)
    assert crossing.run_crossing(sim, plan, x0, capsule_rigid.parameter_vector(None), 0, X,
                                 D, n0, Y) == 0
    x0[0] = np.inf
    rc = crossing.run_crossing(sim, plan, x0, capsule_rigid.parameter_vector(None), 0, X, D,
                               n0, Y)
    assert rc == 3
    with pytest.raises(SolverError, match="blew up"):
        crossing.check_rc(rc, capsule_rigid, "rk4", 1e-4, n * 1e-4)


def test_track_spline_is_scipys_not_a_knot_spline():
    """schedule.cubic_spline: the CubicSpline interpolant, its antiderivative (zero at the
    first knot) and derivative, on a uniform and a non-uniform grid."""
    from scipy.interpolate import CubicSpline

    rng = np.random.default_rng(3)
    for x in (0.05 * np.arange(400) - 3.0, np.cumsum(rng.uniform(0.01, 0.1, 300))):
        y = np.sin(2.1 * x) + 0.1 * rng.standard_normal(x.size)
        ref = CubicSpline(x, y)
        refs = (ref, ref.antiderivative(), ref.derivative())
        xs = np.linspace(x[0] - 0.2, x[-1] + 0.2, 5001)
        for mine, theirs in zip(S.cubic_spline(x, y), refs):
            _close(mine(xs), theirs(xs), "spline")
        packed = S._packed_spline(x, y)  # the C version (same formulas, same order)
        if packed is not None:
            for mine, theirs in zip(S._ppolys(x, packed), S.cubic_spline(x, y)):
                np.testing.assert_array_equal(mine.c, theirs.c)


def test_short_uniform_grids_of_a_synthesised_profile_match_the_cosine_sum():
    """The chirp z-transform now also samples short grids (a sweep task's start-state
    grid): same values as the explicit cosine sum."""
    prof = TrackIrregularity.from_psd("high", seed=11).vertical
    for n in (64, 600, 3000):
        x = -31.0 + 0.05 * np.arange(n)
        direct = np.cos(np.multiply.outer(x, prof.wavenumbers) + prof.phases) @ prof.amplitudes
        _close(prof(x), direct, n)


def test_no_compiled_fill_switch_also_switches_off_the_fused_path(capsule, monkeypatch):
    irr = TrackIrregularity.from_psd("low", seed=8, n_components=100)
    fused = simulate(capsule, kmh(1500), irr, distance=40.0, dt=1e-4)
    monkeypatch.setenv("HLDESIGN_NO_COMPILED_FILL", "1")
    assert not crossing.enabled()
    calls = []
    real = crossing.plan_for
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: calls.append(real(*a, **k)))
    plain = simulate(capsule, kmh(1500), irr, distance=40.0, dt=1e-4)
    assert calls == [None]
    _compare(fused, plain)


@pytest.mark.parametrize("record", ["full", "peaks"])
def test_memory_estimate_of_the_fused_path_bounds_the_traced_peak(capsule, record):
    """simulate()'s budget estimate for a fused run is above what the run allocates
    (tracemalloc sees numpy's buffers) and not wildly above it."""
    import sys
    import tracemalloc

    sm = sys.modules["hldesign.simulation.simulate"]
    irr = TrackIrregularity.from_psd("low", seed=9, n_components=300)
    kw = dict(distance=1500.0, dt=1e-4, record=record, chunk_steps=5000, fade_in=0.0)
    simulate(capsule, kmh(2000), irr, **{**kw, "distance": 30.0})  # build and compile first
    S._SAMPLER_CACHE.clear()  # the run builds its samplers (not those of the other record)
    tracemalloc.start()
    res = simulate(capsule, kmh(2000), irr, **kw)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    n, x0 = res.metadata["n_steps"], res.metadata["start_position_m"]
    block = 1e-4 * 5000 if record == "peaks" else None  # peaks: samplers per block
    est = sm._estimate_bytes(capsule, n, record, False, 5000,
                             sm._sampler_bytes(capsule, irr, x0, kmh(2000), 1e-4 * n, block),
                             True)
    assert peak < est < 2.5 * peak


def test_span_records_from_stretches_equal_the_time_by_time_definition(capsule):
    """SpanTracker.add_times (slices per stretch of a non-decreasing window start, in two
    pieces) against a plain loop over times and slots."""
    from hldesign.simulation.spans import SpanTracker

    rng = np.random.default_rng(5)
    n_t, p = 400, capsule.parameter_vector(None)
    n0 = np.sort(rng.integers(-2, capsule.beam.span_count + 1, n_t))
    mids = [rng.standard_normal(n_t) for _ in range(capsule.beam.n_slots)]
    tr = SpanTracker(capsule, p, 1e-4, n_t, True)
    tr.add_times(0, n0[:150], None, [m[:150] for m in mids])
    tr.add_times(150, n0[150:], None, [m[150:] for m in mids])
    full, peak = np.zeros((capsule.beam.span_count, n_t)), np.zeros(capsule.beam.span_count)
    for k in range(n_t):
        for s, m in enumerate(mids):
            j = n0[k] + s
            if 0 <= j < capsule.beam.span_count:
                full[j, k] = m[k]
                peak[j] = min(peak[j], m[k])
    np.testing.assert_array_equal(tr.full, full)
    np.testing.assert_array_equal(tr.peak, peak)


@pytest.mark.parametrize("options", [
    {"magnets": "ems"},
    {"layout": "vertical", "modes_per_span": 1},
    {"layout": "lateral", "guideway": "rigid"},
])
def test_other_model_variants_equal_the_schedule(options, monkeypatch):
    """EMS magnets (controller states), one mode per span, a lateral-only rigid model:
    the kernel's input layout follows the model, so each variant must agree too."""
    from hldesign.model import build_capsule_model

    model = build_capsule_model("kisilowski2020", **options)
    irr = TrackIrregularity.from_psd("low", seed=11, n_components=200)
    calls = []
    real = crossing.run_crossing

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    with monkeypatch.context() as m:
        m.setattr(crossing, "run_crossing", counted)
        fused = simulate(model, kmh(1500), irr, distance=90.0, dt=1e-4)
    assert calls, "the fused kernel was not used"
    with monkeypatch.context() as m:
        _schedule_only(m)
        plain = simulate(model, kmh(1500), irr, distance=90.0, dt=1e-4)
    _compare(fused, plain)


def test_failed_fused_build_keeps_the_compiled_loop(capsule_rigid, monkeypatch, caplog):
    """If the fused driver does not compile, the simulator keeps the plain compiled loop
    (not the virtual machine) and says so; simulate() then takes the schedule path."""
    from hldesign.simulation.compiled import Simulator
    from hldesign.simulation.integrators import rk4_step

    monkeypatch.setattr(crossing, "DRIVER", crossing.DRIVER + "\n#error broken driver\n")
    step = rk4_step(capsule_rigid, 1e-4)
    sim = Simulator(step, capsule_rigid.function("outputs"), crossing=True)
    assert sim.backend == "compiled-c" and not sim.has_cross
    assert "fused crossing driver unavailable" in caplog.text


def test_radius_cache_does_not_keep_models_alive():
    """The spectral-radius cache holds models weakly (the bounded simulator cache, 16
    entries, is the only strong holder)."""
    import gc
    import sys
    import weakref

    from hldesign.model import build_capsule_model

    sim_module = sys.modules["hldesign.simulation.simulate"]  # the module, not the function
    model = build_capsule_model("kisilowski2020", layout="vertical", guideway="rigid")
    simulate(model, kmh(500), None, distance=5.0, dt=1e-4)
    assert id(model) in sim_module._RADIUS_CACHE
    key = id(model)
    ref = weakref.ref(model)
    for key in [k for k, v in sim_module._SIMULATOR_CACHE.items() if v[0] is model]:
        del sim_module._SIMULATOR_CACHE[key]
    del model
    gc.collect()
    assert ref() is None and key not in sim_module._RADIUS_CACHE
