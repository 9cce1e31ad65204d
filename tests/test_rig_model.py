"""The one rig model (hldesign.model.rig, .rig_loop) composed from the shared components.

References: analytic modes and statics, the hand-written loop the rig was simulated
with before (numpy, scipy ``expm``), RK4 convergence, central finite differences.
"""

import json

import casadi as ca
import numpy as np
import pytest
import scipy.linalg as sl
from _shared import LOGS

from hldesign.errors import ParameterError
from hldesign.model.components.base import Component
from hldesign.model.components.friction import SecondaryFriction
from hldesign.model.rig import CHANNELS, build_rig_model
from hldesign.model.rig_loop import EXACT_NORM_LIMIT, affine_loop, expm_taylor, tick_function
from hldesign.model.system import SystemBuilder
from hldesign.rig.hil import OUTPUTS, simulate_hil
from hldesign.rig.logs import read_rig_log
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters

EXAMPLES = ["example_vertical_1", "example_vertical_2_delayed", "example_lateral_1",
            "example_lateral_2_delayed"]


def _truth(direction):
    t = json.loads((LOGS / "truth.json").read_text())[direction]
    return RigParameters(**{k: v for k, v in t.items() if k in CANONICAL_NAMES})


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
def test_plant_is_car_body_and_secondary_on_platform_servos(direction):
    """Named parts, and the plant's poles: bounce sqrt(2k/m), pitch/yaw sqrt(2 k a^2 / I)
    (platforms held) and the platform servo poles omega (-zeta +- i sqrt(1 - zeta^2))."""
    p = RigParameters.design(direction, c_secondary=1e-9)
    rig = build_rig_model(p, direction)
    rot = "pitch" if direction == "vertical" else "yaw"
    assert rig.plant.state_names[:4] == [f"carbody_{direction}", f"carbody_{rot}",
                                         f"carbody_{direction}_rate", f"carbody_{rot}_rate"]
    assert rig.controller.state_names == ["bogie_front", "bogie_rear", "bogie_front_rate",
                                          "bogie_rear_rate"]
    assert set(CHANNELS) <= set(rig.plant.outputs)
    assert rig.command_inputs == ["platform_command_front", "platform_command_rear"]
    assert rig.controller.input_names == [f"irr_{direction}_front", f"irr_{direction}_rear",
                                          "force_measured_front", "force_measured_rear"]
    assert set(CANONICAL_NAMES) <= set(rig.parameter_names)
    A = ca.Function("A", [rig.p], [ca.jacobian(rig.plant.xdot, rig.plant.x)])
    ev = np.linalg.eigvals(np.array(A(rig.parameter_values)))
    k, m, a, inertia = p.k_secondary, p.m_carbody, p.unit_offset, p.inertia
    w, z = p.platform_omega, p.platform_zeta
    expect = [np.sqrt(2 * k / m), np.sqrt(2 * k * a * a / inertia)]
    for we in expect:
        assert np.min(np.abs(ev - 1j * we)) < 1e-6 * we
    servo = w * (-z + 1j * np.sqrt(1 - z * z))
    assert np.min(np.abs(ev - servo)) < 1e-6 * w


def test_builder_rate_through_a_prescribed_state_and_force_on_it():
    """d/dt (zp - zc) = vp - vc when the platform zp is an extra state with zp' = vp;
    the reaction on zp of a spring k (zp - zc) is -k (zp - zc); an unset rhs is refused."""
    b = SystemBuilder("t")
    zc, vc = b.dof("zc", 2.0)
    zp, vp = b.extra_state("zp"), b.extra_state("vp")
    with pytest.raises(ValueError, match="zp"):
        b.rate(zp - zc)
    b.set_extra_rhs("zp", vp)
    d = zp - zc
    assert float(ca.evalf(ca.substitute(b.rate(d) - (vp - vc), ca.vertcat(vp, vc),
                                        ca.DM([0.3, -0.7])))) == 0.0
    f, _ = b.spring_damper(d, 5.0, 0.0)
    r = ca.Function("r", [zc, zp], [b.force_on(zp), b.generalised_forces()[0]])
    on_p, on_c = (float(v) for v in r(0.1, 0.4))
    assert on_p == pytest.approx(-5.0 * 0.3) and on_c == pytest.approx(5.0 * 0.3)


@pytest.mark.parametrize("direction", ["vertical", "lateral"])
def test_rig_model_from_the_parameter_set_is_the_design_rig(direction):
    """``krri2021_reduced`` (seed 001 Table 1 reduced scale) gives the design values."""
    a = build_rig_model("krri2021_reduced", direction)
    b = build_rig_model(RigParameters.design(direction), direction)
    assert a.parameter_names == b.parameter_names
    np.testing.assert_allclose(a.parameter_values, b.parameter_values, rtol=1e-12)


def _handwritten_loop(p: RigParameters, zg1, zg2):
    """The loop as rig/hil.py wrote it out before the rig model (numpy, scipy expm).

    Plant (8 states: platforms, car body) exact over the period by ``expm`` of the
    augmented matrix; virtual bogies by the classical RK4 polynomial map.
    """
    dt, w, z = p.controller_period, p.platform_omega, p.platform_zeta
    mc, mb, ks, cs, kp, g = (p.m_carbody, p.m_bogie, p.k_secondary, p.c_secondary,
                             p.k_primary, p.loadcell_gain)
    a, inertia = p.unit_offset, p.inertia
    A, B, Cf = np.zeros((8, 8)), np.zeros((8, 2)), np.zeros((2, 8))
    A[0, 2] = A[1, 3] = A[4, 6] = A[5, 7] = 1
    for i, x in enumerate((a, -a)):
        A[2 + i, i], A[2 + i, 2 + i], B[2 + i, i] = -w * w, -2 * z * w, w * w
        Cf[i, [4, 5, i, 6, 7, 2 + i]] = [ks, ks * x, -ks, cs, cs * x, -cs]
    A[6] = -(Cf[0] + Cf[1]) / mc
    A[7] = -(a * Cf[0] - a * Cf[1]) / inertia
    M = np.zeros((10, 10))
    M[:8, :8], M[:8, 8:] = A * dt, B * dt
    E = sl.expm(M)
    Ad, Bd = E[:8, :8], E[:8, 8:]
    s, zv, vv = np.zeros(8), np.zeros(2), np.zeros(2)
    out = np.empty((len(zg1), 5))
    for k in range(len(zg1)):
        f_meas = g * (Cf @ s)
        for i, road in enumerate((zg1[k], zg2[k])):
            def rhs(zz, v, force=f_meas[i], road=road):
                return v, (force - kp * (zz - road)) / mb

            k1 = rhs(zv[i], vv[i])
            k2 = rhs(zv[i] + dt / 2 * k1[0], vv[i] + dt / 2 * k1[1])
            k3 = rhs(zv[i] + dt / 2 * k2[0], vv[i] + dt / 2 * k2[1])
            k4 = rhs(zv[i] + dt * k3[0], vv[i] + dt * k3[1])
            zv[i] += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            vv[i] += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        s = Ad @ s + Bd @ zv
        out[k] = [s[0], s[1], *(g * (Cf @ s)), A[6] @ s]
    return {c: out[:, j] for j, c in enumerate(OUTPUTS)}


@pytest.mark.parametrize("name", EXAMPLES)
def test_rig_model_agrees_with_the_handwritten_plant_on_example_logs(name):
    """Truth parameters and commanded irregularity of each example log (10 s):
    the component-built loop equals the hand-written one to rounding."""
    log = read_rig_log(LOGS / f"{name}.csv")
    p = _truth(log.direction)
    ref = _handwritten_loop(p, log.zg1, log.zg2)
    y = simulate_hil(p, log.t, log.zg1, log.zg2)
    for c in OUTPUTS:
        err = np.abs(y[c] - ref[c]).max() / np.abs(ref[c]).max()
        assert err < 1e-9, (c, err)


def test_lateral_model_gives_the_same_loop_as_the_vertical_one():
    """Sway + yaw on the lateral secondary obey the equations of bounce + pitch."""
    p = RigParameters.design("lateral", c_secondary=30.0, loadcell_gain=1.1)
    rng = np.random.default_rng(0)
    U = 1e-4 * rng.standard_normal((2, 300))
    ys = []
    for d in ("vertical", "lateral"):
        rig = build_rig_model(p, d)
        Phi, Gam, Gn, _, _, C, _, _ = (np.array(m) for m in affine_loop(rig)(
            rig.parameter_vector()))
        x, Y = np.zeros(Phi.shape[0]), []
        for k in range(U.shape[1]):
            x = Phi @ x + Gam @ U[:, k]
            Y.append(C @ x)
        ys.append(np.array(Y))
    np.testing.assert_allclose(ys[1], ys[0], rtol=0, atol=1e-12 * np.abs(ys[0]).max())


def test_rk4_plant_converges_to_the_exact_loop():
    """RK4 sub-steps: fourth-order convergence to the zero-order-hold exponential."""
    p = RigParameters.design("vertical", c_secondary=200.0)
    rig = build_rig_model(p)
    n = 500
    t = np.arange(n) * p.controller_period
    U = np.vstack([1e-4 * np.sin(2 * np.pi * 3.1 * t), 6e-5 * np.sin(2 * np.pi * 5.3 * t)])
    pv = rig.parameter_vector()
    x0 = np.zeros(rig.plant.nx + rig.controller.nx)
    runs = {}
    for method, sub in (("exact", 1), ("rk4", 5), ("rk4", 10)):
        acc = tick_function(rig, method, sub).mapaccum("run", n, [0], [0])
        runs[method, sub] = np.array(acc(x0, U, np.zeros((2, n)), np.zeros((1, n)), pv)[1])
    ex = runs["exact", 1]
    e5 = np.abs(runs["rk4", 5] - ex).max()
    e10 = np.abs(runs["rk4", 10] - ex).max()
    assert 12 < e5 / e10 < 20  # 2^4 = 16
    assert e10 < 1e-7 * np.abs(ex).max()


class ParallelActuator(Component):
    """A force actuator in parallel with each secondary unit (or the front one only):
    constant force ``actuator_force`` [N] pushing the car body away from the platform."""

    def __init__(self, frames=("front", "rear")):
        self.frames = frames

    def add_elements(self, ctx):
        car, platforms = ctx.port("carbody"), ctx.port("frames")
        force = ctx.P("actuator_force")
        for fname, x_off in ctx.frames:
            if fname in self.frames:
                d = platforms.vertical_at(fname, 0.0) - car.vertical_at(x_off, 0.0)
                ctx.builder.constant_force(d, force)


@pytest.mark.parametrize("frames", [("front", "rear"), ("front",)])
def test_an_added_actuator_component_reaches_the_hil_simulation(frames):
    """A component added to the rig model moves the simulated rig, no new rig code.

    Statics with the platforms at rest (the load cell reads the unit, spring plus
    actuator, which is zero at rest, so the virtual bogies stay at zg = 0): both
    units -> the car body rises ``F / k``; the front unit only -> its point rises
    ``F / k`` and the rear one stays, so ``z = F / 2k``, pitch ``-F / (2 k a)``
    (positive pitch lowers the front).  The slowest loop modes (virtual bogies,
    ~3 Hz, damping ratio ~0.05) decay by e^-1 in ~1.2 s: 25 s settle to < 1e-7.
    """
    F = 2.0
    p = RigParameters.design("vertical", c_secondary=300.0, loadcell_gain=1.2)
    n = 25000
    t = np.arange(n) * p.controller_period
    zero = np.zeros(n)
    y = simulate_hil(p, t, zero, zero, components=[ParallelActuator(frames)],
                     extra_parameters={"actuator_force": F},
                     outputs=["disp_carbody_vertical", "disp_carbody_pitch"])
    k, a = p.k_secondary, p.unit_offset
    if len(frames) == 2:
        z_exp, th_exp = F / k, 0.0
    else:
        z_exp, th_exp = F / (2 * k), -F / (2 * k * a)
    assert y["disp_carbody_vertical"][-1] == pytest.approx(z_exp, rel=1e-6)
    assert abs(y["disp_carbody_pitch"][-1] - th_exp) < 1e-6 * F / (k * a)
    for c in ("zb1", "zb2"):
        assert abs(y[c][-1]) < 1e-6 * F / k
    for c in ("F1", "F2"):
        assert abs(y[c][-1]) < 1e-6 * F
    # while it settles the car body moved: the loop saw the actuator
    assert np.abs(y["ac"]).max() > 0.1 * F / p.m_carbody


class StiffLink(Component):
    """A very stiff spring between the front platform and the car body."""

    def add_elements(self, ctx):
        car, platforms = ctx.port("carbody"), ctx.port("frames")
        d = platforms.vertical_at("front", 0.0) - car.vertical_at(ctx.frames[0][1], 0.0)
        ctx.builder.spring_damper(d, ctx.P("link_stiffness"), 0.0)


def test_exact_step_is_accurate_up_to_its_limit_and_refused_beyond():
    """The 14-term Taylor series agrees with scipy expm for an oscillator with
    omega dt = EXACT_NORM_LIMIT; a plant stiffer than that is refused."""
    w = EXACT_NORM_LIMIT
    M = np.array([[0.0, 1.0, 0.0], [-w * w, -0.1 * w, w * w], [0.0, 0.0, 0.0]])
    E = np.array(ca.evalf(expm_taylor(ca.DM(M))))
    assert np.abs(E - sl.expm(M)).max() < 1e-13 * np.abs(sl.expm(M)).max()
    p = RigParameters.design("vertical")
    t = np.arange(10) * p.controller_period
    with pytest.raises(ParameterError, match="too stiff"):
        simulate_hil(p, t, 0 * t, 0 * t, components=[StiffLink()],
                     extra_parameters={"link_stiffness": 1e9})
    with pytest.raises(ParameterError, match="too stiff"):  # a 500 Hz platform at 1 kHz
        simulate_hil(p.replace(platform_omega=2 * np.pi * 500), t, 0 * t, 0 * t)


def test_friction_component_small_velocity_limit_is_viscous():
    """Smooth Coulomb friction ``F_c tanh(v / v_s)`` with ``|v| << v_s`` is a damper
    ``F_c / v_s``: the (non-affine, RK4) rig with friction matches the exact linear rig
    with ``c + F_c / v_s`` to ``(v / v_s)^2`` and the RK4 error."""
    fc, vs = 20.0, 1.0
    p = RigParameters.design("vertical", c_secondary=100.0)
    n = 1500
    t = np.arange(n) * p.controller_period
    zg = 5e-5 * np.sin(2 * np.pi * 3.1 * t) * np.minimum(t / 0.3, 1)
    y = simulate_hil(p, t, zg, 0.5 * zg, components=[SecondaryFriction()],
                     extra_parameters={"secondary_friction": fc,
                                       "secondary_friction_velocity": vs}, substeps=10)
    ref = simulate_hil(p.replace(c_secondary=p.c_secondary + fc / vs), t, zg, 0.5 * zg)
    for c in OUTPUTS:
        err = np.abs(y[c] - ref[c]).max() / np.abs(ref[c]).max()
        assert err < 1e-6, (c, err)


def _sim_function(rig, n, method="exact", substeps=10):
    acc = tick_function(rig, method, substeps).mapaccum("run", n, [0], [0])
    p = ca.MX.sym("p", rig.p.numel())
    U = ca.MX.sym("U", 2, n)
    nw = len(rig.exogenous_inputs)
    _, Y = acc(ca.MX.zeros(rig.plant.nx + rig.controller.nx), U, ca.MX.zeros(2, n),
               ca.MX.zeros(nw, n), p)
    return p, U, Y


@pytest.mark.parametrize("friction", [False, True])
def test_ad_sensitivity_of_outputs_to_damping_and_stiffness_vs_central_fd(friction):
    """d(outputs)/d(c_secondary, k_secondary) by CasADi AD through the loop (exact
    exponential, or RK4 with friction) against central differences."""
    p = RigParameters.design("vertical", c_secondary=150.0)
    extra = [SecondaryFriction()] if friction else []
    rig = build_rig_model(p, extra_components=extra,
                          extra_parameters={"secondary_friction": 0.5,
                                            "secondary_friction_velocity": 2e-3}
                          if friction else None)
    n = 400
    t = np.arange(n) * p.controller_period
    U = np.vstack([1e-4 * np.sin(2 * np.pi * 3.1 * t), 6e-5 * np.sin(2 * np.pi * 4.7 * t)])
    ps, Us, Y = _sim_function(rig, n, "rk4" if friction else "exact")
    sel = Y[[CHANNELS.index("F1"), CHANNELS.index("ac")], :]
    f = ca.Function("f", [ps, Us], [ca.vec(sel)])
    jac = ca.Function("J", [ps, Us], [ca.jacobian(ca.vec(sel), ps)])
    pv = rig.parameter_vector()
    J = np.array(jac(pv, U))
    for name in ("c_secondary", "k_secondary"):
        i = rig.parameter_names.index(name)
        h = 1e-4 * pv[i]
        e = np.zeros_like(pv)
        e[i] = h
        fd = (np.array(f(pv + e, U)) - np.array(f(pv - e, U))).ravel() / (2 * h)
        scale = np.abs(fd).max()
        assert scale > 0
        assert np.abs(J[:, i] - fd).max() < 1e-6 * scale, name


def _continuous_loop(p: RigParameters, U, h):
    """The loop with an infinitely fast controller: the virtual bogies integrated
    together with the plant from the instantaneous load-cell force, zg held over each
    sample of length ``h``; exact (``expm``) over each sample, readings at its end."""
    rig = build_rig_model(p)
    pl, ct = rig.plant, rig.controller
    cmd = {f"platform_command_{f}": ct.x[ct.state_names.index(f"bogie_{f}")]
           for f in ("front", "rear")}
    up = ca.vertcat(*[cmd.get(n, 0) for n in pl.input_names])
    zg = ca.SX.sym("zg", 2)
    forces = {"force_measured_front": pl.outputs["F1"], "force_measured_rear": pl.outputs["F2"],
              "irr_vertical_front": zg[0], "irr_vertical_rear": zg[1]}
    uc = ca.vertcat(*[forces[n] for n in ct.input_names])
    x = ca.vertcat(pl.x, ct.x)
    xdot = ca.substitute(ca.vertcat(pl.xdot, ca.substitute(ct.xdot, ct.u, uc)), pl.u, up)
    y = ca.substitute(ca.vertcat(*[pl.outputs[c] for c in CHANNELS]), pl.u, up)
    mats = ca.Function("m", [rig.p], [ca.jacobian(xdot, x), ca.jacobian(xdot, zg),
                                      ca.jacobian(y, x)])
    A, B, C = (np.array(m) for m in mats(rig.parameter_vector()))
    nx = A.shape[0]
    M = np.zeros((nx + 2, nx + 2))
    M[:nx, :nx], M[:nx, nx:] = A * h, B * h
    E = sl.expm(M)
    s, out = np.zeros(nx), []
    for k in range(U.shape[1]):
        s = E[:nx, :nx] @ s + E[:nx, nx:] @ U[:, k]
        out.append(C @ s)
    return np.array(out)


def test_faster_controller_converges_to_the_continuous_loop():
    """``decimation`` controller ticks per sample: the error against the continuous
    loop is first order in the tick (the force read at the start of each tick is
    held over it): it halves when the ticks double (ratios -> 2 from above)."""
    h, n = 2e-3, 1000
    t = np.arange(n) * h
    U = np.vstack([1e-4 * np.sin(2 * np.pi * 3.1 * t), 6e-5 * np.sin(2 * np.pi * 5.3 * t)])
    base = RigParameters.design("vertical", c_secondary=200.0)
    ref = _continuous_loop(base, U, h)
    err = []
    for D in (4, 8, 16, 32):
        y = simulate_hil(base.replace(controller_period=h / D), t, U[0], U[1], decimation=D)
        Y = np.column_stack([y[c] for c in CHANNELS])
        err.append(np.abs(Y - ref).max(axis=0) / np.abs(ref).max(axis=0))
    err = np.array(err)
    ratio = err[:-1] / err[1:]
    assert np.all((ratio > 1.95) & (ratio < 2.3)), ratio
    assert np.all(np.abs(ratio[-1] - 2) < np.abs(ratio[0] - 2)), ratio
