"""Static equilibrium of a model with its loads frozen at a position.

Solves ``f(x, u, p) = 0`` with all rates zero by Newton's method on the exact
CasADi Jacobian (one step for the linear models; a few for EMS magnets).  The
loads stand still (every rate input is zero); an SC-EDS model's speed input
(:data:`hldesign.model.eds.SPEED_INPUT`) is its reference speed ``run.speed``
unless another speed is given: the circuits see the guideway pass at that speed.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hldesign.errors import SolverError
from hldesign.model.eds import SPEED_INPUT, reference_inputs
from hldesign.simulation.schedule import build_schedule

__all__ = ["static_equilibrium", "frozen_inputs", "vehicle_equilibrium"]


def frozen_inputs(model, position: float, irregularity=None, p=None,
                  speed: float | None = None) -> np.ndarray:
    """Model inputs with the car body centre at ``position`` [m] and the loads at rest.

    Every rate input is zero.  The speed input of an SC-EDS model is ``speed`` [m/s],
    default the reference speed ``run.speed`` of the parameter vector ``p`` (default
    the model's nominal parameters).
    """
    sched = build_schedule(model, 0.0, 1.0, 1, position, irregularity)
    u = sched.u_start[:, 0]
    if SPEED_INPUT in model.input_names:
        u = reference_inputs(model, model.parameter_values if p is None else p, u)
        if speed is not None:
            u[model.input_names.index(SPEED_INPUT)] = float(speed)
    return u


def _newton(model, x, u, p, tol, max_iter):
    """Newton's method on ``f(x, u, p) = 0`` from ``x``; ``None`` if it does not converge."""
    key = "newton"
    if key not in model._functions:
        model._functions[key] = ca.Function(
            "newton", [model.x, model.u, model.p],
            [model.xdot, ca.jacobian(model.xdot, model.x)])
    fj = model._functions[key]
    for _ in range(max_iter):
        f, J = fj(x, u, p)
        f, J = np.asarray(f).ravel(), np.asarray(J)
        if np.max(np.abs(f)) < tol * (1 + np.max(np.abs(x))):
            return x
        try:
            dx = np.linalg.lstsq(J, -f, rcond=None)[0]
        except np.linalg.LinAlgError as exc:  # pragma: no cover
            raise SolverError(f"static equilibrium of {model.name!r}: singular Jacobian") from exc
        x = x + dx
        if np.max(np.abs(dx)) < tol * (1 + np.max(np.abs(x))):
            return x
    return None


def vehicle_equilibrium(model, p, speed: float, tol: float = 1e-12,
                        max_iter: int = 50) -> np.ndarray:
    """Equilibrium of the vehicle on the ideal track at ``speed`` [m/s], beam at rest.

    Every input is zero (no load on the beam window, no irregularity, no
    acceleration) except an SC-EDS model's speed input, ``speed``; the state is
    relative to the model's reference (the equilibrium at ``run.speed``), so at
    another speed the frames and the car body sit at the gap the lift (or the
    landing wheels) then carries the load at, and the circuits in their steady state.

    Parameters
    ----------
    model : Model
        Capsule model.
    p : numpy.ndarray
        Parameter vector.
    speed : float
        Speed [m/s] the circuits see.
    tol : float
        Relative residual tolerance.
    max_iter : int
        Newton steps per continuation stage.

    Returns
    -------
    numpy.ndarray
        The state (rates zero).

    Raises
    ------
    SolverError
        Newton's method did not converge, not even in 16 stages of speed from
        ``run.speed`` to ``speed``.
    """
    from hldesign.model.eds import RUN_SPEED

    p = np.asarray(p, dtype=float)
    u = reference_inputs(model, p)
    x = np.zeros(model.nx)
    if SPEED_INPUT not in model.input_names:
        return x
    iv = model.input_names.index(SPEED_INPUT)
    v_ref = float(p[model.parameter_index(RUN_SPEED)]) if RUN_SPEED in model.parameter_names \
        else float(speed)
    for stages in (1, 16):  # direct, else continuation in the speed
        x = np.zeros(model.nx)
        for v in np.linspace(v_ref, float(speed), stages + 1)[1:]:
            u[iv] = v
            x = _newton(model, x, u, p, tol, max_iter)
            if x is None:
                break
        if x is not None:
            return x
    raise SolverError(f"equilibrium of {model.name!r} at {float(speed):.6g} m/s did not "
                      f"converge (Newton from the equilibrium at {v_ref:.6g} m/s)")


def static_equilibrium(model, position: float, parameters=None, irregularity=None,
                       tol: float = 1e-12, max_iter: int = 50, speed: float | None = None):
    """Equilibrium state with the loads frozen and the vehicle centre at ``position`` [m].

    ``speed`` [m/s]: the speed an SC-EDS model's circuits see (default its reference
    speed ``run.speed``); other models ignore it.

    Returns
    -------
    x : numpy.ndarray
        Equilibrium state (positions; rates are zero).
    u : numpy.ndarray
        The frozen inputs used.
    """
    p = model.parameter_vector(parameters)
    u = frozen_inputs(model, position, irregularity, p, speed)
    x = _newton(model, np.zeros(model.nx), u, p, tol, max_iter)
    if x is None:
        raise SolverError(f"static equilibrium of {model.name!r} did not converge in "
                          f"{max_iter} Newton steps")
    return x, u
