"""Cost of one crossing with the 3-D guideway and SC-EDS (issue 19): the hoisted kernel.

* the compiled step and output Functions evaluate nothing that depends on the parameters
  alone (masses, frequencies, the SC-EDS run-speed equilibrium's Newton iterations): those
  values are computed once per driver call (``hl_params``), and the hoisted Functions fed
  with them give the original Functions' numbers bit for bit;
* a 3-D flexible-guideway SC-EDS crossing on the fused path and a step loop on a ready
  schedule give the same states, dropped span states and outputs, bit for bit, with and
  without hoisting (the reference formulation, ``HLDESIGN_NO_HOIST=1``);
* the landing-wheel logistic from the softplus's exponential equals the ``tanh`` form to
  rounding, and the crossing built with the ``tanh`` form (the formulation before) agrees
  with today's to 1e-10 of each channel's peak.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import hldesign.model.components.primary as primary
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.model.eds import set_run_speed, wheel_force
from hldesign.parameters import load_parameter_set
from hldesign.simulation import kmh, simulate
from hldesign.simulation.compiled import Simulator, have_compiler, hoist_parameters
from hldesign.simulation.integrators import rk4_step
from hldesign.simulation.schedule import build_schedule

needs_cc = pytest.mark.skipif(have_compiler() is None, reason="needs a C compiler")

F0 = 9.81 * (15000.0 / 2 + 11000.0) / 2  # kisilowski2020 3d static load per set [N]
#: The seed-000 set with the [eds] section of the EDS benchmark (seed-001 coil pitch).
EDS = {"eds.design_speed": 1000 / 3.6, "eds.characteristic_speed": 10.0,
       "eds.wheel_gap": 0.002, "eds.wheel_stiffness": 5.0e9, "eds.wheel_damping": 4.0e6,
       "primary.vertical_stiffness": 2 * 2 * F0 * 1.944}
SPEED = kmh(2000.0)
DISTANCE = 40.0  # [m]: 720 steps of 0.1 ms, two span changes


def _model():
    ps = load_parameter_set("kisilowski2020", EDS)
    return build_capsule_model(ps, layout="3d", magnets="eds", transverse_modes_per_span=3)


def _parameter_only(f: ca.Function) -> int:
    """Operations of ``f`` whose value depends on its third input (``p``) alone."""
    from_p = {}  # work slot -> whether its current value depends on p alone
    n = 0
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            continue
        if op == ca.OP_INPUT:
            from_p[o[0]] = i[0] == 2
        elif op in (ca.OP_CONST, ca.OP_PARAMETER):
            from_p[o[0]] = False  # a constant alone is not work on p
        else:
            args = [j for j in i if j >= 0]
            only = bool(args) and all(from_p.get(j, False) for j in args)
            from_p[o[0]] = only
            n += only
    return n


def test_the_hoisted_functions_do_no_parameter_only_work_and_give_the_same_numbers():
    m = _model()
    step, out = rk4_step(m, 1e-4), m.function("outputs")
    assert _parameter_only(step) > 0 and _parameter_only(out) > 0  # the EDS Newton loop ...
    (step_h, out_h), pre = hoist_parameters([step, out])
    assert _parameter_only(step_h) == 0 and _parameter_only(out_h) == 0
    assert step_h.n_instructions() < step.n_instructions()
    # the same names and shapes; pe = [p; hoisted values]
    assert step_h.name_in() == step.name_in() and step_h.name_out() == step.name_out()
    p = set_run_speed(m, m.parameter_vector(), SPEED)
    pe = np.asarray(pre(p)).ravel()
    assert pe.size > p.size and np.array_equal(pe[:p.size], p)
    rng = np.random.default_rng(3)
    x = 1e-3 * rng.standard_normal(m.nx)
    U = 1e-3 * rng.standard_normal(step.size1_in(1))
    U[step.size1_in(1) - 1] = 0.0
    for a, b in zip(step.call([x, U, p]), step_h.call([x, U, pe])):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    u = U[:m.nu]
    assert np.array_equal(np.asarray(out(x, u, p)), np.asarray(out_h(x, u, pe)))


@needs_cc
def test_hoisted_crossing_equals_the_reference_bit_for_bit(monkeypatch):
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    m_h = _model()
    r_h = simulate(m_h, SPEED, irr, distance=DISTANCE)
    monkeypatch.setenv("HLDESIGN_NO_HOIST", "1")
    m_r = _model()  # its own simulator, compiled without hoisting
    r_r = simulate(m_r, SPEED, irr, distance=DISTANCE)
    assert r_h.metadata["backend"] == r_r.metadata["backend"] == "compiled-c"
    assert list(r_h.channels) == list(r_r.channels)
    for c in r_h.channels:
        np.testing.assert_array_equal(r_h[c], r_r[c], err_msg=c)
    assert np.isfinite(r_h["gap_vertical_front_left"]).all()


@needs_cc
def test_hoisted_step_loop_equals_the_reference_bit_for_bit():
    m = _model()
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    sched = build_schedule(m, SPEED, 1e-4, 400, 0.0, irr)
    U = sched.packed()
    p = set_run_speed(m, m.parameter_vector(), SPEED)
    step = rk4_step(m, 1e-4)
    sims = [Simulator(step, m.function("outputs"), compile=True, hoist=h) for h in (True, False)]
    assert [s.hoisted for s in sims] == [True, False]
    (X1, D1), (X0, D0) = (s.run(np.zeros(m.nx), U, p) for s in sims)
    assert np.array_equal(X1, X0) and np.array_equal(D1, D0)
    assert np.abs(X1).max() > 0
    Y1, Y0 = (s.evaluate_outputs(X1, U[:m.nu], p) for s in sims)
    assert np.array_equal(Y1, Y0)


def _tanh_wheel(compression, compression_rate, stiffness, damping, smoothing):
    """The landing-wheel force as it was written before: logistic as 0.5 (1 + tanh(x/2))."""
    x = compression / smoothing
    softplus = ca.fmax(x, 0.0) + ca.log1p(ca.exp(-ca.fabs(x)))
    sigma = 0.5 * (1.0 + ca.tanh(0.5 * x))
    return stiffness * smoothing * softplus + damping * sigma * compression_rate


def test_the_wheel_logistic_is_the_tanh_form_to_rounding():
    x = np.linspace(-700.0, 700.0, 100_001)
    sigma = wheel_force(x, 1.0, 0.0, 1.0, 1.0)  # damping 1, rate 1, stiffness 0: sigma(x)
    exact = 1.0 / (1.0 + np.exp(-x))
    assert np.max(np.abs(sigma - exact) / exact) < 1e-15
    assert np.max(np.abs(sigma - 0.5 * (1.0 + np.tanh(0.5 * x)))) <= 2.3e-16
    # the CasADi form is the NumPy one, and softplus -> the compression in contact
    xs = ca.SX.sym("x")
    f = ca.Function("w", [xs], [wheel_force(xs, 0.3, 2.0, 1.0, 0.5)])
    c = np.array([-3.0, -1e-3, 0.0, 1e-3, 3.0])
    np.testing.assert_allclose(np.asarray(f(c.reshape(1, -1))).ravel(),
                               wheel_force(c, 0.3, 2.0, 1.0, 0.5), rtol=1e-15, atol=0)
    assert math.isclose(wheel_force(50.0, 0.0, 2.0, 0.0, 0.5), 2.0 * 50.0, rel_tol=1e-15)


def test_the_crossing_with_the_tanh_wheel_agrees_to_1e10(monkeypatch):
    irr = TrackIrregularity.from_psd(level="low", seed=1)
    r_new = simulate(_model(), SPEED, irr, distance=DISTANCE)
    monkeypatch.setattr(primary, "wheel_force", _tanh_wheel)
    r_old = simulate(_model(), SPEED, irr, distance=DISTANCE)
    assert np.abs(r_new["force_wheel_front_left"]).max() < 1e-100  # the wheels are off
    for c in r_new.channels:
        # off contact the wheel force is ~1e-175 N, its damping part sigma ~ exp(-|x|), which
        # the tanh form had only to 1e-17 absolute: there the scale is the static load
        scale = F0 if c.startswith("force_wheel") else np.abs(r_old[c]).max()
        assert np.abs(r_new[c] - r_old[c]).max() <= 1e-10 * scale, c
