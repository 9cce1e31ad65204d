"""Views of a :class:`~hldesign.simulation.result.SimulationResult` for a notebook.

Presentation only: a one-line ``repr``, an HTML summary, an :mod:`xarray`
Dataset and a figure.  Nothing here computes physics; the numbers come from
the result (its channels, units and metadata) and from
:mod:`hldesign.analysis.clearance`.  xarray and matplotlib are imported only
when these views are asked for.
"""

from __future__ import annotations

import html
import json

import numpy as np

from hldesign.channel_names import long_name  # re-exported: the views' channel names

__all__ = ["long_name", "result_repr", "result_html", "result_to_xarray", "plot_result"]


def _clearance(result):
    """:func:`hldesign.study.summary.clearance_report` of the result, or None when it has no
    gap histories (a ``record="peaks"`` run) or records no clearance limits."""
    from hldesign.errors import ParameterError
    from hldesign.study.summary import clearance_report

    if len(result.t) < 2:
        return None
    try:
        return clearance_report(result)
    except ParameterError:
        return None


def _headline(result) -> dict:
    meta = result.metadata
    out = {"model": meta.get("model", "?"),
           "speed": (f"{meta['speed_kmh']:.0f} km/h" if meta.get("speed_kmh") is not None
                     else "?") + (" (profile)" if meta.get("speed_profile") else ""),
           "duration": f"{float(result.t[-1] - result.t[0]) if len(result.t) else 0.0:.3g} s",
           "samples": len(result.t), "channels": len(result.channels),
           "record": meta.get("record", "full")}
    try:
        report = _clearance(result)
    except Exception:  # a damaged result still gets a repr
        report = None
    if report is not None:
        w = report.worst
        out["worst gap"] = (f"{w.name} {1e3 * w.peak:.3g} of {1e3 * w.limit:.3g} mm"
                            + (" CONTACT" if w.contact else ""))
    return out


def result_repr(result) -> str:
    """One line: model, speed, duration, size and the worst gap against its clearance."""
    h = _headline(result)
    text = ", ".join(f"{k}={v}" if k not in ("model", "speed") else str(v)
                     for k, v in h.items())
    return f"SimulationResult({text})"


def result_html(result) -> str:
    """A small HTML table of :func:`result_repr`'s facts (Jupyter ``_repr_html_``)."""
    rows = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                   f"<td style='text-align:left'>{html.escape(str(v))}</td></tr>"
                   for k, v in _headline(result).items())
    return f"<b>SimulationResult</b><table>{rows}</table>"


def _json_attr(value) -> str:
    return json.dumps(value, default=str, sort_keys=True)


def _channel_variables(result, t) -> tuple[dict, dict]:
    """(coordinates, data variables) of the channels sampled on ``t``."""
    coords, data = {}, {}
    for name, values in result.channels.items():
        v = np.asarray(values)
        if v.shape != t.shape:
            continue
        attrs = {"units": result.units.get(name, ""), "long_name": long_name(name)}
        (coords if name in ("distance", "speed") else data)[name] = ("time", v, attrs)
    return coords, data


def _span_variables(result, t) -> dict:
    """The per-span histories (span x time) and peaks (span) of the result."""
    data = {}
    for field_name in ("span_midspan_deflection", "span_midspan_lateral", "span_midspan_twist"):
        arr = getattr(result, field_name)
        if arr is not None and arr.ndim == 2 and arr.shape[1] == t.size:
            unit = "rad" if "twist" in field_name else "m"
            data[field_name] = (("span", "time"), arr,
                                {"units": unit, "long_name": long_name(field_name)})
    for field_name in ("span_peak_deflection", "span_peak_lateral", "span_peak_twist"):
        arr = getattr(result, field_name)
        if arr is not None:
            unit = "rad" if "twist" in field_name else "m"
            data[field_name] = ("span", np.asarray(arr, dtype=float),
                                {"units": unit, "long_name": long_name(field_name)})
    return data


def _statistic_variables(result) -> dict:
    """``<channel>_<statistic>`` scalars of a ``record="peaks"`` result."""
    data = {}
    for name, stats in (result.statistics or {}).items():
        for stat, value in stats.items():
            unit = "s" if stat.startswith("t_") else result.units.get(name, "")
            data[f"{name}_{stat}"] = ((), float(value),
                                      {"units": unit,
                                       "long_name": f"{long_name(name)}: {stat}"})
    return data


def result_to_xarray(result):
    """The result as an :class:`xarray.Dataset`.

    One variable per channel over ``time`` [s] (attributes ``units`` and
    ``long_name``); coordinates ``distance`` [m] and ``speed`` [m/s] over
    ``time`` when the result has them; per-span arrays over ``span`` (and
    ``time``); the metadata as JSON strings in the attributes (``metadata``),
    so the Dataset round-trips through netCDF.  A ``record="peaks"`` result has
    no histories of the peak channels: its statistics become variables
    ``<channel>_<statistic>`` without dimensions.

    Returns
    -------
    xarray.Dataset
    """
    import xarray as xr

    t = np.asarray(result.t, dtype=float)
    coords = {"time": ("time", t, {"units": "s", "long_name": "time"})}
    channel_coords, data = _channel_variables(result, t)
    coords.update(channel_coords)
    data.update(_span_variables(result, t))
    data.update(_statistic_variables(result))
    if any(d[0] and "span" in d[0] for d in data.values()):
        n_span = next(np.shape(d[1])[0] for d in data.values() if d[0] and d[0][0] == "span")
        coords["span"] = ("span", np.arange(n_span), {"long_name": "span index"})
    meta = result.metadata
    attrs = {"title": f"hldesign simulation: {meta.get('model', '?')}",
             "source": "hldesign", "metadata": _json_attr(meta)}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _unit_scale(unit: str):
    """Plot lengths in mm; other units as they are."""
    return (1e3, "mm") if unit == "m" else (1e3, "mm/s") if unit == "m/s" else (1.0, unit)


def _plot_channels(result, channels) -> list[str]:
    """The channels to draw (default: every air-gap excursion), each checked to exist."""
    from hldesign.errors import ParameterError

    if channels is None:
        channels = [n for n in result.channels if n.startswith(("gap_vertical_", "gap_lateral_"))]
    elif isinstance(channels, str):
        channels = [channels]
    channels = list(channels)
    for n in channels:
        result[n]  # KeyError naming the channels
    if not channels:
        raise ParameterError("no channels to plot (this result holds no gap histories; "
                             "give channels=...)")
    return channels


def _abscissa(result, x: str):
    """(values, axis label) of the abscissa ``x``."""
    from hldesign.errors import ParameterError
    from hldesign.plotting import style

    if x not in ("time", "distance"):
        raise ParameterError(f"x = {x!r}: use 'time' or 'distance'")
    if x == "distance" and "distance" not in result.channels:
        raise ParameterError("x = 'distance': this result has no distance channel")
    if x == "time":
        return result.t, style.label("time", "s")
    return result["distance"], style.label("distance travelled", "m")


def _groups(result, channels) -> dict:
    """Channels by panel: the vertical gaps, the lateral gaps, else one panel per unit."""
    groups: dict = {}
    for n in channels:
        key = ("vertical gap" if n.startswith("gap_vertical_") else
               "lateral gap" if n.startswith("gap_lateral_") else result.units.get(n, ""))
        groups.setdefault(key, []).append(n)
    return groups


def _draw_panel(a, result, xs, key: str, names: list, report) -> None:
    """One panel: the channels in their magnet set's colour and line style, the clearance
    (gap panels, when the result records one) as the style's limit lines."""
    from hldesign.plotting import style

    scale, unit = _unit_scale(result.units.get(names[0], ""))
    for i, n in enumerate(names):
        a.plot(xs, scale * np.asarray(result[n]), lw=1.0, **style.magnet_style(n, i),
               label=long_name(n))
    if report is not None and key.endswith("gap"):
        limit = report.channels[names[0]].limit * scale
        style.limit_line(a, limit, f"clearance ±{limit:.3g} {unit}")
        style.limit_line(a, -limit)
    quantity = (key + " excursion" if key.endswith("gap") else
                long_name(names[0]) if len(names) == 1 else "value")
    a.set_ylabel(style.label(quantity, unit))
    a.grid(True, alpha=0.3)
    style.legend_outside(a)


def _plot_result(result, channels, x, ax):
    from hldesign.errors import ParameterError
    from hldesign.plotting import style

    channels = _plot_channels(result, channels)
    xs, xlabel = _abscissa(result, x)
    groups = _groups(result, channels)
    if ax is not None and len(groups) > 1:
        raise ParameterError("ax= takes channels of one kind only; leave ax out for several")
    if ax is None:
        fig, axes = style.new_figure(2.4 * len(groups) + 1.1, len(groups), sharex=True)
        axes = axes[:, 0]
    else:
        fig, axes = ax.figure, [ax]
    report = _clearance(result)
    for a, (key, names) in zip(axes, groups.items()):
        _draw_panel(a, result, xs, key, names, report)
    axes[-1].set_xlabel(xlabel)
    meta = result.metadata
    axes[0].set_title(f"{meta.get('model', '')} at {meta.get('speed_kmh', float('nan')):.0f} "
                      "km/h")
    return fig


def plot_result(result, channels=None, x: str = "time", ax=None):
    """Time (or distance) histories of channels, with the clearance lines of gap channels.

    Drawn in the project's figure style (:mod:`hldesign.plotting.style`, like the study,
    tune, linear, sweep and rig figures): each magnet set in its own colour and line
    style, lengths in mm, the clearance as the style's limit lines (``gid == "limit"``),
    units in every axis label, the legend outside the data.  The figure is made on its
    own canvas (not through :mod:`matplotlib.pyplot`), so it is not kept open by pyplot;
    a notebook shows it as the cell's value, a script saves it with
    :func:`hldesign.plotting.style.save_figure` (png, svg or pdf).

    Parameters
    ----------
    result : SimulationResult
    channels : str or sequence of str, optional
        Channels to draw (default: every air-gap excursion).  Channels of one
        unit share an axis; one axis per unit.
    x : {"time", "distance"}
        Abscissa: time [s] or distance travelled [m].
    ax : matplotlib.axes.Axes, optional
        Draw into this axis (one unit only).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from hldesign.plotting import style

    return style.styled(_plot_result)(result, channels, x, ax)
