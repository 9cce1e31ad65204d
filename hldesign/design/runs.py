"""The crossings of a tuning NLP, with exact sensitivities, as CasADi callbacks.

A :class:`RunSet` holds every crossing the NLP needs (one per realisation case, or
one per sample realisation of a statistical case) and evaluates all of them at a
design ``z`` at once: in this process, or in parallel worker processes through
:mod:`hldesign.execution` (module-level task :func:`_sensitivity_task`; each worker
builds and compiles its models once, :func:`~hldesign.execution.worker_cache`).
Each crossing enters the CasADi graph as a :class:`TrajectoryCallback`
``z -> Y (n_out x N+1)`` whose Jacobian comes from the same evaluation, so IPOPT
asking for ``f``, ``g`` and their derivatives at one ``z`` costs one batch.

Variables: ``z_j = ln(p_j / p0_j)`` (log variables) or ``p_j / p0_j``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hldesign.design.callbacks import DenseCallback
from hldesign.design.sensitivity import SensitivityRun
from hldesign.interrupts import check_interrupt

__all__ = ["RunSpec", "RunSet", "TrajectoryCallback", "GaussNewtonHessian", "design_values"]


def design_values(z, p0, log) -> np.ndarray:
    """Physical values [SI] of the design variables at ``z``."""
    z = np.asarray(z, dtype=float).ravel()
    return np.array([a * (math.exp(zz) if lg else zz) for zz, a, lg in zip(z, p0, log)])


@dataclass(frozen=True)
class RunSpec:
    """One crossing: variant, speed [km/h], irregularity seed (or None), label."""

    variant: int
    speed_kmh: float
    seed: int | None
    label: str
    case_index: int


def _build_run(problem, model, spec: RunSpec, names, outputs, log, p0):
    from hldesign.design.cases import realisation_irregularity

    case = problem.cases()[spec.case_index]
    irr = None if spec.seed is None else realisation_irregularity(problem, case, spec.seed,
                                                                  model=model)
    return SensitivityRun(model, spec.speed_kmh / 3.6, irr, problem.question.dt, names, outputs,
                          log=log, p0=p0, distance=problem.question.distance)


def _sensitivity_task(task):
    """Worker task: ``(problem, spec, names, outputs, log, p0, p, reduce) -> result``."""
    from hldesign.design.cases import build_models
    from hldesign.execution import worker_cache

    problem, spec, names, outputs, log, p0, p_design, reduce = task
    pkey = repr(sorted(problem.to_dict().items()))
    models = worker_cache(("tune-models", pkey), lambda: build_models(problem))
    model = models[spec.variant]
    run = worker_cache(("tune-run", pkey, spec, tuple(outputs)),
                       lambda: _build_run(problem, model, spec, names, outputs, log, p0))
    return _evaluate(run, model, names, p_design, reduce)


def _evaluate(run, model, names, p_design, reduce=None):
    """``(Y, dvecY/dz)`` of a run, or with ``reduce = (fn, args, full)`` also ``fn(Y, dY, *args)``.

    A reduction runs where the crossing ran (in the worker), so only its small result
    travels back; ``full=False`` drops the trajectory itself.
    """
    p = np.array(model.parameter_values, dtype=float)
    for n, v in zip(names, p_design):
        p[model.parameter_index(n)] = v
    Y, dY = run.run(p)
    reduced = None
    if reduce is not None:
        fn, args, full = reduce
        reduced = fn(Y, dY.transpose(1, 0, 2), *args)  # dY as (sample, output, variable)
        if not full:
            return None, None, reduced
    # d vec(Y) / dz, vec column-major: row k * ny + i
    J = dY.transpose(1, 0, 2).reshape(Y.shape[0] * Y.shape[1], dY.shape[2])
    return Y, J, reduced


class RunSet:
    """Every crossing of the NLP, evaluated together at a design.

    Parameters
    ----------
    problem : TuningProblem
    models : list[Model]
        One per variant.
    specs : list[RunSpec]
    names, log, p0 :
        Design variables, their scaling and reference values.
    outputs : dict
        ``{variant: [output names]}`` kept per run (gap channels first).
    executor : Executor, optional
        Parallel workers (needs models built from ``problem``); default in-process.
    """

    def __init__(self, problem, models, specs, names, log, p0, outputs, executor=None):
        self.problem, self.models, self.specs = problem, models, list(specs)
        self.names, self.log, self.p0 = list(names), list(log), np.asarray(p0, dtype=float)
        self.outputs = outputs
        self.executor = executor if executor is not None and executor.kind != "serial" else None
        self._local = [] if self.executor else [
            _build_run(problem, models[s.variant], s, self.names, outputs[s.variant],
                       self.log, self.p0) for s in self.specs]
        self.n_steps = [self._steps(s) for s in self.specs]
        self._key, self._val = None, None
        self.n_batches = 0
        #: per run ``(fn, args, full)`` or None: a reduction computed where the run ran
        self.reduce = [None] * len(self.specs)
        self.progress = None

    def _steps(self, spec):
        if self._local:
            return self._local[self.specs.index(spec)].n_steps
        from hldesign.simulation.simulate import default_run

        _, dist = default_run(self.models[spec.variant])
        dist = dist if self.problem.question.distance is None else self.problem.question.distance
        return max(1, int(np.ceil(dist / (spec.speed_kmh / 3.6 * self.problem.question.dt) - 1e-9)))

    def times(self, i) -> np.ndarray:
        """Time samples [s] of run ``i``."""
        return np.arange(self.n_steps[i] + 1) * self.problem.question.dt

    @property
    def n_evaluations(self) -> int:
        """Crossings simulated so far (with sensitivities)."""
        return self.n_batches * len(self.specs)

    def evaluate(self, z) -> list:
        """``[(Y, dvecY/dz)]`` of every run at ``z`` (cached for the last ``z``)."""
        check_interrupt()  # an interrupt ends the solve: no further crossings
        z = np.asarray(z, dtype=float).ravel()
        key = z.tobytes()
        if key != self._key:
            t0 = time.perf_counter()
            p = design_values(z, self.p0, self.log)
            if self.executor is None:
                val = [_evaluate(r, self.models[s.variant], self.names, p, red)
                       for r, s, red in zip(self._local, self.specs, self.reduce)]
            else:
                tasks = [(self.problem, s, self.names, self.outputs[s.variant], self.log,
                          self.p0, p, red) for s, red in zip(self.specs, self.reduce)]
                val = self.executor.map(_sensitivity_task, tasks)
            self.n_batches += 1
            if self.progress:
                self.progress(f"  design {self.n_batches}: {len(self.specs)} crossings with "
                              f"sensitivities, {time.perf_counter() - t0:.1f} s")
            self._key, self._val = key, val
        return self._val


class TrajectoryCallback(DenseCallback):
    """``z -> Y`` of run ``index`` of a :class:`RunSet`, with its exact Jacobian."""

    def __init__(self, name, runs: RunSet, index: int):
        spec = runs.specs[index]
        self.ny = len(runs.outputs[spec.variant])
        self.M = runs.n_steps[index] + 1
        super().__init__(len(runs.names), self.ny, self.M)
        self.runs, self.index = runs, int(index)
        self.construct(name, {})

    def value_and_jacobian(self, z):
        Y, J, _ = self.runs.evaluate(z)[self.index]
        if Y is None:
            raise RuntimeError(f"run {self.index}: trajectory not kept (reduced in the worker)")
        return Y, J

    evaluate = value_and_jacobian


class GaussNewtonHessian(ca.Callback):
    """``hess_lag`` for IPOPT: Gauss-Newton Hessian of the comfort objective.

    Each case's comfort is ``c = |r|`` with ``r`` the stacked weighted
    accelerations ``sqrt(a_j / M) (W acc_j)`` (``W`` linear), so with
    ``R = dr/dz`` (exact, from the sensitivity run) the Hessian of ``|r|``
    without the second derivatives of ``r`` is ``(R^T R - g g^T) / |r|``,
    ``g = R^T r / |r|`` (positive semi-definite).  The curvature of the
    constraints is neglected (they enter linearised, as in SQP with a
    Gauss-Newton model).  Input order: ``x, p, lam_f, lam_g``.

    For the Sperling objective a case's comfort is ``phi(|r|) = (C |r|^2)^0.15``
    and its term is ``phi'(|r|)`` times the above (the negative curvature of the
    concave power is dropped, so the Hessian stays PSD).

    ``terms``: ``[(weight, callback, [(row, filter, a)], power or None)]``.
    ``exact``: optional ``(rows, Function(z, lam) -> H)`` adding the exact curvature of
    cheap symbolic constraint rows (the designer limits) with their multipliers.
    """

    def __init__(self, name, nz, ng, terms, scale, exact=None):
        ca.Callback.__init__(self)
        self.nz, self.ng, self.terms, self.scale = nz, ng, terms, float(scale)
        self.exact = exact
        self._key, self._H = None, None
        self.construct(name, {})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("x", "p", "lam_f", "lam_g")[i]

    def get_name_out(self, i):
        return "triu_hess_gamma_x_x"

    def get_sparsity_in(self, i):
        return [ca.Sparsity.dense(self.nz, 1), ca.Sparsity.dense(0, 1),
                ca.Sparsity.dense(1, 1), ca.Sparsity.dense(self.ng, 1)][i]

    def get_sparsity_out(self, i):
        return ca.Sparsity.upper(self.nz)

    @staticmethod
    def _term(z, weight, cb, rows, power):
        Y, Jv = cb.evaluate(z)
        M = Y.shape[1]
        dY = Jv.reshape(M, cb.ny, cb.nz)  # row k*ny + i
        r = np.concatenate([math.sqrt(a / M) * f.apply(Y[i]) for i, f, a in rows])
        R = np.vstack([math.sqrt(a / M) * f.apply(dY[:, i, :], axis=0) for i, f, a in rows])
        nr = float(np.linalg.norm(r))
        if nr == 0:
            return 0.0
        g = R.T @ r / nr
        if power is not None:  # comfort (C |r|^2)^power: chain rule, phi' only
            C, pw = power
            weight = weight * 2.0 * pw * (C * nr**2) ** pw / nr
        return weight * (R.T @ R - np.outer(g, g)) / nr

    def hessian(self, z):
        z = np.asarray(z, dtype=float).ravel()
        if z.tobytes() != self._key:
            H = np.zeros((self.nz, self.nz))
            for weight, cb, rows, power in self.terms:
                H = H + self._term(z, weight, cb, rows, power)
            self._key, self._H = z.tobytes(), H / self.scale
        return self._H

    def eval(self, arg):
        H = float(arg[2]) * self.hessian(arg[0])
        if self.exact is not None:
            rows, fh = self.exact
            lam = np.asarray(arg[3]).ravel()[rows]
            H = H + np.asarray(fh(arg[0], lam))
        return [ca.project(ca.DM(H), ca.Sparsity.upper(self.nz))]
