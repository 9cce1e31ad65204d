"""Ready-made sweeps (``hldesign sweep --preset NAME``)."""

from __future__ import annotations

from hldesign.errors import ParameterError
from hldesign.sweep.definition import SweepDefinition

__all__ = ["PRESETS", "envelope_definition", "preset"]

#: Speeds of the operating-envelope preset [km/h]: 300 to 2000 every 100.
ENVELOPE_SPEEDS = tuple(float(v) for v in range(300, 2001, 100))
#: Track classes of the operating-envelope preset.
ENVELOPE_TRACKS = ("german-low", "german-high", "fra-3", "fra-4", "fra-5", "fra-6")


def envelope_definition(realisations: int = 20, seed: int = 1,
                        speeds_kmh=ENVELOPE_SPEEDS, tracks=ENVELOPE_TRACKS,
                        **options) -> SweepDefinition:
    """The seed-000 capsule's operating envelope: P(contact) vs speed per track class.

    ``kisilowski2020`` (24 x 25 m flexible spans, 3 modes per span, linear
    magnets, clearances 8 mm vertical / 2 mm lateral), speeds 300-2000 km/h,
    German low/high and FRA class 3-6 track, ``realisations`` tracks per point.
    """
    return SweepDefinition(speeds_kmh=tuple(speeds_kmh), tracks=tuple(tracks),
                           realisations=realisations, seed=seed, name="envelope",
                           parameters="kisilowski2020", **options).validated()


PRESETS = {"envelope": envelope_definition}


def preset(name: str, **kw) -> SweepDefinition:
    """The preset sweep ``name`` (``kw`` passed to its builder)."""
    if name not in PRESETS:
        raise ParameterError(f"--preset {name!r} is not one of {', '.join(PRESETS)}")
    return PRESETS[name](**kw)
