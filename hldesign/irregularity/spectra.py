"""Spectra: one-sided spatial PSDs of track irregularity and their names.

Naming scheme (one for everything): a *track* name is ``"german-low"``,
``"german-high"`` or ``"fra-1"`` .. ``"fra-6"``; the spectrum of one of its
components is ``"<track>-vertical"`` or ``"<track>-alignment"`` (lateral
alignment).  Accepted aliases: ``"low"`` / ``"high"`` for the German tracks,
``"lateral"`` for ``"alignment"``, ``"fraN"`` / ``"fra-class-N"`` for
``"fra-N"`` (:func:`canonical_track_name`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from hldesign.errors import ParameterError
from hldesign.irregularity._checks import _as_float_array

__all__ = ["Spectrum", "GermanHighSpeedPSD", "FRAPSD", "get_psd", "psd_names", "psd_from_dict",
           "track_names", "canonical_track_name", "track_spectra"]

_COMPONENTS = ("vertical", "alignment")



class Spectrum:
    """Base class of one-sided spatial power spectral densities.

    Subclasses implement ``__call__(omega)`` returning ``S(omega)`` in
    m^2/(rad/m) for ``omega`` in rad/m, a ``name`` usable with :func:`get_psd`
    and ``to_dict()``.
    """

    name: str

    def __call__(self, omega: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - abstract
        """Return a JSON-serialisable description (``"type"`` and the constants)."""
        raise NotImplementedError


#: German high-speed spectra: roughness coefficients A [m^2 rad/m] (= m rad)
#: by interference level and component.
_GERMAN_A = {
    "low": {"vertical": 4.032e-7, "alignment": 2.119e-7},
    "high": {"vertical": 1.080e-6, "alignment": 6.125e-7},
}
_GERMAN_OMEGA_C = 0.8246  # rad/m
_GERMAN_OMEGA_R = 0.0206  # rad/m


@dataclass(frozen=True)
class GermanHighSpeedPSD(Spectrum):
    r"""German high-speed track irregularity spectrum (vertical or alignment).

    .. math::

        S(\Omega) = \frac{A\,\Omega_c^2}{(\Omega^2 + \Omega_r^2)(\Omega^2 + \Omega_c^2)}

    with ``Omega_c = 0.8246 rad/m``, ``Omega_r = 0.0206 rad/m`` and the
    roughness coefficient ``A`` [m^2 rad/m, i.e. m rad]:

    =================  ==========  ==========
    interference       A_v         A_a
    =================  ==========  ==========
    low                4.032e-7    2.119e-7
    high               1.080e-6    6.125e-7
    =================  ==========  ==========

    ``Omega`` is the spatial angular frequency [rad/m] and ``S`` is a
    one-sided PSD in m^2/(rad/m).  At ``Omega -> 0`` it tends to
    ``A / Omega_r**2``; above ``Omega_c`` it falls as ``Omega**-4``.

    Source: the German high-speed ("low/high interference") track spectra of
    the Deutsche Bundesbahn, as given in the DB IC-Express technical design
    assignment (Southwest Jiaotong University, 1993) and F. Wang, *Vehicle
    System Dynamics* (China Railway Publishing House, 1994), both references
    of X. Lei, *High Speed Railway Track Dynamics* (Springer, 2017), ch. 5
    "Track Irregularity Power Spectrum and Numerical Simulation",
    doi:10.1007/978-981-10-2039-1_5.  The constants (A_v, A_a, Omega_c,
    Omega_r, units m^2 rad/m and rad/m) were cross-checked against several
    independent public implementations, which agree.

    Parameters
    ----------
    level : {"low", "high"}
        Interference level (``"low"`` = good track, ``"high"`` = poorer).
    component : {"vertical", "alignment"}
        Vertical profile (``A_v``) or lateral alignment (``A_a``).

    Raises
    ------
    ParameterError
        If ``level`` or ``component`` is not one of the values above.
    """

    level: str = "low"
    component: str = "vertical"

    def __post_init__(self) -> None:
        if self.level not in _GERMAN_A:
            raise ParameterError(
                f"GermanHighSpeedPSD: level must be one of {sorted(_GERMAN_A)}, got {self.level!r}"
            )
        if self.component not in _COMPONENTS:
            raise ParameterError(
                f"GermanHighSpeedPSD: component must be one of {list(_COMPONENTS)}, "
                f"got {self.component!r}"
            )

    @property
    def name(self) -> str:
        """Registry name, e.g. ``"german-low-vertical"``."""
        return f"german-{self.level}-{self.component}"

    @property
    def roughness(self) -> float:
        """Roughness coefficient ``A`` [m^2 rad/m]."""
        return _GERMAN_A[self.level][self.component]

    @property
    def omega_c(self) -> float:
        """Corner frequency ``Omega_c`` [rad/m]."""
        return _GERMAN_OMEGA_C

    @property
    def omega_r(self) -> float:
        """Low-frequency corner ``Omega_r`` [rad/m]."""
        return _GERMAN_OMEGA_R

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        """Evaluate the PSD.

        Parameters
        ----------
        omega : array_like
            Spatial angular frequency [rad/m], any shape.

        Returns
        -------
        numpy.ndarray
            ``S(omega)`` [m^2/(rad/m)], same shape as ``omega``.
        """
        w2 = _as_float_array(omega) ** 2
        wc2 = self.omega_c**2
        return self.roughness * wc2 / ((w2 + self.omega_r**2) * (w2 + wc2))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "german", "level", "component", "name", constants}``."""
        return {
            "type": "german",
            "name": self.name,
            "level": self.level,
            "component": self.component,
            "A_m2_rad_per_m": self.roughness,
            "omega_c_rad_per_m": self.omega_c,
            "omega_r_rad_per_m": self.omega_r,
        }


#: FRA track classes: (A_v, A_a) in cm^2 rad/m.  Omega_c = 0.8245 rad/m for all.
_FRA_A_CM2 = {
    1: (1.2107, 3.3634),
    2: (1.0181, 1.2107),
    3: (0.6816, 0.4128),
    4: (0.5376, 0.3027),
    5: (0.2095, 0.0762),
    6: (0.0339, 0.0339),
}
_FRA_OMEGA_C = 0.8245  # rad/m
_FRA_K = 0.25
_CM2_TO_M2 = 1.0e-4


@dataclass(frozen=True)
class FRAPSD(Spectrum):
    r"""US FRA track-class irregularity spectrum (vertical profile or alignment).

    .. math::

        S(\Omega) = \frac{k\,A\,\Omega_c^2}{\Omega^2 (\Omega^2 + \Omega_c^2)},
        \qquad k = 0.25,\; \Omega_c = 0.8245\ \mathrm{rad/m}

    ``Omega`` [rad/m], ``S`` one-sided in m^2/(rad/m).  The table gives ``A`` in
    cm^2 rad/m; it is converted to SI exactly (1 cm^2 = 1e-4 m^2):

    =====  ==========  ==========
    class  A_v         A_a
    =====  ==========  ==========
    1      1.2107      3.3634
    2      1.0181      1.2107
    3      0.6816      0.4128
    4      0.5376      0.3027
    5      0.2095      0.0762
    6      0.0339      0.0339
    =====  ==========  ==========

    (cm^2 rad/m).  Class 6 is the best (smoothest) track.  The spectrum is
    singular at ``Omega = 0``; it is only meaningful over a finite wavelength
    band (the FRA fits cover roughly 1.5-300 m).

    Source: A. Hamid, K. Rasmussen, M. Baluja, T.-L. Yang, *Analytical
    Descriptions of Track Geometry Variations*, Federal Railroad
    Administration final report (work May 1976 - July 1981; FRA eLibrary
    L16793), in the form commonly tabulated e.g. by V. K. Garg and
    R. V. Dukkipati, *Dynamics of Railway Vehicle Systems* (Academic Press,
    1984).  The A_v column and Omega_c were cross-checked against an
    independent public implementation; the A_a column could not be
    cross-checked there and is the standard table as recalled -- verify
    against the report before relying on FRA alignment results.

    Parameters
    ----------
    track_class : int
        FRA track class, 1 (worst) to 6 (best).
    component : {"vertical", "alignment"}
        Vertical profile (``A_v``) or lateral alignment (``A_a``).

    Raises
    ------
    ParameterError
        If ``track_class`` or ``component`` is invalid.
    """

    track_class: int = 6
    component: str = "vertical"

    def __post_init__(self) -> None:
        tc = self.track_class
        if isinstance(tc, bool) or not isinstance(tc, (int, np.integer)) or tc not in _FRA_A_CM2:
            raise ParameterError(
                f"FRAPSD: track_class must be an integer 1..6, got {self.track_class!r}"
            )
        if self.component not in _COMPONENTS:
            raise ParameterError(
                f"FRAPSD: component must be one of {list(_COMPONENTS)}, got {self.component!r}"
            )
        object.__setattr__(self, "track_class", int(tc))

    @property
    def name(self) -> str:
        """Registry name, e.g. ``"fra-5-vertical"``."""
        return f"fra-{self.track_class}-{self.component}"

    @property
    def roughness_cm2(self) -> float:
        """Roughness coefficient ``A`` as tabulated [cm^2 rad/m]."""
        av, aa = _FRA_A_CM2[self.track_class]
        return av if self.component == "vertical" else aa

    @property
    def roughness(self) -> float:
        """Roughness coefficient ``A`` in SI [m^2 rad/m]."""
        return self.roughness_cm2 * _CM2_TO_M2

    @property
    def omega_c(self) -> float:
        """Corner frequency ``Omega_c`` [rad/m]."""
        return _FRA_OMEGA_C

    @property
    def k(self) -> float:
        """Safety factor ``k`` (0.25, dimensionless)."""
        return _FRA_K

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        """Evaluate the PSD.

        Parameters
        ----------
        omega : array_like
            Spatial angular frequency [rad/m], any shape; ``omega = 0`` gives
            ``inf``.

        Returns
        -------
        numpy.ndarray
            ``S(omega)`` [m^2/(rad/m)], same shape as ``omega``.
        """
        w2 = _as_float_array(omega) ** 2
        wc2 = self.omega_c**2
        with np.errstate(divide="ignore"):
            return self.k * self.roughness * wc2 / (w2 * (w2 + wc2))

    def to_dict(self) -> dict[str, Any]:
        """Return ``{"type": "fra", "track_class", "component", "name", constants}``."""
        return {
            "type": "fra",
            "name": self.name,
            "track_class": self.track_class,
            "component": self.component,
            "A_m2_rad_per_m": self.roughness,
            "omega_c_rad_per_m": self.omega_c,
            "k": self.k,
        }


def _registry() -> dict[str, Spectrum]:
    reg: dict[str, Spectrum] = {}
    for level in _GERMAN_A:
        for comp in _COMPONENTS:
            p = GermanHighSpeedPSD(level, comp)
            reg[p.name] = p
    for tc in _FRA_A_CM2:
        for comp in _COMPONENTS:
            p = FRAPSD(tc, comp)
            reg[p.name] = p
    return reg


_PSD_REGISTRY = _registry()


def psd_names() -> list[str]:
    """Return all names accepted by :func:`get_psd`."""
    return list(_PSD_REGISTRY)


def get_psd(name: str) -> Spectrum:
    """Look up a standard spectrum by name.

    Parameters
    ----------
    name : str
        ``"<track>-<component>"``: ``"german-{low|high}-{vertical|alignment}"`` or
        ``"fra-{1..6}-{vertical|alignment}"`` (case-insensitive); the aliases of
        :func:`canonical_track_name` and ``"lateral"`` for ``"alignment"`` are
        accepted (``"low-lateral"`` is ``"german-low-alignment"``).

    Returns
    -------
    Spectrum
        The spectrum (S in m^2/(rad/m) of Omega in rad/m).

    Raises
    ------
    ParameterError
        For an unknown name; the message lists the valid names.
    """
    key = str(name).strip().lower()
    if key not in _PSD_REGISTRY and "-" in key:
        track, comp = key.rsplit("-", 1)
        track = canonical_track_name(track)
        if track is not None and comp in _COMPONENT_ALIASES:
            key = f"{track}-{_COMPONENT_ALIASES[comp]}"
    try:
        return _PSD_REGISTRY[key]
    except KeyError:
        raise ParameterError(
            f"unknown irregularity spectrum {name!r}; valid names: {', '.join(psd_names())}"
        ) from None


def psd_from_dict(d: dict[str, Any]) -> Spectrum:
    """Rebuild a spectrum from its ``to_dict()``.

    Parameters
    ----------
    d : dict
        Output of :meth:`GermanHighSpeedPSD.to_dict` or :meth:`FRAPSD.to_dict`.

    Returns
    -------
    Spectrum

    Raises
    ------
    ParameterError
        If the type is unknown or fields are missing/invalid.
    """
    try:
        kind = d["type"]
        if kind == "german":
            return GermanHighSpeedPSD(d["level"], d["component"])
        if kind == "fra":
            return FRAPSD(int(d["track_class"]), d["component"])
    except (KeyError, TypeError) as exc:
        raise ParameterError(f"spectrum dict is missing field {exc}: {d!r}") from None
    raise ParameterError(f"unknown spectrum type {kind!r} (valid: 'german', 'fra')")



# ---------------------------------------------------------------------------
# Names and aliases
# ---------------------------------------------------------------------------

_TRACK_ALIASES = {"low": "german-low", "high": "german-high"}
_FRA_ALIAS = re.compile(r"^fra(?:-class)?-?([1-6])$")
_COMPONENT_ALIASES = {"vertical": "vertical", "alignment": "alignment", "lateral": "alignment"}


def track_names() -> list[str]:
    """Canonical track names: ``german-low``, ``german-high``, ``fra-1`` .. ``fra-6``."""
    return [f"german-{lv}" for lv in _GERMAN_A] + [f"fra-{c}" for c in _FRA_A_CM2]


def canonical_track_name(name: str) -> str | None:
    """The canonical track name of ``name`` or one of its aliases (``None`` if unknown).

    Parameters
    ----------
    name : str
        E.g. ``"german-low"``, ``"low"``, ``"FRA-5"``, ``"fra5"``, ``"fra-class-5"``.

    Returns
    -------
    str or None
    """
    key = str(name).strip().lower()
    key = _TRACK_ALIASES.get(key, key)
    m = _FRA_ALIAS.match(key)
    if m:
        key = f"fra-{m.group(1)}"
    return key if key in track_names() else None


def track_spectra(name: str) -> tuple[Spectrum, Spectrum]:
    """Vertical-profile and alignment spectra of a named track.

    Parameters
    ----------
    name : str
        Track name or alias (see :func:`canonical_track_name`).

    Returns
    -------
    (Spectrum, Spectrum)
        ``(vertical, alignment)``.

    Raises
    ------
    ParameterError
        For an unknown name (the message lists the valid ones).
    """
    key = canonical_track_name(name)
    if key is None:
        raise ParameterError(
            f"unknown track {name!r}; valid names: {', '.join(track_names())}")
    return _PSD_REGISTRY[f"{key}-vertical"], _PSD_REGISTRY[f"{key}-alignment"]
