"""The Profile protocol and profile algebra (zero, sum, scaled, faded).

A *profile* maps the longitudinal guideway coordinate ``x`` [m] to a deviation
[m].  Everything the simulation layer needs from a profile is on
:class:`Profile` -- no caller switches on concrete classes:

* ``profile(x)`` -- deviation [m], vectorised over any shape;
* ``profile.derivative(x)`` -- the exact slope ``dz/dx`` [m/m];
* ``profile.is_smooth`` -- a smooth (C^1, band-limited) function that a cubic
  spline on a fine grid represents well; otherwise it is sampled piecewise
  linearly so that kinks and steps stay sharp;
* ``profile.is_zero`` -- identically zero (the ideal guideway);
* ``profile.shortest_wavelength`` -- shortest wavelength [m] it contains, or
  ``None`` if it has none (steps, kinks, tables);
* ``profile.knots()`` -- positions [m] of kinks (slope discontinuities) and
  table points, for choosing a sampling step;
* ``profile.to_dict()`` / :func:`profile_from_dict` -- provenance round trip.

A new profile type is one subclass in one module: set ``type_name``, implement
``__call__``, ``derivative``, ``to_dict`` and the classmethod ``from_dict``
(and override the properties above where the defaults do not hold); the
subclass registers itself for :func:`profile_from_dict`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity._checks import _as_float_array, _check_finite, _check_positive

__all__ = ["Profile", "ZeroProfile", "SumProfile", "ScaledProfile", "FadedProfile",
           "profile_from_dict", "profile_types"]

#: type name -> Profile subclass, filled by ``Profile.__init_subclass__``.
_PROFILE_TYPES: dict[str, type[Profile]] = {}


class Profile:
    """Base class (the protocol) of guideway irregularity profiles.

    A profile maps the longitudinal coordinate ``x`` [m] to a deviation [m].
    Profiles support ``p + q`` (:class:`SumProfile`), ``p.scaled(f)``
    (:class:`ScaledProfile`) and ``p.faded(start, length)``
    (:class:`FadedProfile`).

    Subclasses that set the class attribute ``type_name`` are registered for
    :func:`profile_from_dict`, which calls their ``from_dict`` classmethod.
    """

    #: Name of the type in ``to_dict()["type"]`` (``None``: not serialisable by type).
    type_name: ClassVar[str | None] = None

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        name = cls.__dict__.get("type_name")
        if name is not None:
            _PROFILE_TYPES[name] = cls

    def __call__(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """Deviation [m] at positions ``x`` [m] (same shape as ``x``)."""
        raise NotImplementedError

    def derivative(self, x: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        """Slope ``dz/dx`` [m/m, dimensionless] at positions ``x`` [m]."""
        raise NotImplementedError

    def grid_values(self, start: float, step: float, n: int, i0: int, i1: int) -> np.ndarray:
        """Deviations [m] at points ``i0 .. i1 - 1`` of the grid ``start + step * arange(n)``.

        The numbers ``self(start + step * np.arange(n))[i0:i1]`` gives, without evaluating
        the whole grid (a block of a long run samples only its part of the track).  The
        default evaluates the points one by one, which is that for a profile computed
        point by point; a profile whose values depend on the set of points evaluated
        together (the chirp z-transform of :class:`~hldesign.irregularity.HarmonicProfile`)
        overrides it.

        Parameters
        ----------
        start, step : float
            First point and spacing [m] of the grid.
        n : int
            Points of the whole grid.
        i0, i1 : int
            The part wanted, ``0 <= i0 < i1 <= n``.

        Returns
        -------
        numpy.ndarray
            ``(i1 - i0,)`` values [m].
        """
        return self(start + step * np.arange(i0, i1))

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """Return a JSON-serialisable description rebuilt by :func:`profile_from_dict`."""
        raise NotImplementedError

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Profile:  # pragma: no cover - abstract
        """Rebuild the profile from its :meth:`to_dict` (``d["type"] == cls.type_name``)."""
        raise NotImplementedError

    # -- what the simulation needs (defaults: a general, non-smooth profile) ---------
    @property
    def is_smooth(self) -> bool:
        """Whether a cubic spline on a fine grid represents the profile well (default False)."""
        return False

    @property
    def is_zero(self) -> bool:
        """Whether the profile is identically zero (default False)."""
        return False

    @property
    def shortest_wavelength(self) -> float | None:
        """Shortest wavelength [m] in the profile, ``None`` if it has no wavelength."""
        return None

    def knots(self) -> np.ndarray:
        """Positions [m] of kinks / table points (sorted; default none)."""
        return np.empty(0)

    # -- algebra --------------------------------------------------------------------
    def __add__(self, other: Profile) -> Profile:
        if not isinstance(other, Profile):
            return NotImplemented
        return SumProfile([self, other])

    def __radd__(self, other: Any) -> Profile:
        # allows sum([p1, p2, ...]) which starts from the integer 0
        if isinstance(other, (int, float)) and other == 0:
            return self
        if isinstance(other, Profile):
            return SumProfile([other, self])
        return NotImplemented

    def scaled(self, factor: float, length_scale: float = 1.0) -> Profile:
        """Return this profile multiplied by ``factor`` (dimensionless).

        Parameters
        ----------
        factor : float
            Amplitude factor (e.g. an irregularity gain or a model-scale factor).
        length_scale : float
            Factor on the longitudinal axis (wavelengths), default 1.

        Returns
        -------
        ScaledProfile
        """
        return ScaledProfile(self, factor, length_scale)

    def faded(self, start: float, length: float) -> Profile:
        """Return this profile faded in over ``[start, start + length]`` [m].

        Returns
        -------
        FadedProfile
        """
        return FadedProfile(self, start, length)


def profile_types() -> list[str]:
    """The registered profile type names (``to_dict()["type"]`` values)."""
    return sorted(_PROFILE_TYPES)


def profile_from_dict(d: dict[str, Any]) -> Profile:
    """Rebuild a profile from its ``to_dict()`` (provenance round trip).

    Parameters
    ----------
    d : dict
        Output of any profile's ``to_dict()``.  Synthesised harmonic profiles
        stored as a recipe are re-synthesised (identical, same seed).

    Returns
    -------
    Profile

    Raises
    ------
    ParameterError
        For an unknown type or missing/invalid fields.
    """
    if not isinstance(d, dict) or "type" not in d:
        raise ParameterError(f"profile dict must have a 'type' field, got {d!r}")
    kind = d["type"]
    cls = _PROFILE_TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ParameterError(
            f"unknown profile type {kind!r}; valid: {', '.join(profile_types())}")
    try:
        return cls.from_dict(d)
    except (KeyError, TypeError) as exc:
        raise ParameterError(
            f"{kind!r} profile dict is missing or has a bad field: {exc}"
        ) from None


class ZeroProfile(Profile):
    """The ideal guideway: zero deviation [m] and zero slope everywhere."""

    type_name = "zero"

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Return zeros [m] with the shape of ``x`` [m]."""
        return np.zeros_like(_as_float_array(x))

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Return zeros (dimensionless slope) with the shape of ``x`` [m]."""
        return np.zeros_like(_as_float_array(x))

    @property
    def is_smooth(self) -> bool:
        """True."""
        return True

    @property
    def is_zero(self) -> bool:
        """True."""
        return True

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "zero"}``."""
        return {"type": "zero"}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ZeroProfile:
        """Rebuild from ``{"type": "zero"}``."""
        return cls()

    def __repr__(self) -> str:
        return "ZeroProfile()"


def _min_wavelength(values: Iterable[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return min(known) if known else None


class SumProfile(Profile):
    """Sum of profiles (deviations [m] and slopes add).

    Parameters
    ----------
    terms : iterable of Profile
        The profiles to add; nested sums are flattened.
    """

    type_name = "sum"

    def __init__(self, terms: Iterable[Profile]) -> None:
        flat: list[Profile] = []
        for t in terms:
            if not isinstance(t, Profile):
                raise ParameterError(f"SumProfile: terms must be Profiles, got {t!r}")
            flat.extend(t.terms if isinstance(t, SumProfile) else [t])
        self.terms: tuple[Profile, ...] = tuple(flat)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Sum of the terms' deviations [m] at ``x`` [m]."""
        out = np.zeros_like(_as_float_array(x))
        for t in self.terms:
            out = out + t(x)
        return out

    def grid_values(self, start: float, step: float, n: int, i0: int, i1: int) -> np.ndarray:
        """:meth:`Profile.grid_values`: the sum of the terms' (same operations as a call)."""
        out = np.zeros(i1 - i0)
        for t in self.terms:
            out = out + t.grid_values(start, step, n, i0, i1)
        return out

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Sum of the terms' slopes [dimensionless] at ``x`` [m]."""
        out = np.zeros_like(_as_float_array(x))
        for t in self.terms:
            out = out + t.derivative(x)
        return out

    @property
    def is_smooth(self) -> bool:
        """Whether every term is smooth."""
        return all(t.is_smooth for t in self.terms)

    @property
    def is_zero(self) -> bool:
        """Whether every term is zero."""
        return all(t.is_zero for t in self.terms)

    @property
    def shortest_wavelength(self) -> float | None:
        """Shortest wavelength [m] of the (non-zero) terms."""
        return _min_wavelength(t.shortest_wavelength for t in self.terms if not t.is_zero)

    def knots(self) -> np.ndarray:
        """Union of the terms' knots [m]."""
        parts = [t.knots() for t in self.terms]
        return np.unique(np.concatenate(parts)) if parts else np.empty(0)

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "sum", "terms": [...]}``."""
        return {"type": "sum", "terms": [t.to_dict() for t in self.terms]}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SumProfile:
        """Rebuild from ``{"type": "sum", "terms": [...]}``."""
        return cls([profile_from_dict(t) for t in d["terms"]])

    def __repr__(self) -> str:
        return f"SumProfile({list(self.terms)!r})"


class ScaledProfile(Profile):
    """A profile scaled in amplitude and (optionally) length: ``f z(x / s)``.

    ``factor`` multiplies the deviation; ``length_scale`` stretches the
    longitudinal axis (every wavelength is multiplied by it).  A geometric
    similarity model at length scale ``phi`` is ``ScaledProfile(z, phi, phi)``
    (see :func:`hldesign.parameters.scaling.scale_profile`).

    Parameters
    ----------
    base : Profile
        The profile to scale.
    factor : float
        Amplitude factor (dimensionless).
    length_scale : float
        Factor on the longitudinal axis (dimensionless, > 0; default 1).
    """

    type_name = "scaled"

    def __init__(self, base: Profile, factor: float, length_scale: float = 1.0) -> None:
        if not isinstance(base, Profile):
            raise ParameterError(f"ScaledProfile: base must be a Profile, got {base!r}")
        self.base = base
        self.factor = _check_finite("factor", factor)
        self.length_scale = _check_positive("length_scale", length_scale)

    def _inner(self, x: np.ndarray) -> np.ndarray:
        return x if self.length_scale == 1.0 else _as_float_array(x) / self.length_scale

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Scaled deviation [m] at ``x`` [m]."""
        return self.factor * self.base(self._inner(x))

    def grid_values(self, start: float, step: float, n: int, i0: int, i1: int) -> np.ndarray:
        """:meth:`Profile.grid_values` (the base's on an unscaled axis; point by point on a
        stretched one)."""
        if self.length_scale != 1.0:
            return super().grid_values(start, step, n, i0, i1)
        return self.factor * self.base.grid_values(start, step, n, i0, i1)

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Scaled slope ``(f / s) z'(x / s)`` [dimensionless] at ``x`` [m]."""
        slope = self.base.derivative(self._inner(x))
        if self.length_scale == 1.0:
            return self.factor * slope
        return (self.factor / self.length_scale) * slope

    @property
    def is_smooth(self) -> bool:
        """Whether the base profile is smooth."""
        return self.base.is_smooth

    @property
    def is_zero(self) -> bool:
        """Whether the base is zero or the factor is 0."""
        return self.factor == 0.0 or self.base.is_zero

    @property
    def shortest_wavelength(self) -> float | None:
        """The base's shortest wavelength times ``length_scale`` [m]."""
        lam = self.base.shortest_wavelength
        return None if lam is None else lam * self.length_scale

    def knots(self) -> np.ndarray:
        """The base's knots times ``length_scale`` [m]."""
        return self.base.knots() * self.length_scale

    def scaled(self, factor: float, length_scale: float = 1.0) -> Profile:
        """Return the base profile scaled by ``self.factor * factor`` (lengths likewise)."""
        return ScaledProfile(self.base, self.factor * _check_finite("factor", factor),
                             self.length_scale * _check_positive("length_scale", length_scale))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "scaled", "factor", "base"}`` (and ``"length_scale"`` if not 1)."""
        d: dict[str, Any] = {"type": "scaled", "factor": self.factor, "base": self.base.to_dict()}
        if self.length_scale != 1.0:
            d["length_scale"] = self.length_scale
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ScaledProfile:
        """Rebuild from :meth:`to_dict`."""
        return cls(profile_from_dict(d["base"]), d["factor"], d.get("length_scale", 1.0))

    def __repr__(self) -> str:
        ls = f", length_scale={self.length_scale!r}" if self.length_scale != 1.0 else ""
        return f"ScaledProfile({self.base!r}, {self.factor!r}{ls})"


class FadedProfile(Profile):
    r"""A profile faded in smoothly: :math:`w(x)\,z(x)`.

    The weight is a half-cosine ramp, ``w = 0`` for ``x <= start``,
    ``w = (1 - cos(pi s)) / 2`` with ``s = (x - start) / length`` on the ramp
    and ``w = 1`` for ``x >= start + length``; ``w`` and its slope are
    continuous, so the faded profile is as smooth as ``z`` (C^1 at the ramp
    ends).  The slope is exact: :math:`w' z + w z'`.

    Parameters
    ----------
    profile : Profile
        The profile to fade in.
    start : float
        Position where the ramp begins [m] (the profile is zero before it).
    length : float
        Ramp length [m], > 0.
    """

    type_name = "faded"

    def __init__(self, profile: Profile, start: float, length: float) -> None:
        if not isinstance(profile, Profile):
            raise ParameterError(f"FadedProfile: profile must be a Profile, got {profile!r}")
        self.profile = profile
        self.start = _check_finite("start", start)
        self.length = _check_positive("length", length)

    def _s(self, x: np.ndarray) -> np.ndarray:
        return np.clip((_as_float_array(x) - self.start) / self.length, 0.0, 1.0)

    def weight(self, x: np.ndarray) -> np.ndarray:
        """The ramp ``w(x)`` (dimensionless) at ``x`` [m]."""
        return 0.5 * (1.0 - np.cos(math.pi * self._s(x)))

    def weight_slope(self, x: np.ndarray) -> np.ndarray:
        """``dw/dx`` [1/m] at ``x`` [m] (zero outside the ramp)."""
        return 0.5 * math.pi / self.length * np.sin(math.pi * self._s(x))

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Faded deviation ``w z`` [m] at ``x`` [m]."""
        return self.weight(x) * self.profile(x)

    def grid_values(self, start: float, step: float, n: int, i0: int, i1: int) -> np.ndarray:
        """:meth:`Profile.grid_values`: the ramp times the profile's."""
        x = start + step * np.arange(i0, i1)
        return self.weight(x) * self.profile.grid_values(start, step, n, i0, i1)

    def derivative(self, x: np.ndarray) -> np.ndarray:
        """Exact slope ``w' z + w z'`` [dimensionless] at ``x`` [m]."""
        return (self.weight_slope(x) * self.profile(x)
                + self.weight(x) * self.profile.derivative(x))

    @property
    def is_smooth(self) -> bool:
        """Whether the faded profile is smooth (as the profile; the ramp is C^1)."""
        return self.profile.is_smooth

    @property
    def is_zero(self) -> bool:
        """Whether the profile is zero."""
        return self.profile.is_zero

    @property
    def shortest_wavelength(self) -> float | None:
        """The profile's shortest wavelength [m] (the ramp, ``2 length``, is longer)."""
        lam = self.profile.shortest_wavelength
        return None if lam is None else min(lam, 2.0 * self.length)

    def knots(self) -> np.ndarray:
        """The profile's knots and the ramp ends [m]."""
        ends = np.array([self.start, self.start + self.length])
        return np.unique(np.concatenate([self.profile.knots(), ends]))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "faded", "start", "length", "profile"}``."""
        return {"type": "faded", "start": self.start, "length": self.length,
                "profile": self.profile.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FadedProfile:
        """Rebuild from :meth:`to_dict`."""
        return cls(profile_from_dict(d["profile"]), d["start"], d["length"])

    def __repr__(self) -> str:
        return f"FadedProfile({self.profile!r}, start={self.start!r}, length={self.length!r})"
