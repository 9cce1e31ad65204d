"""Secondary suspension: linear spring-dampers between each frame and the car body.

Per frame and side, at ``(x_f, +-b_s, -h_cg)`` on the car body
(``secondary.half_track``, ``vehicle.carbody_cg_height``; both zero in the
planar layouts) and at the frame's centre height on the frame:

* vertical ``delta = (z_f +- b_s phi_f) - (z_c - x_f theta +- b_s phi_c)``,
  ``f = k_sv delta + c_sv d delta/dt``;
* lateral ``delta = y_f - (y_c + x_f psi + h_cg phi_c)``,
  ``f = k_sl delta + c_sl d delta/dt``.

Per-frame values of ``secondary.*`` are split equally between the sides.
Another secondary (e.g. an air spring) is another component using the same
ports, ``"carbody"`` and ``"frames"``.
"""

from __future__ import annotations

from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["Secondary"]


class Secondary(Component):
    """Linear secondary suspension.

    Outputs ``force_secondary_vertical_<frame>`` / ``force_secondary_lateral_<frame>``
    [N], the force on each frame toward the car body (what the rig's load cell
    measures), summed over the sides.
    """

    def declare(self, ctx: CapsuleContext) -> None:
        """Declare the parameters: CG height [m], half-track [m] (with roll), then the
        per-side stiffness [N/m] and damping [N s/m], vertical and lateral."""
        P, n = ctx.P, ctx.n_sides
        roll = ctx.has("roll")
        self.h_cg = P("vehicle.carbody_cg_height") if roll else 0.0
        self.b_s = P("secondary.half_track") if roll else 0.0
        if ctx.has("vertical"):
            self.ksv = P("secondary.vertical_stiffness") / n
            self.csv = P("secondary.vertical_damping") / n
        if ctx.has("lateral"):
            self.ksl = P("secondary.lateral_stiffness") / n
            self.csl = P("secondary.lateral_damping") / n

    def vertical_elongation(self, ctx: CapsuleContext, frame: str, x_off, y):
        """Vertical elongation [m] of the spring at ``x_off`` [m] ahead, ``y`` [m] left."""
        car = ctx.port("carbody").vertical_at(x_off, y)
        return ctx.port("frames").vertical_at(frame, y) - car

    def lateral_elongation(self, ctx: CapsuleContext, frame: str, x_off):
        """Lateral elongation [m] of the spring at ``x_off`` [m] ahead of the car-body centre."""
        car = ctx.port("carbody").lateral_at(x_off, self.h_cg)
        return ctx.port("frames").lateral(frame) - car

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare the parameters and the springs, frame by frame and side by side."""
        self.declare(ctx)
        b = ctx.builder
        for fname, x_off in ctx.frames:
            fz = fy = 0
            for _side, sign in ctx.sides:
                if ctx.has("vertical"):
                    d = self.vertical_elongation(ctx, fname, x_off, sign * self.b_s)
                    f, _ = b.spring_damper(d, self.ksv, self.csv)
                    fz = fz - f
                if ctx.has("lateral"):
                    d = self.lateral_elongation(ctx, fname, x_off)
                    f, _ = b.spring_damper(d, self.ksl, self.csl)
                    fy = fy - f
            if ctx.has("vertical"):
                b.add_output(f"force_secondary_vertical_{fname}", fz, "N")
            if ctx.has("lateral"):
                b.add_output(f"force_secondary_lateral_{fname}", fy, "N")
