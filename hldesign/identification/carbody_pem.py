"""Prediction-error (Kalman) fit of the car body on a digitally commanded platform.

The output-error fit of :mod:`hldesign.identification.carbody_fit` drives the car body with the
platform motion reconstructed from its displacement readings alone.  A platform that
follows a held (zero-order-hold) command has an acceleration jump at every controller
tick, and no smooth reconstruction from displacement samples gets its velocity at the
samples right; through ``c v_rel`` the error reads as stiffness (up to +2.4 % in k on
a 28 Hz, 500 Hz-log rig; docs/identification.md).  This fit instead treats the
platform as part of a stochastic model (:mod:`hldesign.identification.platform_kalman`: car body
+ second-order servo + held command + smooth commanded motion) and maximises the
likelihood of the steady-state Kalman innovations of *all* channels.  The load-cell
forces then inform the platform velocity too, and the held command is modelled as
what it is.  Unknowns:

* shared: the requested physical parameters (``k_secondary``, ``c_secondary``,
  ``loadcell_gain``);
* per log (nuisance): the offsets of ``F1 + F2``, ``F1 - F2`` and ``ac``; the
  noise standard deviations of ``zb``, ``F`` and ``ac``; the commanded-motion jerk
  intensities of both modes; the platform's natural frequency and damping ratio and
  the phase of the controller ticks between samples.

Solved by Fisher scoring with Levenberg damping (innovation
sensitivities by forward differences; the Fisher information of Gaussian innovations
``sum de' S^-1 de + n/2 tr(S^-1 dS S^-1 dS)``).  Covariances: Fisher, and a
Newey–West sandwich of the per-sample scores (honest under a misspecified noise
model).  The likelihood has other local minima: the platform frequency and damping start
from the three best points of a small grid (a few iterations each, the best continued),
and the tick phase is held in the scoring and searched in one dimension.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hldesign.errors import SolverError
from hldesign.identification.platform_kalman import (
    N_STATES,
    gaussian_nll,
    innovations,
    mode_transition,
    steady_predictor,
)
from hldesign.identification.smoother import smooth_motion
from hldesign.identification.status import CONVERGED, ITERATION_LIMIT, NO_DECREASE, STALLED

__all__ = ["PEM_FREE", "NUISANCE", "PEMError", "PEMFit", "fit_carbody_pem",
           "controller_decimation"]

#: Physical parameters the prediction-error fit estimates.
PEM_FREE = ("k_secondary", "c_secondary", "loadcell_gain")
#: Per-log nuisance parameters (internal coordinates).
NUISANCE = ("offset_F_sum", "offset_F_diff", "offset_ac", "log_sigma_zb", "log_sigma_F",
            "log_sigma_ac", "log_q_sym", "log_q_anti", "log_platform_omega",
            "log_platform_zeta", "tick_phase", "log_qa_sym", "log_qa_anti")
_NN = len(NUISANCE)
#: Difference steps of the internal coordinates (forward; central once the scoring stalls).
_STEP = np.array([1e-5] * 3 + [1e-4] * 10)  # offsets scaled by _OFFSET_SCALE
_OFFSET_SCALE = 1e-2
#: Nuisance coordinates each mode depends on (the others are skipped in the derivatives).
_RELEVANT = {"sym": (0, 2, 3, 4, 5, 6, 8, 9, 10, 11), "anti": (1, 3, 4, 7, 8, 9, 10, 12)}
_MAX_STEP = np.array([100.0] * 3 + [2.0] * 7 + [0.25] + [2.0] * 2)
#: Log-intensity coordinates (jerk and acceleration of both modes) and their box half-width
#: around the start (e^14: ~1e6 either way).
_INTENSITIES = (6, 7, 11, 12)
INTENSITY_RANGE = 14.0
#: Start grid of the platform: natural frequency [Hz], damping ratio, tick phase.
GRID_HZ = (10.0, 14.0, 20.0, 28.0, 40.0)
GRID_ZETA = (0.4, 0.7, 1.0)
GRID_PHASE = (0.0, 0.25, 0.5, 0.75)
#: Start of the white-acceleration intensity: the jerk intensity / (2 pi f)^2 at this
#: corner frequency [Hz] (where both spectra are equal).
QA_CORNER_HZ = 200.0
#: Platform damping-ratio range kept by the solver.
ZETA_RANGE = (0.05, 5.0)
#: Converged when the Newton step from the current point moves every physical parameter
#: by less than PHYS_STEP_SE_TOL standard errors and the last step gained less than
#: NLL_TOL in log-likelihood.
PHYS_STEP_SE_TOL = 0.05
NLL_TOL = 0.1
#: Tick phases of the search grid (the likelihood has local minima in the phase: a start
#: at 0.5 ended 17 below the optimum near 0 on a 3 s log).
PROFILE_PHASES = 8
#: Rounds of (scoring, phase search) and the phase resolution of the search.
PHASE_ROUNDS = 3
PHASE_TOL = 2e-3
#: Starts of the scoring (the best grid points) and the iterations each gets before the
#: best one is continued (on a 3 s log the best grid point alone led to a minimum 17
#: below the best in log-likelihood).
STARTS = 3
EXPLORE_ITER = 6
#: Stagnation exit of the scoring (see :func:`_stagnant`).
STAGNANT_SE = 0.01
STAGNANT_NLL = 0.01
#: A scoring that can no longer decrease the likelihood is acceptably converged when the
#: remaining step of every physical parameter is below ACCEPT_STEP_SE standard errors and
#: the predicted gain of the whole remaining step below ACCEPT_GAIN (log-likelihood).
#: (Three of the 40 unseen rigs stalled at 0.12-0.15 SE, gain 0.17.)
ACCEPT_STEP_SE = 0.25
ACCEPT_GAIN = 0.5


def controller_decimation(log) -> int:
    """Controller ticks per logged sample, from ``controller_rate_hz`` (default 1).

    Raises
    ------
    ValueError
        The ratio is not a positive integer (within 1e-6).
    """
    rate = (log.metadata or {}).get("controller_rate_hz")
    if rate is None:
        return 1
    try:
        ratio = float(rate) / float(log.sample_rate_hz)
    except (TypeError, ValueError):
        raise ValueError(f"{log.name}: controller_rate_hz {rate!r} is not a number") from None
    if not math.isfinite(ratio):
        raise ValueError(f"{log.name}: controller_rate_hz {rate!r} is not finite")
    D = int(round(ratio))
    if D < 1 or abs(ratio - D) > 1e-6 * max(ratio, 1.0):
        raise ValueError(f"{log.name}: controller_rate_hz {float(rate):g} is not an integer "
                         f"multiple of sample_rate_hz {float(log.sample_rate_hz):g}")
    return D


class PEMError(SolverError):
    """The prediction-error fit cannot be evaluated at its start (a :class:`SolverError`)."""


@dataclass
class PEMFit:
    """Outcome of :func:`fit_carbody_pem`.

    Attributes
    ----------
    names : tuple of str
        Free physical parameters.
    estimates : numpy.ndarray
        Their estimates (SI).
    cov_fisher, cov_robust : numpy.ndarray
        Their Fisher and Newey–West sandwich covariances.
    nuisance : list of dict
        Per log: platform frequency [Hz], damping, tick phase, noise levels, offsets.
    whiteness : list of dict
        Per log and channel: lag-1..20 autocorrelation of the normalised innovations
        (max |rho|) and the Ljung–Box statistic.
    nll : float
        Negative log-likelihood at the estimate (constant dropped).
    status : str
        ``"converged"``, ``"no-further-decrease"`` (no further decrease,
        remaining physical steps below :data:`ACCEPT_STEP_SE` standard errors),
        ``"stalled"`` or ``"iteration-limit"`` (:mod:`hldesign.identification.status`).
    iterations, evaluations : int
        Scoring iterations and likelihood evaluations.
    """

    names: tuple
    estimates: np.ndarray
    cov_fisher: np.ndarray
    cov_robust: np.ndarray
    nuisance: list
    whiteness: list
    nll: float
    status: str
    iterations: int
    evaluations: int


class _Log:
    """The mode signals of one log."""

    def __init__(self, lg, a: float):
        self.name = lg.name
        self.h = lg.dt
        self.D = controller_decimation(lg)
        zb1, zb2 = np.asarray(lg.zb1, float), np.asarray(lg.zb2, float)
        F1, F2 = np.asarray(lg.F1, float), np.asarray(lg.F2, float)
        self.ys = np.column_stack([0.5 * (zb1 + zb2), F1 + F2, np.asarray(lg.ac, float)])
        self.yd = np.column_stack([(zb1 - zb2) / (2 * a), F1 - F2])
        self.n = zb1.size
        self.skip = min(100, self.n // 20)


class _Problem:
    def __init__(self, logs, free, values: dict, a: float, length: float):
        self.free = tuple(free)
        self.values = dict(values)
        self.a = float(a)
        self.m = float(values["m_carbody"])
        self.inertia = self.m * float(length) ** 2 / 12.0
        self.logs = [_Log(lg, a) for lg in logs]
        self.theta0 = np.array([float(values[n]) for n in self.free])
        self.nf = len(self.free)
        self.np = self.nf + _NN * len(self.logs)
        self.evaluations = 0
        #: Largest step per iteration of every coordinate (a log-intensity the data do
        #: not determine, e.g. of an unexcited mode, must not run away).
        self.max_step = np.r_[np.full(self.nf, 0.2), np.tile(_MAX_STEP, len(self.logs))]
        #: Central instead of forward differences (switched on when the scoring stalls).
        self.central = False

    def set_bounds(self, q0) -> None:
        """Box of the log-intensities: start +- :data:`INTENSITY_RANGE` (an unexcited
        mode's intensity otherwise runs to zero, i.e. -inf, without converging)."""
        self.lower = np.full(self.np, -np.inf)
        self.upper = np.full(self.np, np.inf)
        for j in range(len(self.logs)):
            for c in _INTENSITIES:
                i = self.nf + _NN * j + c
                self.lower[i], self.upper[i] = q0[i] - INTENSITY_RANGE, q0[i] + INTENSITY_RANGE

    def held(self, q, newton) -> np.ndarray:
        """Coordinates on a bound that the Newton step pushes further out."""
        return (((q <= self.lower + 1e-12) & (newton < 0))
                | ((q >= self.upper - 1e-12) & (newton > 0)))

    # ---- parameters -------------------------------------------------------------------
    def physical(self, q) -> dict:
        v = dict(self.values)
        for i, n in enumerate(self.free):
            v[n] = float(q[i] * self.theta0[i])
        return v

    def _log_index(self, j: int) -> np.ndarray:
        return np.r_[np.arange(self.nf), self.nf + _NN * j + np.arange(_NN)]

    # ---- model ------------------------------------------------------------------------
    def mode_terms(self, v: dict, nu: np.ndarray, L: _Log, which: str):
        """Innovations ``e`` (after the transient) and covariance ``S`` of one mode."""
        k, c, g = v["k_secondary"], v["c_secondary"], v["loadcell_gain"]
        sz, sF, sa = math.exp(nu[3]), math.exp(nu[4]), math.exp(nu[5])
        omega, zeta, phase = math.exp(nu[8]), math.exp(nu[9]), float(nu[10])
        b = np.zeros(N_STATES)
        b[:4] = (k, c, -k, -c)
        if which == "sym":
            me, lever, q, qa = self.m, 1.0, math.exp(nu[6]), math.exp(nu[11])
        else:
            me, lever, q, qa = self.inertia, self.a, math.exp(nu[7]), math.exp(nu[12])
        kk, kc = 2 * lever**2 * k / me, 2 * lever**2 * c / me
        Phi, Q = mode_transition(kk, kc, omega, zeta, q, qa, L.h, L.D, phase)
        pos = np.zeros(N_STATES)
        pos[2] = 1.0
        if which == "sym":
            C = np.vstack([pos, 2 * g * b, -2 * b / self.m])
            R = np.diag([sz**2 / 2, 2 * sF**2, sa**2])
            d = np.array([0.0, nu[0] * _OFFSET_SCALE, nu[2] * _OFFSET_SCALE])
            y = L.ys
        else:
            C = np.vstack([pos, 2 * self.a * g * b])
            R = np.diag([sz**2 / (2 * self.a**2), 2 * sF**2])
            d = np.array([0.0, nu[1] * _OFFSET_SCALE])
            y = L.yd
        PhiK, S = steady_predictor(Phi, Q, C, R)
        e = innovations(y, Phi, PhiK, C, d)[L.skip:]
        return e, S

    def log_terms(self, q, j: int):
        self.evaluations += 1
        v = self.physical(q)
        nu = q[self.nf + _NN * j: self.nf + _NN * (j + 1)]
        L = self.logs[j]
        return [self.mode_terms(v, nu, L, w) for w in ("sym", "anti")]

    def nll(self, q) -> float:
        if not self.admissible(q):
            return math.inf
        try:
            return sum(gaussian_nll(e, S) for j in range(len(self.logs))
                       for e, S in self.log_terms(q, j))
        except (np.linalg.LinAlgError, ValueError, OverflowError):
            return math.inf

    def admissible(self, q) -> bool:
        if np.any(q[:self.nf] <= 0) or not np.all(np.isfinite(q)):
            return False
        for j in range(len(self.logs)):
            z = math.exp(q[self.nf + _NN * j + 9])
            if not ZETA_RANGE[0] <= z <= ZETA_RANGE[1]:
                return False
        return True

    # ---- derivatives --------------------------------------------------------------------
    def derivatives(self, q):
        """Negative log-likelihood, its gradient, the Fisher information and the
        per-log per-sample scores at ``q`` (forward differences of the innovations)."""
        grad = np.zeros(self.np)
        info = np.zeros((self.np, self.np))
        scores = []
        total = 0.0
        steps = np.r_[np.full(self.nf, 1e-5), np.tile(_STEP, len(self.logs))]
        v0 = self.physical(q)
        for j, L in enumerate(self.logs):
            self.evaluations += 1
            b0 = self.nf + _NN * j
            nu0 = q[b0: b0 + _NN]
            idx_log = self._log_index(j)
            n = L.n - L.skip
            s_log = np.zeros((n, idx_log.size))
            for mode in ("sym", "anti"):
                rel = np.r_[np.arange(self.nf), b0 + np.asarray(_RELEVANT[mode])]
                e, S = self.mode_terms(v0, nu0, L, mode)
                total += gaussian_nll(e, S)
                de, dS = [], []
                for i in rel:  # forward differences, central once the scoring stalls
                    qq = q.copy()
                    qq[i] += steps[i]
                    e1, S1 = self.mode_terms(self.physical(qq), qq[b0: b0 + _NN], L, mode)
                    if self.central:
                        qq[i] -= 2 * steps[i]
                        e0, S0 = self.mode_terms(self.physical(qq), qq[b0: b0 + _NN], L,
                                                 mode)
                        de.append((e1 - e0) / (2 * steps[i]))
                        dS.append((S1 - S0) / (2 * steps[i]))
                    else:
                        de.append((e1 - e) / steps[i])
                        dS.append((S1 - S) / steps[i])
                Si = np.linalg.inv(S)
                eSi = e @ Si
                cols = np.searchsorted(idx_log, rel)
                for a in range(rel.size):
                    SidS = Si @ dS[a]
                    s_log[:, cols[a]] += (np.einsum("ki,ki->k", eSi, de[a])
                                          - 0.5 * np.einsum("ki,ij,kj->k", eSi, dS[a], eSi)
                                          + 0.5 * np.trace(SidS))
                    deSi = de[a] @ Si
                    for b in range(a, rel.size):
                        val = (float(np.einsum("ki,ki->", deSi, de[b]))
                               + 0.5 * n * float(np.trace(SidS @ Si @ dS[b])))
                        info[rel[a], rel[b]] += val
                        if b != a:
                            info[rel[b], rel[a]] += val
            grad[idx_log] += s_log.sum(axis=0)
            scores.append((idx_log, s_log))
        return total, grad, info, scores


def _hac(s: np.ndarray, lags: int) -> np.ndarray:
    """Newey–West long-run covariance of the rows of ``s`` (Bartlett weights)."""
    B = s.T @ s
    for lag in range(1, lags + 1):
        G = s[lag:].T @ s[:-lag]
        B += (1.0 - lag / (lags + 1.0)) * (G + G.T)
    return B


def _start(problem: _Problem, offsets, sigmas, physical=None) -> np.ndarray:
    """Initial vectors: physical values (``physical``: relative to the starting values,
    default 1), offsets/noise from the output-error fit, jerk intensities from the
    smoother; the platform from the :data:`STARTS` best grid points (of the bounce mode's
    likelihood at those physical values)."""
    q = np.r_[np.ones(problem.nf) if physical is None else np.asarray(physical, float),
              np.zeros(_NN * len(problem.logs))]
    per_log = []
    for j, L in enumerate(problem.logs):
        b = problem.nf + _NN * j
        o = offsets[j] if offsets else (0.0, 0.0, 0.0)
        q[b: b + 3] = np.array([o[0] + o[1], o[0] - o[1], o[2]]) / _OFFSET_SCALE
        sz, sF, sa = sigmas[j] if sigmas else (1e-6, 1e-2, 2e-3)
        q[b + 3: b + 6] = np.log([max(sz, 1e-12), max(sF, 1e-9), max(sa, 1e-9)])
        for col, y in ((6, L.ys[:, 0]), (7, L.yd[:, 0])):
            jerk = (smooth_motion(y, L.h).jerk_intensity if np.ptp(y) > 0 else 0.0)
            q[b + col] = math.log(max(jerk, 1e-30))  # an unmoving mode: the floor
            q[b + col + 5] = q[b + col] - 2 * math.log(2 * math.pi * QA_CORNER_HZ)
        v = problem.physical(q)
        ranked = []
        for f in GRID_HZ:
            for z in GRID_ZETA:
                for ph in GRID_PHASE:
                    nu = q[b: b + _NN].copy()
                    nu[8], nu[9], nu[10] = math.log(2 * math.pi * f), math.log(z), ph
                    try:
                        val = gaussian_nll(*problem.mode_terms(v, nu, L, "sym"))
                    except (np.linalg.LinAlgError, ValueError):
                        continue
                    ranked.append((val, len(ranked), nu))
        per_log.append([nu for _, _, nu in sorted(ranked)[:STARTS]])
    starts = []
    for i in range(min(len(c) for c in per_log) if per_log else 0):
        qi = q.copy()
        for j, cands in enumerate(per_log):
            b = problem.nf + _NN * j
            qi[b: b + _NN] = cands[i]
        starts.append(qi)
    return starts or [q]


def fit_carbody_pem(logs, free, values: dict, unit_offset: float, carbody_length: float,
                    offsets=None, sigmas=None, max_iter: int = 60,
                    hac_lags: int = 20, stiffness_starts=(1.0,)) -> PEMFit:
    """Maximum-likelihood (prediction-error) fit of the car body on a commanded platform.

    Parameters
    ----------
    logs : list of RigLog
        Logs of one direction (``controller_rate_hz`` an integer multiple of the sample
        rate, or absent).
    free : sequence of str
        Names from :data:`PEM_FREE`.
    values : dict
        Starting values of the free names and the fixed ``m_carbody`` [kg] (SI).
    unit_offset, carbody_length : float
        Geometry [m].
    offsets : list of (float, float, float), optional
        Per log, starting offsets of ``F1, F2`` [N] and ``ac`` [m/s^2].
    sigmas : list of (float, float, float), optional
        Per log, starting noise levels of ``zb`` [m], ``F`` [N], ``ac`` [m/s^2].
    max_iter : int
        Iteration limit of the scoring.
    hac_lags : int
        Bartlett window of the sandwich covariance [samples].
    stiffness_starts : sequence of float
        Starting ``k_secondary`` values relative to ``values``' (default ``(1.0,)``); each
        gets its own platform start grid and all are explored, the best continued.  An
        output-error stiffness known to be biased (overdamped secondaries,
        :mod:`hldesign.identification.pem_stage`) otherwise starts the platform in a
        basin of its own (damping ratio ~2, k +3-7 %).

    Returns
    -------
    PEMFit
    """
    bad = [n for n in free if n not in PEM_FREE]
    if bad:
        raise ValueError(f"fit_carbody_pem: cannot estimate {bad}; free names: {PEM_FREE}")
    problem = _Problem(logs, free, values, unit_offset, carbody_length)
    try:
        starts = _all_starts(problem, offsets, sigmas, stiffness_starts)
        problem.set_bounds(starts[0])
    except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError) as exc:
        raise PEMError(f"prediction-error fit: no admissible start point ({exc})") from exc
    best, iterations = _explore(problem, starts)
    # the iteration budget is that of one stiffness start's exploration (extra starts of an
    # overdamped fit would otherwise leave the best one 5 iterations: rig 612 stopped so)
    used = iterations // len(stiffness_starts)
    q, total, info, scores, status, _ = best
    for _ in range(PHASE_ROUNDS):  # scoring with the phases held, then a phase search
        q_phase, moved = _phase_search(problem, q, total)
        if moved or status != CONVERGED:
            total, grad, info, scores = problem.derivatives(q_phase)
            q, total, info, scores, status, more = _scoring(
                problem, q_phase, total, grad, info, scores, max(max_iter - used, 5))
            iterations += more
            used += more
        if not moved:
            break
    return _result(problem, q, total, info, scores, status, iterations, hac_lags)


def _all_starts(problem: _Problem, offsets, sigmas, stiffness_starts) -> list:
    """The start vectors of :func:`_start` for each relative starting stiffness."""
    starts = []
    for factor in stiffness_starts:
        phys = np.ones(problem.nf)
        if "k_secondary" in problem.free:
            phys[problem.free.index("k_secondary")] = float(factor)
        starts += _start(problem, offsets, sigmas, phys)
    return starts


def _explore(problem: _Problem, starts):
    """:data:`EXPLORE_ITER` scoring iterations from each start; ``(best run, iterations)``."""
    best, iterations = None, 0
    for q0 in starts:  # a few iterations from each start, then the best one on
        try:
            total, grad, info, scores = problem.derivatives(q0)
        except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError):
            continue
        run = _scoring(problem, q0, total, grad, info, scores, EXPLORE_ITER)
        iterations += run[5]
        if best is None or run[1] < best[1]:
            best = run
    if best is None:
        raise PEMError("prediction-error fit: no admissible start point")
    return best, iterations


def _scoring(problem: _Problem, q, total, grad, info, scores, max_iter: int):
    """Fisher scoring with Levenberg damping and a per-coordinate step limit, the tick
    phases held (they are searched in one dimension by :func:`_phase_search`: scored
    with the rest, the phase cycled across its 0/1 wrap and the fit reported success
    0.43 SE off the optimum)."""
    held = np.zeros(problem.np, bool)
    held[problem.nf + 10::_NN] = True
    lam = 1e-3
    status = ITERATION_LIMIT
    iterations = 0
    if _converged(grad, info, problem, q, math.inf):
        return q, total, info, scores, CONVERGED, 0
    for it in range(1, max_iter + 1):
        iterations = it
        accepted, step, qn, fn, lam = _damped_step(problem, q, total, grad, info, ~held, lam)
        if not accepted:  # no decrease along any damped step
            if not problem.central:  # the forward-difference gradient's error? refine it
                problem.central = True
                try:
                    total, grad, info, scores = problem.derivatives(q)
                    lam = 1e-3
                    continue
                except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError):
                    pass
            status = _stalled(grad, info, problem, q)
            break
        try:
            new = problem.derivatives(qn)
        except (np.linalg.LinAlgError, ValueError, OverflowError, FloatingPointError):
            lam *= 10.0  # a perturbation left the admissible set: a shorter step
            continue
        decrease = total - fn
        q = qn
        lam = max(lam / 3.0, 1e-9)
        total, grad, info, scores = new
        if (_converged(grad, info, problem, q, decrease)
                or _stagnant(step, info, problem.nf, decrease)):
            status = CONVERGED
            break
    return q, total, info, scores, status, iterations


def _damped_step(problem: _Problem, q, total: float, grad, info, free, lam: float):
    """Levenberg-damped scoring step on the ``free`` coordinates, boxed and limited per
    coordinate, the damping raised until the likelihood decreases (at most 12 tries).
    Returns ``(accepted, step, new point, its cost, damping)``."""
    Iff = info[np.ix_(free, free)]
    D = np.diag(np.maximum(np.diag(Iff), 1e-12 * np.max(np.diag(Iff))))
    step = np.zeros_like(q)
    qn, fn = q, total
    for _ in range(12):
        try:
            step[free] = np.linalg.solve(Iff + lam * D, -grad[free])
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        step = np.clip(q + np.clip(step, -problem.max_step, problem.max_step),
                       problem.lower, problem.upper) - q
        qn = q + step
        fn = problem.nll(qn)
        if fn < total:
            return True, step, qn, fn, lam
        lam *= 4.0
    return False, step, qn, fn, lam


def _phase_search(problem: _Problem, q, total: float):
    """Each log's tick phase minimised alone: the best of :data:`PROFILE_PHASES` values
    around the circle, refined by golden section within one grid step.  Returns the new
    vector and whether any phase moved by more than :data:`PHASE_TOL`."""
    q = q.copy()
    moved = False
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    for j in range(len(problem.logs)):
        i = problem.nf + _NN * j + 10

        def f(ph, i=i):
            qq = q.copy()
            qq[i] = ph
            return problem.nll(qq)

        p0 = q[i] % 1.0
        grid = [p0 + k / PROFILE_PHASES for k in range(PROFILE_PHASES)]
        vals = [total] + [f(p) for p in grid[1:]]
        k = int(np.argmin(vals))
        a, b = grid[k] - 1.0 / PROFILE_PHASES, grid[k] + 1.0 / PROFILE_PHASES
        c, d = b - gr * (b - a), a + gr * (b - a)
        fc, fd = f(c), f(d)
        while b - a > PHASE_TOL:
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - gr * (b - a)
                fc = f(c)
            else:
                a, c, fc = c, d, fd
                d = a + gr * (b - a)
                fd = f(d)
        ph, val = (c, fc) if fc < fd else (d, fd)
        if val < vals[0] and abs(((ph - p0) + 0.5) % 1.0 - 0.5) > PHASE_TOL:
            q[i] = ph % 1.0
            moved = True
    return q, moved


def _stagnant(step, info, nf: int, decrease: float) -> bool:
    """The last step moved every physical parameter by less than :data:`STAGNANT_SE`
    standard errors and gained less than :data:`STAGNANT_NLL`: nothing left to gain that
    matters (the Newton test of :func:`_converged` can stay unmet where the likelihood
    along a nuisance coordinate is far from quadratic; the phase profile after the
    scoring still checks the other phase basins)."""
    se = np.sqrt(np.abs(np.diag(_inverse(info))))[:nf]
    return bool(decrease < STAGNANT_NLL
                and np.all(np.abs(step[:nf]) <= STAGNANT_SE * np.maximum(se, 1e-300)))


def _stalled(grad, info, problem: _Problem, q) -> str:
    """Status of a scoring that found no decrease: acceptable if the remaining (undamped)
    step of every physical parameter is below :data:`ACCEPT_STEP_SE` standard errors (the
    forward-difference gradient's own error then stops the line search)."""
    nf = problem.nf
    free = np.ones(problem.np, bool)
    free[nf + 10::_NN] = False  # the phases: searched apart
    Ii = np.zeros_like(info)
    Ii[np.ix_(free, free)] = _inverse(info[np.ix_(free, free)])
    newton = -Ii @ grad
    se = np.sqrt(np.abs(np.diag(Ii)))[:nf]
    gain = -0.5 * float(grad @ newton)
    ok = (np.all(np.abs(newton[:nf]) <= ACCEPT_STEP_SE * np.maximum(se, 1e-300))
          and gain < ACCEPT_GAIN)
    return NO_DECREASE if ok else STALLED


def _inverse(info: np.ndarray) -> np.ndarray:
    """Inverse of the Fisher matrix, equilibrated; a direction the data do not determine
    at all (e.g. the tick phase of an unexcited mode) gets zero, not a failure."""
    d = np.sqrt(np.maximum(np.diag(info), 1e-300))
    return np.linalg.pinv(info / np.outer(d, d), rcond=1e-13, hermitian=True) / np.outer(d, d)


def _converged(grad, info, problem: _Problem, q, decrease: float) -> bool:
    """The undamped Newton step from here moves no physical parameter by more than
    :data:`PHYS_STEP_SE_TOL` standard errors (it includes the nuisance coordinates'
    pull through their correlations; intensities held on their bound are left out) and
    the last step gained less than :data:`NLL_TOL` in log-likelihood.  Not a test of the
    Fisher-predicted gain: along an intensity of an unexcited mode the likelihood is far
    from quadratic, and that gain never settled (while k, c and the gain had)."""
    nf = problem.nf
    free = ~problem.held(q, -_inverse(info) @ grad)
    free[nf + 10::_NN] = False  # the phases: searched apart
    Ii = np.zeros_like(info)
    Ii[np.ix_(free, free)] = _inverse(info[np.ix_(free, free)])
    newton = -Ii @ grad
    se = np.sqrt(np.abs(np.diag(Ii)))[:nf]
    return bool(decrease < NLL_TOL
                and np.all(np.abs(newton[:nf]) <= PHYS_STEP_SE_TOL * np.maximum(se, 1e-300)))


def _result(problem: _Problem, q, total, info, scores, status, iterations, lags) -> PEMFit:
    nf = problem.nf
    Ii = _inverse(info)
    B = np.zeros_like(info)
    for idx, s in scores:
        B[np.ix_(idx, idx)] += _hac(s, lags)
    scale = np.r_[problem.theta0, np.ones(problem.np - nf)]
    cov_f = Ii * np.outer(scale, scale)
    cov_r = (Ii @ B @ Ii) * np.outer(scale, scale)
    v = problem.physical(q)
    nuis, white = [], []
    for j, L in enumerate(problem.logs):
        nu = q[nf + _NN * j: nf + _NN * (j + 1)]
        nuis.append({
            "log": L.name, "decimation": L.D,
            "platform_hz": math.exp(nu[8]) / (2 * math.pi),
            "platform_zeta": math.exp(nu[9]),
            "tick_phase": float(nu[10] % 1.0),
            "sigma": {"zb": math.exp(nu[3]), "F": math.exp(nu[4]), "ac": math.exp(nu[5])},
            "jerk_intensity": {"sym": math.exp(nu[6]), "anti": math.exp(nu[7])},
            "acceleration_intensity": {"sym": math.exp(nu[11]), "anti": math.exp(nu[12])},
            "offsets": {"F1": 0.5 * (nu[0] + nu[1]) * _OFFSET_SCALE,
                        "F2": 0.5 * (nu[0] - nu[1]) * _OFFSET_SCALE,
                        "ac": float(nu[2]) * _OFFSET_SCALE}})
        w = {}
        for (e, S), chans in zip(problem.log_terms(q, j),
                                 (("zb", "F_sum", "ac"), ("zb_diff", "F_diff")), strict=True):
            for i, ch in enumerate(chans):
                x = e[:, i] / math.sqrt(S[i, i])
                w[ch] = _ljung_box(x)
        white.append(w)
    return PEMFit(names=problem.free, estimates=np.array([v[n] for n in problem.free]),
                  cov_fisher=cov_f[:nf, :nf], cov_robust=cov_r[:nf, :nf], nuisance=nuis,
                  whiteness=white, nll=float(total), status=status, iterations=iterations,
                  evaluations=problem.evaluations)


def _ljung_box(x: np.ndarray, lags: int = 20) -> dict:
    x = x - x.mean()
    n = x.size
    d = float(x @ x)
    rho = np.array([float(x[k:] @ x[:-k]) / d for k in range(1, lags + 1)])
    Q = n * (n + 2) * float(np.sum(rho**2 / (n - np.arange(1, lags + 1))))
    return {"max_abs_rho": float(np.max(np.abs(rho))), "ljung_box": Q, "lags": lags}
