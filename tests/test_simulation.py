"""The engine: conservation, integrator agreement, convergence, AD vs FD, refusals, windows."""

import math

import casadi as ca
import numpy as np
import pytest

from hldesign.errors import OutputExistsError, ParameterError, StepSizeError
from hldesign.irregularity import SineProfile, TrackIrregularity, ZeroProfile
from hldesign.model import build_capsule_model
from hldesign.simulation import SimulationResult, kmh, simulate
from hldesign.simulation.equilibrium import static_equilibrium
from hldesign.simulation.trajectory import trajectory_function

SINE = TrackIrregularity(vertical=SineProfile(0.002, 40.0), lateral=SineProfile(0.0005, 55.0))
UNDAMPED = {"primary.vertical_damping": 0.0, "primary.lateral_damping": 0.0,
            "secondary.vertical_damping": 0.0, "secondary.lateral_damping": 0.0,
            "guideway.damping_ratio": 0.0}


def test_undamped_free_vibration_conserves_energy(capsule):
    """At rest on the flexible guideway, released from the rigid-track equilibrium."""
    x0 = np.zeros(capsule.nx)
    x0[capsule.state_names.index("carbody_roll")] = 1e-3
    x0[capsule.state_names.index("frame_lateral_front")] = 1e-3
    res = simulate(capsule, 0.0, duration=1.0, start_position=12.5, dt=1e-4,
                   parameters=UNDAMPED, x0=x0)
    energy = res["energy"]
    swing = np.ptp(res["disp_frame_vertical_front"])
    assert swing > 1e-4  # it really vibrates (the beam sags under the weight)
    kinetic_scale = np.max(np.abs(energy - energy[0])) / max(abs(energy).max(), 1e-30)
    assert kinetic_scale < 1e-7


def test_damping_dissipates(capsule):
    x0 = np.zeros(capsule.nx)
    x0[capsule.state_names.index("carbody_vertical")] = 1e-2
    res = simulate(capsule, 0.0, duration=2.0, start_position=12.5, dt=2e-4, x0=x0)
    e = res["energy"]
    assert e[-1] < e[0]
    assert np.all(np.diff(e) <= 1e-9 * abs(e).max())  # never gains energy at rest


@pytest.mark.parametrize("guideway", ["rigid", "flexible"])
def test_rk4_and_cvodes_agree(guideway):
    model = build_capsule_model("kisilowski2020", guideway=guideway)
    kw = dict(distance=40.0, dt=2e-4, start_position=0.0)
    a = simulate(model, kmh(500), SINE, **kw)
    b = simulate(model, kmh(500), SINE, integrator="cvodes", **kw)
    for name in ("gap_vertical_front_left", "gap_lateral_rear_right", "acc_carbody_vertical"):
        scale = np.abs(b[name]).max()
        assert np.abs(a[name] - b[name]).max() < 1e-4 * scale, name


def test_rk4_converges_at_fourth_order(capsule_rigid):
    kw = dict(distance=30.0, start_position=0.0)
    ref = simulate(capsule_rigid, kmh(800), SINE, dt=2.5e-5, **kw)
    errs = []
    for dt in (1e-3, 5e-4):
        r = simulate(capsule_rigid, kmh(800), SINE, dt=dt, **kw)
        step = int(round(dt / 2.5e-5))
        diff = r["acc_frame_vertical_front"] - ref["acc_frame_vertical_front"][::step]
        errs.append(np.abs(diff).max())
    assert errs[0] / errs[1] == pytest.approx(16.0, rel=0.35)


def test_refuses_unstable_step(capsule):
    with pytest.raises(StepSizeError, match="unstable"):
        simulate(capsule, kmh(1000), dt=0.02)


def test_refuses_derivatives_wrt_speed_and_geometry(capsule):
    for name in ("speed", "vehicle.frame_half_spacing", "guideway.span_length", "magnets.length"):
        with pytest.raises(ParameterError, match="case data"):
            capsule.parameter_index(name)
    with pytest.raises(ParameterError, match="no parameter"):
        capsule.parameter_index("primary.stiffness")


@pytest.mark.parametrize("name", ["primary.vertical_stiffness", "primary.vertical_damping",
                                  "secondary.lateral_stiffness", "guideway.youngs_modulus"])
def test_ad_sensitivities_match_central_differences(capsule, name):
    out = ["gap_vertical_front_left", "gap_lateral_rear_left"]
    traj = trajectory_function(capsule, kmh(1000), SINE, dt=2e-4, distance=60.0, outputs=out)
    p = ca.MX.sym("p", capsule.p.numel())
    Y = traj.function(p)
    J = ca.sumsqr(Y[0, :]) + 10.0 * ca.sumsqr(Y[1, :])
    f = ca.Function("f", [p], [J, ca.gradient(J, p)])
    p0 = capsule.parameter_values
    i = capsule.parameter_index(name)
    grad = float(f(p0)[1][i])
    h = 1e-4 * p0[i]
    up, dn = p0.copy(), p0.copy()
    up[i] += h
    dn[i] -= h
    fd = (float(f(up)[0]) - float(f(dn)[0])) / (2 * h)
    assert grad == pytest.approx(fd, rel=1e-5, abs=1e-12 * abs(float(f(p0)[0])) / p0[i])
    assert abs(grad) > 0


def test_trajectory_function_reproduces_simulate(capsule):
    traj = trajectory_function(capsule, kmh(1000), SINE, dt=2e-4, distance=60.0,
                               outputs=["gap_vertical_front_left"])
    Y = np.asarray(traj.function(capsule.parameter_values)).ravel()
    res = simulate(capsule, kmh(1000), SINE, dt=2e-4, distance=60.0)
    np.testing.assert_allclose(Y, res["gap_vertical_front_left"], atol=1e-12)


def test_cost_per_step_does_not_grow_with_guideway_length():
    """A longer guideway has the same states; its first spans give the same history."""
    short = build_capsule_model("kisilowski2020", name="six").parameter_set
    models = [build_capsule_model(short.updated({"guideway.span_count": n}))
              for n in (6, 24)]
    assert models[0].nx == models[1].nx
    runs = [simulate(m, kmh(2000), SINE, dt=1e-4, distance=150.0) for m in models]
    t_front_leaves = (6 * 25.0 - 11.5) / kmh(2000) - 1e-3  # front magnet reaches x = 150 m
    k = runs[0].t < t_front_leaves
    for name in ("gap_vertical_front_left", "acc_carbody_vertical"):
        np.testing.assert_allclose(runs[0][name][k], runs[1][name][k], rtol=0, atol=1e-13)
    np.testing.assert_allclose(runs[0].span_peak_deflection[:4],
                               runs[1].span_peak_deflection[:4], rtol=1e-12)


def test_perfect_rigid_track_gives_no_dynamic_gap(capsule_rigid):
    res = simulate(capsule_rigid, kmh(1000), None, distance=100.0)
    for name in capsule_rigid.output_names:
        if name.startswith("gap_"):
            assert np.abs(res[name]).max() < 1e-15


def test_left_right_symmetry_under_vertical_input(capsule):
    """A purely vertical track profile excites no lateral motion; left = right."""
    irr = TrackIrregularity(vertical=SineProfile(0.002, 40.0), lateral=ZeroProfile())
    res = simulate(capsule, kmh(1000), irr, distance=100.0)
    assert np.abs(res["gap_lateral_front_left"]).max() < 1e-15
    np.testing.assert_allclose(res["gap_vertical_front_left"], res["gap_vertical_front_right"],
                               atol=1e-15)
    assert np.abs(res["gap_vertical_front_left"]).max() > 1e-4


def test_quasi_static_limit_vehicle_rides_a_long_wave(capsule_rigid):
    """Rigid track, a 2 km wavelength at 300 km/h (0.04 Hz, far below the 0.6-1.5 Hz body
    modes): the car body follows the profile; the transmissibility 1 + O((f/f_n)^2)
    leaves ~1e-5 m of the 10 mm amplitude."""
    lam = 2000.0
    irr = TrackIrregularity(vertical=SineProfile(0.01, lam), lateral=ZeroProfile())
    res = simulate(capsule_rigid, kmh(300), irr, distance=1500.0, dt=1e-3)
    k = res.t > 5.0
    z_track = 0.01 * np.sin(2 * math.pi * (res.metadata["start_position_m"]
                                           + kmh(300) * res.t) / lam)
    assert np.abs(res["disp_carbody_vertical"][k] - z_track[k]).max() < 5e-5


def test_ems_equilibrium_carries_the_weight():
    model = build_capsule_model("kisilowski2020", magnets="ems", guideway="rigid")
    ps = model.parameter_set
    x, u = static_equilibrium(model, 0.0)
    assert np.abs(x).max() < 1e-9  # the rigid-track equilibrium is x = 0 with i = i0
    y = dict(zip(model.output_names,
                 np.asarray(model.function("outputs")(x, u, model.parameter_values)).ravel()))
    weight = ps["environment.gravity"] * (0.5 * ps["vehicle.carbody_mass"]
                                          + ps["vehicle.frame_mass"])
    assert y["force_vertical_front_left"] == pytest.approx(weight / 2, rel=1e-12)
    mu0 = 4e-7 * math.pi
    i0 = y["current_front_left"]
    force = mu0 * ps["ems.turns"] ** 2 * ps["ems.pole_area"] * i0**2 / (
        4 * ps["magnets.nominal_vertical_gap"] ** 2)
    assert force == pytest.approx(weight / 2, rel=1e-12)


def test_reduced_scale_vertical_bounce_is_3_02_hz():
    model = build_capsule_model("krri2021_reduced", layout="vertical", guideway="rigid")
    A = np.asarray(ca.Function("A", [model.x, model.u, model.p],
                               [ca.jacobian(model.xdot, model.x)])(
        np.zeros(model.nx), np.zeros(model.nu), model.parameter_values))
    w, v = np.linalg.eig(A)
    i_body = model.state_names.index("carbody_vertical")
    i_pitch = model.state_names.index("carbody_pitch")
    # symmetric (bounce) modes: car body moves, no pitch; the bounce mode is the lowest
    bounce = [abs(w[j]) / (2 * math.pi) for j in range(w.size)
              if w[j].imag > 0 and abs(v[i_pitch, j]) < 1e-9 * abs(v[i_body, j])]
    f = min(bounce)
    assert f == pytest.approx(3.02, abs=0.01)


def test_result_save_load_and_csv(tmp_path, capsule_rigid):
    res = simulate(capsule_rigid, kmh(1000), SINE, distance=20.0, seed=7)
    path = res.save(tmp_path / "r.npz")
    back = SimulationResult.load(path)
    np.testing.assert_array_equal(back["gap_vertical_front_left"], res["gap_vertical_front_left"])
    assert back.metadata["seed"] == 7
    assert back.metadata["versions"]["casadi"] == ca.__version__
    assert back.metadata["irregularity"]["vertical"]["type"] == "sine"
    with pytest.raises(OutputExistsError):
        res.save(path)
    csv = res.to_csv(tmp_path / "r.csv", channels=["gap_vertical_front_left"])
    rows = [ln for ln in csv.read_text().splitlines() if not ln.startswith("#")]
    assert rows[0] == "t,gap_vertical_front_left" and len(rows) == res.t.size + 2


def test_bad_run_requests(capsule):
    with pytest.raises(ParameterError, match="speed"):
        simulate(capsule, -1.0)
    with pytest.raises(ParameterError, match="integrator"):
        simulate(capsule, 100.0, integrator="euler")
    with pytest.raises(ParameterError, match="either distance"):
        simulate(capsule, 100.0, distance=10.0, duration=1.0)


def test_compiled_and_virtual_machine_paths_agree(capsule, monkeypatch, tmp_path):
    import importlib

    from hldesign.simulation import compiled

    sim_mod = importlib.import_module("hldesign.simulation.simulate")
    # a private simulator cache: the virtual-machine simulators built below must not
    # outlive the test (the capsule fixture is shared by the whole session)
    monkeypatch.setattr(sim_mod, "_SIMULATOR_CACHE", {})

    a = simulate(capsule, kmh(1500), SINE, distance=40.0, dt=1e-4, compile=False)
    assert a.metadata["backend"] == "casadi-vm"
    monkeypatch.setenv("HLDESIGN_CACHE", str(tmp_path))
    sim_mod._SIMULATOR_CACHE.clear()
    b = simulate(capsule, kmh(1500), SINE, distance=40.0, dt=1e-4)
    if compiled.have_compiler():
        assert b.metadata["backend"] == "compiled-c"
        assert list(tmp_path.glob("hlsim_*.so"))  # cached on disk
    np.testing.assert_allclose(a["gap_vertical_front_left"], b["gap_vertical_front_left"],
                               rtol=0, atol=1e-14)
    # no compiler: automatic fallback to the virtual machine
    monkeypatch.setattr(compiled, "have_compiler", lambda: None)
    sim_mod._SIMULATOR_CACHE.clear()
    c = simulate(capsule, kmh(1500), SINE, distance=40.0, dt=1e-4)
    assert c.metadata["backend"] == "casadi-vm"
    np.testing.assert_allclose(c["gap_vertical_front_left"], a["gap_vertical_front_left"],
                               rtol=0, atol=1e-14)


def test_progress_is_reported(capsule_rigid):
    seen = []
    simulate(capsule_rigid, kmh(1000), SINE, distance=200.0, dt=1e-4, progress=seen.append)
    assert seen and seen[-1] == pytest.approx(1.0) and seen == sorted(seen)


def test_refuses_a_step_that_carries_loads_out_of_the_window():
    """A 24.9 m load extent on 25 m spans leaves 0.1 m of slack in the 2-span window."""
    ps = build_capsule_model("kisilowski2020").parameter_set.updated({"magnets.length": 6.9})
    model = build_capsule_model(ps)
    with pytest.raises(StepSizeError, match="window"):
        simulate(model, kmh(2000), dt=1e-3, distance=50.0)
    simulate(model, kmh(2000), dt=1e-4, distance=50.0)  # 0.056 m per step fits


def test_magnet_average_of_a_settlement_step_and_a_table():
    """Steps and piecewise-linear tables are averaged exactly over the magnet (no spline
    overshoot): a magnet of length l centred at distance d past a sharp step of height H
    reads H (1/2 + d/l)."""
    from hldesign.irregularity import PierSettlement, SettlementStep
    from hldesign.simulation.schedule import TrackSampler

    step = SettlementStep(position=100.0, height=0.004, ramp_length=1e-3)
    sampler = TrackSampler(step, 80.0, 120.0, 0.05)
    x = np.array([97.0, 99.0, 100.0, 101.5, 103.0])
    mean, _ = sampler.mean_and_rate(x, 5.0, 100.0)
    expected = 0.004 * np.clip(0.5 + (x - 100.0) / 5.0, 0.0, 1.0)
    np.testing.assert_allclose(mean, expected, atol=2e-7)
    assert mean.max() <= 0.004 + 1e-9 and mean.min() >= -1e-9  # no overshoot
    piers = PierSettlement(25.0, [0.0, -0.003, 0.0, 0.002])
    sampler = TrackSampler(piers, 0.0, 75.0, 0.05)
    # mean over [20, 30] of the piecewise-linear profile, by hand: two trapezoids
    z20, z30 = -0.003 * 20 / 25, -0.003 + 0.003 * 5 / 25
    hand = (0.5 * (z20 - 0.003) * 5 + 0.5 * (-0.003 + z30) * 5) / 10
    mean, rate = sampler.mean_and_rate(np.array([25.0]), 10.0, 50.0)
    assert mean[0] == pytest.approx(hand, rel=1e-9)
    assert rate[0] == pytest.approx(50.0 * (z30 - z20) / 10, rel=1e-9)


# ---------------------------------------------------------------------------
# Start without a jolt, bounded memory, refusals (issues 10, 11, 13)
# ---------------------------------------------------------------------------


def _gap_peak(res, kind, mask):
    return max(np.max(np.abs(res[n][mask])) for n in res.channels if n.startswith(kind))


@pytest.mark.parametrize("guideway", ["rigid", "flexible"])
def test_default_fade_in_removes_the_start_jolt(guideway):
    """The first 0.1 s of a random run behaves like the same track passed in steady motion.

    Reference: the same crossing started 400 m upstream, whose state at the start
    position is the vehicle's response to the track.  Without the fade-in the
    ideal-track equilibrium start gives ~6 mm / ~3 mm gap peaks at t = 1 ms (issue 10),
    far above the reference; with it the peak in the first 0.1 s is no larger than
    the reference's on the same stretch of track (10 % for the span-entry transient).
    """
    from hldesign.simulation import default_run

    model = build_capsule_model("kisilowski2020", guideway=guideway)
    irr = TrackIrregularity.from_psd("low", seed=9000)
    v, up = kmh(2000), 400.0
    x_start = default_run(model)[0]
    ref = simulate(model, v, irr, start_position=x_start - up, distance=up + 60.0)
    faded = simulate(model, v, irr, distance=60.0)
    jolt = simulate(model, v, irr, distance=60.0, fade_in=0.0)
    assert faded.metadata["fade_in_m"] == 50.0 and jolt.metadata["fade_in_m"] == 0.0
    first = faded.t <= 0.1
    same_track = (ref.t - up / v >= 0) & (ref.t - up / v <= 0.1)
    for kind in ("gap_vertical", "gap_lateral"):
        reference = _gap_peak(ref, kind, same_track)
        assert _gap_peak(faded, kind, first) <= 1.1 * reference
        assert _gap_peak(jolt, kind, first) >= 1.7 * reference  # the artefact is real


def test_explicit_initial_state_is_not_faded(capsule_rigid):
    """With x0 the caller's state is taken to fit the track: no default fade."""
    irr = TrackIrregularity.from_psd("low", seed=3, n_components=200)
    x0 = np.zeros(capsule_rigid.nx)
    a = simulate(capsule_rigid, kmh(1000), irr, distance=30.0, x0=x0)
    b = simulate(capsule_rigid, kmh(1000), irr, distance=30.0, fade_in=0.0)
    assert a.metadata["fade_in_m"] == 0.0
    np.testing.assert_array_equal(a["gap_vertical_front_left"], b["gap_vertical_front_left"])


def test_peaks_record_matches_the_full_record(capsule, tmp_path):
    """Chunked integration with statistics only: same peaks, span peaks and comfort channels."""
    irr = TrackIrregularity.from_psd("low", seed=2, n_components=400)
    kw = dict(distance=300.0, dt=1e-4)
    full = simulate(capsule, kmh(2000), irr, **kw)
    peaks = simulate(capsule, kmh(2000), irr, record="peaks", chunk_steps=997, **kw)
    assert peaks.metadata["record"] == "peaks" and peaks.span_midspan_deflection is None
    motion = {"speed", "distance", "acceleration_longitudinal"}  # every result has them
    assert set(peaks.channels) == {n for n in full.channels if n.startswith("acc_carbody")} \
        | motion
    for name, st in peaks.statistics.items():
        y = full[name]
        assert st["abs_max"] == pytest.approx(np.max(np.abs(y)), rel=1e-12, abs=1e-18)
        assert st["max"] == pytest.approx(np.max(y), rel=1e-12, abs=1e-18)
        assert st["rms"] == pytest.approx(np.sqrt(np.mean(y**2)), rel=1e-9, abs=1e-18)
        assert full.t[np.argmax(y)] == pytest.approx(st["t_max"], abs=1e-12)
        assert peaks.peak(name) == pytest.approx(full.peak(name), rel=1e-12, abs=1e-18)
    for name in peaks.channels:
        np.testing.assert_allclose(peaks[name], full[name], rtol=0,
                                   atol=1e-12 * np.max(np.abs(full[name])))
    np.testing.assert_allclose(peaks.span_peak_deflection, full.span_peak_deflection,
                               rtol=1e-12)
    back = SimulationResult.load(peaks.save(tmp_path / "peaks.npz"))
    assert back.statistics == peaks.statistics


def test_peaks_record_keeps_memory_bounded(capsule_rigid):
    """tracemalloc (numpy reports its buffers to it): the chunked run's peak grows with the
    run length only by the kept comfort histories (and the time axis), the full record's by
    every channel."""
    import tracemalloc

    def peak_bytes(record, distance):
        tracemalloc.start()
        simulate(capsule_rigid, kmh(2000), None, distance=distance, dt=1e-4, record=record,
                 chunk_steps=2000)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak

    simulate(capsule_rigid, kmh(2000), None, distance=10.0, dt=1e-4)  # build the simulator
    short, long = peak_bytes("peaks", 400.0), peak_bytes("peaks", 1600.0)
    full_short, full_long = peak_bytes("full", 400.0), peak_bytes("full", 1600.0)
    from hldesign.simulation.simulate import PEAKS_KEEP_PREFIXES

    kept = sum(n.startswith(PEAKS_KEEP_PREFIXES) for n in capsule_rigid.output_names)
    extra_steps = (1600.0 - 400.0) / kmh(2000) / 1e-4
    assert long - short < 1.2 * 8 * (kept + 1) * extra_steps
    assert full_long - full_short > 3 * (long - short)
    assert full_long > 3 * long


def test_absurd_speeds_and_budgets_are_refused(capsule_rigid):
    from hldesign.errors import ResourceLimitError
    from hldesign.resources import set_memory_limit

    with pytest.raises(ParameterError, match="orbital"):
        simulate(capsule_rigid, kmh(1e9), None, distance=100.0)
    with pytest.raises(ResourceLimitError, match=r"--distance <= .* would be unstable"):
        simulate(capsule_rigid, kmh(1e-6), None)  # the 16 TiB request
    set_memory_limit("200M")
    try:  # 2 km at dt 1e-5 s: 7.2e5 steps, ~2.4 GB as a full record, ~0.1 GB as peaks
        with pytest.raises(ResourceLimitError, match=r"--dt >= .* or --distance <=.*'peaks'"):
            simulate(capsule_rigid, kmh(1000), None, distance=2000.0, dt=1e-5)
        # the same run in the memory-light mode fits
        res = simulate(capsule_rigid, kmh(1000), None, distance=500.0, dt=1e-5, record="peaks")
        assert res.statistics["gap_vertical_front_left"]["abs_max"] < 1e-9
    finally:
        set_memory_limit(None)


def test_inaccurate_step_is_warned(capsule_rigid, caplog):
    """|lambda| dt just inside the stability limit: accepted with a logged accuracy warning."""
    from hldesign.simulation.stability import RK4_STABILITY_LIMIT

    res = simulate(capsule_rigid, kmh(1000), SINE, distance=20.0)
    rho = res.metadata["spectral_radius_1_s"]
    assert not [r for r in caplog.records if "inaccurate" in r.getMessage()]
    with caplog.at_level("WARNING", logger="hldesign.simulation.stability"):
        simulate(capsule_rigid, kmh(1000), SINE, distance=20.0,
                 dt=0.95 * RK4_STABILITY_LIMIT / rho)
    assert any("inaccurate" in r.getMessage() for r in caplog.records)


def test_compiled_schedule_equals_the_numpy_schedule(capsule, monkeypatch):
    """The C fill (hldesign.simulation.fill) and the numpy formulas give the same inputs,
    for a smooth track (spline path) and a stepped one (piecewise-linear numpy path)."""
    from hldesign.irregularity import SettlementStep
    from hldesign.simulation import fill
    from hldesign.simulation.schedule import build_schedule

    if fill.library() is None:
        pytest.skip("no C compiler: only the numpy path exists")
    tracks = [TrackIrregularity.from_psd("high", seed=4, n_components=300),
              TrackIrregularity(SettlementStep(30.0, -2e-3, 4.0), SINE.lateral)]
    compiled = [build_schedule(capsule, kmh(1800), 1e-4, 3000, -14.0, t) for t in tracks]
    monkeypatch.setattr(fill, "library", lambda: None)
    plain = [build_schedule(capsule, kmh(1800), 1e-4, 3000, -14.0, t) for t in tracks]
    for a, b in zip(compiled, plain):
        assert a.shift.sum() >= 2  # span changes inside the run
        for name in ("u_start", "u_mid", "u_end"):
            ua, ub = getattr(a, name), getattr(b, name)
            scale = np.max(np.abs(ub), axis=1, keepdims=True) + 1e-300
            assert np.max(np.abs(ua - ub) / scale) < 1e-14, name
