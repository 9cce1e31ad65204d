"""The HIL rig with an active controller at its tick (issue 21 items 4-5).

Physics checked: the module's loop is the rig model's own loop (the sampled skyhook
run both ways agrees to rounding); the coil amplifier never exceeds its current and
the coils make ``n K i``; the scaled LQG controller is the full-scale one in rig units
and rig time (similarity); the rig shows the full-scale model's relative comfort
improvement once its platform servo is fast, and approaches it monotonically with the
servo's bandwidth; the generated C of the LQG step equals the Python step over 10 s
at 1 kHz, saturation included.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

from hldesign.cli.main import main
from hldesign.errors import ParameterError
from hldesign.model.rig import CHANNELS
from hldesign.model.rig_loop import tick_function
from hldesign.rig import active_control as act
from hldesign.rig.actuators import build_active_rig
from hldesign.rig.codegen import generate
from hldesign.rig.codegen_c import C_FLAGS, C_SOURCES, HARNESS, harness_columns
from hldesign.rig.from_set import rig_parameters_from_set
from hldesign.rig.hil import synthetic_irregularity
from hldesign.rig.logs import read_rig_log

PHI = 0.1
CC = shutil.which("cc")
needs_cc = pytest.mark.skipif(CC is None, reason="no system C compiler (cc)")


@pytest.fixture(scope="module")
def rig_params():
    return rig_parameters_from_set("krri2021_reduced", "vertical")


@pytest.fixture(scope="module")
def design(rig_params):
    return act.rig_lqg_design(rig_params, "vertical")


def test_coil_saturation_clips_the_current_and_the_coils_make_nKi():
    f = ca.SX.sym("f")
    F, i = act.coil_saturation(f, 2, 4.0, 2.5)
    fn = ca.Function("sat", [f], [F, i])
    for demand in (-100.0, -20.0, -3.0, 0.0, 7.5, 19.999, 20.0, 55.0):
        force, cur = (float(v) for v in fn(demand))
        assert abs(cur) <= 2.5
        assert force == pytest.approx(2 * 4.0 * cur, rel=1e-15)
        if abs(demand) <= 20.0:                     # below n K I_max = 20 N: untouched
            assert force == pytest.approx(demand, rel=1e-15, abs=0.0)
        else:
            assert force == math.copysign(20.0, demand)


def test_the_scaled_controller_is_the_full_scale_one_in_rig_units_and_time(design):
    """H_rig(j w) = phi^3 H_full(j w sqrt(phi)) S at corresponding frequencies."""
    lqg = act.scale_lqg(design, PHI, 1000.0)
    Ac, Bc, Cc = design.controller_matrices
    S = np.diag([1.0 if n.startswith("acc_") else 1 / PHI for n in design.measured])
    dt = 1e-3
    for f_rig in (0.5, 3.0, 10.0):
        z = np.exp(1j * 2 * np.pi * f_rig * dt)
        H_rig = lqg.C @ np.linalg.solve(z * np.eye(len(lqg.A)) - lqg.A, lqg.B) + lqg.D
        w_full = 2 * np.pi * f_rig * math.sqrt(PHI)
        H_full = Cc @ np.linalg.solve(1j * w_full * np.eye(len(Ac)) - Ac, Bc)
        # Tustin: equal at low frequency up to the warping (w dt / 2)^2 / 3 ~ 1e-4
        np.testing.assert_allclose(H_rig, PHI ** 3 * H_full @ S, rtol=2e-3,
                                   atol=2e-3 * np.abs(PHI ** 3 * H_full @ S).max())


def test_the_loop_is_the_rig_models_own_loop(rig_params):
    """Sampled skyhook: this module's loop against the rig model's tick (mapaccum)."""
    n = 3000
    irr = synthetic_irregularity("vertical", n * 1e-3, 4, delayed=True)
    run = act.simulate_active_rig("skyhook", irregularity=irr, rig_params=rig_params,
                                  overrides={"actuator.current_limit": 1e3})
    assert run.saturated == 0
    rig = build_active_rig("krri2021_reduced", "vertical", "skyhook", sampled=True,
                           rig_parameters=rig_params)
    tick = tick_function(rig, outputs=CHANNELS).mapaccum("run", n, [0], [0])
    _, Y = tick(np.zeros(rig.plant.nx + rig.controller.nx), np.vstack(irr[1:]),
                np.zeros((2, n)), np.zeros((len(rig.exogenous_inputs), n)),
                rig.parameter_values)
    Y = np.asarray(Y)
    for j, name in enumerate(CHANNELS):
        ref = Y[j]
        assert np.max(np.abs(run.channels[name] - ref)) <= 1e-10 * np.max(np.abs(ref)), name


def test_the_amplifier_limits_the_coil_current_in_the_loop(rig_params, design):
    run = act.simulate_active_rig("lqg", duration=3.0, rig_params=rig_params, design=design,
                                  overrides={"actuator.current_limit": 0.4})
    assert run.saturated > 0
    assert np.max(np.abs(run.current)) <= 0.4 * (1 + 1e-15)
    np.testing.assert_allclose(run.force, 2 * 4.0 * run.current, rtol=1e-15)


def _ratio(rig_params, design, fac, irr, controller="lqg"):
    p = rig_params.replace(platform_omega=rig_params.platform_omega * fac)
    acc = {c: act.simulate_active_rig(c, irregularity=irr, rig_params=p, design=design)
           .rms("ac", start=1.0) for c in ("none", controller)}
    return acc[controller] / acc["none"]


def test_similarity_the_rig_shows_the_full_scale_comfort_improvement(rig_params, design):
    """Rig (1/10, scaled LQG at 1 kHz) against the full-scale capsule model, same input.

    The full-scale input is the rig's irregularity / phi at rig time / sqrt(phi).  The
    relative improvement r = rms(a_active) / rms(a_passive) of the car body's centre.
    Tolerance 0.02 on r (4 % of r ~ 0.48): what remains between the two with a fast
    (100 Hz) platform servo is the sampling (read at the start of the tick, command
    held: ~1.5 ticks, 4.7 ms full scale; a 1 ms delay added 0.5 % to the full-scale
    ride, docs/active.md, so a few % at most), the Tustin
    controller (warping (w dt / 2)^2 / 3 < 1e-3 in the ride band), the bogies' RK4
    (O((w dt)^4) ~ 1e-5) and the residual platform lag (0.6 % on the passive r.m.s.).
    With the rig's own 20 Hz servo (6.3 Hz at full scale, in the ride band) the rig
    is further off; the gap closes monotonically with the servo's bandwidth.
    """
    irr = synthetic_irregularity("vertical", 10.0, 1, delayed=True)
    t, zg = irr[0], np.vstack(irr[1:])
    full = act._full_scale_set("krri2021_full", rig_params, "vertical", PHI)
    keep = t >= 1.0
    acc = {a: act.full_scale_comfort(full, "vertical", t / math.sqrt(PHI), zg / PHI, a,
                                     design)[keep] for a in (None, "lqg", "skyhook")}
    r_full = math.sqrt(np.mean(acc["lqg"] ** 2) / np.mean(acc[None] ** 2))
    assert r_full < 0.6                                  # the design does improve the ride
    gaps = [abs(_ratio(rig_params, design, fac, irr) - r_full) for fac in (1, 2, 5)]
    print(f"full-scale r = {r_full:.4f}; rig |r - r_full| at 20/40/100 Hz: {gaps}")
    assert gaps[2] <= 0.02
    assert gaps[0] > gaps[1] > gaps[2]
    # the skyhook: the set's gains are the full-scale ones x phi^2.5, sampled on the rig
    r_sky = math.sqrt(np.mean(acc["skyhook"] ** 2) / np.mean(acc[None] ** 2))
    assert abs(_ratio(rig_params, design, 5, irr, "skyhook") - r_sky) <= 0.02


@needs_cc
def test_generated_lqg_c_equals_the_python_step_over_10s_at_1khz(tmp_path, rig_params,
                                                                  design):
    n = 10000
    acts = {"actuator.current_limit": 0.6}          # saturates: the C limit is exercised
    run = act.simulate_active_rig("lqg", duration=n * 1e-3, seed=2, rig_params=rig_params,
                                  design=design, overrides=acts)
    assert run.saturated > 0
    rig, steps = act.lqg_codegen_steps(rig_params, overrides=acts, design=design)
    generate(rig, tmp_path, steps=steps)
    srcs = [str(tmp_path / s) for s in C_SOURCES] + [str(tmp_path / f"{s.name}.c")
                                                     for s in steps]
    exe = tmp_path / HARNESS
    subprocess.run([CC, *C_FLAGS, "-o", str(exe), *srcs, "-lm"], check=True,
                   capture_output=True, text=True)
    bogie, lqg = steps
    # what the controller read at the start of each tick: the readings after the last
    meas = np.vstack([np.zeros((1, 4)), np.column_stack(
        [run.channels[m] for m in lqg.inputs[1][1]])[:-1]])
    f_meas = np.vstack([np.zeros((1, 2)), np.column_stack([run.channels["F1"],
                                                           run.channels["F2"]])[:-1]])
    rows = np.column_stack([run.zg1, run.zg2, f_meas, meas])
    ins, outs = harness_columns(steps)
    assert len(ins) == rows.shape[1]
    (tmp_path / "in.csv").write_text(",".join(ins) + "\n" + "\n".join(
        ",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    subprocess.run([str(exe), str(tmp_path / "in.csv"), str(tmp_path / "out.csv")],
                   check=True, capture_output=True, text=True)
    out = np.genfromtxt(tmp_path / "out.csv", delimiter=",", names=True)
    # the Python steps over the same inputs
    x, xc = np.zeros(4), np.zeros(lqg.function.size1_in(0))
    ref = {name: np.empty(n) for name in outs}
    for k in range(n):
        x, zb = bogie(x, rows[k, :2], rows[k, 2:4], bogie.parameter_values)
        xc, f, i = lqg(xc, meas[k], lqg.parameter_values)
        for (_, elems, _), vals in zip(bogie.outputs + lqg.outputs, (x, zb, xc, f, i)):
            for e, v in zip(elems, vals):
                ref[e][k] = v
    np.testing.assert_array_equal(ref["actuator_command_vertical_front"], run.force[:, 0])
    worst = 0.0
    for name in outs:
        scale = np.max(np.abs(ref[name]))
        assert scale > 0, name
        err = np.max(np.abs(out[name] - ref[name])) / scale
        worst = max(worst, err)
        assert err <= 1e-12, (name, err)
    print(f"worst relative difference C - Python over {n} ticks: {worst:.3g}")


def test_cli_rig_simulate_with_the_lqg_controller_writes_the_actuator_columns(tmp_path,
                                                                             capsys):
    out = tmp_path / "lqg.csv"
    assert main(["rig", "simulate", "--controller", "lqg", "--duration", "2",
                 "--out", str(out)]) == 0
    log = read_rig_log(out)
    assert set(log.optional) == {"fa1", "fa2", "ia1", "ia2"}
    np.testing.assert_allclose(log.optional["fa1"], 2 * 4.0 * log.optional["ia1"],
                               rtol=1e-8, atol=1e-12)
    assert np.max(np.abs(log.optional["ia1"])) <= 2.5
    assert "controller lqg" in capsys.readouterr().out


@pytest.mark.parametrize("argv, words", [
    (["--set", "actuator.current_limit=1"], "need --controller"),
    (["--controller", "skyhook", "--set", "actuator.current_limit=-1"],
     "actuator.current_limit = -1.0"),
    (["--controller", "skyhook", "--set", "actuator.bogus=1"], "actuator.bogus"),
])
def test_cli_rig_simulate_refuses_bad_actuator_input_in_one_line(tmp_path, capsys, argv,
                                                                  words):
    rc = main(["rig", "simulate", "--duration", "1", "--out", str(tmp_path / "x.csv"),
               *argv])
    err = capsys.readouterr().err
    assert rc != 0 and words in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_python_errors_name_the_field():
    with pytest.raises(ParameterError, match="controller = 'pid'"):
        act.simulate_active_rig("pid")
    with pytest.raises(ParameterError, match="duration"):
        act.simulate_active_rig("none", duration=-1.0)
    with pytest.raises(ParameterError, match="coils_vertical"):
        act.coil_limits("krri2021_full", "vertical")


def test_cli_codegen_lqg_writes_the_lqg_step_with_its_calling_convention(tmp_path):
    out = tmp_path / "gen"
    assert main(["rig", "codegen", str(out), "--law", "lqg"]) == 0
    header = (out / "hl_rig.h").read_text()
    assert "int hl_rig_lqg(const double xc[HL_RIG_LQG_N_XC]" in header
    assert "#define HL_RIG_LQG_N_MEAS 4" in header
    readme = (out / "README.md").read_text()
    assert "`hl_rig_lqg(...)`" in readme and "actuator.current_limit" in readme
