"""Guideway components: what the magnets run on (port ``"guideway"``).

A guideway component answers two questions for each magnet set, through
:meth:`RigidGuideway.track_vertical` and :meth:`RigidGuideway.track_lateral`:
where the track surface under the magnet is (its deflection [m], the
irregularity excluded), and what the set's static load does to it.

* :class:`RigidGuideway` - no deflection; the static load is carried by the
  ground (it cancels gravity and does nothing).
* :class:`FlexibleGuideway` - simply supported Euler-Bernoulli spans bending
  vertically and (optionally) laterally, and twisting (St Venant, fork
  supports) about their shear centre (modal, sliding window;
  :mod:`hldesign.model.guideway`); each magnet set presses its static load on
  the spans.
"""

from __future__ import annotations

import casadi as ca

from hldesign.model.components.base import CapsuleContext, Component, MagnetSet
from hldesign.model.guideway import (
    add_beam_families,
    add_deck_acceleration_outputs,
    bearing_mean_dofs,
    mean_deflection,
    midspan_deflection,
)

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
    """Flexible spans under the frames: vertical bending, and lateral bending and torsion.

    Needs the ``[guideway]`` parameter section; lateral bending and torsion also
    its transverse fields (``lateral_second_moment_of_area``, ``shear_modulus``,
    ``torsion_constant``, ``torsional_inertia``, ``guidance_height``).  The mode
    families follow the layout's motions: vertical bending with vertical motion,
    lateral bending with lateral motion, torsion with roll (the 3-D layout), the
    transverse ones only when ``transverse_modes > 0``.  All families use the same
    shape-function inputs (the mode shapes ``sin(k pi x / L)`` are the same).

    Kinematics (small rotations, shear centre at height 0, y left, z up): the
    track under a levitation magnet at ``y = +-b`` (``magnets.half_track``) is at
    ``w_bar +- b theta_bar``; the guidance-rail line at height ``h_g``
    (``guideway.guidance_height``) is displaced laterally by ``v_bar - h_g theta_bar``
    (bars: means over the magnet).  The element forces along these expressions load
    the modes with the forces and their moments about the shear centre.

    With ``guideway.bearing_stiffness`` / ``bearing_damping`` in the parameter set the
    spans rest on elastic vertical bearings (two per span; see
    :mod:`hldesign.model.guideway`), with ``guideway.lateral_bearing_stiffness`` /
    ``lateral_bearing_damping`` on elastic lateral ones (lateral bending; the guidance-rail
    line then also moves with the bearings); without them they are simply supported.

    Outputs ``deflection_midspan_slot<s>`` [m] (positive up) of every window slot,
    and with transverse modes ``deflection_lateral_midspan_slot<s>`` [m] (shear
    centre, positive left) and ``twist_midspan_slot<s>`` [rad] (about x, positive
    left side up); ``acceleration_midspan_slot<s>`` and (lateral modes)
    ``acceleration_lateral_midspan_slot<s>`` [m/s^2]: the mid-span deck acceleration.

    Parameters
    ----------
    modes_per_span : int
        Vertical bending modes per span.
    transverse_modes : int, optional
        Lateral bending and torsion modes per span each (0: laterally rigid spans,
        the model before lateral flexibility; ``None``: ``modes_per_span`` when the
        parameter set has the transverse fields, else 0).
    """

    def __init__(self, modes_per_span: int, transverse_modes: int | None = 0):
        self.modes_per_span = modes_per_span
        self.transverse_modes = transverse_modes
        self.slot_q = []
        self.family_q = {}
        self.shapes = {}

    def families(self, ctx: CapsuleContext) -> list:
        """``[(family, modes per span), ...]`` of this layout, in state order."""
        from hldesign.model.capsule import resolve_transverse_modes

        n_t = resolve_transverse_modes(ctx.ps, "flexible", self.modes_per_span,
                                       self.transverse_modes)
        fams = []
        if ctx.has("vertical"):
            fams.append(("vertical", self.modes_per_span))
        if n_t > 0:
            if ctx.has("lateral"):
                fams.append(("lateral", n_t))
            if ctx.has("roll"):
                fams.append(("torsion", n_t))
        return fams

    def add_coordinates(self, ctx: CapsuleContext) -> None:
        """Declare the window's shape-function inputs and modal coordinates."""
        ctx.provide("guideway", self)
        x_f, l_m = ctx.frame_half_spacing, ctx.magnet_length
        ctx.beam, self.family_q, self.shapes = add_beam_families(
            ctx.builder, ctx.P, ctx.ps, self.families(ctx),
            groups=[f for f, _ in ctx.frames], extent=2.0 * x_f + l_m,
            rear_extent=x_f + 0.5 * l_m)
        self.slot_q = self.family_q.get("vertical", [])
        ctx.load_points = [(fname, x_off, l_m) for fname, x_off in ctx.frames]

    def _mean(self, family: str, mset: MagnetSet):
        rows = self.family_q.get(family)
        supports = self.shapes.get("supports", {}).get(family)
        return mean_deflection(rows, self.shapes, mset.frame, supports) if rows else None

    def track_vertical(self, ctx: CapsuleContext, mset: MagnetSet, static_load):
        """Mean track height under ``mset`` [m], ``w_bar +- b theta_bar``; its
        ``static_load`` [N] loads the span there."""
        z = self._mean("vertical", mset)
        twist = self._mean("torsion", mset)
        if twist is not None and mset.sign:
            z = z + mset.sign * ctx.P("magnets.half_track") * twist
        ctx.builder.constant_force(z, static_load)
        return z

    def track_lateral(self, ctx: CapsuleContext, mset: MagnetSet):
        """Mean lateral displacement of the guidance-rail line beside ``mset`` [m],
        ``v_bar - h_g theta_bar`` (positive left; zero on laterally rigid spans)."""
        y = self._mean("lateral", mset)
        if y is None:
            return ca.SX(0)
        twist = self._mean("torsion", mset)
        if twist is not None:
            y = y - ctx.P("guideway.guidance_height") * twist
        return y

    def add_outputs(self, ctx: CapsuleContext, acc) -> None:
        """Mid-span deflection [m] (and lateral deflection [m], twist [rad]) of every slot,
        and the mid-span deck acceleration [m/s^2] (vertical, lateral)."""
        names = {"vertical": ("deflection_midspan_slot", "m"),
                 "lateral": ("deflection_lateral_midspan_slot", "m"),
                 "torsion": ("twist_midspan_slot", "rad")}
        supports = self.shapes.get("supports", {})
        for fam, rows in self.family_q.items():
            prefix, unit = names[fam]
            for s, row in enumerate(rows):
                sup = supports[fam][s] if fam in supports else None
                ctx.builder.add_output(f"{prefix}{s}", midspan_deflection(row, sup), unit)
        add_deck_acceleration_outputs(ctx.builder, self.family_q, acc,
                                      bearing_dofs=bearing_mean_dofs(supports))
