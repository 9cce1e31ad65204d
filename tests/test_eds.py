"""SC-EDS primary (magnets="eds") against independent references.

* linearised static stiffness of the model at 1000 km/h = seed 001 Table 1 k_lev, k_gud;
* steady lift of the model's circuit ODE at v -> infinity and v << v_c vs the closed form
  F_inf v^2 / (v^2 + v_c^2), drag = lift v_c / v;
* eigenvalues of the linearised model = roots of m s^2 + K(s) of the analytic circuit
  transfer function, and the sign of the damping (negative above v_c);
* energy balance: vehicle energy + magnetic energy + weight potential + ohmic loss - drag
  work stays constant;
* lift-off: below it the landing wheels carry the static load.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import cumulative_simpson

from hldesign.model import build_capsule_model
from hldesign.model.eds import (
    WHEEL_SMOOTHING,
    eds_dynamic_stiffness,
    eds_equivalent_damping,
    eds_liftoff_speed,
    reference_inputs,
    set_run_speed,
    speed_factor,
)
from hldesign.parameters import load_parameter_set
from hldesign.simulation import simulate

V1000 = 1000 / 3.6


def _model(layout="vertical", name="krri2021_full", overrides=None):
    ps = load_parameter_set(name, overrides)
    return build_capsule_model(ps, layout=layout, guideway="rigid", magnets="eds"), ps


def _static_load(ps):
    return ps["environment.gravity"] * (0.5 * ps["vehicle.carbody_mass"]
                                        + ps["vehicle.frame_mass"])


def _constants(ps):
    F0 = _static_load(ps)
    v_c = ps["eds.characteristic_speed"]
    F_c = F0 / speed_factor(ps["eds.design_speed"], v_c)
    k = ps["primary.vertical_stiffness"] / (2 * F0)
    return F0, F_c, k, v_c


def _jacobian(m, p, x=None):
    f = ca.Function("A", [m.x, m.u, m.p], [ca.jacobian(m.xdot, m.x)])
    x = np.zeros(m.nx) if x is None else x
    return np.array(f(x, reference_inputs(m, p), p))


def _static_primary_stiffness(m, p, coord, secondary):
    """-dF/dz of the front primary with the circuit states in steady state (from the model)."""
    A = _jacobian(m, p)
    names = m.state_names
    iz = names.index(coord)
    ia = names.index(coord + "_rate")
    ic = [i for i, n in enumerate(names) if n.startswith("eds_") and n.endswith("_front")]
    dJ = -np.linalg.solve(A[np.ix_(ic, ic)], A[ic, iz])
    accel = A[ia, iz] + A[ia, ic] @ dJ
    return -m.parameter_set["vehicle.frame_mass"] * accel - secondary


@pytest.mark.parametrize("layout, coord, stiff, sec", [
    ("vertical", "frame_vertical_front", "primary.vertical_stiffness",
     "secondary.vertical_stiffness"),
    ("lateral", "frame_lateral_front", "primary.lateral_stiffness",
     "secondary.lateral_stiffness")])
def test_linearised_stiffness_at_1000_kmh_is_table1(layout, coord, stiff, sec):
    m, ps = _model(layout)
    p = set_run_speed(m, m.parameter_values, V1000)
    k = _static_primary_stiffness(m, p, coord, ps[sec])
    table1 = {"primary.vertical_stiffness": 534000.0, "primary.lateral_stiffness": 518400.0}
    assert k == pytest.approx(table1[stiff], rel=1e-9)


def test_reduced_scale_set_is_the_similarity_scaled_eds():
    m, ps = _model("vertical", "krri2021_reduced")
    v = ps["eds.design_speed"]
    assert v == pytest.approx(V1000 * math.sqrt(0.1), rel=1e-12)
    k = _static_primary_stiffness(m, set_run_speed(m, m.parameter_values, v),
                                  "frame_vertical_front", ps["secondary.vertical_stiffness"])
    assert k == pytest.approx(5340.0, rel=1e-9)


def _steady_force(m, p, gap_offset):
    """Steady magnet force and drag of the front set with its air gap opened by ``gap_offset``.

    The circuit states are solved from the model's own rhs (linear in them).
    """
    rhs, out = m.function("rhs"), m.function("outputs")
    names = m.state_names
    ic = [i for i, n in enumerate(names) if n.startswith("eds_lift") and n.endswith("_front")]
    x = np.zeros(m.nx)
    u = reference_inputs(m, p)  # the speed input at run.speed
    y0 = np.array(out(x, u, p)).ravel()
    on = m.output_names
    u_eq = y0[on.index("airgap_vertical_front")] - m.parameter_set["magnets.nominal_vertical_gap"]
    x[names.index("frame_vertical_front")] = gap_offset - u_eq  # rigid track: u = u_eq + z_f
    b = np.array(rhs(x, u, p)).ravel()[ic]
    A = _jacobian(m, p, x)[np.ix_(ic, ic)]
    x[ic] += -np.linalg.solve(A, b)
    assert np.abs(np.array(rhs(x, u, p)).ravel()[ic]).max() < 1e-9
    y = np.array(out(x, u, p)).ravel()
    airgap = y[on.index("airgap_vertical_front")]
    force = y[on.index("force_vertical_front")] - y[on.index("force_wheel_front")]
    return airgap, force, y[on.index("drag_front")]


@pytest.mark.parametrize("gap_offset", [0.0, 0.01, -0.02])
def test_steady_lift_limits_and_drag_vs_closed_form(gap_offset):
    m, ps = _model()
    F0, F_c, k, v_c = _constants(ps)
    f_inf = F_c * math.exp(-2 * k * gap_offset)  # high-speed lift F_inf(delta)
    for v in (1e4 * v_c, 1e3 * v_c):  # v -> infinity: F -> F_inf, drag -> 0
        gap, F, D = _steady_force(m, set_run_speed(m, m.parameter_values, v), gap_offset)
        assert gap - ps["magnets.nominal_vertical_gap"] == pytest.approx(gap_offset, abs=1e-12)
        assert F == pytest.approx(f_inf, rel=2.0 / (v / v_c) ** 2)
        assert D == pytest.approx(F * v_c / v, rel=1e-9)
    for v in (1e-2 * v_c, 0.5 * v_c, 3.0 * v_c):  # low speed: F -> F_inf (v/v_c)^2
        _gap, F, D = _steady_force(m, set_run_speed(m, m.parameter_values, v), gap_offset)
        assert F == pytest.approx(f_inf * v**2 / (v**2 + v_c**2), rel=1e-9)
        assert D == pytest.approx(F * v_c / v, rel=1e-9)
    _gap, F, _D = _steady_force(m, set_run_speed(m, m.parameter_values, 1e-2 * v_c), gap_offset)
    assert F / (f_inf * 1e-4) == pytest.approx(1.0, abs=1.1e-4)


def _decoupled(overrides):
    """EDS model whose front bogie is examined with the car body held still (the Jacobian's
    block of the bogie and its circuit: one mass on K(s) + the secondary c_s s + k_s)."""
    return _model("vertical", overrides=overrides)


def _bogie_block(m, p):
    """Jacobian block of the front bogie's coordinate, rate and circuit states."""
    names = m.state_names
    idx = [names.index("frame_vertical_front"), names.index("frame_vertical_front_rate")]
    idx += [i for i, n in enumerate(names) if n.startswith("eds_") and n.endswith("_front")]
    return _jacobian(m, p)[np.ix_(idx, idx)]


@pytest.mark.parametrize("v_c, v", [(10.0, V1000), (10.0, 2 * V1000), (10.0, 30.0),
                                    (100.0, 50.0), (100.0, 90.0), (100.0, 150.0)])
def test_eigenvalues_and_damping_sign_vs_circuit_transfer_function(v_c, v):
    # a stiffer primary (larger k) keeps the equilibrium clear of the wheels at low speed
    m, ps = _decoupled({"eds.characteristic_speed": v_c,
                        "primary.vertical_stiffness": 5.34e7})
    p = set_run_speed(m, m.parameter_values, v)
    out = np.array(m.function("outputs")(np.zeros(m.nx), reference_inputs(m, p), p)).ravel()
    u_eq = out[m.output_names.index("airgap_vertical_front")] - ps["magnets.nominal_vertical_gap"]
    assert out[m.output_names.index("force_wheel_front")] < 1e-6 * _static_load(ps)
    F0, F_c, k, v_c = _constants(ps)
    w, wc = k * v, k * v_c
    mb = ps["vehicle.frame_mass"]
    g2 = math.exp(-2 * k * u_eq)
    # m s^2 ((s + wc)^2 + w^2) + F_c k g^2 [w^2/(w^2+wc^2) ((s+wc)^2+w^2) + s^2 + s wc + w^2]
    den = np.array([1.0, 2 * wc, wc**2 + w**2])
    c = F_c * k * g2
    ks, cs = ps["secondary.vertical_stiffness"], ps["secondary.vertical_damping"]
    poly = np.polyadd(np.polymul([mb, cs, ks], den),  # car body held still: + c_s s + k_s
                      c * np.polyadd(w**2 / (w**2 + wc**2) * den, [1.0, wc, w**2]))
    roots = np.roots(poly)
    ev = np.linalg.eigvals(_bogie_block(m, p))
    for r in roots:
        assert np.min(np.abs(ev - r)) <= 1e-7 * abs(r)
    # the mechanical root (the one near sqrt(K(0)/m)) and its damping sign
    K0 = eds_dynamic_stiffness(0.0, u_eq, v, F_c, k, v_c)
    assert K0 == pytest.approx(2 * k * F0, rel=1e-9)  # static stiffness 2 k F_z
    mech = roots[np.argmin(np.abs(np.abs(roots) - math.sqrt((K0 + ks) / mb)))]
    c_eq = eds_equivalent_damping(u_eq, v, F_c, k, v_c)
    assert np.sign(c_eq) == (1.0 if v < v_c else -1.0)
    assert np.sign(mech.real) == -np.sign(c_eq)
    # first-order perturbation: Re(lambda) = -c/(2m) (the circuit is fast: w, wc >> omega_n)
    assert mech.real == pytest.approx(-(c_eq + cs) / (2 * mb), rel=0.05)


def test_energy_balance_of_the_circuit_and_the_vehicle():
    m, ps = _model()
    F0, F_c, k, v_c = _constants(ps)
    v = 300 / 3.6
    x0 = np.zeros(m.nx)
    x0[m.state_names.index("frame_vertical_front")] = 0.02
    x0[m.state_names.index("carbody_vertical_rate")] = -0.1
    r = simulate(m, v, None, duration=1.5, dt=1e-4, x0=x0, keep_states=True, start_position=0.0)
    X = {n: r.states[i] for i, n in enumerate(r.state_names)}
    mc, Jp, mf = (ps["vehicle.carbody_mass"], ps["vehicle.carbody_pitch_inertia"],
                  ps["vehicle.frame_mass"])
    ks, xf = ps["secondary.vertical_stiffness"], ps["vehicle.frame_half_spacing"]
    e_mech = 0.5 * (mc * X["carbody_vertical_rate"] ** 2 + Jp * X["carbody_pitch_rate"] ** 2)
    w, wc = k * v, k * v_c
    total = np.zeros_like(r.t)
    supplied = np.zeros_like(r.t)
    for frame, x in (("front", xf), ("rear", -xf)):
        z = X[f"frame_vertical_{frame}"]
        e_mech += 0.5 * mf * X[f"frame_vertical_{frame}_rate"] ** 2
        e_mech += 0.5 * ks * (z - (X["carbody_vertical"] - x * X["carbody_pitch"])) ** 2
        u = r[f"airgap_vertical_{frame}"] - ps["magnets.nominal_vertical_gap"]
        u_eq = u[0] - z[0]
        g0 = math.exp(-k * u_eq)
        jr = -w**2 * g0 / (w**2 + wc**2) + X[f"eds_lift_re_{frame}"]
        ji = w * wc * g0 / (w**2 + wc**2) + X[f"eds_lift_im_{frame}"]
        j2 = jr**2 + ji**2
        total = total + F_c * j2 / (2 * k) + F0 * u  # magnetic energy + weight potential
        # power: drag work supplied by the propulsion minus the ohmic loss
        supplied = supplied + r[f"drag_{frame}"] * v - F_c * wc * j2 / k
        assert np.max(r[f"force_wheel_{frame}"]) < 1e-6 * F0  # wheels never touch
    total = total + e_mech
    dt = r.t[1] - r.t[0]
    work = cumulative_simpson(supplied, dx=dt, initial=0.0)
    drift = total - work - (total[0] - work[0])
    exchanged = np.max(e_mech) - np.min(e_mech)  # energy moved through the suspension
    assert exchanged > 100.0
    assert np.max(np.abs(drift)) < 1e-6 * exchanged  # measured 6e-8


def test_liftoff_speed_and_landing_wheels():
    m, ps = _model()
    F0, F_c, k, v_c = _constants(ps)
    open_w = ps["eds.wheel_gap"] - ps["magnets.nominal_vertical_gap"]
    v_lo = eds_liftoff_speed(F0, F_c, k, v_c, open_w)
    # closed form: F_c s(v_lo) exp(-2 k open_w) = F0
    assert F_c * speed_factor(v_lo, v_c) * math.exp(-2 * k * open_w) == pytest.approx(F0)
    out = m.function("outputs")
    on = m.output_names

    def eq(v):
        p = set_run_speed(m, m.parameter_values, v)
        y = np.array(out(np.zeros(m.nx), reference_inputs(m, p), p)).ravel()
        assert np.abs(np.array(m.function("rhs")(np.zeros(m.nx), reference_inputs(m, p), p)
                              )).max() < 1e-6  # the zero state is the equilibrium
        return y[on.index("airgap_vertical_front")], y[on.index("force_wheel_front")]

    kw = ps["eds.wheel_stiffness"]
    gap, wheel = eq(0.0)  # at rest: the wheels carry the whole static load
    assert wheel == pytest.approx(F0, rel=1e-9)
    assert ps["eds.wheel_gap"] - gap == pytest.approx(F0 / kw, rel=1e-3)
    gap, wheel = eq(0.5 * v_lo)  # rolling: lift + wheel = F0
    lift = F_c * speed_factor(0.5 * v_lo, v_c) * math.exp(
        -2 * k * (gap - ps["magnets.nominal_vertical_gap"]))
    assert lift + wheel == pytest.approx(F0, rel=1e-9)
    assert 0.1 * F0 < wheel < F0
    eps = WHEEL_SMOOTHING * ps["magnets.nominal_vertical_gap"]
    gap, wheel = eq(v_lo)  # at lift-off the gap is the wheel gap (within the smoothing)
    assert abs(gap - ps["eds.wheel_gap"]) < 5 * eps
    assert wheel < 0.01 * F0
    gap, wheel = eq(2 * v_lo)  # airborne
    assert wheel < 1e-6 * F0
    assert gap > ps["eds.wheel_gap"] + 10 * eps


def test_eds_needs_its_section_with_a_clear_message(capsys):
    from hldesign.cli.main import main
    from hldesign.errors import ParameterError

    with pytest.raises(ParameterError, match=r"magnets='eds' needs an \[eds\] section"):
        build_capsule_model("kisilowski2020", magnets="eds")
    assert main(["simulate", "--speeds", "1000", "--magnets", "eds"]) == 2
    assert "[eds] section" in capsys.readouterr().err


def test_eds_run_reports_drag_and_force_demand():
    m, ps = _model()
    from hldesign.irregularity import SineProfile, TrackIrregularity

    v = 2 * V1000
    r = simulate(m, v, TrackIrregularity(vertical=SineProfile(0.002, 50.0)), distance=500.0)
    F0, F_c, k, v_c = _constants(ps)
    # at 2000 km/h the gap hardly moves from its equilibrium: drag ~ F0 v_c / v
    assert np.mean(r["drag_front"]) == pytest.approx(F0 * v_c / v, rel=0.02)
    rep = r.force_demand()
    assert rep.capacity.law == "eds"
    assert rep.capacity.vertical[1] == pytest.approx(
        F_c * speed_factor(v, v_c) * math.exp(-2 * k * (ps["eds.wheel_gap"] - 0.05)))
    assert set(rep.sets) == {"front", "rear"}
