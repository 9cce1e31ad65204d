"""Spans on elastic lateral bearings (issue 19: guideway.lateral_bearing_stiffness / _damping).

The lateral-bending family gets the treatment of the vertical one (tests/test_bearings.py),
checked against the same independent references with the lateral second moment:

* static lateral point load at mid-span: ``P L^3 / (48 E I_lat) + P / (2 k_lb)``;
* load off centre at x = xi L: the bearings carry ``P (1 - xi)`` and ``P xi`` (lever rule);
* ``k_lb -> infinity`` recovers the laterally simply supported span (difference ~ 1/k_lb);
* first lateral frequency against the exact root of the Euler-Bernoulli beam on two
  elastic supports, ``E I_lat beta^3 (sin t + cos t tanh t) = 2 k_lb cos t``, ``t = beta L/2``;
* the undamped 3-D capsule on spans on vertical and lateral bearings conserves energy;
* a departed span's lateral free vibration: closed form against the matrix exponential;
* absent fields: exactly the model without lateral bearings.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from hldesign.errors import ParameterError
from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.model.reference import beam_parameter_set, build_moving_force_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.simulation.equilibrium import static_equilibrium

L, M, E, I_V = 25.0, 3500.0, 35.748e9, 0.543244  # seed 000 Table 2, 25 m spans
I_L = 0.466460  # lateral second moment of the default T-section (docs/model.md)
TRANSVERSE = {"lateral_second_moment_of_area": I_L, "shear_modulus": 1.4895e10,
              "torsion_constant": 0.0510917, "torsional_inertia": 3416.55,
              "guidance_height": -0.275}
K_BEAM = 48 * E * I_L / L**3  # lateral mid-span stiffness of the simply supported span [N/m]
P = 1.0e5


def _lateral_model(klb, n_modes=25, clb=0.0):
    ps = beam_parameter_set(L, M, E, I_V, transverse=TRANSVERSE,
                            lateral_bearings=None if klb is None else (klb, clb))
    return build_moving_force_model(ps, P, n_modes=n_modes, family="lateral")


def _static(klb, position, n_modes=25):
    """Static outputs and states of a lateral point load ``P`` (toward -y) at ``position``."""
    model = _lateral_model(klb, n_modes)
    x, u = static_equilibrium(model, position)
    y = np.array(model.function("outputs")(x, u, model.parameter_values)).ravel()
    return dict(zip(model.output_names, y)), dict(zip(model.state_names, x))


@pytest.mark.parametrize("ratio", [0.3, 1.0, 10.0])
def test_static_lateral_midspan_load_is_bending_plus_bearing_compression(ratio):
    klb = ratio * K_BEAM
    ss, _ = _static(None, 0.5 * L)
    on, st = _static(klb, 0.5 * L)
    mid_ss, mid = ss["deflection_lateral_midspan_slot0"], on["deflection_lateral_midspan_slot0"]
    assert mid - mid_ss == pytest.approx(-P / (2 * klb), rel=1e-9)
    assert mid == pytest.approx(-(P * L**3 / (48 * E * I_L) + P / (2 * klb)), rel=2e-5)
    assert st["beam_slot0_lateral_bearing_mean"] == pytest.approx(-P / (2 * klb), rel=1e-9)
    assert abs(st["beam_slot0_lateral_bearing_tilt"]) < 1e-9 * P / klb


def test_off_centre_lateral_load_splits_by_the_lever_rule():
    klb, xi = 2.0 * K_BEAM, 0.3
    ss, _ = _static(None, xi * L)
    on, st = _static(klb, xi * L)
    u_s, u_d = st["beam_slot0_lateral_bearing_mean"], st["beam_slot0_lateral_bearing_tilt"]
    u_a, u_b = u_s - u_d, u_s + u_d
    assert -klb * u_a == pytest.approx(P * (1 - xi), rel=1e-9)
    assert -klb * u_b == pytest.approx(P * xi, rel=1e-9)
    extra = on["deflection_under_load"] - ss["deflection_under_load"]
    assert extra == pytest.approx((1 - xi) * u_a + xi * u_b, rel=1e-8)


def test_stiff_lateral_bearings_recover_the_simply_supported_span():
    ss, _ = _static(None, 0.5 * L)
    ref = ss["deflection_lateral_midspan_slot0"]
    diffs = [_static(r * K_BEAM, 0.5 * L)[0]["deflection_lateral_midspan_slot0"] - ref
             for r in (1e2, 1e4)]
    assert diffs[1] / diffs[0] == pytest.approx(1e-2, rel=1e-6)  # ~ 1 / k_lb
    assert abs(diffs[1]) < 1e-4 * abs(ref)


def _exact_first_frequency(kb, second_moment):
    """Lowest circular frequency [rad/s] of a beam on two springs (no rotation stiffness)."""
    def f(t):
        return E * second_moment * (2 * t / L) ** 3 * (math.sin(t) + math.cos(t) * math.tanh(t)) \
            - 2 * kb * math.cos(t)

    t = brentq(f, 1e-9, 0.5 * math.pi, xtol=1e-15)
    return (2 * t / L) ** 2 * math.sqrt(E * second_moment / M)


def _lowest(model):
    A = np.array(ca.Function("A", [model.x, model.u, model.p], [ca.jacobian(model.xdot, model.x)])(
        np.zeros(model.nx), np.zeros(model.nu), model.parameter_values))
    ev = np.linalg.eigvals(A)
    return np.min(np.abs(ev[np.abs(ev.imag) > 1e-9].imag))


@pytest.mark.parametrize("ratio", [0.1, 1.0, 10.0])
def test_first_lateral_frequency_is_the_exact_beam_on_elastic_supports(ratio):
    klb = ratio * K_BEAM
    w1 = _lowest(_lateral_model(klb, n_modes=10))
    exact = _exact_first_frequency(klb, I_L)
    assert w1 == pytest.approx(exact, rel=1e-6)
    assert w1 >= exact * (1 - 1e-12)  # Ritz: from above
    assert exact < (math.pi / L) ** 2 * math.sqrt(E * I_L / M)


UNDAMPED = {"primary.vertical_damping": 0.0, "primary.lateral_damping": 0.0,
            "secondary.vertical_damping": 0.0, "secondary.lateral_damping": 0.0,
            "guideway.damping_ratio": 0.0}


def _capsule(klb, clb=0.0, vertical=None, layout="3d", **over):
    values = {"guideway.lateral_bearing_stiffness": klb, "guideway.lateral_bearing_damping": clb,
              "guideway.span_count": 4, **over}
    if vertical is not None:
        values.update({"guideway.bearing_stiffness": vertical[0],
                       "guideway.bearing_damping": vertical[1]})
    return build_capsule_model(load_parameter_set("kisilowski2020", values), layout=layout)


def test_undamped_3d_capsule_on_vertical_and_lateral_bearings_conserves_energy():
    m = _capsule(5e8, vertical=(6e8, 0.0))
    assert m.beam.bearing_families == ("vertical", "lateral")
    x0 = np.zeros(m.nx)
    x0[m.state_names.index("frame_lateral_front")] = 1e-3
    x0[m.state_names.index("carbody_roll")] = 1e-3
    x0[m.state_names.index("beam_slot0_lateral_bearing_mean")] = 1e-4
    res = simulate(m, 0.0, duration=0.3, start_position=12.5, dt=5e-5, parameters=UNDAMPED,
                   x0=x0, keep_states=True)
    e = res["energy"]
    us = res.states[m.state_names.index("beam_slot0_lateral_bearing_mean")]
    assert np.ptp(us) > 1e-5  # the lateral bearings really move
    assert np.max(np.abs(e - e[0])) < 1e-7 * np.abs(e).max()


def test_departed_span_lateral_free_vibration_is_the_span_system_in_closed_form():
    from hldesign.simulation.spans import BearingSpanTracker

    m = _capsule(3e8, 2e5, layout="lateral")
    beam = m.beam
    tracker = BearingSpanTracker(m, m.parameter_values, 1e-4, 10, False, family="lateral")
    cols = beam.q_index[0, beam.columns("lateral")]
    idx = np.concatenate([cols, cols + m.n_q])
    jac = ca.Function("J", [m.x, m.u, m.p], [
        ca.jacobian(m.xdot, m.x), ca.jacobian(m.outputs["deflection_lateral_midspan_slot0"], m.x)])
    A, C = (np.array(a) for a in jac(np.zeros(m.nx), np.zeros(m.nu), m.parameter_values))
    A_span, c = A[np.ix_(idx, idx)], C.ravel()[idx]
    rng = np.random.default_rng(3)
    x0 = rng.normal(size=idx.size) * np.r_[np.full(cols.size, 1e-3), np.full(cols.size, 0.1)]
    tau = np.linspace(0.0, 0.3, 61)
    ref = np.array([c @ expm(A_span * t) @ x0 for t in tau])
    got = tracker.free_vibration(x0[:cols.size], x0[cols.size:], tau)
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9 * np.max(np.abs(ref)))


def test_without_the_fields_the_model_is_unchanged_and_stiff_bearings_tend_to_it():
    """The fields add only the support coordinates; as k_lb grows the run tends to the
    laterally simply supported one, the difference falling like 1/k_lb."""
    base = build_capsule_model(load_parameter_set("kisilowski2020", {"guideway.span_count": 4}))
    assert base.beam.bearing_families == ()
    irr = TrackIrregularity(vertical=SineProfile(0.002, 41.0), lateral=SineProfile(0.0007, 53.0))
    kw = dict(distance=40.0, start_position=3.0, dt=5e-5)
    ref = simulate(base, kmh(1000), irr, **kw)
    diffs = []
    for klb in (1e11, 1e12):
        m = _capsule(klb)
        extra = set(m.state_names) - set(base.state_names)
        assert extra == {f"beam_slot{s}_lateral_bearing_{w}{d}" for s in range(2)
                         for w in ("mean", "tilt") for d in ("", "_rate")}
        assert set(base.state_names) <= set(m.state_names)
        res = simulate(m, kmh(1000), irr, **kw)
        diffs.append(np.max(np.abs(res["gap_lateral_front_left"] - ref["gap_lateral_front_left"])))
    assert diffs[0] > 0
    assert diffs[1] / diffs[0] == pytest.approx(0.1, rel=0.05)


def test_fused_kernel_equals_schedule_path_with_lateral_bearings(monkeypatch):
    from hldesign.simulation import crossing
    from hldesign.simulation.compiled import have_compiler

    if have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    m = _capsule(3e8, 2e5)
    irr = TrackIrregularity(vertical=SineProfile(0.002, 41.0), lateral=SineProfile(0.0007, 53.0))
    kw = dict(duration=0.4, dt=1e-4, start_position=20.0)
    fused = simulate(m, 100.0, irr, **kw)  # crosses a span change
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    plain = simulate(m, 100.0, irr, **kw)
    for name in ("gap_lateral_front_left", "gap_vertical_rear_right"):
        scale = np.max(np.abs(fused[name]))
        assert np.max(np.abs(plain[name] - fused[name])) <= 1e-11 * scale, name
    np.testing.assert_allclose(plain.span_midspan_lateral, fused.span_midspan_lateral,
                               rtol=1e-10, atol=1e-15)


def test_lateral_bearing_fields_come_together_and_need_lateral_modes():
    with pytest.raises(ParameterError, match="or none for laterally simply supported spans"):
        load_parameter_set("kisilowski2020", {"guideway.lateral_bearing_stiffness": 6e8})
    with pytest.raises(ParameterError, match="guideway.lateral_bearing_stiffness = "):
        ps = beam_parameter_set(L, M, E, I_V, lateral_bearings=(1e8, 0.0))
        del ps
