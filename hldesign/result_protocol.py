"""One protocol for the results of the solvers: what :class:`scipy.optimize.OptimizeResult`
answers, whatever made the result.

:class:`~hldesign.design.result.TuningResult` (IPOPT tuning) and
:class:`~hldesign.identification.identify.IdentificationResult` (every estimator) both
answer ``x``, ``success``, ``status``, ``message``, ``nit`` and ``nfev``, so code that
only asks how a solve went takes either (``tests/test_result_protocol.py``).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

__all__ = ["SolverResult"]


@runtime_checkable
class SolverResult(Protocol):
    """How a solve went, in :class:`scipy.optimize.OptimizeResult`'s names.

    Attributes
    ----------
    x : numpy.ndarray
        The solution: the optimum design values [SI] in the order of the result's
        variable names (tuning), the estimates in ``names`` order (identification).
    success : bool
        The solver reported convergence.
    status : str
        The solver's return status (IPOPT's names, or the home-made solvers' own).
    message : str
        One line on how it stopped.
    nit : int
        Solver iterations (over every round of a tuning run).
    nfev : int
        Model evaluations (crossings of a tuning run, residual evaluations of a fit).
    """

    x: object
    success: bool
    status: str
    message: str
    nit: int
    nfev: int
