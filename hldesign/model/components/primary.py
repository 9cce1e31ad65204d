"""Primary suspension: the magnet sets between the frames and the guideway.

:class:`MagnetSets` places one magnet set per frame and side
(:meth:`~hldesign.model.components.base.CapsuleContext.magnet_sets`).  Each set
has a levitation magnet under its rail (vertical gap) and a guidance magnet on
its side (lateral gap); which force law each one follows is a small element
object:

* levitation: :class:`LinearLevitation` (equivalent spring-damper, Table 1) or
  :class:`EmsLevitation` (force law, coil and gap controller of
  :mod:`hldesign.model.ems`, one extra state per set: the coil current);
* guidance: :class:`LinearGuidance` (spring-damper).

Gap excursions (positive when the gap opens): vertical
``w_bar + r_v - (z_f + y_m phi_f)`` with ``w_bar`` the guideway deflection under
the magnet (port ``"guideway"``), ``r_v`` the vertical irregularity and
``y_m = +-magnets.half_track``; lateral ``+-(y_f - (w_lat + r_l))`` (left +,
right -).  Each set presses its static load
``F0 = g (m_c / 2 + m_f) / n_sides`` [N] on the guideway.

A new magnet model is a new element class with ``declare(ctx, static_load)`` and
``add(ctx, mset, gap, gap_rate)``; nothing else changes.
"""

from __future__ import annotations

import math

import casadi as ca

from hldesign.model.components.base import CapsuleContext, Component, MagnetSet
from hldesign.model.ems import ems_force, ems_inductance, ems_nominal_current
from hldesign.model.system import MagnetChannel

__all__ = ["MagnetSets", "LinearLevitation", "EmsLevitation", "LinearGuidance"]


class LinearLevitation:
    """Levitation magnet as a spring-damper: ``k_pv`` [N/m], ``c_pv`` [N s/m] per set."""

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """No parameters of its own (it uses ``primary.vertical_*``)."""

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Add the element along ``gap`` [m]; return its dynamic force [N]."""
        force, _ = ctx.builder.spring_damper(gap, primary.kv, primary.cv, gap_rate)
        return force


class EmsLevitation:
    """EMS levitation magnet with gap controller (needs the ``[ems]`` parameter section).

    Adds the state ``current_<set>`` [A], the input ``gap_reference_<set>`` [m] and
    the outputs ``current_<set>`` [A] and ``voltage_<set>`` [V]; its force is not
    conservative (no energy output).
    """

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """Declare the ``ems.*`` parameters and the nominal gap; ``static_load`` [N] per set."""
        P = ctx.P
        self.turns = P("ems.turns")
        self.area = P("ems.pole_area")
        self.resistance = P("ems.coil_resistance")
        self.kp = P("ems.gap_gain")
        self.kd = P("ems.rate_gain")
        self.f_c = P("ems.current_loop_bandwidth")
        self.gap0 = P("magnets.nominal_vertical_gap")
        self.i0 = ems_nominal_current(static_load, self.gap0, self.turns, self.area)
        l0 = ems_inductance(self.gap0, self.turns, self.area)
        self.k_current = 2.0 * math.pi * self.f_c * l0  # current-loop gain [V/A]

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Add coil state, controller and force along ``gap`` [m]; return the dynamic force [N]."""
        b, sname = ctx.builder, mset.name
        static = primary.static_load
        i0, k_current = self.i0, self.k_current
        di = b.extra_state(f"current_{sname}")
        i = i0 + di
        # the air gap cannot close below 5 % of nominal in the force law (contact is
        # reported from the gap excursion), and the chopper cannot reverse the current:
        # a unipolar supply, i_ref >= 0
        floor = 0.05 * self.gap0
        delta = ca.fmax(self.gap0 + gap, floor)
        delta_rate = ca.if_else(self.gap0 + gap > floor, gap_rate, 0.0)
        force = ems_force(i, delta, self.turns, self.area) - static
        b.force_along(gap, force)
        ind = ems_inductance(delta, self.turns, self.area)
        gap_ref = b.input(f"gap_reference_{sname}")
        i_ref = ca.fmax(i0 * (1.0 + self.kp * (gap - gap_ref) + self.kd * gap_rate), 0.0)
        voltage = self.resistance * i + k_current * (i_ref - i)
        # d(L i)/dt = u - R i with dL/dt = -(L / delta) d delta/dt
        b.set_extra_rhs(f"current_{sname}",
                        (k_current * (i_ref - i) + i * ind / delta * delta_rate) / ind)
        b.add_output(f"current_{sname}", i, "A")
        b.add_output(f"voltage_{sname}", voltage, "V")
        return force


class LinearGuidance:
    """Guidance magnet as a spring-damper: ``k_pl`` [N/m], ``c_pl`` [N s/m] per set."""

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """No parameters of its own (it uses ``primary.lateral_*``)."""

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Add the element along ``gap`` [m]; return its force [N]."""
        force, _ = ctx.builder.spring_damper(gap, primary.kl, primary.cl, gap_rate)
        return force


class MagnetSets(Component):
    """The primary suspension: one magnet set per frame and side.

    Parameters
    ----------
    levitation : LinearLevitation or EmsLevitation or None
        Vertical element of every set (``None``: the layout has no vertical motion).
    guidance : LinearGuidance or None
        Lateral element of every set (``None``: no lateral motion).

    Notes
    -----
    Per set it adds the inputs ``irr_vertical_<set>`` [m], ``irr_vertical_rate_<set>``
    [m/s] (and ``irr_lateral_...``), the outputs ``gap_vertical_<set>`` [m],
    ``gap_rate_vertical_<set>`` [m/s], ``force_vertical_<set>`` [N] (total, with the
    static load) and ``gap_lateral_<set>``, ``gap_rate_lateral_<set>``,
    ``force_lateral_<set>``, and the :class:`~hldesign.model.system.MagnetChannel`.
    Per-frame values of ``primary.*`` are split equally between the sides.
    """

    def __init__(self, levitation=None, guidance=None):
        self.levitation = levitation
        self.guidance = guidance

    def _declare(self, ctx: CapsuleContext) -> None:
        P, n = ctx.P, ctx.n_sides
        self.static_load = (P("environment.gravity") * (0.5 * P("vehicle.carbody_mass")
                                                        + P("vehicle.frame_mass")) / n)
        if self.levitation is not None:
            self.levitation.declare(ctx, self.static_load)
        self.h_m = P("magnets.half_track") if ctx.has("roll") else 0.0
        if self.levitation is not None:
            self.kv = P("primary.vertical_stiffness") / n
            self.cv = P("primary.vertical_damping") / n
        if self.guidance is not None:
            self.guidance.declare(ctx, self.static_load)
            self.kl = P("primary.lateral_stiffness") / n
            self.cl = P("primary.lateral_damping") / n

    def add_elements(self, ctx: CapsuleContext) -> None:
        """Declare the parameters, then every set's inputs, elements and outputs."""
        self._declare(ctx)
        for mset in ctx.magnet_sets():
            vin = self._vertical(ctx, mset) if self.levitation is not None else None
            lin = self._lateral(ctx, mset) if self.guidance is not None else None
            ctx.magnets.append(MagnetChannel(mset.name, mset.offset, ctx.magnet_length,
                                             vin, lin))

    @staticmethod
    def _irregularity(ctx: CapsuleContext, direction: str, sname: str):
        b = ctx.builder
        name = f"irr_{direction}_{sname}"
        r = b.input(name)
        b.set_rate(name, b.input(f"irr_{direction}_rate_{sname}"))
        return name, r

    def _vertical(self, ctx: CapsuleContext, mset: MagnetSet) -> str:
        b, sname = ctx.builder, mset.name
        vin, r = self._irregularity(ctx, "vertical", sname)
        z_mag = ctx.port("frames").vertical_at(mset.frame, mset.sign * self.h_m)
        w_bar = ctx.port("guideway").track_vertical(ctx, mset, self.static_load)
        gap = w_bar + r - z_mag  # change of the air gap (magnet under the rail)
        gap_rate = b.rate(gap)
        force = self.levitation.add(ctx, mset, self, gap, gap_rate)
        b.add_output(f"gap_vertical_{sname}", gap, "m")
        b.add_output(f"gap_rate_vertical_{sname}", gap_rate, "m/s")
        b.add_output(f"force_vertical_{sname}", self.static_load + force, "N")
        return vin

    def _lateral(self, ctx: CapsuleContext, mset: MagnetSet) -> str:
        b, sname = ctx.builder, mset.name
        lin, r = self._irregularity(ctx, "lateral", sname)
        track = ctx.port("guideway").track_lateral(ctx, mset) + r
        gap = mset.gap_sign * (ctx.port("frames").lateral(mset.frame) - track)
        gap_rate = b.rate(gap)
        force = self.guidance.add(ctx, mset, self, gap, gap_rate)
        b.add_output(f"gap_lateral_{sname}", gap, "m")
        b.add_output(f"gap_rate_lateral_{sname}", gap_rate, "m/s")
        b.add_output(f"force_lateral_{sname}", force, "N")
        return lin
