"""The engine against published and closed-form solutions (docs/design-brief.md,
"Reference results")."""

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from hldesign.model.reference import (
    beam_parameter_set,
    build_moving_force_model,
    build_sprung_mass_model,
)
from hldesign.simulation import kmh, simulate
from hldesign.simulation.equilibrium import static_equilibrium

L, MASS, E, I2 = 25.0, 3500.0, 35.748e9, 0.543244
FORCE = 1.0e5


def f1():
    return (math.pi / L) ** 2 * math.sqrt(E * I2 / MASS) / (2 * math.pi)


def static_deflection():
    return FORCE * L**3 / (48 * E * I2)


# Fryba (1972, 1999): constant force on a simply supported beam, undamped, mid-span DAF
FRYBA = [(0.1, 1.0965), (0.3, 1.4105), (0.5, 1.7054), (0.617, 1.7317), (1.0, 1.5481),
         (2.0, 0.9489)]


@pytest.fixture(scope="module")
def undamped_force_model():
    return build_moving_force_model(beam_parameter_set(L, MASS, E, I2, 0.0), FORCE, n_modes=10)


@pytest.mark.parametrize("alpha, daf", FRYBA)
def test_fryba_dynamic_amplification_undamped(undamped_force_model, alpha, daf):
    v = alpha * 2 * f1() * L
    res = simulate(undamped_force_model, v)
    assert res.span_peak_deflection[0] / static_deflection() == pytest.approx(daf, rel=0.01)


def modal_series_peak(alpha, zeta, n_modes=10):
    """Mid-span peak from the modal equations solved independently (point force)."""
    v = alpha * 2 * f1() * L
    omega = np.array([(k * math.pi / L) ** 2 * math.sqrt(E * I2 / MASS)
                      for k in range(1, n_modes + 1)])
    t_exit = L / v
    t_end = t_exit + 1.5 * 2 * math.pi / omega[0]

    def rhs(t, y):
        q, qd = y[:n_modes], y[n_modes:]
        k = np.arange(1, n_modes + 1)
        load = -2 * FORCE / (MASS * L) * np.sin(k * math.pi * v * t / L) * (t <= t_exit)
        return np.concatenate([qd, load - 2 * zeta * omega * qd - omega**2 * q])

    sol = solve_ivp(rhs, (0, t_end), np.zeros(2 * n_modes), max_step=2e-4, rtol=1e-10,
                    atol=1e-14, t_eval=np.linspace(0, t_end, 20001))
    mid = np.array([math.sin(k * math.pi / 2) for k in range(1, n_modes + 1)]) @ sol.y[:n_modes]
    return -mid.min()


@pytest.mark.parametrize("alpha", [0.5, 1.0, 2.0])
def test_fryba_damped_matches_modal_series(alpha):
    zeta = 0.05
    model = build_moving_force_model(beam_parameter_set(L, MASS, E, I2, zeta), FORCE, 10)
    res = simulate(model, alpha * 2 * f1() * L)
    assert res.span_peak_deflection[0] == pytest.approx(modal_series_peak(alpha, zeta), rel=0.01)
    undamped = dict(FRYBA)[alpha] * static_deflection()
    assert res.span_peak_deflection[0] < undamped  # damping lowers the peak


def test_each_span_of_a_series_responds_like_a_single_span(undamped_force_model):
    """A moving force loads spans independently: window shifts and free decay stitched right."""
    ps = beam_parameter_set(L, MASS, E, I2, 0.0, span_count=3)
    model = build_moving_force_model(ps, FORCE, n_modes=10)
    v = 2.0 * 2 * f1() * L
    res = simulate(model, v)
    single = simulate(undamped_force_model, v).span_peak_deflection[0]
    # spans enter at instants off the time grid: the sampled peaks differ at O(dt^2)
    np.testing.assert_allclose(res.span_peak_deflection, single, rtol=1e-4)
    assert single / static_deflection() == pytest.approx(0.9489, rel=0.01)


def test_static_point_load_at_midspan():
    model = build_moving_force_model(beam_parameter_set(L, MASS, E, I2, 0.0), FORCE, n_modes=15)
    x, u = static_equilibrium(model, L / 2)
    y = np.asarray(model.function("outputs")(x, u, model.parameter_values)).ravel()
    mid = y[model.output_names.index("deflection_midspan_slot0")]
    assert -mid == pytest.approx(static_deflection(), rel=1e-4)


def test_sprung_mass_biggs_yang_yau():
    """Biggs / Yang & Yau: 25 m span, 5750 kg on 1.595e6 N/m at 100 km/h: ~2.41 mm."""
    ps = beam_parameter_set(25.0, 2303.0, 2.87e9, 2.90, 0.0)
    peaks = []
    for n in (5, 10):
        model = build_sprung_mass_model(ps, 5750.0, 1.595e6, n_modes=n)
        peaks.append(simulate(model, kmh(100.0), dt=2e-4).span_peak_deflection[0])
    assert peaks[1] == pytest.approx(peaks[0], rel=2e-3)  # converged in modes
    assert peaks[1] * 1e3 == pytest.approx(2.41, rel=0.02)


def midspan_influence(x, span=L, ei=E * I2):
    """Mid-span deflection under a unit downward point load at x (Maxwell reciprocity)."""
    a = min(x, span - x)
    return a * (3 * span**2 - 4 * a**2) / (48 * ei)


def test_capsule_at_rest_deflects_the_span_by_its_weight():
    from hldesign.model import build_capsule_model

    model = build_capsule_model("kisilowski2020", layout="3d", modes_per_span=9)
    ps = model.parameter_set
    x, u = static_equilibrium(model, 12.5)  # capsule centred on span 0
    y = dict(zip(model.output_names,
                 np.asarray(model.function("outputs")(x, u, model.parameter_values)).ravel()))
    g = ps["environment.gravity"]
    per_frame = g * (0.5 * ps["vehicle.carbody_mass"] + ps["vehicle.frame_mass"])
    lm = ps["magnets.length"]
    expected = 0.0
    x_f = ps["vehicle.frame_half_spacing"]
    for centre in (12.5 + x_f, 12.5 - x_f):
        expected += quad(lambda s: per_frame / lm * midspan_influence(s),
                         centre - lm / 2, centre + lm / 2)[0]
    assert -y["deflection_midspan_slot0"] == pytest.approx(expected, rel=1e-3)
    # the weight is carried by the suspension preload: gaps unchanged, body follows the beam
    for name in ("gap_vertical_front_left", "gap_vertical_rear_right"):
        assert abs(y[name]) < 1e-12
    frames = [y["disp_frame_vertical_front"], y["disp_frame_vertical_rear"]]
    assert y["disp_carbody_vertical"] == pytest.approx(np.mean(frames), rel=1e-9)
    assert y["force_vertical_front_left"] == pytest.approx(per_frame / 2, rel=1e-12)


def test_moving_force_energy_balance():
    """Undamped span under a moving constant force: the beam's energy equals the work of
    the force, W = integral of -P dw/dt at the load point (material velocity)."""
    from hldesign.simulation.schedule import build_schedule

    model = build_moving_force_model(beam_parameter_set(L, MASS, E, I2, 0.0), FORCE, n_modes=6)
    v = 0.8 * 2 * f1() * L
    dt = 1e-4
    res = simulate(model, v, distance=0.9 * L, start_position=0.0, dt=dt, keep_states=True)
    beam = model.beam
    q = res.states[beam.q_index[0]]
    qd = res.states[beam.q_index[0] + model.n_q]
    omega = beam.omega[:, None]
    modal_mass = 0.5 * MASS * L
    energy = 0.5 * modal_mass * np.sum(qd**2 + omega**2 * q**2, axis=0)
    sched = build_schedule(model, v, dt, res.t.size - 1, 0.0)
    shapes = np.array([sched.u_start[model.input_index(f"shape_load_s0_m{k + 1}")]
                       for k in range(beam.n_modes)])
    power = -FORCE * np.sum(qd * shapes, axis=0)
    work = np.concatenate([[0.0], np.cumsum(0.5 * dt * (power[1:] + power[:-1]))])
    assert energy.max() > 0
    np.testing.assert_allclose(energy, work, atol=1e-5 * energy.max())
