"""Batched crossings (hldesign.simulation.batch) against simulate() one at a time.

Each lane of the batch kernel runs CasADi's step body, statement for statement, on its
own state; the shared work (positions, beam window, mode-shape means, knot intervals)
is the arithmetic of the one-at-a-time kernel.  So every lane must reproduce
``simulate()`` of its crossing bit for bit (the issue allows 1e-12; we hold 0).
"""

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.irregularity import SettlementStep, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import batch, kmh, simulate
from hldesign.simulation.compiled import have_compiler

pytestmark = pytest.mark.skipif(have_compiler() is None, reason="no C compiler: no batch")

LANES = 4


@pytest.fixture(scope="module")
def small():
    """A vertical capsule on flexible spans (2 modes): a quick compile, window shifts."""
    return build_capsule_model("kisilowski2020", layout="vertical", guideway="flexible",
                               modes_per_span=2)


def _tracks(seeds, n_components=200):
    return [TrackIrregularity.from_psd("low", seed=s, n_components=n_components)
            for s in seeds]


def _identical(a, b):
    assert set(a.channels) == set(b.channels)
    np.testing.assert_array_equal(a.t, b.t)
    for name in a.channels:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for field in ("span_midspan_deflection", "span_peak_deflection", "span_midspan_lateral",
                  "span_peak_lateral", "span_midspan_twist", "span_peak_twist",
                  "span_peak_acceleration", "span_peak_lateral_acceleration"):
        fa, fb = getattr(a, field), getattr(b, field)
        assert (fa is None) == (fb is None), field
        if fa is not None:
            np.testing.assert_array_equal(fa, fb, err_msg=field)
    for key in ("dt_s", "n_steps", "parameters", "irregularity", "seed", "fade_in_m"):
        assert a.metadata[key] == b.metadata[key], key


def test_every_lane_equals_its_crossing_one_at_a_time(small):
    # 6 tracks in lanes of 4: one full batch and one padded with a repeated lane
    tracks = _tracks(range(6))
    v = kmh(1500.0)
    got = batch.simulate_batch(small, v, tracks, distance=160.0, dt=2e-4, lanes=LANES,
                               seeds=list(range(6)))
    assert [r.metadata["batch_lanes"] for r in got] == [LANES] * 6
    assert np.count_nonzero(got[0].span_peak_deflection) >= 5  # the window moved on
    for trk, seed, r in zip(tracks, range(6), got):
        _identical(simulate(small, v, trk, distance=160.0, dt=2e-4, seed=seed), r)
    # the realisations differ: the lanes did not all compute lane 0
    assert not np.array_equal(got[0]["gap_vertical_front"], got[1]["gap_vertical_front"])


def test_a_run_in_kernel_chunks_equals_one_call(small, monkeypatch):
    tracks = _tracks([11, 12])
    v = kmh(1500.0)
    whole = batch.simulate_batch(small, v, tracks, distance=100.0, dt=2e-4, lanes=LANES)
    monkeypatch.setattr(batch, "CHUNK_STEPS", 97)  # window shifts inside and at the cuts
    cut = batch.simulate_batch(small, v, tracks, distance=100.0, dt=2e-4, lanes=LANES)
    for a, b in zip(whole, cut):
        _identical(a, b)


def test_lanes_with_their_own_parameters(small):
    name = "primary.vertical_stiffness"
    k0 = small.parameter_values[small.parameter_index(name)]
    designs = [{name: k0 * f} for f in (0.8, 1.0, 1.25)]
    tracks = _tracks([7, 7, 8])  # the same track with two designs, another with a third
    v = kmh(1200.0)
    got = batch.simulate_batch(small, v, tracks, parameters=designs, distance=120.0,
                               dt=2e-4, lanes=LANES)
    assert all(r.metadata["batch_lanes"] == LANES for r in got)
    for trk, d, r in zip(tracks, designs, got):
        _identical(simulate(small, v, trk, parameters=d, distance=120.0, dt=2e-4), r)
    assert not np.array_equal(got[0]["gap_vertical_front"], got[1]["gap_vertical_front"])


def test_the_seed_000_capsule_at_2000_kmh(capsule):
    # the production case (3d, 24 spans x 3 modes, lateral track): 2 lanes of 4 used
    tracks = [TrackIrregularity.from_psd("low", seed=s) for s in (1, 2)]
    v = kmh(2000.0)
    got = batch.simulate_batch(capsule, v, tracks, distance=200.0, dt=1e-4, lanes=LANES)
    assert all(r.metadata["batch_lanes"] == LANES for r in got)
    for trk, r in zip(tracks, got):
        _identical(simulate(capsule, v, trk, distance=200.0, dt=1e-4), r)
    assert batch.kernel(capsule, 1e-4, LANES).vectorised


def test_crossings_that_cannot_share_a_batch_run_alone(small):
    v = kmh(1000.0)
    step = TrackIrregularity(SettlementStep(40.0, -2e-3, 4.0))
    tracks = [step] + _tracks([3])
    got = batch.simulate_batch(small, v, tracks, distance=80.0, dt=2e-4, lanes=LANES)
    assert [r.metadata["batch_lanes"] for r in got] == [1, 1]  # a non-smooth track
    for trk, r in zip(tracks, got):
        _identical(simulate(small, v, trk, distance=80.0, dt=2e-4), r)
    one = batch.simulate_batch(small, v, _tracks([3]), distance=80.0, dt=2e-4, lanes=LANES)
    assert one[0].metadata["batch_lanes"] == 1


def test_bad_arguments_are_refused_in_one_line(small):
    with pytest.raises(ParameterError, match="parameters: 1 designs for 2 tracks"):
        batch.simulate_batch(small, 100.0, _tracks([1, 2]), parameters=[{}])
    with pytest.raises(ParameterError, match="lanes = 0"):
        batch.simulate_batch(small, 100.0, _tracks([1]), lanes=0)


def test_flop_count_of_a_known_function():
    import casadi as ca

    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    f = ca.Function("f", [x, y], [x * y + 2 * x - ca.sqrt(y) / x, 3.0 * x])
    # x*y, 2*x, +, sqrt, /, -, 3*x
    assert batch.flops_per_step(f) == 7


def test_lane_function_rewrites_a_generated_body_and_refuses_others():
    import casadi as ca

    x, p = ca.SX.sym("x", 2), ca.SX.sym("p")
    f = ca.Function("g", [x, p], [ca.vertcat(x[0] * p, x[1] + p)])
    cg = ca.CodeGenerator("g.c", {"with_header": False})
    cg.add(f)
    src = cg.dump()
    lanes = batch.lane_function(src, "g", "g_lanes", 2, 1)
    assert "in0[0 * HL_R + l]" in lanes and "out0[1 * HL_R + l]=" in lanes
    assert "arg[" not in lanes and "res[" not in lanes
    assert batch.lane_function(src.replace("arg[1][0]", "w[3]"), "g", "g_lanes", 2, 1) is None


def test_the_cache_key_names_the_cpu_target(monkeypatch):
    cc = have_compiler()
    flags, target = batch.batch_flags(cc)
    if "-march=native" in flags:
        assert target.startswith("-march=") and target != "-march=native"
    monkeypatch.setenv("HLDESIGN_BATCH_NATIVE", "0")
    flags0, _ = batch.batch_flags(cc)
    assert "-march=native" not in flags0 and "-ffp-contract=off" in flags0


def test_realisations_synthesised_together_equal_each_alone():
    from hldesign.irregularity.harmonic import evaluated_together, harmonic_parts

    tracks = _tracks(range(5))
    faded = [t.faded(10.0, 30.0) for t in tracks]
    x = -20.0 + 0.05 * np.arange(9000)  # two chirp blocks
    alone = [(t.vertical(x), t.lateral(x), t.vertical.derivative(x), t.lateral.derivative(x))
             for t in faded]
    parts = [h for t in faded for h in harmonic_parts(t.vertical) + harmonic_parts(t.lateral)]
    assert len(parts) == 10
    with evaluated_together([p for t in faded for p in (t.vertical, t.lateral)]) as group:
        together = [(t.vertical(x), t.lateral(x), t.vertical.derivative(x),
                     t.lateral.derivative(x)) for t in faded]
        assert not group.ready  # every value computed for a sibling was taken
    for a, b in zip(alone, together):
        for u, w in zip(a, b):
            np.testing.assert_array_equal(u, w)
    assert all(h._group is None for h in parts)  # the block left nothing behind


def test_interleaved_coefficients_layout(small):
    from hldesign.simulation import crossing
    from hldesign.simulation.schedule import make_samplers

    samplers = [make_samplers(t, 0.0, 50.0, 0.05) for t in _tracks([1, 2, 3])]
    coefs, keep = batch.interleaved_coefficients(samplers, 3)
    assert coefs.shape == (2,) and all(int(c) == b.ctypes.data for c, b in zip(coefs, keep))
    for s in range(2):
        for lane, smp in enumerate(samplers):
            packed = crossing._packed_coefficients(smp[s])[1]
            flat = keep[s].ravel()
            k, c = 7, 10  # coefficient c of interval k of this lane
            assert flat[(k * 12 + c) * 3 + lane] == packed[k, c]
            np.testing.assert_array_equal(keep[s][:, :, lane], packed)


def test_lanes_with_their_own_start_states(small):
    # a sweep's crossings start at rest on their own track: one start state per lane
    tracks = _tracks([4, 5, 6])
    v = kmh(1200.0)
    starts = [None, np.zeros(small.nx), np.zeros(small.nx)]
    starts[2][0] = 1e-4  # the first state nudged
    got = batch.simulate_batch(small, v, tracks, x0=starts, distance=100.0, dt=2e-4,
                               lanes=LANES)
    assert all(r.metadata["batch_lanes"] == LANES for r in got)
    for trk, x0, r in zip(tracks, starts, got):
        _identical(simulate(small, v, trk, x0=x0, distance=100.0, dt=2e-4), r)
    with pytest.raises(ParameterError, match="x0: 2 start states for 3 tracks"):
        batch.simulate_batch(small, v, tracks, x0=starts[:2], distance=100.0, dt=2e-4)


def test_sweep_tasks_batched_give_the_records_of_one_at_a_time(monkeypatch):
    from hldesign.sweep import SweepDefinition, plan_sweep
    from hldesign.sweep.task import run_task, run_tasks

    d = SweepDefinition(speeds_kmh=(1200.0,), tracks=("german-low",), realisations=3,
                        seed=40, name="batched", distance=80.0, dt=2e-4, components=200,
                        modes=2).validated()
    tasks = plan_sweep(d).tasks
    assert run_tasks.batched is True
    lanes = []
    real = batch._lane_results
    monkeypatch.setattr(batch, "_lane_results",
                        lambda *a: lanes.append(len(a[2])) or real(*a))
    many, one = run_tasks(tasks), [run_task(t) for t in tasks]
    assert lanes == [3]  # the three crossings ran as lanes of one kernel call
    for a, b in zip(one, many):
        assert (a["index"], a["status"], a["error"]) == (b["index"], b["status"], b["error"])
        for k, va in a["values"].items():
            if k != "task_seconds":
                np.testing.assert_array_equal(va, b["values"][k], err_msg=k)
    assert len({r["values"]["peak_deflection"] for r in many}) == 3  # three tracks
