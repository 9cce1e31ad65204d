"""Guideway deck acceleration: the peak mid-span acceleration of every span.

Checked against the closed-form modal (Fryba) series of a constant force crossing
simply supported spans, undamped: mode k of a span of mass m per length obeys
``q_k'' + omega_k^2 q_k = -(2 P / (m L)) sin(Omega_k t)`` while the force is on it
(``Omega_k = k pi v / L``), then vibrates freely; the mid-span acceleration is
``sum_k sin(k pi / 2) q_k''``.  The deck check against its limit is tested on the
capsule's parameter set.
"""

import math

import numpy as np
import pytest

from hldesign.analysis.deck import DEFAULT_LIMIT, deck_acceleration_report
from hldesign.model.reference import beam_parameter_set, build_moving_force_model
from hldesign.simulation import simulate
from hldesign.simulation.result import SimulationResult

L, MASS, E, I2 = 25.0, 3500.0, 35.748e9, 0.543244
FORCE = 1.0e5
N_MODES = 3  # EN 1990 A2.4.4.2.1: modes up to the third (53 Hz here)


def omega(k):
    return (k * math.pi / L) ** 2 * math.sqrt(E * I2 / MASS)


def fryba_midspan_acceleration(t, v, n_modes=N_MODES):
    """Mid-span acceleration [m/s^2] of the undamped series, during the passage and after."""
    t_exit = L / v
    a = np.zeros_like(t)
    on, after = t <= t_exit, t > t_exit
    for k in range(1, n_modes + 1):
        w, W = omega(k), k * math.pi * v / L
        c = -2 * FORCE / (MASS * L) / (w**2 - W**2)
        # during: q = c (sin W t - (W / w) sin w t); q'' = c (-W^2 sin W t + W w sin w t)
        acc = np.where(on, c * (-W**2 * np.sin(W * t) + W * w * np.sin(w * t)), 0.0)
        q_e = c * (math.sin(W * t_exit) - W / w * math.sin(w * t_exit))
        v_e = c * (W * math.cos(W * t_exit) - W * math.cos(w * t_exit))
        tau = t - t_exit
        acc = acc + np.where(after, -w**2 * (q_e * np.cos(w * tau) + v_e / w * np.sin(w * tau)),
                             0.0)
        a += math.sin(k * math.pi / 2) * acc
    return a


@pytest.fixture(scope="module")
def series_model():
    ps = beam_parameter_set(L, MASS, E, I2, 0.0, span_count=3)
    return build_moving_force_model(ps, FORCE, n_modes=N_MODES)


# off the resonances alpha = k (the closed form divides by omega^2 - Omega^2); 0.94 and 1.88
# are the capsule's 1000 and 2000 km/h on the default 25 m spans
@pytest.mark.parametrize("alpha", [0.5, 0.94, 1.88])
def test_peak_deck_acceleration_matches_the_modal_series(series_model, alpha):
    f1 = omega(1) / (2 * math.pi)
    v = alpha * 2 * f1 * L
    res = simulate(series_model, v, dt=2e-4)
    # the undamped free vibration of modes k^2 omega_1 repeats every period of mode 1
    t = np.linspace(0.0, L / v + 2 * math.pi / omega(1), 400_001)
    exact = np.abs(fryba_midspan_acceleration(t, v)).max()
    # every span of the series sees the same passage (window shifts, free decay stitched)
    np.testing.assert_allclose(res.span_peak_acceleration, exact, rtol=5e-3)
    assert res.deck_acceleration().peak_vertical == pytest.approx(exact, rel=5e-3)


def test_deck_acceleration_scales_with_the_force_and_falls_with_stiffness(series_model):
    """Linear in the load; a stiffer deck (EI x 4) at the same alpha accelerates less."""
    f1 = omega(1) / (2 * math.pi)
    v = 0.94 * 2 * f1 * L
    base = simulate(series_model, v, dt=2e-4).span_peak_acceleration
    double = simulate(series_model, v, dt=2e-4,
                      parameters={"load.force": 2 * FORCE}).span_peak_acceleration
    np.testing.assert_allclose(double, 2 * base, rtol=1e-9)
    ps = beam_parameter_set(L, MASS, E, 4 * I2, 0.0, span_count=3)
    stiff = build_moving_force_model(ps, FORCE, n_modes=N_MODES)
    # same alpha: v doubles with f1; the series says the peak is the same multiple of
    # 2 P / (m L) (alpha fixes the shape): equal peaks
    fast = simulate(stiff, 2 * v, dt=1e-4).span_peak_acceleration
    np.testing.assert_allclose(fast, base, rtol=5e-3)
    # and at the same speed the stiffer deck is further from resonance and accelerates less
    slow = simulate(stiff, v, dt=1e-4).span_peak_acceleration
    assert slow.max() < base.min()


def test_capsule_deck_check_against_the_parameter_set_limit():
    from hldesign.model import build_capsule_model
    from hldesign.parameters import load_parameter_set

    ps = load_parameter_set("kisilowski2020")
    assert ps["design.guideway_deck_acceleration"] == DEFAULT_LIMIT
    model = build_capsule_model(ps, layout="vertical", guideway="flexible")
    res = simulate(model, 1000 / 3.6, distance=80.0, record="peaks")
    rep = res.deck_acceleration()
    assert rep.limit == 5.0 and "EN 1990" in rep.source
    assert rep.vertical.shape == (int(ps["guideway.span_count"]),)
    assert rep.peak_vertical > 0 and rep.usage == pytest.approx(rep.peak_vertical / 5.0)
    assert rep.exceeded == (rep.peak_vertical >= 5.0)
    # a limit in the metadata is the one used
    res.metadata["structural"]["design.guideway_deck_acceleration"] = 0.5 * rep.peak_vertical
    assert deck_acceleration_report(res).exceeded


def test_deck_peaks_survive_save_and_load(series_model, tmp_path):
    res = simulate(series_model, 60.0)
    back = SimulationResult.load(res.save(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.span_peak_acceleration, res.span_peak_acceleration)
    assert back.deck_acceleration().to_dict()["peak_vertical_m_s2"] == pytest.approx(
        res.deck_acceleration().peak_vertical)


@pytest.mark.parametrize("how", [{"record": "peaks", "chunk_steps": 97},
                                 {"integrator": "cvodes"}])
def test_every_run_path_tracks_the_same_deck_peak(series_model, how):
    """Blocks of a peaks run, and the input-schedule path (CVODES), give the full run's peaks."""
    v = 0.94 * 2 * omega(1) / (2 * math.pi) * L
    full = simulate(series_model, v, dt=5e-4).span_peak_acceleration
    other = simulate(series_model, v, dt=5e-4, **how).span_peak_acceleration
    np.testing.assert_allclose(other, full, rtol=2e-3)
