"""Solver statuses of the identification estimators: one vocabulary, one meaning.

The home-made solvers (Levenberg–Marquardt of :mod:`hldesign.identification.lm`,
the car-body output-error fit, the prediction-error Fisher scoring) report the
statuses of this module; IPOPT (the loop model's default solver, via CasADi)
reports its own names (:data:`IPOPT_SUCCESS`).  :func:`is_success`,
:func:`is_optimal` and :func:`message` interpret either, and
:class:`~hldesign.identification.identify.IdentificationResult` uses them for
``success`` and ``message``.
"""

from __future__ import annotations

__all__ = ["CONVERGED", "NO_DECREASE", "WITHIN_NOISE", "STALLED", "ITERATION_LIMIT",
           "IPOPT_SUCCESS", "SUCCESS", "is_success", "is_optimal", "message"]

#: The convergence test passed (relative step or cost decrease below its tolerance).
CONVERGED = "converged"
#: No damped step decreases the cost any more (the optimum to working precision, or a
#: flat direction); the prediction-error scoring: no decrease with a small gradient.
NO_DECREASE = "no-further-decrease"
#: Stopped by a limit, where one more Gauss–Newton step would move every physical
#: parameter by less than the accepted number of standard errors.
WITHIN_NOISE = "converged-within-noise"
#: The prediction-error scoring stopped decreasing away from a stationary point.
STALLED = "stalled"
#: The iteration or evaluation budget was spent before convergence.
ITERATION_LIMIT = "iteration-limit"

#: IPOPT return statuses taken as converged (a tiny search direction after a check).
IPOPT_SUCCESS = ("Solve_Succeeded", "Solved_To_Acceptable_Level",
                 "Search_Direction_Becomes_Too_Small")
#: Every status that counts as success.
SUCCESS = (CONVERGED, NO_DECREASE, WITHIN_NOISE) + IPOPT_SUCCESS

_MESSAGES = {
    CONVERGED: "converged: relative step or cost decrease below the tolerance",
    NO_DECREASE: "converged: no damped step decreases the cost further",
    WITHIN_NOISE: "stopped by the iteration limit within the statistical noise: one more "
                  "step moves no physical parameter by more than the accepted standard "
                  "errors",
    STALLED: "stalled: the cost stopped decreasing away from a stationary point",
    ITERATION_LIMIT: "stopped: iteration or evaluation limit reached before convergence",
    "Solve_Succeeded": "IPOPT: optimal solution found",
    "Solved_To_Acceptable_Level": "IPOPT: solved to an acceptable level",
    "Search_Direction_Becomes_Too_Small": "IPOPT: search direction too small (accepted: a "
                                          "Gauss-Newton step from there is negligible)",
}


def is_success(status: str) -> bool:
    """Whether ``status`` (own or IPOPT's) counts as converged."""
    return status in SUCCESS


def is_optimal(status: str) -> bool:
    """Whether ``status`` is an optimal (not only acceptable) stop."""
    return status in (CONVERGED, "Solve_Succeeded")


def message(status: str, solver: str = "") -> str:
    """A one-line explanation of ``status`` (``solver`` prefixed when given)."""
    text = _MESSAGES.get(status, f"solver status {status!r}")
    return f"{solver}: {text}" if solver else text
