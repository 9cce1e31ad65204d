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

__all__ = ["SineProfile", "SettlementStep", "PierSettlement", "CosineBump", "SpanJoints",
           "LinearProfile"]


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


@dataclass(frozen=True)
class CosineBump(Profile):
    """A single raised-cosine bump of ``height`` and ``length`` starting at ``at``.

    ``z = (height / 2) (1 - cos(2 pi s))`` with ``s = (x - at) / length`` in ``[0, 1]``,
    zero elsewhere: value and slope continuous (the curvature jumps at the ends), so a
    cubic spline on the simulation's grid represents it (``is_smooth``; the fused kernel
    runs it).  A negative ``height`` is a dip.

    Parameters
    ----------
    at : float
        Start of the bump [m].
    height : float
        Peak deviation [m].
    length : float
        Bump length [m], > 0 (its shortest wavelength).
    """

    type_name = "cosine_bump"

    at: float
    height: float
    length: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "at", _check_finite("at", self.at))
        object.__setattr__(self, "height", _check_finite("height", self.height))
        object.__setattr__(self, "length", _check_positive("length", self.length))

    def _s(self, x):
        return (_as_float_array(x) - self.at) / self.length

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        s = self._s(x)
        inside = (s >= 0.0) & (s <= 1.0)
        return np.where(inside, 0.5 * self.height * (1.0 - np.cos(2.0 * math.pi * s)), 0.0)

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope ``(pi h / l) sin(2 pi s)`` [dimensionless] at ``x`` [m]."""
        s = self._s(x)
        inside = (s >= 0.0) & (s <= 1.0)
        return np.where(inside, math.pi * self.height / self.length
                        * np.sin(2.0 * math.pi * s), 0.0)

    @property
    def is_smooth(self) -> bool:
        """True (C^1; sampled at ``length / 20`` or finer)."""
        return True

    @property
    def is_zero(self) -> bool:
        """Whether the height is 0."""
        return self.height == 0.0

    @property
    def shortest_wavelength(self) -> float:
        """The bump length [m]."""
        return self.length

    def knots(self) -> np.ndarray:
        """The bump ends [m] (the curvature jumps there)."""
        return np.array([self.at, self.at + self.length])

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CosineBump:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["at"], d["height"], d["length"])

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "cosine_bump", "at", "height", "length"}``."""
        return {"type": "cosine_bump", "at": self.at, "height": self.height,
                "length": self.length}


class SpanJoints(Profile):
    """Steps and angular kinks at the span joints of an elevated guideway.

    Joint ``j`` stands at ``x_j = start + j span_length`` (``j = 0 .. n_spans``).

    * **Step**: at each joint in ``joints`` (default every joint) the deck level jumps by
      ``step`` [m], alternating in sign (``+, -, +, ...`` by joint index), so the level
      stays within ``[0, step]`` (a bearing / shim misfit, not a staircase).  The jump is
      a half-cosine ramp of ``ramp_length`` [m] centred on the joint (value and slope
      continuous; the slope peaks at ``pi step / (2 ramp_length)``).
    * **Kink**: every span deck has the parabolic camber
      ``(kink span_length / 2) s (1 - s)`` (``s`` along the span), so the slope jumps by
      ``kink`` [rad] at every interior joint (``kink / 2`` at the two end joints) and the
      deck is ``kink span_length / 8`` off at mid-span (creep / thermal camber of
      concrete spans: positive ``kink`` hogs the spans, the joints are the low points).

    Not smooth (slope jumps at the joints): the simulation samples it piecewise linearly
    (1 cm or half the knot spacing) on the schedule path, so kinks and steps stay sharp;
    the magnets' length averages them as the real magnets do.

    Parameters
    ----------
    span_length : float
        Span length [m], > 0.
    n_spans : int
        Number of spans (the profile is zero outside ``[start, start + n_spans L]``).
    step : float
        Step height at a joint [m].
    kink : float
        Angular kink at a joint [rad].
    start : float
        Position of joint 0 [m].
    ramp_length : float
        Length of the step ramps [m] (default 0.1 m), > 0 and below ``span_length / 2``.
    joints : sequence of int, optional
        Joints with a step (default all ``0 .. n_spans``).
    """

    type_name = "span_joints"

    def __init__(self, span_length: float, n_spans: int, step: float = 0.0,
                 kink: float = 0.0, start: float = 0.0, ramp_length: float = 0.1,
                 joints: Sequence[int] | None = None) -> None:
        self.span_length = _check_positive("span_length", span_length)
        if isinstance(n_spans, bool) or int(n_spans) != n_spans or n_spans < 1:
            raise ParameterError(f"SpanJoints: n_spans must be an integer >= 1, got {n_spans!r}")
        self.n_spans = int(n_spans)
        self.step = _check_finite("step", step)
        self.kink = _check_finite("kink", kink)
        self.start = _check_finite("start", start)
        self.ramp_length = _check_positive("ramp_length", ramp_length)
        if self.ramp_length >= 0.5 * self.span_length:
            raise ParameterError(f"SpanJoints: ramp_length {ramp_length!r} m must be below half "
                                 f"the span ({self.span_length:g} m)")
        js = range(self.n_spans + 1) if joints is None else joints
        js = sorted({int(j) for j in js})
        if js and (js[0] < 0 or js[-1] > self.n_spans):
            raise ParameterError(f"SpanJoints: joints must be in 0..{self.n_spans}, got {js}")
        self.joints = tuple(js)
        self._xj = self.start + self.span_length * np.array(self.joints, dtype=float)
        self._sign = np.array([1.0 if j % 2 == 0 else -1.0 for j in self.joints])

    def _ramps(self, x):
        s = np.clip((x[..., None] - self._xj) / self.ramp_length + 0.5, 0.0, 1.0)
        return s

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        xa = _as_float_array(x)
        out = np.zeros(xa.shape)
        if self.step and self._xj.size:
            s = self._ramps(xa)
            out = out + self.step * np.sum(self._sign * 0.5 * (1.0 - np.cos(math.pi * s)), -1)
        if self.kink:
            u = (xa - self.start) / self.span_length
            inside = (u >= 0.0) & (u <= self.n_spans)
            f = u - np.floor(u)
            out = out + np.where(inside, 0.5 * self.kink * self.span_length * f * (1 - f), 0.0)
        return out

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Slope [dimensionless] at ``x`` [m] (right-continuous at the joints)."""
        xa = _as_float_array(x)
        out = np.zeros(xa.shape)
        if self.step and self._xj.size:
            s = self._ramps(xa)
            out = out + self.step * np.sum(self._sign * 0.5 * math.pi / self.ramp_length
                                           * np.sin(math.pi * s), -1)
        if self.kink:
            u = (xa - self.start) / self.span_length
            inside = (u >= 0.0) & (u < self.n_spans)
            f = u - np.floor(u)
            out = out + np.where(inside, 0.5 * self.kink * (1 - 2 * f), 0.0)
        return out

    @property
    def is_zero(self) -> bool:
        """Whether neither steps nor kinks are set."""
        return (self.step == 0.0 or not self.joints) and self.kink == 0.0

    def knots(self) -> np.ndarray:
        """Joints (kinks) and step-ramp ends [m]."""
        parts = [self.start + self.span_length * np.arange(self.n_spans + 1)]
        if self.step:
            parts += [self._xj - 0.5 * self.ramp_length, self._xj + 0.5 * self.ramp_length]
        return np.unique(np.concatenate(parts))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SpanJoints:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["span_length"], d["n_spans"], d.get("step", 0.0), d.get("kink", 0.0),
                   d.get("start", 0.0), d.get("ramp_length", 0.1), d.get("joints"))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "span_joints", "span_length", "n_spans", "step", "kink", ...}``."""
        return {"type": "span_joints", "span_length": self.span_length, "n_spans": self.n_spans,
                "step": self.step, "kink": self.kink, "start": self.start,
                "ramp_length": self.ramp_length, "joints": list(self.joints)}

    def __repr__(self) -> str:
        return (f"SpanJoints(span_length={self.span_length!r}, n_spans={self.n_spans}, "
                f"step={self.step!r}, kink={self.kink!r}, start={self.start!r})")


@dataclass(frozen=True)
class LinearProfile(Profile):
    """``offset + slope (x - origin)`` [m]: a constant grade (used to detrend long waves)."""

    type_name = "linear"

    offset: float
    slope: float
    origin: float = 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Deviation [m] at ``x`` [m]."""
        return self.offset + self.slope * (_as_float_array(x) - self.origin)

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """The constant slope [dimensionless]."""
        return np.full(_as_float_array(x).shape, float(self.slope))

    @property
    def is_smooth(self) -> bool:
        """True."""
        return True

    @property
    def is_zero(self) -> bool:
        """Whether offset and slope are 0."""
        return self.offset == 0.0 and self.slope == 0.0

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> LinearProfile:
        """Rebuild from :meth:`to_dict`."""
        return cls(d["offset"], d["slope"], d.get("origin", 0.0))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "linear", "offset", "slope", "origin"}``."""
        return {"type": "linear", "offset": float(self.offset), "slope": float(self.slope),
                "origin": float(self.origin)}
