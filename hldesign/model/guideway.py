"""Euler-Bernoulli / St Venant guideway spans: modal properties and moving-load shapes.

Each span is simply supported, of length ``L``, with deflection (positive up)
``w(x, t) = sum_k q_k(t) sin(k pi x / L)``.  Mode ``k`` has modal mass
``m L / 2`` and circular frequency ``omega_k = (k pi / L)^2 sqrt(E I / m)``.
A magnet of length ``l`` centred at ``s`` distributes its force uniformly over
``[s - l/2, s + l/2]`` (seed 000 eq. 10 windows); its generalised force on mode
``k`` of a span, and equally the mean deflection under the magnet, use the
shape function :func:`magnet_mode_shape`.

The spans may also bend laterally and twist (:data:`FAMILIES`): lateral bending
of the shear-centre line ``v = sum_k q_k sin(k pi x / L)`` (simply supported,
``EI_lateral``) and St Venant torsion ``theta = sum_k q_k sin(k pi x / L)``
(fork supports: no twist, free warping at the ends; ``GJ``, torsional mass
moment of inertia per length ``I_t`` about the shear centre, modal inertia
``I_t L / 2``, ``omega_k = (k pi / L) sqrt(G J / I_t)``).  All three families
have the same mode shapes, so one set of shape-function inputs serves them all.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = [
    "FAMILIES",
    "DECK_ACCELERATION_FAMILIES",
    "add_beam_families",
    "add_deck_acceleration_outputs",
    "mode_dof_name",
    "add_beam_window",
    "family_frequencies",
    "family_modal_mass",
    "beam_modal_terms",
    "span_frequencies",
    "magnet_mode_shape",
    "magnet_mode_shape_slope",
    "midspan_factor",
    "static_midspan_deflection_point_load",
]


def span_frequencies(span_length, mass_per_length, youngs_modulus, second_moment, n_modes):
    """Circular natural frequencies of a simply supported span [rad/s].

    Parameters
    ----------
    span_length : float or casadi.SX
        Span length L [m].
    mass_per_length : float or casadi.SX
        Mass per unit length m [kg/m].
    youngs_modulus, second_moment : float or casadi.SX
        E [Pa] and I [m^4].
    n_modes : int
        Number of modes.

    Returns
    -------
    list
        ``omega_k = (k pi / L)^2 sqrt(E I / m)`` for k = 1..n_modes.
    """
    c = (youngs_modulus * second_moment / mass_per_length) ** 0.5
    return [(k * math.pi / span_length) ** 2 * c for k in range(1, n_modes + 1)]


#: Mode families of a span, in state order: vertical bending, lateral bending, torsion.
FAMILIES = ("vertical", "lateral", "torsion")

#: Mode families whose mid-span deck acceleration is an output, and its output prefix
#: (``acceleration_midspan_slot<s>``: vertical, positive up; ``..._lateral_...``: lateral
#: of the shear centre, positive left) [m/s^2].
DECK_ACCELERATION_FAMILIES = {"vertical": "acceleration_midspan_slot",
                              "lateral": "acceleration_lateral_midspan_slot"}

#: Parameters each family needs beyond ``guideway.mass_per_length`` / ``youngs_modulus``.
FAMILY_PARAMETERS = {
    "vertical": ("guideway.second_moment_of_area",),
    "lateral": ("guideway.lateral_second_moment_of_area",),
    "torsion": ("guideway.shear_modulus", "guideway.torsion_constant",
                "guideway.torsional_inertia"),
}


def family_frequencies(family, span_length, value, n_modes):
    """Circular natural frequencies [rad/s] of one mode family of a span.

    Parameters
    ----------
    family : {"vertical", "lateral", "torsion"}
        Mode family.
    span_length : float
        Span length L [m].
    value : callable
        ``value(dotted_name)`` -> parameter value (float or casadi.SX) in SI units.
    n_modes : int
        Number of modes.

    Returns
    -------
    list
        Bending: ``(k pi / L)^2 sqrt(E I / m)`` with the vertical or lateral I;
        torsion: ``(k pi / L) sqrt(G J / I_t)``; k = 1..n_modes.
    """
    if family == "torsion":
        c = (value("guideway.shear_modulus") * value("guideway.torsion_constant")
             / value("guideway.torsional_inertia")) ** 0.5
        return [(k * math.pi / span_length) * c for k in range(1, n_modes + 1)]
    second = ("guideway.second_moment_of_area" if family == "vertical"
              else "guideway.lateral_second_moment_of_area")
    return span_frequencies(span_length, value("guideway.mass_per_length"),
                            value("guideway.youngs_modulus"), value(second), n_modes)


def family_modal_mass(family, span_length, value):
    """Modal mass ``m L / 2`` [kg] (bending) or modal inertia ``I_t L / 2`` [kg m^2] (torsion)."""
    per_length = value("guideway.torsional_inertia" if family == "torsion"
                       else "guideway.mass_per_length")
    return 0.5 * per_length * span_length


def mode_dof_name(family: str, slot: int, k: int) -> str:
    """Name of the modal coordinate of mode ``k`` (1-based) of ``family`` in window ``slot``."""
    return f"beam_slot{slot}_mode{k}" if family == "vertical" else f"beam_slot{slot}_{family}{k}"


def add_deck_acceleration_outputs(builder, family_q, acc) -> None:
    """Add the mid-span deck acceleration of every window slot as outputs [m/s^2].

    ``sum_k sin(k pi / 2) qdd_k`` over the modes of the slot, for the families of
    :data:`DECK_ACCELERATION_FAMILIES` present in ``family_q``; the modal
    accelerations ``qdd_k`` are those of the equations of motion (loads included).

    Parameters
    ----------
    builder : SystemBuilder
        The model (its accelerations frozen).
    family_q : dict[str, list[list[casadi.SX]]]
        Modal coordinates per family, slot and mode (from :func:`add_beam_families`).
    acc : callable
        ``acc(dof_name)`` -> acceleration of that coordinate [m/s^2].
    """
    for fam, prefix in DECK_ACCELERATION_FAMILIES.items():
        for s, row in enumerate(family_q.get(fam, [])):
            a = sum(midspan_factor(k + 1) * acc(mode_dof_name(fam, s, k + 1))
                    for k in range(len(row)))
            builder.add_output(f"{prefix}{s}", a, "m/s^2")


def magnet_mode_shape(centre, magnet_length, span_length, k):
    """Mean of mode shape ``sin(k pi x / L)`` over a magnet lying partly on a span.

    Parameters
    ----------
    centre : casadi.SX or float
        Magnet centre relative to the span's left support [m].
    magnet_length : float
        Magnet length l [m] (> 0).
    span_length : float
        Span length L [m].
    k : int
        Mode number.

    Returns
    -------
    casadi.SX or float
        ``(1/l) * integral over [max(a,0), min(b,L)] of sin(k pi x / L) dx`` with
        ``a, b = centre -+ l/2``; zero when the magnet is off the span.
    """
    lib = ca if isinstance(centre, (ca.SX, ca.MX)) else np
    lo = lib.fmin(lib.fmax(centre - 0.5 * magnet_length, 0.0), span_length)
    hi = lib.fmin(lib.fmax(centre + 0.5 * magnet_length, 0.0), span_length)
    a = k * math.pi / span_length
    return (lib.cos(a * lo) - lib.cos(a * hi)) / (a * magnet_length)


def magnet_mode_shape_slope(centre, magnet_length, span_length, k):
    """Derivative of :func:`magnet_mode_shape` with respect to the magnet centre [1/m].

    ``(sin(k pi b / L) - sin(k pi a / L)) / l`` for the magnet ends ``a, b`` that lie on
    the span (an end off the span contributes nothing).  Times the speed it is the
    rate of the shape function as the magnet moves.
    """
    a, b = centre - 0.5 * magnet_length, centre + 0.5 * magnet_length
    w = k * math.pi / span_length
    on_a = (a > 0) & (a < span_length)
    on_b = (b > 0) & (b < span_length)
    return (on_b * np.sin(w * b) - on_a * np.sin(w * a)) / magnet_length


def midspan_factor(k: int) -> float:
    """Value of mode shape ``k`` at mid-span, ``sin(k pi / 2)`` (1, 0, -1, 0, ...) [-].

    Parameters
    ----------
    k : int
        Mode number (>= 1).
    """
    return float(round(math.sin(k * math.pi / 2.0)))


def static_midspan_deflection_point_load(force, span_length, youngs_modulus, second_moment):
    """Closed-form mid-span deflection of a simply supported beam, ``P L^3 / (48 E I)`` [m]."""
    return force * span_length**3 / (48.0 * youngs_modulus * second_moment)


def beam_modal_terms(P, span_length, n_modes):
    """Symbolic modal mass ``m L / 2`` [kg] and circular frequencies [rad/s] of one span.

    ``P(dotted_name)`` returns the CasADi symbol of a parameter; ``span_length`` [m]
    is structural (a number).
    """
    L = span_length
    mg = P("guideway.mass_per_length")
    omegas = span_frequencies(L, mg, P("guideway.youngs_modulus"),
                              P("guideway.second_moment_of_area"), n_modes)
    return 0.5 * mg * L, omegas


def add_beam_window(builder, P, ps, n_modes, groups, extent, rear_extent):
    """Add the sliding window of vertical span modes to a ``SystemBuilder``.

    Parameters
    ----------
    builder : SystemBuilder
        The model under construction.
    P : callable
        ``P(dotted_name) -> casadi.SX`` parameter accessor.
    ps : ParameterSet
        Supplies the structural ``guideway.span_length`` and ``guideway.span_count``.
    n_modes : int
        Modes per span.
    groups : list[str]
        Names of the load groups (one set of shape-function inputs each).
    extent : float
        Length from the rearmost to the foremost load end [m]; fixes the window size.
    rear_extent : float
        Distance from the vehicle reference point back to the rearmost load end [m].

    Returns
    -------
    beam : BeamWindow
    slot_q : list[list[casadi.SX]]
        Modal coordinates per slot and mode.
    shapes : dict[(group, slot, mode), casadi.SX]
        Shape-function inputs.
    """
    beam, slot_q, shapes = add_beam_families(builder, P, ps, [("vertical", n_modes)], groups,
                                             extent, rear_extent)
    return beam, slot_q["vertical"], shapes


def add_beam_families(builder, P, ps, families, groups, extent, rear_extent):
    """Add the sliding window of span modes of several families (:data:`FAMILIES`).

    Parameters
    ----------
    builder, P, ps, groups, extent, rear_extent
        As :func:`add_beam_window`.
    families : sequence of (str, int)
        ``(family, modes per span)`` in state order, e.g.
        ``[("vertical", 3), ("lateral", 3), ("torsion", 3)]``.  Every family uses
        the same shape-function inputs ``shape_<group>_s<slot>_m<k>``
        (k = 1 .. the largest mode count): the mode shapes are the same.

    Returns
    -------
    beam : BeamWindow
        ``q_index`` has one column per modal coordinate of a slot, families in
        order; ``omega`` and ``mode_family`` per column.
    slot_q : dict[str, list[list[casadi.SX]]]
        Per family: modal coordinates [m or rad] per slot and mode.
    shapes : dict[(group, slot, mode), casadi.SX]
        Shape-function inputs (dimensionless).
    """
    from hldesign.model.system import BeamWindow

    L = ps["guideway.span_length"]
    n_spans = int(ps["guideway.span_count"])
    n_slots = int(math.floor(extent / L)) + 2
    n_shape = max(n for _, n in families)
    terms = {fam: (family_modal_mass(fam, L, P), family_frequencies(fam, L, P, n))
             for fam, n in families}
    zeta = P("guideway.damping_ratio")
    shapes = {}
    for group in groups:
        for s in range(n_slots):
            for k in range(n_shape):
                name = f"shape_{group}_s{s}_m{k + 1}"
                shapes[group, s, k] = builder.input(name)
                builder.set_rate(name, builder.input(f"{name}_rate"))
    n_cols = sum(n for _, n in families)
    q_index = np.zeros((n_slots, n_cols), dtype=int)
    slot_q = {fam: [] for fam, _ in families}
    for s in range(n_slots):
        col = 0
        for fam, n in families:
            modal_mass, omegas = terms[fam]
            row = []
            for k in range(n):
                dof_name = mode_dof_name(fam, s, k + 1)
                q_index[s, col] = len(builder.q_sym)
                q, qd = builder.dof(dof_name, modal_mass)
                w = omegas[k]
                builder.direct_force(dof_name, -modal_mass * (w**2 * q + 2.0 * zeta * w * qd),
                                     potential=0.5 * modal_mass * w**2 * q**2)
                row.append(q)
                col += 1
            slot_q[fam].append(row)
    nominal = ps.flat()
    omega_nom = np.concatenate([family_frequencies(fam, L, nominal.__getitem__, n)
                                for fam, n in families])
    beam = BeamWindow(n_slots, n_shape, L, n_spans, rear_extent, q_index, omega_nom,
                      nominal["guideway.damping_ratio"],
                      mode_family=tuple(fam for fam, n in families for _ in range(n)),
                      mode_number=tuple(k + 1 for _, n in families for k in range(n)))
    return beam, slot_q, shapes


def mean_deflection(slot_q, shapes, group):
    """Mean beam deflection under load group ``group``: ``sum q_sk shape_sk`` [m].

    Parameters
    ----------
    slot_q : list of list of casadi.SX
        Modal coordinates [m] per window slot and mode (from :func:`add_beam_window`).
    shapes : dict
        Shape-function inputs keyed ``(group, slot, mode)``.
    group : str
        Load group name.
    """
    return sum(q * shapes[group, s, k] for s, row in enumerate(slot_q) for k, q in enumerate(row))
