"""Solve a :class:`~hldesign.design.problem.TuningProblem`: rounds, phase 1, the result.

:func:`tune` builds a :class:`~hldesign.design.nlp.TuningNLP` (variables, crossings
with exact sensitivities, objective, the formulation's constraint rows and the
designer limits) and solves it:

1. IPOPT rounds: after each, the formulation may add rows (constraint generation of
   the ``"path"`` formulation); a round stopped by its iteration limit is continued
   warm; no new round after an interrupt (exit 130) or after ``max_rounds`` /
   ``max_seconds``;
2. if no feasible design was found: phase 1 (least violation; the best design seen is
   kept, phase 1 being local), and a re-solve from its point if that is feasible;
3. the result (:class:`~hldesign.design.result.TuningResult`): optimum, every
   constraint with its margin and multiplier ``dJ*/dL``, active bounds with theirs.

See :mod:`hldesign.design.nlp` for the NLP and :mod:`hldesign.design.formulation`
for the formulations.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from hldesign.design.cases import (
    build_models,
    case_irregularity,
    fade_in,
    fade_start,
)
from hldesign.design.channels import comfort_weightings, default_channels, objective_label
from hldesign.design.nlp import INFEASIBLE_STATUSES, TuningNLP
from hldesign.design.problem import TuningProblem
from hldesign.design.result import TuningResult, build_result, save_result
from hldesign.interrupts import check_interrupt

__all__ = ["TuningResult", "tune", "default_channels", "comfort_weightings", "objective_label",
           "build_models", "case_irregularity", "fade_in", "fade_start",
           "save_result", "verify"]


def tune(problem: TuningProblem | None = None, model=None, ipopt_options=None,
         verbose: bool = False, start: dict | None = None, progress=None,
         executor=None) -> TuningResult:
    """Solve a tuning problem with IPOPT.

    Parameters
    ----------
    problem : TuningProblem, optional
        Default: :class:`TuningProblem` defaults (robust, sample-based).
    model : Model, optional
        Use this model for every variant instead of building from the problem
        (the crossings then run in this process).
    ipopt_options : dict, optional
        Extra IPOPT options (``{"tol": 1e-8}``).
    verbose : bool
        Print IPOPT's iteration log.
    start : dict, optional
        Start values ``{name: value}`` (default: the variables' ``initial``).
    progress : callable, optional
        ``progress(line: str)``: one line per build step and per IPOPT round.
    executor : Executor, optional
        Workers for the crossings (default from ``problem.execution.kind`` / ``workers``).

    Returns
    -------
    TuningResult
    """
    from hldesign.execution import make_executor

    problem = problem or TuningProblem()
    t0 = time.perf_counter()
    models = build_models(problem, model)
    own = None
    if executor is None and model is None and problem.execution.kind != "serial":
        executor = own = make_executor(problem.execution.kind, workers=problem.execution.workers)
    try:
        nlp = TuningNLP(problem, models, ipopt_options, verbose, start, progress,
                        executor).build()
        state = _solve(nlp)
        if not state.feasible:
            state = _least_violating(nlp, state)
        return build_result(nlp, state, t0)
    finally:
        if own is not None:
            own.close()


@dataclass(frozen=True)
class SolveState:
    """Where the IPOPT rounds (and phase 1) left the NLP: what :func:`build_result` reads.

    Attributes
    ----------
    z : numpy.ndarray
        The design in the NLP's scaled variables.
    status : str
        IPOPT's status of the last round.
    success : bool
        IPOPT reported success in the last round.
    lam_g, lam_x : numpy.ndarray
        Constraint and bound multipliers of the last round (zeros after a change of rows).
    feasible : bool
        Worst scaled violation at ``z`` within ``solver.feasibility_tol``.
    infeasible_subset : bool
        IPOPT proved the constrained subset infeasible.
    phase1 : dict or None
        Phase 1's record (:meth:`~hldesign.design.nlp.TuningNLP.phase1`) when its point is
        the answer, else ``None``.
    t_solve : float
        Wall time of the rounds [s].
    """

    z: np.ndarray
    status: str
    success: bool
    lam_g: np.ndarray
    lam_x: np.ndarray
    feasible: bool
    infeasible_subset: bool = False
    phase1: dict | None = None
    t_solve: float = 0.0


def _solve(nlp: TuningNLP) -> SolveState:
    """IPOPT rounds with constraint generation; the state of the last round."""
    sv = nlp.problem.solver
    t1 = time.perf_counter()
    z, lam_x0, last, prev_viol = nlp.z_start, None, None, np.inf
    status, success, infeasible_subset = "not run", False, False
    lam_g, lam_x = np.zeros(nlp.block.lbg.size), np.zeros(len(nlp.names))
    for rnd in range(sv.max_rounds):
        check_interrupt()
        if rnd and time.perf_counter() - t1 > sv.max_seconds:
            nlp.say(f"time budget of {sv.max_seconds:g} s used: no further round")
            break
        last = nlp.solve_round(z, lam_x0)
        z, lam_x0 = last["z"], last["lam_x"]
        status, success, lam_g, lam_x = (last["status"], last["success"], last["lam_g"],
                                         last["lam_x"])
        if status in INFEASIBLE_STATUSES:
            infeasible_subset = status == "Infeasible_Problem_Detected"
            break
        _maybe_drop_gauss_newton(nlp, status)
        feasible = last["worst_violation"] <= sv.feasibility_tol
        if not feasible and not nlp.formulation.generates_rows \
                and last["worst_violation"] > 0.9 * prev_viol:
            nlp.say("  (no progress towards feasibility in this round: stopping the rounds)")
            break
        prev_viol = last["worst_violation"]
        if feasible and success:
            break
        changed = nlp.formulation.refine(nlp, z)
        if not changed and status != "Maximum_Iterations_Exceeded":
            break
        if changed:
            nlp.assemble()
            lam_g = np.zeros(nlp.block.lbg.size)
    return SolveState(z=z, status=status, success=success, lam_g=lam_g, lam_x=lam_x,
                      feasible=nlp.violation(z) <= sv.feasibility_tol,
                      infeasible_subset=infeasible_subset, t_solve=time.perf_counter() - t1)


def _maybe_drop_gauss_newton(nlp: TuningNLP, status: str) -> None:
    """After an iteration limit with the Gauss-Newton Hessian, continue with L-BFGS."""
    if status == "Maximum_Iterations_Exceeded" and not nlp.gn_failed \
            and nlp.problem.solver.hessian == "gauss-newton":
        nlp.gn_failed = True  # curved active constraints: the GN model lacks them
        nlp.say("  (iteration limit with the Gauss-Newton Hessian: continuing with L-BFGS)")


def _phase1(nlp: TuningNLP, z) -> dict:
    """Phase 1 with constraint generation (up to three passes): its last record."""
    tol = nlp.problem.solver.feasibility_tol
    if nlp.formulation.refine(nlp, z):
        nlp.assemble()
    for _ in range(3):
        check_interrupt()
        ph = nlp.phase1(z)
        z = ph["z"]
        if nlp.violation(z) <= ph["slack"] + tol or not nlp.formulation.refine(nlp, z):
            break
        nlp.assemble()
    return ph


def _least_violating(nlp: TuningNLP, state: SolveState) -> SolveState:
    """Phase 1 (with constraint generation); keep the best design seen; re-solve if feasible."""
    sv = nlp.problem.solver
    nlp.say("no feasible design yet: phase 1 (minimise the worst violation)"
            + (" - IPOPT proved the constrained subset infeasible"
               if state.infeasible_subset else ""))
    ph = _phase1(nlp, state.z)
    z = ph["z"]
    seen = [nlp.z_start] + [r["z"] for r in nlp.rounds if "z" in r]
    best = min(seen, key=nlp.violation)
    if nlp.violation(best) < nlp.violation(z) - sv.multiplier_tol:
        nlp.say(f"phase 1 ended worse than a design seen before: returning that one "
                f"(worst violation {nlp.violation(best):+.4f} of the limit)")
        z = best
        ph["status"] += " (worse than an earlier design, not used)"
    state = replace(state, z=z, phase1=ph, lam_g=np.zeros(nlp.block.lbg.size),
                    lam_x=np.zeros(len(nlp.names)))
    if ph["slack"] <= sv.phase1_tol and nlp.violation(z) <= sv.feasibility_tol:
        check_interrupt()
        rec = nlp.solve_round(z)
        if rec["worst_violation"] <= sv.feasibility_tol:
            state = replace(state, z=rec["z"], lam_g=rec["lam_g"], lam_x=rec["lam_x"],
                            phase1=None, status=rec["status"], success=rec["success"])
    return replace(state, feasible=nlp.violation(state.z) <= sv.feasibility_tol)


def verify(result, problem=None, model=None, **kwargs):
    """Independent re-simulation of the optimum: :func:`hldesign.design.verify.verify`."""
    from hldesign.design.verify import verify as _verify

    return _verify(result, problem, model=model, **kwargs)
