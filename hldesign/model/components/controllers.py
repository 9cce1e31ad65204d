"""Controllers of the active secondary suspension that have states (model layer).

:class:`LQGController` runs a designed LQG controller
(:class:`hldesign.linear.lqg.LQGDesign`, the synthesis is numerics) inside a
capsule model: its states ``lqg_<i>`` (the estimate of the design plant's state
``design.states[i]``) are extra states of the model,

.. math::

    \\dot x_c = A_c x_c + B_c y, \\qquad u = C_c x_c,

with ``y`` the model outputs named ``design.measured`` (car-body accelerations
above the frames [m/s^2], secondary strokes [m]; deviations from the static
equilibrium, which is the models' zero state) and ``u`` the actuator commands
``actuator_command_<dir>_<frame>`` [N] of
:class:`~hldesign.model.components.actuator.SecondaryActuators`.  The numbers
of the controller are constants of the model (a new design is a new model).
It is the continuous controller: its sampling at the design's controller rate
is :meth:`~hldesign.linear.lqg.LQGDesign.discrete` (the model can add half a
period of delay, ``actuator.delay``, for the zero-order hold).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from hldesign.errors import ParameterError
from hldesign.model.components.base import CapsuleContext

__all__ = ["LQGController"]


class LQGController:
    """An LQG controller as part of the actuator component (see the module notes).

    Parameters
    ----------
    design : LQGDesign
        From :func:`hldesign.linear.lqg.design_lqg`.
    """

    def __init__(self, design):
        self.design = design
        self._u = None

    def _declare(self, ctx: CapsuleContext):
        b = ctx.builder
        _, _, Cc = self.design.controller_matrices
        self._xc = [b.extra_state(f"lqg_{i}") for i in range(Cc.shape[1])]
        xc = ca.vertcat(*self._xc)
        u = ca.mtimes(ca.DM(Cc), xc)
        self._u = {tag: u[i] for i, tag in enumerate(self.design.tags)}

    def command(self, ctx: CapsuleContext, tag: str):
        """Command [N] of the actuator ``tag`` (``<dir>_<frame>``); declares the states."""
        if self._u is None:
            self._declare(ctx)
        if tag not in self._u:
            raise ParameterError(f"LQG controller designed for {', '.join(self._u)} has no "
                                 f"command for actuator {tag!r} (redesign on this layout)")
        return self._u[tag]

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Set the controller's state equations from the measured model outputs."""
        b = ctx.builder
        missing = [n for n in self.design.measured if n not in b.outputs]
        if missing:
            raise ParameterError(f"LQG controller: the model has no measured output(s) "
                                 f"{', '.join(missing)}")
        Ac, Bc, _ = self.design.controller_matrices
        y = ca.vertcat(*[b.outputs[n] for n in self.design.measured])
        xc = ca.vertcat(*self._xc)
        rhs = ca.mtimes(ca.DM(Ac), xc) + ca.mtimes(ca.DM(np.asarray(Bc)), y)
        for i in range(len(self._xc)):
            b.set_extra_rhs(f"lqg_{i}", rhs[i])
