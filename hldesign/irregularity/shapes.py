"""Deterministic profiles: a sine, a settlement step, pier settlements."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity._checks import _as_float_array, _check_finite, _check_positive
from hldesign.irregularity.profile import Profile

__all__ = ["SineProfile", "SettlementStep", "PierSettlement"]


@dataclass(frozen=True)
class SineProfile(Profile):
    """Single harmonic ``amplitude * sin(2 pi x / wavelength + phase)``.

    Parameters
    ----------
    amplitude : float
        Amplitude [m].
    wavelength : float
        Wavelength [m], > 0.
    phase : float
        Phase [rad].
    """

    type_name = "sine"

    amplitude: float
    wavelength: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _check_finite("amplitude", self.amplitude))
        object.__setattr__(self, "wavelength", _check_positive("wavelength", self.wavelength))
        object.__setattr__(self, "phase", _check_finite("phase", self.phase))

    @property
    def wavenumber(self) -> float:
        """Spatial angular frequency ``2 pi / wavelength`` [rad/m]."""
        return 2.0 * math.pi / self.wavelength

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        return self.amplitude * np.sin(self.wavenumber * _as_float_array(x) + self.phase)

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope [dimensionless] at ``x`` [m]."""
        k = self.wavenumber
        return self.amplitude * k * np.cos(k * _as_float_array(x) + self.phase)

    @property
    def is_smooth(self) -> bool:
        """True."""
        return True

    @property
    def is_zero(self) -> bool:
        """Whether the amplitude is 0."""
        return self.amplitude == 0.0

    @property
    def shortest_wavelength(self) -> float:
        """The wavelength [m]."""
        return self.wavelength

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SineProfile:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["amplitude"], d["wavelength"], d.get("phase", 0.0))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "sine", "amplitude", "wavelength", "phase"}``."""
        return {
            "type": "sine",
            "amplitude": self.amplitude,
            "wavelength": self.wavelength,
            "phase": self.phase,
        }


@dataclass(frozen=True)
class SettlementStep(Profile):
    """Smooth step of ``height`` centred at ``position`` (span-to-span settlement).

    ``z = 0`` for ``x <= position - ramp_length/2``, ``z = height`` for
    ``x >= position + ramp_length/2`` and a half-cosine ramp
    ``height * (1 - cos(pi * s)) / 2``, ``s = (x - position)/ramp_length + 1/2``
    in between; value and slope are continuous.

    Parameters
    ----------
    position : float
        Centre of the ramp [m].
    height : float
        Step height [m] (deviation after the step minus before).
    ramp_length : float
        Length of the cosine ramp [m], > 0.
    """

    type_name = "settlement_step"

    position: float
    height: float
    ramp_length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _check_finite("position", self.position))
        object.__setattr__(self, "height", _check_finite("height", self.height))
        object.__setattr__(self, "ramp_length", _check_positive("ramp_length", self.ramp_length))

    def _s(self, x: np.ndarray) -> np.ndarray:
        return np.clip((_as_float_array(x) - self.position) / self.ramp_length + 0.5, 0.0, 1.0)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        return self.height * 0.5 * (1.0 - np.cos(math.pi * self._s(x)))

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope [dimensionless] at ``x`` [m] (zero outside the ramp)."""
        s = self._s(x)
        return self.height * 0.5 * math.pi / self.ramp_length * np.sin(math.pi * s)

    def knots(self) -> np.ndarray:
        """The ramp ends [m] (the curvature jumps there)."""
        return np.array([self.position - 0.5 * self.ramp_length,
                         self.position + 0.5 * self.ramp_length])

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SettlementStep:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["position"], d["height"], d["ramp_length"])

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "settlement_step", "position", "height", "ramp_length"}``."""
        return {
            "type": "settlement_step",
            "position": self.position,
            "height": self.height,
            "ramp_length": self.ramp_length,
        }


class _PiecewiseLinear(Profile):
    """Linear interpolation through knots ``(xk, zk)``; shared by two profiles."""

    _xk: np.ndarray
    _zk: np.ndarray

    def knots(self) -> np.ndarray:
        """The interpolation knots [m]."""
        return self._xk

    def _interp(self, x: np.ndarray, left: float, right: float) -> np.ndarray:
        return np.interp(_as_float_array(x), self._xk, self._zk, left=left, right=right)

    def _slope(self, x: np.ndarray) -> np.ndarray:
        xa = _as_float_array(x)
        slopes = np.diff(self._zk) / np.diff(self._xk)
        # segment j covers [xk[j], xk[j+1]); right-continuous at the knots
        j = np.searchsorted(self._xk, xa, side="right") - 1
        inside = (j >= 0) & (j < slopes.size)
        out = np.zeros(xa.shape, dtype=float)
        out[inside] = slopes[j[inside]]
        # the last knot itself belongs to the last segment
        at_end = xa == self._xk[-1]
        out[at_end] = slopes[-1]
        return out


class PierSettlement(_PiecewiseLinear):
    """Piecewise-linear profile through pier settlements.

    Pier ``j`` stands at ``x = j * span_length`` and the profile passes through
    ``settlements[j]`` there, linear in between (each span deck is straight);
    before the first and after the last pier the end values are held, so the
    profile is continuous everywhere.

    Parameters
    ----------
    span_length : float
        Span length [m], > 0.
    settlements : sequence of float
        Deviation at each pier [m] (same sign convention as the profile, i.e. a
        settling pier has a negative vertical value); at least 2 piers.
    """

    type_name = "pier_settlement"

    def __init__(self, span_length: float, settlements: Sequence[float]) -> None:
        self.span_length = _check_positive("span_length", span_length)
        z = np.array(settlements, dtype=float).ravel()
        if z.size < 2:
            raise ParameterError(
                f"PierSettlement: settlements needs at least 2 piers, got {z.size}"
            )
        if not np.all(np.isfinite(z)):
            raise ParameterError("PierSettlement: settlements contain non-finite values")
        z.setflags(write=False)
        self.settlements = z
        self._zk = z
        self._xk = np.arange(z.size) * self.span_length

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        return self._interp(x, left=self._zk[0], right=self._zk[-1])

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope [dimensionless] of the span containing ``x`` [m] (0 outside)."""
        return self._slope(x)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PierSettlement:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["span_length"], d["settlements"])

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "pier_settlement", "span_length", "settlements"}``."""
        return {
            "type": "pier_settlement",
            "span_length": self.span_length,
            "settlements": self.settlements.tolist(),
        }

    def __repr__(self) -> str:
        return f"PierSettlement(span_length={self.span_length!r}, settlements={self.settlements!r})"
