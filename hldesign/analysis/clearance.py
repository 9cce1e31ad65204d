"""Clearance (gap) checks of excursion time histories against limits.

An *excursion* is a displacement of the capsule relative to the guideway in
some channel (e.g. vertical gap change, lateral offset) [m]; its *limit* is
the clearance available in that channel [m].  Contact occurs where
``|excursion| >= limit``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

import numpy as np

from hldesign.errors import ParameterError
from hldesign.errors import plain_value as _plain

__all__ = ["ChannelClearance", "ClearanceReport", "check_clearance"]


@dataclass(frozen=True)
class ChannelClearance:
    """Clearance result of one channel.

    Attributes
    ----------
    name : str
        Channel name.
    peak : float
        Largest ``|excursion|`` [m].
    peak_signed : float
        Excursion at the sample of the peak, with its sign [m].
    peak_time : float
        Time of the peak [s] (first sample where it occurs).
    limit : float
        Available clearance [m].
    usage : float
        ``peak / limit`` (dimensionless; >= 1 means contact).
    margin_percent : float
        ``100 (1 - peak/limit)`` [%]; negative when in contact.
    required_margin_percent : float
        ``100 margin_fraction`` [%] requested by the caller.
    margin_ok : bool
        ``margin_percent >= required_margin_percent`` and no contact.
    contact : bool
        ``peak >= limit``.
    first_contact_time : float or None
        Earliest time [s] at which ``|excursion|`` reaches ``limit``, linearly
        interpolated between samples; ``None`` without contact.
    contact_duration : float
        Total time [s] with ``|excursion| >= limit``, ``|excursion|`` being
        interpolated linearly between samples.
    """

    name: str
    peak: float
    peak_signed: float
    peak_time: float
    limit: float
    usage: float
    margin_percent: float
    required_margin_percent: float
    margin_ok: bool
    contact: bool
    first_contact_time: float | None
    contact_duration: float


@dataclass(frozen=True)
class ClearanceReport:
    """Clearance results of all channels (see :func:`check_clearance`)."""

    channels: dict[str, ChannelClearance]

    @property
    def any_contact(self) -> bool:
        """True if any channel reaches its limit."""
        return any(c.contact for c in self.channels.values())

    @property
    def all_margins_ok(self) -> bool:
        """True if every channel keeps the required margin."""
        return all(c.margin_ok for c in self.channels.values())

    @property
    def worst(self) -> ChannelClearance:
        """Channel with the least margin (highest usage; first one on ties)."""
        return max(self.channels.values(), key=lambda c: c.usage)

    def to_dict(self) -> dict:
        """JSON-serialisable dictionary (plain floats, bools, str and None)."""
        return {
            "any_contact": self.any_contact,
            "all_margins_ok": self.all_margins_ok,
            "worst": self.worst.name,
            "channels": {k: asdict(v) for k, v in self.channels.items()},
        }

    def table(self) -> str:
        """Fixed-width text table for the terminal (lengths in mm, times in s)."""
        w = max([len("channel")] + [len(c.name) for c in self.channels.values()])
        header = (
            f"{'channel':<{w}} {'peak[mm]':>10} {'signed[mm]':>11} {'t_peak[s]':>10} "
            f"{'limit[mm]':>10} {'usage':>7} {'margin[%]':>10} {'contact':>8} "
            f"{'t_first[s]':>11} {'t_contact[s]':>13}"
        )
        lines = [header, "-" * len(header)]
        for c in self.channels.values():
            first = "-" if c.first_contact_time is None else f"{c.first_contact_time:.4f}"
            lines.append(
                f"{c.name:<{w}} {c.peak * 1e3:>10.3f} {c.peak_signed * 1e3:>11.3f} "
                f"{c.peak_time:>10.4f} {c.limit * 1e3:>10.3f} {c.usage:>7.3f} "
                f"{c.margin_percent:>10.2f} {'YES' if c.contact else 'no':>8} "
                f"{first:>11} {c.contact_duration:>13.4f}"
            )
        return "\n".join(lines)


def _contact_intervals(t: np.ndarray, g: np.ndarray) -> tuple[float | None, float]:
    """First time and total duration where ``g >= 0``, g linear between samples."""
    inside = g >= 0.0
    if not np.any(inside):
        return None, 0.0
    g0, g1 = g[:-1], g[1:]
    h = np.diff(t)
    both = (g0 >= 0) & (g1 >= 0)
    up = (g0 < 0) & (g1 >= 0)
    down = (g0 >= 0) & (g1 < 0)
    dur = float(np.sum(h[both]))
    # fraction of the interval with g >= 0 where g changes sign
    dur += float(np.sum(h[up] * g1[up] / (g1[up] - g0[up])))
    dur += float(np.sum(h[down] * g0[down] / (g0[down] - g1[down])))
    if inside[0]:
        first = float(t[0])
    else:
        k = int(np.argmax(up))
        first = float(t[k] + h[k] * (-g0[k]) / (g1[k] - g0[k]))
    return first, dur


def _check_times(t) -> np.ndarray:
    """``t`` as a 1-D, finite, strictly increasing float array of >= 2 times [s]."""
    ta = np.asarray(t, dtype=float)
    if ta.ndim != 1 or ta.size < 2:
        raise ParameterError(
            f"t must be a 1-D array of at least 2 times in s, got shape {ta.shape}"
        )
    if not np.all(np.isfinite(ta)):
        raise ParameterError("t contains NaN or infinite values")
    if np.any(np.diff(ta) <= 0):
        k = int(np.argmax(np.diff(ta) <= 0))
        raise ParameterError(
            f"t must be strictly increasing; t[{k}]={_plain(ta[k])} s, "
            f"t[{k + 1}]={_plain(ta[k + 1])} s"
        )
    return ta


def _channel_limit(name, limits) -> float:
    """The clearance of channel ``name`` [m]: present, a number, finite and > 0."""
    if name not in limits:
        raise ParameterError(
            f"no clearance limit for channel {name!r}; limits has {sorted(limits)}"
        )
    try:
        lim = float(limits[name])
    except (TypeError, ValueError):
        raise ParameterError(
            f"limit of channel {_plain(name)} must be a number in m, got {_plain(limits[name])}"
        ) from None
    if not math.isfinite(lim) or lim <= 0.0:
        raise ParameterError(f"limit of channel {_plain(name)} must be > 0 m, "
                             f"got {_plain(limits[name])}")
    return lim


def _channel_excursion(name, x, shape) -> np.ndarray:
    """The excursion of channel ``name`` [m]: the shape of ``t``, finite."""
    xa = np.asarray(x, dtype=float)
    if xa.shape != shape:
        raise ParameterError(
            f"excursion of channel {name!r} has shape {xa.shape}, t has {shape}"
        )
    if not np.all(np.isfinite(xa)):
        raise ParameterError(f"excursion of channel {name!r} contains NaN or infinite values")
    return xa


def _channel_clearance(name, ta, xa, lim: float, margin_fraction: float) -> ChannelClearance:
    """Peak, usage, margin and contact intervals of one checked channel."""
    ax = np.abs(xa)
    k = int(np.argmax(ax))
    peak = float(ax[k])
    usage = peak / lim
    margin = 100.0 * (1.0 - usage)
    contact = peak >= lim
    first, dur = _contact_intervals(ta, ax - lim)
    return ChannelClearance(
        name=str(name),
        peak=peak,
        peak_signed=float(xa[k]),
        peak_time=float(ta[k]),
        limit=lim,
        usage=usage,
        margin_percent=margin,
        required_margin_percent=100.0 * float(margin_fraction),
        margin_ok=bool((not contact) and usage <= 1.0 - margin_fraction),
        contact=bool(contact),
        first_contact_time=first,
        contact_duration=dur,
    )


def check_clearance(
    t,
    excursions: Mapping[str, np.ndarray],
    limits: Mapping[str, float],
    margin_fraction: float = 0.0,
) -> ClearanceReport:
    """Check excursion time histories against clearance limits.

    Parameters
    ----------
    t : array_like
        Sample times [s], 1-D, strictly increasing (need not be uniform).
    excursions : mapping of str to array_like
        Excursion of each channel [m], each the same length as ``t``.
    limits : mapping of str to float
        Clearance of each channel [m], > 0.  Must cover every channel of
        ``excursions``; extra entries are ignored.
    margin_fraction : float
        Required margin as a fraction of the limit, ``0 <= margin_fraction
        < 1`` (e.g. 0.2: the peak must stay below 80 % of the limit);
        reported as ``margin_ok``.

    Returns
    -------
    ClearanceReport
        Per-channel :class:`ChannelClearance` in the order of ``excursions``.

    Raises
    ------
    ParameterError
        Missing or non-positive limit (names the channel), empty
        ``excursions``, length mismatch, NaN, non-increasing ``t``, invalid
        ``margin_fraction``.
    """
    ta = _check_times(t)
    if not isinstance(margin_fraction, (int, float)) or not 0.0 <= margin_fraction < 1.0:
        raise ParameterError(f"margin_fraction must be in [0, 1), got {_plain(margin_fraction)}")
    if not excursions:
        raise ParameterError("excursions is empty: give at least one channel")

    out: dict[str, ChannelClearance] = {}
    for name, x in excursions.items():
        lim = _channel_limit(name, limits)
        xa = _channel_excursion(name, x, ta.shape)
        out[name] = _channel_clearance(name, ta, xa, lim, margin_fraction)
    return ClearanceReport(channels=out)
