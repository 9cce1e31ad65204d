"""The tuning NLP as an object: build, solve a round, phase 1, report.

:class:`TuningNLP` owns the design variables ``z_j = ln(p_j / p0_j)`` (or
``p_j / p0_j``), the crossings (:class:`~hldesign.design.runs.RunSet`), the comfort
objective and IPOPT; the constraint rows come from a
:class:`~hldesign.design.formulation.ConstraintFormulation` (by name from
:mod:`hldesign.design.registry`; it sees the crossings as
:class:`~hldesign.design.formulation.RunInfo` records, and what the NLP does differently
for it is said by its class attributes) plus the designer limits
(:class:`~hldesign.design.formulation.DesignLimits`).

Objective: the ISO 2631-1 weighted r.m.s. car-body acceleration (discrete
weighting filters of :mod:`hldesign.design.comfort_filter` in the graph),
normalised by its start value, averaged over a case's crossings and over the
cases with their weights; or Sperling's ``Wz = (sqrt(2) a_B)^0.3`` in r.m.s. form.
IPOPT gets a Gauss-Newton Hessian of the objective plus the exact curvature of the designer
limits (symbolic in z; the curvature of the sample rows is neglected); a round that hits
its iteration limit continues with L-BFGS.  If no feasible design is found,
phase 1 (``min s`` with every row relaxed by ``s``) gives the least-violating design.

Multipliers: for a row ``q / L <= b`` the optimum's derivative with respect to the
limit is ``dJ*/dL = -b / L J0 |lambda|`` (``lambda`` of the scaled row).
"""

from __future__ import annotations

import logging
import math
import time

import casadi as ca
import numpy as np

from hldesign.design.channels import SPERLING_C2, comfort_weightings, default_channels
from hldesign.design.comfort_filter import weighting_filter
from hldesign.design.formulation import ConstraintBlock, DesignLimits, RunInfo
from hldesign.design.problem import default_variables
from hldesign.design.registry import make_formulation
from hldesign.design.runs import GaussNewtonHessian, RunSet, TrajectoryCallback
from hldesign.errors import ParameterError
from hldesign.interrupts import check_interrupt, interruptible

__all__ = ["TuningNLP", "INFEASIBLE_STATUSES"]

log = logging.getLogger(__name__)

#: IPOPT statuses after which another round cannot help.
INFEASIBLE_STATUSES = ("Infeasible_Problem_Detected", "Restoration_Failed",
                       "Error_In_Step_Computation", "Not_Enough_Degrees_Of_Freedom")


class TuningNLP:
    """A :class:`~hldesign.design.problem.TuningProblem` as an IPOPT problem.

    Parameters
    ----------
    problem : TuningProblem
    models : list[Model]
        One per variant.
    ipopt_options : dict, optional
        Extra IPOPT options (``{"tol": 1e-8}``).
    verbose : bool
        IPOPT's iteration log (to stdout).
    start : dict, optional
        Start values ``{name: value}``.
    progress : callable, optional
        ``progress(line)``: one line per crossing set built and per round.
    executor : Executor, optional
        Workers for the crossings (models built from the problem only).
    """

    def __init__(self, problem, models, ipopt_options=None, verbose=False, start=None,
                 progress=None, executor=None):
        self.problem, self.models = problem, models
        self.say = progress or (lambda _line: None)
        self.progress_enabled = progress is not None
        self.verbose = verbose
        self.user_opts = {(k if k.startswith("ipopt.") else "ipopt." + k): v
                          for k, v in (ipopt_options or {}).items()}
        self.executor = executor
        self.cases = problem.cases()
        self.formulation = make_formulation(problem.formulation.name)
        self._set_variables(start)
        self.history = {"obj": [], "inf_pr": [], "inf_du": [], "round": []}
        self.rounds = []
        self.gn_failed = False
        self._keep = []  # callbacks that must outlive their solvers

    # ---- variables ------------------------------------------------------------------
    def _set_variables(self, start):
        variables = self.problem.question.variables or default_variables(self.models[0])
        if not variables:
            raise ParameterError("no design variables")
        m0 = self.models[0]
        self.variables = variables
        self.names = [v.name for v in variables]
        self.log = [v.log for v in variables]
        self.p0 = np.array([v.initial if v.initial is not None else
                            float(m0.parameter_values[m0.parameter_index(v.name)])
                            for v in variables])
        self.lbz = np.array([self._z_of(v.lower, a, v.log) for v, a in zip(variables, self.p0)])
        self.ubz = np.array([self._z_of(v.upper, a, v.log) for v, a in zip(variables, self.p0)])
        start = start or {}
        z0 = np.array([self._z_of(start.get(n, a), a, lg)
                       for n, a, lg in zip(self.names, self.p0, self.log)])
        self.z_start = np.clip(z0, self.lbz, self.ubz)
        self.z = ca.MX.sym("z", len(variables))
        self.p = ca.vertcat(*[a * (ca.exp(self.z[j]) if lg else self.z[j])
                              for j, (a, lg) in enumerate(zip(self.p0, self.log))])

    @staticmethod
    def _z_of(value, ref, log_scaled):
        return math.log(value / ref) if log_scaled else value / ref

    def values(self, z) -> dict:
        """``{name: value [SI]}`` at ``z``."""
        return {n: float(a * (math.exp(zz) if lg else zz))
                for n, a, lg, zz in zip(self.names, self.p0, self.log, np.ravel(z))}

    # ---- build ----------------------------------------------------------------------
    def build(self):
        """Crossings, objective and the first constraint rows."""
        t0 = time.perf_counter()
        pr = self.problem
        specs = self.formulation.run_specs(self)
        chans = [self.channels(m) for m in self.models]
        outputs = {g: list(lim) + list(com) + self.formulation.extra_outputs(self, m)
                   for g, (m, (lim, com)) in enumerate(zip(self.models, chans))}
        self.say(f"{len(specs)} crossings of {len(self.cases)} load case(s), "
                 f"{self.problem.formulation.name} formulation"
                 + (f", {self.executor.workers} workers" if self.executor else ""))
        self.runs = RunSet(pr, self.models, specs, self.names, self.log, self.p0, outputs,
                           executor=self.executor)
        self.runs.progress = self.say if self.formulation.report_evaluations else None
        #: the crossings as the formulation sees them (:class:`RunInfo`)
        self.runs_info = [self._run_info(i, s, chans[s.variant], outputs[s.variant])
                          for i, s in enumerate(specs)]
        self.formulation.start(self, self.z_start)
        for run in self.runs_info:
            self.runs.reduce[run.index] = self.formulation.reduction(self, run)
        self._objective()
        self.design_limits = DesignLimits(self)  # keeps the modal callback alive
        self.design = self.design_limits.build()
        self.assemble()
        self.t_build = time.perf_counter() - t0
        self.say(f"built in {self.t_build:.1f} s: objective {self.J0:.5g} "
                 f"{self.unit} at the start")
        return self

    def channels(self, m) -> tuple:
        """``({clearance output: limit [m]}, {comfort output: weighting})`` of model ``m``
        under the problem's limits, comfort channels and objective."""
        lim, com = default_channels(m, self.problem.question.limits, self.problem.question.comfort)
        return lim, comfort_weightings(com, self.problem.question.objective)

    def _run_info(self, i, spec, ch, outputs):
        lim, com = ch
        cb = TrajectoryCallback(f"run{i}", self.runs, i)
        Y = cb(self.z)
        nl = len(lim)
        L = np.array(list(lim.values()))
        scaled = ca.mtimes(ca.DM(ca.Sparsity.diag(nl), 1.0 / L), Y[:nl, :])
        return RunInfo(i, spec.label, spec.case_index, cb, Y, tuple(lim), L, com,
                       tuple(outputs), ca.vec(scaled),
                       {"speed_kmh": spec.speed_kmh, "seed": spec.seed,
                        "variant": spec.variant})

    def _objective(self):
        pr = self.problem
        sperling = pr.question.objective == "sperling"
        wsum = sum(c.weight for c in self.cases)
        per_case = [[r for r in self.runs_info if r.case_index == ci]
                    for ci in range(len(self.cases))]
        J, comforts, self.gn_terms = 0, [], []
        n_c = self.formulation.comfort_runs
        for case, runs in zip(self.cases, per_case):
            runs = runs[:n_c] if n_c else runs
            c_case = 0
            for run in runs:
                c_run, rows = self._comfort(run, sperling)
                c_case = c_case + c_run / len(runs)
                self.gn_terms.append((case.weight / wsum / len(runs), run.callback, rows,
                                      (SPERLING_C2, 0.15) if sperling else None))
            comforts.append(c_case)
            J = J + case.weight / wsum * c_case
        self.J = J
        self.fJ = ca.Function("J", [self.z], [J, ca.vertcat(*comforts)])
        J0, c0 = self.fJ(self.z_start)
        self.J0, self.comfort0 = float(J0), np.asarray(c0).ravel()
        from hldesign.design.channels import objective_label

        self.unit = objective_label(pr.question.objective)[1]

    def _comfort(self, run, sperling):
        pr, com, nl, Y = self.problem, run.comfort, run.n_limits, run.Y
        n_pts = max(1, sum(1 for w in com.values() if w not in ("Wd", "Bw"))) if com else 1
        c2, rows = 0, []
        for j, (_nm, wname) in enumerate(com.items()):
            filt = weighting_filter(wname, pr.question.dt)
            r = filt.weighted_rms_expr(Y[nl + j, :])
            # ISO: k_lat on Wd channels; Sperling: B_w already carries its factor 1.25
            a_j = (pr.question.lateral_factor**2 if wname == "Wd" else 1.0) / n_pts
            c2 = c2 + a_j * r**2
            rows.append((nl + j, filt, a_j))
        # Sperling (r.m.s. form): Wz = (sqrt(2) * 100 a_B[m/s^2])^0.3 = (2e4 a_B^2)^0.15
        return ((SPERLING_C2 * c2) ** 0.15 if sperling else ca.sqrt(c2)), rows

    def _acceleration_block(self):
        pr = self.problem
        if pr.question.max_acceleration is None:
            return None
        parts = []
        for run in self.runs_info:
            if run.comfort:
                acc = ca.vec(run.Y[run.n_limits:run.n_limits + len(run.comfort), :])
                n = acc.numel()
                parts.append(ConstraintBlock(
                    acc / pr.question.max_acceleration, -np.ones(n), np.ones(n),
                    [{"case": run.label, "channel": "comfort acceleration", "kind": "acc",
                      "limit": pr.question.max_acceleration}] * n))
        return ConstraintBlock.join(parts)

    def assemble(self) -> None:
        """The constraint rows from the formulation's current :meth:`build`, the designer
        limits and the acceleration bound (again after the formulation's rows changed)."""
        main = self.formulation.build(self)
        self.block = ConstraintBlock.join([main, self.design, self._acceleration_block()])
        self.fg = ca.Function("g", [self.z], [self.block.g])
        n0, nd = main.lbg.size, self.design.lbg.size
        self.exact_curvature = None
        if nd:  # the designer limits are symbolic in z: their curvature is exact and cheap
            lam = ca.MX.sym("lam", nd)
            H = ca.hessian(ca.dot(lam, self.design.g), self.z)[0]
            self.exact_curvature = (list(range(n0, n0 + nd)),
                                    ca.Function("h_design", [self.z, lam], [H]))

    # ---- evaluation helpers -----------------------------------------------------------
    def bound_of(self, row) -> float:
        """The scaled bound of a row: ``1 - margin`` for the clearance rows of a formulation
        whose :attr:`~hldesign.design.formulation.ConstraintFormulation.margin_in_bounds`,
        1 otherwise."""
        f = self.formulation
        return 1.0 - self.problem.question.margin if f.margin_in_bounds and row["kind"] == f.name \
            else 1.0

    def block_values(self, z) -> np.ndarray:
        """Values of the constraint rows at the scaled design ``z``."""
        return np.asarray(self.fg(z)).ravel() if self.block.lbg.size else np.zeros(0)

    def block_violation(self, z, kinds=None) -> float:
        """Worst ``g - ubg`` / ``lbg - g`` of the current rows (optionally of some kinds)."""
        g = self.block_values(z)
        if not g.size:
            return -1.0
        v = np.maximum(g - self.block.ubg, self.block.lbg - g)
        if kinds is not None:
            sel = np.array([r["kind"] in kinds for r in self.block.rows])
            v = v[sel] if sel.any() else np.array([-1.0])
        return float(np.max(v))

    def violation(self, z) -> float:
        """Worst violation of everything the problem guards (<= feasibility_tol: feasible)."""
        return max(self.formulation.violation(self, z), self.block_violation(z))

    # ---- solving ------------------------------------------------------------------------
    def _progress(self, opts, label, nx, lbg, ubg, scale):
        """``opts`` plus an IPOPT iteration callback that reports progress (if any is wanted)."""
        if self.progress_enabled and "iteration_callback" not in self.user_opts:
            from hldesign.design.progress import IterationProgress

            cb = IterationProgress(self.say, int(nx), len(np.asarray(lbg).reshape(-1)), lbg,
                                   ubg, scale, label)
            self._keep.append(cb)
            opts = dict(opts, iteration_callback=cb)
        return opts

    def _options(self, phase1=False):
        pr = self.problem
        opts = {"ipopt.max_iter": pr.solver.max_iter, "ipopt.tol": 1e-6,
                "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 5,
                "ipopt.mu_strategy": "adaptive", "ipopt.nlp_scaling_method": "none",
                "ipopt.print_level": 5 if self.verbose else 0, "print_time": False,
                "ipopt.sb": "yes"}
        lbfgs = {"ipopt.hessian_approximation": "limited-memory",
                 "ipopt.limited_memory_max_history": 10}
        use_gn = (pr.solver.hessian == "gauss-newton" and bool(self.gn_terms) and not phase1
                  and not self.gn_failed and "ipopt.hessian_approximation" not in self.user_opts)
        if phase1:
            opts.update({**lbfgs, "ipopt.max_iter": max(3 * pr.solver.max_iter, 200)})
        elif use_gn:
            hess = GaussNewtonHessian("tune_hess_gn", len(self.names), int(self.block.g.numel()),
                                      self.gn_terms, self.J0, self.exact_curvature)
            self._keep.append(hess)
            opts.update({"hess_lag": hess, "ipopt.hessian_approximation": "exact"})
        else:
            opts.update(lbfgs)
        opts.update(self.user_opts)
        return opts

    def _record(self, stats, kind):
        iters = stats.get("iterations", {})
        for k in ("obj", "inf_pr", "inf_du"):
            self.history[k] += [float(x) for x in iters.get(k, [])]
        self.history["round"] += [len(self.rounds)] * len(iters.get("obj", []))
        return {"kind": kind, "rows": int(self.block.g.numel()),
                "status": stats.get("return_status", "?"),
                "iterations": max(0, len(iters.get("obj", [])) - 1)}

    def solve_round(self, z0, lam_x0=None) -> dict:
        """One IPOPT solve on the current rows from ``z0``; returns the round record."""
        tr = time.perf_counter()
        solver = ca.nlpsol("tune", "ipopt", {"x": self.z, "f": self.J / self.J0,
                                             "g": self.block.g},
                           self._progress(self._options(), f"round {len(self.rounds) + 1}",
                                          self.z.numel(), self.block.lbg, self.block.ubg,
                                          self.J0))
        kw = {} if lam_x0 is None else {"lam_x0": lam_x0}
        with interruptible():
            sol = solver(x0=z0, lbx=self.lbz, ubx=self.ubz, lbg=self.block.lbg,
                         ubg=self.block.ubg, **kw)
        check_interrupt()
        stats = solver.stats()
        rec = self._record(stats, "round")
        z = np.asarray(sol["x"]).ravel()
        rec.update({"z": z, "lam_g": np.asarray(sol["lam_g"]).ravel(),
                    "lam_x": np.asarray(sol["lam_x"]).ravel(),
                    "success": bool(stats.get("success", False)),
                    "objective": float(sol["f"]) * self.J0,
                    "worst_violation": self.violation(z),
                    "seconds": time.perf_counter() - tr})
        self.rounds.append(rec)
        self.say(f"round {len(self.rounds)}: {rec['rows']} constraint rows, "
                 f"{rec['iterations']} IPOPT iterations, {rec['status']}, objective "
                 f"{rec['objective']:.5g} {self.unit}, worst violation "
                 f"{rec['worst_violation']:+.4f} of the limit, {rec['seconds']:.1f} s")
        return rec

    def phase1(self, z0) -> dict:
        """``min s`` s.t. ``lbg - s <= g <= ubg + s``: the least-violating design."""
        s = ca.MX.sym("s")
        G, lbg, ubg = self.block.g, self.block.lbg, self.block.ubg
        fin_u, fin_l = np.isfinite(ubg), np.isfinite(lbg)
        gu = G[np.nonzero(fin_u)[0].tolist()] - s
        gl = G[np.nonzero(fin_l)[0].tolist()] + s
        g0 = self.block_values(z0)
        s0 = float(max(0.0, np.max(g0[fin_u] - ubg[fin_u], initial=0),
                       np.max(lbg[fin_l] - g0[fin_l], initial=0))) + 1e-3
        lbg1 = np.concatenate([-np.inf * np.ones(int(fin_u.sum())), lbg[fin_l]])
        ubg1 = np.concatenate([ubg[fin_u], np.inf * np.ones(int(fin_l.sum()))])
        solver = ca.nlpsol("phase1", "ipopt", {"x": ca.vertcat(self.z, s), "f": s / s0,
                                               "g": ca.vertcat(gu, gl)},
                           self._progress(self._options(phase1=True), "phase 1",
                                          self.z.numel() + 1, lbg1, ubg1, s0))
        with interruptible():
            sol = solver(x0=np.concatenate([z0, [s0]]),
                         lbx=np.concatenate([self.lbz, [0.0]]),
                         ubx=np.concatenate([self.ubz, [np.inf]]),
                         lbg=np.concatenate([-np.inf * np.ones(int(fin_u.sum())), lbg[fin_l]]),
                         ubg=np.concatenate([ubg[fin_u], np.inf * np.ones(int(fin_l.sum()))]))
        check_interrupt()
        x = np.asarray(sol["x"]).ravel()
        rec = self._record(solver.stats(), "phase 1")
        rec.update({"z": x[:-1], "slack": float(x[-1])})
        self.rounds.append(rec)
        self.say(f"phase 1: {rec['status']}, {rec['iterations']} iterations, slack "
                 f"{rec['slack']:.4g} (fraction of the limit)")
        return rec
