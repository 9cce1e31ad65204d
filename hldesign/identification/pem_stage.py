"""The prediction-error stage of :func:`hldesign.identification.identify_physical.identify_carbody`.

An adequate output-error fit of the car body (:mod:`hldesign.identification.carbody_fit`) is
refined by the prediction-error fit of :mod:`hldesign.identification.carbody_pem` (car body on a
digitally commanded platform, Kalman innovations of all channels), which removes the
stiffness bias of the reconstructed platform velocity.  Three outcomes
(:func:`prediction_error_stage`):

* ``"accepted"`` — converged and within :data:`AGREE_SE` output-error robust standard
  errors of the output-error fit: its estimates are reported;
* ``"disagrees"`` — converged, further than :data:`AGREE_SE` standard errors but within
  :data:`MAX_RELATIVE_SHIFT` of the output-error estimates.  That is the size of the
  output-error fit's known structural bias on fast platforms (5-7 % in k at 30-40 Hz,
  issue 22), so the refinement's estimates are reported and the interval is the
  envelope of both fits' (the caller does that and says so);
* ``"rejected"`` — did not converge, failed numerically, or moved further than
  :data:`MAX_RELATIVE_SHIFT` (another optimum of the platform model): the output-error
  estimates stand.

Both fits are in the diagnostics.
"""

from __future__ import annotations

import math
import time

import numpy as np

from hldesign.identification.carbody_fit import CHANNELS
from hldesign.identification.carbody_pem import (
    PEM_FREE,
    PEMError,
    controller_decimation,
    fit_carbody_pem,
)
from hldesign.identification.status import CONVERGED, NO_DECREASE

__all__ = ["AGREE_SE", "MAX_RELATIVE_SHIFT", "prediction_error_stage", "eligible",
           "stiffness_starts"]

#: The refined estimate is used when it lies within this many robust standard errors of
#: the output-error fit's (the two differ by the velocity bias, ~1 of those; more means
#: the platform model found a different optimum).
AGREE_SE = 4.0
#: Largest relative move of a physical parameter from the output-error estimate that is
#: still read as the output-error fit's structural bias (up to 5-7 % in k on 30-40 Hz
#: platforms) rather than another optimum of the platform model (k -25 % at 7.7 Hz).
MAX_RELATIVE_SHIFT = 0.10
_Z95 = 1.959964
#: Longest log the stage takes [samples] and its memory per sample [bytes]: the innovation
#: sensitivities of one mode (up to 13 coordinates x 3 channels), the other mode's and
#: the per-sample scores (16), in float64, with a factor 2 for temporaries.
MAX_SAMPLES = 1_000_000
BYTES_PER_SAMPLE = 2 * 8 * (13 * 3 + 11 * 2 + 16)
#: Scoring outcomes whose estimates are used.
ACCEPTED_STATUS = (CONVERGED, NO_DECREASE)


def _ci(est: dict, free, se) -> dict:
    return {n: (est[n] - _Z95 * float(s), est[n] + _Z95 * float(s))
            for n, s in zip(free, se, strict=True)}


def _without_drift(log, nuisance: dict):
    """``log`` with the output-error fit's linear sensor drifts (about the mid-time)
    removed from ``F1, F2, ac``: the refinement's offsets are constant."""
    import dataclasses

    drift = nuisance.get("drift_per_s") or {}
    if not any(drift.values()):
        return log
    tc = np.arange(log.n_samples) * log.dt
    tc = tc - tc.mean()
    return dataclasses.replace(log, **{c: np.asarray(log.column(c), float) - drift[c] * tc
                                       for c in CHANNELS if drift.get(c)})


def eligible(free, logs) -> str | None:
    """``None`` if the stage applies to this request, else the reason it does not."""
    bad = [n for n in free if n not in PEM_FREE]
    if bad:
        return f"not for free parameters {bad} (only {', '.join(PEM_FREE)})"
    longest = max((lg.n_samples for lg in logs), default=0)
    if longest > MAX_SAMPLES:
        mib = longest * BYTES_PER_SAMPLE / 2**20
        return (f"a log of {longest} samples needs ~{mib:.0f} MiB of innovation "
                f"sensitivities (limit {MAX_SAMPLES} samples per log): split it into "
                "shorter logs (they are fitted jointly)")
    for lg in logs:
        try:
            controller_decimation(lg)
        except ValueError as exc:
            return str(exc)
    return None


#: Fitted bounce damping ratio above which the output-error stiffness is a biased start
#: (:func:`stiffness_starts`; the plausibility checks probe the same ratio).
OVERDAMPED_START_ZETA = 0.9


def stiffness_starts(fitted: dict, logs) -> tuple:
    """Starting ``k_secondary`` of the refinement relative to the output-error estimate.

    ``(1.0,)`` unless the fitted bounce damping ratio ``zeta_b = c / sqrt(2 k m)`` exceeds
    :data:`OVERDAMPED_START_ZETA`.  Then the output-error k carries the platform-velocity
    bias through the large damper (``c tau a_rel``, read as stiffness ``dk/k ~ 2 zeta_b
    omega_b tau``, +3-9 % measured), and started from it the refinement's platform ends in
    a basin of its own (damping ratio 2.1-2.4, k +3-7 %) while from the true k it
    converges to the true servo with k -0.4 % (issue 22, rig ratio 1.07 / 30 Hz).  So
    it also starts at ``1 - d`` and ``1 - 2 d`` with ``d = zeta_b omega_b T`` (half the
    whole-sample structural floor, ``T`` the longest sample interval); the likelihood
    chooses among them.

    Parameters
    ----------
    fitted : dict
        Output-error ``k_secondary`` [N/m], ``c_secondary`` [N s/m], ``m_carbody`` [kg].
    logs : list of RigLog
        The fitted logs (their sample intervals [s]).

    Returns
    -------
    tuple of float
        Relative starting stiffnesses [-], the output-error one first.
    """
    k, c, m = (float(fitted.get(n, 0.0)) for n in ("k_secondary", "c_secondary",
                                                    "m_carbody"))
    if not (k > 0 and m > 0 and c > 0):
        return (1.0,)
    zeta = c / math.sqrt(2.0 * k * m)
    if zeta <= OVERDAMPED_START_ZETA:
        return (1.0,)
    d = zeta * math.sqrt(2.0 * k / m) * max(lg.dt for lg in logs)
    return (1.0, 1.0 - d, 1.0 - 2.0 * d)


def _shift_limits(free, starts) -> dict:
    """Largest relative move from the output-error estimate read as its bias, per name:
    :data:`MAX_RELATIVE_SHIFT`, and for ``k_secondary`` of an overdamped fit (more than one
    of :func:`stiffness_starts`) at least the stiffness bias scale the starts span
    (``1.5 x 2 d``: ``2 d`` is the whole-sample floor; +12.4 % measured at ``2 d`` = 10.6 %)."""
    out = {n: MAX_RELATIVE_SHIFT for n in free}
    if len(starts) > 1 and "k_secondary" in out:
        out["k_secondary"] = max(MAX_RELATIVE_SHIFT, 1.5 * (1.0 - starts[-1]))
    return out


def prediction_error_stage(logs, free, fitted: dict, fixed, fit, se_oe, max_iter: int):
    """Run the refinement; return ``(outcome, estimates, se, cov, record)``.

    Parameters
    ----------
    logs : list of RigLog
    free : tuple of str
    fitted : dict
        The output-error estimates and the fixed values (SI).
    fixed : RigParameters
        Geometry.
    fit : hldesign.identification.carbody_fit.CarBodyFit
        The output-error fit (starting offsets and noise levels).
    se_oe : numpy.ndarray
        Its reported (robust) standard errors.
    max_iter : int
        Scoring iteration limit.

    Returns
    -------
    outcome : {"accepted", "disagrees", "rejected"}
        See the module docstring.
    estimates : dict
    se : numpy.ndarray
        ``sqrt(max(robust, Fisher))`` variances of the refinement.
    cov : numpy.ndarray
        Its robust covariance (Fisher where that is larger on the diagonal).
    record : dict
        For ``diagnostics["prediction_error"]``.
    """
    t0 = time.perf_counter()
    logs = [_without_drift(lg, fit.nuisance[j]) for j, lg in enumerate(logs)]
    offsets = [tuple(fit.nuisance[j]["offsets"][c] for c in CHANNELS) for j in range(len(logs))]
    sigmas = []
    for j in range(len(logs)):
        R = fit.residuals[j]
        sm = fit.smoothing[j]
        sigmas.append((0.5 * (sm["zb1"]["sigma_meas"] + sm["zb2"]["sigma_meas"]),
                       float(np.std(np.r_[R[0], R[1]])), float(np.std(R[2]))))
    values = {n: float(fitted[n]) for n in free}
    values["m_carbody"] = float(fitted["m_carbody"])
    try:
        starts = stiffness_starts(fitted, logs)
        pem = fit_carbody_pem(logs, free, values, fixed.unit_offset, fixed.carbody_length,
                              offsets=offsets, sigmas=sigmas, max_iter=max_iter,
                              stiffness_starts=starts)
    except (PEMError, np.linalg.LinAlgError, ValueError, OverflowError,
            FloatingPointError) as exc:  # never a crash of identify: the stage is rejected
        est = {n: float(fitted[n]) for n in free}
        return "rejected", est, np.asarray(se_oe, float), np.diag(np.asarray(se_oe) ** 2), {
            "rejected": str(exc), "time_s": time.perf_counter() - t0}
    var = np.maximum(np.diag(pem.cov_robust), np.diag(pem.cov_fisher))
    se = np.sqrt(var)
    cov = pem.cov_robust.copy()
    sd_r = np.sqrt(np.abs(np.diag(cov)))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd_r, sd_r)
    cov = corr * np.outer(se, se) if np.all(sd_r > 0) else np.diag(var)
    est = {n: float(v) for n, v in zip(free, pem.estimates, strict=True)}
    shift = {n: (est[n] - fitted[n]) / s for n, s in zip(free, se_oe, strict=True)}
    record = {
        "estimates": est,
        "stderr": {n: float(s) for n, s in zip(free, se, strict=True)},
        "ci95": _ci(est, free, se),
        "ci95_fisher": _ci(est, free, np.sqrt(np.diag(pem.cov_fisher))),
        "ci95_sandwich": _ci(est, free, np.sqrt(np.diag(pem.cov_robust))),
        "ci95_robust": _ci(est, free, se),  # never narrower than Fisher
        "output_error_estimates": {n: float(fitted[n]) for n in free},
        "shift_in_output_error_se": {n: float(v) for n, v in shift.items()},
        "agree_limit_se": AGREE_SE,
        "platform": pem.nuisance, "innovation_whiteness": pem.whiteness,
        "status": pem.status, "iterations": pem.iterations,
        "evaluations": pem.evaluations, "nll": pem.nll,
        "time_s": time.perf_counter() - t0,
    }
    ok_num = all(math.isfinite(v) and v > 0 for v in est.values()) and np.all(np.isfinite(se))
    if pem.status not in ACCEPTED_STATUS or not ok_num:
        record["rejected"] = f"the scoring did not converge ({pem.status})"
        return "rejected", est, se, cov, record
    worst = max(abs(v) for v in shift.values())
    rel = {n: est[n] / float(fitted[n]) - 1.0 for n in free}
    record["relative_shift"] = rel
    limit = _shift_limits(free, starts)
    record["max_relative_shift"] = limit
    big = max(rel, key=lambda n: abs(rel[n]) / limit[n])
    if abs(rel[big]) > limit[big]:
        record["rejected"] = (f"it moved {big} by {100 * rel[big]:+.1f} % ({worst:.1f} "
                              f"output-error standard errors; limit "
                              f"{100 * limit[big]:.3g} %): the platform model found "
                              "another optimum")
        return "rejected", est, se, cov, record
    if worst > AGREE_SE:
        record["disagreement"] = (f"it moved {worst:.1f} output-error standard errors "
                                  f"(limit {AGREE_SE:g}; {big} {100 * rel[big]:+.2f} %)")
        return "disagrees", est, se, cov, record
    return "accepted", est, se, cov, record
