"""Readable names of the simulation's output channels (CF ``long_name``).

A leaf module (no hldesign imports), so every layer that labels a channel — the result
views, the study, linear and tune figures — shares one vocabulary without importing each
other.
"""

from __future__ import annotations

__all__ = ["long_name"]

_WORDS = {"acc": "acceleration", "disp": "displacement", "carbody": "car body",
          "midspan": "mid-span", "rate": "rate"}
_PREFIXES = (  # channel prefix -> (readable quantity, names a magnet set); the rest says where
    ("gap_rate_vertical_", "vertical gap rate", True),
    ("gap_rate_lateral_", "lateral gap rate", True),
    ("gap_vertical_", "vertical air-gap excursion", True),
    ("gap_lateral_", "lateral air-gap excursion", True),
    ("force_secondary_vertical_", "secondary vertical force", False),
    ("force_secondary_lateral_", "secondary lateral force", False),
    ("force_vertical_", "vertical magnet force (dynamic)", True),
    ("force_lateral_", "lateral magnet force (dynamic)", True),
)


def long_name(channel: str) -> str:
    """A readable name for a channel (CF ``long_name``), e.g. ``gap_lateral_rear_left``
    -> ``"lateral air-gap excursion, rear left magnet"``."""
    for prefix, quantity, magnet in _PREFIXES:
        if channel.startswith(prefix):
            where = channel[len(prefix):].replace("_", " ")
            return f"{quantity}, {where}" + (" magnet" if magnet else "")
    words = [_WORDS.get(w, w) for w in channel.split("_")]
    if words and words[0] in ("acceleration", "displacement"):
        return f"{words[0]}, {' '.join(words[1:])}"
    return " ".join(words)
