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
        if not state["feasible"]:
            _least_violating(nlp, state)
        return build_result(nlp, state, t0)
    finally:
        if own is not None:
            own.close()


def _solve(nlp: TuningNLP) -> dict:
    """IPOPT rounds with constraint generation; the state of the last round."""
    pr = nlp.problem
    t1 = time.perf_counter()
    z, lam_x0, last, prev_viol = nlp.z_start, None, None, np.inf
    state = {"status": "not run", "success": False, "lam_g": np.zeros(nlp.block.lbg.size),
             "lam_x": np.zeros(len(nlp.names)), "infeasible_subset": False, "phase1": None}
    for rnd in range(pr.solver.max_rounds):
        check_interrupt()
        if rnd and time.perf_counter() - t1 > pr.solver.max_seconds:
            nlp.say(f"time budget of {pr.solver.max_seconds:g} s used: no further round")
            break
        last = nlp.solve_round(z, lam_x0)
        z, lam_x0 = last["z"], last["lam_x"]
        state.update(status=last["status"], success=last["success"], lam_g=last["lam_g"],
                     lam_x=last["lam_x"])
        if last["status"] in INFEASIBLE_STATUSES:
            state["infeasible_subset"] = last["status"] == "Infeasible_Problem_Detected"
            break
        if last["status"] == "Maximum_Iterations_Exceeded" and not nlp.gn_failed \
                and pr.solver.hessian == "gauss-newton":
            nlp.gn_failed = True  # curved active constraints: the GN model lacks them
            nlp.say("  (iteration limit with the Gauss-Newton Hessian: continuing with L-BFGS)")
        feasible = last["worst_violation"] <= pr.solver.feasibility_tol
        if not feasible and not nlp.formulation.generates_rows \
                and last["worst_violation"] > 0.9 * prev_viol:
            nlp.say("  (no progress towards feasibility in this round: stopping the rounds)")
            break
        prev_viol = last["worst_violation"]
        changed = nlp.formulation.refine(nlp, z) if not (feasible and last["success"]) else False
        if feasible and last["success"]:
            break
        if not changed and last["status"] != "Maximum_Iterations_Exceeded":
            break
        if changed:
            nlp.assemble()
            state["lam_g"] = np.zeros(nlp.block.lbg.size)
    state["z"] = z
    state["feasible"] = nlp.violation(z) <= pr.solver.feasibility_tol
    state["t_solve"] = time.perf_counter() - t1
    return state


def _least_violating(nlp: TuningNLP, state: dict) -> None:
    """Phase 1 (with constraint generation); keep the best design seen; re-solve if feasible."""
    pr = nlp.problem
    nlp.say("no feasible design yet: phase 1 (minimise the worst violation)"
            + (" - IPOPT proved the constrained subset infeasible"
               if state["infeasible_subset"] else ""))
    z = state["z"]
    if nlp.formulation.refine(nlp, z):
        nlp.assemble()
    for _ in range(3):
        check_interrupt()
        ph = nlp.phase1(z)
        z = ph["z"]
        if nlp.violation(z) <= ph["slack"] + pr.solver.feasibility_tol or \
                not nlp.formulation.refine(nlp, z):
            break
        nlp.assemble()
    state["phase1"] = ph
    seen = [nlp.z_start] + [r["z"] for r in nlp.rounds if "z" in r]
    best = min(seen, key=nlp.violation)
    if nlp.violation(best) < nlp.violation(z) - pr.solver.multiplier_tol:
        nlp.say(f"phase 1 ended worse than a design seen before: returning that one "
                f"(worst violation {nlp.violation(best):+.4f} of the limit)")
        z = best
        ph["status"] += " (worse than an earlier design, not used)"
    state.update(z=z, lam_g=np.zeros(nlp.block.lbg.size), lam_x=np.zeros(len(nlp.names)))
    if ph["slack"] <= pr.solver.phase1_tol and nlp.violation(z) <= pr.solver.feasibility_tol:
        check_interrupt()
        rec = nlp.solve_round(z)
        if rec["worst_violation"] <= pr.solver.feasibility_tol:
            state.update(z=rec["z"], lam_g=rec["lam_g"], lam_x=rec["lam_x"], phase1=None,
                         status=rec["status"], success=rec["success"])
    state["feasible"] = nlp.violation(state["z"]) <= pr.solver.feasibility_tol


def verify(result, problem=None, model=None, **kwargs):
    """Independent re-simulation of the optimum: :func:`hldesign.design.verify.verify`."""
    from hldesign.design.verify import verify as _verify

    return _verify(result, problem, model=model, **kwargs)
