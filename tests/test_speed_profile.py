"""Runs at varying speed (issue 19, item 4) against independent references.

* the profile's s(t), v(t), a(t) and its inverse against the closed forms of
  uniformly accelerated motion;
* a constant-speed profile (also one with several knots, which exercises the
  segment logic) equals the constant-speed run to 1e-12, fused and schedule path;
* span changes, shape-function rates and the irregularity seen by each magnet
  against x(t) written out by hand for a two-speed profile;
* the pitch load transfer of a constant acceleration against the static closed
  form ``theta = -m_c a h / (2 x_f^2 k)``, ``dF = m_c a h / (2 x_f)``;
* RK4 convergence in dt (error ratio ~16) of a run that accelerates.
"""

import math

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.irregularity import SineProfile, TrackIrregularity, ZeroProfile
from hldesign.model.guideway import magnet_mode_shape
from hldesign.simulation import crossing, kmh, simulate
from hldesign.simulation import schedule as S
from hldesign.simulation.compiled import have_compiler
from hldesign.simulation.speed_profile import SpeedProfile

REL = 1e-12


def _close(a, b, rel=REL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    scale = max(float(np.max(np.abs(b))), 1e-300)
    err = float(np.max(np.abs(a - b)))
    assert err <= rel * scale, (err, scale)
    return err / scale


# ---------------------------------------------------------------------------
# The profile itself
# ---------------------------------------------------------------------------


def test_trapezoid_motion_is_the_closed_form():
    v0, vc, a1, a2, cruise = 3.0, 120.0, 4.0, 2.5, 800.0
    prof = SpeedProfile.trapezoid(v0, vc, a1, a2, cruise)
    t1 = (vc - v0) / a1
    t2 = t1 + cruise / vc
    t3 = t2 + vc / a2
    d1 = v0 * t1 + 0.5 * a1 * t1**2
    t = np.linspace(0, t3 + 5.0, 20001)

    def ref(tt):
        if tt < t1:
            return v0 * tt + 0.5 * a1 * tt**2, v0 + a1 * tt, a1
        if tt < t2:
            return d1 + vc * (tt - t1), vc, 0.0
        if tt < t3:
            u = tt - t2
            return d1 + cruise + vc * u - 0.5 * a2 * u**2, vc - a2 * u, -a2
        return d1 + cruise + vc**2 / (2 * a2), 0.0, 0.0

    s_ref, v_ref, a_ref = (np.array(c) for c in zip(*(ref(tt) for tt in t)))
    s, v, a = prof.motion(t)
    assert prof.duration == pytest.approx(t3, rel=1e-15)
    _close(s, s_ref, 1e-13)
    _close(v, v_ref, 1e-13)
    np.testing.assert_array_equal(a, a_ref)
    # the inverse: time at a distance
    for d in (0.0, 0.5 * d1, d1 + 0.3 * cruise, d1 + cruise + 100.0):
        tt = prof.time_at(d)
        assert prof.distance(tt) == pytest.approx(d, rel=1e-13, abs=1e-12)
    assert prof.max_speed == vc and prof.total_distance == pytest.approx(s_ref[-1], rel=1e-14)


def test_distance_table_is_constant_acceleration_between_rows():
    x, v = [0.0, 100.0, 400.0], [10.0, 30.0, 0.0]
    prof = SpeedProfile.from_distance_table(x, v)
    # segment 1: v^2 = 100 + 2 a x with a = (900 - 100) / 200 = 4 m/s^2, t = 20 / 4 = 5 s
    assert prof.acceleration(1.0) == pytest.approx(4.0, rel=1e-15)
    assert prof.time_at(100.0) == pytest.approx(5.0, rel=1e-15)
    assert prof.duration == pytest.approx(5.0 + 300.0 / 15.0, rel=1e-15)
    assert prof.distance(prof.duration) == pytest.approx(400.0, rel=1e-15)
    assert prof.speed(prof.duration + 3.0) == 0.0


def test_spec_and_csv(tmp_path):
    p = SpeedProfile.from_spec("trapezoid:v_max_kmh=720,accel=0.5g,decel=2,cruise=100")
    assert p.max_speed == pytest.approx(200.0) and p.acceleration(1.0) == pytest.approx(4.903325)
    assert SpeedProfile.from_spec("constant:v_kmh=360").max_speed == pytest.approx(100.0)
    f = tmp_path / "prof.csv"
    f.write_text("t,v\n0,10\n2,20\n")
    assert SpeedProfile.from_spec(str(f)).distance(2.0) == pytest.approx(30.0)


@pytest.mark.parametrize("make, match", [
    (lambda: SpeedProfile.constant(-1.0), ">= 0"),
    (lambda: SpeedProfile.constant(float("nan")), "finite"),
    (lambda: SpeedProfile.trapezoid(0.0, 100.0, 1.0, 0.0), "never stop"),
    (lambda: SpeedProfile.trapezoid(0.0, 100.0, 1.0, 1.0, None, total_distance=5000.0),
     "cannot stop"),
    (lambda: SpeedProfile.trapezoid(0.0, 100.0, -1.0, 1.0), "accel"),
    (lambda: SpeedProfile.from_time_table([0, 1, 1], [0, 1, 2]), "increase"),
    (lambda: SpeedProfile.from_time_table([0, 1], [1, -1]), "negative"),
    (lambda: SpeedProfile.from_distance_table([0, 1], [0, 0]), "never covers"),
    (lambda: SpeedProfile.from_spec("trapezoid:v_max_kmh=100"), "missing"),
    (lambda: SpeedProfile.from_spec("warp:9"), "use"),
])
def test_bad_profiles_are_refused(make, match):
    with pytest.raises(ParameterError, match=match):
        make()


def test_profile_that_stops_before_the_distance_is_refused(capsule_rigid):
    prof = SpeedProfile.trapezoid(0.0, 50.0, 5.0, 5.0)
    with pytest.raises(ParameterError, match="stops"):
        simulate(capsule_rigid, prof, distance=prof.total_distance + 10.0)


# ---------------------------------------------------------------------------
# Constant speed: the profile run is today's run
# ---------------------------------------------------------------------------


def _runs(model, v, irr, profile, **kw):
    return simulate(model, v, irr, **kw), simulate(model, profile, irr, **kw)


def _same(a, b, rel=REL):
    np.testing.assert_array_equal(a.t, b.t)
    assert set(a.channels) == set(b.channels)
    worst = 0.0
    for name in a.channels:
        worst = max(worst, _close(b[name], a[name], rel))
    if a.span_midspan_deflection is not None:
        worst = max(worst, _close(b.span_midspan_deflection, a.span_midspan_deflection, rel))
    return worst


@pytest.mark.parametrize("path", ["fused", "schedule"])
def test_constant_profile_equals_constant_speed_run(capsule, monkeypatch, path):
    if path == "schedule":
        monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    elif have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    v = kmh(1500)
    irr = TrackIrregularity.from_psd("low", seed=3, n_components=200)
    kw = dict(distance=120.0, dt=1e-4, fade_in=10.0)
    base, const = _runs(capsule, v, irr, SpeedProfile.constant(v), **kw)
    assert _same(base, const) == 0.0  # the same arithmetic
    # several knots, no acceleration: the segment search of the kernel and schedule; the
    # knot distances are sums (position round-off ~1e-16 relative, amplified in the
    # accelerations), hence 1e-10
    table = SpeedProfile.from_time_table([0.0, 0.1037, 0.2, 0.25], [v, v, v, v])
    _same(base, simulate(capsule, table, irr, **kw), 1e-10)
    np.testing.assert_allclose(base["distance"], v * base.t, rtol=1e-15)
    assert np.all(base["speed"] == v) and np.all(base["acceleration_longitudinal"] == 0)


# ---------------------------------------------------------------------------
# Varying speed: window shifts, shape rates and irregularities follow x(t)
# ---------------------------------------------------------------------------


def _two_speed(v1, v2, t1, ramp):
    """v1 until t1, a linear ramp of ``ramp`` s, then v2."""
    return SpeedProfile.from_time_table([0.0, t1, t1 + ramp], [v1, v1, v2])


def test_window_shifts_and_shape_rates_follow_x_of_t(capsule):
    v1, v2, t1, ramp, dt = 150.0, 450.0, 0.2, 0.01, 1e-4
    prof = _two_speed(v1, v2, t1, ramp)
    X0, n = -14.0, 4000
    sched = S.build_schedule(capsule, prof, dt, n, X0)
    beam = capsule.beam
    L, rear = beam.span_length, beam.rear_extent
    # x(t) by hand
    x2 = X0 + v1 * t1 + 0.5 * (v1 + v2) * ramp
    t = sched.t

    def X(tt):
        if tt <= t1:
            return X0 + v1 * tt
        if tt <= t1 + ramp:
            u = tt - t1
            return X0 + v1 * tt + 0.5 * (v2 - v1) / ramp * u * u
        return x2 + v2 * (tt - t1 - ramp)

    _close(sched.position, np.array([X(tt) for tt in t]), 1e-14)
    # the instants the window moves on: X - rear crosses n L
    expect = []
    for k in range(int(np.floor((X(t[-1]) - rear) / L)) - int(np.floor((X0 - rear) / L))):
        target = (math.floor((X0 - rear) / L) + k + 1) * L + rear
        tc = ((target - X0) / v1 if target <= X0 + v1 * t1 else
              t1 + ramp + (target - x2) / v2)
        assert not (t1 < tc < t1 + ramp)  # no crossing during the short ramp here
        expect.append(int(math.ceil(tc / dt - 1e-9)))
    got = list(np.nonzero(np.diff(sched.n0))[0] + 1)
    assert got == expect and len(got) >= 3
    # shape-function rate = v(t) d psi / dx in each half
    idx = {nm: i for i, nm in enumerate(capsule.input_names)}
    group, offset, length = capsule.load_points[0]
    name = f"shape_{group}_s1_m1"
    for k in (500, 3500):
        x = sched.position[k] + offset - (sched.n0[k] + 1) * L
        h = 1e-6
        slope = (magnet_mode_shape(x + h, length, L, 1) - magnet_mode_shape(x - h, length, L, 1)) \
            / (2 * h)
        v = v1 if t[k] < t1 else v2
        assert sched.u_start[idx[name + "_rate"], k] == pytest.approx(v * slope, rel=1e-6,
                                                                       abs=1e-9)


def test_rear_magnets_see_the_front_profile_at_the_delay_of_x_of_t(capsule_rigid):
    model = capsule_rigid
    lam, amp = 7.3, 1e-3
    irr = TrackIrregularity(SineProfile(amp, lam), ZeroProfile())
    prof = SpeedProfile.trapezoid(20.0, 200.0, 9.0, 9.0, 50.0)
    dt, n, X0 = 1e-3, 30000, 0.0
    sched = S.build_schedule(model, prof, dt, n, X0, irr)
    idx = {nm: i for i, nm in enumerate(model.input_names)}
    k_w = 2 * math.pi / lam
    s, v, _ = prof.motion(sched.t)
    for ch in model.magnets:
        xa = X0 + s + ch.offset - 0.5 * ch.length
        xb = xa + ch.length
        mean = amp * (np.cos(k_w * xa) - np.cos(k_w * xb)) / (k_w * ch.length)
        rate = v * amp * (np.sin(k_w * xb) - np.sin(k_w * xa)) / ch.length
        _close(sched.u_start[idx[ch.vertical_input]], mean, 1e-6)
        _close(sched.u_start[idx[ch.vertical_input.replace("irr_vertical", "irr_vertical_rate")]],
               rate, 1e-6)
    # the rear set at time t reads what the front set read when it was where the rear is
    front = [c for c in model.magnets if c.name.startswith("front")][0]
    rear = [c for c in model.magnets if c.name.startswith("rear")][0]
    k = 20000
    t_front = prof.time_at(s[k] - (front.offset - rear.offset))
    z_front = amp * (np.cos(k_w * (X0 + prof.distance(t_front) + front.offset - 0.5 * front.length))
                     - np.cos(k_w * (X0 + prof.distance(t_front) + front.offset
                                     + 0.5 * front.length))) / (k_w * front.length)
    assert sched.u_start[idx[rear.vertical_input], k] == pytest.approx(z_front, rel=1e-6)


@pytest.mark.parametrize("path", ["fused", "schedule"])
def test_varying_speed_fused_equals_schedule(capsule, monkeypatch, path):
    if have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    irr = TrackIrregularity.from_psd("low", seed=4, n_components=150)
    prof = SpeedProfile.from_time_table([0.0, 0.05, 0.12, 0.2], [60.0, 300.0, 300.0, 100.0])
    kw = dict(duration=0.2, dt=1e-4, fade_in=10.0, record="full" if path == "fused" else "peaks",
              chunk_steps=700)
    fused = simulate(capsule, prof, irr, **kw)
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    sched = simulate(capsule, prof, irr, **kw)
    if path == "fused":
        _same(sched, fused, 1e-11)
    else:  # record="peaks": statistics and kept channels
        for name, st in sched.statistics.items():
            assert fused.statistics[name]["abs_max"] == pytest.approx(st["abs_max"], rel=1e-10,
                                                                      abs=1e-300)
        np.testing.assert_allclose(fused["speed"], prof.speed(fused.t), rtol=1e-14)


def test_peaks_record_keeps_the_asked_channels(capsule_rigid):
    prof = SpeedProfile.trapezoid(0.0, 80.0, 8.0, 8.0)
    full = simulate(capsule_rigid, prof, dt=1e-3)
    peaks = simulate(capsule_rigid, prof, dt=1e-3, record="peaks", chunk_steps=3000,
                     keep_channels=["disp_carbody_pitch"])
    np.testing.assert_allclose(peaks["disp_carbody_pitch"], full["disp_carbody_pitch"],
                               rtol=1e-12, atol=1e-18)
    assert peaks.statistics["disp_carbody_pitch"]["abs_max"] == pytest.approx(
        full.peak("disp_carbody_pitch"), rel=1e-12)
    np.testing.assert_allclose(peaks["distance"], prof.distance(peaks.t), rtol=1e-14)
    assert full["distance"][-1] == pytest.approx(prof.total_distance, rel=1e-12)


# ---------------------------------------------------------------------------
# Longitudinal inertia: pitch load transfer
# ---------------------------------------------------------------------------


def _static_pitch(ps, a):
    """Closed form: car-body pitch [rad] and per-frame load change [N] under acceleration a."""
    m_c, h = ps["vehicle.carbody_mass"], ps["vehicle.carbody_cg_height"]
    x_f = ps["vehicle.frame_half_spacing"]
    k_s, k_p = ps["secondary.vertical_stiffness"], ps["primary.vertical_stiffness"]
    k = k_s * k_p / (k_s + k_p)  # per frame: secondary in series with the primary
    moment = m_c * a * h
    return -moment / (2 * x_f**2 * k), moment / (2 * x_f)


def test_constant_acceleration_pitch_equals_static_closed_form(capsule_rigid):
    model, ps = capsule_rigid, capsule_rigid.parameter_set
    a = 0.5 * 9.80665
    theta_ref, dF = _static_pitch(ps, a)
    # the static solution of the model's own equations
    import casadi as ca
    rhs = model.function("rhs")
    u = np.zeros(model.nu)
    u[model.input_index("acceleration_longitudinal")] = a
    x_sym = ca.SX.sym("x", model.nx)
    f = ca.Function("f", [x_sym], [rhs(x_sym, u, model.parameter_values)])
    A = np.array(ca.Function("J", [x_sym], [ca.jacobian(f(x_sym), x_sym)])(np.zeros(model.nx)))
    b = np.array(f(np.zeros(model.nx))).ravel()
    xs = np.linalg.solve(A, -b)
    i = model.state_names.index("carbody_pitch")
    assert xs[i] == pytest.approx(theta_ref, rel=1e-9)
    # a run at constant acceleration settles on it (no irregularity, rigid track)
    prof = SpeedProfile.from_time_table([0.0, 60.0], [10.0, 10.0 + 60.0 * a])
    res = simulate(model, prof, duration=60.0, dt=2e-3, record="peaks", chunk_steps=10000,
                   keep_channels=["disp_carbody_pitch", "force_secondary_vertical_front",
                                  "force_secondary_vertical_rear"])
    th = res["disp_carbody_pitch"][-1]
    f_front = res["force_secondary_vertical_front"][-1]
    f_rear = res["force_secondary_vertical_rear"][-1]
    err_theta = abs(th - theta_ref) / abs(theta_ref)
    err_force = abs((f_front - f_rear) - 2 * dF) / (2 * dF)
    assert err_theta < 1e-4 and err_force < 1e-4, (err_theta, err_force)
    assert th < 0  # nose up under acceleration (theta > 0 lowers the front)
    # load goes to the rear: the rear secondary pushes its frame down more (force < 0)
    assert f_rear == pytest.approx(-dF, rel=1e-4) and f_front == pytest.approx(dF, rel=1e-4)


# ---------------------------------------------------------------------------
# Convergence in dt of an accelerating run
# ---------------------------------------------------------------------------


def test_rk4_converges_at_fourth_order_on_an_accelerating_run(capsule_rigid):
    model = capsule_rigid
    irr = TrackIrregularity(SineProfile(2e-3, 40.0), SineProfile(1e-3, 55.0, 0.4))
    # knots on multiples of the coarsest step: every step sees one smooth segment
    prof = SpeedProfile.from_time_table([0.0, 0.4, 0.8, 1.2], [20.0, 140.0, 140.0, 60.0])
    names = ["gap_vertical_front_left", "gap_lateral_rear_right", "disp_carbody_pitch",
             "acc_carbody_vertical_front"]
    runs = {dt: simulate(model, prof, irr, duration=1.2, dt=dt, fade_in=5.0)
            for dt in (4e-3, 2e-3, 1e-3, 2.5e-4)}
    ref = runs[2.5e-4]
    stride = {dt: int(round(4e-3 / dt)) for dt in runs}

    def err(dt):
        r = runs[dt]
        return max(np.max(np.abs(r[n][::stride[dt]] - ref[n][::stride[2.5e-4]]))
                   / np.max(np.abs(ref[n])) for n in names)

    e1, e2, e3 = err(4e-3), err(2e-3), err(1e-3)
    # measured 19.5 and 12.9 per halving (not yet asymptotic), 252 over two (4th order: 256)
    assert 11 < e1 / e2 < 22 and 11 < e2 / e3 < 22, (e1, e2, e3)
    assert 200 < e1 / e3 < 320, (e1, e2, e3)


# ---------------------------------------------------------------------------
# The other layers: CVODES reference, differentiable trajectory
# ---------------------------------------------------------------------------


def test_accelerating_run_agrees_with_cvodes(capsule_rigid):
    irr = TrackIrregularity(SineProfile(2e-3, 40.0), SineProfile(1e-3, 55.0, 0.4))
    prof = SpeedProfile.from_time_table([0.0, 0.2, 0.3], [30.0, 130.0, 100.0])
    kw = dict(duration=0.3, dt=5e-4, fade_in=5.0)
    rk = simulate(capsule_rigid, prof, irr, **kw)
    cv = simulate(capsule_rigid, prof, irr, integrator="cvodes", **kw)
    for name in ("gap_vertical_front_left", "disp_carbody_pitch", "gap_lateral_rear_left"):
        scale = np.max(np.abs(cv[name]))
        assert np.max(np.abs(rk[name] - cv[name])) < 1e-5 * scale, name


def test_trajectory_function_follows_the_profile(capsule_rigid):
    from hldesign.simulation.trajectory import trajectory_function

    irr = TrackIrregularity(SineProfile(2e-3, 40.0), ZeroProfile())
    prof = SpeedProfile.from_time_table([0.0, 0.1], [20.0, 80.0])
    traj = trajectory_function(capsule_rigid, prof, irr, dt=1e-3, fade_in=0.0,
                               outputs=["disp_carbody_pitch", "gap_vertical_front_left"])
    Y = np.array(traj.function(capsule_rigid.parameter_values))
    res = simulate(capsule_rigid, prof, irr, duration=0.1, dt=1e-3, fade_in=0.0,
                   x0=np.zeros(capsule_rigid.nx))
    for i, name in enumerate(["disp_carbody_pitch", "gap_vertical_front_left"]):
        _close(Y[i], res[name], 1e-10)


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("spec, match", [
    ("trapezoid:v_max_kmh=abc", "KEY=NUMBER"),
    ("trapezoid:v_max_kmh=300,accel=3,decel=0", "never stop"),
    ("nofile.csv", "cannot read"),
    ("trapezoid:v_max_kmh=300,accel=3,decel=3,warp=9", "unknown key"),
])
def test_cli_bad_speed_profile_is_one_line_and_exit_2(spec, match, capsys):
    from hldesign.cli.main import main

    rc = main(["simulate", "--speed-profile", spec, "--guideway", "rigid"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and match in err and len(err.splitlines()) == 1, err


def test_cli_speed_profile_run(capsys, tmp_path):
    from hldesign.cli.main import main

    f = tmp_path / "v.csv"
    f.write_text("x,v\n0,0\n200,40\n400,0\n")
    rc = main(["simulate", "--speed-profile", str(f), "--guideway", "rigid", "--irregularity",
               "none", "--dt", "2e-3"])
    out = capsys.readouterr().out
    assert rc == 0 and "400 m in 20 s" in out and "no contact" in out
    assert main(["simulate", "--speed-profile", str(f), "--speeds", "300"]) == 2


# ---------------------------------------------------------------------------
# The study: bands follow the profile
# ---------------------------------------------------------------------------


def test_speed_profile_study_bands_follow_the_profile():
    from hldesign.study.speed_profile import run_speed_profile_study

    a = 6.0
    res, model, rows, summary = run_speed_profile_study(v_max_kmh=216.0, accel=a, dt=1e-3,
                                                        band_kmh=72.0)
    assert [r["phase"] for r in rows] == ["accelerating"] * 3 + ["braking"] * 3
    assert summary["distance_m"] == pytest.approx((60.0**2) / a, rel=1e-12)
    for r in rows:
        lo, hi = (v / 3.6 for v in r["band_kmh"])  # 20 m/s bands
        t_lo, t_hi = r["t_s"]
        if r["phase"] == "accelerating":  # v = a t
            assert t_lo == pytest.approx(lo / a, abs=1e-3) and t_hi == pytest.approx(hi / a,
                                                                                     abs=1e-3)
            assert r["x_km"][1] * 1e3 == pytest.approx(hi**2 / (2 * a), abs=0.1)
        assert 0 < r["gap_vertical_mm"] < 8 and r["iso2631_wk_rms_m_s2"] > 0
        # the static pitch of +-a (closed form) is in every band's peak pitch
        assert r["pitch_mrad"] >= 0.9 * 1e3 * abs(_static_pitch(model.parameter_set, a)[0])


@pytest.mark.parametrize("build", [SpeedProfile.from_time_table, SpeedProfile.from_distance_table])
@pytest.mark.parametrize("axis, v, says", [([0.0, 1.5, 1.5], [1.0, 2.0, 3.0], "increase strictly"),
                                          ([0.0, 1.5], [1.0, -2.0], "negative speed -2 m/s"),
                                          ([1.5, 2.0], [1.0, 1.0], "must be 0")])
def test_bad_tables_are_refused_in_plain_numbers(build, axis, v, says):
    with pytest.raises(ParameterError) as err:
        build(axis, v)
    text = str(err.value)
    assert says in text and "np.float64" not in text and "1.5" in text
