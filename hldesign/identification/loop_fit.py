"""The loop fit: the whole hardware-in-the-loop rig driven by the commanded irregularity.

The weighted output-error residuals of the loop model (:mod:`hldesign.rig.hil`), their
Jacobian by CasADi forward AD (compiled into the disk cache), minimised by IPOPT, or by
an independent numpy Gauss–Newton (``solver="gauss-newton"``).  The estimator
:class:`~hldesign.identification.loop_estimator.LoopEstimator` runs it;
:func:`hldesign.identification.identify.identify` is the front end.
"""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
import warnings
from pathlib import Path

import casadi as ca
import numpy as np

from hldesign._cache import registered
from hldesign.errors import ParameterError, SolverError
from hldesign.identification.result import (
    _CONVERGED,
    _TINY_STEP,
    DEFAULT_FREE,
    EXTRA_NAMES,
    MAX_CONDITION,
    IdentifiabilityError,
    IdentificationResult,
    _check_request,
    _sha256,
)
from hldesign.interrupts import check_interrupt, interruptible
from hldesign.rig.hil import NOISE_SIGMA, NX, OUTPUTS, model_for, simulate_sensitivities
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters
from hldesign.simulation.compiled import compile_cached, have_compiler

__all__ = ["objective_function", "SOLVERS"]

def _build(logs, free, fixed: RigParameters, theta0: np.ndarray, sigma: dict):
    model = model_for(fixed)
    q = ca.MX.sym("q", len(free))
    base = [getattr(fixed, n) for n in CANONICAL_NAMES]
    pvec = []
    for n in CANONICAL_NAMES:
        pvec.append(q[free.index(n)] * theta0[free.index(n)] if n in free
                    else base[CANONICAL_NAMES.index(n)])
    p = ca.vertcat(*pvec)
    w = np.array([1.0 / sigma[c] for c in OUTPUTS])
    res = []
    for log in logs:
        n = log.n_samples
        sim = model.simulator(n)
        Y = sim(p, np.vstack([log.zg1, log.zg2]), np.zeros((2, n)))
        M = np.vstack([log.column(c) for c in OUTPUTS])
        R = (Y - M) * ca.DM(w)  # 5 x n, broadcast per row
        res.append(ca.vec(R))
    r = ca.vertcat(*res)
    return q, r


def objective_function(logs, free=DEFAULT_FREE, fixed: RigParameters | None = None,
                       initial=None, sigma=None):
    """Return ``(f, scale)``: CasADi ``f(q) -> (0.5 sum r^2, grad)`` and the scale.

    ``q`` are the free parameters divided by ``scale`` (their initial values);
    useful to check gradients against finite differences.
    """
    direction, free = _check_request(logs, free)
    fixed = fixed or RigParameters.design(direction)
    theta0 = _initial(free, fixed, initial)
    q, r = _build(logs, free, fixed, theta0, dict(NOISE_SIGMA, **(sigma or {})))
    f = 0.5 * ca.sumsqr(r)
    return ca.Function("objective", [q], [f, ca.gradient(f, q)]), theta0


def _residual_jacobian(logs, free, fixed: RigParameters, theta0: np.ndarray, sigma: dict):
    """Return ``rj(q) -> (r, J)``: weighted residuals and their Jacobian in ``q``.

    Same residual vector as :func:`_build` (per log, per sample the five
    channels), computed with :func:`hldesign.rig.hil.simulate_sensitivities`
    (forward sensitivities of the linear loop, numpy), not by CasADi AD.
    """
    model = model_for(fixed)
    base = np.array([getattr(fixed, n) for n in CANONICAL_NAMES], dtype=float)
    idx = [CANONICAL_NAMES.index(n) for n in free]
    w = np.array([1.0 / sigma[c] for c in OUTPUTS])[:, None]
    data = [(np.vstack([log.zg1, log.zg2]), np.vstack([log.column(c) for c in OUTPUTS]))
            for log in logs]

    def rj(q):
        pv = base.copy()
        pv[idx] = np.asarray(q, float) * theta0
        rs, Js = [], []
        for U, M in data:
            Y, dY = simulate_sensitivities(model, pv, U, idx)
            rs.append(((Y - M) * w).T.ravel())
            Js.append(np.stack([(dY[j] * w).T.ravel() * theta0[j] for j in range(len(idx))],
                               axis=1))
        return np.concatenate(rs), np.vstack(Js)

    return rj


#: Samples per compiled chunk of the residual recursion (a log is padded to a multiple).
CHUNK = 500
#: Solvers accepted by :func:`identify`.
SOLVERS = ("ipopt", "gauss-newton")
#: (nf, CHUNK, compile) -> (compiled chunk Function, backend); per process.
_CHUNK_FUNCS: dict[tuple, tuple] = registered("hldesign.identification.identify._CHUNK_FUNCS")


def _augmented_step(nf: int) -> ca.Function:
    """One controller period of the loop with forward sensitivities and GN accumulators.

    The nominal step ``x+ = Phi x + Gam zg``, ``r = W (C x+ - m)`` is
    differentiated by CasADi forward-mode AD (``jtimes``, ``nf`` directions)
    with respect to ``x`` and the entries of ``Phi, Gam, C``; the seeds are the
    state sensitivities ``S = dx/dq`` and ``dPhi/dq, dGam/dq, dC/dq``, so
    ``S+`` and the residual Jacobian row block ``J_k = dr/dq`` follow by the
    chain rule.  The augmented state carries ``x, vec(S)`` and the running sums
    ``0.5 |r|^2``, ``J^T r`` and ``vec(J^T J)``.

    Signature ``(xa, zg (2), m (5), w (5), Phi, Gam, C, dPhi, dGam, dC) -> (xa+, r (5))``
    with ``dPhi = [dPhi/dq_1, ..., dPhi/dq_nf]`` (12 x 12 nf) etc.
    """
    x = ca.SX.sym("x", NX)
    S = ca.SX.sym("S", NX, nf)
    acc = ca.SX.sym("acc", 1 + nf + nf * nf)
    u = ca.SX.sym("zg", 2)
    m = ca.SX.sym("m", 5)
    w = ca.SX.sym("w", 5)
    Ph = ca.SX.sym("Phi", NX, NX)
    Ga = ca.SX.sym("Gam", NX, 2)
    Cs = ca.SX.sym("C", 5, NX)
    dPh = ca.SX.sym("dPhi", NX, NX * nf)
    dGa = ca.SX.sym("dGam", NX, 2 * nf)
    dCs = ca.SX.sym("dC", 5, NX * nf)
    xn = ca.mtimes(Ph, x) + ca.mtimes(Ga, u)
    rk = (ca.mtimes(Cs, xn) - m) * w
    wrt = ca.vertcat(x, ca.vec(Ph), ca.vec(Ga), ca.vec(Cs))
    seeds = ca.horzcat(*[ca.vertcat(S[:, j], ca.vec(dPh[:, NX * j:NX * (j + 1)]),
                                    ca.vec(dGa[:, 2 * j:2 * j + 2]),
                                    ca.vec(dCs[:, NX * j:NX * (j + 1)])) for j in range(nf)])
    d = ca.jtimes(ca.vertcat(xn, rk), wrt, seeds)  # forward mode, nf directions
    Sn, Jk = d[:NX, :], d[NX:, :]
    accn = acc + ca.vertcat(0.5 * ca.dot(rk, rk), ca.mtimes(Jk.T, rk),
                            ca.vec(ca.mtimes(Jk.T, Jk)))
    xa = ca.vertcat(x, ca.vec(S), acc)
    xan = ca.vertcat(xn, ca.vec(Sn), accn)
    return ca.Function(f"hlid_step_{nf}", [xa, u, m, w, Ph, Ga, Cs, dPh, dGa, dCs],
                       [xan, rk])


def _chunk_function(nf: int, compile: bool | None = None):
    """``CHUNK`` steps of :func:`_augmented_step` (``mapaccum``), compiled to C if possible.

    The C source is generated by :class:`casadi.CodeGenerator`, compiled with
    :func:`hldesign.simulation.compiled.compile_cached` into the project's
    compile cache (keyed by a hash of source, flags and compiler, so it is
    built once per machine) and loaded with :func:`casadi.external`.  Without a compiler (or
    with ``compile=False``) the CasADi virtual machine runs the same Function.

    Returns
    -------
    fun : casadi.Function
        ``(xa0, ZG (2 x CHUNK), M (5 x CHUNK), W (5 x CHUNK), Phi, Gam, C, dPhi, dGam, dC)
        -> (xa after the last step, R (5 x CHUNK))``.
    backend : {"compiled-c", "casadi-vm"}
    """
    key = (nf, CHUNK, compile is not False)
    if key in _CHUNK_FUNCS:
        return _CHUNK_FUNCS[key]
    step = _augmented_step(nf)
    inner = step.mapaccum(f"hlid_acc_{nf}_{CHUNK}", CHUNK)
    args = [ca.MX.sym(step.name_in(i), step.size1_in(i),
                      step.size2_in(i) * (CHUNK if i in (1, 2, 3) else 1))
            for i in range(step.n_in())]
    X, R = inner(*args)
    fun = ca.Function(f"hlid_chunk_{nf}_{CHUNK}", args, [X[:, -1], R])
    backend = "casadi-vm"
    cc = have_compiler() if compile is not False else None
    if cc is not None:
        try:
            fun = _compiled(fun, cc)
            backend = "compiled-c"
        except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
            warnings.warn(f"identify: running the residual uncompiled ({exc})", stacklevel=3)
    elif compile:
        warnings.warn("identify: no C compiler found; running the residual in the CasADi "
                      "virtual machine", stacklevel=3)
    _CHUNK_FUNCS[key] = (fun, backend)
    return fun, backend


def _compiled(fun: ca.Function, cc: str) -> ca.Function:
    """Generate C for ``fun``, compile it into the disk cache (once) and load it."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{fun.name()}.c", {"with_header": False,
                                                  "casadi_real": "double"})
        cg.add(fun)
        cg.generate(tmp + os.sep)
        source = Path(tmp, f"{fun.name()}.c").read_text()
    lib = compile_cached(source, "hlid", cc=cc)
    return ca.external(fun.name(), str(lib))


class _CasadiProblem:
    """Weighted residuals of all logs and their Gauss–Newton sums as CasADi Functions.

    ``q`` (free parameters / initial values) -> canonical ``p`` -> loop
    matrices and their parameter Jacobians (CasADi AD of
    :attr:`HILModel.sensitivities`, chained with ``dp/dq``) -> per log a
    ``mapaccum`` over the compiled ``CHUNK``-step Functions (single shooting;
    the log is zero-padded to a multiple of ``CHUNK`` with zero weights).

    Attributes
    ----------
    gn : casadi.Function
        ``q -> (f, g, H)``: ``0.5 |r|^2``, ``J^T r`` and ``J^T J``.
    residuals : casadi.Function
        ``q -> (R_1, ..., R_L)``: weighted residuals, 5 x n per log.
    backend : str
    """

    def __init__(self, logs, free, fixed: RigParameters, theta0, sigma, compile=None):
        nf = len(free)
        model = model_for(fixed)
        chunk, self.backend = _chunk_function(nf, compile)
        q = ca.MX.sym("q", nf)
        base = [getattr(fixed, n) for n in CANONICAL_NAMES]
        idx = [CANONICAL_NAMES.index(n) for n in free]
        p = ca.vertcat(*[q[free.index(n)] * theta0[free.index(n)] if n in free else base[i]
                         for i, n in enumerate(CANONICAL_NAMES)])
        Phi, Gam, C, dPhi, dGam, dC = model.sensitivities(p)
        dPhi_q = ca.horzcat(*[ca.reshape(dPhi[:, i], NX, NX) * theta0[j]
                              for j, i in enumerate(idx)])
        dGam_q = ca.horzcat(*[ca.reshape(dGam[:, i], NX, 2) * theta0[j]
                              for j, i in enumerate(idx)])
        dC_q = ca.horzcat(*[ca.reshape(dC[:, i], 5, NX) * theta0[j] for j, i in enumerate(idx)])
        w = np.array([1.0 / sigma[c] for c in OUTPUTS])[:, None]
        na = NX * (1 + nf) + 1 + nf + nf * nf
        tot = 0
        Rs = []
        for log in logs:
            n = log.n_samples
            nc = -(-n // CHUNK)
            pad = nc * CHUNK - n
            U = np.hstack([np.vstack([log.zg1, log.zg2]), np.zeros((2, pad))])
            M = np.hstack([np.vstack([log.column(c) for c in OUTPUTS]), np.zeros((5, pad))])
            W = np.hstack([np.repeat(w, n, axis=1), np.zeros((5, pad))])
            outer = chunk.mapaccum(f"hlid_log_{nc}", nc)
            X, R = outer(ca.DM.zeros(na, 1), U, M, W, Phi, Gam, C, dPhi_q, dGam_q, dC_q)
            tot = tot + X[NX * (1 + nf):, -1]
            Rs.append(R[:, :n])
        f = tot[0]
        g = tot[1:1 + nf]
        H = ca.reshape(tot[1 + nf:], nf, nf)
        self.gn = ca.Function("hlid_gn", [q], [f, g, H])
        self.residuals = ca.Function("hlid_res", [q], Rs)
        self.nf = nf
        self.evaluations = 0


class _Cached(ca.Callback):
    """``q -> (f, g, H)`` of :class:`_CasadiProblem`, remembering the last point.

    IPOPT asks for ``f``, ``grad f`` and the Hessian at the same ``q``; one
    evaluation of the residual recursion serves all three.  Finite
    differences are only enabled so that CasADi can build (never call) the
    derivative Functions ``nlpsol`` sets up by default.
    """

    def __init__(self, problem: _CasadiProblem):
        ca.Callback.__init__(self)
        self.problem = problem
        self._last = None
        self.construct("hlid_cached", {"enable_fd": True})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 3

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.problem.nf, 1)

    def get_sparsity_out(self, i):
        nf = self.problem.nf
        return [ca.Sparsity.dense(1, 1), ca.Sparsity.dense(nf, 1),
                ca.Sparsity.dense(nf, nf)][i]

    def eval(self, arg):
        q = np.array(arg[0]).ravel()
        if self._last is None or not np.array_equal(q, self._last[0]):
            self.problem.evaluations += 1
            self._last = (q.copy(), [ca.DM(v) for v in self.problem.gn(q)])
        return self._last[1]


def _solve_ipopt(problem: _CasadiProblem, max_iter: int, tol: float,
                 lower: float = 1e-3, upper: float = 1e3):
    """IPOPT on ``min 0.5 |r(q)|^2``, ``lower <= q <= upper``, from ``q = 1``.

    The gradient ``J^T r`` and the Gauss–Newton Hessian ``J^T J`` (in place of
    the exact Hessian of the Lagrangian) are supplied as ``grad_f`` and
    ``hess_lag``.  Returns ``(q, status, iterations)``.
    """
    nf = problem.nf
    cb = _Cached(problem)
    x = ca.MX.sym("q", nf)
    p = ca.MX.sym("p", 0)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", 0)
    f, g, H = cb(x)
    grad_f = ca.Function("hlid_grad_f", [x, p], [f, g], ["x", "p"], ["f", "grad_f_x"])
    hess = ca.Function("hlid_hess_l", [x, p, lam_f, lam_g], [ca.triu(lam_f * H)],
                       ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    opts = {"grad_f": grad_f, "hess_lag": hess, "calc_lam_p": False, "print_time": False,
            "ipopt": {"print_level": 0, "sb": "yes", "max_iter": int(max_iter), "tol": tol,
                      "hessian_approximation": "exact", "mu_strategy": "adaptive"}}
    solver = ca.nlpsol("hlid_ipopt", "ipopt", {"x": x, "f": f}, opts)
    sol = solver(x0=np.ones(nf), lbx=lower, ubx=upper)
    stats = solver.stats()
    return np.array(sol["x"]).ravel(), stats["return_status"], int(stats["iter_count"])


def _gauss_newton(rj, nf: int, max_iter: int = 100, tol: float = 1e-10,
                  lower: float = 1e-3, upper: float = 1e3):
    """Damped Gauss-Newton (Levenberg-Marquardt) on ``0.5 |r(q)|^2`` from ``q = 1``.

    Returns ``(q, r, J, status, iterations)``; converged when the relative step
    or the relative decrease of the cost is below its tolerance
    (:func:`hldesign.identification.lm.levenberg_marquardt`).
    """
    from hldesign.identification.lm import levenberg_marquardt

    step_tol = max(tol, 1e-12) ** 0.5 * 1e-2

    def converged(q, qn, step, dec):
        rel = float(np.max(np.abs(qn - q) / np.maximum(np.abs(q), 1e-12)))
        return rel < step_tol or dec < tol

    return levenberg_marquardt(lambda q, jac: rj(q), np.ones(nf), max_iter=max_iter,
                               converged=converged, lower=lower, upper=upper, lam0=1e-6,
                               max_tries=30)


def _initial(free, fixed, initial):
    if initial is None:
        init = {}
    elif isinstance(initial, RigParameters):
        init = initial.canonical()
    else:
        init = dict(initial)
        unknown = [n for n in init if n not in CANONICAL_NAMES]
        if unknown:
            raise ParameterError(f"identify: unknown parameter name(s) in initial: {unknown}")
    theta0 = np.array([float(init.get(n, getattr(fixed, n))) for n in free])
    for n, v in zip(free, theta0, strict=True):
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"identify: initial {n} must be positive and finite, got {v}")
    return theta0


def _check_columns(logs, free, fixed) -> None:
    """Units and signs of every log's columns (:mod:`hldesign.rig.log_physics`)."""
    from hldesign.rig.log_physics import check_log_physics

    direction, _ = _check_request(logs, free)
    ref = fixed or RigParameters.design(direction)
    for lg in logs:
        check_log_physics(lg, ref.m_carbody, ref.k_secondary)


def _check_loop_logs(logs, fixed: RigParameters) -> None:
    """The loop model needs every controller sample at the controller period."""
    for log in logs:
        rate = log.metadata.get("controller_rate_hz") if log.metadata else None
        if rate is not None and not math.isclose(float(rate), log.sample_rate_hz,
                                                 rel_tol=1e-9):
            raise ParameterError(
                f"identify: {log.name}: controller_rate_hz {float(rate):g} differs from "
                f"sample_rate_hz {log.sample_rate_hz:g}; the loop model needs every "
                "controller sample; use the car-body model (model='carbody')")
        if not math.isclose(log.dt, fixed.controller_period, rel_tol=1e-9):
            raise ParameterError(
                f"identify: {log.name}: sample period {log.dt} s differs from the controller "
                f"period {fixed.controller_period} s the model assumes")


def _loop_request(logs, free, fixed, sigma, solver):
    """Checked ``(direction, free, fixed, sigma)`` of a loop-model request."""
    direction, free = _check_request(logs, free)
    extra = [n for n in free if n in EXTRA_NAMES]
    if extra:
        raise ParameterError(f"identify: {extra} only in the car-body model (model='carbody')")
    fixed = fixed or RigParameters.design(direction)
    _check_loop_logs(logs, fixed)
    sig = dict(NOISE_SIGMA, **(sigma or {}))
    for c in OUTPUTS:
        if not (sig[c] > 0 and math.isfinite(sig[c])):
            raise ParameterError(f"identify: sigma[{c!r}] must be positive, got {sig[c]!r}")
    if solver not in SOLVERS:
        raise ParameterError(f"identify: unknown solver {solver!r}; expected one of {SOLVERS}")
    return direction, free, fixed, sig


def _solve_loop(logs, free, fixed, theta0, sig, max_iter, tol, solver, compile) -> dict:
    """The loop model's output-error solve by ``solver``: optimum (scaled by ``theta0``),
    stacked weighted residuals, Gauss-Newton information, status, iterations, backend,
    evaluations and (IPOPT) the problem."""
    if solver == "ipopt":
        problem = _CasadiProblem(logs, free, fixed, theta0, sig, compile=compile)
        with interruptible():
            qopt, status, iters = _solve_ipopt(problem, max_iter, tol)
        check_interrupt()
        _, _, H_opt = (np.array(v) for v in problem.gn(qopt))
        rv = np.concatenate([np.asarray(R).T.ravel() for R in
                             (problem.residuals(qopt) if len(logs) > 1
                              else [problem.residuals(qopt)])])
        return {"q": qopt, "rv": rv, "fisher": np.atleast_2d(H_opt), "status": status,
                "iterations": iters, "backend": problem.backend,
                "evaluations": problem.evaluations + 1, "problem": problem}
    rj0 = _residual_jacobian(logs, free, fixed, theta0, sig)
    calls = [0]

    def rj(q):
        calls[0] += 1
        return rj0(q)

    qopt, rv, Jv, status, iters = _gauss_newton(rj, len(free), max_iter=max_iter, tol=tol)
    return {"q": qopt, "rv": rv, "fisher": Jv.T @ Jv, "status": status, "iterations": iters,
            "backend": "numpy", "evaluations": calls[0], "problem": None}


def _check_loop_status(sol: dict, free, solver) -> None:
    """Refuse a solve that did not converge (IPOPT's tiny-step stop only at the optimum)."""
    status, qopt = sol["status"], sol["q"]
    if status == _TINY_STEP:
        # IPOPT stops like this on very informative logs when it sits at the optimum to
        # machine precision; accept only if a Gauss-Newton step from there is negligible
        _, grad, hess = (np.array(v) for v in sol["problem"].gn(qopt))
        step = np.linalg.lstsq(np.atleast_2d(hess), -np.ravel(grad), rcond=None)[0]
        if np.max(np.abs(step)) > 1e-6 * max(1.0, float(np.max(np.abs(qopt)))):
            raise SolverError(f"identify: ipopt stopped ({status}) away from the optimum "
                              f"(Gauss-Newton step {np.max(np.abs(step)):.2e}); try "
                              "solver='gauss-newton'")
    elif status not in _CONVERGED:
        raise SolverError(f"identify: {solver} did not converge ({status}) "
                          f"for free={list(free)}")


def _check_identifiable(fisher, free) -> None:
    """Refuse a Fisher matrix with a zero or a near-singular direction."""
    d = np.sqrt(np.diag(fisher))
    if np.any(d == 0):
        zero = [free[i] for i in np.nonzero(d == 0)[0]]
        raise IdentifiabilityError(f"identify: the logs carry no information on {zero}")
    normalised = fisher / np.outer(d, d)
    cond = np.linalg.cond(normalised)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        w, v = np.linalg.eigh(normalised)
        combo = ", ".join(f"{c:+.2f}*{n}" for c, n in zip(v[:, 0], free, strict=True))
        raise IdentifiabilityError(
            f"identify: near-singular Fisher matrix (condition {cond:.2e}); the data cannot "
            f"separate {list(free)} (weakest direction {combo}); fix some of them")


def _channel_ratios(logs, rv) -> dict:
    """Residual r.m.s. / noise per channel from the stacked weighted residuals ``rv``."""
    R = []
    off = 0
    for log in logs:
        n = log.n_samples
        R.append(rv[off:off + 5 * n].reshape(n, 5))
        off += 5 * n
    R = np.vstack(R)
    return {c: float(np.sqrt(np.mean(R[:, j] ** 2))) for j, c in enumerate(OUTPUTS)}


def _identify_loop(logs, free, fixed, initial, sigma, scale_covariance, max_iter, tol,
                   solver, compile) -> IdentificationResult:
    """:func:`identify` with ``model="loop"`` (output error of the whole HIL loop)."""
    import time

    t_start = time.perf_counter()
    direction, free, fixed, sig = _loop_request(logs, free, fixed, sigma, solver)
    theta0 = _initial(free, fixed, initial)
    sol = _solve_loop(logs, free, fixed, theta0, sig, max_iter, tol, solver, compile)
    _check_loop_status(sol, free, solver)
    fisher, rv = sol["fisher"], sol["rv"]
    _check_identifiable(fisher, free)
    nf = len(free)
    chi2 = float(rv @ rv / max(rv.size - nf, 1))
    cov_q = np.linalg.inv(fisher) * (chi2 if scale_covariance else 1.0)
    D = np.diag(theta0)
    cov = D @ cov_q @ D
    est_v = sol["q"] * theta0
    se = np.sqrt(np.diag(cov))
    corr = cov / np.outer(se, se)
    estimates = {n: float(v) for n, v in zip(free, est_v, strict=True)}
    stderr = {n: float(v) for n, v in zip(free, se, strict=True)}
    ci95 = {n: (estimates[n] - 1.959964 * stderr[n], estimates[n] + 1.959964 * stderr[n])
            for n in free}
    ratio = _channel_ratios(logs, rv)
    rms = {c: ratio[c] * sig[c] for c in OUTPUTS}
    files = [str(log.path) if log.path else "<memory>" for log in logs]
    hashes = {str(log.path): _sha256(log.path) for log in logs
              if log.path is not None and Path(log.path).exists()}
    return IdentificationResult(
        names=free, estimates=estimates, stderr=stderr, ci95=ci95, correlation=corr,
        covariance=cov, residual_rms=rms, residual_ratio=ratio, sigma=sig, fixed=fixed,
        chi2_reduced=chi2, status=sol["status"], iterations=sol["iterations"], solver=solver,
        backend=sol["backend"], evaluations=sol["evaluations"],
        direction=direction, files=files, hashes=hashes, covariance_scaled=scale_covariance,
        fit_time_s=time.perf_counter() - t_start)
