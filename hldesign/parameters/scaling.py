"""Similarity scaling of parameter sets and results (seed 001 eqs. 1-2).

The law keeps density and gravity: with length factor ``phi`` (model / full),
velocity and time scale by ``sqrt(phi)``, mass and force by ``phi**3``,
stiffness by ``phi**2``, damping by ``phi**2.5``, moments of inertia by
``phi**5``, frequency by ``phi**-0.5`` and acceleration by 1.
"""

from __future__ import annotations

import math

from hldesign.errors import ParameterError
from hldesign.parameters.parameter_set import ParameterSet
from hldesign.parameters.schema import SCHEMA

__all__ = ["SCALE_EXPONENTS", "UNSCALABLE_FIELDS", "ScaledProfile", "scale_factor",
           "scale_parameter_set",
           "scale_profile", "scale_quantity", "scale_time_series"]

#: Exponent of ``phi`` by SI unit, derived from length = phi, mass = phi^3, time = phi^0.5.
SCALE_EXPONENTS: dict[str, float] = {
    "m": 1.0,
    "kg": 3.0,
    "kg m^2": 5.0,
    "kg m": 4.0,  # kg m^2 per m (torsional inertia per length)
    "kg/m": 2.0,
    "N/m": 2.0,
    "N s/m": 2.5,
    "N": 3.0,
    "Pa": 1.0,
    "m^2": 2.0,
    "m^4": 4.0,
    "m/s": 0.5,
    "m/s^2": 0.0,
    "s": 0.5,
    "Hz": -0.5,
    "rad/s": -0.5,
    "1/m": -1.0,
    "s/m": -0.5,
    "-": 0.0,
    "1": 0.0,
    "T": 0.5,  # force B^2 A / mu0 ~ phi^3 with A ~ phi^2
}

#: Quantities a similarity law cannot carry (electrical design is redone at each scale).
_UNSCALABLE_SECTIONS = frozenset({"ems"})
#: Single fields it cannot carry: the voice-coil data of ``[actuator]`` (the force the
#: coils make scales, their constant and current are the rig's own design).
UNSCALABLE_FIELDS = frozenset({"actuator.force_constant", "actuator.current_limit",
                               "actuator.coils_vertical", "actuator.coils_lateral"})


def scale_factor(unit: str, phi: float) -> float:
    """Return the factor by which a quantity in ``unit`` scales for length factor ``phi``."""
    if not (phi > 0 and math.isfinite(phi)):
        raise ParameterError(f"length scale factor phi = {phi!r} must be a positive number")
    try:
        return phi ** SCALE_EXPONENTS[unit]
    except KeyError:
        raise ParameterError(f"no similarity exponent for unit {unit!r}") from None


def scale_quantity(value, unit: str, phi: float):
    """Scale a value (or numpy array) of ``unit`` by the similarity law."""
    return value * scale_factor(unit, phi)


def scale_parameter_set(ps: ParameterSet, phi: float, name: str | None = None) -> ParameterSet:
    """Return the parameter set of the model at length scale ``phi`` (model / original).

    Parameters
    ----------
    ps : ParameterSet
        The original (e.g. full-scale) set.
    phi : float
        Length scale factor, e.g. 0.1 for a 1/10 model; 10 goes back up.
    name : str, optional
        Name of the new set (default ``f"{ps.name}_x{phi:g}"``).

    Notes
    -----
    Counts (span count) and dimensionless ratios are kept.  The EMS section and
    the voice-coil fields of ``[actuator]`` (:data:`UNSCALABLE_FIELDS`) are dropped:
    coil and controller data do not follow a mechanical similarity law.
    """
    values = {}
    for section, table in ps.values.items():
        if section in _UNSCALABLE_SECTIONS:
            continue
        values[section] = {
            key: value * scale_factor(SCHEMA[section][key].unit, phi)
            for key, value in table.items() if f"{section}.{key}" not in UNSCALABLE_FIELDS
        }
    assumptions = {k: v for k, v in ps.assumptions.items()
                   if k.split(".")[0] not in _UNSCALABLE_SECTIONS
                   and k not in UNSCALABLE_FIELDS}
    meta = dict(ps.meta) | {"scaled_from": ps.name, "scale": f"{phi:g}"}
    return ParameterSet(name=name or f"{ps.name}_x{phi:g}", values=values,
                        assumptions=assumptions, meta=meta, source=f"{ps.source} scaled x{phi:g}")


def scale_profile(profile, phi: float):
    """A track profile at model scale: ``z'(x') = phi * z(x' / phi)``.

    Amplitude and wavelength both scale by ``phi``; at the scaled speed
    (``v' = sqrt(phi) v``) the time axis scales by ``sqrt(phi)`` (seed 001 §3.1:
    "amplitude reduced to 1/10 and time period to 1/sqrt(10)").  The slope is
    unchanged (both axes scale by ``phi``).

    Parameters
    ----------
    profile : hldesign.irregularity.Profile
        Full-scale profile ``z(x)`` [m].
    phi : float
        Length scale factor (model / full).

    Returns
    -------
    hldesign.irregularity.ScaledProfile
        ``ScaledProfile(profile, factor=phi, length_scale=phi)``, a real
        :class:`~hldesign.irregularity.Profile` (accepted by
        :class:`~hldesign.irregularity.TrackIrregularity`).
    """
    from hldesign.irregularity import ScaledProfile

    scale_factor("m", phi)  # validates phi
    return ScaledProfile(profile, float(phi), float(phi))


def ScaledProfile(profile, phi: float):  # noqa: N802 - kept name of the old class
    """Deprecated name of :func:`scale_profile` (returns an irregularity ``ScaledProfile``)."""
    return scale_profile(profile, phi)


def scale_time_series(t, values, unit: str, phi: float):
    """Scale a time history: time by ``sqrt(phi)``, values by the law for ``unit``.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Scaled time [s] and values.
    """
    import numpy as np

    return np.asarray(t) * scale_factor("s", phi), np.asarray(values) * scale_factor(unit, phi)
