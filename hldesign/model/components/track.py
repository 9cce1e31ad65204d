"""Guideway components: what the magnets run on (port ``"guideway"``).

A guideway component answers two questions for each magnet set, through
:meth:`RigidGuideway.track_vertical` and :meth:`RigidGuideway.track_lateral`:
where the track surface under the magnet is (its deflection [m], the
irregularity excluded), and what the set's static load does to it.

* :class:`RigidGuideway` - no deflection; the static load is carried by the
  ground (it cancels gravity and does nothing).
* :class:`FlexibleGuideway` - simply supported Euler-Bernoulli spans bending
  vertically (modal, sliding window; :mod:`hldesign.model.guideway`); each
  magnet set presses its static load on the spans.  Laterally rigid.

A guideway that also bends laterally is a new class whose ``track_lateral``
returns the lateral deflection; nothing else changes.
"""

from __future__ import annotations

import casadi as ca

from hldesign.model.components.base import CapsuleContext, Component, MagnetSet
from hldesign.model.guideway import add_beam_window, mean_deflection, midspan_factor

__all__ = ["RigidGuideway", "FlexibleGuideway"]


class RigidGuideway(Component):
    """A rigid, straight guideway: zero deflection everywhere."""

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Register as the ``"guideway"`` port (no coordinates)."""
        ctx.provide("guideway", self)

    def track_vertical(self, ctx: CapsuleContext, mset: MagnetSet, static_load):
        """Vertical deflection of the track under ``mset`` [m], positive up: zero.

        Parameters
        ----------
        ctx : CapsuleContext
        mset : MagnetSet
        static_load : casadi.SX
            The set's static load [N] (carried by the ground here).
        """
        return ca.SX(0)

    def track_lateral(self, ctx: CapsuleContext, mset: MagnetSet):
        """Lateral deflection of the track beside ``mset`` [m], positive left: zero."""
        return ca.SX(0)


class FlexibleGuideway(RigidGuideway):
    """Flexible spans (vertical bending, ``modes_per_span`` modes) under the frames.

    Needs the ``[guideway]`` parameter section.  Outputs
    ``deflection_midspan_slot<s>`` [m] (positive up) of every window slot.

    Parameters
    ----------
    modes_per_span : int
        Bending modes per span.
    """

    def __init__(self, modes_per_span: int):
        self.modes_per_span = modes_per_span
        self.slot_q = []
        self.shapes = {}

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare the window's shape-function inputs and modal coordinates."""
        ctx.provide("guideway", self)
        x_f, l_m = ctx.frame_half_spacing, ctx.magnet_length
        ctx.beam, self.slot_q, self.shapes = add_beam_window(
            ctx.builder, ctx.P, ctx.ps, n_modes=self.modes_per_span,
            groups=[f for f, _ in ctx.frames], extent=2.0 * x_f + l_m,
            rear_extent=x_f + 0.5 * l_m)
        ctx.load_points = [(fname, x_off, l_m) for fname, x_off in ctx.frames]

    def track_vertical(self, ctx: CapsuleContext, mset: MagnetSet, static_load):
        """Mean span deflection under ``mset`` [m]; its ``static_load`` [N] loads the span."""
        w_bar = mean_deflection(self.slot_q, self.shapes, mset.frame)
        ctx.builder.constant_force(w_bar, static_load)
        return w_bar

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Mid-span deflection of every slot [m]."""
        for s, row in enumerate(self.slot_q):
            mid = sum(midspan_factor(k + 1) * q for k, q in enumerate(row))
            ctx.builder.add_output(f"deflection_midspan_slot{s}", mid, "m")
