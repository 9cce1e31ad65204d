"""The sampled hardware-in-the-loop: a :class:`~hldesign.model.rig.RigModel` closed at the
controller rate.

One controller tick of period ``dt`` (``RigModel.controller_period`` [s]), as in
``docs/rig-log-format.md``:

1. the controller reads the load-cell forces ``F1, F2`` of the plant's state at
   the start of the tick plus the reading noise ``n_F`` [N], the irregularity
   ``zg`` [m] and any other plant output it measures
   (:attr:`~hldesign.model.rig.RigModel.measured_outputs`, e.g. the velocities of
   a sampled skyhook), and advances its virtual bogies one classical RK4 step of
   ``dt`` with all held; its outputs after the step are the commands (the new
   bogie displacements for the platforms, the laws' actuator forces);
2. the plant is advanced over ``dt`` with the commands (and the exogenous
   inputs ``w``) held - zero-order hold between ticks - either *exactly*
   (``method="exact"``: the zero-order-hold matrix exponential of the plant's
   Jacobians, for a plant affine in its states and inputs, which this checks) or
   by ``substeps`` classical RK4 steps (``method="rk4"``, any plant, e.g. with
   friction);
3. the outputs (the log channels) are read at the end of the tick.

The loop state is ``[plant states, controller states]`` (names in
:func:`loop_state_names`).  Everything is CasADi SX, differentiable in the
joint parameter vector ``RigModel.p``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hldesign.model.rig import CHANNELS, FRAMES, RigModel

__all__ = ["expm_taylor", "is_affine", "tick_expressions", "tick_function", "controller_step",
           "controller_outputs",
           "loop_state_names", "affine_loop", "exact_step_norm", "EXACT_NORM_LIMIT",
           "METHODS"]

#: Largest spectral radius of ``A dt`` for which :func:`expm_taylor` (14 terms,
#: 4 squarings) is accurate to rounding.
EXACT_NORM_LIMIT = 2.0

METHODS = ("exact", "rk4")


def expm_taylor(M, order: int = 14, squarings: int = 4):
    """Matrix exponential of ``M`` by a scaled-and-squared Taylor series (CasADi ops).

    Accurate to rounding for ``||M|| <~ 2`` (the rig's plant over 1 ms has
    ``||A dt|| ~ 0.2``); works on numbers and on SX/MX expressions.
    """
    n = M.shape[0]
    Ms = M / (2.0**squarings)
    E = ca.DM.eye(n) + 0 * Ms
    term = ca.DM.eye(n) + 0 * Ms
    for k in range(1, order + 1):
        term = ca.mtimes(term, Ms) / k
        E = E + term
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return E


def exact_step_norm(rig: RigModel, p) -> float:
    """Spectral radius of ``A dt``, the plant's Jacobian over one tick, at ``p`` [-].

    The exact method's series (:func:`expm_taylor`) is accurate to rounding while it
    is below :data:`EXACT_NORM_LIMIT` (the design rig: ``omega_platform dt`` = 0.13
    at 1 ms).
    """
    pl = rig.plant
    f = ca.Function("a", [rig.p, pl.x, pl.u], [ca.jacobian(pl.xdot, pl.x)])
    A = np.array(f(p, np.zeros(pl.nx), np.zeros(pl.u.numel())))
    return float(np.abs(np.linalg.eigvals(A * rig.controller_period)).max())


def loop_state_names(rig: RigModel) -> list:
    """Names of the loop state: the plant's states, then the controller's."""
    return list(rig.plant.state_names) + list(rig.controller.state_names)


def is_affine(expr, args) -> bool:
    """Whether ``expr`` is affine in the symbols ``args`` (its Jacobian is free of them)."""
    return not ca.depends_on(ca.jacobian(expr, args), args)


def _rk4(f, x, h, n):
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def controller_outputs(rig: RigModel, names, xc, uc):
    """The controller's outputs ``names`` (a column) at state ``xc`` and inputs ``uc``."""
    ct = rig.controller
    ys = ca.vertcat(*[ct.outputs[n] for n in names])
    return ca.substitute(ys, ca.vertcat(ct.x, ct.u), ca.vertcat(xc, uc))


def _plant_inputs(rig: RigModel, cmd, w):
    """Plant input vector: ``cmd`` (``{input name: expression}``) and the rest from ``w``."""
    ex = iter(range(len(rig.exogenous_inputs)))
    return ca.vertcat(*[cmd[n] if n in cmd else w[next(ex)] for n in rig.plant.input_names])


def _plant(rig: RigModel, outputs):
    """Plant ``xdot`` and ``outputs`` with the joint parameters substituted in."""
    pl = rig.plant
    unknown = [n for n in outputs if n not in pl.outputs]
    if unknown:
        raise ValueError(f"the rig plant has no output(s) {unknown}; it has "
                         + ", ".join(pl.outputs))
    xdot = ca.substitute(pl.xdot, pl.p, rig.p[:pl.p.numel()])
    ys = [ca.substitute(pl.outputs[c], pl.p, rig.p[:pl.p.numel()]) for c in outputs]
    return xdot, ca.vertcat(*ys)


def tick_expressions(rig: RigModel, method: str = "exact", substeps: int = 10,
                     outputs=CHANNELS):
    """Symbols and expressions of one tick.

    Parameters
    ----------
    rig : RigModel
    method : {"exact", "rk4"}
        Plant over the tick: zero-order-hold exponential (affine plants) or
        ``substeps`` RK4 steps.
    substeps : int
        RK4 steps per tick (``method="rk4"``).
    outputs : sequence of str
        Plant outputs to read (default the log channels; ``F1, F2`` are always
        used by the controller).

    Returns
    -------
    dict
        ``x`` (loop state), ``zg`` (2) [m], ``nF`` (2) [N], ``w`` (exogenous plant
        inputs), ``p`` (joint parameters), ``x_next`` (state after the tick) and
        ``y`` (``outputs`` at the state ``x``, the commands being the
        controller's bogies in ``x``).
    """
    if method not in METHODS:
        raise ValueError(f"method {method!r} is not one of {METHODS}")
    pl, ct = rig.plant, rig.controller
    nxp = pl.nx
    x = ca.SX.sym("x", nxp + ct.nx)
    zg = ca.SX.sym("zg", 2)
    nF = ca.SX.sym("nF", 2)
    w = ca.SX.sym("w", len(rig.exogenous_inputs))
    outputs = list(outputs)
    measured = rig.measured_outputs
    xdot, ysym = _plant(rig, list(CHANNELS) + measured + outputs)
    xp, xc = x[:nxp], x[nxp:]
    y0 = _start_readings(rig, ysym, xp, xc, w, list(CHANNELS) + measured + outputs)
    # 1. controller: one RK4 step with the start-of-tick readings and zg held
    uc = _controller_inputs(rig, y0, zg, nF)
    y0 = y0[len(CHANNELS) + len(measured):]
    xc_next = controller_step(rig, xc, uc)
    # 2. plant with the new commands held (the controller's outputs after its step)
    commands = rig.command_inputs
    ucmd = controller_outputs(rig, commands, xc_next, uc)
    u = _plant_inputs(rig, dict(zip(commands, ca.vertsplit(ucmd))), w)
    xp_next = _plant_step(rig, xdot, xp, u, method, substeps)
    x_next = ca.vertcat(xp_next, xc_next)
    return {"x": x, "zg": zg, "nF": nF, "w": w, "p": rig.p, "x_next": x_next,
            "y": y0, "uc": uc, "commands": ucmd}


def _start_readings(rig: RigModel, ysym, xp, xc, w, names):
    """The plant outputs ``ysym`` (named ``names``) at the start of the tick.

    The platform commands are the bogies of the controller state ``xc``; the laws'
    commands held over the last tick are no state, so a reading must not depend on them
    (a clear error names the outputs that do).
    """
    pl, ct = rig.plant, rig.controller
    commands = rig.command_inputs
    platform = [f"platform_command_{f}" for f in FRAMES]
    held = ca.SX.sym("held", len(commands))
    cmd0 = dict(zip(commands, ca.vertsplit(held)))
    cmd0.update(zip(platform, ca.vertsplit(controller_outputs(
        rig, platform, xc, ca.DM.zeros(ct.u.numel())))))
    y0 = ca.substitute(ysym, ca.vertcat(pl.x, pl.u),
                       ca.vertcat(xp, _plant_inputs(rig, cmd0, w)))
    if ca.depends_on(y0, held):
        bad = [n for i, n in enumerate(names) if ca.depends_on(y0[i], held)]
        raise ValueError(f"plant output(s) {bad} depend on an actuator command input "
                         "directly: the loop cannot read them (no state holds the command)")
    return ca.substitute(y0, held, ca.DM.zeros(held.numel()))


def _controller_inputs(rig: RigModel, y0, zg, nF):
    """The controller's inputs over the tick: track ``zg`` [m], the measured forces
    (plant ``F1``, ``F2`` plus the noise ``nF`` [N]) and the laws' measurements (the
    readings ``y0`` after the log channels)."""
    d = rig.direction
    cu = {f"irr_{d}_{f}": zg[i] for i, f in enumerate(FRAMES)}
    cu.update({f"force_measured_{f}": y0[CHANNELS.index(f"F{i + 1}")] + nF[i]
               for i, f in enumerate(FRAMES)})
    cu.update({n: y0[len(CHANNELS) + i] for i, n in enumerate(rig.measured_outputs)})
    return ca.vertcat(*[cu[n] for n in rig.controller.input_names])


def _plant_step(rig: RigModel, xdot, xp, u, method: str, substeps: int):
    """Plant state after one tick with the inputs ``u`` held: the zero-order-hold
    exponential (``"exact"``, affine plants) or ``substeps`` RK4 steps."""
    pl = rig.plant
    dt = rig.controller_period
    if method != "exact":
        def fp(s):
            return ca.substitute(xdot, ca.vertcat(pl.x, pl.u), ca.vertcat(s, u))

        return _rk4(fp, xp, dt / substeps, substeps)
    xu = ca.vertcat(pl.x, pl.u)
    if not is_affine(xdot, xu):
        raise ValueError("method='exact' needs a plant affine in its states and inputs "
                         "(this one is not, e.g. friction): use method='rk4'")
    nxp, nu = pl.nx, pl.u.numel()
    M = ca.SX.zeros(nxp + nu + 1, nxp + nu + 1)
    M[:nxp, :nxp] = ca.jacobian(xdot, pl.x) * dt
    M[:nxp, nxp:nxp + nu] = ca.jacobian(xdot, pl.u) * dt
    M[:nxp, nxp + nu] = ca.substitute(xdot, xu, ca.DM.zeros(xu.numel())) * dt
    E = expm_taylor(M)
    return ca.mtimes(E[:nxp, :nxp], xp) + ca.mtimes(E[:nxp, nxp:nxp + nu], u) \
        + E[:nxp, nxp + nu]


def controller_step(rig: RigModel, xc, uc):
    """The controller's state after one tick: one classical RK4 step of ``xdot``.

    Parameters
    ----------
    rig : RigModel
    xc : casadi.SX
        Controller state (:attr:`Model.state_names` of ``rig.controller``: bogie
        displacements [m], then their rates [m/s]).
    uc : casadi.SX
        Its inputs, held over the tick (``rig.controller.input_names``: irregularity
        [m], measured forces [N], the laws' measurements).

    Returns
    -------
    casadi.SX
        The state after ``rig.controller_period`` [s] (seed 001 section 2.3: the
        Runge-Kutta step of the platform controller); the expression the generated
        C of :mod:`hldesign.rig.codegen` computes.
    """
    ct = rig.controller
    cdot = ca.substitute(ct.xdot, ct.u, uc)

    def fc(s):
        return ca.substitute(cdot, ct.x, s)

    return _rk4(fc, xc, rig.controller_period, 1)


def tick_function(rig: RigModel, method: str = "exact", substeps: int = 10,
                  outputs=CHANNELS, controller_io: bool = False) -> ca.Function:
    """``tick(x, zg, nF, w, p) -> (x_next, y_next)``: one tick and the readings after it.

    ``y_next`` are the plant ``outputs`` (default the log channels
    :data:`~hldesign.model.rig.CHANNELS`) at the end of the tick (row ``k`` of a
    log is ``y_next`` of the tick driven by ``zg[k]``).  With ``controller_io``
    two more outputs: ``uc``, what the controller read at the start of the tick
    (``rig.controller.input_names``), and ``commands``, what it held over the tick
    (``rig.command_inputs``).
    """
    t = tick_expressions(rig, method, substeps, outputs)
    yf = ca.Function("y", [t["x"], t["w"], t["p"]], [t["y"]])
    y_next = yf(t["x_next"], t["w"], t["p"])
    res, names = [t["x_next"], y_next], ["x_next", "y"]
    if controller_io:
        res, names = res + [t["uc"], t["commands"]], names + ["uc", "commands"]
    return ca.Function("rig_tick", [t["x"], t["zg"], t["nF"], t["w"], t["p"]],
                       res, ["x", "zg", "nF", "w", "p"], names)


def affine_loop(rig: RigModel, outputs=CHANNELS):
    """The exact loop of an affine plant as matrices of ``p``.

    ``x+ = Phi x + Gam zg + Gn nF + Gw w + d``, readings after the tick
    ``y = C x+ + Dw w + y0``.

    Parameters
    ----------
    rig : RigModel
    outputs : sequence of str
        Plant outputs ``y`` (default the log channels).

    Returns
    -------
    casadi.Function
        ``p -> (Phi, Gam, Gn, Gw, d, C, Dw, y0)`` (SX inside; exact: the tick is
        affine, so these Jacobians are the map).
    """
    t = tick_expressions(rig, "exact", outputs=outputs)
    x, zg, nF, w, p = t["x"], t["zg"], t["nF"], t["w"], t["p"]
    xn, y = t["x_next"], t["y"]
    args = ca.vertcat(x, zg, nF, w)
    if not (is_affine(xn, args) and is_affine(y, args)):
        raise ValueError("affine_loop: the tick is not affine in its state and inputs")

    def at0(expr):
        return ca.substitute(expr, args, ca.DM.zeros(args.numel()))

    mats = [ca.jacobian(xn, x), ca.jacobian(xn, zg), ca.jacobian(xn, nF), ca.jacobian(xn, w),
            at0(xn), ca.jacobian(y, x), ca.jacobian(y, w), at0(y)]
    return ca.Function("rig_affine_loop", [p], mats,
                       ["p"], ["Phi", "Gam", "Gn", "Gw", "d", "C", "Dw", "y0"])
