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
from hldesign.model.transverse import resolve_transverse_modes

__all__ = ["RigidGuideway", "FlexibleGuideway"]



class RigidGuideway(Component):
    """A rigid, straight guideway: zero deflection everywhere."""

    #: Whether the guideway takes the magnet forces on its modes itself, summed per frame
    #: (:meth:`load`, :meth:`apply_loads`), instead of through each set's gap.
    assembles_loads = False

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

    def track_rate(self, ctx: CapsuleContext, mset: MagnetSet, direction: str):
        """Rate [m/s] of :meth:`track_vertical` / :meth:`track_lateral` (``direction``
        ``"vertical"`` / ``"lateral"``) when :attr:`assembles_loads`: zero here."""
        return ca.SX(0)

    def load(self, ctx: CapsuleContext, mset: MagnetSet, direction: str, force) -> None:
        """Take ``force`` [N] along the track of ``mset`` (with :attr:`assembles_loads`):
        the generalised force ``-force d track / dq`` on the guideway's coordinates,
        ``track`` the expression :meth:`track_vertical` / :meth:`track_lateral` returned.
        Nothing here (rigid)."""

    def apply_loads(self, ctx: CapsuleContext) -> None:
        """Add the loads taken by :meth:`load` to the model (after every magnet set)."""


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
        self._frame_means = {}  # (family, frame) -> (mean, rate), with assembles_loads
        self._loads = {}        # (frame, family) -> forces along that mean [N]
        self._potentials = {}   # frame -> energies of its static loads [J]

    def families(self, ctx: CapsuleContext) -> list:
        """``[(family, modes per span), ...]`` of this layout, in state order."""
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

    @property
    def assembles_loads(self) -> bool:
        """Whether the magnet forces reach the span modes summed per frame (the 3-D guideway).

        With lateral bending or torsion modes every magnet set's track is a combination
        of its frame's means ``w_bar``, ``v_bar``, ``theta_bar`` (:meth:`_terms`); these
        means and their rates are built once per frame, and the forces of the frame's
        sets are summed along each mean (:meth:`load`, :meth:`apply_loads`) instead of
        being applied mode by mode through each set's gap.  Same equations, fewer
        operations; the rounding differs from the per-set assembly, which the
        vertical-only guideway keeps (its results stay bit for bit those before).
        """
        return any(f in self.family_q for f in ("lateral", "torsion"))

    def _mean(self, family: str, mset: MagnetSet):
        """Mean deflection of ``family`` under ``mset``'s frame, a new expression (or None)."""
        rows = self.family_q.get(family)
        supports = self.shapes.get("supports", {}).get(family)
        return mean_deflection(rows, self.shapes, mset.frame, supports) if rows else None

    def _frame_mean(self, ctx: CapsuleContext, family: str, frame: str):
        """``(mean, rate)`` of ``family`` under ``frame``'s magnets [m or rad, per s], built
        once per frame (``(None, None)`` without that family)."""
        key = (family, frame)
        if key not in self._frame_means:
            rows = self.family_q.get(family)
            supports = self.shapes.get("supports", {}).get(family)
            mean = mean_deflection(rows, self.shapes, frame, supports) if rows else None
            self._frame_means[key] = ((mean, ctx.builder.rate(mean)) if mean is not None
                                      else (None, None))
        return self._frame_means[key]

    def _terms(self, ctx: CapsuleContext, mset: MagnetSet, direction: str) -> list:
        """``[(family, coefficient or None for 1)]``: the track of ``mset`` as a combination
        of its frame's means, ``w_bar + sign b theta_bar`` (vertical) or
        ``v_bar - h_g theta_bar`` (lateral)."""
        fams = self.family_q
        if direction == "vertical":
            terms = [("vertical", None)] if "vertical" in fams else []
            if "torsion" in fams and mset.sign:
                terms.append(("torsion", mset.sign * ctx.P("magnets.half_track")))
        else:
            terms = [("lateral", None)] if "lateral" in fams else []
            if terms and "torsion" in fams:
                terms.append(("torsion", -ctx.P("guideway.guidance_height")))
        return terms

    def _combine(self, ctx: CapsuleContext, mset: MagnetSet, direction: str, which: int):
        """The track (``which`` 0) or its rate (1) of ``mset`` from its frame's means."""
        out = None
        for fam, coef in self._terms(ctx, mset, direction):
            part = self._frame_mean(ctx, fam, mset.frame)[which]
            part = part if coef is None else coef * part
            out = part if out is None else out + part
        return ca.SX(0) if out is None else out

    def track_vertical(self, ctx: CapsuleContext, mset: MagnetSet, static_load):
        """Mean track height under ``mset`` [m], ``w_bar +- b theta_bar``; its
        ``static_load`` [N] loads the span there."""
        if self.assembles_loads:
            z = self._combine(ctx, mset, "vertical", 0)
            self.load(ctx, mset, "vertical", static_load)
            self._potentials.setdefault(mset.frame, []).append(static_load * z)
            return z
        z = self._mean("vertical", mset)
        twist = self._mean("torsion", mset)
        if twist is not None and mset.sign:
            z = z + mset.sign * ctx.P("magnets.half_track") * twist
        ctx.builder.constant_force(z, static_load)
        return z

    def track_lateral(self, ctx: CapsuleContext, mset: MagnetSet):
        """Mean lateral displacement of the guidance-rail line beside ``mset`` [m],
        ``v_bar - h_g theta_bar`` (positive left; zero on laterally rigid spans)."""
        if self.assembles_loads:
            return self._combine(ctx, mset, "lateral", 0)
        y = self._mean("lateral", mset)
        if y is None:
            return ca.SX(0)
        twist = self._mean("torsion", mset)
        if twist is not None:
            y = y - ctx.P("guideway.guidance_height") * twist
        return y

    def track_rate(self, ctx: CapsuleContext, mset: MagnetSet, direction: str):
        """Rate [m/s] of the track of ``mset`` (:meth:`track_vertical` / :meth:`track_lateral`)
        from its frame's mean rates (with :attr:`assembles_loads`)."""
        return self._combine(ctx, mset, direction, 1)

    def load(self, ctx: CapsuleContext, mset: MagnetSet, direction: str, force) -> None:
        """Take ``force`` [N] along the track of ``mset``: its share along each of the
        frame's means (the coefficient of :meth:`_terms` times ``force``) is kept for
        :meth:`apply_loads`."""
        for fam, coef in self._terms(ctx, mset, direction):
            self._loads.setdefault((mset.frame, fam), []).append(
                force if coef is None else coef * force)

    def apply_loads(self, ctx: CapsuleContext) -> None:
        """One force element per frame and family: the sum of the loads along the mean,
        storing the frame's static-load energy (on its first element)."""
        for (frame, fam), forces in self._loads.items():
            potential = sum(self._potentials.pop(frame, []))
            ctx.builder.force_along(self._frame_mean(ctx, fam, frame)[0], sum(forces),
                                    potential)
        self._loads = {}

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
