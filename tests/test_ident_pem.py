"""The prediction-error (Kalman) fit of the car body on a commanded platform.

References: a brute-force fine-step integration of the continuous model with the held
command (for the exact discretisation), the closed-form covariance of integrated white
noise, the innovation property of the Kalman predictor (white, covariance S) on data
drawn from the state-space model, central differences of the likelihood (for the
scores), and logs of the independent rig generator (:mod:`hldesign.rig.generator`).
"""

import math

import numpy as np
import pytest

from hldesign.identification import pem_stage
from hldesign.identification.carbody_pem import (
    _NN,
    _Problem,
    controller_decimation,
    fit_carbody_pem,
)
from hldesign.identification.identify import identify
from hldesign.identification.platform_kalman import (
    _continuous,
    gaussian_nll,
    innovations,
    mode_transition,
    steady_predictor,
)
from hldesign.identification.status import CONVERGED, NO_DECREASE
from hldesign.rig.generator import RigTruth, generate_log

PARAMS = ("k_secondary", "c_secondary", "loadcell_gain")


def _rk4_held(kk, kc, w, z, h, D, phi, x0, substeps=400):
    """Deterministic part by classical RK4 on a fine grid, command reset at the ticks."""
    A = _continuous(kk, kc, w, z)
    T = h / D
    ticks = [phi * T + i * T for i in range(D)]
    x = np.array(x0, float)
    dt = h / (D * substeps * 3)
    edges = sorted(set([0.0] + ticks + [h]))
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if any(abs(a - tk) < 1e-15 for tk in ticks):
            x[4] = x[5]
        n = max(1, int(round((b - a) / dt)))
        s = (b - a) / n
        for _ in range(n):
            k1 = A @ x
            k2 = A @ (x + 0.5 * s * k1)
            k3 = A @ (x + 0.5 * s * k2)
            k4 = A @ (x + s * k3)
            x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    if any(abs(h - tk) < 1e-15 for tk in ticks):
        x[4] = x[5]
    return x


@pytest.mark.parametrize("D,phi", [(1, 0.0), (1, 0.37), (2, 0.8)])
def test_transition_matches_fine_integration_with_held_command(D, phi):
    kk, kc, w, z, h = 2500.0, 25.0, 2 * math.pi * 28, 0.44, 2e-3
    Phi, Q = mode_transition(kk, kc, w, z, 0.0, 0.0, h, D, phi)
    rng = np.random.default_rng(3)
    for _ in range(3):
        x0 = rng.normal(size=8)
        np.testing.assert_allclose(Phi @ x0, _rk4_held(kk, kc, w, z, h, D, phi, x0),
                                   rtol=1e-8, atol=1e-9)
    assert np.all(Q == 0)


def test_process_noise_of_the_commanded_motion_is_integrated_white_noise(monkeypatch):
    """The (s, s', s'') block of Q over one interval equals the closed form of white jerk
    (intensity q) plus white acceleration (intensity qa) through a triple integrator
    (without the integrators' 0.05 Hz leak, which the closed form does not have)."""
    from hldesign.identification import platform_kalman

    monkeypatch.setattr(platform_kalman, "LEAK", 0.0)
    q, qa, h = 3.0, 0.5, 1e-3
    _, Q = mode_transition(100.0, 1.0, 100.0, 0.7, q, qa, h, 1, 0.5)
    ref = q * np.array([[h**5 / 20, h**4 / 8, h**3 / 6],
                        [h**4 / 8, h**3 / 3, h**2 / 2],
                        [h**3 / 6, h**2 / 2, h]])
    ref[:2, :2] += qa * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
    np.testing.assert_allclose(Q[5:, 5:], ref, rtol=1e-9)
    # the held command got s at the tick: its variance is s's at that instant
    assert Q[4, 4] == pytest.approx(q * (h / 2) ** 5 / 20 + qa * (h / 2) ** 3 / 3, rel=1e-9)


def test_predictor_innovations_are_white_with_covariance_S():
    """Data drawn from the discrete model itself: innovations uncorrelated in time and
    with sample covariance S (the defining property of the steady-state predictor)."""
    Phi, Q = mode_transition(2500.0, 25.0, 2 * math.pi * 20, 0.7, 1e-2, 1e-7, 1e-3, 1, 0.3)
    C = np.zeros((3, 8))
    C[0, 2] = 1.0
    C[1, :4] = (2.5e4, 500.0, -2.5e4, -500.0)
    C[2, :4] = (-2.5e3, -50.0, 2.5e3, 50.0)
    R = np.diag([5e-13, 2e-4, 4e-6])
    rng = np.random.default_rng(7)
    n = 40000
    Lq = np.linalg.cholesky(Q + 1e-30 * np.eye(8))
    x = np.zeros(8)
    y = np.empty((n, 3))
    for k in range(n):
        y[k] = C @ x + rng.normal(size=3) * np.sqrt(np.diag(R))
        x = Phi @ x + Lq @ rng.normal(size=8)
    PhiK, S = steady_predictor(Phi, Q, C, R)
    e = innovations(y, Phi, PhiK, C, np.zeros(3))[500:]
    Se = e.T @ e / e.shape[0]
    np.testing.assert_allclose(np.diag(Se), np.diag(S), rtol=0.05)
    Li = np.linalg.inv(np.linalg.cholesky(S))
    u = e @ Li.T
    for lag in (1, 2, 5):
        rho = (u[lag:].T @ u[:-lag]) / u.shape[0]
        assert np.max(np.abs(rho)) < 4.5 / math.sqrt(u.shape[0]), lag


@pytest.fixture(scope="module")
def fast_platform_log():
    """The rig that biased the output-error stiffness most (28 Hz / 0.44 platform, 500 Hz
    log of a 1 kHz controller, delays, fed-back noise)."""
    truth = RigTruth(k_secondary=14591.8, c_secondary=236.3, loadcell_gain=1.0473,
                     platform=((27.99, 0.441),), force_delay=1.25e-3, command_delay=1.84e-3,
                     decimation=2, noise={"zb": 1e-6, "F": 0.0287, "ac": 2e-3})
    return truth, generate_log(truth, "vertical", duration=10.0, seed=501)


def test_scores_match_central_differences_of_the_likelihood(fast_platform_log):
    truth, lg = fast_platform_log
    vals = dict(m_carbody=10.0, **{n: getattr(truth, n) for n in PARAMS})
    pr = _Problem([lg], PARAMS, vals, 0.9, 2.6)
    q = np.r_[np.ones(3), np.zeros(_NN)]
    nu = q[3:]
    nu[3:6] = np.log([1e-6, 0.03, 2e-3])
    nu[6], nu[7] = math.log(0.02), math.log(2e-5)
    nu[8], nu[9], nu[10] = math.log(2 * math.pi * 25), math.log(0.4), 0.3
    nu[11], nu[12] = nu[6] - 14, nu[7] - 14
    total, grad, info, scores = pr.derivatives(q)
    assert total == pytest.approx(pr.nll(q), rel=1e-12)
    for i in (0, 1, 2, 3 + 4, 3 + 8):
        h = 1e-4 if i < 3 else 1e-3
        dq = np.zeros_like(q)
        dq[i] = h
        fd = (pr.nll(q + dq) - pr.nll(q - dq)) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=2e-3, abs=1e-3 * np.sqrt(info[i, i])), i
    assert np.all(np.linalg.eigvalsh(info) > 0)


def test_fisher_information_matches_the_observed_curvature(fast_platform_log):
    """At the maximum-likelihood point the expected information of Gaussian innovations
    equals the observed one (the Hessian of the negative log-likelihood) up to sampling
    error: checked on k, c and the gain by central second differences."""
    truth, lg = fast_platform_log
    vals = dict(m_carbody=10.0, **{n: getattr(truth, n) for n in PARAMS})
    fit = fit_carbody_pem([lg], PARAMS, vals, 0.9, 2.6)
    assert fit.status == CONVERGED
    vals = dict(m_carbody=10.0, **dict(zip(PARAMS, fit.estimates, strict=True)))
    pr = _Problem([lg], PARAMS, vals, 0.9, 2.6)
    q = np.r_[np.ones(3), _nuisance_vector(fit.nuisance[0])]
    _, _, info, _ = pr.derivatives(q)
    for i in range(3):
        h = 0.3 / math.sqrt(info[i, i])  # a third of a standard error
        dq = np.zeros_like(q)
        dq[i] = h
        hess = (pr.nll(q + dq) - 2 * pr.nll(q) + pr.nll(q - dq)) / h**2
        assert hess == pytest.approx(info[i, i], rel=0.15), i


def _nuisance_vector(nu: dict) -> np.ndarray:
    """Internal nuisance coordinates from a PEMFit.nuisance record."""
    o = nu["offsets"]
    return np.array([(o["F1"] + o["F2"]) / 1e-2, (o["F1"] - o["F2"]) / 1e-2, o["ac"] / 1e-2,
                     math.log(nu["sigma"]["zb"]), math.log(nu["sigma"]["F"]),
                     math.log(nu["sigma"]["ac"]), math.log(nu["jerk_intensity"]["sym"]),
                     math.log(nu["jerk_intensity"]["anti"]),
                     math.log(2 * math.pi * nu["platform_hz"]),
                     math.log(nu["platform_zeta"]), nu["tick_phase"],
                     math.log(nu["acceleration_intensity"]["sym"]),
                     math.log(nu["acceleration_intensity"]["anti"])])


def test_two_logs_share_the_physical_parameters():
    """Gradient of a two-log problem against central differences, in a shared and in the
    second log's own coordinates; the per-log score blocks cover their own columns."""
    logs = [generate_log(RigTruth(platform=((25.0, 0.5),)), "vertical", duration=2.0,
                         seed=s) for s in (3, 4)]
    vals = dict(m_carbody=10.0, k_secondary=12500.0, c_secondary=125.0, loadcell_gain=1.0)
    pr = _Problem(logs, PARAMS, vals, 0.9, 2.6)
    base = np.zeros(_NN)
    base[3:6] = np.log([1e-6, 0.01, 2e-3])
    base[6], base[7] = math.log(0.02), math.log(1e-5)
    base[8], base[9], base[10] = math.log(2 * math.pi * 22), math.log(0.5), 0.2
    base[11], base[12] = base[6] - 14, base[7] - 14
    q = np.r_[1.0, 1.0, 1.0, base, base]
    _, grad, info, scores = pr.derivatives(q)
    assert [s[0].tolist() for s in scores] == [
        [0, 1, 2] + list(range(3, 3 + _NN)), [0, 1, 2] + list(range(3 + _NN, 3 + 2 * _NN))]
    assert np.all(info[3:3 + _NN, 3 + _NN:] == 0)  # the logs' nuisances do not interact
    for i, h in ((1, 1e-4), (3 + _NN + 4, 1e-3), (3 + _NN + 8, 1e-3)):
        dq = np.zeros_like(q)
        dq[i] = h
        fd = (pr.nll(q + dq) - pr.nll(q - dq)) / (2 * h)
        assert grad[i] == pytest.approx(fd, rel=2e-3, abs=1e-3 * np.sqrt(info[i, i])), i


def test_the_phase_start_does_not_decide_the_optimum(monkeypatch):
    """The likelihood has local minima in the tick phase (a single start at 0.5 ended 17
    below the optimum on this log): with the multi-start and the phase profile, starts at
    phase 0, 0.125 and 0.5 reach the same likelihood and the same k to 0.1 SE."""
    from hldesign.identification import carbody_pem

    lg = generate_log(RigTruth(), "vertical", duration=3.0, seed=1)
    vals = dict(m_carbody=10.0, k_secondary=12500.0, c_secondary=125.0, loadcell_gain=1.0)
    fits = []
    for grid in ((0.0,), (0.125,), (0.5,)):
        monkeypatch.setattr(carbody_pem, "GRID_PHASE", grid)
        fits.append(fit_carbody_pem([lg], PARAMS, vals, 0.9, 2.6))
    se_k = math.sqrt(fits[0].cov_fisher[0, 0])
    for f in fits:
        assert f.status == CONVERGED
        assert f.nll == pytest.approx(fits[0].nll, abs=0.1)
        assert abs(f.estimates[0] - fits[0].estimates[0]) < 0.1 * se_k


def test_identical_platform_readings_do_not_crash_identify():
    """zb1 == zb2 (no pitch motion at all): the refinement is rejected or used, never a
    crash of identify."""
    lg = generate_log(RigTruth(), "vertical", duration=3.0, seed=2)
    lg.zb2 = lg.zb1.copy()
    res = identify([lg], model="carbody", split_half=False)
    pe = res.diagnostics["prediction_error"]
    assert "rejected" in pe or pe["status"] in (CONVERGED, NO_DECREASE)
    for n in PARAMS:
        assert math.isfinite(res.estimates[n])


def _floored(res, n, lo, hi):
    """``(lo, hi)`` widened by the structural floor of ``n`` (identify_physical)."""
    f = res.diagnostics["structural_floor"]["relative_half_width"].get(n)
    if not f:
        return lo, hi
    e = res.estimates[n]
    return min(lo, e * (1 - f)), max(hi, e * (1 + f))


def test_fast_platform_stiffness_without_the_velocity_bias(fast_platform_log):
    """Output error on this log: k +2.38 % (over the 2 % limit; docs).  The prediction-error
    fit is reported, k within 1.5 % and c, gain within their limits, truth covered."""
    truth, lg = fast_platform_log
    res = identify([lg], split_half=False)
    assert res.adequate is True
    pe = res.diagnostics["prediction_error"]
    assert "rejected" not in pe and pe["status"] in pem_stage.ACCEPTED_STATUS
    for n, tol in zip(PARAMS, (0.015, 0.05, 0.02), strict=True):
        t = getattr(truth, n)
        assert res.interval_kind[n].startswith("robust, prediction error")
        assert res.estimates[n] == pytest.approx(t, rel=tol), n
        lo, hi = res.ci95[n]
        assert lo <= t <= hi, (n, res.estimates[n], res.ci95[n])
        # reported: the envelope of the refinement's own and the output-error interval
        own, oe_ci = pe["ci95"][n], pe["output_error_ci95_robust"][n]
        assert (lo, hi) == _floored(res, n, min(own[0], oe_ci[0]), max(own[1], oe_ci[1]))
        assert tuple(res.ci95_robust[n]) == tuple(own)
        assert res.stderr[n] == pytest.approx((hi - lo) / (2 * 1.959964), rel=1e-12)
    oe = pe["output_error_estimates"]["k_secondary"]
    assert abs(res.estimates["k_secondary"] / truth.k_secondary - 1) < abs(
        oe / truth.k_secondary - 1)


def test_refinement_that_disagrees_is_reported_with_the_envelope(fast_platform_log,
                                                                 monkeypatch):
    """Beyond AGREE_SE but within the output-error fit's known bias: the refinement's
    estimates, the envelope of both intervals, a warning; the truth is covered."""
    truth, lg = fast_platform_log
    monkeypatch.setattr(pem_stage, "AGREE_SE", 0.0)
    res = identify([lg], split_half=False)
    pe = res.diagnostics["prediction_error"]
    assert pe["outcome"] == "disagrees" and "output-error standard errors" in pe["disagreement"]
    assert "disagreeing output-error fit" in res.interval_kind["k_secondary"]
    assert res.estimates["k_secondary"] == pe["estimates"]["k_secondary"]
    for n in PARAMS:
        lo, hi = res.ci95[n]
        own, oe = pe["ci95"][n], pe["output_error_ci95_robust"][n]
        assert (lo, hi) == _floored(res, n, min(own[0], oe[0]), max(own[1], oe[1]))
        assert lo <= getattr(truth, n) <= hi
    assert any("disagree" in w for w in res.diagnostics["warnings"])


def test_refinement_at_another_optimum_is_not_used_and_flags(fast_platform_log,
                                                              monkeypatch):
    """Moved beyond MAX_RELATIVE_SHIFT: output-error estimates, the envelope of both
    fits' intervals, flagged (neither structure is trusted alone)."""
    truth, lg = fast_platform_log
    monkeypatch.setattr(pem_stage, "MAX_RELATIVE_SHIFT", 1e-6)
    res = identify([lg], split_half=False)
    pe = res.diagnostics["prediction_error"]
    assert pe["outcome"] == "rejected" and "another optimum" in pe["rejected"]
    assert res.adequate is False
    assert res.interval_kind["k_secondary"].startswith(
        "robust, envelope with the rejected prediction-error fit")
    assert res.estimates["k_secondary"] == pe["output_error_estimates"]["k_secondary"]
    for n in PARAMS:
        lo, hi = res.ci95[n]
        assert lo <= min(pe["estimates"][n], pe["output_error_estimates"][n])
        assert hi >= max(pe["estimates"][n], pe["output_error_estimates"][n])
    assert any("prediction-error refinement rejected" in w
               for w in res.diagnostics["warnings"])


def test_controller_decimation_from_metadata():
    lg = generate_log(RigTruth(decimation=2), "vertical", duration=0.5, seed=1)
    assert controller_decimation(lg) == 2
    lg.metadata["controller_rate_hz"] = "750"
    with pytest.raises(ValueError, match="750 is not an integer multiple of "
                                         "sample_rate_hz 500"):
        controller_decimation(lg)
    assert "not an integer multiple" in pem_stage.eligible(PARAMS, [lg])
    for bad in ("nan", "inf", "abc"):
        lg.metadata["controller_rate_hz"] = bad
        assert "controller_rate_hz" in pem_stage.eligible(PARAMS, [lg])
        with pytest.raises(ValueError, match="controller_rate_hz"):
            controller_decimation(lg)
    lg.metadata.pop("controller_rate_hz")
    assert controller_decimation(lg) == 1


def test_a_log_too_long_for_the_refinement_is_skipped_with_the_reason(fast_platform_log,
                                                                     monkeypatch):
    _, lg = fast_platform_log
    monkeypatch.setattr(pem_stage, "MAX_SAMPLES", lg.n_samples - 1)
    why = pem_stage.eligible(PARAMS, [lg])
    assert f"a log of {lg.n_samples} samples" in why and "split it" in why
    res = identify([lg], split_half=False)
    assert res.diagnostics["prediction_error"] == {"skipped": why}
    # output-error estimates: k's interval carries the output-error structural floor
    assert res.interval_kind["k_secondary"] in ("robust", "robust, structural floor")
    assert res.diagnostics["structural_floor"]["timing_fraction_of_sample"] == 1.0
    lo, hi = res.ci95["k_secondary"]
    assert (lo, hi) == _floored(res, "k_secondary", lo, hi)


def test_fit_refuses_parameters_it_cannot_estimate(fast_platform_log):
    _, lg = fast_platform_log
    with pytest.raises(ValueError, match="cannot estimate.*m_carbody"):
        fit_carbody_pem([lg], ("m_carbody",), {"m_carbody": 10.0}, 0.9, 2.6)
    assert "not for free parameters" in pem_stage.eligible(("m_carbody",), [lg])


def test_gaussian_nll_is_the_log_density():
    rng = np.random.default_rng(0)
    S = np.array([[2.0, 0.3], [0.3, 0.5]])
    e = rng.normal(size=(50, 2))
    ref = -sum(  # scipy-free multivariate normal log density, constants removed
        -0.5 * ek @ np.linalg.solve(S, ek) - 0.5 * math.log(np.linalg.det(S)) for ek in e)
    assert gaussian_nll(e, S) == pytest.approx(ref, rel=1e-12)
