"""Friction in the secondary units: a smooth Coulomb element in parallel with each spring.

Per frame, along the secondary unit's elongation ``delta`` (frame point minus
car-body point above it, as in :mod:`~hldesign.model.components.secondary`;
planar layouts), the force

    f = F_c tanh(delta' / v_s)

with level ``F_c = secondary_friction`` [N] and velocity scale
``v_s = secondary_friction_velocity`` [m/s] (the rig generator's law,
:mod:`hldesign.rig.generator`).  It dissipates: the model then has no energy
output.  For ``|delta'| << v_s`` it is a viscous damper ``F_c / v_s`` [N s/m].
"""

from __future__ import annotations

import casadi as ca

from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["SecondaryFriction"]


class SecondaryFriction(Component):
    """Smooth Coulomb friction in parallel with every secondary unit (planar layouts).

    Uses the ports ``"carbody"`` and ``"frames"``.  Outputs ``force_friction_<frame>`` [N]
    (the force on the frame toward the car body).
    """

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare the two parameters and one friction element per frame."""
        b, car, frames = ctx.builder, ctx.port("carbody"), ctx.port("frames")
        level, scale = ctx.P("secondary_friction"), ctx.P("secondary_friction_velocity")
        for fname, x_off in ctx.frames:
            if ctx.has("vertical"):
                d = frames.vertical_at(fname, 0.0) - car.vertical_at(x_off, 0.0)
            else:
                d = frames.lateral(fname) - car.lateral_at(x_off, 0.0)
            f = level * ca.tanh(b.rate(d) / scale)
            b.force_along(d, f)
            b.add_output(f"force_friction_{fname}", -f, "N")
