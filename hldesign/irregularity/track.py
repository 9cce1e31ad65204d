"""A guideway's vertical profile and lateral alignment, and irregularities by name."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hldesign.errors import ParameterError
from hldesign.irregularity._checks import _check_seed
from hldesign.irregularity.harmonic import HarmonicProfile, synthesize
from hldesign.irregularity.profile import (
    FadedProfile,
    Profile,
    SumProfile,
    ZeroProfile,
    profile_from_dict,
)
from hldesign.irregularity.shapes import LinearProfile
from hldesign.irregularity.spectra import (
    GermanHighSpeedPSD,
    canonical_track_name,
    track_names,
    track_spectra,
)

__all__ = ["TrackIrregularity", "make_irregularity", "IRREGULARITY_HELP", "irregularity_names",
           "LONG_WAVE_SPLIT", "LONG_WAVE_COMPONENTS", "synthesize_band"]

#: Bands reaching beyond this wavelength [m] are synthesised in two sub-bands: the usual
#: comb (``n_components``) up to it and :data:`LONG_WAVE_COMPONENTS` cosines from it to
#: ``wavelength_max``.  One linear comb over 1-1000 m has its spacing 3.1e-3 rad/m set by
#: the short waves, which leaves 5 cosines above 300 m: the band's variance (3.1 mm
#: r.m.s. of the German-low vertical profile's 4.9 mm) sits in the same five wavelengths
#: (800, 571, 444, 364, 308 m) in every realisation, hardly a random process.
LONG_WAVE_SPLIT = 300.0
LONG_WAVE_COMPONENTS = 400
#: Seed offset of the long-wave sub-band (disjoint from every ``2 seed (+1)`` stream).
_LONG_SEED = 2**40


def synthesize_band(psd, seed: int, wavelength_min: float, wavelength_max: float,
                    n_components: int = 2000, gain: float = 1.0) -> Profile:
    """Random profile of ``psd`` over a band [m], split at :data:`LONG_WAVE_SPLIT`.

    Bands up to the split are exactly :func:`synthesize` (unchanged realisations);
    longer bands add a second comb of :data:`LONG_WAVE_COMPONENTS` cosines over
    ``[LONG_WAVE_SPLIT, wavelength_max]`` (seed ``2**40 + seed``), so that the long
    waves carry their spectral variance.  Both parts record their band in ``to_dict``.
    """
    if wavelength_max <= LONG_WAVE_SPLIT or wavelength_min >= LONG_WAVE_SPLIT:
        return synthesize(psd, seed=seed, wavelength_min=wavelength_min,
                          wavelength_max=wavelength_max, n_components=n_components, gain=gain)
    short = synthesize(psd, seed=seed, wavelength_min=wavelength_min,
                       wavelength_max=LONG_WAVE_SPLIT, n_components=n_components, gain=gain)
    long = synthesize(psd, seed=_LONG_SEED + int(seed), wavelength_min=LONG_WAVE_SPLIT,
                      wavelength_max=wavelength_max, n_components=LONG_WAVE_COMPONENTS,
                      gain=gain)
    return SumProfile([short, long])


def _fade(profile: Profile, start: float, length: float) -> FadedProfile:
    """Fade ``profile`` in; synthesised long-wave combs (band from :data:`LONG_WAVE_SPLIT`
    on, :func:`synthesize_band`) are first detrended at ``start`` (value and slope
    removed), so the ramp does not turn a long wave's local offset (3 mm r.m.s. for German
    low, 300-1000 m) into a settlement.  Other profiles are faded as before."""
    terms = profile.terms if isinstance(profile, SumProfile) else (profile,)
    long = [t for t in terms if isinstance(t, HarmonicProfile) and t.synthesis
            and t.synthesis["wavelength_min"] >= LONG_WAVE_SPLIT]  # the long-wave combs
    if not long:
        return FadedProfile(profile, start, length)
    x0 = float(start)
    lin = [LinearProfile(-float(sum(t(x0) for t in long)),
                         -float(sum(t.derivative(x0) for t in long)), x0)]
    return FadedProfile(SumProfile(list(terms) + lin), start, length)

#: Accepted irregularity names (for ``--help`` texts).
IRREGULARITY_HELP = (
    "german-low | german-high (German high-speed spectra, low / high interference), "
    "fra-N with N = 1..6 (FRA track class N), none (ideal guideway)"
)

@dataclass(frozen=True)
class TrackIrregularity:
    """Vertical profile and lateral alignment of a guideway.

    Parameters
    ----------
    vertical : Profile
        Vertical profile z(x) [m] of ``x`` [m].
    lateral : Profile
        Lateral alignment y(x) [m] of ``x`` [m].
    """

    vertical: Profile = field(default_factory=ZeroProfile)
    lateral: Profile = field(default_factory=ZeroProfile)

    def __post_init__(self) -> None:
        for nm in ("vertical", "lateral"):
            if not isinstance(getattr(self, nm), Profile):
                raise ParameterError(
                    f"TrackIrregularity: {nm} must be a Profile, got {getattr(self, nm)!r}"
                )

    @classmethod
    def none(cls) -> TrackIrregularity:
        """Return the ideal guideway (both profiles zero)."""
        return cls(ZeroProfile(), ZeroProfile())

    @classmethod
    def from_psd(
        cls,
        level: str = "low",
        seed: int = 0,
        wavelength_min: float = 1.0,
        wavelength_max: float = 300.0,
        n_components: int = 2000,
        gain: float = 1.0,
    ) -> TrackIrregularity:
        """Random vertical profile and alignment from the German high-speed spectra.

        The vertical profile uses ``GermanHighSpeedPSD(level, "vertical")`` with
        seed ``2 * seed`` and the alignment ``GermanHighSpeedPSD(level,
        "alignment")`` with seed ``2 * seed + 1``.  Distinct seeds give
        independent ``numpy.random.default_rng`` streams, and no two values of
        ``seed`` share a stream (so the alignment of one run is never a scaled
        copy of the vertical profile of another: both spectra have the same
        shape).  The derived seeds are recorded in :meth:`to_dict`.

        Parameters
        ----------
        level : {"low", "high"}
            Interference level (the track names ``"german-low"`` / ``"german-high"``
            are accepted too; other tracks: :func:`make_irregularity`).
        seed : int
            Non-negative master seed.
        wavelength_min, wavelength_max : float
            Wavelength band [m]; beyond :data:`LONG_WAVE_SPLIT` (300 m) the long waves
            get their own comb (:func:`synthesize_band`).
        n_components : int
            Cosines per profile (of the band up to 300 m).
        gain : float
            Amplitude factor (dimensionless) on both profiles.

        Returns
        -------
        TrackIrregularity
        """
        _check_seed(seed)
        track = canonical_track_name(level) if isinstance(level, str) else None
        if track is not None and track.startswith("german-"):
            level = track.split("-", 1)[1]
        elif track is not None:
            raise ParameterError(f"from_psd builds German spectra; for {level!r} use "
                                 f"make_irregularity({level!r}, seed)")
        kw = dict(
            wavelength_min=wavelength_min,
            wavelength_max=wavelength_max,
            n_components=n_components,
            gain=gain,
        )
        vertical = synthesize_band(GermanHighSpeedPSD(level, "vertical"), 2 * int(seed), **kw)
        lateral = synthesize_band(GermanHighSpeedPSD(level, "alignment"), 2 * int(seed) + 1,
                                  **kw)
        return cls(vertical, lateral)

    @property
    def is_zero(self) -> bool:
        """Whether both profiles are identically zero (the ideal guideway)."""
        return self.vertical.is_zero and self.lateral.is_zero

    @property
    def is_faded(self) -> bool:
        """Whether both profiles are already faded in (made by :meth:`faded`)."""
        return all(isinstance(p, FadedProfile) or p.is_zero
                   for p in (self.vertical, self.lateral)) and not self.is_zero

    @property
    def shortest_wavelength(self) -> float | None:
        """Shortest wavelength [m] of the non-zero profiles (``None`` if none has one)."""
        lams = [p.shortest_wavelength for p in (self.vertical, self.lateral)
                if not p.is_zero and p.shortest_wavelength is not None]
        return min(lams) if lams else None

    def faded(self, start: float, length: float) -> TrackIrregularity:
        """Both profiles faded in over ``[start, start + length]`` [m] (:class:`FadedProfile`).

        Sub-bands of waves >= :data:`LONG_WAVE_SPLIT` are detrended at ``start`` before
        the ramp (value and slope there removed by a :class:`LinearProfile`).

        Parameters
        ----------
        start : float
            Where the half-cosine ramp begins [m]; both profiles are zero before it.
        length : float
            Ramp length [m], > 0.

        Returns
        -------
        TrackIrregularity
        """
        return TrackIrregularity(_fade(self.vertical, start, length),
                                 _fade(self.lateral, start, length))

    def __add__(self, other: TrackIrregularity) -> TrackIrregularity:
        """Superpose two tracks (e.g. random track + deterministic events): profiles add."""
        if not isinstance(other, TrackIrregularity):
            return NotImplemented
        return TrackIrregularity(self.vertical + other.vertical, self.lateral + other.lateral)

    def band(self) -> dict:
        """``{"vertical": [min, max], "lateral": [min, max]}`` [m] of the synthesised
        (harmonic) parts, ``None`` for a profile without random waves."""
        return {"vertical": _band(self.vertical), "lateral": _band(self.lateral)}

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"vertical": ..., "lateral": ...}`` of the profiles' ``to_dict()``."""
        return {"vertical": self.vertical.to_dict(), "lateral": self.lateral.to_dict()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrackIrregularity:
        """Rebuild from :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            ``{"vertical": profile-dict, "lateral": profile-dict}``.

        Returns
        -------
        TrackIrregularity
        """
        try:
            return cls(profile_from_dict(d["vertical"]), profile_from_dict(d["lateral"]))
        except (KeyError, TypeError) as exc:
            raise ParameterError(f"TrackIrregularity dict is missing field {exc}") from None

def _band(p):
    """Union of the synthesis bands [m] inside a profile tree (``None`` if none)."""
    d = p.to_dict() if not p.is_zero else {}
    lo, hi = [], []

    def walk(x):
        if isinstance(x, dict):
            r = x.get("synthesis") if x.get("type") == "harmonic" else None
            if r:
                lo.append(r["wavelength_min"])
                hi.append(r["wavelength_max"])
            for v in x.values():
                walk(v)
        elif isinstance(x, list):
            for v in x:
                walk(v)

    walk(d)
    return [min(lo), max(hi)] if lo else None


def irregularity_names() -> list[str]:
    """Names accepted by :func:`make_irregularity` (canonical; aliases also work)."""
    return track_names() + ["none"]

def make_irregularity(name, seed: int = 1, wavelength_min: float = 1.0,
                      wavelength_max: float = 300.0, n_components: int = 2000):
    """Guideway irregularity (vertical profile and lateral alignment) by name.

    Parameters
    ----------
    name : str or TrackIrregularity or None
        ``"german-low"``, ``"german-high"`` (German high-speed spectra),
        ``"fra-1"`` ... ``"fra-6"`` (FRA track classes), ``"none"`` / ``None``
        (ideal guideway), or a ready :class:`TrackIrregularity` (returned
        unchanged).  Aliases of :func:`~hldesign.irregularity.canonical_track_name`
        (``"low"``, ``"fra5"``, ...) are accepted.
    seed : int
        Non-negative master seed; the vertical profile uses ``2 seed`` and the
        alignment ``2 seed + 1`` (as :meth:`TrackIrregularity.from_psd`).
    wavelength_min, wavelength_max : float
        Synthesised wavelength band [m].
    n_components : int
        Cosines per profile.

    Returns
    -------
    TrackIrregularity

    Raises
    ------
    ParameterError
        Unknown name or invalid seed.
    """
    if isinstance(name, TrackIrregularity):
        return name
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    key = "none" if name is None else str(name).strip().lower()
    if key == "none":
        return TrackIrregularity.none()
    track = canonical_track_name(key)
    if track is None:
        raise ParameterError(f"unknown irregularity {name!r}; use {IRREGULARITY_HELP}")
    kw = dict(wavelength_min=wavelength_min, wavelength_max=wavelength_max,
              n_components=n_components)
    vertical, alignment = track_spectra(track)
    return TrackIrregularity(vertical=synthesize_band(vertical, 2 * seed, **kw),
                             lateral=synthesize_band(alignment, 2 * seed + 1, **kw))
