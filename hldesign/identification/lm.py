"""Levenberg–Marquardt (damped Gauss–Newton) for least squares ``min 0.5 |r(q)|^2``.

The one implementation used by both rig estimators: the loop model's
``solver="gauss-newton"`` (:mod:`hldesign.identification.identify`) and the car-body
model (:mod:`hldesign.identification.carbody_fit`).  Marquardt's scaling: the damping
term is ``lam * diag(J^T J)``; ``lam`` grows tenfold on a rejected step and
shrinks tenfold after an accepted one.  Steps are projected on box bounds.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hldesign.identification.status import CONVERGED, ITERATION_LIMIT, NO_DECREASE
from hldesign.interrupts import check_interrupt

__all__ = ["levenberg_marquardt"]


def levenberg_marquardt(fun: Callable, q0, *, max_iter: int, converged: Callable,
                        lower=-np.inf, upper=np.inf, lam0: float = 1e-4,
                        max_tries: int = 25, max_evaluations: int | None = None):
    """Minimise ``0.5 |r(q)|^2`` from ``q0``.

    Parameters
    ----------
    fun : callable
        ``fun(q, jac) -> (r, J)``: residual vector and, if ``jac`` is true,
        its Jacobian ``dr/dq`` (``J`` may be ``None`` when ``jac`` is false; a
        Jacobian returned for a trial point is reused when the step is accepted).
    q0 : array_like
        Start.
    max_iter : int
        Iteration limit.
    converged : callable
        ``converged(q, q_new, step, decrease) -> bool`` after an accepted step (``step``
        = ``q_new - q``, the step taken after clipping to the bounds);
        ``decrease`` is the relative cost decrease ``(cost - cost_new) / cost``.
    lower, upper : float or array_like
        Box bounds; each trial point is clipped to them.
    lam0 : float
        Initial Marquardt parameter.
    max_tries : int
        Rejected steps (each with ``lam`` x 10) before the iteration gives up.
    max_evaluations : int, optional
        Budget of calls of ``fun``; when spent, the last accepted point is
        returned with status ``ITERATION_LIMIT`` (bounds the time of
        expensive models whatever the number of rejected steps).

    Returns
    -------
    q, r, J : numpy.ndarray
        Last accepted point, its residuals and Jacobian.
    status : str
        :data:`~hldesign.identification.status.CONVERGED`, ``NO_DECREASE`` (no step
        decreases the cost) or ``ITERATION_LIMIT`` (:mod:`hldesign.identification.status`).
    iterations : int
    """
    q = np.array(q0, float)
    calls = [0]

    def f(qq, jac):
        calls[0] += 1
        return fun(qq, jac)

    budget = np.inf if max_evaluations is None else max_evaluations
    step_lower = np.broadcast_to(np.asarray(lower, float), q.shape)
    step_upper = np.broadcast_to(np.asarray(upper, float), q.shape)
    r, J = f(q, True)
    cost = 0.5 * float(r @ r)
    lam = lam0
    for it in range(1, max_iter + 1):
        check_interrupt()
        if calls[0] >= budget:
            return q, r, J, ITERATION_LIMIT, it - 1
        g = J.T @ r
        H = J.T @ J
        h = np.diag(H)  # Marquardt scaling, floored so that a zero column stays solvable
        scale = np.diag(np.maximum(h, 1e-12 * max(float(np.max(h, initial=0.0)), 1e-300)))
        accepted = False
        for _ in range(max_tries):
            if calls[0] >= budget:
                return q, r, J, ITERATION_LIMIT, it - 1
            step = _held_step(H + lam * scale, g, q, step_lower, step_upper)
            qn = np.clip(q + step, lower, upper)
            with np.errstate(over="ignore", invalid="ignore"):  # a blown-up trial: rejected
                rn, Jn = f(qn, False)
                cn = 0.5 * float(rn @ rn)
            if np.isfinite(cn) and cn <= cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            return q, r, J, NO_DECREASE, it
        dec = (cost - cn) / max(cost, 1e-300)
        done = converged(q, qn, qn - q, dec)  # the step taken (clipped to the bounds)
        q = qn
        if Jn is None:
            rn, Jn = f(q, True)
            cn = 0.5 * float(rn @ rn)
        r, J, cost = rn, Jn, cn
        lam = max(lam / 10.0, 1e-12)
        if done:
            return q, r, J, CONVERGED, it
    return q, r, J, ITERATION_LIMIT, max_iter


def _held_step(M, g, q, lower, upper):
    """Solve ``M step = -g`` with the parameters that sit on a bound and would step out
    of the box held there (their step 0, the rest solved without them), so that the
    others still take their full step (a clipped step would crawl along the bound)."""
    step = -np.linalg.solve(M, g)
    held = ((q <= lower) & (step < 0)) | ((q >= upper) & (step > 0))
    if held.any():
        free = ~held
        step = np.zeros_like(step)
        if free.any():
            step[free] = -np.linalg.solve(M[np.ix_(free, free)], g[free])
    return step
