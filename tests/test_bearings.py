"""Spans on elastic vertical bearings (issue 19: guideway.bearing_stiffness / _damping).

Independent references:

* static point load at mid-span: ``P L^3 / (48 E I) + P / (2 k_b)`` (the bending part is
  the simply supported model's, so the difference is the bearing compression exactly);
* static load off centre at x = xi L: the bearings carry ``P (1 - xi)`` and ``P xi``
  (lever rule), and the track under the load sinks by ``(1 - xi) u_a + xi u_b`` more;
* ``k_b -> infinity`` recovers the simply supported span (difference ~ 1/k_b);
* first natural frequency against the exact root of the Euler-Bernoulli beam on two
  elastic supports, ``E I beta^3 (sin t + cos t tanh t) = 2 k_b cos t``, ``t = beta L/2``,
  ``omega = beta^2 sqrt(E I / m)`` (the Ritz model converges to it from above);
* the undamped capsule on spans on bearings conserves kinetic + stored energy;
* a span that left the window vibrates freely: the tracker's closed form against the
  matrix exponential of the model's own Jacobian of that span.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from hldesign.errors import ParameterError
from hldesign.model import build_capsule_model
from hldesign.model.reference import beam_parameter_set, build_moving_force_model
from hldesign.parameters import load_parameter_set
from hldesign.simulation import simulate
from hldesign.simulation.equilibrium import static_equilibrium

L, M, E, I = 25.0, 3500.0, 35.748e9, 0.543244  # seed 000 Table 2, 25 m spans
K_BEAM = 48 * E * I / L**3  # mid-span stiffness of the simply supported span [N/m]
P = 1.0e5


def _static(kb, position, n_modes=25):
    """Static state and outputs of a point load ``P`` at ``position`` [m] on one span."""
    ps = beam_parameter_set(L, M, E, I, bearings=None if kb is None else (kb, 0.0))
    model = build_moving_force_model(ps, P, n_modes=n_modes)
    x, u = static_equilibrium(model, position)
    y = np.array(model.function("outputs")(x, u, model.parameter_values)).ravel()
    out = dict(zip(model.output_names, y))
    states = dict(zip(model.state_names, x))
    return out, states


@pytest.mark.parametrize("kb_ratio", [0.3, 1.0, 10.0])
def test_static_midspan_load_is_bending_plus_bearing_compression(kb_ratio):
    kb = kb_ratio * K_BEAM
    ss, _ = _static(None, 0.5 * L)
    on, st = _static(kb, 0.5 * L)
    mid_ss, mid = ss["deflection_midspan_slot0"], on["deflection_midspan_slot0"]
    # the bending part is the simply supported model's: the difference is P / (2 k_b)
    assert mid - mid_ss == pytest.approx(-P / (2 * kb), rel=1e-9)
    assert mid == pytest.approx(-(P * L**3 / (48 * E * I) + P / (2 * kb)), rel=2e-5)
    # each bearing sinks by P / (2 k_b); u_s is their mean, u_d half their difference
    assert st["beam_slot0_bearing_mean"] == pytest.approx(-P / (2 * kb), rel=1e-9)
    assert abs(st["beam_slot0_bearing_tilt"]) < 1e-9 * P / kb


def test_off_centre_load_splits_by_the_lever_rule():
    kb, xi = 2.0 * K_BEAM, 0.3
    ss, _ = _static(None, xi * L)
    on, st = _static(kb, xi * L)
    u_s, u_d = st["beam_slot0_bearing_mean"], st["beam_slot0_bearing_tilt"]
    u_a, u_b = u_s - u_d, u_s + u_d
    assert -kb * u_a == pytest.approx(P * (1 - xi), rel=1e-9)  # reaction at x = 0
    assert -kb * u_b == pytest.approx(P * xi, rel=1e-9)  # at x = L
    extra = on["deflection_under_load"] - ss["deflection_under_load"]
    assert extra == pytest.approx((1 - xi) * u_a + xi * u_b, rel=1e-8)


def test_stiff_bearings_recover_the_simply_supported_span():
    ss, _ = _static(None, 0.5 * L)
    diffs = []
    for ratio in (1e2, 1e4):
        on, _ = _static(ratio * K_BEAM, 0.5 * L)
        diffs.append(on["deflection_midspan_slot0"] - ss["deflection_midspan_slot0"])
    assert diffs[1] / diffs[0] == pytest.approx(1e-2, rel=1e-6)  # ~ 1 / k_b
    assert abs(diffs[1]) < 1e-4 * abs(ss["deflection_midspan_slot0"])


def _exact_first_frequency(kb):
    """Lowest circular frequency [rad/s] of a beam on two springs k_b (pinned, no rotation
    stiffness): the symmetric root of ``E I beta^3 (sin t + cos t tanh t) = 2 k_b cos t``."""
    def f(t):
        return E * I * (2 * t / L) ** 3 * (math.sin(t) + math.cos(t) * math.tanh(t)) \
            - 2 * kb * math.cos(t)

    t = brentq(f, 1e-9, 0.5 * math.pi, xtol=1e-15)
    return (2 * t / L) ** 2 * math.sqrt(E * I / M)


@pytest.mark.parametrize("kb_ratio", [0.1, 1.0, 10.0])
def test_first_frequency_is_the_exact_beam_on_elastic_supports(kb_ratio):
    kb = kb_ratio * K_BEAM
    model = build_moving_force_model(beam_parameter_set(L, M, E, I, bearings=(kb, 0.0)), P,
                                     n_modes=10)
    A = np.array(ca.Function("A", [model.x, model.u, model.p], [ca.jacobian(model.xdot, model.x)])(
        np.zeros(model.nx), np.zeros(model.nu), model.parameter_values))
    ev = np.linalg.eigvals(A)
    w1 = np.min(np.abs(ev[np.abs(ev.imag) > 1e-9].imag))
    exact = _exact_first_frequency(kb)
    assert w1 == pytest.approx(exact, rel=1e-6)  # measured 3e-8 .. 5e-8 with 10 modes
    assert w1 >= exact * (1 - 1e-12)  # Ritz: from above
    assert exact < (math.pi / L) ** 2 * math.sqrt(E * I / M)  # softer than simply supported


def _capsule(kb, cb=0.0, **over):
    ps = load_parameter_set("kisilowski2020", {"guideway.bearing_stiffness": kb,
                                               "guideway.bearing_damping": cb,
                                               "guideway.span_count": 4, **over})
    return build_capsule_model(ps, layout="vertical")


UNDAMPED = {"primary.vertical_damping": 0.0, "secondary.vertical_damping": 0.0,
            "guideway.damping_ratio": 0.0}


def test_undamped_capsule_on_spans_on_bearings_conserves_energy():
    m = _capsule(6e8)
    x0 = np.zeros(m.nx)
    x0[m.state_names.index("frame_vertical_front")] = 2e-3
    x0[m.state_names.index("beam_slot0_bearing_mean")] = 1e-4
    res = simulate(m, 0.0, duration=0.3, start_position=12.5, dt=5e-5, parameters=UNDAMPED,
                   x0=x0, keep_states=True)
    e = res["energy"]
    us = res.states[m.state_names.index("beam_slot0_bearing_mean")]
    assert np.ptp(us) > 1e-5  # the bearings really move
    assert np.max(np.abs(e - e[0])) < 1e-7 * np.abs(e).max()


def test_departed_span_free_vibration_is_the_span_system_in_closed_form():
    from hldesign.simulation.spans import BearingSpanTracker

    m = _capsule(3e8, 2e5)
    beam = m.beam
    tracker = BearingSpanTracker(m, m.parameter_values, 1e-4, 10, False)
    # the model's own span dynamics: the Jacobian block of slot 0 with no load on it
    cols = beam.q_index[0, beam.columns("vertical")]
    idx = np.concatenate([cols, cols + m.n_q])
    jac = ca.Function("J", [m.x, m.u, m.p], [ca.jacobian(m.xdot, m.x),
                                             ca.jacobian(m.outputs["deflection_midspan_slot0"],
                                                         m.x)])
    A, C = (np.array(a) for a in jac(np.zeros(m.nx), np.zeros(m.nu), m.parameter_values))
    A_span, c = A[np.ix_(idx, idx)], C.ravel()[idx]
    rng = np.random.default_rng(7)
    x0 = rng.normal(size=idx.size) * np.r_[np.full(cols.size, 1e-3), np.full(cols.size, 0.1)]
    tau = np.linspace(0.0, 0.3, 61)
    ref = np.array([c @ expm(A_span * t) @ x0 for t in tau])
    got = tracker.free_vibration(x0[:cols.size], x0[cols.size:], tau)
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-9 * np.max(np.abs(ref)))
    # in a run the departed span's history continues its in-window history
    res = simulate(m, 100.0, duration=0.4, start_position=20.0, dt=1e-4)
    full = res.span_midspan_deflection[0]
    t_drop = (L + beam.rear_extent - 20.0) / 100.0  # the rear magnet end leaves span 0
    k = int(math.ceil(t_drop / 1e-4 - 1e-9))
    assert 10 < k < res.t.size - 10
    step = np.max(np.abs(np.diff(full[:k])))
    assert abs(full[k] - full[k - 1]) < 3 * step
    assert np.max(np.abs(np.diff(full[k:]))) < 3 * step  # and goes on smoothly


def test_bearing_fields_come_together():
    with pytest.raises(ParameterError, match="or none for simply supported spans"):
        load_parameter_set("kisilowski2020", {"guideway.bearing_stiffness": 6e8})


def test_bearing_inputs_fused_kernel_compiled_and_numpy_fill_agree(monkeypatch):
    from hldesign.irregularity import TrackIrregularity
    from hldesign.simulation import crossing, fill
    from hldesign.simulation.compiled import have_compiler

    if have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    m = _capsule(3e8, 2e5)
    irr = TrackIrregularity.from_psd("low", seed=2, n_components=100)
    kw = dict(duration=0.4, dt=1e-4, start_position=20.0, fade_in=10.0)
    fused = simulate(m, 100.0, irr, **kw)  # crosses a span change (t = 0.165 s)
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    sched = simulate(m, 100.0, irr, **kw)
    monkeypatch.setattr(fill, "library", lambda: None)
    numpy_fill = simulate(m, 100.0, irr, **kw)
    for other in (sched, numpy_fill):
        for name in ("gap_vertical_front", "disp_carbody_vertical"):
            scale = np.max(np.abs(fused[name]))
            assert np.max(np.abs(other[name] - fused[name])) <= 1e-11 * scale, name
        np.testing.assert_allclose(other.span_midspan_deflection, fused.span_midspan_deflection,
                                   rtol=1e-10, atol=1e-15)
