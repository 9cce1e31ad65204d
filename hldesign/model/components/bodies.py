"""Rigid bodies: the car body and the magnet frames.

Both are rigid bodies with small rotations whose coordinates depend on the
layout's motions (see :data:`~hldesign.model.components.base.MOTIONS`):

* car body: ``carbody_vertical`` z_c [m] and ``carbody_pitch`` theta [rad]
  (vertical), ``carbody_lateral`` y_c [m] and ``carbody_yaw`` psi [rad]
  (lateral), ``carbody_roll`` phi_c [rad] (roll);
* each frame f: ``frame_vertical_f`` [m], ``frame_lateral_f`` [m],
  ``frame_roll_f`` [rad]; a frame has no pitch or yaw.

A point of the car body at ``(x, y, -h)`` from its centre of gravity moves by
``z_c - x theta + y phi_c`` vertically and ``y_c + x psi + h phi_c`` laterally;
a point of a frame at lateral offset ``y`` by ``z_f + y phi_f``.
"""

from __future__ import annotations

from hldesign.model.components.base import CapsuleContext, Component

__all__ = ["CarBody", "Frames"]

#: (key, coordinate name, inertia parameter, motion, unit) of the car body, in order.
CARBODY_COORDINATES = (
    ("z", "carbody_vertical", "vehicle.carbody_mass", "vertical", "m"),
    ("theta", "carbody_pitch", "vehicle.carbody_pitch_inertia", "vertical", "rad"),
    ("y", "carbody_lateral", "vehicle.carbody_mass", "lateral", "m"),
    ("psi", "carbody_yaw", "vehicle.carbody_yaw_inertia", "lateral", "rad"),
    ("phi", "carbody_roll", "vehicle.carbody_roll_inertia", "roll", "rad"),
)

#: (key, coordinate kind, inertia parameter, motion, unit) of each frame, in order.
FRAME_COORDINATES = (
    ("z", "vertical", "vehicle.frame_mass", "vertical", "m"),
    ("y", "lateral", "vehicle.frame_mass", "lateral", "m"),
    ("phi", "roll", "vehicle.frame_roll_inertia", "roll", "rad"),
)


def _disp_and_acc(ctx: CapsuleContext, acc, dof: str, unit: str) -> None:
    b = ctx.builder
    b.add_output(f"disp_{dof}", b.q_sym[b.dof_names.index(dof)], unit)
    b.add_output(f"acc_{dof}", acc(dof), f"{unit}/s^2")


class CarBody(Component):
    """The car body (port ``"carbody"``): mass ``vehicle.carbody_mass`` [kg], inertias [kg m^2].

    Outputs ``disp_<coordinate>`` [m or rad], ``acc_<coordinate>`` [m/s^2 or
    rad/s^2] and the accelerations above each frame,
    ``acc_carbody_vertical_<frame>`` / ``acc_carbody_lateral_<frame>`` [m/s^2].
    """

    def __init__(self):
        self.q = {}

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare the coordinates of the layout's motions."""
        for key, name, inertia, motion, _ in CARBODY_COORDINATES:
            if ctx.has(motion):
                self.q[key] = ctx.builder.dof(name, ctx.P(inertia))[0]
        ctx.provide("carbody", self)

    def vertical_at(self, x, y):
        """Vertical displacement [m] of the car-body point ``x`` [m] ahead, ``y`` [m] left."""
        z = self.q["z"] - x * self.q["theta"]
        if "phi" in self.q:
            z = z + y * self.q["phi"]
        return z

    def lateral_at(self, x, depth):
        """Lateral displacement [m] of the point ``x`` [m] ahead, ``depth`` [m] below the CG."""
        y = self.q["y"] + x * self.q["psi"]
        if "phi" in self.q:
            y = y + depth * self.q["phi"]
        return y

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Displacements and accelerations of the coordinates and above each frame."""
        for _, name, _, motion, unit in CARBODY_COORDINATES:
            if ctx.has(motion):
                _disp_and_acc(ctx, acc, name, unit)
        for fname, x_off in ctx.frames:
            if ctx.has("vertical"):
                ctx.builder.add_output(f"acc_carbody_vertical_{fname}",
                                       acc("carbody_vertical") - x_off * acc("carbody_pitch"),
                                       "m/s^2")
            if ctx.has("lateral"):
                ctx.builder.add_output(f"acc_carbody_lateral_{fname}",
                                       acc("carbody_lateral") + x_off * acc("carbody_yaw"),
                                       "m/s^2")


class Frames(Component):
    """The magnet frames (port ``"frames"``): mass ``vehicle.frame_mass`` [kg] each.

    Outputs ``disp_frame_<kind>_<frame>`` [m or rad] and ``acc_...`` [m/s^2 or rad/s^2].
    """

    def __init__(self):
        self.q = {}

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare each frame's coordinates, frame by frame."""
        for fname, _ in ctx.frames:
            row = {}
            for key, kind, inertia, motion, _ in FRAME_COORDINATES:
                if ctx.has(motion):
                    row[key] = ctx.builder.dof(f"frame_{kind}_{fname}", ctx.P(inertia))[0]
            self.q[fname] = row
        ctx.provide("frames", self)

    def vertical_at(self, frame: str, y):
        """Vertical displacement [m] of the point ``y`` [m] left of the centre of ``frame``."""
        row = self.q[frame]
        if "phi" in row:
            return row["z"] + y * row["phi"]
        return row["z"]

    def lateral(self, frame: str):
        """Lateral displacement [m] of ``frame``."""
        return self.q[frame]["y"]

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Displacements and accelerations of every frame coordinate."""
        for fname, _ in ctx.frames:
            for _, kind, _, motion, unit in FRAME_COORDINATES:
                if ctx.has(motion):
                    _disp_and_acc(ctx, acc, f"frame_{kind}_{fname}", unit)
