"""Fit of the car-body + secondary model to rig logs (errors-in-variables output error).

For each log the platform displacements are smoothed
(:func:`hldesign.identification.smoother.smooth_motion`) and drive the physical car-body
model of :mod:`hldesign.identification.carbody`; the load-cell forces ``F1, F2`` and the
car-body acceleration ``ac`` are the outputs.  Unknowns:

* the requested physical parameters (``k_secondary``, ``c_secondary``,
  ``loadcell_gain``, ``m_carbody``, ``friction_secondary``), shared by all logs;
* per log, nuisance parameters entering linearly: the initial car-body state
  (4), the offsets of ``F1, F2, ac`` (3) and their linear drifts over the log (3:
  a load cell or accelerometer warming up; slopes about the log's mid-time, so
  the offsets stay the mean offsets);
* per channel, the residual standard deviation (estimated: maximum likelihood
  with unknown variances, by reweighting until the weights settle).

Solved by damped Gauss–Newton (Levenberg–Marquardt); the Jacobian is exact for
the linear nuisance parameters and the gain, and a central difference for the
others.  Covariances: Fisher ``(J^T J)^-1`` and a heteroscedasticity and
autocorrelation consistent (Newey–West) sandwich ``A^-1 B A^-1``, which stays
honest when the residuals are coloured (smoothing error of the platform
motion, model mismatch).  See ``docs/identification.md``.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from hldesign.errors import ParameterError
from hldesign.identification.carbody import (
    FRICTION_VELOCITY,
    CarBodyInput,
    simulate,
    simulate_friction_sensitivity,
)
from hldesign.identification.lm import levenberg_marquardt
from hldesign.identification.smoother import smooth_motion
from hldesign.identification.status import CONVERGED, ITERATION_LIMIT, WITHIN_NOISE

__all__ = ["CARBODY_FREE", "CHANNELS", "CarBodyFit", "fit_carbody", "newey_west"]

log = logging.getLogger(__name__)

#: Parameters the car-body model can estimate.
CARBODY_FREE = ("c_secondary", "k_secondary", "loadcell_gain", "m_carbody",
                "friction_secondary")
#: Output channels of the car-body model.
CHANNELS = ("F1", "F2", "ac")
_NONLIN = ("k_secondary", "c_secondary", "m_carbody", "friction_secondary")
#: A fit stopped by its iteration/evaluation limit counts as (acceptably) converged if the
#: remaining Gauss-Newton step of every physical parameter is below this many standard errors.
ACCEPT_STEP_SE = 0.1
#: Initial friction level [N] when none is given: a continuation from (almost) the linear
#: model; from 0.1 N fits of 0.2 N logs ran into c -> 0 (measured, docs/identification.md).
_DEFAULT_FRICTION = 0.01
#: Linear nuisance parameters per log: initial state (4), offsets (3), drifts (3).
N_LIN = 10


@dataclass
class CarBodyFit:
    """Raw outcome of :func:`fit_carbody` (see :mod:`hldesign.identification.identify`)."""

    names: tuple
    estimates: np.ndarray
    cov_fisher: np.ndarray
    cov_robust: np.ndarray
    residuals: list  # per log, (3, n) unweighted
    sigma: dict
    status: str
    iterations: int
    evaluations: int
    hac_lags: int
    smoothing: list  # per log, dict of smoother diagnostics
    nuisance: list  # per log, dict of x0 and offsets
    jacobian_rank_ok: bool
    fisher: np.ndarray
    friction_score: dict | None = None
    input_sensitivity: np.ndarray | None = None
    remaining_step_se: float = 0.0


class _Problem:
    """Residuals and Jacobian of all logs for a parameter vector ``q`` (scaled)."""

    def __init__(self, logs, free, values: dict, a: float, length: float, motion=None):
        self.free = tuple(free)
        self.values = dict(values)
        self.a = a
        self.length = length
        self.inputs = []
        self.motion = []
        self.raw = []
        self.meas = []
        self.smoothing = []
        self.lin_scale = []
        self.tcentre = []
        for j, lg in enumerate(logs):
            if motion is not None:
                s1, s2 = motion[j]
            else:
                s1 = smooth_motion(lg.zb1, lg.dt)
                s2 = smooth_motion(lg.zb2, lg.dt)
            inp = CarBodyInput(s1.z, s1.v, s2.z, s2.v, lg.dt, a)
            self.inputs.append(inp)
            self.motion.append((s1, s2))
            self.raw.append((np.asarray(lg.zb1, float), np.asarray(lg.zb2, float)))
            self.meas.append(np.vstack([lg.F1, lg.F2, lg.ac]))
            self.smoothing.append({c: {"sigma_meas": s.sigma_meas, "sigma_z": s.sigma_z,
                                       "sigma_v": s.sigma_v}
                                   for c, s in (("zb1", s1), ("zb2", s2))})
            zs = max(float(np.std(inp.us)), 1e-9)
            vs = max(float(np.std(inp.vs)), 1e-9)
            ts = max(float(np.std(inp.ud)), 1e-9)
            ws = max(float(np.std(inp.vd)), 1e-9)
            tc = np.arange(inp.n) * lg.dt
            tc = tc - tc.mean()  # drift about the mid-time: offsets stay the means
            self.tcentre.append(tc)
            dscale = 1e-2 / max(float(np.std(tc)), 1e-9)
            self.lin_scale.append(np.array([zs, vs, ts, ws, 1e-2, 1e-2, 1e-2,
                                            dscale, dscale, dscale]))
        self.theta0 = np.array([float(values[n]) for n in self.free])
        self.nf = len(self.free)
        self.n_lin = N_LIN
        self.np = self.nf + self.n_lin * len(logs)
        self.evaluations = 0

    def physical(self, q):
        """Parameter dict for the scaled vector ``q``."""
        v = dict(self.values)
        for i, n in enumerate(self.free):
            v[n] = float(q[i] * self.theta0[i])
        return v

    def _forces(self, j, v, x0):
        inp = self.inputs[j]
        m = v["m_carbody"]
        inertia = m * self.length**2 / 12.0
        fr = v.get("friction_secondary", 0.0)
        if fr > 0:
            Fs = simulate(inp, m, inertia, v["k_secondary"], v["c_secondary"], fr, x0=x0,
                          friction_velocity=v.get("friction_velocity", FRICTION_VELOCITY))
            return Fs, None
        Fs, basis = simulate(inp, m, inertia, v["k_secondary"], v["c_secondary"],
                             with_basis=True)
        return Fs + basis @ x0, basis

    def _outputs(self, v, Fs, off, j):
        g = v["loadcell_gain"]
        tc = self.tcentre[j]
        y = np.empty((3, Fs.shape[1]))
        y[0] = g * Fs[0] + off[0] + off[3] * tc
        y[1] = g * Fs[1] + off[1] + off[4] * tc
        y[2] = -(Fs[0] + Fs[1]) / v["m_carbody"] + off[2] + off[5] * tc
        return y

    def _offset_columns(self, J, j, base):
        """Jacobian columns of the offsets and drifts of log ``j`` (in place)."""
        for c in range(3):
            J[:, c, base + 4 + c] = self.lin_scale[j][4 + c]
            J[:, c, base + 7 + c] = self.lin_scale[j][7 + c] * self.tcentre[j]

    def _friction_jacobian(self, j, v, x0, Fs, w):
        """Exact Jacobian of log ``j`` for the friction model (forward sensitivities)."""
        inp = self.inputs[j]
        n = inp.n
        m = v["m_carbody"]
        _, S = simulate_friction_sensitivity(inp, m, m * self.length**2 / 12.0,
                                             v["k_secondary"], v["c_secondary"],
                                             v["friction_secondary"], x0=x0,
                                             friction_velocity=v.get("friction_velocity",
                                                                     FRICTION_VELOCITY))
        g = v["loadcell_gain"]
        J = np.zeros((n, 3, self.np))
        cols = {"k_secondary": 0, "c_secondary": 1, "friction_secondary": 2}
        for i, name in enumerate(self.free):
            if name == "loadcell_gain":
                J[:, 0, i] = Fs[0] * self.theta0[i]
                J[:, 1, i] = Fs[1] * self.theta0[i]
                continue
            d = S[:, :, cols[name]] * self.theta0[i]
            J[:, 0, i] = g * d[0]
            J[:, 1, i] = g * d[1]
            J[:, 2, i] = -(d[0] + d[1]) / m
        base = self.nf + N_LIN * j
        for c in range(4):
            d = S[:, :, 3 + c] * self.lin_scale[j][c]
            J[:, 0, base + c] = g * d[0]
            J[:, 1, base + c] = g * d[1]
            J[:, 2, base + c] = -(d[0] + d[1]) / m
        self._offset_columns(J, j, base)
        J *= w[None, :, None]
        return J.reshape(n * 3, self.np)

    def residual_jacobian(self, q, w, jac: bool = True):
        """Weighted residuals ``r`` and ``J = dr/dq`` (stacked over logs, time-major)."""
        self.evaluations += 1
        v = self.physical(q)
        rs, Js = [], []
        for j, inp in enumerate(self.inputs):
            lin = q[self.nf + N_LIN * j: self.nf + N_LIN * (j + 1)] * self.lin_scale[j]
            x0, off = lin[:4], lin[4:]
            Fs, basis = self._forces(j, v, x0)
            y = self._outputs(v, Fs, off, j)
            R = (y - self.meas[j]) * w[:, None]
            rs.append(R.T.ravel())
            if not jac:
                continue
            n = inp.n
            if v.get("friction_secondary", 0.0) > 0 and "m_carbody" not in self.free:
                Js.append(self._friction_jacobian(j, v, x0, Fs, w))
                continue
            J = np.zeros((n, 3, self.np))
            for i, name in enumerate(self.free):
                if name == "loadcell_gain":
                    J[:, 0, i] = Fs[0] * self.theta0[i]
                    J[:, 1, i] = Fs[1] * self.theta0[i]
                    continue
                h = 1e-5 * abs(q[i]) + 1e-8
                cols = []
                for sgn in (1.0, -1.0):
                    qq = np.array(q, float)
                    qq[i] += sgn * h
                    vv = self.physical(qq)
                    Fh, _ = self._forces(j, vv, x0)
                    cols.append(self._outputs(vv, Fh, off, j))
                J[:, :, i] = ((cols[0] - cols[1]) / (2 * h)).T
            base = self.nf + N_LIN * j
            g = v["loadcell_gain"]
            for c in range(4):
                if basis is not None:
                    b = basis[:, :, c]
                else:  # friction model: initial-state sensitivity by differences
                    e = np.zeros(4)
                    e[c] = 1e-3 * self.lin_scale[j][c]
                    Fp, _ = self._forces(j, v, x0 + e)
                    b = (Fp - Fs) / e[c]
                J[:, 0, base + c] = g * b[0] * self.lin_scale[j][c]
                J[:, 1, base + c] = g * b[1] * self.lin_scale[j][c]
                J[:, 2, base + c] = -(b[0] + b[1]) / v["m_carbody"] * self.lin_scale[j][c]
            self._offset_columns(J, j, base)
            J *= w[None, :, None]
            Js.append(J.reshape(n * 3, self.np))
        r = np.concatenate(rs)
        return (r, np.vstack(Js)) if jac else (r, None)


#: Lower bound of the scaled physical parameters (value / start) in the fits.
_LOWER = 1e-3


def _remaining_step_se(A, Ai, g, q, nf: int) -> float:
    """Largest remaining Gauss-Newton step of a physical parameter in standard errors.

    A parameter on its lower bound (e.g. friction ~ 0) whose step points out of the
    box is held there and the step of the others is recomputed without it (the
    active set), so a fit converged on a bound looks converged.
    """
    if not nf:
        return 0.0
    step = -(Ai @ g)
    held = np.zeros(q.size, bool)
    held[:nf] = (q[:nf] <= _LOWER * (1 + 1e-9)) & (step[:nf] < 0)
    if held.any():
        keep = ~held
        step = np.zeros(q.size)
        step[keep] = -(np.linalg.pinv(A[np.ix_(keep, keep)]) @ g[keep])
    se = np.sqrt(np.maximum(np.diag(Ai)[:nf], 1e-300))
    return float(np.max(np.abs(step[:nf]) / se))


def _lm(problem: _Problem, q, w, max_iter: int, tol: float, step_tol: float = 1e-7,
        max_evaluations: int | None = None):
    """Levenberg–Marquardt on ``0.5 |r|^2``; returns ``(q, r, J, status, iterations)``.

    The physical parameters stay positive (scaled lower bound ``1e-3``);
    converged when the largest relative step of a physical parameter is below
    ``step_tol`` and the relative cost decrease below ``tol``.
    """
    nf = problem.nf
    lower = np.full(q.size, -np.inf)
    lower[:nf] = _LOWER

    def converged(q, qn, step, dec):
        rel = float(np.max(np.abs(step[:nf]) / np.maximum(np.abs(q[:nf]), 1e-2))) if nf else 0.0
        return rel < step_tol and dec < tol

    return levenberg_marquardt(lambda qq, jac: problem.residual_jacobian(qq, w, jac=jac), q,
                               max_iter=max_iter, converged=converged, lower=lower,
                               lam0=1e-4, max_tries=25, max_evaluations=max_evaluations)


def newey_west(J: np.ndarray, r: np.ndarray, n_time: list, lags: int) -> np.ndarray:
    """Newey–West estimate of ``B = Var(J^T r)`` with Bartlett weights.

    Parameters
    ----------
    J : numpy.ndarray, (m, p)
        Weighted Jacobian, rows time-major per log (three channels per sample).
    r : numpy.ndarray, (m,)
        Weighted residuals.
    n_time : list of int
        Samples of each log (scores are not correlated across logs).
    lags : int
        Bandwidth [samples].

    Returns
    -------
    numpy.ndarray, (p, p)
    """
    p = J.shape[1]
    B = np.zeros((p, p))
    off = 0
    for n in n_time:
        Jl = J[off:off + 3 * n].reshape(n, 3, p)
        rl = r[off:off + 3 * n].reshape(n, 3)
        s = np.einsum("kcp,kc->kp", Jl, rl)  # score per sample
        B += s.T @ s
        for lag in range(1, lags + 1):
            wgt = 1.0 - lag / (lags + 1.0)
            G = s[lag:].T @ s[:-lag]
            B += wgt * (G + G.T)
        off += 3 * n
    return B


def _hac_lags(residuals: list) -> int:
    """Bandwidth: twice the longest lag at which a channel's residual autocorrelation
    is still above ``2 / sqrt(n)`` (bounded to ``[10, n / 20]``)."""
    longest = 1
    n_min = min(R.shape[1] for R in residuals)
    for R in residuals:
        for x in R:
            x = x - x.mean()
            n = x.size
            f = np.fft.rfft(x, 2 * n)
            ac = np.fft.irfft(f * np.conj(f))[: n // 4]
            ac = ac / ac[0]
            thr = 2.0 / math.sqrt(n)
            above = np.nonzero(np.abs(ac[1:]) > thr)[0]
            # first lag after which the autocorrelation stays below the threshold
            if above.size:
                runs = np.diff(above)
                gap = np.nonzero(runs > 20)[0]
                last = above[gap[0]] if gap.size else above[-1]
                longest = max(longest, int(last) + 1)
    return int(min(max(2 * longest, 10), max(10, n_min // 20)))


def fit_carbody(logs, free, values: dict, unit_offset: float, carbody_length: float,
                max_iter: int = 50, tol: float = 1e-10, sigma0: dict | None = None,
                reweight_rounds: int = 4, motion=None,
                sensitivity: bool = True, step_tol: float = 1e-7,
                max_evaluations: int | None = None,
                accept_step_se: float | None = None) -> CarBodyFit:
    """Fit the car-body model to ``logs`` (see the module docstring).

    Parameters
    ----------
    logs : list of RigLog
    free : sequence of str
        Names from :data:`CARBODY_FREE`.
    values : dict
        Initial/fixed values of ``m_carbody`` [kg], ``k_secondary`` [N/m],
        ``c_secondary`` [N s/m], ``loadcell_gain`` [-], ``friction_secondary`` [N].
    unit_offset, carbody_length : float
        Geometry [m].
    max_iter : int
        Iteration limit of each Levenberg–Marquardt round.
    tol : float
        Relative cost decrease taken as converged.
    sigma0 : dict, optional
        Initial channel weights ``F1, F2`` [N], ``ac`` [m/s^2].
    reweight_rounds : int
        Rounds of re-estimating the channel standard deviations.
    motion : list of (SmoothedMotion, SmoothedMotion), optional
        Precomputed smoothed platform motion per log (e.g. slices of a longer log's).
    sensitivity : bool
        Compute the input-reconstruction sensitivity (:func:`input_sensitivity`).
    step_tol : float
        Largest relative step of a physical parameter taken as converged.
    max_evaluations : int, optional
        Budget of model evaluations over all rounds (bounds the time of a fit with
        friction); when spent the fit stops with ``"iteration-limit"``.
    accept_step_se : float, optional
        A fit stopped by a limit whose remaining Gauss–Newton step moves every
        physical parameter by less than this many standard errors is reported as
        ``"converged-within-noise"`` (statistically converged); e.g.
        :data:`ACCEPT_STEP_SE`.  ``None``: a stopped fit stays stopped.

    Returns
    -------
    CarBodyFit
    """
    bad = [n for n in free if n not in CARBODY_FREE]
    if bad:
        raise ParameterError(f"identify: the car-body model cannot estimate {bad}; it "
                             f"estimates {', '.join(CARBODY_FREE)} (use --model loop for "
                             "m_bogie or k_primary)")
    values = dict(values)
    values.setdefault("friction_secondary", 0.0)
    if "friction_secondary" in free and values["friction_secondary"] <= 0:
        values["friction_secondary"] = _DEFAULT_FRICTION
    problem = _Problem(logs, free, values, unit_offset, carbody_length, motion)
    sig = dict({"F1": 9.8e-3, "F2": 9.8e-3, "ac": 2e-3}, **(sigma0 or {}))
    w = np.array([1.0 / sig[c] for c in CHANNELS])
    q = np.zeros(problem.np)
    q[:problem.nf] = 1.0
    total_it = 0
    status = CONVERGED
    for rnd in range(reweight_rounds):
        left = None if max_evaluations is None else max_evaluations - problem.evaluations
        q, r, J, status, it = _lm(problem, q, w, max_iter, tol, step_tol, left)
        total_it += it
        res = _unweighted(problem, r, w)
        new_sig = np.sqrt(np.mean(np.hstack(res) ** 2, axis=1))
        change = float(np.max(np.abs(new_sig * w - 1.0)))
        w = 1.0 / new_sig
        log.info("identify: round %d, %s after %d iterations, weight change %.2e",
                 rnd + 1, status, it, change)
        if change < 1e-3:
            break
    r, J = problem.residual_jacobian(q, w)
    res = _unweighted(problem, r, w)
    A = J.T @ J
    d = np.sqrt(np.diag(A))
    rank_ok = bool(np.all(d > 0)) and np.linalg.cond(A / np.outer(d, d)) < 1e12
    Ai = np.linalg.pinv(A)
    nf = problem.nf
    step_se = _remaining_step_se(A, Ai, J.T @ r, q, nf)
    if status == ITERATION_LIMIT and accept_step_se is not None \
            and step_se < accept_step_se:
        # stopped by the limit where one more Gauss-Newton step would move every physical
        # parameter by less than accept_step_se standard errors: statistically converged
        status = WITHIN_NOISE
    lags = _hac_lags(res)
    B = newey_west(J, r, [inp.n for inp in problem.inputs], lags)
    cov_r = Ai @ B @ Ai
    shift = input_sensitivity(problem, q, w, J, Ai) if sensitivity else None
    fscore = None if "friction_secondary" in free else friction_score(problem, q, w, J, r, lags)
    D = np.diag(problem.theta0)
    est = q[:nf] * problem.theta0
    nuis = []
    for j in range(len(logs)):
        lin = q[nf + N_LIN * j: nf + N_LIN * (j + 1)] * problem.lin_scale[j]
        nuis.append({"initial_state": lin[:4].tolist(),
                     "offsets": {c: float(lin[4 + i]) for i, c in enumerate(CHANNELS)},
                     "drift_per_s": {c: float(lin[7 + i]) for i, c in enumerate(CHANNELS)}})
    fit = CarBodyFit(
        names=problem.free, estimates=est, cov_fisher=D @ Ai[:nf, :nf] @ D,
        cov_robust=D @ cov_r[:nf, :nf] @ D, residuals=res,
        sigma={c: float(1.0 / w[i]) for i, c in enumerate(CHANNELS)}, status=status,
        iterations=total_it, evaluations=problem.evaluations, hac_lags=lags,
        smoothing=problem.smoothing, nuisance=nuis, jacobian_rank_ok=rank_ok,
        friction_score=fscore, input_sensitivity=shift, remaining_step_se=step_se,
        fisher=D @ A[:nf, :nf] @ D if nf else np.zeros((0, 0)))
    fit.motion = problem.motion
    return fit


#: Factor on the smoother's q/r for the alternative input reconstruction.
ALT_SMOOTHING = 1e3


def input_sensitivity(problem: _Problem, q, w, J, Ai) -> np.ndarray:
    """Change of the physical estimates when the platform motion is smoothed less.

    The smoothed platform motion is a modelling choice (the white-jerk prior);
    its error is what remains of the errors in variables, and a platform whose
    motion is not that smooth (a stiff servo, zero-order-hold command steps)
    biases the estimates.  This is the one-Gauss–Newton-step change of the
    estimates ``-A^-1 J^T r_alt`` when every platform signal is re-smoothed with
    ``ALT_SMOOTHING`` times the fitted ``q / r`` (about 3x the bandwidth);
    :mod:`hldesign.identification.identify_physical` adds it to the robust variance as a
    systematic term.

    Returns
    -------
    numpy.ndarray
        Shift of the free physical parameters (SI units, fit order).
    """
    saved = problem.inputs
    alt = []
    for j, inp in enumerate(saved):
        s1, s2 = problem.motion[j]
        z1, z2 = problem.raw[j]
        a1 = smooth_motion(z1, inp.dt, lam=s1.ratio * ALT_SMOOTHING)
        a2 = smooth_motion(z2, inp.dt, lam=s2.ratio * ALT_SMOOTHING)
        alt.append(CarBodyInput(a1.z, a1.v, a2.z, a2.v, inp.dt, problem.a))
    try:
        problem.inputs = alt
        r_alt, _ = problem.residual_jacobian(q, w, jac=False)
    finally:
        problem.inputs = saved
    dq = -Ai @ (J.T @ r_alt)
    return dq[:problem.nf] * problem.theta0


#: Velocity scales [m/s] of the friction score test: a friction ``tanh(v / v0)`` whose
#: ``v0`` is comparable with the relative velocities (1e-3 m/s on the vertical rig) is
#: largely viscous and hides in c; the regressor of the right scale exposes it.
SCORE_VELOCITIES = (1e-4, 3e-4, 1e-3, 3e-3)


def friction_score(problem: _Problem, q, w, J, r, lags: int,
                   velocities=SCORE_VELOCITIES) -> dict:
    """Lagrange-multiplier (score) test of the linear fit against secondary friction.

    The regressor is the direct effect of a unit smooth Coulomb friction
    ``tanh(dv / v0)`` in each unit on ``F1, F2`` (times the gain) and on
    ``ac`` (``-sum / m_carbody``), with ``dv`` the fitted relative velocity;
    it is projected on the orthogonal complement of the fit's Jacobian, and its
    inner product with the weighted residuals is divided by its Newey–West
    standard deviation.  About N(0, 1) without friction; large (``|t| > 4``)
    when friction is present.  The statistic ``t`` is that of the first velocity
    scale in ``velocities`` [m/s]; it is also computed for the others, and the
    scale with the largest ``|t|`` (``velocity_scale``) starts the friction refit.

    Returns
    -------
    dict
        ``{"t": float, "friction_estimate_N": float, "velocity_scale": float,
        "t_max": float, "t_by_velocity": {v0: t}}`` (``friction_estimate_N``: the
        one-step estimate of the friction level at the first scale).
    """
    v = problem.physical(q)
    m = v["m_carbody"]
    dvs = []
    for j, inp in enumerate(problem.inputs):
        lin = q[problem.nf + N_LIN * j: problem.nf + N_LIN * (j + 1)] * problem.lin_scale[j]
        _, dv = simulate(inp, m, m * problem.length**2 / 12.0, v["k_secondary"],
                         v["c_secondary"], x0=lin[:4], with_dv=True)
        dvs.append(dv)
    best, table, out = None, {}, {}
    for v0 in velocities:
        cols = []
        for dv in dvs:
            f = np.tanh(dv / v0)
            col = np.vstack([v["loadcell_gain"] * f[0], v["loadcell_gain"] * f[1],
                             -(f[0] + f[1]) / m]) * w[:, None]
            cols.append(col.T.ravel())
        c = np.concatenate(cols)
        beta = np.linalg.lstsq(J, c, rcond=None)[0]
        cp = c - J @ beta
        s = float(cp @ r)
        V = newey_west(cp[:, None], r, [inp.n for inp in problem.inputs], lags)[0, 0]
        t = s / math.sqrt(V) if V > 0 else 0.0
        est = -s / float(cp @ cp) if float(cp @ cp) > 0 else 0.0
        table[float(v0)] = float(t)
        if v0 == velocities[0]:  # the test statistic: at the first (smallest) scale
            out = {"t": float(t), "friction_estimate_N": float(est)}
        if best is None or abs(t) > abs(table[best]):
            best = float(v0)
    # the largest |t| only points the friction refit to a scale: tested as the verdict,
    # the larger scales (close to viscous) also pick up the platform-velocity misfit of
    # fast platforms (t -4.9 at 3e-3 m/s on a frictionless 40 Hz rig, -3.6 at 1e-4)
    out.update(velocity_scale=best, t_max=table[best], t_by_velocity=table)
    return out


def _unweighted(problem: _Problem, r, w):
    out = []
    off = 0
    for inp in problem.inputs:
        n = inp.n
        out.append(r[off:off + 3 * n].reshape(n, 3).T / w[:, None])
        off += 3 * n
    return out
