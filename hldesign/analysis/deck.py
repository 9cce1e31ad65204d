"""Guideway deck acceleration of a run against the railway-bridge limit.

A deck that accelerates faster than gravity lifts its own fastenings and the
stator packs off their supports, loosens the fixings and fatigues them: railway
bridge practice bounds the peak vertical deck acceleration under traffic.
EN 1990 Annex A2 (A2.4.4.2.1(4)P, Eurocode: basis of structural design,
application for bridges): the peak deck acceleration along each track, from
the modes up to the greatest of 30 Hz, 1.5 f1 and the third mode's frequency,
shall not exceed 3.5 m/s^2 on ballasted track and 5 m/s^2 on direct-fastened
decks.  A maglev guideway carries its stator packs fastened directly to the
beam: 5 m/s^2 (``design.guideway_deck_acceleration``, :data:`DEFAULT_LIMIT`).

The peak of every span is the mid-span value (the modal superposition of the
model's span modes; with the default three modes per span the third mode is
included, as the code asks) during the passage and in the free vibration after
the loads have left (:class:`hldesign.simulation.spans.SpanTracker`).  Even modes
have a node at mid-span: their acceleration is not in the mid-span value.
The lateral deck acceleration is reported beside it; the code sets no lateral
limit, so it is compared with the same value as information.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_LIMIT", "LIMIT_REASON", "DeckAccelerationReport", "deck_acceleration_report",
           "deck_limit"]

#: Peak deck acceleration limit [m/s^2] when the parameter set states none (direct-fastened).
DEFAULT_LIMIT = 5.0
#: Why :data:`DEFAULT_LIMIT` (reported with every check).
LIMIT_REASON = ("EN 1990 Annex A2, A2.4.4.2.1(4): peak deck acceleration <= 5 m/s^2 for "
                "direct-fastened track (3.5 m/s^2 ballasted); a maglev guideway's stator packs "
                "are direct-fastened")


def deck_limit(values) -> tuple[float, str]:
    """``(limit [m/s^2], source)`` of the deck acceleration for a parameter mapping.

    Parameters
    ----------
    values : Mapping or ParameterSet
        Supports ``values.get("design.guideway_deck_acceleration")`` or item access.
    """
    try:
        v = values.get("design.guideway_deck_acceleration")
    except AttributeError:  # a ParameterSet raises KeyError on item access only
        v = None
    if v is None:
        try:
            v = values["design.guideway_deck_acceleration"]
        except (KeyError, TypeError):
            v = None
    if v is None:
        return DEFAULT_LIMIT, f"default: {LIMIT_REASON}"
    return float(v), f"design.guideway_deck_acceleration ({LIMIT_REASON})"


@dataclass(frozen=True)
class DeckAccelerationReport:
    """Peak mid-span deck acceleration of every span against the limit.

    Attributes
    ----------
    vertical : numpy.ndarray or None
        Peak |vertical acceleration| of each span [m/s^2]; ``None`` on a rigid
        guideway or a model without the outputs.
    lateral : numpy.ndarray or None
        Peak |lateral acceleration| of each span [m/s^2]; ``None`` on laterally rigid spans.
    limit : float
        Limit [m/s^2] on the vertical peak.
    source : str
        Where the limit comes from, with its reason.
    """

    vertical: np.ndarray | None
    lateral: np.ndarray | None
    limit: float
    source: str

    @property
    def peak_vertical(self) -> float | None:
        """Largest vertical peak over the spans [m/s^2]."""
        return None if self.vertical is None else float(np.max(self.vertical))

    @property
    def peak_lateral(self) -> float | None:
        """Largest lateral peak over the spans [m/s^2]."""
        return None if self.lateral is None else float(np.max(self.lateral))

    @property
    def usage(self) -> float | None:
        """Vertical peak / limit [-] (>= 1: exceeded)."""
        pk = self.peak_vertical
        return None if pk is None else pk / self.limit

    @property
    def exceeded(self) -> bool:
        """Whether the vertical peak reaches the limit."""
        u = self.usage
        return u is not None and u >= 1.0

    def to_dict(self) -> dict:
        """JSON-ready form (SI units)."""
        def arr(a):
            return None if a is None else [float(x) for x in a]

        return {"limit_m_s2": self.limit, "source": self.source,
                "peak_vertical_m_s2": self.peak_vertical, "peak_lateral_m_s2": self.peak_lateral,
                "usage": self.usage, "exceeded": self.exceeded,
                "span_peak_vertical_m_s2": arr(self.vertical),
                "span_peak_lateral_m_s2": arr(self.lateral)}

    def line(self) -> str:
        """One line: peak vertical (lateral) deck acceleration against the limit."""
        if self.vertical is None:
            return ("guideway deck acceleration: not available (rigid guideway, or spans on "
                    "elastic bearings)")
        lat = "" if self.lateral is None else f", lateral {self.peak_lateral:.2f} m/s^2"
        flag = "EXCEEDED" if self.exceeded else "ok"
        return (f"peak guideway deck acceleration {self.peak_vertical:.2f} m/s^2 vertical "
                f"(limit {self.limit:g} m/s^2: {flag}){lat}")


def deck_acceleration_report(result) -> DeckAccelerationReport:
    """The deck acceleration check of a :class:`~hldesign.simulation.SimulationResult`.

    The limit is the parameter set's ``design.guideway_deck_acceleration`` (recorded
    in the result's metadata), else :data:`DEFAULT_LIMIT`.
    """
    md = result.metadata
    values = dict(md.get("structural") or {}) | dict(md.get("parameters") or {})
    limit, source = deck_limit(values)
    vert = getattr(result, "span_peak_acceleration", None)
    lat = getattr(result, "span_peak_lateral_acceleration", None)
    return DeckAccelerationReport(None if vert is None else np.asarray(vert, dtype=float),
                                  None if lat is None else np.asarray(lat, dtype=float),
                                  limit, source)
