"""Secondary suspension: linear spring-dampers between each frame and the car body.

Per frame and side, at ``(x_f, +-b_s, -h_cg)`` on the car body
(``secondary.half_track``, ``vehicle.carbody_cg_height``; both zero in the
planar layouts) and at the frame's centre height on the frame:

* vertical ``delta = (z_f +- b_s phi_f) - (z_c - x_f theta +- b_s phi_c)``,
  ``f = k_sv delta + c_sv d delta/dt``;
* lateral ``delta = y_f - (y_c + x_f psi + h_cg phi_c)``,
  ``f = k_sl delta + c_sl d delta/dt``.

Longitudinal links (traction rods) in the secondary plane carry the car body's
longitudinal inertial force ``-m_c a(t)`` (input ``acceleration_longitudinal``
[m/s^2], from the speed profile) from its centre of gravity to the frames; the
force acts ``h = vehicle.carbody_cg_height`` above the links, so the car body
feels the pitch moment ``Q_theta = -m_c a h`` (nose up under acceleration),
which the secondary springs carry as a load transfer of ``m_c a h / (2 x_f)``
from the front to the rear frame.  The frames have no pitch: the moment of
their own inertial force is carried inside each rigid frame by its magnet
(whose force acts at the frame's centre), so it moves no coordinate.  In the
planar layouts ``h`` is the parameter set's value when it has one, else 0 (no
load transfer).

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
        self.add_longitudinal_inertia(ctx)

    def add_longitudinal_inertia(self, ctx: CapsuleContext) -> None:
        """The input ``acceleration_longitudinal`` a [m/s^2] and the car body's pitch
        moment ``-m_c a h`` [N m] it causes through the longitudinal links (see the
        module docstring); stores ``m_c a h theta`` [J] (a constant force's potential)."""
        b = ctx.builder
        a = b.input("acceleration_longitudinal")
        if "carbody_pitch" not in b.dof_names:
            return
        if ctx.has("roll"):
            h = self.h_cg
        elif "vehicle.carbody_cg_height" in ctx.ps:
            h = ctx.P("vehicle.carbody_cg_height")
        else:
            return
        theta = b.q_sym[b.dof_names.index("carbody_pitch")]
        moment = -ctx.P("vehicle.carbody_mass") * a * h
        b.direct_force("carbody_pitch", moment, potential=-moment * theta)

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
