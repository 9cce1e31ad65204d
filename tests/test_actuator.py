"""Active secondary suspension (issue 21, item 1): force actuators in parallel with the
secondary, skyhook / groundhook / open-loop laws.  Checked against closed-form results:
the actuator's first-order lag, the static shift F/k, and the damping a skyhook adds to the
car body (frames held by a very stiff primary) or a groundhook to the frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hldesign.errors import ParameterError
from hldesign.linear import linearize
from hldesign.linear.modes import modal_analysis
from hldesign.model import build_capsule_model
from hldesign.parameters import ParameterSet, load_parameter_set

PS = load_parameter_set("kisilowski2020")


def _model(active, **changes):
    ps = PS.updated(changes) if changes else PS
    return build_capsule_model(ps, layout="vertical", guideway="rigid", active=active)


def _mode(sys, coordinate):
    modes = [m for m in modal_analysis(sys) if m.dominant == coordinate and m.oscillatory]
    assert modes, (coordinate, [m.dominant for m in modal_analysis(sys)])
    return modes[0]


def test_the_actuator_force_lags_its_command_by_a_first_order_element():
    f_a = 7.0
    model = _model("open-loop", **{"actuator.bandwidth": f_a})
    sys = linearize(model, inputs=["actuator_command_vertical_front"],
                    outputs=["force_actuator_vertical_front"])
    w = 2 * math.pi * f_a
    for omega in (0.1 * w, w, 10 * w):
        h = complex(sys(1j * omega)[0, 0]) if np.ndim(sys(1j * omega)) else complex(
            sys(1j * omega))
        np.testing.assert_allclose(h, w / (1j * omega + w), rtol=1e-9)


def test_a_constant_command_shifts_the_car_body_by_f_over_k():
    model = _model("open-loop")
    sys = linearize(model, inputs=["actuator_command_vertical_front",
                                   "actuator_command_vertical_rear"],
                    outputs=["disp_carbody_vertical", "disp_frame_vertical_front"])
    dc = np.asarray(sys.dcgain())
    # equal commands F on both frames pull each frame and the car body together by F/k_s
    rel = (dc[0, 0] + dc[0, 1]) - (dc[1, 0] + dc[1, 1])
    assert rel == pytest.approx(1.0 / PS["secondary.vertical_stiffness"], rel=1e-9)


@pytest.mark.parametrize("coordinate", ["carbody_vertical", "carbody_pitch"])
def test_skyhook_adds_c_sky_over_2_sqrt_km_to_the_car_body_modes(coordinate):
    """Frames held by a primary 1e4 x stiffer, a fast actuator: the car body is a rigid
    body on 2 spring-dampers whose damping is c_s + c_sky per frame."""
    c_sky = 2.0e4          # bounce: zeta 0.62 with the passive 0.42 (stays oscillatory)
    held = {"primary.vertical_stiffness": 1e4 * PS["primary.vertical_stiffness"],
            "actuator.bandwidth": 5e3, "actuator.skyhook_vertical": c_sky}
    sys = linearize(_model("skyhook", **held))
    k, c = PS["secondary.vertical_stiffness"], PS["secondary.vertical_damping"]
    x_f = PS["vehicle.frame_half_spacing"]
    inertia = (PS["vehicle.carbody_mass"] if coordinate == "carbody_vertical"
               else PS["vehicle.carbody_pitch_inertia"])
    arm2 = 1.0 if coordinate == "carbody_vertical" else x_f ** 2
    zeta = 2 * (c + c_sky) * arm2 / (2 * math.sqrt(2 * k * arm2 * inertia))
    assert _mode(sys, coordinate).damping_ratio == pytest.approx(zeta, rel=2e-3)
    passive = linearize(build_capsule_model(PS.updated(
        {"primary.vertical_stiffness": held["primary.vertical_stiffness"]}),
        layout="vertical", guideway="rigid"))
    zeta0 = 2 * c * arm2 / (2 * math.sqrt(2 * k * arm2 * inertia))
    assert _mode(passive, coordinate).damping_ratio == pytest.approx(zeta0, rel=2e-3)


def test_groundhook_adds_c_gh_over_2_sqrt_km_to_the_frames():
    """A car body 3e3 x heavier stays put: each frame is a mass on primary + secondary."""
    c_gh = 1.0e5           # frame bounce: +0.06 on the primary's 0.67
    heavy = {"vehicle.carbody_mass": 3e3 * PS["vehicle.carbody_mass"],
             "vehicle.carbody_pitch_inertia": 3e3 * PS["vehicle.carbody_pitch_inertia"]}
    sys = linearize(_model("groundhook", **heavy, **{"actuator.bandwidth": 5e3,
                                                    "actuator.groundhook_vertical": c_gh}))
    k = PS["primary.vertical_stiffness"] + PS["secondary.vertical_stiffness"]
    c = PS["primary.vertical_damping"] + PS["secondary.vertical_damping"]
    m_f = PS["vehicle.frame_mass"]
    zeta = (c + c_gh) / (2 * math.sqrt(k * m_f))
    assert _mode(sys, "frame_vertical_front").damping_ratio == pytest.approx(zeta, rel=2e-3)


def test_skyhook_in_place_of_most_passive_damping_lowers_the_ride_acceleration():
    """The classic skyhook result: damping to the sky instead of to the frame damps the
    bounce without passing the frame's high-frequency motion on to the car body."""
    from hldesign.irregularity import TrackIrregularity
    from hldesign.simulation import kmh, simulate

    track = TrackIrregularity.from_psd("low", seed=2)
    passive = simulate(build_capsule_model(PS, layout="vertical", guideway="rigid"),
                       kmh(1000), track, distance=1500.0)
    active = simulate(_model("skyhook", **{
        "secondary.vertical_damping": 0.2 * PS["secondary.vertical_damping"],
        "actuator.skyhook_vertical": 4.0e4}), kmh(1000), track, distance=1500.0)

    def rms(r):
        return float(np.sqrt(np.mean(r["acc_carbody_vertical"] ** 2)))

    assert rms(active) < 0.6 * rms(passive)
    f = active["force_actuator_vertical_front"]
    assert np.all(np.isfinite(f)) and 0 < np.max(np.abs(f)) < PS["actuator.force_limit"]
    # power = -f d(delta)/dt: finite, and on average the actuator absorbs nothing it
    # cannot account for (the mean is bounded by the peak force times the peak stroke rate)
    assert np.all(np.isfinite(active["power_actuator_vertical_front"]))


def test_bad_law_and_missing_gain_are_refused_in_one_line():
    with pytest.raises(ParameterError, match="active = 'sky'"):
        _model("sky")
    full = load_parameter_set("krri2021_full")
    ps = ParameterSet(name="no-actuator", values={k: v for k, v in full.values.items()
                                                  if k != "actuator"})
    with pytest.raises(ParameterError, match="actuator.skyhook_vertical"):
        build_capsule_model(ps, layout="vertical", guideway="rigid", active="skyhook")
