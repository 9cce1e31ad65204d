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

**Elastic bearings** (optional: ``guideway.bearing_stiffness`` k_b [N/m] and
``guideway.bearing_damping`` c_b [N s/m] per bearing, two bearings per span): the
span ends sit on vertical springs, ``w = sum_n q_n sin(n pi x / L) + (1 - x/L) u_a +
(x/L) u_b``.  The support shapes are not orthogonal to the sine modes (consistent
mass coupling ``m L / (n pi)``); the coordinates are chosen to make the mass matrix
diagonal (:func:`bearing_coordinates`): ``u_s = (u_a + u_b)/2``, ``u_d = (u_b - u_a)/2``
and ``p_n = q_n + a_n u_s + b_n u_d``, the n-th sine coefficient of the whole
deflection (``1 = sum_odd a_n sin``, ``2x/L - 1 = sum_even b_n sin`` on (0, L),
``a_n = 4/(n pi)`` odd, ``b_n = -4/(n pi)`` even).  Then the kinetic energy is
``m L/4 sum p_n'^2 + M_s u_s'^2 / 2 + M_d u_d'^2 / 2`` with the residual masses
``M_s = m L (1 - sum_odd<=N 8/(n pi)^2)``, ``M_d = m L (1/3 - sum_even<=N 8/(n pi)^2)``,
the bending energy ``m L/4 sum omega_n^2 q_n^2`` with ``q_n = p_n - a_n u_s - b_n u_d``,
and the bearings store ``k_b (u_a^2 + u_b^2)/2 = k_b (u_s^2 + u_d^2)``.  The mean
deflection under a magnet needs the magnet means of ``1`` and ``x/L`` over the span
(inputs ``shape_<group>_s<slot>_r0`` / ``_r1``, :func:`magnet_rigid_shapes`).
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
    "magnet_rigid_shapes",
    "bearing_coordinates",
    "midspan_factor",
    "midspan_deflection",
    "has_bearings",
    "BEARING_FIELDS",
    "RIGID_SHAPES",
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


def bearing_mean_dofs(supports) -> dict:
    """``{family: [name of each slot's bearing-mean coordinate]}`` of ``shapes["supports"]``."""
    return {fam: [f"beam_slot{s}_{BEARING_PREFIX[fam]}_mean" for s in range(len(pairs))]
            for fam, pairs in (supports or {}).items()}


def add_deck_acceleration_outputs(builder, family_q, acc, bearing_dofs=None) -> None:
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
    bearing_dofs : dict[str, list of str], optional
        Spans on elastic bearings: per family, the name of each slot's bearing-mean
        coordinate ``u_s``, whose acceleration adds to the mid-span value (the mid-span
        deflection is ``sum_k sin(k pi/2) q_k + u_s``, :func:`midspan_deflection`).
    """
    for fam, prefix in DECK_ACCELERATION_FAMILIES.items():
        for s, row in enumerate(family_q.get(fam, [])):
            a = sum(midspan_factor(k + 1) * acc(mode_dof_name(fam, s, k + 1))
                    for k in range(len(row)))
            if bearing_dofs and fam in bearing_dofs:
                a = a + acc(bearing_dofs[fam][s])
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


def magnet_rigid_shapes(centre, magnet_length, span_length, speed=0.0):
    """Means over a magnet of ``1`` and ``x / L`` on a span, and their rates.

    Parameters
    ----------
    centre : numpy.ndarray or float
        Magnet centre relative to the span's left support [m].
    magnet_length : float
        Magnet length l [m] (> 0).
    span_length : float
        Span length L [m].
    speed : numpy.ndarray or float
        Speed of the magnet [m/s] (for the rates).

    Returns
    -------
    (r0, r0_rate, r1, r1_rate) : numpy.ndarray
        ``r0 = (hi - lo) / l`` (the share of the magnet on the span) and
        ``r1 = (hi^2 - lo^2) / (2 L l)`` with ``lo, hi`` the magnet ends clipped to
        ``[0, L]``; rates [1/s] ``v (on_b - on_a) / l`` and ``v (on_b hi - on_a lo) / (L l)``
        (an end off the span contributes nothing).
    """
    c = np.asarray(centre, dtype=float)
    a, b = c - 0.5 * magnet_length, c + 0.5 * magnet_length
    lo = np.clip(a, 0.0, span_length)
    hi = np.clip(b, 0.0, span_length)
    on_a = ((a > 0) & (a < span_length)).astype(float)
    on_b = ((b > 0) & (b < span_length)).astype(float)
    r0 = (hi - lo) / magnet_length
    r1 = (hi**2 - lo**2) / (2.0 * span_length * magnet_length)
    r0_rate = speed * (on_b - on_a) / magnet_length
    r1_rate = speed * (on_b * hi - on_a * lo) / (span_length * magnet_length)
    return r0, r0_rate, r1, r1_rate


def bearing_coordinates(n_modes: int):
    """Coefficients of the diagonal-mass coordinates of a span on elastic bearings.

    Parameters
    ----------
    n_modes : int
        Sine modes per span N.

    Returns
    -------
    a, b : numpy.ndarray
        ``(N,)`` sine coefficients of ``1`` (``4/(n pi)``, n odd) and of ``2x/L - 1``
        (``-4/(n pi)``, n even) on (0, L): ``q_n = p_n - a_n u_s - b_n u_d``.
    ms, md : float
        Residual masses per unit mass and length, ``M_s / (m L) = 1 - sum a_n^2 / 2`` and
        ``M_d / (m L) = 1/3 - sum b_n^2 / 2`` [m] (the parts of the support shapes the N
        sine modes do not hold; > 0 for every finite N).
    """
    n = np.arange(1, n_modes + 1)
    odd = n % 2 == 1
    a = np.where(odd, 4.0 / (n * math.pi), 0.0)
    b = np.where(odd, 0.0, -4.0 / (n * math.pi))
    return a, b, 1.0 - 0.5 * float(np.sum(a**2)), 1.0 / 3.0 - 0.5 * float(np.sum(b**2))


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
    on_bearings = [fam for fam, _ in families if has_bearings(ps, fam)]
    shapes = _shape_inputs(builder, groups, n_slots, max(n for _, n in families),
                           bool(on_bearings))
    n_cols = sum(n for _, n in families) + 2 * len(on_bearings)
    q_index = np.zeros((n_slots, n_cols), dtype=int)
    slot_q, supports = _add_span_modes(builder, P, ps, families, on_bearings, q_index)
    if on_bearings:
        shapes["supports"] = supports
    nominal = ps.flat()
    omega_nom, fam_cols, num_cols = _column_labels(families, on_bearings, L, nominal)
    beam = BeamWindow(n_slots, max(n for _, n in families), L, n_spans, rear_extent,
                      q_index, omega_nom, nominal["guideway.damping_ratio"],
                      mode_family=tuple(fam_cols), mode_number=tuple(num_cols),
                      bearings=bool(on_bearings), bearing_families=tuple(on_bearings))
    return beam, slot_q, shapes


def _shape_inputs(builder, groups, n_slots: int, n_shape: int, bearings: bool) -> dict:
    """The shape-function inputs ``shape_<group>_s<slot>_m<k>`` (and ``_r0`` / ``_r1`` on
    elastic bearings) with their rates, keyed ``(group, slot, k - 1)`` / ``(.., "r0")``."""
    shapes = {}
    for group in groups:
        for s in range(n_slots):
            names = [(k, f"shape_{group}_s{s}_m{k + 1}") for k in range(n_shape)]
            if bearings:  # magnet means of 1 and x / L on the span (elastic bearings)
                names += [(r, f"shape_{group}_s{s}_{r}") for r in RIGID_SHAPES]
            for key, name in names:
                shapes[group, s, key] = builder.input(name)
                builder.set_rate(name, builder.input(f"{name}_rate"))
    return shapes


def _add_span_modes(builder, P, ps, families, on_bearings, q_index):
    """The modal coordinates of every window slot, family by family (in ``q_index``).

    Returns ``slot_q`` (per family, slot and mode; on bearings the bending coordinates
    ``q_n``) and ``supports`` (per family on bearings, each slot's ``(u_s, u_d)``).
    """
    L = ps["guideway.span_length"]
    terms = {fam: (family_modal_mass(fam, L, P), family_frequencies(fam, L, P, n))
             for fam, n in families}
    zeta = P("guideway.damping_ratio")
    slot_q = {fam: [] for fam, _ in families}
    supports = {fam: [] for fam in on_bearings}
    for s in range(q_index.shape[0]):
        col = 0
        for fam, n in families:
            modal_mass, omegas = terms[fam]
            row = []
            for k in range(n):
                dof_name = mode_dof_name(fam, s, k + 1)
                q_index[s, col] = len(builder.q_sym)
                q, qd = builder.dof(dof_name, modal_mass)
                if fam not in on_bearings:
                    w = omegas[k]
                    builder.direct_force(dof_name,
                                         -modal_mass * (w**2 * q + 2.0 * zeta * w * qd),
                                         potential=0.5 * modal_mass * w**2 * q**2)
                row.append(q)
                col += 1
            if fam in on_bearings:
                row, pair = _add_bearings(builder, P, ps, s, row, modal_mass, omegas, zeta,
                                          q_index, col, fam)
                supports[fam].append(pair)
                col += 2
            slot_q[fam].append(row)
    return slot_q, supports


def _column_labels(families, on_bearings, span_length, nominal):
    """Nominal circular frequency [rad/s], family and mode number of each column of a
    slot (a family's two support coordinates follow its sine modes: 0 rad/s, mode 0)."""
    omega_nom = np.concatenate([family_frequencies(fam, span_length, nominal.__getitem__, n)
                                for fam, n in families])
    fam_cols = [fam for fam, n in families for _ in range(n)]
    num_cols = [k + 1 for _, n in families for k in range(n)]
    end = 0
    for fam, n in families:
        end += n
        if fam in on_bearings:
            fam_cols[end:end] = [fam, fam]
            num_cols[end:end] = [0, 0]
            omega_nom = np.concatenate([omega_nom[:end], np.zeros(2), omega_nom[end:]])
            end += 2
    return omega_nom, fam_cols, num_cols


#: Suffixes of the rigid-shape inputs of a span on elastic bearings (means of 1, x / L).
RIGID_SHAPES = ("r0", "r1")


#: Per bending family, the (stiffness, damping) fields of its elastic bearings.
BEARING_FIELDS = {
    "vertical": ("guideway.bearing_stiffness", "guideway.bearing_damping"),
    "lateral": ("guideway.lateral_bearing_stiffness", "guideway.lateral_bearing_damping"),
}

#: Per bending family, the prefix of its support coordinates ``beam_slot<s>_<prefix>_mean``.
BEARING_PREFIX = {"vertical": "bearing", "lateral": "lateral_bearing"}


def has_bearings(ps, family: str = "vertical") -> bool:
    """Whether parameter set ``ps`` puts the spans on elastic bearings in ``family``.

    Parameters
    ----------
    ps : ParameterSet
    family : {"vertical", "lateral", "torsion"}
        Mode family; torsion always has fork supports (False).
    """
    fields = BEARING_FIELDS.get(family)
    return fields is not None and fields[0] in ps


def _add_bearings(builder, P, ps, s, p_row, modal_mass, omegas, zeta, q_index, col,
                  family="vertical"):
    """Support coordinates ``u_s``, ``u_d`` of slot ``s`` in bending family ``family``, the
    bending springs along ``q_n = p_n - a_n u_s - b_n u_d`` and the bearing springs along
    ``u_a``, ``u_b``.

    Returns the bending coordinates ``q_n`` (expressions) and ``(u_s, u_d)``.
    """
    L = ps["guideway.span_length"]
    a, b, ms, md = bearing_coordinates(len(p_row))
    mg = P("guideway.mass_per_length")
    prefix = BEARING_PREFIX[family]
    q_index[s, col] = len(builder.q_sym)
    u_s, _ = builder.dof(f"beam_slot{s}_{prefix}_mean", ms * mg * L)
    q_index[s, col + 1] = len(builder.q_sym)
    u_d, _ = builder.dof(f"beam_slot{s}_{prefix}_tilt", md * mg * L)
    q_row = []
    for k, p in enumerate(p_row):
        q = p - float(a[k]) * u_s - float(b[k]) * u_d
        w = omegas[k]
        builder.spring_damper(q, modal_mass * w**2, 2.0 * zeta * w * modal_mass)
        q_row.append(q)
    k_b, c_b = (P(name) for name in BEARING_FIELDS[family])
    for u in (u_s - u_d, u_s + u_d):  # u_a (x = 0), u_b (x = L)
        builder.spring_damper(u, k_b, c_b)
    return q_row, (u_s, u_d)


def mean_deflection(slot_q, shapes, group, supports=None):
    """Mean beam deflection under load group ``group``: ``sum q_sk shape_sk`` [m].

    Parameters
    ----------
    slot_q : list of list of casadi.SX
        Modal (bending) coordinates [m] per window slot and mode (from
        :func:`add_beam_window`).
    shapes : dict
        Shape-function inputs keyed ``(group, slot, mode)`` (and ``(group, slot, "r0")``,
        ``"r1"`` on elastic bearings).
    group : str
        Load group name.
    supports : list of (casadi.SX, casadi.SX), optional
        Per slot the support coordinates ``(u_s, u_d)`` [m] of spans on elastic bearings
        (``shapes["supports"]``): adds ``u_s r0 + u_d (2 r1 - r0)``, the mean of
        ``(1 - x/L) u_a + (x/L) u_b``.
    """
    w = sum(q * shapes[group, s, k] for s, row in enumerate(slot_q) for k, q in enumerate(row))
    for s, (u_s, u_d) in enumerate(supports or ()):
        r0, r1 = shapes[group, s, "r0"], shapes[group, s, "r1"]
        w = w + u_s * r0 + u_d * (2.0 * r1 - r0)
    return w


def midspan_deflection(row, support=None):
    """Mid-span value of one slot: ``sum_k sin(k pi / 2) q_k`` (+ ``u_s`` on bearings) [m]."""
    mid = sum(midspan_factor(k + 1) * q for k, q in enumerate(row))
    return mid if support is None else mid + support[0]
