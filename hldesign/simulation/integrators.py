"""Integrators built from a :class:`~hldesign.model.system.Model`.

* :func:`rk4_step` - one classical RK4 step as a CasADi Function
  ``(x, U, p) -> (x_next, dropped)``, where ``U = [u_start; u_mid; u_end; shift]``
  and the beam window shift is applied after the step; ``dropped`` is the
  state of the span that leaves the window (for closed-form free decay).
* :func:`cvodes_step` - the same interface with CVODES (BDF, tight tolerances)
  integrating the continuous model with the inputs interpolated quadratically
  through the three stage values: the reference integrator.

:mod:`hldesign.simulation.compiled` turns a step Function into a C loop.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hldesign.model.system import Model

__all__ = ["rk4_step", "cvodes_step", "shift_matrix"]


def shift_matrix(model: Model) -> np.ndarray:
    """State map of one window shift: slot s takes slot s + 1, the last slot starts at rest."""
    n = model.nx
    S = np.eye(n)
    beam = model.beam
    if beam is None:
        return S
    for offset in (0, model.n_q):  # positions, then rates
        qi = beam.q_index + offset
        for s in range(beam.n_slots):
            for k in range(beam.n_coords):
                i = qi[s, k]
                S[i, :] = 0.0
                if s + 1 < beam.n_slots:
                    S[i, qi[s + 1, k]] = 1.0
    return S


def _dropped_indices(model: Model) -> list[int]:
    beam = model.beam
    if beam is None:
        return []
    q0 = list(beam.q_index[0])
    return q0 + [i + model.n_q for i in q0]


def _apply_shift(model, x_new, shift):
    S = shift_matrix(model)
    if model.beam is None:
        return x_new
    shifted = ca.mtimes(ca.DM(S), x_new)
    return x_new + shift * (shifted - x_new)


def rk4_step(model: Model, dt: float, substeps: int = 1) -> ca.Function:
    """One RK4 step of length ``dt`` [s] (``substeps`` RK4 sub-steps, inputs interpolated)."""
    x = ca.SX.sym("x", model.nx)
    nu = model.nu
    U = ca.SX.sym("U", 3 * nu + 1)
    p = model.p
    f = model.function("rhs")
    u0, um, u1, shift = U[:nu], U[nu:2 * nu], U[2 * nu:3 * nu], U[3 * nu]

    def u_at(theta):  # quadratic through (0, u0), (1/2, um), (1, u1)
        return (u0 * (2 * theta - 1) * (theta - 1) + um * 4 * theta * (1 - theta)
                + u1 * theta * (2 * theta - 1))

    h = dt / substeps
    xk = x
    for j in range(substeps):
        a, m, b = j / substeps, (j + 0.5) / substeps, (j + 1) / substeps
        ua, um_, ub = (u0, um, u1) if substeps == 1 else (u_at(a), u_at(m), u_at(b))
        k1 = f(xk, ua, p)
        k2 = f(xk + 0.5 * h * k1, um_, p)
        k3 = f(xk + 0.5 * h * k2, um_, p)
        k4 = f(xk + h * k3, ub, p)
        xk = xk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    dropped = xk[_dropped_indices(model)] if model.beam is not None else ca.SX(0, 1)
    x_next = _apply_shift(model, xk, shift)
    # one elimination over both outputs: the dropped span state shares the stages
    x_next, dropped = ca.cse([x_next, dropped])
    return ca.Function("rk4_step", [x, U, model.p], [x_next, dropped],
                       ["x", "U", "p"], ["x_next", "dropped"])


def cvodes_step(model: Model, dt: float, reltol: float = 1e-10, abstol: float = 1e-12):
    """One step with CVODES, inputs quadratic in time through the three stage values."""
    nu = model.nu
    x = model.x
    tau = ca.SX.sym("tau")
    U = ca.SX.sym("U", 3 * nu + 1)
    u0, um, u1 = U[:nu], U[nu:2 * nu], U[2 * nu:3 * nu]
    theta = tau / dt
    u_t = (u0 * (2 * theta - 1) * (theta - 1) + um * 4 * theta * (1 - theta)
           + u1 * theta * (2 * theta - 1))
    rhs = ca.substitute(model.xdot, model.u, u_t)
    dae = {"x": x, "p": ca.vertcat(U, model.p), "t": tau, "ode": rhs}
    integ = ca.integrator("cvodes_step_int", "cvodes", dae, 0.0, dt,
                          {"reltol": reltol, "abstol": abstol, "max_num_steps": 100000})
    xs = ca.MX.sym("x", model.nx)
    Us = ca.MX.sym("U", 3 * nu + 1)
    ps = ca.MX.sym("p", model.p.numel())
    xf = integ(x0=xs, p=ca.vertcat(Us, ps))["xf"]
    dropped = xf[_dropped_indices(model)] if model.beam is not None else ca.MX(0, 1)
    S = shift_matrix(model)
    x_next = xf + Us[3 * nu] * (ca.mtimes(ca.DM(S), xf) - xf) if model.beam is not None else xf
    return ca.Function("cvodes_step", [xs, Us, ps], [x_next, dropped],
                       ["x", "U", "p"], ["x_next", "dropped"])


