"""The rig's voice coils: the shared SecondaryActuators on the platforms (issue 21 item 4).

Physics checked: the load cells measure the actuator force like any element; the
coil current is f / (n K); a skyhook gain scaled by phi^2.5 gives the rig the
full-scale damping ratios (all eigenvalues of the linearised plant sqrt(10) apart);
the added damping ratio is the closed form c / (2 sqrt(k m)) with a fast actuator;
the sampled skyhook (1 kHz) closes the loop like the continuous one.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.model.components.actuator import SecondaryActuators
from hldesign.model.rig_loop import tick_function
from hldesign.parameters import load_parameter_set
from hldesign.rig.actuators import (
    build_active_rig,
    rig_actuator_parameters,
    voice_coil_force_limit,
)
from hldesign.rig.from_set import rig_parameters_from_set

PHI = 0.1
ROOT = Path(__file__).resolve().parents[1]


def _jac(model, out, wrt):
    f = ca.Function("j", [model.x, model.u, model.p], [ca.jacobian(model.outputs[out], wrt)])
    return np.asarray(f(np.zeros(model.nx), np.zeros(model.nu), model.parameter_values))


def _plant_A(rig):
    pl = rig.plant
    f = ca.Function("A", [pl.x, pl.u, pl.p], [ca.jacobian(pl.xdot, pl.x)])
    return np.asarray(f(np.zeros(pl.nx), np.zeros(pl.nu), pl.parameter_values))


def _carbody_modes(rig):
    """Oscillating eigenvalues of the linearised plant that leave the platforms still.

    The platforms are position controlled (no force moves them), so the car-body
    modes are those with no platform component; sorted by |s|.
    """
    lam, vec = np.linalg.eig(_plant_A(rig))
    names = rig.plant.state_names
    plat = [i for i, n in enumerate(names) if n.startswith("platform_")]
    keep = [i for i in range(len(lam)) if lam[i].imag > 0
            and np.linalg.norm(vec[plat, i]) < 1e-9 * np.linalg.norm(vec[:, i])]
    return np.array(sorted(lam[keep], key=abs))


def test_load_cells_measure_the_coils_and_the_current_is_f_over_nK():
    rig = build_active_rig("krri2021_reduced", "vertical", "skyhook", sampled=False)
    pl = rig.plant
    ps = load_parameter_set("krri2021_reduced")
    f_state = pl.x[pl.state_names.index("actuator_force_vertical_front")]
    gain = pl.parameter_values[pl.parameter_index("loadcell_gain")]
    # a positive actuator force pulls the platform towards the car body: F1 = -gain f
    assert _jac(pl, "F1", f_state).item() == pytest.approx(-gain, rel=1e-15)
    assert _jac(pl, "F2", f_state).item() == 0.0
    n, K = ps["actuator.coils_vertical"], ps["actuator.force_constant"]
    assert _jac(pl, "current_actuator_vertical_front", f_state).item() == \
        pytest.approx(1.0 / (n * K), rel=1e-15)
    # the coils of one unit can make the set's (scaled) force limit in each direction
    for d in ("vertical", "lateral"):
        assert voice_coil_force_limit(ps, d) >= ps["actuator.force_limit"]
    assert voice_coil_force_limit("krri2021_full", "vertical") is None


def test_scaled_skyhook_gives_the_full_scale_damping_ratios():
    """Gains phi^2.5, bandwidth and platform phi^-0.5: the rig's plant is the full one's."""
    for direction in ("vertical", "lateral"):
        red = rig_parameters_from_set("krri2021_reduced", direction)
        full = rig_parameters_from_set(
            "krri2021_full", direction, c_secondary=red.c_secondary / PHI**2.5,
            platform_omega=red.platform_omega * math.sqrt(PHI))
        rig_r = build_active_rig("krri2021_reduced", direction, sampled=False,
                                 rig_parameters=red)
        rig_f = build_active_rig("krri2021_full", direction, sampled=False,
                                 rig_parameters=full)
        g_r = rig_actuator_parameters("krri2021_reduced", direction)[
            f"actuator.skyhook_{direction}"]
        g_f = rig_actuator_parameters("krri2021_full", direction)[
            f"actuator.skyhook_{direction}"]
        assert g_r == pytest.approx(g_f * PHI**2.5, rel=1e-14)
        lam_r = np.sort_complex(np.linalg.eigvals(_plant_A(rig_r)))
        lam_f = np.sort_complex(np.linalg.eigvals(_plant_A(rig_f)))
        np.testing.assert_allclose(lam_r, lam_f / math.sqrt(PHI), rtol=1e-9)
        zr, zf = _carbody_modes(rig_r), _carbody_modes(rig_f)
        assert len(zr) == 2  # bounce and pitch (sway and yaw)
        np.testing.assert_allclose(-zr.real / abs(zr), -zf.real / abs(zf), rtol=1e-9)


def test_skyhook_on_the_rig_adds_the_closed_form_damping_ratio():
    """A fast actuator: bounce zeta = 2 (c + c_sky) / (2 sqrt(2 k m)), pitch the same."""
    p = rig_parameters_from_set("krri2021_reduced", "vertical")
    c_sky = rig_actuator_parameters("krri2021_reduced")["actuator.skyhook_vertical"]
    rig = build_active_rig("krri2021_reduced", "vertical", sampled=False,
                           overrides={"actuator.bandwidth": 1e6})
    zeta = sorted(-s.real / abs(s) for s in _carbody_modes(rig))
    m, k, c = p.m_carbody, p.k_secondary, p.c_secondary
    expect = 2 * (c + c_sky) / (2 * math.sqrt(2 * k * m))
    # pitch: I = m L^2 / 12 on 2 k a^2, damping 2 (c + c_sky) a^2
    inertia, a = m * p.carbody_length**2 / 12, p.unit_offset
    expect_pitch = 2 * (c + c_sky) * a**2 / (2 * math.sqrt(2 * k * a**2 * inertia))
    np.testing.assert_allclose(zeta, sorted([expect, expect_pitch]), rtol=1e-4)
    assert expect - 2 * c / (2 * math.sqrt(2 * k * m)) > 0.3  # the skyhook's share


def _run(rig, n, seed=0):
    rng = np.random.default_rng(seed)
    zg = np.cumsum(rng.normal(0, 2e-5, (2, n)), axis=1)        # a random walk track [m]
    zg -= np.linspace(0, 1, n) * zg[:, -1:]
    acc = tick_function(rig).mapaccum("run", n, [0], [0])
    _, y = acc(np.zeros(rig.plant.nx + rig.controller.nx), zg, np.zeros((2, n)),
               np.zeros((len(rig.exogenous_inputs), n)), rig.parameter_values)
    return np.asarray(y)


def test_sampled_skyhook_at_1khz_closes_the_loop_like_the_continuous_one():
    n = 8000
    passive = _run(build_active_rig(sampled=False, overrides={
        "actuator.skyhook_vertical": 0.0}), n)
    cont = _run(build_active_rig(sampled=False), n)
    samp = _run(build_active_rig(sampled=True), n)
    ac = 4  # channel ac

    def rms(y):
        return float(np.sqrt(np.mean(y[ac] ** 2)))

    assert rms(cont) < 0.8 * rms(passive)           # the skyhook does something
    assert abs(rms(samp) / rms(cont) - 1) < 0.02     # the 1 ms hold is nearly continuous
    # docs/rig.md states these numbers (parsed here, to their rounding)
    m = re.search(r"lowers the r\.m\.s\. of `ac` from (\d+\.\d+) to (\d+\.\d+) m/s² "
                  r"\(−(\d+) %\)\. The same law sampled at 1 kHz gives (\d+\.\d+) m/s² "
                  r"\(within (\d+\.\d+) %\)", _doc())
    assert m
    for stated, value in zip(m.groups(), (rms(passive), rms(cont),
                                          100 * (1 - rms(cont) / rms(passive)), rms(samp),
                                          100 * abs(rms(samp) / rms(cont) - 1))):
        _same(stated, value)


def test_sampled_open_loop_and_missing_gain_are_refused_in_one_line():
    from hldesign.parameters import ParameterSet

    with pytest.raises(ParameterError, match="open-loop"):
        SecondaryActuators("open-loop", sampled=True)
    ps = load_parameter_set("krri2021_reduced")
    bare = ParameterSet(name="bare", values={k: v for k, v in ps.values.items()
                                             if k != "actuator"})
    with pytest.raises(ParameterError, match="actuator.skyhook_vertical"):
        rig_actuator_parameters(bare, "vertical")


def _doc() -> str:
    """docs/rig.md with its line breaks folded."""
    return " ".join((ROOT / "docs" / "rig.md").read_text("utf-8").split())


def _same(stated: str, value: float) -> None:
    """``stated`` is ``value`` rounded to the digits shown."""
    digits = len(stated.partition(".")[2])
    assert abs(float(stated) - value) <= 0.5 * 10.0**-digits + 1e-12, (stated, value)


def test_docs_state_the_computed_damping_ratios():
    """docs/rig.md's voice-coil numbers, parsed, equal the library's to their rounding."""
    text = _doc()
    same = _same

    def stated(pattern):
        m = re.search(pattern, text)
        assert m, pattern
        return m.groups()

    num = r"(\d+\.\d+)"
    f_b, f_p = stated(rf"bounce and pitch at {num} and {num} Hz")
    zb0, zp0, zb1, zp1 = stated(rf"ζ = {num} and {num} \(passive, c = 1 % k\) to {num} "
                                rf"and {num} with the skyhook")
    zs0, zy0, zs1, zy1 = stated(rf"Sway and yaw go from {num} and {num} to {num} and {num}")
    for direction, (a0, b0, a1, b1) in (("vertical", (zb0, zp0, zb1, zp1)),
                                        ("lateral", (zs0, zy0, zs1, zy1))):
        key = f"actuator.skyhook_{direction}"
        passive = _carbody_modes(build_active_rig(direction=direction, sampled=False,
                                                  overrides={key: 0.0}))
        active = _carbody_modes(build_active_rig(direction=direction, sampled=False))
        for s, lam in zip((a0, b0), passive):
            same(s, -lam.real / abs(lam))
        for s, lam in zip((a1, b1), active):
            same(s, -lam.real / abs(lam))
        if direction == "vertical":
            for s, lam in zip((f_b, f_p), passive):
                same(s, abs(lam) / (2 * math.pi))


def test_rig_logs_carry_optional_actuator_columns_and_old_logs_stay_valid(tmp_path):
    """fa1/fa2 [N] and ia1/ia2 [A] round-trip through write/read; a log without them
    reads as before; an implausible current is refused naming the column."""
    from dataclasses import replace

    from hldesign.errors import LogFormatError
    from hldesign.rig.logs import COLUMNS, RigLog, read_rig_log, write_rig_log

    n = 50
    t = np.arange(n) * 1e-3
    base = {c: 1e-4 * np.sin(2 * np.pi * 3 * t + i) for i, c in enumerate(COLUMNS[1:])}
    log = RigLog(t=t, **base, sample_rate_hz=1000.0)
    old = read_rig_log(write_rig_log(log, tmp_path / "old.csv"))
    assert old.optional == {}
    np.testing.assert_allclose(old.as_array(), log.as_array(), rtol=1e-8, atol=1e-15)
    fa = 5.0 * np.cos(2 * np.pi * 3 * t)
    act = replace(log, optional={"fa1": fa, "ia1": fa / (2 * 4.0)})
    back = read_rig_log(write_rig_log(act, tmp_path / "active.csv"))
    assert list(back.optional) == ["fa1", "ia1"]
    np.testing.assert_allclose(back.column("fa1"), fa, rtol=1e-8)
    np.testing.assert_allclose(back.column("ia1"), fa / 8.0, rtol=1e-8)
    np.testing.assert_allclose(back.as_array(), log.as_array(), rtol=1e-8, atol=1e-15)
    bad = replace(log, optional={"ia2": np.full(n, 500.0)})
    with pytest.raises(LogFormatError, match="column 'ia2' = 500 A"):
        read_rig_log(write_rig_log(bad, tmp_path / "bad.csv"))
