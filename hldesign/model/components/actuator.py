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

**Sampled control** (``sampled=True``; the rig, whose controller runs at its tick,
:mod:`hldesign.model.rig_loop`): the actuator's command is the model input
``actuator_command_<dir>_<frame>`` [N], and the model outputs what the law
measures, ``velocity_carbody_<dir>_<frame>`` and ``velocity_frame_<dir>_<frame>``
[m/s]; :meth:`SecondaryActuators.controller_part` is the law itself as a component
of the controller model (inputs named as those outputs, outputs named as the
command inputs), evaluated once per tick with its measurements held.  The same
:meth:`SecondaryActuators.law_command` makes the command in both modes.

**Voice coils.**  When the set gives ``actuator.force_constant`` K [N/A] and the
number of coils per frame in the direction (``actuator.coils_vertical`` /
``_lateral``, n), the current of each coil is ``f / (n K)`` [A]: output
``current_actuator_<dir>_<frame>`` (and ``current_command_<dir>_<frame>`` of the
sampled law); ``actuator.current_limit`` [A] is data for the reports.

The gains are model parameters like any other: the tuning can vary them beside
the passive stiffness and damping.  Outputs per actuator:
``force_actuator_<dir>_<frame>`` [N] and ``power_actuator_<dir>_<frame>`` [W],
the mechanical power the actuator delivers to the suspension,
``-f d(delta)/dt`` (negative: it absorbs energy, as a damper does), and
``stroke_actuator_<dir>_<frame>`` [m], the secondary elongation (frame - car body)
the actuator spans.

**LQG** (``law="lqg"``, ``controller=`` an :class:`~hldesign.linear.lqg.LQGDesign`):
the controller's states are model states
(:class:`~hldesign.model.components.controllers.LQGController`); it reads the
car-body accelerations above the frames and the strokes.
"""

from __future__ import annotations

import math

from hldesign.errors import ParameterError
from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["SecondaryActuators", "ActuatorLaw", "CONTROL_LAWS", "ACTUATOR_DEFAULTS",
           "coil_count"]

#: Control laws of :class:`SecondaryActuators`.
CONTROL_LAWS = ("skyhook", "groundhook", "open-loop", "lqg")

#: Values used when the parameter set has no ``[actuator]`` section: field -> (value, why).
ACTUATOR_DEFAULTS = {
    "bandwidth": (20.0, "voice-coil / linear-motor actuator with a current loop: "
                        "first-order corner ~20 Hz (seed 001 rig: 20 Hz platform bandwidth)"),
}


class SecondaryActuators(Component):
    """Force actuators in parallel with the secondary suspension (see the module notes).

    Parameters
    ----------
    law : {"skyhook", "groundhook", "open-loop", "lqg"}
        What commands the actuators.  ``"lqg"`` needs ``controller``.
    directions : sequence of {"vertical", "lateral"}, optional
        Actuated directions (default: those of the layout).
    sampled : bool
        The law runs in a sampled controller (:meth:`controller_part`); the model
        takes the command as an input and outputs the law's measurements.
    controller : LQGDesign, optional
        The design of law ``"lqg"`` (:func:`hldesign.linear.lqg.design_lqg`), run by
        :class:`~hldesign.model.components.controllers.LQGController`.
    """

    def __init__(self, law: str = "skyhook", directions=None, sampled: bool = False,
                 controller=None):
        if law not in CONTROL_LAWS:
            raise ParameterError(f"active = {law!r}: use one of {', '.join(CONTROL_LAWS)}")
        if sampled and law == "open-loop":
            raise ParameterError("active = 'open-loop' has no law to sample: use "
                                 "sampled=False (the command is an input)")
        if law == "lqg" and sampled:
            raise ParameterError("active = 'lqg' is not yet sampled in the model: use "
                                 "LQGDesign.discrete() for the sampled controller")
        if law == "lqg" and controller is None:
            raise ParameterError("active = 'lqg' needs controller= (an LQGDesign from "
                                 "hldesign.linear.lqg.design_lqg)")
        self.law = law
        self.sampled = bool(sampled)
        self.controller = None
        if law == "lqg":
            from hldesign.model.components.controllers import LQGController

            self.controller = LQGController(controller)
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

    def law_command(self, ctx: CapsuleContext, direction: str, v_car, v_frame):
        """Command [N] of the skyhook or groundhook law from the measured velocities [m/s].

        ``-c_sky v_car`` (skyhook) or ``+c_gh v_frame`` (groundhook), the gain
        [N s/m] of ``direction`` a parameter of ``ctx``.
        """
        if self.law == "skyhook":
            return -self._param(ctx, f"skyhook_{direction}") * v_car
        return self._param(ctx, f"groundhook_{direction}") * v_frame

    def _command(self, ctx: CapsuleContext, fname: str, direction: str, v_car, v_frame):
        tag = f"{direction}_{fname}"
        if self.controller is not None:
            return self.controller.command(ctx, tag)
        if self.law == "open-loop" or self.sampled:
            if self.sampled:
                ctx.builder.add_output(f"velocity_carbody_{tag}", v_car, "m/s")
                ctx.builder.add_output(f"velocity_frame_{tag}", v_frame, "m/s")
            return ctx.builder.input(f"actuator_command_{tag}")
        return self.law_command(ctx, direction, v_car, v_frame)

    def controller_part(self):
        """The sampled law as a controller component (:class:`ActuatorLaw`), or ``None``.

        ``None`` unless ``sampled=True``: a continuous law is part of the model.
        """
        return ActuatorLaw(self) if self.sampled else None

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
                b.add_output(f"stroke_actuator_{tag}", delta, "m")
                b.add_output(f"power_actuator_{tag}", -f * b.rate(delta), "W")
                per_amp = _amps_per_newton(ctx, self, direction)
                if per_amp is not None:
                    b.add_output(f"current_actuator_{tag}", f * per_amp, "A")
                self.outputs.append(tag)

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """The controller's state equations, which read accelerations (law ``"lqg"``)."""
        if self.controller is not None:
            self.controller.add_outputs(ctx, acc)


def coil_count(ps, direction: str):
    """Voice coils per frame acting in ``direction`` (``actuator.coils_<direction>``), or None."""
    key = f"actuator.coils_{direction}"
    return int(round(float(ps[key]))) if key in ps else None


def _amps_per_newton(ctx: CapsuleContext, acts: SecondaryActuators, direction: str):
    """``1 / (n K)`` [A/N] of the voice coils in ``direction``, or None without coil data."""
    n = coil_count(ctx.ps, direction)
    if n is None or "actuator.force_constant" not in ctx.ps:
        return None
    return 1.0 / (n * acts._param(ctx, "force_constant"))


class ActuatorLaw(Component):
    """The law of sampled :class:`SecondaryActuators`, a component of a controller model.

    Per actuated frame and direction (tag ``<dir>_<frame>``): inputs
    ``velocity_carbody_<tag>`` and ``velocity_frame_<tag>`` [m/s] (the measured
    velocities, fed from the plant's outputs of the same names), outputs
    ``actuator_command_<tag>`` [N] (driving the plant's input of that name) and,
    with voice-coil data, ``current_command_<tag>`` [A] per coil.  No states.
    """

    def __init__(self, actuators: SecondaryActuators):
        self.actuators = actuators

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare the measurement inputs and the command outputs."""
        b, acts = ctx.builder, self.actuators
        for fname, _ in ctx.frames:
            for direction in acts._directions(ctx):
                tag = f"{direction}_{fname}"
                v_car = b.input(f"velocity_carbody_{tag}")
                v_frame = b.input(f"velocity_frame_{tag}")
                cmd = acts.law_command(ctx, direction, v_car, v_frame)
                b.add_output(f"actuator_command_{tag}", cmd, "N")
                per_amp = _amps_per_newton(ctx, acts, direction)
                if per_amp is not None:
                    b.add_output(f"current_command_{tag}", cmd * per_amp, "A")
