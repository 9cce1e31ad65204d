"""SC-EDS runs at varying speed (issue 19: the circuits follow the speed input v(t)).

* an EDS run along a constant-speed SpeedProfile is the constant-speed run (bit for
  bit, fused and schedule path), and the fused kernel's speed input equals the
  schedule's along an accelerating run;
* an accelerating EDS run on a rigid guideway: the air gap follows the quasi-static
  equilibrium of the closed form, ``F_c s(v(t)) exp(-2 k u) = F0``, at every instant,
  the drag ``F0 v_c / v(t)``, and the deviation from the quasi-static gap halves when the
  same speed change takes twice as long;
* a run that starts at rest starts on its landing wheels (no drop at t = 0) and lifts
  off at the closed-form lift-off speed;
* the linearisation at a given speed has the guidance stiffness ``K_inf s(v)`` of the
  closed form (the speed of the operating point);
* the command line runs ``simulate --magnets eds --speed-profile`` and ``linear --magnets
  eds`` (modes at the first speed: negatively damped above the characteristic speed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hldesign.irregularity import SineProfile, TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.model.eds import SPEED_INPUT, eds_liftoff_speed, speed_factor
from hldesign.parameters import load_parameter_set
from hldesign.simulation import crossing, simulate
from hldesign.simulation.compiled import have_compiler
from hldesign.simulation.speed_profile import SpeedProfile


def _model(layout="vertical"):
    ps = load_parameter_set("krri2021_full")
    return build_capsule_model(ps, layout=layout, guideway="rigid", magnets="eds"), ps


def _constants(ps):
    F0 = ps["environment.gravity"] * (0.5 * ps["vehicle.carbody_mass"]
                                      + ps["vehicle.frame_mass"])
    v_c = ps["eds.characteristic_speed"]
    F_c = F0 / speed_factor(ps["eds.design_speed"], v_c)
    k = ps["primary.vertical_stiffness"] / (2 * F0)
    return F0, F_c, k, v_c


def _quasi_static_gap(ps, v):
    """Air gap [m] at which the steady lift ``F_c s(v) exp(-2 k u)`` carries F0."""
    F0, F_c, k, v_c = _constants(ps)
    return ps["magnets.nominal_vertical_gap"] + np.log(F_c * speed_factor(v, v_c) / F0) / (2 * k)


@pytest.mark.parametrize("path", ["fused", "schedule"])
def test_constant_profile_eds_run_is_the_constant_speed_run(monkeypatch, path):
    if path == "schedule":
        monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    elif have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    m, _ps = _model()
    v = 1500 / 3.6
    irr = TrackIrregularity(vertical=SineProfile(2e-3, 40.0))
    kw = dict(distance=100.0, dt=1e-4, fade_in=10.0)
    base = simulate(m, v, irr, **kw)
    prof = simulate(m, SpeedProfile.constant(v), irr, **kw)
    assert set(base.channels) == set(prof.channels)
    for name in base.channels:
        np.testing.assert_array_equal(prof[name], base[name], err_msg=name)
    assert np.ptp(base["gap_vertical_front"]) > 1e-4  # the sine moves the gap


def test_accelerating_eds_run_fused_equals_schedule(monkeypatch):
    if have_compiler() is None:
        pytest.skip("no C compiler: no fused path")
    m, _ps = _model()
    irr = TrackIrregularity(vertical=SineProfile(2e-3, 40.0))
    prof = SpeedProfile.from_time_table([0.0, 0.2, 0.4], [100.0, 200.0, 150.0])
    kw = dict(duration=0.4, dt=1e-4, fade_in=10.0)
    fused = simulate(m, prof, irr, **kw)
    monkeypatch.setattr(crossing, "plan_for", lambda *a, **k: None)
    sched = simulate(m, prof, irr, **kw)
    for name in ("gap_vertical_front", "airgap_vertical_rear", "drag_front"):
        scale = np.max(np.abs(sched[name]))
        assert np.max(np.abs(fused[name] - sched[name])) <= 1e-11 * scale, name


def _ramp(v0, v1, T, knots=400):
    """v0 -> v1 in T [s] along a half cosine (a(t) starts and ends at zero)."""
    t = np.linspace(0.0, T, knots + 1)
    return SpeedProfile.from_time_table(t, v0 + (v1 - v0) * 0.5 * (1 - np.cos(np.pi * t / T)))


def test_accelerating_gap_and_drag_follow_the_quasi_static_closed_form():
    m, ps = _model()
    F0, _F_c, _k, v_c = _constants(ps)
    v0, v1 = 150 / 3.6, 250 / 3.6  # above lift-off (87 km/h): the wheels stay clear
    worst = []
    for T in (20.0, 40.0):
        r = simulate(m, _ramp(v0, v1, T), None, start_position=0.0, dt=1e-3)
        gap = _quasi_static_gap(ps, r["speed"])
        change = gap[-1] - gap[0]
        assert change > 5e-3  # the equilibrium gap opens by 9.1 mm between 150 and 250 km/h
        for frame in ("front", "rear"):
            err = np.abs(r[f"airgap_vertical_{frame}"] - gap)
            assert err[0] < 1e-12  # starts at the equilibrium of its start speed
            for tt in np.linspace(0.0, T, 9):
                i = min(int(np.searchsorted(r.t, tt)), r.t.size - 1)
                assert err[i] < 5e-3 * change, (T, tt, err[i])  # measured 2.8e-3 (T = 20 s)
            # the steady drag of the quasi-static state: F_z v_c / v with F_z = F0
            np.testing.assert_allclose(r[f"drag_{frame}"], F0 * v_c / r["speed"], rtol=1e-3)  # 2e-4
            assert np.max(r[f"force_wheel_{frame}"]) < 1e-6 * F0
        worst.append(np.max(np.abs(r["airgap_vertical_front"] - gap)) / change)
    # quasi-static limit: half the rate of change, about half the deviation
    assert worst[1] < 0.6 * worst[0], worst


def test_run_from_rest_starts_on_the_wheels_and_lifts_off_at_the_closed_form_speed():
    m, ps = _model()
    F0, F_c, k, v_c = _constants(ps)
    open_w = ps["eds.wheel_gap"] - ps["magnets.nominal_vertical_gap"]
    v_lo = eds_liftoff_speed(F0, F_c, k, v_c, open_w)  # 87 km/h
    prof = _ramp(0.0, 2.0 * v_lo, 30.0)
    r = simulate(m, prof, None, start_position=0.0, dt=1e-3)
    kw = ps["eds.wheel_stiffness"]  # per frame = per set in the vertical layout
    wheel = r["force_wheel_front"]
    assert wheel[0] == pytest.approx(F0, rel=1e-9)  # at rest the wheels carry the load
    assert ps["eds.wheel_gap"] - r["airgap_vertical_front"][0] == pytest.approx(F0 / kw,
                                                                                rel=1e-3)
    assert np.max(np.abs(r["acc_frame_vertical_front"][:50])) < 1e-6  # no drop at t = 0
    # lift-off: the wheel force falls below 1 % of F0 close to v_lo (quasi-static)
    i = int(np.argmax(wheel < 0.01 * F0))
    assert r["speed"][i] == pytest.approx(v_lo, rel=0.05)
    assert np.max(wheel[r["speed"] > 1.2 * v_lo]) < 1e-6 * F0


def test_linearisation_speed_sets_the_guidance_stiffness():
    from hldesign.linear import linearize

    m, ps = _model("lateral")
    v_d, v_c = ps["eds.design_speed"], ps["eds.characteristic_speed"]
    k_inf = ps["primary.lateral_stiffness"] / speed_factor(v_d, v_c)
    for v in (30.0, 100.0, v_d):
        sys = linearize(m, speed=v)
        assert SPEED_INPUT not in sys.input_labels
        op = sys.operating_point
        assert op.u[m.input_names.index(SPEED_INPUT)] == v
        A = np.asarray(sys.A)
        names = m.state_names
        iz, ia = names.index("frame_lateral_front"), names.index("frame_lateral_front_rate")
        ic = [i for i, n in enumerate(names) if n.startswith("eds_") and n.endswith("_front")]
        dJ = -np.linalg.solve(A[np.ix_(ic, ic)], A[ic, iz])  # circuits in steady state
        stiffness = -ps["vehicle.frame_mass"] * (A[ia, iz] + A[ia, ic] @ dJ)
        stiffness -= ps["secondary.lateral_stiffness"]
        assert stiffness == pytest.approx(k_inf * speed_factor(v, v_c), rel=1e-9)


def test_cli_simulate_eds_along_a_speed_profile(tmp_path, capsys):
    from importlib.resources import files

    from hldesign.cli.main import main

    # the seed-000 capsule (3-D) with an SC-EDS primary: wheels where the clearance ends
    base = (files("hldesign.parameters") / "data" / "kisilowski2020.toml").read_text()
    toml = tmp_path / "eds3d.toml"
    toml.write_text(base + "\n[eds]\ndesign_speed = 277.77777777777777\n"
                    "characteristic_speed = 10.0\nwheel_gap = 0.002\n"
                    "wheel_stiffness = 5.0e9\nwheel_damping = 4.0e6\n")
    csv = tmp_path / "v.csv"
    csv.write_text("t,v\n0,50\n0.3,60\n")
    rc = main(["simulate", "--parameters", str(toml), "--guideway", "rigid", "--magnets",
               "eds", "--irregularity", "none", "--speed-profile", str(csv), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "speed profile" in out and "EDS law" in out and "no contact" in out
    assert math.isfinite(float(out.split("worst")[1].split()[1]))


def test_force_demand_of_a_peaks_run_that_keeps_only_the_wheel_force():
    m, ps = _model()
    F0 = _constants(ps)[0]
    r = simulate(m, _ramp(150 / 3.6, 160 / 3.6, 1.0), None, start_position=0.0, dt=1e-3,
                 record="peaks", keep_channels=["force_wheel_front"])
    assert "force_vertical_front" not in r.channels  # only its statistics
    rep = r.force_demand()  # the total force's range from the statistics (wheels clear)
    assert rep.sets["front"]["vertical"]["max_N"] == pytest.approx(F0, rel=1e-2)


def test_cli_linear_eds_modes_at_the_first_speed_are_negatively_damped(tmp_path, capsys):
    """Above the characteristic speed the circuit damping is negative (docs/model.md); the
    seed-001 set has no other damping, so its modes at 300 km/h are unstable (exit 1)."""
    import json

    from hldesign.cli.main import main

    out = tmp_path / "lin"
    rc = main(["linear", "--parameters", "krri2021_full", "--layout", "vertical",
               "--guideway", "rigid", "--magnets", "eds", "--speeds", "300", "1000",
               "--output-dir", str(out)])
    text = capsys.readouterr().out
    assert rc == 1 and "at 300 km/h" in text
    data = json.loads((out / "linear.json").read_text())
    assert set(data["frequency_responses"]) == {"300", "1000"}
    mech = [m for m in data["modes"] if not m["dominant"].startswith("eds_")]
    assert mech and all(m["damping_ratio"] < 0 for m in mech)
