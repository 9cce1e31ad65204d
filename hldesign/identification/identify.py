"""Identification of rig parameters from rig logs (output error, Gauss–Newton least squares).

The commanded irregularity ``zg`` is exact, so it drives the model; the
platform displacement, load-cell forces and car-body acceleration are noisy
sensor readings and are the *outputs* compared with the simulation.  The
residuals are weighted by each channel's noise standard deviation and summed
over all logs (several logs of one direction share the parameters); the free
parameters are scaled to order one by their initial values and bounded.

Default solver (``solver="ipopt"``): the weighted residuals ``r(q)`` are a
CasADi Function of the parameters — the loop step of :mod:`hldesign.rig.hil`
run by ``mapaccum`` (single shooting) — and their Jacobian comes from CasADi
forward-mode AD; the recursion is generated as C, compiled once into the disk
cache and loaded with :func:`casadi.external` (CasADi virtual machine without
a compiler).  IPOPT minimises ``0.5 |r|^2`` with the gradient ``J^T r`` and the
Gauss–Newton Hessian ``J^T J`` supplied as ``grad_f`` / ``hess_lag``.
``solver="gauss-newton"`` is an independent numpy implementation (damped
Gauss–Newton on :func:`hldesign.rig.hil.simulate_sensitivities`).  Both give
the covariance ``(J^T J)^-1`` (Fisher information at the optimum), scaled by
the reduced chi-square.  See ``docs/identification.md``.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import math
import os
import subprocess
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from hldesign import __version__
from hldesign._cache import registered
from hldesign.errors import HLDesignError, OutputExistsError, ParameterError, SolverError
from hldesign.identification import status as _status
from hldesign.identification.estimator import FitOptions
from hldesign.identification.loop_estimator import (  # noqa: F401  (their old home)
    AUTO_LOOP_MAX_ITER,
    LOOP_ACCEPT_RATIO,
)
from hldesign.identification.registry import AUTO, get_estimator, model_names, select
from hldesign.interrupts import check_interrupt, interruptible
from hldesign.rig.hil import NOISE_SIGMA, NX, OUTPUTS, model_for, simulate_sensitivities
from hldesign.rig.logs import RigLog
from hldesign.rig.parameters import CANONICAL_NAMES, RigParameters
from hldesign.simulation.compiled import compile_cached, have_compiler

__all__ = ["IdentifiabilityError", "IdentificationResult", "identify", "objective_function",
           "plot_fit", "DEFAULT_FREE"]

DEFAULT_FREE = ("c_secondary", "k_secondary", "loadcell_gain")
#: Names beyond the canonical ones that the car-body model can estimate.
EXTRA_NAMES = ("friction_secondary",)
#: Statuses taken as converged (IPOPT's and the home-made solvers'); IPOPT's tiny
#: search direction is accepted after a check.
_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level", _status.CONVERGED,
              _status.NO_DECREASE)
_TINY_STEP = "Search_Direction_Becomes_Too_Small"

#: Largest acceptable condition number of the (correlation-normalised) Fisher matrix.
MAX_CONDITION = 1e10


class IdentifiabilityError(HLDesignError, ValueError):
    """The requested free parameters cannot be determined from the data."""


@dataclass
class IdentificationResult:
    """Outcome of :func:`identify` (SI units throughout).

    Attributes
    ----------
    names : tuple of str
        Free parameters, in fit order.
    estimates, stderr : dict of str to float
        Estimates and standard errors.
    ci95 : dict of str to (float, float)
        95 % confidence intervals ``estimate -+ 1.96 stderr``.
    correlation : numpy.ndarray
        Correlation matrix of the estimates.
    covariance : numpy.ndarray
        Covariance matrix of the estimates.
    residual_rms : dict of str to float
        R.m.s. residual per channel [m, N or m/s^2].
    residual_ratio : dict of str to float
        R.m.s. residual per channel divided by its noise sigma [-].
    sigma : dict of str to float
        Noise standard deviations used as weights.
    fixed : RigParameters
        Values of the parameters that were not free.
    chi2_reduced : float
        ``sum(r^2) / (m - p)`` of the weighted residuals.
    status : str
        Return status of the solver: IPOPT's names for ``solver="ipopt"``, the
        statuses of :mod:`hldesign.identification.status` for the home-made
        solvers (``"converged"``, ``"no-further-decrease"``, ...).
    iterations : int
        Solver iterations (also ``nit``).
    direction : str
        ``"vertical"`` or ``"lateral"``.
    files : list of str
        Logs used.
    hashes : dict of str to str
        SHA-256 of each log file.
    covariance_scaled : bool
        Whether the covariance was multiplied by the reduced chi-square.
    fit_time_s : float
        Wall time of :func:`identify` [s] (including model set-up and, on the
        first IPOPT call, code generation and compilation).
    solver : str
        ``"ipopt"``, ``"gauss-newton"`` or ``"levenberg-marquardt"`` (car-body model).
    backend : str
        How the residuals were evaluated: ``"compiled-c"``, ``"casadi-vm"``
        (IPOPT) or ``"numpy"`` (Gauss–Newton).
    evaluations : int
        Residual + Jacobian evaluations.
    model : str
        ``"carbody"`` (car body driven by the measured platform motion),
        ``"loop"`` (the whole hardware-in-the-loop rig driven by ``zg``), or the
        name of another registered estimator.
    adequate : bool or None
        Outcome of the model-adequacy tests (None: not tested).
    diagnostics : dict
        Whiteness, colour, chi-square and split-half results, and warnings.
    ci95_fisher, ci95_robust : dict
        Fisher and misfit-robust (Newey–West) 95 % intervals; ``ci95`` is the
        one reported (``interval``).
    interval : str
        ``"fisher"`` or ``"robust"``: which interval ``ci95``/``stderr`` are.
    interval_kind : dict
        Per parameter, where its reported interval comes from when that differs
        by parameter (car-body model): ``"robust"``, ``"newton"`` (load-cell gain
        from Newton's law on the car body) or ``"physical bounds (not
        identified)"`` (the data do not determine it; ``ci95`` is the rig's
        credible range, ``estimate`` the fit's last value).
    nuisance : dict
        Estimated nuisance parameters (per-log initial state and offsets, ...).
    message : str
        One line on how the solver stopped (default: from ``status``,
        :func:`hldesign.identification.status.message`).
    converged : bool or None
        Whether the solver converged, for an estimator whose statuses
        :mod:`hldesign.identification.status` does not know (``None``: from ``status``).

    Notes
    -----
    Like :class:`scipy.optimize.OptimizeResult`, a result answers ``x`` (the
    estimates in ``names`` order), ``success``, ``status``, ``message``, ``nit``
    (iterations) and ``nfev`` (evaluations), whatever estimator made it.
    """

    names: tuple
    estimates: dict
    stderr: dict
    ci95: dict
    correlation: np.ndarray
    covariance: np.ndarray
    residual_rms: dict
    residual_ratio: dict
    sigma: dict
    fixed: RigParameters
    chi2_reduced: float
    status: str
    iterations: int
    direction: str
    files: list = field(default_factory=list)
    hashes: dict = field(default_factory=dict)
    covariance_scaled: bool = True
    fit_time_s: float = 0.0
    solver: str = "ipopt"
    backend: str = ""
    evaluations: int = 0
    model: str = "loop"
    adequate: bool | None = None
    diagnostics: dict = field(default_factory=dict)
    ci95_fisher: dict = field(default_factory=dict)
    ci95_robust: dict = field(default_factory=dict)
    interval: str = "fisher"
    nuisance: dict = field(default_factory=dict)
    interval_kind: dict = field(default_factory=dict)
    message: str = ""
    converged: bool | None = None

    def __post_init__(self):
        if not self.message:
            self.message = _status.message(self.status, self.solver)

    def __repr__(self) -> str:
        def one(n):
            lo, hi = self.ci95.get(n, (float("nan"), float("nan")))
            return f"{n}={self.estimates[n]:.4g} (95 % {lo:.4g}..{hi:.4g})"

        est = ", ".join(one(n) for n in self.names)
        verdict = {True: "adequate", False: "NOT adequate", None: "adequacy not checked"}
        return (f"IdentificationResult({self.direction}, {self.model}, {est}; "
                f"{verdict.get(self.adequate, self.adequate)}, status={self.status!r})")

    @property
    def success(self) -> bool:
        """Whether the solver reported convergence."""
        if self.converged is not None:
            return bool(self.converged)
        return _status.is_success(self.status)

    @property
    def optimal(self) -> bool:
        """Whether the solver stopped at an optimal (not only acceptable) point."""
        return _status.is_optimal(self.status)

    @property
    def x(self) -> np.ndarray:
        """The estimates as an array, in ``names`` order (``OptimizeResult.x``)."""
        return np.array([self.estimates[n] for n in self.names], dtype=float)

    @property
    def nit(self) -> int:
        """Solver iterations (``OptimizeResult.nit``; the same as ``iterations``)."""
        return self.iterations

    @property
    def nfev(self) -> int:
        """Residual (+ Jacobian) evaluations (``OptimizeResult.nfev``; ``evaluations``)."""
        return self.evaluations

    def parameters(self) -> RigParameters:
        """The fixed parameters with the estimates substituted."""
        known = {k: v for k, v in self.estimates.items() if k in CANONICAL_NAMES}
        return self.fixed.replace(**known)

    def to_dict(self) -> dict:
        """JSON-ready dictionary (estimates, stderr, ci95, correlation, provenance)."""
        return {
            "direction": self.direction,
            "free": list(self.names),
            "estimates": dict(self.estimates),
            "stderr": dict(self.stderr),
            "ci95": {k: [float(v[0]), float(v[1])] for k, v in self.ci95.items()},
            "correlation": np.asarray(self.correlation).tolist(),
            "fixed": {k: v for k, v in self.fixed.canonical().items() if k not in self.names},
            "residual_rms": dict(self.residual_rms),
            "residual_over_sigma": dict(self.residual_ratio),
            "sigma": dict(self.sigma),
            "chi2_reduced": self.chi2_reduced,
            "covariance_scaled_by_residual_variance": self.covariance_scaled,
            "model": self.model,
            "adequate": self.adequate,
            "interval": self.interval,
            "interval_kind": dict(self.interval_kind),
            "ci95_fisher": {k: [float(v[0]), float(v[1])] for k, v in self.ci95_fisher.items()},
            "ci95_robust": {k: [float(v[0]), float(v[1])] for k, v in self.ci95_robust.items()},
            "diagnostics": self.diagnostics,
            "nuisance": self.nuisance,
            "solver": {"name": self.solver, "status": self.status,
                       "success": self.success, "message": self.message,
                       "iterations": self.iterations, "backend": self.backend,
                       "evaluations": self.evaluations, "fit_time_s": self.fit_time_s},
            "provenance": {
                "files": list(self.files),
                "sha256": dict(self.hashes),
                "versions": {"hldesign": __version__, "casadi": ca.__version__,
                             "numpy": np.__version__},
                "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            },
        }

    def to_json(self, path, overwrite: bool = False) -> Path:
        """Write :meth:`to_dict` to ``path`` (refuses to overwrite unless asked).

        Written to a temporary file beside ``path`` and renamed, so a failed
        write never leaves a truncated result.
        """
        path = Path(path)
        if path.is_dir():
            raise OutputExistsError(f"{path}: is a directory; give a file name for the JSON")
        if path.exists() and not overwrite:
            raise OutputExistsError(f"{path}: exists; refusing to overwrite")
        from hldesign.atomic import write_atomic

        return write_atomic(path, json.dumps(self.to_dict(), indent=2, default=_jsonable)
                            + "\n")


def _jsonable(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _check_request(logs, free):
    if not logs:
        raise ParameterError("identify: no logs given")
    for log in logs:
        if not isinstance(log, RigLog):
            raise ParameterError(f"identify: not a RigLog: {log!r}")
    dirs = sorted({log.direction for log in logs})
    if len(dirs) > 1:
        listing = ", ".join(f"{log.name}={log.direction}" for log in logs)
        raise ParameterError(f"identify: logs mix directions ({listing}); "
                             "fit vertical and lateral logs separately")
    free = tuple(free)
    if not free:
        raise ParameterError("identify: no free parameters")
    unknown = [n for n in free if n not in CANONICAL_NAMES + EXTRA_NAMES]
    if unknown:
        raise ParameterError(f"identify: unknown parameter name(s) {unknown}; "
                             f"valid names: {', '.join(CANONICAL_NAMES + EXTRA_NAMES)}")
    dup = sorted({n for n in free if free.count(n) > 1})
    if dup:
        raise ParameterError(f"identify: parameter(s) listed twice: {dup}")
    if {"m_carbody", "k_secondary", "c_secondary", "loadcell_gain"} <= set(free):
        raise IdentifiabilityError(
            "identify: m_carbody, k_secondary, c_secondary and loadcell_gain cannot all be "
            "free: scaling the first three by a and the gain by 1/a leaves every logged "
            "channel unchanged; fix one of them (e.g. --fix m_carbody=10)")
    return dirs[0], free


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


def _sha256(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def __getattr__(name):  # MODELS kept for old callers: the registry's names
    if name == "MODELS":
        return model_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def identify(logs: list[RigLog], free=DEFAULT_FREE, fixed: RigParameters | None = None,
             initial=None, sigma: dict | None = None, scale_covariance: bool = True,
             max_iter: int = 100, tol: float = 1e-10, solver: str | None = None,
             compile: bool | None = None, model: str = "auto",
             split_half: bool = True, prediction_error: bool = True,
             check_physics: bool = True) -> IdentificationResult:
    """Estimate rig parameters from one or more logs of the same direction.

    ``model`` names a registered estimator
    (:data:`hldesign.identification.registry.ESTIMATORS`: ``"loop"``,
    ``"carbody"``, and any added by
    :func:`~hldesign.identification.registry.register_estimator`) or ``"auto"``,
    the selection rule over the registry
    (:func:`hldesign.identification.registry.select`).  With the built-in
    estimators, ``model="auto"`` (default) first fits the loop model (cheap) when the
    request and the logs allow it; if it explains every channel to the spec
    sensor noise (residual r.m.s. / noise within :data:`LOOP_ACCEPT_RATIO`)
    that fit is reported, otherwise the car-body model's.  A log made by a
    rig with the loop model's exact structure (the example generator: 20 Hz
    platform, no delays, no fed-back noise, a continuous plant) is then fitted
    by the model that generated it; any other rig (other platform, delays,
    fed-back noise, decimated log, friction) leaves residuals far above the
    1 µm platform noise and gets the physical model.
    ``solver`` then applies to the loop stage only.
    ``model="carbody"`` (default) fits the physical car body + secondary,
    driven by the measured (smoothed) platform motion, and tests the fit's
    adequacy (:func:`hldesign.identification.identify_physical.identify_carbody`; the
    platform, delays, controller rate and fed-back noise drop out).
    ``model="loop"`` fits the whole hardware-in-the-loop rig driven by the
    commanded irregularity, as the example logs were generated (the
    parameters below describe that estimator).

    Parameters
    ----------
    logs : list of RigLog
        Logs of one direction; they share all parameters (multi-experiment).
    free : sequence of str
        Canonical names of the parameters to estimate.
    fixed : RigParameters, optional
        Values of the other parameters (and the geometry); default
        :meth:`RigParameters.design` of the logs' direction.
    initial : dict or RigParameters, optional
        Starting values of the free parameters (default: ``fixed``'s values);
        they also set the scaling ``theta = initial * q``.
    sigma : dict, optional
        Noise standard deviation per channel used as weights (``zb1, zb2``
        [m], ``F1, F2`` [N], ``ac`` [m/s^2]); default the spec's sensor noise.
    scale_covariance : bool
        Multiply ``(J^T W J)^-1`` by the reduced chi-square of the residuals.
    max_iter : int
        Iteration limit of the solver.
    tol : float
        Convergence tolerance: IPOPT's ``tol`` (scaled NLP error), or for
        ``"gauss-newton"`` the relative decrease of the cost.
    solver : {"ipopt", "gauss-newton"}
        ``"ipopt"`` (default): CasADi residual Functions (``mapaccum`` of the
        loop step, forward-mode AD for the Jacobian, compiled to C when a
        compiler is available) and IPOPT with the Gauss–Newton Hessian
        ``J^T J`` supplied as ``hess_lag``.  ``"gauss-newton"``: damped
        Gauss–Newton in numpy with the sensitivities of
        :func:`hldesign.rig.hil.simulate_sensitivities` (an independent
        implementation of the same estimator).
    compile : bool or None
        IPOPT solver only: ``None`` compiles the residual recursion to C when a
        compiler is found (cached on disk), ``False`` uses the CasADi virtual
        machine, ``True`` warns if compilation is impossible.
    model : str
        ``"auto"`` or a name of
        :data:`~hldesign.identification.registry.ESTIMATORS`.
    split_half : bool
        Car-body model: run the split-half consistency check.
    prediction_error : bool
        Car-body model: refine an adequate fit by the prediction-error fit on a
        commanded platform (:mod:`hldesign.identification.pem_stage`).

    check_physics : bool
        Check units and signs of the force and acceleration columns against the
        car body's physics before fitting
        (:func:`hldesign.rig.log_physics.check_log_physics`).

    Returns
    -------
    IdentificationResult

    Raises
    ------
    ParameterError
        Unknown names, mixed directions, bad sample rate.
    LogFormatError
        A column in the wrong units (force in kN, acceleration in g) or with the wrong
        sign, named with its file.
    IdentifiabilityError
        A free parameter the data cannot determine.
    SolverError
        The solver did not converge.
    """
    estimator = None if model == AUTO else get_estimator(model)
    if check_physics:
        _check_columns(logs, free, fixed)
    options = FitOptions(initial=initial, sigma=sigma, scale_covariance=scale_covariance,
                         max_iter=max_iter, tol=tol, solver=solver, compile=compile,
                         split_half=split_half, prediction_error=prediction_error)
    if estimator is None:
        return select(logs, free, fixed, options)
    return estimator.fit(logs, free, fixed, options)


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


def plot_fit(result: IdentificationResult, logs: list[RigLog], outdir, fmt: str = "png",
             dpi: float | None = None) -> list[Path]:
    """Plot measured vs fitted time histories, residuals and spectra, one file per log.

    Figures are built with the object-oriented :class:`matplotlib.figure.Figure`
    API (the user's backend is never switched), in the style of
    :mod:`hldesign.plotting.style`.

    Parameters
    ----------
    result : IdentificationResult
        The fit.
    logs : list of RigLog
        The logs that were fitted.
    outdir : str or os.PathLike
        Directory for ``<log>_fit.<fmt>`` (created if missing).
    fmt : {"png", "svg", "pdf"}
        File format.
    dpi : float, optional
        Raster resolution [dots per inch] (default 100).

    Returns
    -------
    list of pathlib.Path
        Files written.
    """
    from hldesign.plotting import style

    fmt = style.check_format(fmt)
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    written = []
    for i, log in enumerate(logs):
        fitted = _fitted_channels(result, logs, i)
        fig = style.styled(_fit_figure)(log, fitted, result)
        name = Path(log.name).stem if log.path else f"log{i}"
        written.append(style.save_figure(fig, outdir / f"{name}_fit.{fmt}", dpi))
    return written


_UNITS = {"zb1": "m", "zb2": "m", "F1": "N", "F2": "N", "ac": "m/s²"}


def _fitted_channels(result: IdentificationResult, logs, i: int) -> dict:
    """Model outputs per channel for log ``i`` (noise-free fit)."""
    log = logs[i]
    if result.model == "carbody" and getattr(result, "_residuals", None) is not None:
        R = result._residuals[i]
        return {c: log.column(c) + R[j] for j, c in enumerate(("F1", "F2", "ac"))}
    from hldesign.rig.hil import simulate_hil

    return simulate_hil(result.parameters(), log.t, log.zg1, log.zg2)


#: Rig channels in words (figure labels).
_NAMES = {"zb1": "car-body displacement, bogie 1", "zb2": "car-body displacement, bogie 2",
          "F1": "load-cell force, bogie 1", "F2": "load-cell force, bogie 2",
          "ac": "car-body acceleration"}


def _fit_figure(log: RigLog, fitted: dict, result: IdentificationResult):
    from hldesign.plotting import style

    chans = list(fitted)
    fig, axes = style.new_figure(2.3 * len(chans) + 1.2, len(chans), 3, width=13.0,
                                 layout="constrained")
    f = np.fft.rfftfreq(log.n_samples, log.dt)
    for j, c in enumerate(chans):
        meas = log.column(c)
        colour = style.channel_colour(c, j)
        unit = _UNITS.get(c, "?")
        ax = axes[j, 0]
        ax.plot(log.t, meas, lw=0.5, color="0.55", label="measured")
        ax.plot(log.t, fitted[c], lw=0.8, color=colour, label="fitted model")
        ax.set_ylabel(style.label(c, unit))
        ax.set_title(_NAMES.get(c, c), fontsize=style.FONT["subtitle"], loc="left")
        axr = axes[j, 1]
        axr.plot(log.t, meas - fitted[c], lw=0.4, color=colour)
        axr.set_ylabel(style.label(f"residual {c}", unit))
        ax2 = axes[j, 2]
        sel = (f > 0) & (f <= 40.0)
        ax2.loglog(f[sel], (np.abs(np.fft.rfft(meas)) * 2 / log.n_samples)[sel], lw=0.5,
                   color="0.55", label="measured")
        ax2.loglog(f[sel], (np.abs(np.fft.rfft(fitted[c])) * 2 / log.n_samples)[sel], lw=0.8,
                   color=colour, label="fitted model")
        if sel.any():
            style.log_frequency_axis(ax2, float(f[sel][0]), 40.0)
        ax2.set_ylabel(style.label(f"amplitude of {c}", unit))
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside upper right", ncols=2)
    for k, lab in enumerate((style.label("time", "s"), style.label("time", "s"),
                             style.label("frequency", "Hz"))):
        axes[-1, k].set_xlabel(lab)
    verdict = ("" if result.adequate is None else
               ("  (adequate)" if result.adequate else "  (flagged INADEQUATE)"))
    fig.suptitle(f"{log.name} [{result.model} model]: " + ", ".join(
        f"{k}={v:.4g}" for k, v in result.estimates.items()) + verdict)
    return fig
