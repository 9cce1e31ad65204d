"""Guideway irregularities: vertical profile and lateral alignment.

A *profile* is a function of the longitudinal guideway coordinate ``x`` [m]
returning the deviation of the running surface from its ideal position [m]
(vertical profile: positive up; lateral alignment: positive to the left, by the
convention of the caller).  Every profile is a :class:`Profile`: vectorised
(``profile(x)`` for an array of any shape), with an exact slope
``profile.derivative(x)`` [dimensionless, m/m] -- needed for gap rates
``v * dz/dx`` --, the properties the simulation needs (``is_smooth``,
``is_zero``, ``shortest_wavelength``, ``knots()``) and a ``to_dict()`` that
records everything needed to rebuild it (:func:`profile_from_dict`),
including the random seed of synthesised profiles.

The simulation engine evaluates one profile at the current position of every
magnet; a rear magnet at ``x - d`` therefore sees the front magnet's input
delayed by ``d / v`` automatically.

The package is split by job; every public name is importable from here:

* :mod:`~hldesign.irregularity.spectra` -- spectra and their names
  (:class:`GermanHighSpeedPSD`, :class:`FRAPSD`, :func:`get_psd`);
* :mod:`~hldesign.irregularity.profile` -- the :class:`Profile` protocol and
  profile algebra (:class:`ZeroProfile`, :class:`SumProfile`,
  :class:`ScaledProfile`, :class:`FadedProfile`) and
  :func:`profile_from_dict`;
* :mod:`~hldesign.irregularity.harmonic` -- sums of cosines and
  :func:`synthesize` (spectral representation);
* :mod:`~hldesign.irregularity.shapes` -- :class:`SineProfile`,
  :class:`SettlementStep`, :class:`PierSettlement`;
* :mod:`~hldesign.irregularity.tabulated` -- measured profiles from CSV files;
* :mod:`~hldesign.irregularity.track` -- :class:`TrackIrregularity` and
  :func:`make_irregularity` (irregularities by name).

Spectra
-------
All spectra are one-sided power spectral densities in the spatial angular
frequency ``Omega`` [rad/m], ``S(Omega)`` in m^2/(rad/m), so that the variance
of the profile is ``integral_0^inf S(Omega) dOmega`` [m^2].

* :class:`GermanHighSpeedPSD` -- the German high-speed track spectra (low and
  high interference), vertical profile and alignment.
* :class:`FRAPSD` -- the US Federal Railroad Administration track classes 1-6.

Random profiles are synthesised by the spectral representation method
(:func:`synthesize`): a sum of cosines with amplitudes from the spectrum and
random phases drawn from ``numpy.random.default_rng(seed)``.
"""

from hldesign.irregularity.harmonic import HarmonicProfile, synthesize
from hldesign.irregularity.profile import (
    FadedProfile,
    Profile,
    ScaledProfile,
    SumProfile,
    ZeroProfile,
    profile_from_dict,
    profile_types,
)
from hldesign.irregularity.shapes import (
    CosineBump,
    LinearProfile,
    PierSettlement,
    SettlementStep,
    SineProfile,
    SpanJoints,
)
from hldesign.irregularity.spectra import (
    FRAPSD,
    GermanHighSpeedPSD,
    Spectrum,
    canonical_track_name,
    get_psd,
    psd_from_dict,
    psd_names,
    track_names,
    track_spectra,
)
from hldesign.irregularity.tabulated import TabulatedProfile
from hldesign.irregularity.track import (
    IRREGULARITY_HELP,
    TrackIrregularity,
    irregularity_names,
    make_irregularity,
)

__all__ = [
    "Spectrum",
    "GermanHighSpeedPSD",
    "FRAPSD",
    "get_psd",
    "psd_names",
    "psd_from_dict",
    "track_names",
    "canonical_track_name",
    "track_spectra",
    "Profile",
    "ZeroProfile",
    "HarmonicProfile",
    "SineProfile",
    "SettlementStep",
    "PierSettlement",
    "CosineBump",
    "SpanJoints",
    "LinearProfile",
    "TabulatedProfile",
    "SumProfile",
    "ScaledProfile",
    "FadedProfile",
    "TrackIrregularity",
    "synthesize",
    "profile_from_dict",
    "profile_types",
    "make_irregularity",
    "irregularity_names",
    "IRREGULARITY_HELP",
]
