"""Rig parameters from a general parameter set (e.g. ``krri2021_reduced``)."""

from __future__ import annotations

from dataclasses import fields

from hldesign.errors import ParameterError
from hldesign.parameters import load_parameter_set
from hldesign.rig.parameters import RigParameters

__all__ = ["rig_parameters_from_set"]


def rig_parameters_from_set(parameters="krri2021_reduced", direction: str = "vertical",
                            set_overrides: dict | None = None, **overrides) -> RigParameters:
    """Map a parameter set onto the rig model's canonical parameters.

    ``m_carbody`` = vehicle.carbody_mass, ``m_bogie`` = vehicle.frame_mass,
    ``k_secondary``/``c_secondary`` = secondary.<direction>_stiffness/_damping,
    ``k_primary`` = primary.<direction>_stiffness, ``unit_offset`` =
    vehicle.frame_half_spacing, ``carbody_length`` = vehicle.carbody_length.
    A secondary damping of zero in the set (unknown) becomes the seed's guess,
    1 % of the stiffness, unless ``c_secondary`` is given.

    ``set_overrides`` (``{"section.key": value}``) change the parameter set first,
    validated as in every command; ``**overrides`` (canonical names) the rig
    parameters after the mapping.
    """
    if direction not in ("vertical", "lateral"):
        raise ParameterError(f"direction = {direction!r} must be 'vertical' or 'lateral'")
    ps = load_parameter_set(parameters, set_overrides or None)
    c = ps[f"secondary.{direction}_damping"] or 0.01 * ps[f"secondary.{direction}_stiffness"]
    values = {
        "m_carbody": ps["vehicle.carbody_mass"],
        "m_bogie": ps["vehicle.frame_mass"],
        "k_secondary": ps[f"secondary.{direction}_stiffness"],
        "c_secondary": c,
        "k_primary": ps[f"primary.{direction}_stiffness"],
        "unit_offset": ps["vehicle.frame_half_spacing"],
        "carbody_length": ps["vehicle.carbody_length"],
    }
    known = {f.name for f in fields(RigParameters)}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ParameterError(f"unknown rig parameter(s) {', '.join(unknown)}; known: "
                             + ", ".join(sorted(known)))
    values.update(overrides)
    return RigParameters(**values)
