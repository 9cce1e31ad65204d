"""Magnet force capacity and the force demand of a run (per magnet set, vertical and lateral).

Capacity of one magnet set, from the law of its magnet (docs/model.md, "Magnet force
capacity"):

* **EMS** (``magnets="ems"``, and ``"linear"`` on a set with
  ``capacity.saturation_flux_density``, i.e. the linear equivalent of an attractive
  magnet).  With two air gaps in series the gap flux density is
  ``B = mu0 N i / (2 delta)``, so the force law of :mod:`hldesign.model.ems`,
  ``F = mu0 N^2 A i^2 / (4 delta^2)``, is ``F = B^2 A / mu0``: saturation caps it at
  ``F_sat = B_sat^2 A / mu0``.  The coil's largest current caps it at
  ``F_i = mu0 N^2 A i_max^2 / (4 delta0^2)`` at the nominal gap.  Vertical: the
  total (static + dynamic) force lies in ``[0, min(F_sat, F_i)]`` - an attractive
  magnet cannot push (a sign change is a violation).  Lateral: a guidance magnet
  of pole area ``A_g`` works at the levitation magnet's flux density (bias
  ``F0 A_g / A``, capacity ``F_cap A_g / A``), so its dynamic force ``f`` (the model's
  ``force_lateral``) lies in ``[-F0 A_g / A, (F_cap - F0) A_g / A]``: it cannot push
  either.  The largest coil
  voltage ``ems.max_voltage`` bounds the current's slew rate, not the force; EMS runs
  report the peak coil current and voltage against ``ems.max_current`` /
  ``ems.max_voltage``.
* **SC-EDS** (``magnets="eds"``, and ``"linear"`` on a set with ``[eds]`` and no
  saturation flux density).  Repulsion only: the lift lies in
  ``[0, F_c s(v) exp(-2 k (wheel_gap - delta0))]``, the steady lift at the gap where the
  landing wheels touch (:mod:`hldesign.model.eds`); the null-flux guidance force at the
  lateral clearance, ``K_inf s(v) c_lat``, bounds the lateral force.  A demand beyond
  these needs a gap beyond the clearance (contact), so for EDS the check is a
  consistency check of the force demand of a linear primary.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from hldesign.errors import ParameterError
from hldesign.model.eds import eds_lift_constants, speed_factor
from hldesign.model.ems import MU0

__all__ = ["ForceCapacity", "ForceReport", "magnet_capacity", "force_report",
           "capacity_of_model"]


@dataclass(frozen=True)
class ForceCapacity:
    """Force capacity of one magnet set.

    Attributes
    ----------
    law : str
        ``"ems"`` (attraction) or ``"eds"`` (repulsion).
    static_load : float
        Static load of one set [N].
    vertical : tuple[float, float]
        Admissible total (static + dynamic) levitation force ``(low, high)`` [N].
    lateral : tuple[float, float] or None
        Admissible dynamic guidance force ``(low < 0, high > 0)`` [N]; ``None`` if not given.
    derivation : dict
        The numbers the capacity comes from (SI units).
    """

    law: str
    static_load: float
    vertical: tuple
    lateral: tuple | None
    derivation: dict = field(default_factory=dict)


def _law(values: Mapping, magnets: str) -> str | None:
    if magnets in ("ems", "eds"):
        return magnets
    if values.get("capacity.saturation_flux_density") is not None:
        return "ems"
    if values.get("eds.design_speed") is not None:
        return "eds"
    return None


def magnet_capacity(values: Mapping, magnets: str = "linear", n_sides: int = 1,
                    speed: float | None = None) -> ForceCapacity | None:
    """Capacity of one magnet set from the parameter values.

    Parameters
    ----------
    values : Mapping[str, float]
        Dotted parameter values (``ParameterSet.flat()`` or a result's parameters).
    magnets : {"linear", "ems", "eds"}
        Primary model of the run.
    n_sides : int
        Magnet sets per frame (2 in the 3-D layout): per-frame values are split.
    speed : float, optional
        Run speed [m/s] (EDS capacity; default ``eds.design_speed``).

    Returns
    -------
    ForceCapacity or None
        ``None`` when the set has no capacity data.
    """
    law = _law(values, magnets)
    if law is None:
        return None
    g = values["environment.gravity"]
    F0 = g * (0.5 * values["vehicle.carbody_mass"] + values["vehicle.frame_mass"]) / n_sides
    if law == "ems":
        B = values.get("capacity.saturation_flux_density")
        A = values.get("capacity.levitation_pole_area", values.get("ems.pole_area"))
        if B is None or A is None:
            raise ParameterError(
                "an EMS force capacity needs capacity.saturation_flux_density and a pole area "
                "(capacity.levitation_pole_area or ems.pole_area)")
        f_sat = B**2 * A / MU0
        der = {"saturation_flux_density_T": B, "pole_area_m2": A, "saturation_force_N": f_sat}
        cap = f_sat
        i_max, N = values.get("ems.max_current"), values.get("ems.turns")
        if i_max is not None and N is not None:
            d0 = values["magnets.nominal_vertical_gap"]
            f_i = MU0 * N**2 * A * i_max**2 / (4.0 * d0**2)
            der |= {"max_current_A": i_max, "current_limited_force_N": f_i}
            cap = min(cap, f_i)
        lateral = None
        Ag = values.get("capacity.guidance_pole_area")
        if Ag is not None:
            # the guidance magnet works at the levitation magnet's flux densities: bias
            # F0 A_g / A (the same operating point, hence the same stiffness per area)
            bias, cap_g = F0 * Ag / A, cap * Ag / A
            lateral = (-bias, cap_g - bias)
            der |= {"guidance_pole_area_m2": Ag, "guidance_bias_force_N": bias,
                    "guidance_capacity_N": cap_g}
        return ForceCapacity("ems", F0, (0.0, cap), lateral, der)
    v_d, v_c = values["eds.design_speed"], values["eds.characteristic_speed"]
    v = v_d if speed is None else float(speed)
    k_lev = values["primary.vertical_stiffness"] / n_sides
    F_c, k = eds_lift_constants(F0, k_lev, v_d, v_c)
    opening = values["eds.wheel_gap"] - values["magnets.nominal_vertical_gap"]
    hi = F_c * speed_factor(v, v_c) * math.exp(-2.0 * k * opening)
    k_g = values["primary.lateral_stiffness"] / n_sides * speed_factor(v, v_c) / speed_factor(
        v_d, v_c)
    lat = k_g * values["magnets.lateral_clearance"]
    der = {"speed_m_s": v, "lift_at_wheel_gap_N": hi, "guidance_stiffness_N_m": k_g,
           "guidance_at_clearance_N": lat}
    return ForceCapacity("eds", F0, (0.0, hi), (-lat, lat), der)


def capacity_of_model(model, speed: float | None = None) -> ForceCapacity | None:
    """:func:`magnet_capacity` of a built model (its parameter set and options)."""
    ps = model.parameter_set
    if ps is None:
        return None
    values = ps.flat() | dict(zip(model.parameter_names, np.asarray(model.parameter_values,
                                                                    dtype=float)))
    n = 2 if model.options.get("layout") == "3d" else 1
    return magnet_capacity(values, model.options.get("magnets", "linear"), n, speed)


def _range(result, name):
    if name in result.channels:
        x = np.asarray(result.channels[name], dtype=float)
        return float(np.min(x)), float(np.max(x))
    st = (result.statistics or {}).get(name)
    if st is None:
        return None
    return float(st["min"]), float(st["max"])


@dataclass
class ForceReport:
    """Force demand of a run against the capacity of each magnet set.

    Attributes
    ----------
    capacity : ForceCapacity or None
    sets : dict[str, dict]
        Per set and direction (``"vertical"``, ``"lateral"``): ``min_N``, ``max_N``
        (total force for vertical, dynamic for lateral), ``low_N``, ``high_N``
        (capacity), ``usage`` (largest demand / capacity, >= 1 exceeds),
        ``sign_change`` (vertical: total force below zero), ``exceeded``.
    extra : dict
        EMS: peak coil current / voltage against ``ems.max_current`` /
        ``ems.max_voltage``.  The current limit is a force limit and counts in
        :attr:`any_exceedance`; the voltage is reported (the model's current loop has
        no voltage saturation, so its demand is information, not a force violation).
    """

    capacity: ForceCapacity | None
    sets: dict
    extra: dict = field(default_factory=dict)

    @property
    def any_exceedance(self) -> bool:
        """Whether any set's force demand leaves its capacity (or changes sign)."""
        return any(d["exceeded"] for s in self.sets.values() for d in s.values()) or any(
            e["exceeded"] for k, e in self.extra.items() if k != "voltage")

    @property
    def worst(self):
        """``(set, direction, entry)`` of the largest usage, or ``None``."""
        rows = [(s, k, d) for s, dd in self.sets.items() for k, d in dd.items()]
        return max(rows, key=lambda r: r[2]["usage"], default=None)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        cap = self.capacity
        return {"any_exceedance": self.any_exceedance,
                "law": None if cap is None else cap.law,
                "static_load_N": None if cap is None else cap.static_load,
                "derivation": {} if cap is None else dict(cap.derivation),
                "sets": self.sets, "coil": self.extra}

    def table(self) -> str:
        """Text table: per set and direction the force range, capacity and usage."""
        if self.capacity is None:
            return "no magnet force capacity in the parameter set"
        F0 = self.capacity.static_load
        lines = [f"magnet force demand vs capacity ({self.capacity.law.upper()} law, static "
                 f"load {F0 / 1e3:.1f} kN per set)",
                 f"{'set':<14} {'dir':<9} {'min[kN]':>9} {'max[kN]':>9} {'cap[kN]':>17} "
                 f"{'usage':>7} {'flag':>10}"]
        for s, dd in self.sets.items():
            for k, d in dd.items():
                flag = ("SIGN" if d.get("sign_change") else "EXCEEDED") if d["exceeded"] else "ok"
                lines.append(f"{s:<14} {k:<9} {d['min_N'] / 1e3:>9.1f} {d['max_N'] / 1e3:>9.1f} "
                             f"{d['low_N'] / 1e3:>8.1f}..{d['high_N'] / 1e3:<7.1f} "
                             f"{d['usage']:>7.3f} {flag:>10}")
        for k, e in self.extra.items():
            unit = "A" if k == "current" else "V"
            note = " (demand of the unsaturated current loop)" if k == "voltage" else ""
            lines.append(f"coil {k}: peak {e['peak']:.4g} {unit} of {e['limit']:.4g} {unit} "
                         f"({'EXCEEDED' if e['exceeded'] else 'ok'}){note}")
        return "\n".join(lines)


def _magnet_force_range(result, name: str, direction: str, mset: str):
    """(min, max) of the magnet force ``name`` [N], the landing-wheel force taken out of a
    vertical history; None when the result holds neither history nor statistics."""
    rng = _range(result, name)
    if rng is None:
        return None
    wheel = f"force_wheel_{mset}"
    if direction == "vertical" and wheel in result.channels and name in result.channels:
        f = np.asarray(result.channels[name]) - np.asarray(result.channels[wheel])
        return float(f.min()), float(f.max())
    return rng


def _vertical_entry(cap, lo: float, hi: float) -> dict:
    """Vertical force range ``[lo, hi]`` [N] against the capacity, with the unloading."""
    low, high = cap.vertical
    F0 = cap.static_load
    unloading = (F0 - lo) / (F0 - low)
    return {"min_N": lo, "max_N": hi, "low_N": low, "high_N": high,
            "peak_over_capacity": hi / high, "unloading": float(unloading),
            "usage": float(max(hi / high, unloading)),
            "sign_change": bool(lo < low),
            "exceeded": bool(hi > high or lo < low)}


def _lateral_entry(cap, lo: float, hi: float) -> dict | None:
    """Lateral force range ``[lo, hi]`` [N] against the capacity (None: no lateral one)."""
    if cap.lateral is None:
        return None
    low, high = cap.lateral
    usage = max(hi / high, lo / low)
    return {"min_N": lo, "max_N": hi, "low_N": low, "high_N": high,
            "peak_over_capacity": float(usage), "usage": float(usage),
            "sign_change": bool(lo < low) and cap.law == "ems",
            "exceeded": bool(usage > 1.0)}


def _coil_extremes(result, values: dict, names: list) -> dict:
    """Peak coil current [A] and voltage [V] against the EMS limits, where both exist."""
    extra = {}
    for kind, limit_name in (("current", "ems.max_current"), ("voltage", "ems.max_voltage")):
        limit = values.get(limit_name)
        chans = [c for c in names if c.startswith(f"{kind}_")]
        if limit is None or not chans:
            continue
        peak = max(result.peak(c) for c in chans)
        extra[kind] = {"peak": float(peak), "limit": float(limit),
                       "exceeded": bool(peak > limit)}
    return extra


def force_report(result) -> ForceReport:
    """Force demand of a :class:`~hldesign.simulation.SimulationResult` against capacity.

    Vertical: the total magnet force ``force_vertical_<set>`` (without the landing-wheel
    force of an EDS run) against ``[low, high]``; lateral: ``force_lateral_<set>``.
    Per entry ``peak_over_capacity`` = ``max / high`` (vertical) or
    ``max(max / high, min / low)`` (lateral); vertical also ``unloading`` =
    ``(F0 - min) / (F0 - low)`` (1 when the total force reaches the sign change of an
    attractive / repulsive magnet); ``usage`` is the larger, >= 1 is flagged.
    """
    md = result.metadata
    values = dict(md.get("structural") or {}) | dict(md.get("parameters") or {})
    opts = md.get("options") or {}
    n = 2 if opts.get("layout") == "3d" else 1
    try:
        cap = magnet_capacity(values, opts.get("magnets", "linear"), n, md.get("speed_m_s"))
    except KeyError:
        cap = None
    sets: dict = {}
    if cap is None:
        return ForceReport(None, sets)
    names = list(result.channels) + list(result.statistics or {})
    for name in dict.fromkeys(names):
        for direction in ("vertical", "lateral"):
            prefix = f"force_{direction}_"
            if not name.startswith(prefix):
                continue
            mset = name[len(prefix):]
            rng = _magnet_force_range(result, name, direction, mset)
            if rng is None:
                continue
            entry = (_vertical_entry(cap, *rng) if direction == "vertical" else
                     _lateral_entry(cap, *rng))
            if entry is not None:
                sets.setdefault(mset, {})[direction] = entry
    extra = _coil_extremes(result, values, names)
    return ForceReport(cap, sets, extra)
