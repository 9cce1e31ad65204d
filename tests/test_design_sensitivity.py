"""Exact sensitivities used by the tuner against central finite differences."""

import numpy as np
import pytest

from hldesign.design import SensitivityRun, sensitivity_report
from hldesign.irregularity import TrackIrregularity
from hldesign.model import build_capsule_model
from hldesign.simulation import simulate

PARS = ["primary.vertical_stiffness", "primary.lateral_damping", "secondary.vertical_damping"]


@pytest.fixture(scope="module")
def model():
    return build_capsule_model("kisilowski2020", layout="3d", guideway="flexible")


def test_trajectory_sensitivities_match_central_differences(model):
    irr = TrackIrregularity.from_psd(level="low", seed=5, wavelength_min=3.0)
    v, dt, dist = 1000 / 3.6, 5e-4, 150.0
    outs = ["gap_vertical_front_left", "gap_lateral_rear_right", "acc_carbody_vertical_front"]
    run = SensitivityRun(model, v, irr, dt, PARS, outs, distance=dist)
    p = model.parameter_values.copy()
    Y, dY = run.run(p)
    for j, name in enumerate(PARS):
        i = model.parameter_index(name)
        h = 1e-5
        res = []
        for sgn in (1, -1):
            r = simulate(model, v, irr, dt=dt, distance=dist, fade_in=0.0,
                         parameters={name: p[i] * np.exp(sgn * h)})
            res.append(np.vstack([r[n] for n in outs]))
        fd = (res[0] - res[1]) / (2 * h)  # d y / d ln p
        # rows that do not depend on the parameter: compare against the output's own size
        scale = np.maximum(np.max(np.abs(fd), axis=1, keepdims=True),
                           1e-6 * np.max(np.abs(Y), axis=1, keepdims=True))
        assert np.max(np.abs(dY[:, :, j] - fd) / scale) < 1e-4, name
    # the outputs themselves are those of the independent simulation
    r = simulate(model, v, irr, dt=dt, distance=dist, fade_in=0.0)  # same unfaded track
    np.testing.assert_allclose(Y[0], r[outs[0]], atol=1e-12)


def test_normalised_sensitivity_report_matches_differences(model):
    irr = TrackIrregularity.from_psd(level="low", seed=6, wavelength_min=3.0)
    v, dt, dist = 1000 / 3.6, 5e-4, 200.0
    name = "primary.lateral_stiffness"
    # the report's sensitivities of the compared parameter do not depend on which others
    # are carried beside it (each is its own forward sensitivity); the default list (every
    # non-zero parameter) is checked on a smaller model below
    rep = sensitivity_report(model, v, irr, dt=dt, distance=dist, parameters=PARS + [name])
    h = 1e-4
    vals = []
    for sgn in (1, -1):
        r = sensitivity_report(model, v, irr, dt=dt, distance=dist, parameters=[name],
                               design={name: model.parameter_values[model.parameter_index(name)]
                                       * np.exp(sgn * h)})
        vals.append((r["comfort"]["value"], r["peak_gap"]["gap_lateral_front_left"]["value"]))
    fd_c = (np.log(vals[0][0]) - np.log(vals[1][0])) / (2 * h)
    fd_g = (np.log(vals[0][1]) - np.log(vals[1][1])) / (2 * h)
    assert rep["comfort"]["d_ln"][name] == pytest.approx(fd_c, rel=1e-3, abs=1e-6)
    assert rep["peak_gap"]["gap_lateral_front_left"]["d_ln"][name] == pytest.approx(
        fd_g, rel=1e-3, abs=1e-6)


def test_default_report_carries_every_non_zero_parameter():
    # on the rigid-guideway model (18 parameters): generating ~27 sensitivities of the
    # flexible model costs most of a minute, whatever the distance
    model = build_capsule_model("kisilowski2020", guideway="rigid")
    irr = TrackIrregularity.from_psd(level="low", seed=6, wavelength_min=3.0)
    rep = sensitivity_report(model, 1000 / 3.6, irr, dt=5e-4, distance=20.0)
    p = model.parameter_values
    expected = [n for n, v in zip(model.parameter_names, p) if v != 0.0]
    # a zero parameter has no logarithmic sensitivity and is left out
    assert rep["parameters"] == expected and set(PARS) <= set(expected)
    for n in PARS:
        assert np.isfinite(rep["comfort"]["d_ln"][n])


def test_fused_kernel_and_schedule_paths_give_the_same_sensitivities(model, monkeypatch):
    """The fused kernel (step, its Jacobian-vector products and the outputs in one
    generated function) against the schedule path (separate loop and output pass)."""
    from hldesign.design import sensitivity
    from hldesign.simulation import crossing

    irr = TrackIrregularity.from_psd(level="low", seed=5, wavelength_min=3.0)
    args = (model, 1000 / 3.6, irr, 5e-4, PARS[:2], ["gap_vertical_front_left",
                                                      "acc_carbody_vertical_front"])
    fused = SensitivityRun(*args, distance=100.0, fused=True)
    assert fused._plan is not None and fused.schedule is None
    plain = SensitivityRun(*args, distance=100.0)
    assert plain._plan is None and plain.schedule is not None
    with monkeypatch.context() as m:  # fused, but a track the kernel cannot take
        m.setattr(crossing, "plan_for", lambda *a, **k: None)
        sensitivity._SIM_CACHE.clear()
        fallback = SensitivityRun(*args, distance=100.0, fused=True)
    assert fallback._plan is None
    np.testing.assert_array_equal(fallback.run(model.parameter_values.copy())[1],
                                  plain.run(model.parameter_values.copy())[1])
    p = model.parameter_values.copy()
    (Yf, dYf), (Yp, dYp) = fused.run(p), plain.run(p)
    for a, b in ((Yf, Yp), (dYf, dYp)):
        assert a.shape == b.shape
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b))
