"""Active secondary suspension: a force actuator beside each secondary spring, and its law.

One actuator per frame and direction (vertical, lateral) acts in parallel with
the secondary spring-dampers, along the same elongation at the frame's centre
line (:class:`~hldesign.model.components.secondary.Secondary`:
``delta = frame - car body``, vertical at ``(x_f, 0)``, lateral at the CG
height).  A positive force ``f`` [N] pulls frame and car body together: the car
body feels ``+f`` in the direction of ``delta``, the frame ``-f``.

**Actuator.**  The force follows its command through a first-order lag of
corner frequency ``actuator.bandwidth`` f_a [Hz]
(``df/dt = 2 pi f_a (f_cmd - f)``, one extra state per actuator).  An optional
computation / sampling delay ``actuator.delay`` T_d [s] (half a controller
period models a zero-order hold) enters as a first-order Padé element
``(1 - s T_d/2) / (1 + s T_d/2)`` on the command (one more state).  Force limit
``actuator.force_limit`` [N] per actuator is data for the reports (the model is
linear; a demand beyond it is flagged, not clipped).

**Control laws** (:class:`ControlLaw`; the command as a function of what the
controller measures):

* ``"skyhook"``: ``f_cmd = -c_sky v_c`` with ``v_c`` the absolute velocity of the
  car body above the frame (``actuator.skyhook_vertical`` / ``_lateral``
  [N s/m]): a damper to an inertial "sky";
* ``"groundhook"``: ``f_cmd = +c_gh v_f``, ``v_f`` the absolute velocity of the
  frame (``actuator.groundhook_vertical`` / ``_lateral`` [N s/m]);
* ``"open-loop"``: ``f_cmd`` is the model input ``actuator_command_<dir>_<frame>``
  [N] (zero unless a schedule fills it), for identification and tests.

The gains are model parameters like any other: the tuning can vary them beside
the passive stiffness and damping.  Outputs per actuator:
``force_actuator_<dir>_<frame>`` [N] and ``power_actuator_<dir>_<frame>`` [W],
the mechanical power the actuator delivers to the suspension,
``-f d(delta)/dt`` (negative: it absorbs energy, as a damper does).
"""

from __future__ import annotations

import math

from hldesign.errors import ParameterError
from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["SecondaryActuators", "CONTROL_LAWS", "ACTUATOR_DEFAULTS"]

#: Control laws of :class:`SecondaryActuators`.
CONTROL_LAWS = ("skyhook", "groundhook", "open-loop")

#: Values used when the parameter set has no ``[actuator]`` section: field -> (value, why).
ACTUATOR_DEFAULTS = {
    "bandwidth": (20.0, "voice-coil / linear-motor actuator with a current loop: "
                        "first-order corner ~20 Hz (seed 001 rig: 20 Hz platform bandwidth)"),
}


class SecondaryActuators(Component):
    """Force actuators in parallel with the secondary suspension (see the module notes).

    Parameters
    ----------
    law : {"skyhook", "groundhook", "open-loop"}
        What commands the actuators.
    directions : sequence of {"vertical", "lateral"}, optional
        Actuated directions (default: those of the layout).
    """

    def __init__(self, law: str = "skyhook", directions=None):
        if law not in CONTROL_LAWS:
            raise ParameterError(f"active = {law!r}: use one of {', '.join(CONTROL_LAWS)}")
        self.law = law
        self.directions = None if directions is None else tuple(directions)
        for d in self.directions or ():
            if d not in ("vertical", "lateral"):
                raise ParameterError(f"actuator direction {d!r}: use 'vertical' or 'lateral'")

    def _param(self, ctx: CapsuleContext, key: str):
        dotted = f"actuator.{key}"
        if dotted in ctx.ps:
            return ctx.P(dotted)
        if key in ACTUATOR_DEFAULTS:
            return ctx.builder.parameter(dotted, ACTUATOR_DEFAULTS[key][0])
        return ctx.P(dotted)   # the clear "needs a parameter" error

    def _directions(self, ctx: CapsuleContext):
        dirs = self.directions or ("vertical", "lateral")
        return [d for d in dirs if ctx.has(d)]

    def _velocities(self, ctx: CapsuleContext, fname: str, x_off: float, direction: str):
        """(car body above the frame, frame) absolute velocities [m/s] and the elongation [m]."""
        b = ctx.builder
        car, frames = ctx.port("carbody"), ctx.port("frames")
        if direction == "vertical":
            c_pos, f_pos = car.vertical_at(x_off, 0.0), frames.vertical_at(fname, 0.0)
        else:
            h_cg = ctx.P("vehicle.carbody_cg_height") if ctx.has("roll") else 0.0
            c_pos, f_pos = car.lateral_at(x_off, h_cg), frames.lateral(fname)
        return b.rate(c_pos), b.rate(f_pos), f_pos - c_pos

    def _command(self, ctx: CapsuleContext, fname: str, direction: str, v_car, v_frame):
        if self.law == "open-loop":
            return ctx.builder.input(f"actuator_command_{direction}_{fname}")
        if self.law == "skyhook":
            return -self._param(ctx, f"skyhook_{direction}") * v_car
        return self._param(ctx, f"groundhook_{direction}") * v_frame

    def add_elements(self, ctx: CapsuleContext) -> None:
        """The actuator states, their forces along the secondary elongations and outputs."""
        b = ctx.builder
        omega_a = 2.0 * math.pi * self._param(ctx, "bandwidth")
        # the delay element exists when the set states a delay > 0 (it adds states)
        use_delay = "actuator.delay" in ctx.ps and float(ctx.ps["actuator.delay"]) > 0.0
        delay = self._param(ctx, "delay") if use_delay else None
        self.outputs = []
        for fname, x_off in ctx.frames:
            for direction in self._directions(ctx):
                v_car, v_frame, delta = self._velocities(ctx, fname, x_off, direction)
                cmd = self._command(ctx, fname, direction, v_car, v_frame)
                tag = f"{direction}_{fname}"
                if use_delay:
                    # Pade (1 - s T/2)/(1 + s T/2): w' = (2/T)(cmd - w), out = 2 w - cmd
                    w = b.extra_state(f"actuator_delay_{tag}")
                    b.set_extra_rhs(f"actuator_delay_{tag}", 2.0 / delay * (cmd - w))
                    cmd = 2.0 * w - cmd
                f = b.extra_state(f"actuator_force_{tag}")
                b.set_extra_rhs(f"actuator_force_{tag}", omega_a * (cmd - f))
                b.force_along(delta, f)          # pulls frame and car body together
                b.add_output(f"force_actuator_{tag}", f, "N")
                b.add_output(f"power_actuator_{tag}", -f * b.rate(delta), "W")
                self.outputs.append(tag)
