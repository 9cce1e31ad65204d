"""The physical car-body identifier (default ``identify`` model) against independent references.

References: scipy's matrix exponential, the analytic steady-state response of a
base-excited oscillator, a second implementation of the rig
(:mod:`hldesign.rig.generator`: numba RK4 plant, any platform, delays, fed-back
noise, decimation) and the old hardware-in-the-loop model.
"""

import json
import math

import numpy as np
import pytest
from _shared import LOGS
from scipy.linalg import expm

from hldesign.cli.main import main
from hldesign.errors import ParameterError
from hldesign.identification.carbody import (
    CarBodyInput,
    _free_response,
    hermite_discretisation,
    simulate,
)
from hldesign.identification.identify import identify
from hldesign.identification.identify_physical import split_log
from hldesign.identification.smoother import smooth_motion
from hldesign.rig.generator import RigTruth, generate_log
from hldesign.rig.hil import simulate_hil
from hldesign.rig.logs import RigLog, read_rig_log, write_rig_log
from hldesign.rig.parameters import RigParameters

PARAMS = ("c_secondary", "k_secondary", "loadcell_gain")


def test_hermite_discretisation_matches_scipy_expm():
    k, c = 2500.0, 40.0
    for dt in (1e-3, 2e-3, 1e-2):
        Ad, B0, B1 = hermite_discretisation(k, c, dt)
        M = np.zeros((6, 6))
        M[0, 1], M[1, 0], M[1, 1], M[1, 2], M[1, 3] = 1, -k, -c, k, c
        M[2, 3] = M[3, 4] = M[4, 5] = 1
        E = expm(M * dt)
        h = dt
        T = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [-6 / h**2, -4 / h, 6 / h**2, -2 / h],
                      [12 / h**3, 6 / h**2, -12 / h**3, 6 / h**2]])
        Bu = E[:2, 2:] @ T
        np.testing.assert_allclose(Ad, E[:2, :2], atol=1e-12)
        np.testing.assert_allclose(np.hstack([B0, B1]), Bu, rtol=1e-10,
                                   atol=1e-12 * np.abs(Bu).max())
        P = _free_response(Ad, 30)
        np.testing.assert_allclose(P[:, :, 17], np.linalg.matrix_power(Ad, 17), atol=1e-12)


def test_carbody_response_matches_the_analytic_transmissibility():
    """Both units driven by the same sine: steady-state force = analytic complex amplitude.

    Bounce of the car body on two units (each k, c) under base motion
    ``u = A sin(w t)``: ``m zc'' = -2 (k (zc - u) + c (zc' - u'))`` gives
    ``F_unit = k (zc - u) + c (zc' - u') = -m zc'' / 2`` with
    ``zc = H u``, ``H = 2 (k + i w c) / (2 (k + i w c) - m w^2)``.
    """
    m, k, c, A = 10.0, 12500.0, 200.0, 1e-4
    dt = 1e-3
    t = np.arange(8000) * dt
    for f in (3.0, 8.0, 20.0):
        w = 2 * math.pi * f
        u, v = A * np.sin(w * t), A * w * np.cos(w * t)
        inp = CarBodyInput(u, v, u, v, dt, 0.9)
        Fs = simulate(inp, m, m * 2.6**2 / 12, k, c)
        H = 2 * (k + 1j * w * c) / (2 * (k + 1j * w * c) - m * w * w)
        F = (k + 1j * w * c) * (H - 1) * A * np.exp(1j * w * t) / 1j  # of A sin(w t)
        tail = slice(5000, None)  # transient decayed (zeta 0.4 bounce)
        np.testing.assert_allclose(Fs[0, tail], F.real[tail], atol=2e-5 * np.abs(F).max())
        np.testing.assert_allclose(Fs[1, tail], Fs[0, tail], atol=1e-12)


def test_smoother_recovers_velocity_and_noise_level():
    dt = 1e-3
    t = np.arange(6000) * dt
    rng = np.random.default_rng(3)
    z = sum(a * np.sin(2 * math.pi * f * t + p) for a, f, p in
            ((3e-5, 1.3, 0.1), (1e-5, 5.0, 1.0), (3e-6, 17.0, 2.0)))
    v = sum(a * 2 * math.pi * f * np.cos(2 * math.pi * f * t + p) for a, f, p in
            ((3e-5, 1.3, 0.1), (1e-5, 5.0, 1.0), (3e-6, 17.0, 2.0)))
    s = smooth_motion(z + rng.normal(0, 1e-6, t.size), dt)
    assert s.sigma_meas == pytest.approx(1e-6, rel=0.05)
    inner = slice(200, -200)
    assert np.std(s.z[inner] - z[inner]) < 0.4e-6  # better than the raw reading
    raw = np.gradient(z + rng.normal(0, 1e-6, t.size), dt)  # differencing the reading
    assert np.std(s.v[inner] - v[inner]) < 0.1 * np.std(v)
    assert np.std(s.v[inner] - v[inner]) < 0.1 * np.std(raw[inner] - v[inner])
    # the stated posterior accuracy is the real one (within a factor 2)
    assert 0.5 < np.std(s.v[inner] - v[inner]) / s.sigma_v < 2.0


def test_generator_agrees_with_the_hil_model_on_the_example_rig():
    """Two implementations of the spec's example rig give the same noise-free response.

    The generator (numba RK4 at 50 us, exact zero-order-hold bogie, readings at
    the tick) and :func:`hldesign.rig.hil.simulate_hil` (exact zero-order-hold
    plant, RK4 bogie, readings after the step) differ in integrators and
    in sub-sample timing conventions, so sample-by-sample they differ by a few
    per cent; the physics must agree: r.m.s. of every channel within 3 %, the
    dominant frequency of the forces within 2 %, and the time histories within
    5 % of their r.m.s.
    """
    from hldesign.rig.hil import peak_frequency

    truth = RigTruth(noise={"zb": 0.0, "F": 0.0, "ac": 0.0}, feedback_noise=False)
    lg = generate_log(truth, "vertical", duration=6.0, seed=4)
    y = simulate_hil(RigParameters.design("vertical", c_secondary=200.0), lg.t, lg.zg1, lg.zg2)
    for c in ("zb1", "zb2", "F1", "F2", "ac"):
        ref = np.sqrt(np.mean(y[c] ** 2))
        assert np.sqrt(np.mean(lg.column(c) ** 2)) == pytest.approx(ref, rel=0.03), c
        assert np.sqrt(np.mean((y[c] - lg.column(c)) ** 2)) < 0.05 * ref, c
    assert peak_frequency(lg.F1, lg.dt) == pytest.approx(peak_frequency(y["F1"], lg.dt),
                                                         rel=0.02)


@pytest.fixture(scope="module")
def hard_rig_fit():
    """One rig with every imperfection the old model could not take at once."""
    truth = RigTruth(k_secondary=11000.0, c_secondary=160.0, loadcell_gain=0.97,
                     platform=((13.0, 0.45), 0.002), force_delay=2.5e-3, command_delay=1.2e-3,
                     decimation=2, noise={"zb": 1e-6, "F": 0.05, "ac": 2e-3},
                     offsets=(0.2, -0.1))
    log = generate_log(truth, "vertical", duration=10.0, seed=21)
    return truth, log, identify([log])


def test_hard_rig_recovered_within_acceptance(hard_rig_fit):
    """Platform 13 Hz/0.45 + a 2 ms lag (3rd order), 2.5/1.2 ms delays, 50 mN fed-back
    noise, a 500 Hz log of a 1 kHz controller, load-cell offsets: c within 5 %,
    k and gain within 2 % (issue 12), the truth inside the reported intervals."""
    truth, log, res = hard_rig_fit
    assert log.metadata["controller_rate_hz"] == "1000" and log.sample_rate_hz == 500
    for n, tol in zip(PARAMS, (0.05, 0.02, 0.02), strict=True):
        assert res.estimates[n] == pytest.approx(getattr(truth, n), rel=tol), n
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, (n, res.estimates[n], res.ci95[n])
    assert res.adequate is True
    assert res.interval == "robust"
    off = next(iter(res.nuisance.values()))["offsets"]
    assert off["F1"] == pytest.approx(0.2, abs=0.01) and off["F2"] == pytest.approx(-0.1, abs=0.01)


def test_result_json_has_adequacy_and_both_intervals(hard_rig_fit, tmp_path):
    _, _, res = hard_rig_fit
    p = res.to_json(tmp_path / "fit.json")
    d = json.loads(p.read_text())
    assert d["adequate"] is True and d["model"] == "carbody"
    assert set(d["ci95_fisher"]) == set(d["ci95_robust"]) == set(PARAMS)
    for n in PARAMS:  # robust never narrower than Fisher
        assert (d["ci95_robust"][n][1] - d["ci95_robust"][n][0]
                >= d["ci95_fisher"][n][1] - d["ci95_fisher"][n][0] - 1e-12)
    assert "split_half" in d["diagnostics"] and "per_log" in d["diagnostics"]


def test_rig_that_changes_mid_run_is_flagged_inadequate(tmp_path, capsys):
    """Two halves of one log from rigs with k 10 % apart: the split-half check fails,
    the CLI warns and exits 1."""
    a = generate_log(RigTruth(k_secondary=12500.0), "vertical", duration=5.0, seed=2)
    b = generate_log(RigTruth(k_secondary=11250.0), "vertical", duration=5.0, seed=3)
    cols = {c: np.concatenate([a.column(c), b.column(c)]) for c in
            ("zg1", "zg2", "zb1", "zb2", "F1", "F2", "ac")}
    n = a.n_samples + b.n_samples
    log = RigLog(t=np.arange(n) * a.dt, direction="vertical", sample_rate_hz=1000.0,
                 metadata=dict(a.metadata), **cols)
    p = write_rig_log(log, tmp_path / "changed.csv")
    out = tmp_path / "fit.json"
    assert main(["identify", str(p), "--json", str(out)]) == 1
    err = capsys.readouterr().err
    assert "disagree on k_secondary" in err and "inadequate" in err
    d = json.loads(out.read_text())
    assert d["adequate"] is False and d["diagnostics"]["split_half"]["ok"] is False


def test_split_log_halves_cover_the_log():
    lg = generate_log(RigTruth(), "vertical", duration=1.0, seed=1)
    a, b = split_log(lg, 0), split_log(lg, 1)
    assert a.n_samples + b.n_samples == lg.n_samples
    np.testing.assert_array_equal(np.concatenate([a.F1, b.F1]), lg.F1)


def test_loop_model_refuses_a_decimated_log_with_a_clear_message():
    lg = generate_log(RigTruth(decimation=2), "vertical", duration=1.0, seed=1)
    with pytest.raises(ParameterError, match="controller_rate_hz 1000 differs"):
        identify([lg], model="loop")


def test_bad_requests_of_the_carbody_model():
    lg = generate_log(RigTruth(), "vertical", duration=1.0, seed=1)
    with pytest.raises(ParameterError, match="cannot estimate.*k_primary"):
        identify([lg], free=("k_primary",))
    with pytest.raises(ParameterError, match="only in the car-body model"):
        identify([lg], free=("friction_secondary",), model="loop")
    with pytest.raises(ParameterError, match="unknown model"):
        identify([lg], model="bogus")


# Tolerances: the example logs (regenerated December 2026) integrate the continuous plant,
# which the car-body model is; what remains is the output-error fit's platform-velocity
# bias and noise (docs/identification.md, "Example logs"): vertical c, k within 1 %, gain
# within 0.5 %; lateral within 0.2 %.  (The earlier logs' semi-implicit Euler plant read
# +1.4-2 % in k.)
EXAMPLE_TOL = {"vertical": {"c_secondary": 0.01, "k_secondary": 0.01, "loadcell_gain": 0.005},
               "lateral": {"c_secondary": 0.002, "k_secondary": 0.002, "loadcell_gain": 0.002}}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["example_vertical_1", "example_lateral_2_delayed"])
def test_example_logs_with_the_physical_model(name):
    log = read_rig_log(LOGS / f"{name}.csv")
    truth = json.loads((LOGS / "truth.json").read_text())[log.direction]
    res = identify([log], split_half=False, model="carbody")
    for n in PARAMS:
        assert res.estimates[n] == pytest.approx(truth[n], rel=EXAMPLE_TOL[log.direction][n])


def test_generator_platform_cascade_has_unit_dc_gain_and_the_right_poles():
    from hldesign.rig.generator import _platform_ss

    A, B, C = _platform_ss(((13.0, 0.45), 0.002))
    assert (-C @ np.linalg.solve(A, B))[0, 0] == pytest.approx(1.0, rel=1e-12)  # DC gain
    w = 2 * math.pi * 13.0
    expected = sorted([-1 / 0.002, -0.45 * w], key=abs)
    poles = np.linalg.eigvals(A)
    assert sorted(set(np.round(poles.real, 6)), key=abs) == pytest.approx(expected, rel=1e-6)
    assert np.max(np.abs(poles.imag)) == pytest.approx(w * math.sqrt(1 - 0.45**2), rel=1e-9)


@pytest.mark.parametrize("friction", [0.05, 0.2])
def test_secondary_friction_is_flagged(friction):
    """Smooth Coulomb friction (v0 0.1 mm/s) in both units, absent from the default model:
    the fit must not pass as adequate (friction score test, residual colour, or an
    incredible bounce damping ratio), the warning names friction, and the reported
    intervals (envelope with a friction-included refit) cover the true c, k, gain."""
    log = generate_log(RigTruth(friction=friction), "vertical", duration=5.0, seed=8)
    res = identify([log], split_half=False)
    assert res.adequate is False
    assert any("friction" in w for w in res.diagnostics["warnings"])
    # the reported intervals span the friction-included refit too, and cover the truth
    truth = RigTruth(friction=friction)
    assert "friction_fit" in res.diagnostics
    for n in PARAMS:
        lo, hi = res.ci95[n]
        assert lo <= getattr(truth, n) <= hi, n


def test_a_fit_that_hits_max_iter_is_flagged_not_raised_or_passed_off():
    """Levenberg-Marquardt stopped by --max-iter: the result is reported as inadequate,
    with a warning naming --max-iter, and the status says it did not converge."""
    log = read_rig_log(LOGS / "example_vertical_1.csv")
    res = identify([log], split_half=False, model="carbody", max_iter=1)
    assert res.adequate is False
    warns = " ".join(res.diagnostics["warnings"])
    assert "--max-iter 1" in warns and "not a fit" in warns
