"""Components of the reduced-scale hardware-in-the-loop rig (seed 001, KRRI 1/10).

The rig's physical part is the capsule's car body (:class:`~.bodies.CarBody`) on
the capsule's secondary units (:class:`~.secondary.Secondary`); what differs from
the capsule is below the secondary units and in the sensors:

* :class:`Platforms` - each secondary unit stands on a Stewart platform that
  follows its commanded displacement as a second-order servo,
  ``zp'' = omega^2 (u - zp) - 2 zeta omega zp'`` (``platform_omega`` [rad/s],
  ``platform_zeta`` [-]); the platform is position controlled, so the forces of
  the suspension do not move it.  It plays the capsule frames' port
  ``"frames"``, so any suspension component between ``"carbody"`` and
  ``"frames"`` stands on the platforms unchanged.
* :class:`RigSensors` - the log channels of ``docs/rig-log-format.md``:
  platform displacements ``zb1, zb2`` [m], load-cell forces ``F1, F2`` [N]
  (``loadcell_gain`` times the force every element exerts on the platform,
  positive towards the car body) and the car-body acceleration ``ac`` [m/s^2].
* :class:`VirtualBogies` - the bogie equation the platform controller integrates
  (seed 001 eq. 3), ``m_bogie zv'' = F_meas - k_primary (zv - zg)``, as a model of
  its own: it is advanced once per controller tick
  (:mod:`hldesign.model.rig_loop`), not with the continuous plant.

Frame names ``"front"`` (unit 1, log suffix ``1``) and ``"rear"`` (unit 2).
"""

from __future__ import annotations

from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["Platforms", "RigSensors", "VirtualBogies", "UNIT_CHANNEL"]

#: Log-channel suffix of each secondary unit (spec: 1 front, 2 rear).
UNIT_CHANNEL = {"front": "1", "rear": "2"}


def _direction(ctx: CapsuleContext) -> str:
    return "vertical" if ctx.has("vertical") else "lateral"


class Platforms(Component):
    """Position-controlled platforms under the secondary units (port ``"frames"``).

    Per frame f: extra states ``platform_f`` [m] and ``platform_f_rate`` [m/s],
    input ``platform_command_f`` [m], output ``disp_platform_f`` [m].
    """

    def __init__(self):
        self.z = {}

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Register as the ``"frames"`` port (the platforms have no mass coordinates)."""
        ctx.provide("frames", self)

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare the command inputs and the servo states of every platform."""
        b = ctx.builder
        w, zeta = ctx.P("platform_omega"), ctx.P("platform_zeta")
        for fname, _ in ctx.frames:
            u = b.input(f"platform_command_{fname}")
            z = b.extra_state(f"platform_{fname}")
            v = b.extra_state(f"platform_{fname}_rate")
            b.set_extra_rhs(f"platform_{fname}", v)
            b.set_extra_rhs(f"platform_{fname}_rate", w * w * (u - z) - 2 * zeta * w * v)
            self.z[fname] = z
            b.add_output(f"disp_platform_{fname}", z, "m")

    def _require(self, frame: str):
        if frame not in self.z:  # a suspension asked before the platforms declared
            raise ValueError("Platforms must come before the suspension components")
        return self.z[frame]

    def vertical_at(self, frame: str, y):
        """Vertical displacement [m] of the top plate of ``frame``'s platform (rigid plate)."""
        return self._require(frame)

    def lateral(self, frame: str):
        """Lateral displacement [m] of the top plate of ``frame``'s platform."""
        return self._require(frame)

    def displacement(self, frame: str):
        """The platform's displacement in the rig's direction [m] (a CasADi symbol)."""
        return self._require(frame)


class RigSensors(Component):
    """The log channels ``zb1, zb2`` [m], ``F1, F2`` [N], ``ac`` [m/s^2] (noise free).

    ``F`` is ``loadcell_gain`` [-] times the force of *all* elements on the
    platform (:meth:`~hldesign.model.system.SystemBuilder.force_on`), so an
    element added between car body and platform (an actuator, friction) is
    measured without change here.
    """

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Declare the five channels."""
        b = ctx.builder
        platforms = ctx.port("frames")
        gain = ctx.P("loadcell_gain")
        d = _direction(ctx)
        for fname, _ in ctx.frames:
            i = UNIT_CHANNEL[fname]
            z = platforms.displacement(fname)
            b.add_output(f"zb{i}", z, "m")
            b.add_output(f"F{i}", gain * b.force_on(z), "N")
        b.add_output("ac", acc(f"carbody_{d}"), "m/s^2")


class VirtualBogies(Component):
    """The virtual bogies of the platform controller (seed 001 eq. 3).

    Per frame f: coordinate ``bogie_f`` [m] of mass ``m_bogie`` [kg] on the
    spring ``k_primary`` [N/m] to the irregularity input ``irr_<direction>_f``
    [m], driven by the measured load-cell force input ``force_measured_f`` [N];
    output ``platform_command_f`` [m] (the bogie displacement, which drives the
    plant input of that name).
    """

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare the bogie coordinates."""
        m = ctx.P("m_bogie")
        self.q = {f: ctx.builder.dof(f"bogie_{f}", m)[0] for f, _ in ctx.frames}

    def add_elements(self, ctx: CapsuleContext) -> None:
        """The irregularity and force inputs, the primary springs and the measured forces."""
        b = ctx.builder
        k = ctx.P("k_primary")
        d = _direction(ctx)
        for fname, _ in ctx.frames:
            zg = b.input(f"irr_{d}_{fname}")
            delta = self.q[fname] - zg
            b.force_along(delta, k * delta, potential=0.5 * k * delta**2)
        for fname, _ in ctx.frames:
            b.direct_force(f"bogie_{fname}", b.input(f"force_measured_{fname}"))
            b.add_output(f"platform_command_{fname}", self.q[fname], "m")
