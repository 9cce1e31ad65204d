"""Identification with the physical car-body model, with adequacy tests and honest intervals.

:func:`identify_carbody` is what :func:`hldesign.identification.identify.identify` runs by
default: :func:`hldesign.identification.carbody_fit.fit_carbody` on all logs, then

* the model-adequacy tests of :mod:`hldesign.identification.adequacy` per log and channel
  (residual colour in the car-body band against what the platform-smoothing
  error alone explains; Ljung–Box whiteness; chi-square against the spec's
  sensor noise) and a split-half check (the estimates from the first and the
  second half of every log must agree within 3.5 combined robust standard
  errors);
* intervals: the Fisher and the robust ones are both returned; the reported
  ``ci95`` is the robust one: the Newey–West (HAC) variance (never below
  Fisher) plus the square of the input-reconstruction shift of
  :func:`hldesign.identification.carbody_fit.input_sensitivity` (the smoothing error of
  the platform motion colours the residuals by construction and biases the
  estimates slightly, so Fisher intervals are too narrow even for a good model).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from hldesign.errors import ParameterError
from hldesign.identification.adequacy import band_excess, chi_square, whiteness
from hldesign.identification.carbody import FRICTION_VELOCITY
from hldesign.identification.carbody_fit import ACCEPT_STEP_SE, CARBODY_FREE, CHANNELS, fit_carbody
from hldesign.identification.newton_gain import NEWTON_BAND, newton_gain
from hldesign.identification.pem_stage import eligible as pem_eligible
from hldesign.identification.pem_stage import prediction_error_stage
from hldesign.identification.secondary_checks import (
    MOTION_LIMIT,
    STIFFNESS_FACTOR,
    ZETA_LIMIT,
    ZETA_MAX,
    physical_bounds,
    plausibility,
    secondary_motion,
)
from hldesign.identification.status import CONVERGED, ITERATION_LIMIT
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import RigParameters, gravity

__all__ = ["identify_carbody", "split_log", "COLOUR_LIMIT", "SPLIT_LIMIT"]

#: Largest accepted ratio of observed to expected residual power in the car-body band.
COLOUR_LIMIT = 1.5
#: Largest accepted split-half discrepancy [combined robust standard errors].
SPLIT_LIMIT = 3.5
#: Largest accepted |t| of the friction score test.
FRICTION_T_LIMIT = 4.0
#: Start of the friction-included refit of a friction-flagged fit [N] (from 0.1 N the fit
#: of a 1 N log ran into a degenerate minimum; 0.01 N recovers 0.05 and 0.2 N logs).
FRICTION_START = 0.01
#: Iteration limit of each of the two weighting rounds of a fit with friction (that refit,
#: or ``friction_secondary`` free): bounds its time (~0.05-0.1 s per iteration, 10 s log).
FRICTION_MAX_ITER = 30
#: Budget of model evaluations of the linear fit (a converging fit needs 20-40; a stuck
#: secondary drives c and k towards a rigid joint for hundreds): bounds its time.
LINEAR_MAX_EVALUATIONS = 200
#: Budget of model evaluations of a fit with friction (each ~15-35 ms for a 10 s log).
FRICTION_MAX_EVALUATIONS = 120
#: Relative step of the physical parameters taken as converged in a fit with friction.
FRICTION_STEP_TOL = 1e-4
#: One-sided friction score below which an otherwise adequate fit is probed with a
#: friction refit (friction > 0 gives t < 0); friction found there flags the fit.
FRICTION_T_PROBE = 2.0
#: A friction-model parameter counts as determined if its robust standard error is below
#: this fraction of its value (its 95 % interval then stays clear of zero).
REL_SE_LIMIT = 0.5
#: Friction [N] whose 95 % upper limit is below this is determined too: negligible (a
#: frictionless rig fitted with friction free has an estimate ~0 with a relative error
#: that the REL_SE_LIMIT rule could never pass).
FRICTION_NEGLIGIBLE = 0.01
#: Car-body band of the colour test [Hz].
BAND = (0.5, 30.0)
_Z95 = 1.959964
#: Sensor noise of the spec (for the chi-square diagnostic only).
SPEC_SIGMA = {"F1": 9.8e-3, "F2": 9.8e-3, "ac": 2e-3}


def split_log(log: RigLog, part: int, parts: int = 2) -> RigLog:
    """Return the ``part``-th of ``parts`` consecutive pieces of ``log``."""
    n = log.n_samples
    a, b = n * part // parts, n * (part + 1) // parts
    cols = {c: np.asarray(getattr(log, c))[a:b] for c in
            ("t", "zg1", "zg2", "zb1", "zb2", "F1", "F2", "ac")}
    return RigLog(direction=log.direction, sample_rate_hz=log.sample_rate_hz,
                  metadata=dict(log.metadata), scale=log.scale,
                  speed_kmh_full_scale=log.speed_kmh_full_scale, note=log.note,
                  path=None, **cols)


def _expected_excess(fit, j: int, values: dict, dt: float, floor_density: float) -> float:
    """Band excess that the platform-smoothing error alone would cause (channel F)."""
    sm = fit.smoothing[j]
    # with friction the unit's local damping is c + friction sech^2(dv / v0) / v0
    k, c = values["k_secondary"], values.get("c_effective", values["c_secondary"])
    var = np.mean([(k * s["sigma_z"]) ** 2 + (c * s["sigma_v"]) ** 2 for s in sm.values()])
    band_width = BAND[1] - BAND[0]
    return 1.0 + var / max(floor_density * band_width, 1e-300)


def _floor_density(x: np.ndarray, dt: float) -> float:
    """Two-sided white-noise level [unit^2/Hz] from the upper half of the spectrum."""
    n = x.size
    X = np.abs(np.fft.rfft(x - x.mean())) ** 2 / n * dt * 2
    f = np.fft.rfftfreq(n, dt)
    return float(np.median(X[f >= 0.25 / dt]))


def _adequacy(fit, logs, values):
    """Per-log diagnostics and warnings of a car-body fit."""
    per_log, warnings = [], []
    for j, log in enumerate(logs):
        R = fit.residuals[j]
        res = {c: R[i] for i, c in enumerate(CHANNELS)}
        white = whiteness(res, log.dt)
        chi = chi_square(res, SPEC_SIGMA)
        colour = {}
        for i, c in enumerate(CHANNELS):
            obs = band_excess(R[i], log.dt, BAND)
            if c in ("F1", "F2"):
                exp = _expected_excess(fit, j, values, log.dt, _floor_density(R[i], log.dt))
            else:  # ac: the smoothing error reaches it through 2/m_carbody
                exp_f = _expected_excess(fit, j, values, log.dt,
                                         _floor_density(R[i], log.dt)
                                         * values["m_carbody"] ** 2 / 2.0)
                exp = exp_f
            colour[c] = {"observed": obs, "expected": exp, "ratio": obs / exp,
                         "ok": bool(obs / exp <= COLOUR_LIMIT)}
            if not colour[c]["ok"]:
                warnings.append(
                    f"{log.name}: {c} residuals coloured near {white[c]['peak_hz']:.0f} Hz "
                    f"({obs / exp:.2f} x the expected level): secondary friction, a wrong "
                    "mass/geometry or a nonlinear unit? (try --free friction_secondary)")
        per_log.append({"log": log.name, "whiteness": white, "chi_square_spec_noise": chi,
                        "colour": colour})
    return per_log, warnings


def _friction_fit_options(max_iter: int) -> dict:
    """Options of every fit with friction: bounded work, a looser (but still far below
    the standard errors) step tolerance, two weighting rounds."""
    return {"max_iter": min(max_iter, FRICTION_MAX_ITER), "reweight_rounds": 2,
            "step_tol": FRICTION_STEP_TOL, "tol": 1e-8,
            "max_evaluations": FRICTION_MAX_EVALUATIONS, "accept_step_se": ACCEPT_STEP_SE}


#: Velocity scales [m/s] over which the friction refit profiles ``tanh(v / v0)``
#: (the one the score test points to first).
FRICTION_VELOCITIES = (1e-4, 3e-4, 1e-3)


def _cost(fit, sigma) -> float:
    """Sum of squared residuals of a car-body fit, weighted by the fixed ``sigma``."""
    return float(sum(np.sum((R[i] / sigma[c]) ** 2) for R in fit.residuals
                     for i, c in enumerate(CHANNELS)))


def _friction_envelope(logs, free, values, geometry, max_iter, fit, ci_r):
    """Refit with smooth Coulomb friction free; return the envelope of both fits' intervals.

    Used when the linear fit is flagged with a friction signature: the damping it
    reports has absorbed the friction, so the reported interval of every parameter is
    widened to span the friction-included fit's robust interval too (both models are
    candidates; the data flagged the linear one).  The refit's time is bounded
    (:func:`_friction_fit_options`); its intervals include the input-smoothing
    systematic term like the linear fit's.  Returns
    ``(ci_envelope, info, ff)``; ``ci_envelope`` is ``None`` if the friction fit
    failed or does not determine the secondary (``info`` says why).
    """
    from hldesign.errors import HLDesignError

    names = tuple(free) + ("friction_secondary",)
    first = (fit.friction_score or {}).get("velocity_scale", FRICTION_VELOCITY)
    scales = [first] + [v for v in FRICTION_VELOCITIES if v != first]
    ff, vals, profile, err = None, None, {}, None
    for v0 in scales:  # the velocity scale is profiled: the best cost wins
        trial = dict(values, friction_secondary=FRICTION_START, friction_velocity=v0)
        try:
            f = fit_carbody(logs, names, trial, geometry.unit_offset, geometry.carbody_length,
                            motion=fit.motion, **_friction_fit_options(max_iter))
        except HLDesignError as exc:
            err = str(exc)
            continue
        cost = _cost(f, fit.sigma)
        profile[float(v0)] = cost
        if ff is None or cost < profile[vals["friction_velocity"]]:
            ff, vals = f, trial
    if ff is None:
        return None, {"error": err}, None
    shift = np.asarray(ff.input_sensitivity)
    se = np.sqrt(np.maximum(np.diag(ff.cov_robust), np.diag(ff.cov_fisher)) + shift**2)
    est = {n: float(v) for n, v in zip(names, ff.estimates, strict=True)}
    ci = {n: (est[n] - _Z95 * s, est[n] + _Z95 * s) for n, s in zip(names, se, strict=True)}
    info = {"estimates": est, "ci95_robust": ci, "status": ff.status,
            "iterations": ff.iterations, "start_friction_N": FRICTION_START,
            "friction_velocity": vals["friction_velocity"],
            "velocity_profile_cost": profile}
    checks = _secondary_checks(ff, logs, dict(values, **est), geometry, True)
    info["secondary_checks"] = checks
    bounds = physical_bounds(geometry.k_secondary, geometry.m_carbody, gravity())
    outside = [f"{n} {est[n]:.4g} outside the rig's physical bounds [{b[0]:.4g}, {b[1]:.4g}]"
               for n, b in bounds.items() if n in est and not b[0] <= est[n] <= b[1]]
    checks["reasons"] += outside
    if ff.status == ITERATION_LIMIT or checks["not_identified"] or outside:
        info["rejected"] = ("the friction fit does not determine the secondary either: "
                            + "; ".join(checks["reasons"] or [ff.status]))
        return None, info, ff
    env = {n: (min(ci_r[n][0], ci[n][0]), max(ci_r[n][1], ci[n][1])) for n in free}
    return env, info, ff


def _secondary_checks(fit, logs, fitted: dict, geometry, friction_free: bool) -> dict:
    """Motion across the units and plausibility of a fit's secondary (see secondary_checks).

    Returns the two test results, ``reasons`` (one line each) and ``not_identified``
    (names whose value the data do not determine).
    """
    motion = secondary_motion(fit.motion, fit.nuisance, fitted, [lg.dt for lg in logs],
                              geometry.unit_offset, geometry.carbody_length)
    plaus = plausibility(fitted, geometry.k_secondary, gravity())
    reasons, lost = [], []
    if not motion["ok"]:
        reasons.append(f"the secondary barely moves relative to the platform (relative "
                       f"velocity r.m.s. {motion['dv_rms']:.2g} m/s, "
                       f"{motion['ratio_resolution']:.2f} x the platform-velocity "
                       f"resolution {motion['velocity_resolution']:.2g} m/s; limit "
                       f"{MOTION_LIMIT:g} x): the units are stuck (friction) or blocked, "
                       "and c_secondary and k_secondary are not determined by the data")
        lost += ["c_secondary", "k_secondary", "friction_secondary"]
    if not plaus["stiffness_ok"]:
        reasons.append(f"fitted k_secondary {fitted['k_secondary']:.4g} N/m is "
                       f"{plaus['stiffness_ratio']:.3g} x the design value (static deflection "
                       f"m g / 2k {1e3 * plaus['static_deflection_m']:.3g} mm against "
                       f"{1e3 * plaus['design_static_deflection_m']:.3g} mm; credible within "
                       f"{STIFFNESS_FACTOR:g} x): a stuck or blocked unit, not a spring")
        lost += ["c_secondary", "k_secondary", "friction_secondary"]
    if not plaus["zeta_ok"]:
        reasons.append(f"fitted bounce damping ratio {plaus['zeta']:.2f} > {ZETA_MAX:g} is "
                       "not credible for a rubber-spring secondary: friction (or another "
                       "nonlinearity) absorbed into c_secondary")
        lost += ["c_secondary", "k_secondary", "friction_secondary"]
    if friction_free:  # friction and c separate only through the tanh's curvature
        with np.errstate(invalid="ignore"):
            se = np.sqrt(np.maximum(np.diag(fit.cov_robust), np.diag(fit.cov_fisher)))
        for n, e, sd in zip(fit.names, fit.estimates, se, strict=True):
            negligible = n == "friction_secondary" and e + _Z95 * sd < FRICTION_NEGLIGIBLE
            if n in ("c_secondary", "k_secondary", "friction_secondary") and \
                    not (sd < REL_SE_LIMIT * abs(e) or negligible):
                reasons.append(f"{n} {e:.4g} +- {sd:.2g} is not determined by the data (relative "
                               f"standard error above {REL_SE_LIMIT:g}; relative velocity r.m.s. "
                               f"{motion['ratio_friction']:.2f} x the friction velocity scale "
                               f"{FRICTION_VELOCITY:g} m/s, below which friction acts as a "
                               "viscous damper friction / v0 indistinguishable from c)")
                lost.append(n)
    return {"motion": motion, "plausibility": plaus, "reasons": reasons,
            "not_identified": sorted(set(lost))}


def _split_half(logs, free, values, geometry, max_iter, full_se, motion):
    """Fit the first and second halves of every log; compare the estimates."""
    from hldesign.identification.smoother import slice_motion

    halves = []
    for part in (0, 1):
        sub = [split_log(lg, part) for lg in logs]
        mot = []
        for lg, (m1, m2) in zip(logs, motion, strict=True):
            n = lg.n_samples
            a, b = n * part // 2, n * (part + 1) // 2
            mot.append((slice_motion(m1, a, b), slice_motion(m2, a, b)))
        opts = (_friction_fit_options(max_iter) if "friction_secondary" in free
                else {"max_iter": max_iter})
        f = fit_carbody(sub, free, values, geometry.unit_offset, geometry.carbody_length,
                        motion=mot, sensitivity=False, **opts)
        halves.append(f)
    a, b = halves
    se = np.sqrt(np.maximum(np.diag(a.cov_robust), np.diag(a.cov_fisher))
                 + np.maximum(np.diag(b.cov_robust), np.diag(b.cov_fisher)))
    z = np.abs(a.estimates - b.estimates) / np.maximum(se, 1e-300)
    out = {"first": dict(zip(free, map(float, a.estimates), strict=True)),
           "second": dict(zip(free, map(float, b.estimates), strict=True)),
           "z": dict(zip(free, map(float, z), strict=True)),
           "ok": bool(np.all(z <= SPLIT_LIMIT)), "limit": SPLIT_LIMIT}
    _ = full_se
    return out


def _friction_refit(logs, free, values, fixed, max_iter, fit, ci_r, se_r, lost, stuck,
                    diag, warns, probe: bool = False):
    """The friction refit of a friction-suspect fit; returns ``(ci, se, lost, found)``.

    ``probe``: the linear fit passed every test but its friction score is suggestive;
    ``found`` says whether the friction fit determines a friction (then the fit is
    flagged and the envelope reported).
    """
    if stuck:
        diag["friction_fit"] = {"skipped": "the units do not slip relative to the platform, "
                                "so a fit with friction cannot separate it from c_secondary "
                                "and k_secondary either"}
        return ci_r, se_r, lost, False
    env, info, _ = _friction_envelope(logs, free, values, fixed, max_iter, fit, ci_r)
    info["probe"] = probe
    diag["friction_fit"] = info
    if env is None:
        if "rejected" in info and not probe:
            warns.append(info["rejected"])
        return ci_r, se_r, lost, False
    fe = info["estimates"]
    lo, hi = info["ci95_robust"]["friction_secondary"]
    if hi < FRICTION_NEGLIGIBLE:  # the friction fit finds none: nothing to flag or widen
        info["negligible"] = (f"friction below {FRICTION_NEGLIGIBLE:g} N per unit (95 % upper "
                              f"limit {hi:.2g} N): the secondary has no friction to speak of")
        return ci_r, se_r, lost, False
    se_r = np.array([(env[n][1] - env[n][0]) / (2 * _Z95) for n in free])
    if probe:
        warns.append(f"a fit with secondary friction finds {fe['friction_secondary']:.3g} N "
                     f"per unit (95 % [{lo:.3g}, {hi:.3g}]; friction score t = "
                     f"{fit.friction_score['t']:.1f}): the secondary has friction; refit with "
                     "--free friction_secondary")
    warns.append("reported intervals span the linear fit and a fit with secondary "
                 f"friction ({fe['friction_secondary']:.3g} N per unit; c_secondary "
                 f"{fe['c_secondary']:.4g}, k_secondary {fe['k_secondary']:.5g}): "
                 "the damping is uncertain by that much")
    return env, se_r, set(), True


def _overdamped_stiffness(checks, adequate, free, lost, diag, warns):
    """An adequate overdamped fit (bounce damping ratio above :data:`ZETA_LIMIT`, no
    friction found by the probe) is reported like any other adequate fit: the damper
    masks the spring, so the output-error stiffness carries a larger platform-velocity
    bias (c x the velocity error; +5 % and -2 % on the overdamped rigs of the coverage
    block 500), which the prediction-error refinement removes (within 1.5-1.8 % there)
    and the stiffness interval's structural floor (:func:`_structural_floor`, which
    grows with the damping ratio) covers.  Recorded in ``diag["overdamped"]`` (then
    :func:`_damping_ambiguity` widens the intervals and the fit is flagged); ``lost`` is
    returned unchanged (before issue 22's third round k was reported as not
    identified)."""
    zeta = checks["plausibility"]["zeta"]
    if not (adequate and checks["plausibility"]["zeta_suspect"] and "k_secondary" in free):
        return lost
    diag["overdamped"] = {"zeta": zeta, "limit": ZETA_LIMIT}
    warns.append(f"overdamped secondary (bounce damping ratio {zeta:.2f} > {ZETA_LIMIT:g}; no "
                 "friction determined): the damper masks the spring, k_secondary's interval "
                 "carries the structural floor of the platform-velocity reconstruction")
    return lost


def _damping_ambiguity(est, ci, se, free, fixed, diag, kinds, warns):
    """Intervals of an overdamped-looking fit: viscous damping or friction?

    A fitted bounce damping ratio above :data:`ZETA_LIMIT` is either a heavily damped
    unit or a Coulomb friction ``F tanh(v / v0)`` whose velocity scale ``v0`` is
    comparable with the relative velocities, which acts almost as the viscous damper
    ``F / v0`` (a 0.2 N friction at 6.4e-4 m/s read as c +106 %, bounce ratio 1.13;
    the friction-included fit lowered the weighted residual sum by 1.3 only: the data
    cannot tell).  Both structures fit; the reported interval of every free parameter is
    the envelope of both fits' robust intervals (the friction fit's from the probe,
    ``diag["friction_fit"]``; without one, c's lower end is its physical bound 0),
    clipped to the physical bounds, and the fit is flagged (the caller).  The estimates
    stay those of the linear model (refined by the prediction-error fit).
    """
    se = np.array(se, float)
    bounds = physical_bounds(fixed.k_secondary, fixed.m_carbody, gravity())
    alt = (diag.get("friction_fit") or {}).get("ci95_robust") or {}
    if "c_secondary" not in alt and "c_secondary" in free:
        alt = {"c_secondary": (bounds["c_secondary"][0], ci["c_secondary"][1])}
    widened = {}
    for i, n in enumerate(free):
        if n not in alt or kinds.get(n, "").startswith("physical"):
            continue
        lo, hi = min(ci[n][0], alt[n][0]), max(ci[n][1], alt[n][1])
        if n in bounds:
            lo, hi = max(lo, bounds[n][0]), min(hi, bounds[n][1])
            lo, hi = min(lo, est[n]), max(hi, est[n])
        if (lo, hi) != tuple(ci[n]):
            widened[n] = (lo, hi)
            ci[n] = (lo, hi)
            se[i] = (hi - lo) / (2 * _Z95)
            kinds[n] = kinds.get(n, "robust") + ", envelope with a friction fit (damping ambiguous)"
    diag["damping_ambiguity"] = {"widened": widened,
                                 "zeta": diag.get("overdamped", {}).get("zeta")}
    warns.append("bounce damping ratio above 0.9: a heavy viscous damper and a friction "
                 "whose velocity scale is comparable with the relative velocities (almost "
                 "viscous) fit these data alike; the estimates are the viscous model's, "
                 "the intervals span a fit with friction, and the fit is flagged")
    return ci, se


#: Timing uncertainty of the reconstructed platform velocity, as a fraction of the log's
#: sample interval (see :func:`_structural_floor`): with the prediction-error refinement
#: (which models the held command and its tick phase), and for output-error estimates
#: (the smoothed displacement alone: the refinement rejected, not eligible or off).
VELOCITY_TIMING_FRACTION = 0.25
OUTPUT_ERROR_TIMING_FRACTION = 1.0


def _structural_floor(est: dict, fixed, logs, fraction: float = VELOCITY_TIMING_FRACTION
                      ) -> dict:
    """Smallest credible relative half-width of the 95 % intervals [-], per parameter.

    Both car-body models take the platform velocity at and between the samples from a
    model of the platform motion (smoothed displacement, or a second-order servo
    following a held command); neither knows where in a sample interval the true
    platform's acceleration jumps.  Take that as a timing uncertainty ``tau`` of the
    velocity of :data:`VELOCITY_TIMING_FRACTION` of the (longest) sample interval.
    Through the damper it is a force error ``c tau a_rel``, in phase with the relative
    displacement near the bounce/sway resonance ``omega_b = sqrt(2 k / m_carbody)``, so
    it reads as stiffness: ``dk / k = c tau omega_b^2 / k = 2 zeta_b omega_b tau`` with
    ``zeta_b = c / sqrt(2 k m_carbody)``.  The damping and the gain are not shifted to
    first order (no floor).
    """
    k, c = est.get("k_secondary"), est.get("c_secondary", fixed.c_secondary)
    if k is None or not (k > 0 and c > 0):
        return {}
    m = est.get("m_carbody", fixed.m_carbody)
    omega_b = math.sqrt(2 * k / m)
    zeta_b = c / math.sqrt(2 * k * m)
    tau = fraction * max(lg.dt for lg in logs)
    return {"k_secondary": 2 * zeta_b * omega_b * tau}


def _apply_floor(est, ci, se, free, floor: dict, kinds, diag, fraction: float):
    """Widen the intervals of ``free`` to at least ``floor`` (relative half-width)."""
    se = np.array(se, float)
    applied = {}
    for i, n in enumerate(free):
        f = floor.get(n)
        if not f or kinds.get(n, "").startswith("physical"):
            continue
        lo, hi = min(ci[n][0], est[n] * (1 - f)), max(ci[n][1], est[n] * (1 + f))
        if (lo, hi) != tuple(ci[n]):
            applied[n] = {"relative_half_width": f, "before": tuple(ci[n])}
            ci[n] = (lo, hi)
            se[i] = (hi - lo) / (2 * _Z95)
            kinds[n] = kinds.get(n, "robust") + ", structural floor"
    diag["structural_floor"] = {"relative_half_width": floor,
                                "timing_fraction_of_sample": fraction,
                                "applied": applied}
    return ci, se


def _split_half_verdict(logs, free, values, geometry, max_iter, fit, diag, warns,
                        adequate: bool) -> bool:
    """Run the split-half check, record it in ``diag``, return the updated verdict."""
    sh = _split_half(logs, free, values, geometry, max_iter, None, fit.motion)
    diag["split_half"] = sh
    if sh["ok"]:
        return adequate
    worst = max(sh["z"], key=sh["z"].get)
    warns.append(f"the two halves of the data disagree on {worst} by "
                 f"{sh['z'][worst]:.1f} standard errors: the rig changed during the "
                 "run or the model misses a slow effect")
    return False


def _newton_gain_interval(logs, free, fixed, est, ci, se, idx, lost, adequate, kinds, diag,
                          warns) -> None:
    """Newton's-law load-cell gain (``diag["newton_gain"]``, always) and, for a fit flagged
    inadequate, the reported gain and interval from it (``est``, ``ci``, ``se`` in place;
    see :func:`_honest_intervals`)."""
    ng = newton_gain(logs, fixed.m_carbody)
    diag["newton_gain"] = ng
    if not ("loadcell_gain" in free and not adequate and math.isfinite(ng["estimate"])):
        return
    diag["model_loadcell_gain"] = {"estimate": est["loadcell_gain"],
                                   "ci95": ci["loadcell_gain"]}
    lo, hi = ng["ci95"]
    kinds["loadcell_gain"] = "newton"
    if not lost:  # the secondary model is still a candidate: span both intervals
        lo, hi = min(lo, ci["loadcell_gain"][0]), max(hi, ci["loadcell_gain"][1])
        kinds["loadcell_gain"] = "newton, envelope with the model fit"
    est["loadcell_gain"] = ng["estimate"]
    ci["loadcell_gain"] = (lo, hi)
    se[idx["loadcell_gain"]] = (hi - lo) / (2 * _Z95)
    warns.append(f"loadcell_gain reported from Newton's law on the car body "
                 f"(F1 + F2 against m_carbody * ac, {NEWTON_BAND[0]:g}-"
                 f"{NEWTON_BAND[1]:g} Hz; no model of the secondary): "
                 f"{ng['estimate']:.5g} +- {ng['stderr']:.2g}, reported 95 % "
                 f"[{lo:.5g}, {hi:.5g}] ({kinds['loadcell_gain']})")


def _honest_intervals(logs, free, fixed, est, ci, se, lost, adequate, kinds, diag, warns):
    """Reported estimates and intervals of a flagged fit.

    * names in ``lost`` (not determined by the data): the interval is the rig's
      physical bounds (:func:`hldesign.identification.secondary_checks.physical_bounds`),
      ``kinds[name] = "physical bounds (not identified)"``;
    * the other secondary parameters of a flagged fit: the interval is clipped to the
      physical bounds (``kinds[name] += ", clipped to physical bounds"``);
    * ``loadcell_gain`` of a fit flagged inadequate (with ``m_carbody`` fixed): the
      estimate and interval of Newton's law on the car body
      (:func:`hldesign.identification.newton_gain.newton_gain`), which needs no model of the
      secondary, ``kinds[name] = "newton"``; unless the secondary is not identified,
      the interval spans the model fit's too (``"newton, envelope with the model
      fit"``); the model fit's value stays in the diagnostics.  Always computed and
      recorded in ``diag["newton_gain"]``.
    """
    est, ci, se = dict(est), dict(ci), np.array(se, float)
    idx = {n: i for i, n in enumerate(free)}
    if "m_carbody" not in free:
        _newton_gain_interval(logs, free, fixed, est, ci, se, idx, lost, adequate, kinds,
                              diag, warns)
    bounds = physical_bounds(fixed.k_secondary, fixed.m_carbody, gravity())
    nid = {}
    for n in sorted(lost):
        if n not in bounds:
            continue
        nid[n] = {"fit_estimate": est[n], "fit_ci95": ci[n], "physical_bounds": bounds[n]}
        ci[n] = bounds[n]
        se[idx[n]] = (bounds[n][1] - bounds[n][0]) / (2 * _Z95)
        kinds[n] = "physical bounds (not identified)"
    for n in free:  # a flagged fit's interval never reaches beyond the credible range
        if adequate or n in nid or n not in bounds:
            continue
        lo, hi = max(ci[n][0], bounds[n][0]), min(ci[n][1], bounds[n][1])
        if lo >= hi:  # entirely outside: the data do not place it in the credible range
            nid[n] = {"fit_estimate": est[n], "fit_ci95": ci[n], "physical_bounds": bounds[n]}
            lo, hi = bounds[n]
            kinds[n] = "physical bounds (not identified)"
        elif (lo, hi) != tuple(ci[n]):
            kinds[n] = kinds[n] + ", clipped to physical bounds"
        ci[n] = (lo, hi)
        se[idx[n]] = (hi - lo) / (2 * _Z95)
    if nid:
        diag["not_identified"] = nid
        warns.append("not determined by the data: " + ", ".join(
            f"{n} (reported interval = the rig's physical bounds [{b['physical_bounds'][0]:.4g}, "
            f"{b['physical_bounds'][1]:.4g}])" for n, b in nid.items()))
    return est, ci, se


def _prediction_error(logs, free, fitted, fixed, fit, est, ci, se, cov, kinds, diag, warns,
                      max_iter, determined: bool, enabled: bool, own_intervals):
    """Apply :func:`hldesign.identification.pem_stage.prediction_error_stage` to an adequate fit
    (``determined``: adequate, secondary identified); return ``est, ci, se, cov``.

    When the refinement is used, its estimates are reported with the envelope of its own
    interval and the output-error fit's robust one (``interval_kind`` ``"robust,
    prediction error, envelope with the output-error fit"``): the two models pass the
    same adequacy tests and differ only in what they assume of the platform motion
    between samples, so the spread between them is structural uncertainty (the
    refinement's own intervals covered c on 36/40 and 37/40 coverage rigs, the envelope
    38/40 and 39/40).  ``own_intervals`` (the dicts reported as ``ci95_fisher`` and
    ``ci95_robust``) are updated in place to the refinement's own; the output-error ones
    stay in ``diag["prediction_error"]``.
    """
    if not enabled:
        diag["prediction_error"] = {"skipped": "switched off (prediction_error=False)"}
        return est, ci, se, cov
    why = (pem_eligible(free, logs) if determined else
           "the output-error fit is flagged inadequate or its secondary not identified")
    if why is not None:
        diag["prediction_error"] = {"skipped": why}
        return est, ci, se, cov
    outcome, e2, se2, cov2, rec = prediction_error_stage(logs, free, fitted, fixed, fit, se,
                                                         max(max_iter, 60))
    diag["prediction_error"] = rec
    rec["outcome"] = outcome
    finite = all(math.isfinite(v) for v in e2.values()) and bool(np.all(np.isfinite(se2)))
    if outcome == "rejected":
        if "estimates" in rec and finite and "another optimum" in rec["rejected"]:
            # a converged fit elsewhere: the data admit both, neither is trusted alone
            env = {n: (min(rec["ci95"][n][0], ci[n][0]), max(rec["ci95"][n][1], ci[n][1]))
                   for n in free}
            rec["envelope_ci95"] = env
            rec["flagged"] = True
            warns.append("prediction-error refinement rejected (" + rec["rejected"] + "); "
                         "the output-error estimates are reported with the envelope of both "
                         "fits' intervals and the fit is flagged: the two models of the "
                         "platform motion disagree beyond the output-error fit's known bias")
            se_env = np.array([(env[n][1] - env[n][0]) / (2 * _Z95) for n in free])
            for n in free:
                kinds[n] = "robust, envelope with the rejected prediction-error fit"
            return est, dict(ci, **env), se_env, cov
        warns.append("prediction-error refinement not used (" + rec["rejected"] + "); the "
                     "output-error estimates are reported (their stiffness can carry the "
                     "platform-velocity bias, docs/identification.md)")
        return est, ci, se, cov
    rec["output_error_ci95_fisher"] = {n: own_intervals[0][n] for n in free}
    rec["output_error_ci95_robust"] = {n: own_intervals[1][n] for n in free}
    own_intervals[0].update(rec["ci95_fisher"])
    own_intervals[1].update(rec["ci95_robust"])
    est = dict(est, **e2)
    env = {n: (min(rec["ci95"][n][0], ci[n][0]), max(rec["ci95"][n][1], ci[n][1]))
           for n in free}
    rec["envelope_ci95"] = env
    se2 = np.array([(env[n][1] - env[n][0]) / (2 * _Z95) for n in free])
    sd = np.sqrt(np.abs(np.diag(cov2)))
    cov2 = (cov2 / np.outer(sd, sd)) * np.outer(se2, se2) if np.all(sd > 0) else np.diag(se2**2)
    for n in free:
        kinds[n] = ("robust, prediction error, envelope with the output-error fit"
                    if env[n] != tuple(rec["ci95"][n]) else "robust, prediction error")
    if outcome == "disagrees":
        for n in free:
            kinds[n] = "robust, prediction error, envelope with the disagreeing output-error fit"
        warns.append("the prediction-error refinement and the output-error fit disagree ("
                     + rec["disagreement"] + "), within the output-error fit's known "
                     "stiffness bias on fast platforms: the refinement's estimates are "
                     "reported with the envelope of both fits' intervals")
    return est, dict(ci, **env), se2, cov2


def _final_intervals(logs, free, fixed, est, ci, se, kinds, diag, warns, adequate):
    """The damping ambiguity of an overdamped-looking fit (flags it) and the structural
    floor (a quarter sample of velocity timing after the refinement, a whole sample for
    output-error estimates and overdamped fits); returns ``ci, se, adequate``."""
    if "overdamped" in diag:  # viscous or (almost viscous) friction: both intervals
        ci, se = _damping_ambiguity(est, dict(ci), se, free, fixed, diag, kinds, warns)
        adequate = False
    refined = diag["prediction_error"].get("outcome") in ("accepted", "disagrees")
    # an overdamped fit's refined k is still +3.3 / +7.2 % off at ratios 1.07 / 1.2
    # (tests/test_ident_overdamped.py): the whole-sample timing applies there too
    fraction = (VELOCITY_TIMING_FRACTION if refined and "overdamped" not in diag
                else OUTPUT_ERROR_TIMING_FRACTION)
    ci, se = _apply_floor(est, dict(ci), se, free,
                          _structural_floor(est, fixed, logs, fraction), kinds, diag, fraction)
    return ci, se, adequate


def _check(logs, free, fixed):
    from hldesign.identification.result import _check_request

    direction, free = _check_request(logs, free)
    bad = [n for n in free if n not in CARBODY_FREE]
    if bad:
        raise ParameterError(f"identify: the car-body model cannot estimate {bad} (they "
                             "act only through the virtual bogie, whose motion is measured); "
                             f"free names of this model: {', '.join(CARBODY_FREE)}; use "
                             "--model loop for m_bogie or k_primary")
    for lg in logs:
        if lg.n_samples < 200:
            raise ParameterError(f"identify: {lg.name}: {lg.n_samples} samples; the "
                                 "car-body model needs at least 200")
    return direction, free


def identify_carbody(logs, free, fixed: RigParameters | None = None, initial=None,
                     max_iter: int = 50, split_half: bool = True,
                     friction_refit: bool = True, prediction_error: bool = True):
    """Fit the car-body model, test its adequacy, return an ``IdentificationResult``.

    Parameters
    ----------
    logs : list of RigLog
        Logs of one direction (any sample rate; ``controller_rate_hz`` is not needed).
    free : sequence of str
        Names from :data:`hldesign.identification.carbody_fit.CARBODY_FREE`.
    fixed : RigParameters, optional
        Values of the parameters not estimated and the geometry (design values
        of the logs' direction by default).
    initial : dict, optional
        Starting values of free parameters (default: ``fixed``'s; friction 0.1 N).
    max_iter : int
        Iteration limit of each Levenberg–Marquardt round.
    split_half : bool
        Run the split-half consistency check (doubles the work).
    friction_refit : bool
        When the fit is flagged by the residual-colour, friction-score or
        damping-ratio test (and friction is not free), refit with friction free
        and report the envelope of both fits' robust intervals
        (``diagnostics["friction_fit"]``).
    prediction_error : bool
        Refine an adequate fit by the prediction-error fit on a commanded platform
        (:mod:`hldesign.identification.pem_stage`); its estimates and intervals are reported when
        it converges and agrees with the output-error fit (``interval_kind``
        ``"robust, prediction error"``; ``diagnostics["prediction_error"]``).

    Returns
    -------
    hldesign.identification.identify.IdentificationResult
        ``model="carbody"``, ``adequate``, ``diagnostics``, Fisher and robust
        intervals; ``ci95``/``stderr`` are the robust ones.
    """
    t0 = time.perf_counter()
    direction, free = _check(logs, free, fixed)
    fixed = fixed or RigParameters.design(direction)
    values = _start_values(fixed, free, initial)
    opts = (_friction_fit_options(max_iter) if "friction_secondary" in free
            else {"max_iter": max_iter, "max_evaluations": LINEAR_MAX_EVALUATIONS})
    fit = fit_carbody(logs, free, values, fixed.unit_offset, fixed.carbody_length, **opts)
    est = {n: float(v) for n, v in zip(free, fit.estimates, strict=True)}
    fitted_values = dict(values, **est)
    checks = _secondary_checks(fit, logs, fitted_values, fixed, "friction_secondary" in free)
    if not fit.jacobian_rank_ok and not checks["reasons"]:
        from hldesign.identification.result import IdentifiabilityError

        raise IdentifiabilityError(f"identify: the logs cannot separate {list(free)} "
                                   "(near-singular information matrix); fix some of them")
    # a singular fit of a stuck/implausible secondary is reported (flagged), not refused
    shift, se_r, ci_f, ci_r = _output_error_intervals(fit, free, est)
    fitted_values["c_effective"] = checks["motion"]["c_effective"]
    per_log, warns = _adequacy(fit, logs, fitted_values)
    diag = {"per_log": per_log, "hac_lags": fit.hac_lags,
            "platform_smoothing": [dict(log=lg.name, **s) for lg, s in
                                   zip(logs, fit.smoothing, strict=True)],
            "colour_limit": COLOUR_LIMIT,
            "input_sensitivity": dict(zip(free, map(float, shift), strict=True))}
    adequate = all(c["ok"] for d in per_log for c in d["colour"].values())
    adequate = _solver_verdicts(fit, free, max_iter, diag, warns) and adequate
    adequate = _checks_verdict(checks, free, diag, warns) and adequate
    kinds = {n: "robust" for n in free}
    ci_model = dict(ci_r)  # the linear fit's own robust intervals (JSON ci95_robust)
    ci_r, se_r, lost, adequate = _friction_stage(logs, free, values, fixed, max_iter, fit,
                                                 checks, ci_r, se_r, adequate, friction_refit,
                                                 kinds, ci_model, diag, warns)
    lost = _overdamped_stiffness(checks, adequate, free, lost, diag, warns)
    if split_half and adequate:
        adequate = _split_half_verdict(logs, free, values, fixed, max_iter, fit, diag, warns,
                                       adequate)
    elif split_half:  # it could only add a warning to a fit already flagged
        diag["split_half"] = {"skipped": "the fit is already flagged inadequate"}
    if fit.status not in (CONVERGED, ITERATION_LIMIT):
        warns.append(f"solver stopped at an acceptable, not an optimal point ({fit.status})")
    est, ci_r, se_r = _honest_intervals(logs, free, fixed, est, ci_r, se_r, lost, adequate,
                                        kinds, diag, warns)
    cov = fit.cov_robust
    est, ci_r, se_r, cov = _prediction_error(logs, free, dict(values, **est), fixed, fit, est,
                                             ci_r, se_r, cov, kinds, diag, warns, max_iter,
                                             adequate and not lost, prediction_error,
                                             (ci_f, ci_model))
    adequate = adequate and not diag["prediction_error"].get("flagged", False)
    ci_r, se_r, adequate = _final_intervals(logs, free, fixed, est, ci_r, se_r, kinds, diag,
                                            warns, adequate)
    diag["warnings"] = warns
    return _carbody_result(logs, free, fixed, fit, direction, est, ci_r, se_r, cov, ci_f,
                           ci_model, kinds, adequate, diag, t0)


def _start_values(fixed: RigParameters, free, initial) -> dict:
    """Parameter values the fit starts from: ``fixed``'s, friction 0, ``initial`` over them."""
    values = {n: getattr(fixed, n) for n in ("m_carbody", "k_secondary", "c_secondary",
                                             "loadcell_gain")}
    values["friction_secondary"] = 0.0
    if isinstance(initial, RigParameters):
        initial = {n: initial.canonical()[n] for n in free if n in initial.canonical()}
    for n, v in dict(initial or {}).items():
        if n not in values:
            raise ParameterError(f"identify: unknown parameter name in initial: {n!r}")
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ParameterError(f"identify: initial {n} must be positive and finite, got {v}")
        values[n] = float(v)
    return values


def _output_error_intervals(fit, free, est):
    """``(input-sensitivity shift, robust SE, Fisher ci95, robust ci95)`` of the fit; the
    robust SE is the sandwich (never below Fisher) plus the smoother-prior shift."""
    with np.errstate(invalid="ignore"):
        se_f = np.sqrt(np.abs(np.diag(fit.cov_fisher)))
        shift = (np.zeros(len(free)) if fit.input_sensitivity is None
                 else np.asarray(fit.input_sensitivity))
        se_r = np.sqrt(np.abs(np.maximum(np.diag(fit.cov_robust), np.diag(fit.cov_fisher)))
                       + shift**2)
    ci_f = {n: (est[n] - _Z95 * s, est[n] + _Z95 * s) for n, s in zip(free, se_f, strict=True)}
    ci_r = {n: (est[n] - _Z95 * s, est[n] + _Z95 * s) for n, s in zip(free, se_r, strict=True)}
    return shift, se_r, ci_f, ci_r


def _solver_verdicts(fit, free, max_iter, diag, warns) -> bool:
    """False (with a warning) for an iteration-limited fit or a friction score beyond
    :data:`FRICTION_T_LIMIT`; records ``diag["friction_test"]``."""
    ok = True
    if fit.status == ITERATION_LIMIT:  # reported, flagged, never passed off as a fit
        ok = False
        limit = (f"--max-iter {max_iter} (or its budget of {LINEAR_MAX_EVALUATIONS} model "
                 "evaluations)" if "friction_secondary" not in free else
                 f"the friction fit's limit ({min(max_iter, FRICTION_MAX_ITER)} iterations, "
                 f"{FRICTION_MAX_EVALUATIONS} evaluations)")
        warns.append(f"Levenberg-Marquardt reached {limit} without converging "
                     f"for free={list(free)}: the estimates are its last iterate, not a fit; "
                     "raise --max-iter or fix some parameters")
    if fit.friction_score is not None:
        fs = dict(fit.friction_score, limit=FRICTION_T_LIMIT,
                  ok=bool(abs(fit.friction_score["t"]) <= FRICTION_T_LIMIT))
        diag["friction_test"] = fs
        if not fs["ok"]:
            ok = False
            warns.append(f"residuals carry a friction signature (score t = {fs['t']:.1f}, "
                         f"about {fs['friction_estimate_N']:.2g} N per unit): the secondary "
                         "has friction; refit with --free friction_secondary (intervals "
                         "reported are the robust ones)")
    return ok


def _checks_verdict(checks, free, diag, warns) -> bool:
    """Record the secondary's plausibility checks; False (with their reasons) if any failed."""
    diag["secondary_checks"] = {k: v for k, v in checks.items() if k != "reasons"}
    diag["bounce_damping_ratio"] = {"value": checks["plausibility"]["zeta"],
                                    "limit": ZETA_MAX, "probe_above": ZETA_LIMIT,
                                    "ok": checks["plausibility"]["zeta_ok"]}
    if checks["reasons"]:
        warns += [r + (" (try --free friction_secondary)" if "friction_secondary" not in free
                       else "") for r in checks["reasons"]]
        return False
    return True


def _friction_stage(logs, free, values, fixed, max_iter, fit, checks, ci_r, se_r, adequate,
                    friction_refit, kinds, ci_model, diag, warns):
    """The friction refit of a flagged or friction-suspect fit (:func:`_friction_refit`);
    returns ``ci_r, se_r, lost, adequate``."""
    t = fit.friction_score["t"] if fit.friction_score is not None else 0.0
    # a suggestive friction score, or an overdamped secondary (friction absorbed into c?)
    probe = adequate and (t < -FRICTION_T_PROBE or checks["plausibility"]["zeta_suspect"])
    friction_suspect = (not adequate or probe) and "friction_secondary" not in free
    # stuck: no relative motion, or a joint far stiffer than any credible spring (a fitted
    # k far *below* the design is a damper absorbing a sliding friction: refit that)
    stuck = (not checks["motion"]["ok"]
             or checks["plausibility"]["stiffness_ratio"] > STIFFNESS_FACTOR)
    lost = set(checks["not_identified"]) & set(free)
    if friction_suspect and friction_refit:
        ci_r, se_r, lost, found = _friction_refit(logs, free, values, fixed, max_iter, fit,
                                                  ci_r, se_r, lost, stuck, diag, warns, probe)
        adequate = adequate and not found
        if found:
            kinds.update({n: "robust, envelope with the friction fit" for n in free
                          if ci_r[n] != ci_model[n]})
    return ci_r, se_r, lost, adequate


def _carbody_result(logs, free, fixed, fit, direction, est, ci_r, se_r, cov, ci_f, ci_model,
                    kinds, adequate, diag, t0):
    """The :class:`~hldesign.identification.identify.IdentificationResult` of the fit."""
    from hldesign.identification.result import IdentificationResult, _sha256

    sd = np.sqrt(np.diag(cov))
    corr = cov / np.outer(sd, sd) if np.all(sd > 0) else np.eye(len(free))
    R = np.hstack(fit.residuals)
    ratio = {c: float(np.sqrt(np.mean(R[i] ** 2)) / SPEC_SIGMA[c])
             for i, c in enumerate(CHANNELS)}
    rms = {c: float(np.sqrt(np.mean(R[i] ** 2))) for i, c in enumerate(CHANNELS)}
    files = [str(lg.path) if lg.path else "<memory>" for lg in logs]
    hashes = {str(lg.path): _sha256(lg.path) for lg in logs
              if lg.path is not None and Path(lg.path).exists()}
    res = IdentificationResult(
        names=tuple(free), estimates=est,
        stderr={n: float(s) for n, s in zip(free, se_r, strict=True)}, ci95=ci_r,
        correlation=corr, covariance=cov, residual_rms=rms, residual_ratio=ratio,
        sigma=dict(fit.sigma), fixed=fixed, chi2_reduced=1.0, status=fit.status,
        iterations=fit.iterations, direction=direction, files=files, hashes=hashes,
        covariance_scaled=True, fit_time_s=time.perf_counter() - t0,
        solver="levenberg-marquardt", backend="numpy", evaluations=fit.evaluations,
        model="carbody", adequate=bool(adequate), diagnostics=diag, ci95_fisher=ci_f,
        ci95_robust=ci_model, interval="robust", interval_kind=kinds,
        nuisance={lg.name if lg.path else f"log{j}": fit.nuisance[j]
                  for j, lg in enumerate(logs)})
    res._residuals = fit.residuals  # for plots
    return res
