"""Laterally bending and twisting guideway spans against independent references.

* a constant lateral force crossing a simply supported span: the closed-form
  modal series of Fryba (undamped, mid-span history, free vibration after exit);
* an eccentric static load on a fork-supported span: the closed-form twist of
  St Venant torsion and the closed-form vertical deflection;
* the undamped 3-D capsule on the 3-D guideway conserves kinetic + stored energy;
* a symmetric, vertical-only excitation excites no lateral bending, no torsion and
  no lateral gap;
* the fused compiled kernel and the schedule path give the same 3-D run.
"""

import math

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.model.reference import (
    beam_parameter_set,
    build_eccentric_load_model,
    build_moving_force_model,
)
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.simulation.equilibrium import static_equilibrium

L, MASS, E, I_V = 25.0, 3500.0, 35.748e9, 0.543244
I_L, G, J, I_T = 0.30, 14.895e9, 0.0510917, 3416.55  # a laterally softer span than the T
TRANSVERSE = {"lateral_second_moment_of_area": I_L, "shear_modulus": G, "torsion_constant": J,
              "torsional_inertia": I_T, "guidance_height": -0.275}
FORCE = 1.0e5


def _omega_lateral(k):
    return (k * math.pi / L) ** 2 * math.sqrt(E * I_L / MASS)


def fryba_midspan(t, v, n_modes):
    """Closed-form undamped mid-span deflection [m] under a constant force ``FORCE``
    entering the span at t = 0 with speed ``v`` (Fryba 1999, eq. 1.29, with the free
    vibration after the force leaves at t = L / v), sign: along the force."""
    t = np.asarray(t, dtype=float)
    t_exit = L / v
    w = np.zeros_like(t)
    for k in range(1, n_modes + 1):
        om, Om = _omega_lateral(k), k * math.pi * v / L
        amp = 2 * FORCE / (MASS * L) / (om**2 - Om**2)
        tt = np.minimum(t, t_exit)
        q = amp * (np.sin(Om * tt) - Om / om * np.sin(om * tt))
        qd = amp * Om * (np.cos(Om * tt) - np.cos(om * tt))
        tau = np.maximum(t - t_exit, 0.0)
        q = np.where(t <= t_exit, q, q * np.cos(om * tau) + qd / om * np.sin(om * tau))
        w += math.sin(k * math.pi / 2) * q
    return w


@pytest.mark.parametrize("alpha", [0.3, 0.5, 1.88])
def test_lateral_moving_force_matches_fryba_series(alpha):
    """Mid-span lateral deflection of a span crossed by a constant lateral force."""
    n = 6
    ps = beam_parameter_set(L, MASS, E, I_V, transverse=TRANSVERSE)
    model = build_moving_force_model(ps, FORCE, n_modes=n, family="lateral")
    assert model.beam.mode_family == ("lateral",) * n
    np.testing.assert_allclose(model.beam.omega, [_omega_lateral(k) for k in range(1, n + 1)],
                               rtol=1e-14)
    f1 = _omega_lateral(1) / (2 * math.pi)
    v = alpha * 2 * f1 * L
    dt = 2e-5
    res = simulate(model, v, distance=1.6 * L, start_position=0.0, dt=dt)
    t = res.t
    assert res.span_midspan_deflection is None  # no vertical modes
    sim = -res.span_midspan_lateral[0]  # the force pushes toward -y
    ref = fryba_midspan(t, v, n)
    scale = np.abs(ref).max()
    assert np.abs(sim - ref).max() < 1e-3 * scale
    # the peak (free vibration after exit included) against the series' peak
    tt = np.linspace(0, 1.6 * L / v + 3.0 / f1, 200001)
    assert res.span_peak_lateral[0] == pytest.approx(np.abs(fryba_midspan(tt, v, n)).max(),
                                                     rel=1e-3)
    # and Fryba's tabulated dynamic amplification (same problem, vertical): many modes
    daf = {0.3: 1.4105, 0.5: 1.7054}.get(alpha)
    if daf is not None:
        static = FORCE * L**3 / (48 * E * I_L)
        assert res.span_peak_lateral[0] / static == pytest.approx(daf, rel=0.01)


def test_static_torsion_under_an_eccentric_load():
    """Fork-supported span, a force F spread over l at mid-span, e off the shear centre.

    Twist: the torque T = F e is carried half to each fork, GJ theta' = T/2 outside the
    load, so theta(L/2) = T (L - l/2) / (4 G J).  Deflection of the uniformly spread
    load: F (8 L^3 - 4 L l^2 + l^3) / (384 E I).
    """
    n, ecc, force = 61, 1.2, 2.0e5
    ps = beam_parameter_set(L, MASS, E, I_V, transverse=TRANSVERSE).updated(
        {"magnets.length": 5.0, "vehicle.frame_half_spacing": 5.0})
    model = build_eccentric_load_model(ps, force, ecc, n_modes=n)
    x, u = static_equilibrium(model, 0.5 * L)
    y = dict(zip(model.output_names,
                 np.asarray(model.function("outputs")(x, u, model.parameter_values)).ravel()))
    lm = 5.0
    twist = force * ecc * (L - 0.5 * lm) / (4 * G * J)
    sag = force * (8 * L**3 - 4 * L * lm**2 + lm**3) / (384 * E * I_V)
    assert -y["twist_midspan_slot0"] == pytest.approx(twist, rel=1e-4)
    assert -y["deflection_midspan_slot0"] == pytest.approx(sag, rel=1e-4)
    # the point-torque limit T L / (4 G J) is approached as l -> 0
    assert twist < force * ecc * L / (4 * G * J)


def test_torsion_frequencies_are_st_venant():
    """omega_k = (k pi / L) sqrt(G J / I_t): linear in k (no warping stiffness)."""
    model = build_capsule_model("kisilowski2020")
    beam = model.beam
    ps = model.parameter_set
    om = beam.omega[beam.columns("torsion")]
    c = math.sqrt(ps["guideway.shear_modulus"] * ps["guideway.torsion_constant"]
                  / ps["guideway.torsional_inertia"])
    np.testing.assert_allclose(om, [k * math.pi / ps["guideway.span_length"] * c
                                    for k in (1, 2, 3)], rtol=1e-14)
    # the default step respects the stiffest mode of any family
    from hldesign.simulation.schedule import build_schedule
    from hldesign.simulation.stability import spectral_radius

    u = build_schedule(model, kmh(2000), 1e-12, 1, 100.0).u_start[:, 0]
    assert spectral_radius(model, model.parameter_values, u) >= beam.omega.max()


UNDAMPED = {"primary.vertical_damping": 0.0, "primary.lateral_damping": 0.0,
            "secondary.vertical_damping": 0.0, "secondary.lateral_damping": 0.0,
            "guideway.damping_ratio": 0.0}


@pytest.fixture(scope="module")
def capsule3d():
    return build_capsule_model("kisilowski2020")


def test_default_flexible_guideway_is_three_dimensional(capsule3d):
    assert capsule3d.beam.families == ("vertical", "lateral", "torsion")
    assert capsule3d.options["transverse_modes_per_span"] == 3
    rigid = build_capsule_model("kisilowski2020", transverse_modes_per_span=0)
    assert rigid.beam.families == ("vertical",)
    # the same shape-function inputs serve every family: no new inputs
    assert rigid.input_names == capsule3d.input_names
    lateral = build_capsule_model("kisilowski2020", layout="lateral")
    assert lateral.beam.families == ("lateral",)
    vertical = build_capsule_model("kisilowski2020", layout="vertical")
    assert vertical.beam.families == ("vertical",)


def test_undamped_capsule_on_3d_guideway_conserves_energy(capsule3d):
    """At rest, released with a roll and a lateral frame offset: every family moves,
    kinetic + stored energy stays constant (RK4 with a small step)."""
    m = capsule3d
    x0 = np.zeros(m.nx)
    x0[m.state_names.index("carbody_roll")] = 1e-3
    x0[m.state_names.index("frame_lateral_front")] = 1e-3
    x0[m.state_names.index("frame_roll_rear")] = 2e-3
    res = simulate(m, 0.0, duration=0.5, start_position=12.5, dt=5e-5, parameters=UNDAMPED,
                   x0=x0)
    e = res["energy"]
    assert np.ptp(res.span_midspan_twist) > 1e-7  # the spans really twist
    assert np.ptp(res.span_midspan_lateral) > 1e-7  # and bend laterally
    assert np.max(np.abs(e - e[0])) < 1e-7 * np.abs(e).max()


def test_symmetric_vertical_excitation_excites_no_transverse_motion(capsule3d):
    irr = TrackIrregularity(vertical=SineProfile(0.002, 37.0))
    res = simulate(capsule3d, kmh(2000), irr, distance=120.0)
    scale = np.abs(res["gap_vertical_front_left"]).max()
    assert scale > 1e-4
    for name in ("gap_lateral_front_left", "gap_lateral_rear_right", "disp_carbody_roll",
                 "disp_frame_roll_front"):
        assert np.abs(res[name]).max() < 1e-12 * scale, name
    assert np.abs(res.span_midspan_twist).max() < 1e-12 * scale
    assert np.abs(res.span_midspan_lateral).max() < 1e-12 * scale
    assert res.span_peak_twist.max() < 1e-12 * scale
    assert res.span_peak_deflection.max() > 1e-4
    np.testing.assert_allclose(res["gap_vertical_front_left"], res["gap_vertical_front_right"],
                               rtol=0, atol=1e-14 * scale)


def test_lateral_excitation_bends_and_twists_the_spans(capsule3d):
    """Guidance forces at h_g below the shear centre: lateral bending and a twist of
    sign -h_g * (lateral load); the rigid-lateral model has neither."""
    irr = TrackIrregularity(lateral=SineProfile(0.001, 45.0))
    res = simulate(capsule3d, kmh(1000), irr, distance=100.0)
    v, th = res.span_midspan_lateral, res.span_midspan_twist
    assert np.abs(v).max() > 1e-7 and np.abs(th).max() > 1e-9
    np.testing.assert_allclose(res.span_peak_lateral, np.abs(v).max(axis=1), rtol=0.05)
    # a lateral load at h_g < 0 below the shear centre: twist theta ~ -h_g * v / ... has the
    # sign of the lateral deflection times -h_g (> 0 here) on the loaded span
    j = int(np.argmax(np.abs(v[1])))
    assert np.sign(th[1, j]) == np.sign(v[1, j])
    rigid = build_capsule_model("kisilowski2020", transverse_modes_per_span=0)
    res0 = simulate(rigid, kmh(1000), irr, distance=100.0)
    assert res0.span_midspan_twist is None and res0.span_peak_lateral is None
    assert np.abs(res["gap_lateral_front_left"] - res0["gap_lateral_front_left"]).max() > 0


def test_fused_kernel_equals_schedule_path_on_3d_guideway(capsule3d, monkeypatch):
    from hldesign.simulation import crossing
    from hldesign.simulation.compiled import have_compiler

    if have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    irr = TrackIrregularity(vertical=SineProfile(0.002, 41.0), lateral=SineProfile(0.0007, 53.0))
    kw = dict(distance=80.0, start_position=3.0)
    fused = simulate(capsule3d, kmh(2000), irr, **kw)
    with monkeypatch.context() as mp:
        mp.setattr(crossing, "plan_for", lambda *a, **k: None)
        plain = simulate(capsule3d, kmh(2000), irr, **kw)
    assert set(fused.channels) == set(plain.channels)
    for name in plain.channels:
        a, b = fused[name], plain[name]
        assert np.max(np.abs(a - b)) <= 1e-12 * max(np.max(np.abs(b)), 1e-300), name
    for field in ("span_midspan_deflection", "span_peak_deflection", "span_midspan_lateral",
                  "span_peak_lateral", "span_midspan_twist", "span_peak_twist"):
        a, b = getattr(fused, field), getattr(plain, field)
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), field


def test_transverse_parameters_are_validated():
    ps = load_parameter_set("kisilowski2020")
    with pytest.raises(ParameterError, match="shear_modulus"):
        ps.updated({"guideway.shear_modulus": -1.0})
    raw = ps.to_dict()
    del raw["guideway"]["torsion_constant"]
    from hldesign.parameters import ParameterSet

    with pytest.raises(ParameterError, match="torsion_constant"):
        ParameterSet.from_dict(raw)
    assert ps.updated({"guideway.guidance_height": 0.3})["guideway.guidance_height"] == 0.3
    with pytest.raises(ParameterError, match="guidance_height"):
        ps.updated({"guideway.guidance_height": 50.0})
    seed001 = load_parameter_set("krri2021_full")
    with pytest.raises(ParameterError, match="transverse"):
        build_capsule_model(seed001, guideway="rigid", transverse_modes_per_span=-1)


def test_peaks_record_keeps_the_transverse_span_peaks(capsule3d, tmp_path):
    irr = TrackIrregularity(vertical=SineProfile(0.002, 41.0), lateral=SineProfile(0.0007, 53.0))
    full = simulate(capsule3d, kmh(2000), irr, distance=80.0)
    peaks = simulate(capsule3d, kmh(2000), irr, distance=80.0, record="peaks", chunk_steps=97)
    for field in ("span_peak_deflection", "span_peak_lateral", "span_peak_twist"):
        np.testing.assert_allclose(getattr(peaks, field), getattr(full, field), rtol=1e-12,
                                   atol=0)
    from hldesign.simulation import SimulationResult

    back = SimulationResult.load(full.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.span_midspan_twist, full.span_midspan_twist)
    np.testing.assert_array_equal(back.span_peak_lateral, full.span_peak_lateral)


@pytest.mark.parametrize("name", ["guideway.torsion_constant", "guideway.guidance_height",
                                  "guideway.lateral_second_moment_of_area"])
def test_sensitivity_to_transverse_parameters_matches_finite_differences(capsule3d, name):
    """AD through the whole run (mapaccum) against central differences."""
    import casadi as ca

    from hldesign.simulation.trajectory import trajectory_function

    irr = TrackIrregularity(lateral=SineProfile(0.0005, 55.0))
    traj = trajectory_function(capsule3d, kmh(1000), irr, dt=2e-4, distance=30.0,
                               outputs=["gap_lateral_rear_left", "gap_vertical_front_left"])
    p = ca.MX.sym("p", capsule3d.p.numel())
    Y = traj.function(p)
    J = ca.sumsqr(Y[0, :]) + 10.0 * ca.sumsqr(Y[1, :])
    f = ca.Function("f", [p], [J, ca.gradient(J, p)])
    p0 = capsule3d.parameter_values
    i = capsule3d.parameter_index(name)
    grad = float(f(p0)[1][i])
    h = 1e-4 * abs(p0[i])
    up, dn = p0.copy(), p0.copy()
    up[i] += h
    dn[i] -= h
    fd = (float(f(up)[0]) - float(f(dn)[0])) / (2 * h)
    assert abs(grad) > 0
    assert grad == pytest.approx(fd, rel=1e-5)
