"""Primary suspension: the magnet sets between the frames and the guideway.

:class:`MagnetSets` places one magnet set per frame and side
(:meth:`~hldesign.model.components.base.CapsuleContext.magnet_sets`).  Each set
has a levitation magnet under its rail (vertical gap) and a guidance magnet on
its side (lateral gap); which force law each one follows is a small element
object:

* levitation: :class:`LinearLevitation` (equivalent spring-damper, Table 1) or
  :class:`EmsLevitation` (force law, coil and gap controller of
  :mod:`hldesign.model.ems`, one extra state per set: the coil current);
  or :class:`EdsLevitation` (SC-EDS induced-current circuit of :mod:`hldesign.model.eds`,
  two extra states per set and a landing-wheel contact);
* guidance: :class:`LinearGuidance` (spring-damper) or :class:`EdsGuidance` (SC-EDS
  null-flux guidance, two extra states per set).

Gap excursions (positive when the gap opens): vertical
``w_bar + r_v - (z_f + y_m phi_f)`` with ``w_bar`` the guideway deflection under
the magnet (port ``"guideway"``), ``r_v`` the vertical irregularity and
``y_m = +-magnets.half_track``; lateral ``+-(y_f - (w_lat + r_l))`` (left +,
right -).  Each set presses its static load
``F0 = g (m_c / 2 + m_f) / n_sides`` [N] on the guideway.

A new magnet model is a new element class with ``declare(ctx, static_load)`` and
``add(ctx, mset, primary, gap, gap_rate) -> (force, energy)`` (its force along the gap
[N] and the energy it stores [J], ``None`` if it is not conservative); the magnet set
applies the force (to the frame, and to the guideway: along the gap, or through the
guideway's per-frame assembly, :attr:`~.track.RigidGuideway.assembles_loads`); nothing
else changes.
"""

from __future__ import annotations

import math

import casadi as ca

from hldesign.model.components.base import CapsuleContext, Component, MagnetSet
from hldesign.model.eds import (
    RUN_SPEED,
    SPEED_INPUT,
    WHEEL_SMOOTHING,
    eds_lift_constants,
    speed_factor,
    wheel_force,
)
from hldesign.model.ems import ems_force, ems_inductance, ems_nominal_current
from hldesign.model.system import MagnetChannel

__all__ = ["MagnetSets", "LinearLevitation", "EmsLevitation", "LinearGuidance",
           "EdsLevitation", "EdsGuidance", "RUN_SPEED", "SPEED_INPUT"]


class LinearLevitation:
    """Levitation magnet as a spring-damper: ``k_pv`` [N/m], ``c_pv`` [N s/m] per set."""

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """No parameters of its own (it uses ``primary.vertical_*``)."""

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Dynamic force [N] along ``gap`` [m] and the spring's energy [J]."""
        return (primary.kv * gap + primary.cv * gap_rate,
                0.5 * primary.kv * gap**2)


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
        """Add coil state and controller; return the dynamic force [N] along ``gap`` [m] and
        ``None`` (not conservative)."""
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
        ind = ems_inductance(delta, self.turns, self.area)
        gap_ref = b.input(f"gap_reference_{sname}")
        i_ref = ca.fmax(i0 * (1.0 + self.kp * (gap - gap_ref) + self.kd * gap_rate), 0.0)
        voltage = self.resistance * i + k_current * (i_ref - i)
        # d(L i)/dt = u - R i with dL/dt = -(L / delta) d delta/dt
        b.set_extra_rhs(f"current_{sname}",
                        (k_current * (i_ref - i) + i * ind / delta * delta_rate) / ind)
        b.add_output(f"current_{sname}", i, "A")
        b.add_output(f"voltage_{sname}", voltage, "V")
        return force, None


def _eds_common(ctx: CapsuleContext, static_load):
    """``(v, v_ref, v_c, v_design, k)`` shared by the EDS elements of a model.

    ``v`` is the speed input :data:`SPEED_INPUT` [m/s] (declared once per model: the
    speed the circuits see), ``v_ref`` the reference-speed parameter :data:`RUN_SPEED`
    [m/s] whose equilibrium is the zero state; ``v_c``, ``v_design`` [m/s], ``k`` [1/m].
    """
    P, n, b = ctx.P, ctx.n_sides, ctx.builder
    v_d = P("eds.design_speed")
    v_ref = b.parameter(RUN_SPEED, ctx.ps["eds.design_speed"])
    v = b.shared_input(SPEED_INPUT)
    v_c = P("eds.characteristic_speed")
    k = P("primary.vertical_stiffness") / n / (2.0 * static_load)
    return v, v_ref, v_c, v_d, k


class EdsLevitation:
    """SC-EDS levitation: induced-current circuit over the track coils, landing wheels.

    Needs the ``[eds]`` parameter section.  The static load is carried at the nominal
    gap at ``eds.design_speed`` with the linearised stiffness ``primary.vertical_stiffness``
    (per set).  The circuits follow the speed input ``speed`` [m/s] (``omega = k v(t)``,
    filled by the simulation from the speed profile); at the reference speed (model
    parameter ``run.speed`` [m/s]) the equilibrium air gap is ``nominal + u_eq`` (lower
    at low speed; on the landing wheels below the lift-off speed), and the coordinates
    are deviations from that equilibrium.  Adds the states ``eds_lift_re_<set>``,
    ``eds_lift_im_<set>`` (dimensionless induced-current phasor, deviation from its
    equilibrium) and the outputs ``airgap_vertical_<set>`` [m], ``force_wheel_<set>``
    [N]; the drag goes to ``drag_<set>`` [N].  Not conservative (no energy output).

    The EDS magnet rides *above* its track coils, so the air gap is
    ``delta = nominal + u_eq - gap``: the gap coordinate keeps the EMS sign of
    :class:`MagnetSets` (positive when the magnet moves down relative to the track).
    """

    newton_iterations = 8

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """Declare the ``eds.*`` parameters and the speeds; ``static_load`` [N] per set."""
        P, n = ctx.P, ctx.n_sides
        self.v, self.v_ref, self.v_c, self.v_d, self.k = _eds_common(ctx, static_load)
        self.gap0 = P("magnets.nominal_vertical_gap")
        self.wheel_open = P("eds.wheel_gap") - self.gap0  # wheel-touch gap change (< 0)
        self.k_w = P("eds.wheel_stiffness") / n
        self.c_w = P("eds.wheel_damping") / n
        self.eps = WHEEL_SMOOTHING * self.gap0
        self._eq = None

    def equilibrium(self, static_load, F_c):
        """Gap change ``u_eq`` [m] at which lift + wheel force carry ``static_load`` [N]
        at the reference speed ``run.speed``.

        ``h(u) = F_c s(v) exp(-2 k u) + F_wheel(u) - F0`` is convex and decreasing, so
        Newton's method from a point left of the root (the magnet-only root, or the
        gap at which the wheels alone carry the load) converges monotonically.
        """
        k, s = self.k, speed_factor(self.v_ref, self.v_c)
        u_m = ca.log(ca.fmax(s, 1e-300) * F_c / static_load) / (2.0 * k)
        u = ca.fmax(u_m, self.wheel_open - static_load / self.k_w)
        for _ in range(self.newton_iterations):
            lift = F_c * s * ca.exp(-2.0 * k * u)
            x = (self.wheel_open - u) / self.eps
            wheel = wheel_force(self.wheel_open - u, 0.0, self.k_w, 0.0, self.eps)
            slope = -2.0 * k * lift - self.k_w * 0.5 * (1.0 + ca.tanh(0.5 * x))
            u = u - (lift + wheel - static_load) / slope
        return u

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Add circuit states, lift, drag, wheels; return the force [N] along ``gap`` [m] and
        ``None`` (not conservative)."""
        b, sname = ctx.builder, mset.name
        static = primary.static_load
        F_c, k = eds_lift_constants(static, primary.kv, self.v_d, self.v_c)
        w, wc = k * self.v, k * self.v_c  # circuit frequency at the speed input v(t)
        if self._eq is None:
            self._eq = self.equilibrium(static, F_c)
        u_eq = self._eq
        g0 = ca.exp(-k * u_eq)
        w0 = k * self.v_ref  # the reference equilibrium (the zero state)
        jr0 = -w0**2 * g0 / (w0**2 + wc**2)
        ji0 = w0 * wc * g0 / (w0**2 + wc**2)
        dr = b.extra_state(f"eds_lift_re_{sname}")
        di = b.extra_state(f"eds_lift_im_{sname}")
        jr, ji = jr0 + dr, ji0 + di
        u = u_eq - gap  # air-gap change from nominal (the magnet rides above its coils)
        u_rate = -gap_rate
        g = ca.exp(-k * u)
        b.set_extra_rhs(f"eds_lift_re_{sname}", -wc * jr - w * ji + k * g * u_rate)
        b.set_extra_rhs(f"eds_lift_im_{sname}", w * jr - wc * ji + w * g)
        lift = -F_c * g * jr
        wheel = wheel_force(self.wheel_open - u, -u_rate, self.k_w, self.c_w, self.eps)
        force = lift + wheel - static
        primary.drag.setdefault(sname, []).append(F_c * g * ji)
        b.add_output(f"airgap_vertical_{sname}", self.gap0 + u, "m")
        b.add_output(f"force_wheel_{sname}", wheel, "N")
        return force, None


class EdsGuidance:
    """SC-EDS null-flux guidance: a speed-dependent spring from the induced-current circuit.

    Needs the ``[eds]`` section.  ``primary.lateral_stiffness`` is the linearised
    guidance stiffness per frame at ``eds.design_speed``; the circuits follow the speed
    input ``speed`` [m/s] (the equilibrium, zero current on the centre line, holds at
    every speed).  Adds the states
    ``eds_guidance_re_<set>`` [m], ``eds_guidance_im_<set>`` [m]; its drag goes to
    ``drag_<set>`` [N].
    """

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """Declare the ``eds.*`` parameters and the speed input."""
        self.v, _v_ref, self.v_c, self.v_d, self.k = _eds_common(ctx, static_load)

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Add the circuit states; return the guidance force [N] along ``gap`` [m] and
        ``None`` (not conservative)."""
        b, sname = ctx.builder, mset.name
        k_inf = primary.kl / speed_factor(self.v_d, self.v_c)
        w, wc = self.k * self.v, self.k * self.v_c
        jr = b.extra_state(f"eds_guidance_re_{sname}")
        ji = b.extra_state(f"eds_guidance_im_{sname}")
        b.set_extra_rhs(f"eds_guidance_re_{sname}", -wc * jr - w * ji - gap_rate)
        b.set_extra_rhs(f"eds_guidance_im_{sname}", w * jr - wc * ji + w * gap)
        force = -k_inf * jr  # along the gap: steady state k_inf s(v) gap (a spring)
        primary.drag.setdefault(sname, []).append(k_inf * self.k * gap * ji)
        return force, None


class LinearGuidance:
    """Guidance magnet as a spring-damper: ``k_pl`` [N/m], ``c_pl`` [N s/m] per set."""

    def declare(self, ctx: CapsuleContext, static_load) -> None:
        """No parameters of its own (it uses ``primary.lateral_*``)."""

    def add(self, ctx: CapsuleContext, mset: MagnetSet, primary: MagnetSets, gap, gap_rate):
        """Force [N] along ``gap`` [m] and the spring's energy [J]."""
        return (primary.kl * gap + primary.cl * gap_rate,
                0.5 * primary.kl * gap**2)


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
        self.drag = {}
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
            if mset.name in self.drag:
                ctx.builder.add_output(f"drag_{mset.name}", sum(self.drag[mset.name]), "N")
        ctx.port("guideway").apply_loads(ctx)

    def _apply(self, ctx: CapsuleContext, element, mset: MagnetSet, gap, gap_rate, along):
        """The element's force [N] at ``gap`` [m], ``gap_rate`` [m/s], applied along
        ``along`` (the gap, or its frame side when the guideway assembles its loads)."""
        force, energy = element.add(ctx, mset, self, gap, gap_rate)
        ctx.builder.force_along(along, force, energy)
        return force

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
        guideway = ctx.port("guideway")
        w_bar = guideway.track_vertical(ctx, mset, self.static_load)
        gap = w_bar + r - z_mag  # change of the air gap (magnet under the rail)
        if guideway.assembles_loads:  # the frame side here, the track side per frame
            along = r - z_mag
            gap_rate = guideway.track_rate(ctx, mset, "vertical") + b.rate(along)
        else:
            along, gap_rate = gap, b.rate(gap)
        force = self._apply(ctx, self.levitation, mset, gap, gap_rate, along)
        if guideway.assembles_loads:
            guideway.load(ctx, mset, "vertical", force)
        b.add_output(f"gap_vertical_{sname}", gap, "m")
        b.add_output(f"gap_rate_vertical_{sname}", gap_rate, "m/s")
        b.add_output(f"force_vertical_{sname}", self.static_load + force, "N")
        return vin

    def _lateral(self, ctx: CapsuleContext, mset: MagnetSet) -> str:
        b, sname = ctx.builder, mset.name
        lin, r = self._irregularity(ctx, "lateral", sname)
        guideway = ctx.port("guideway")
        y_frame = ctx.port("frames").lateral(mset.frame)
        track = guideway.track_lateral(ctx, mset) + r
        gap = mset.gap_sign * (y_frame - track)
        if guideway.assembles_loads:  # the frame side here, the track side per frame
            along = mset.gap_sign * (y_frame - r)
            gap_rate = b.rate(along) - mset.gap_sign * guideway.track_rate(ctx, mset,
                                                                          "lateral")
        else:
            along, gap_rate = gap, b.rate(gap)
        force = self._apply(ctx, self.guidance, mset, gap, gap_rate, along)
        if guideway.assembles_loads:
            guideway.load(ctx, mset, "lateral", -mset.gap_sign * force)
        b.add_output(f"gap_lateral_{sname}", gap, "m")
        b.add_output(f"gap_rate_lateral_{sname}", gap_rate, "m/s")
        b.add_output(f"force_lateral_{sname}", force, "N")
        return lin
