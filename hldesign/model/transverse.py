"""Which transverse (lateral-bending and torsion) span modes the options select.

A leaf of :mod:`hldesign.model`: the guideway component and the capsule builder both
ask it, so neither imports the other.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from hldesign.errors import ParameterError

if TYPE_CHECKING:
    from hldesign.parameters import ParameterSet

__all__ = ["TRANSVERSE_FIELDS", "has_transverse_data", "resolve_transverse_modes"]

#: Fields a parameter set needs for laterally bending and twisting spans.
TRANSVERSE_FIELDS = ("guideway.lateral_second_moment_of_area", "guideway.shear_modulus",
                     "guideway.torsion_constant", "guideway.torsional_inertia",
                     "guideway.guidance_height")


def has_transverse_data(ps: ParameterSet) -> bool:
    """Whether ``ps`` describes laterally bending and twisting spans (all of
    :data:`TRANSVERSE_FIELDS`)."""
    return all(f in ps for f in TRANSVERSE_FIELDS)


def resolve_transverse_modes(ps: ParameterSet, guideway, modes_per_span,
                             transverse_modes_per_span) -> int:
    """Lateral-bending and torsion modes per span the options select [-].

    ``None``: ``modes_per_span`` when the guideway is flexible and ``ps`` has the
    transverse fields, else 0 (laterally rigid spans); an integer is checked.
    """
    n = transverse_modes_per_span
    if n is not None and not (isinstance(n, int) and not isinstance(n, bool) and n >= 0):
        raise ParameterError(
            f"transverse_modes_per_span = {n!r} must be an integer >= 0 (0: laterally rigid "
            "spans)")
    if guideway != "flexible":
        return 0
    if n is None:
        return modes_per_span if has_transverse_data(ps) else 0
    if n > 0 and not has_transverse_data(ps):
        missing = [f for f in TRANSVERSE_FIELDS if f not in ps]
        raise ParameterError(
            f"{ps.source}: transverse_modes_per_span = {n} (laterally bending, twisting spans) "
            f"needs {', '.join(missing)}, which parameter set {ps.name!r} does not define "
            "(use transverse_modes_per_span=0 for laterally rigid spans)")
    return n
