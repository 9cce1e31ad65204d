"""Parameters of the reduced-scale (1/10) hardware-in-the-loop rig model.

Canonical names follow docs/rig.md ("Logs"); design values are
the reduced-scale column of seed 001 Table 1, read from the parameter set
``krri2021_reduced`` (:func:`design_values`), the one source of the rig's
numbers (the dataclass defaults equal them; a test checks it).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, fields, replace

from hldesign._cache import registered_function
from hldesign.errors import ParameterError

__all__ = ["CANONICAL_NAMES", "RigParameters", "DESIGN_SET", "design_values", "gravity"]

#: Canonical parameter names a fit reports (spec "Canonical parameter names").
CANONICAL_NAMES = (
    "m_carbody", "m_bogie", "k_secondary", "c_secondary", "k_primary", "loadcell_gain",
)

#: Parameter set holding the rig's design values.
DESIGN_SET = "krri2021_reduced"


@functools.lru_cache(maxsize=4)
def _design_set():
    from hldesign.parameters import load_parameter_set

    return load_parameter_set(DESIGN_SET)


def design_values(direction: str) -> dict[str, float]:
    """Design values of the rig in ``direction`` from :data:`DESIGN_SET` (SI units).

    ``m_carbody`` = vehicle.carbody_mass [kg], ``m_bogie`` = vehicle.frame_mass
    [kg], ``k_secondary`` = secondary.<direction>_stiffness [N/m], ``k_primary``
    = primary.<direction>_stiffness [N/m], ``unit_offset`` =
    vehicle.frame_half_spacing [m], ``carbody_length`` = vehicle.carbody_length [m].
    """
    if direction not in ("vertical", "lateral"):
        raise ParameterError(
            f"RigParameters.design: direction must be 'vertical' or 'lateral', "
            f"got {direction!r}")
    ps = _design_set()
    return {"m_carbody": ps["vehicle.carbody_mass"], "m_bogie": ps["vehicle.frame_mass"],
            "k_secondary": ps[f"secondary.{direction}_stiffness"],
            "k_primary": ps[f"primary.{direction}_stiffness"],
            "unit_offset": ps["vehicle.frame_half_spacing"],
            "carbody_length": ps["vehicle.carbody_length"]}


def gravity() -> float:
    """Gravitational acceleration of :data:`DESIGN_SET` [m/s^2]."""
    return float(_design_set()["environment.gravity"])


def __getattr__(name):  # DESIGN_VALUES kept for old callers, now derived from the set
    if name == "DESIGN_VALUES":
        return {d: {k: v for k, v in design_values(d).items()
                    if k in ("m_carbody", "m_bogie", "k_secondary", "k_primary")}
                for d in ("vertical", "lateral")}
    raise AttributeError(name)


@dataclass(frozen=True)
class RigParameters:
    """Parameters of the rig model in one direction (SI units).

    Parameters
    ----------
    m_carbody : float
        Car-body mass [kg].
    m_bogie : float
        Mass of each virtual bogie [kg].
    k_secondary : float
        Stiffness of each secondary suspension unit in the log's direction [N/m].
    c_secondary : float
        Viscous damping of each secondary suspension unit [N s/m].
    k_primary : float
        Levitation (vertical) or guidance (lateral) stiffness of the virtual
        bogie [N/m].
    loadcell_gain : float
        Measured force / true suspension force [-].
    unit_offset : float
        Distance of each suspension unit from the car-body centre [m] (units
        at +-``unit_offset``).
    carbody_length : float
        Length of the uniform plate giving the pitch/yaw inertia
        ``m_carbody * carbody_length**2 / 12`` [m].
    platform_omega : float
        Natural angular frequency of the platform's command following [rad/s].
    platform_zeta : float
        Damping ratio of the platform's command following [-].
    controller_period : float
        Period of the platform controller and of the log samples [s].
    """

    m_carbody: float = 10.0
    m_bogie: float = 9.0
    k_secondary: float = 12500.0
    c_secondary: float = 125.0
    k_primary: float = 5340.0
    loadcell_gain: float = 1.0
    unit_offset: float = 0.9
    carbody_length: float = 2.6
    platform_omega: float = 2.0 * math.pi * 20.0
    platform_zeta: float = 0.7
    controller_period: float = 1e-3

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ParameterError(
                        f"RigParameters.{f.name}: not a number: {value!r}") from None
                object.__setattr__(self, f.name, value)
            if not math.isfinite(value) or value <= 0:
                raise ParameterError(
                    f"RigParameters.{f.name}: must be positive and finite, got {value!r}")
        if self.unit_offset > self.carbody_length / 2:   # e.g. 900 (mm typed for m)
            raise ParameterError(
                f"RigParameters.unit_offset = {self.unit_offset:g} m puts the bogie units "
                f"outside the car body (carbody_length = {self.carbody_length:g} m: at most "
                f"{self.carbody_length / 2:g} m); lengths are in m")

    @property
    def inertia(self) -> float:
        """Car-body pitch (vertical) or yaw (lateral) inertia [kg m^2]."""
        return self.m_carbody * self.carbody_length**2 / 12.0

    @classmethod
    def design(cls, direction: str = "vertical", **overrides) -> RigParameters:
        """Seed 001 Table 1 reduced-scale values for ``direction`` (from :data:`DESIGN_SET`).

        ``c_secondary`` defaults to the seed's guess, 1 % of ``k_secondary``
        (125 N s/m vertical, 17.4 N s/m lateral).

        Parameters
        ----------
        direction : {"vertical", "lateral"}
            Direction of motion.
        **overrides
            Field values replacing the design values.

        Raises
        ------
        ParameterError
            For an unknown direction or field, or an invalid value.
        """
        values = design_values(direction)
        values["c_secondary"] = 0.01 * values["k_secondary"]
        values["loadcell_gain"] = 1.0
        base = cls(**values)
        return base.replace(**overrides) if overrides else base

    def replace(self, **overrides) -> RigParameters:
        """Return a copy with some fields replaced (validated)."""
        names = {f.name for f in fields(self)}
        unknown = sorted(set(overrides) - names)
        if unknown:
            raise ParameterError(
                f"RigParameters: unknown parameter(s) {unknown}; known: {sorted(names)}")
        return replace(self, **overrides)

    def to_dict(self) -> dict[str, float]:
        """Return all fields as a plain ``dict`` (SI units)."""
        return asdict(self)

    def canonical(self) -> dict[str, float]:
        """Return only the canonical (identifiable) parameters."""
        return {k: getattr(self, k) for k in CANONICAL_NAMES}

registered_function("rig.parameters._design_set", _design_set)
